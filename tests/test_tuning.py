"""Tuning a hand-written strategy (agents/tuning.py, hale-env tune) and what it stands on.

The row views of a native vector environment give a hand-written policy the single environment's
view of one flight, so that K copies of it fly K seeds in one vector call with the actions the
policy takes alone (bit for bit, for every kind of policy: the sky rules, the one that flies its
candidates ahead, the pointing task's); the tuner's objective is on common random numbers (the
same seeds give the same value, the defaults give zero, a trial's value is its paired mean return
gain on those seeds); a study resumes from its SQLite storage (N trials, stop, N more: 2N; a
trial whose process died is failed and asked again; another problem under the same name is
refused); the best trial is a policy config that ``NAME:config=PATH`` loads, checked; a policy of
one's own tunes the same way; the held-out result is the paired comparison of the two policies
on the held-out seeds.
"""

import json
import math
import os
import subprocess
import sys

import gymnasium
import numpy as np
import pytest

import hale_env  # noqa: F401  (registers the ids)
from agents.evaluation.harness import rollout
from agents.policies import GreedySkyPolicy, Policy, make_policy
from agents.policies.batch import RowPolicies
from agents.policies.params import Param, check_params, tunable_parameters
from hale_env.config import ConfigError

optuna = pytest.importorskip("optuna", reason="the [tune] extra (optuna, cmaes) is part of the test install")
from agents.tuning import HELD_OUT_OFFSET, fail_stale_trials, parse_seeds, tune  # noqa: E402

SHORT = {"episode_s": 300.0}  # 30 decisions of day-cruise, 30 of day-track: the contract, not the figures


def _single_and_batched(env_id, scenario, spec, seeds, overrides=SHORT):
    env = gymnasium.make(env_id, scenario=scenario, **overrides)
    single = rollout(make_policy(spec, env), env, seeds)
    envs = gymnasium.make_vec(env_id, num_envs=len(seeds), vectorization_mode="vector_entry_point",
                              scenario=scenario, **overrides)
    batched = rollout(RowPolicies(envs, lambda e: make_policy(spec, e)), envs, seeds)
    return single, batched


@pytest.mark.parametrize("env_id,scenario,spec", [
    ("hale_env/StarNav-v0", "day-cruise", "greedy:sun_weight=0.7,magnitude_weight=-0.4"),
    ("hale_env/StarNavManoeuvre-v0", "day-cruise", "greedy:margin=0.1"),
    ("hale_env/StarNavJoint-v0", "day-cruise", "info-greedy:horizon=2"),  # flies its candidates in its row
    ("hale_env/StarNav-v0", "day-cruise", "fixed:period=3,rotation=4"),
    ("hale_env/StarTrack-v0", "day-track", "greedy:dwell=2"),
    ("hale_env/StarTrack-v0", "day-track", "planner:depth=2,beam=2"),
])
def test_a_policy_over_row_views_flies_what_it_flies_alone(env_id, scenario, spec):
    """K copies of a hand-written policy, one per row of a native vector environment, take the
    actions it takes in a single environment on the same seeds: every metric equal, bit for bit."""
    single, batched = _single_and_batched(env_id, scenario, spec, [3, 4, 5])
    for a, b in zip(single, batched):
        assert a.seed == b.seed
        for metric in ("return", "mean_position_error_m", "attitude_rmse_arcsec", "cost", "stars"):
            assert a.metrics[metric] == b.metrics[metric], (spec, a.seed, metric)


def test_a_row_view_reads_its_own_flight_and_refuses_the_rest():
    envs = gymnasium.make_vec("hale_env/StarNav-v0", num_envs=3, vectorization_mode="vector_entry_point",
                              scenario="day-cruise", **SHORT)
    envs.reset(seed=[10, 11, 12])
    envs.step(np.zeros(3, dtype=np.int64))
    for i in range(3):
        row = envs.row(i)
        assert row.unwrapped is row and row.flight.time == envs.core.time(i)
        assert np.array_equal(row.filter_covariance(), envs.filter_covariance()[i])
        assert np.array_equal(row.action_masks(), envs.action_masks()[i])
        assert np.array_equal(row.predicted_sky(), envs.core.predicted_sky()[i])
        assert row.start == envs.core.starts[i]
    row = envs.row(1)
    with pytest.raises(RuntimeError, match="stepped by its vector environment"):
        row.step(0)
    with pytest.raises(RuntimeError, match="reset by its vector environment"):
        row.reset(seed=1)
    with pytest.raises(AttributeError, match="not part of a row view"):
        row.core.rng  # a per-flight list the view does not map: refused, never another flight's
    with pytest.raises(IndexError, match="one flight"):
        row.core.time(1)
    with pytest.raises(IndexError):
        envs.row(3)


def test_default_parameters_are_the_untuned_rules():
    """The new parameters at their defaults are the rules as they were (the published results
    stand): greedy with zero weights picks exactly what most-predicted-stars picks, the fixed
    schedule's rotation 0 is the listed order."""
    env = gymnasium.make("hale_env/StarNav-v0", scenario="day-cruise", **SHORT)
    env.reset(seed=1)
    g = GreedySkyPolicy(env)
    sky = env.unwrapped.predicted_sky()
    assert np.array_equal(g.sensor_scores(sky), env.unwrapped.predicted_stars().astype(float))
    fixed = make_policy("fixed", env)
    assert fixed.rotation == [k for k, s in enumerate(fixed.sensor_sets) if sum(s) == fixed.budget]
    assert make_policy("fixed:rotation=5", env).rotation == fixed.rotation[::-1]


def test_the_schema_checks_values_and_names():
    p = Param("w", -1.0, 1.0)
    assert p.check(0.5) == 0.5 and isinstance(Param("n", 1, 4, integer=True).check(2.0), int)
    for bad, match in ((1.5, "outside its range"), (math.nan, "finite"), (True, "a number"), ("1", "a number")):
        with pytest.raises(ValueError, match=match):
            p.check(bad)
    with pytest.raises(ValueError, match="whole number"):
        Param("n", 1, 4, integer=True).check(2.5)
    with pytest.raises(ValueError, match="below high"):
        Param("w", 1.0, 1.0)
    with pytest.raises(ValueError, match="log-scaled"):
        Param("w", 0.0, 1.0, log=True)
    with pytest.raises(ValueError, match="unknown parameter.*nope"):
        check_params((p,), {"nope": 1.0})
    env = gymnasium.make("hale_env/StarNav-v0", scenario="day-cruise")
    assert [q.name for q in tunable_parameters(GreedySkyPolicy, env)] == ["sun_weight", "moon_weight",
                                                                           "elevation_weight", "magnitude_weight"]
    joint = gymnasium.make("hale_env/StarNavJoint-v0", scenario="day-cruise")
    assert "corridor_sigmas" in [q.name for q in tunable_parameters(GreedySkyPolicy, joint)]
    with pytest.raises(TypeError, match="declares no tunable parameters"):
        tunable_parameters(type("Plain", (), {}))


def test_parse_seeds():
    assert parse_seeds("5:16") == (5, 16)
    for bad in ("5", "a:3", "0:1", "-1:4", "99999:8"):
        with pytest.raises(ValueError, match="--seeds"):
            parse_seeds(bad)


def _tune(tmp_path, trials, **kw):
    kw.setdefault("seeds", (0, 3))
    kw.setdefault("held_out", 0)
    kw.setdefault("overrides", SHORT)
    return tune("hale_env/StarNav-v0", "day-cruise", kw.pop("policy", "greedy"), trials=trials, out=tmp_path,
                progress=False, make_plot=False, **kw)


def test_the_objective_is_on_common_random_numbers(tmp_path):
    """The same parameters give the same value (enqueued twice), the defaults give exactly 0, and
    a trial's value is its paired mean return gain over the incumbent on the training seeds, the
    returns being those of the single-env rollouts on those seeds: two trials differ only by their
    parameters."""
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    study = optuna.create_study(study_name="crn", storage=storage, direction="maximize")
    w = {"sun_weight": 1.3, "moon_weight": -0.2, "elevation_weight": 0.0, "magnitude_weight": 2.1}
    # trial 0 is the defaults (tune enqueues them for a new study); then w, twice
    _tune(tmp_path, 1, study="crn", storage=storage)
    study.enqueue_trial(w)
    study.enqueue_trial(w)
    result = _tune(tmp_path, 2, study="crn", storage=storage)
    values = {t["number"]: t["value"] for t in result["trials"]}
    assert values[0] == 0.0
    assert values[1] == values[2] and values[1] != 0.0
    env = gymnasium.make("hale_env/StarNav-v0", scenario="day-cruise", **SHORT)
    inc = rollout(make_policy("greedy", env), env, [0, 1, 2])
    tuned = rollout(make_policy("greedy:" + ",".join(f"{k}={v}" for k, v in w.items()), env), env, [0, 1, 2])
    gain = np.mean([a.metrics["return"] - b.metrics["return"] for a, b in zip(tuned, inc)])
    assert values[1] == gain  # the same flights, the same arithmetic: equal to the last bit
    returns = optuna.load_study(study_name="crn", storage=storage).trials[1].user_attrs["returns"]
    assert returns == [r.metrics["return"] for r in tuned]


def test_a_study_resumes_from_its_storage(tmp_path):
    """N trials, stop, N more: 2N in the record, the first N kept as they were; a trial left
    running by a process that is gone is failed and its place taken; another problem under the
    same study name is refused."""
    first = _tune(tmp_path, 2, study="resume")
    before = [(t["number"], t["value"]) for t in first["trials"]]
    assert sum(t["state"] == "COMPLETE" for t in first["trials"]) == 2
    # a trial a dead process left running (its pid is one that no process holds)
    storage = first["storage"]
    study = optuna.load_study(study_name="resume", storage=storage)
    orphan = study.ask()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    import socket

    orphan.set_user_attr("pid", int(dead))
    orphan.set_user_attr("host", socket.gethostname())
    second = _tune(tmp_path, 2, study="resume")
    states = {t["number"]: t["state"] for t in second["trials"]}
    assert sum(s == "COMPLETE" for s in states.values()) == 4
    assert states[orphan.number] == "FAIL" and second["stale_trials_failed"] == [orphan.number]
    assert [(t["number"], t["value"]) for t in second["trials"][:2]] == before
    assert second["trials_this_run"] == 2 and second["trials_before"] == 2
    with pytest.raises(ValueError, match="tunes another problem.*seeds"):
        _tune(tmp_path, 1, study="resume", seeds=(5, 3))
    assert fail_stale_trials(optuna.load_study(study_name="resume", storage=storage)) == []


class SunShy(Policy):
    """A rule of one's own: the allowed set with the most predicted stars, less ``penalty`` per
    sensor nearer the sun than ``sun_deg``."""

    tunable = (Param("penalty", 0.0, 5.0, doc="stars a sensor near the sun costs"),
               Param("sun_deg", 20.0, 90.0, doc="the angle from the sun a sensor is near within"))

    def __init__(self, env, penalty=1.0, sun_deg=45.0):
        super().__init__(env)
        self.penalty, self.sun_deg = float(penalty), float(sun_deg)

    def choose_sensor_set(self, allowed):
        u = self.unwrapped
        sky = u.predicted_sky()
        near = np.degrees(sky[:, 0]) < self.sun_deg
        score = u.predicted_stars() - self.penalty * near
        sets = np.array(self.sensor_sets, dtype=float) @ score
        return int(max(np.flatnonzero(allowed), key=lambda k: (sets[k], -k)))


def test_a_policy_of_ones_own_tunes_and_the_result_is_written(tmp_path):
    result = tune("hale_env/StarNav-v0", "day-cruise", SunShy, trials=3, seeds=(0, 2), out=tmp_path, held_out=2,
                  overrides=SHORT, progress=False, make_plot=True)
    assert result["policy"] == "SunShy" and set(result["best"]["params"]) == {"penalty", "sun_deg"}
    assert result["incumbent"]["params"] == {"penalty": 1.0, "sun_deg": 45.0}
    h = result["held_out"]
    assert h["seeds"] == [HELD_OUT_OFFSET, HELD_OUT_OFFSET + 1]
    d = np.array(h["per_seed_return_difference"])
    assert h["difference"]["return"]["mean"] == pytest.approx(d.mean(), rel=1e-12, abs=1e-12)
    lo, hi = h["difference"]["return"]["ci95"]
    assert d.min() <= lo <= hi <= d.max()
    on_disk = json.loads((tmp_path / "tune.json").read_text())
    assert on_disk["held_out"]["difference"]["return"]["mean"] == h["difference"]["return"]["mean"]
    assert (tmp_path / "tune.png").stat().st_size > 0 and (tmp_path / f"{result['study']}.yaml").is_file()


def test_the_best_trial_is_a_policy_config_that_loads_checked(tmp_path):
    result = _tune(tmp_path, 3, study="cfg", held_out=2)
    path = result["config"]
    env = gymnasium.make("hale_env/StarNav-v0", scenario="day-cruise", **SHORT)
    tuned = make_policy(f"greedy:config={path}", env)
    for k, v in result["best"]["params"].items():
        assert getattr(tuned, k) == v
    # the held-out figure is that policy's: fly it on the held-out seeds again
    inc = rollout(make_policy("greedy", env), env, [HELD_OUT_OFFSET, HELD_OUT_OFFSET + 1])
    again = rollout(tuned, env, [HELD_OUT_OFFSET, HELD_OUT_OFFSET + 1])
    assert [a.metrics["return"] - b.metrics["return"] for a, b in zip(again, inc)] == \
        result["held_out"]["per_seed_return_difference"]
    with pytest.raises(ValueError, match="given both in the spec and in config"):
        make_policy(f"greedy:sun_weight=1,config={path}", env)
    with pytest.raises(ConfigError, match="a config of policy 'greedy', given to 'fixed'"):
        make_policy(f"fixed:config={path}", env)
    other = gymnasium.make("hale_env/StarNavManoeuvre-v0", scenario="day-cruise")
    with pytest.raises(ConfigError, match="fitted to hale_env/StarNav-v0"):
        make_policy(f"greedy:config={path}", other)
    bad = tmp_path / "bad.yaml"
    for params, match in (("{sun_weight: 99.0}", r"sun_weight=99.0 is outside its range \[-3.0, 3.0\]"),
                          ("{sun_weight: .nan}", "sun_weight must be a finite number"),
                          ("{margin_of_error: 1.0}", "unknown parameter.*margin_of_error"),
                          ("[1, 2]", "params must be a mapping")):
        bad.write_text(f"policy: greedy\nenv_id: hale_env/StarNav-v0\nscenario: day-cruise\nparams: {params}\n")
        with pytest.raises(ConfigError, match=match):
            make_policy(f"greedy:config={bad}", env)
    bad.write_text("policy: greedy\nenv_id: hale_env/StarNav-v0\nparams: {}\nextra: 1\n")
    with pytest.raises(ConfigError, match="unknown key.*extra"):
        make_policy(f"greedy:config={bad}", env)
    with pytest.raises(ConfigError, match="no policy config 'nothing-here'"):
        make_policy("greedy:config=nothing-here", env)


def test_the_shipped_policy_configs_load():
    """Every config under configs/policies/ (the tuned rules the docs measure) builds its policy."""
    from agents.policies.policy_config import POLICY_CONFIG_DIR, read_policy_config

    shipped = sorted(POLICY_CONFIG_DIR.glob("*.yaml"))
    assert shipped, "the measured tunings ship their configs"
    for path in shipped:
        data = read_policy_config(path.stem)
        env = gymnasium.make(data["env_id"], scenario=data["scenario"])
        policy = make_policy(f"{data['policy']}:config={path.stem}", env)
        for k, v in data["params"].items():
            assert getattr(policy, next(p.attribute for p in tunable_parameters(type(policy), env) if p.name == k)) == v


def test_the_command_line(tmp_path):
    """hale-env tune end to end (a short study), and a bad argument as one line and status 2."""
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    base = [sys.executable, "-m", "hale_env", "tune", "--env", "hale_env/StarTrack-v0", "--scenario", "day-track",
            "--policy", "greedy", "--override", "episode_s=200", "--no-progress", "--out", str(tmp_path)]
    run = subprocess.run(base + ["--trials", "2", "--seeds", "0:2", "--held-out", "2", "--sampler", "tpe"],
                         capture_output=True, text=True, env=env, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "held out, seeds 100000..100001" in run.stdout
    data = json.loads((tmp_path / "tune.json").read_text())
    assert data["env_id"] == "hale_env/StarTrack-v0" and set(data["best"]["params"]) == {"attitude_weight", "dwell",
                                                                                           "keep_margin"}
    for args, match in ((["--trials", "1", "--seeds", "0:1"], "--seeds is S:K"),
                        (["--trials", "1", "--params", "nope"], "no tunable parameter nope"),
                        (["--trials", "1", "--sampler", "cmaes", "--params", "dwell"], "two or more parameters")):
        bad = subprocess.run(base + args, capture_output=True, text=True, env=env, timeout=600)
        assert bad.returncode == 2, (args, bad.stderr[-2000:])
        assert match in bad.stderr and "Traceback" not in bad.stderr and len(bad.stderr.strip().splitlines()) <= 2


def test_trials_flown_in_worker_processes_score_as_in_process(tmp_path):
    """--jobs 2: two trials at a time in two processes, each flying the seeds in its own vector
    environment; a trial's value is its parameters' alone, so the same parameters score the same
    as in the tuner's own process, bit for bit."""
    w = {"sun_weight": 1.3, "moon_weight": -0.2, "elevation_weight": 0.0, "magnitude_weight": 2.1}
    values = {}
    for jobs in (1, 2):
        storage = f"sqlite:///{tmp_path / f'jobs{jobs}.db'}"
        study = optuna.create_study(study_name="jobs", storage=storage, direction="maximize")
        study.enqueue_trial({k: 0.0 for k in w})  # the defaults, as tune makes trial 0 of a new study
        study.enqueue_trial(w)
        result = _tune(tmp_path / f"out{jobs}", 2, study="jobs", storage=storage, jobs=jobs, seeds=(0, 2))
        values[jobs] = {t["number"]: t["value"] for t in result["trials"]}
    assert values[1][0] == values[2][0] == 0.0
    assert values[1][1] == values[2][1] and values[1][1] != 0.0


def test_ctrl_c_keeps_the_finished_trials_and_the_same_command_goes_on(tmp_path):
    """SIGINT to a running hale-env tune: exit 130 with one line, the finished trials in the study,
    none left running; the same command then adds its trials to them."""
    import signal
    import time

    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "hale_env", "tune", "--env", "hale_env/StarNav-v0", "--scenario", "day-cruise",
           "--policy", "greedy", "--override", "episode_s=120", "--seeds", "0:2", "--held-out", "0", "--no-progress",
           "--no-plot", "--out", str(tmp_path), "--study", "cut"]
    proc = subprocess.Popen(cmd + ["--trials", "500"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)
    storage = f"sqlite:///{(tmp_path / 'study.db').resolve()}"
    deadline = time.monotonic() + 300
    done = 0
    while time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.5)
        try:
            done = sum(t.state.name == "COMPLETE" for t in optuna.load_study(study_name="cut", storage=storage).trials)
        except KeyError:  # the study is not made yet
            continue
        if done >= 3:
            break
    assert proc.poll() is None and done >= 3, "the study should be running with trials done"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    assert "interrupted" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    trials = optuna.load_study(study_name="cut", storage=storage).trials
    kept = [t for t in trials if t.state.name == "COMPLETE"]
    assert len(kept) >= 3 and not [t for t in trials if t.state.name == "RUNNING"]
    again = subprocess.run(cmd + ["--trials", "2"], capture_output=True, text=True, env=env, timeout=300)
    assert again.returncode == 0, again.stderr[-2000:]
    after = optuna.load_study(study_name="cut", storage=storage).trials
    assert sum(t.state.name == "COMPLETE" for t in after) == len(kept) + 2
    assert [(t.number, t.value) for t in after if t.number in {k.number for k in kept}] == \
        [(t.number, t.value) for t in kept]
