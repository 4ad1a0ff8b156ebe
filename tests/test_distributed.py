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
