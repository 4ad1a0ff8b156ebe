"""Ray gives the local run's numbers exactly: evaluation episodes and the flights of the
reproductions as Ray tasks (a plain local ray.init, as the tests may)."""

import json

import pytest

import ray  # the [ray] extra, which the tests install


@pytest.fixture(scope="module")
def local_ray():
    from hale_env.distributed import connect

    connect(num_cpus=2)
    yield
    ray.shutdown()


def test_ray_map_keeps_the_order_of_the_items(local_ray):
    from hale_env.distributed import ray_map

    assert ray_map(abs, [-3, 2, -1, 0, 5]) == [3, 2, 1, 0, 5]


def test_an_evaluation_through_ray_is_the_local_one_bit_for_bit(local_ray, tmp_path):
    from agents.evaluation import evaluate

    kw = dict(env_id="hale_env/StarNav-v0", scenario="day-cruise", policies=["fixed", "random:seed=3", "greedy"],
              episodes=7, seed=100, overrides={"episode_s": 600.0}, progress=False, make_plots=False)
    local = evaluate(**kw, out_dir=tmp_path / "local")
    remote = evaluate(**kw, out_dir=tmp_path / "ray", ray=True)
    for s in (local, remote):
        s.pop("seconds")
        for entry in s["policies"].values():  # wall times: the same decisions, not the same seconds
            entry.pop("mean_decision_time_s", None)
    assert json.dumps(local, sort_keys=True) == json.dumps(remote, sort_keys=True)
    assert (tmp_path / "local" / "evaluation.csv").read_text() == (tmp_path / "ray" / "evaluation.csv").read_text()


def test_table3_and_day24_through_ray_are_the_local_ones(local_ray, tmp_path):
    from hale_env.reproduce import day24, table3
    from hale_env.reproduce.common import Options

    for module, runs in ((table3, 2), (day24, 1)):
        out = {}
        for use_ray in (False, True):
            opts = Options(out_dir=tmp_path / str(use_ray), runs=runs, plot=False, progress=False, ray=use_ray)
            out[use_ray] = json.dumps(module.run(opts), sort_keys=True, default=str)
        assert out[False] == out[True], f"{module.__name__}: Ray and local runs differ"


def test_a_tuning_trial_through_ray_scores_as_in_process(local_ray, tmp_path):
    """hale-env tune --ray: each trial a Ray task flying the training seeds in its own vector
    environment; the same parameters give the same value as in the tuner's process, bit for bit."""
    optuna = pytest.importorskip("optuna", reason="the [tune] extra is part of the test install")
    from agents.tuning import tune

    w = {"sun_weight": 1.3, "moon_weight": -0.2, "elevation_weight": 0.0, "magnitude_weight": 2.1}
    values = {}
    for use_ray in (False, True):
        storage = f"sqlite:///{tmp_path / f'ray{use_ray}.db'}"
        study = optuna.create_study(study_name="ray", storage=storage, direction="maximize")
        study.enqueue_trial({k: 0.0 for k in w})
        study.enqueue_trial(w)
        result = tune("hale_env/StarNav-v0", "day-cruise", "greedy", trials=2, seeds=(0, 2), storage=storage,
                      study="ray", jobs=2, ray=use_ray, out=tmp_path / f"out{use_ray}", held_out=0,
                      overrides={"episode_s": 300.0}, progress=False, make_plot=False)
        values[use_ray] = [t["value"] for t in result["trials"]]
    assert values[False] == values[True] and values[True][0] == 0.0 and values[True][1] != 0.0
