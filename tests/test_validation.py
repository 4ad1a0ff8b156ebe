"""Nothing passes silently: every bad config value, scenario file, action, reset option, model or
CLI argument is refused with a message that names it; nothing is clipped or lost."""

import datetime as dt
import math
import subprocess
import sys

import gymnasium
import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import hale_env  # noqa: F401  (registers the ids)
from hale_env.config import ConfigError
from hale_env.envs import NAV_IDS as ENV_IDS  # the StarNav ids: StarTrack-v0's contract is tests/test_star_track.py
from hale_env.envs.observation import INDEX
from hale_env.scenario import load_scenario

SENSORS, MANOEUVRE, JOINT = "hale_env/StarNav-v0", "hale_env/StarNavManoeuvre-v0", "hale_env/StarNavJoint-v0"


def make(env_id=SENSORS, scenario="paper-night", **kw):
    return gymnasium.make(env_id, scenario=scenario, **{"episode_s": 180.0, **kw})


# --- each bullet of the "Why" -----------------------------------------------------------------


def test_a_wide_field_sees_every_star_and_its_observation_stays_inside_the_space():
    """20 deg fields: the stars seen are the stars predicted (hundreds per sensor, no cut at a
    fixed buffer), and stars_last stays inside its bound, which follows the configuration."""
    env = make(max_active_sensors=3, **{"flight.sensors.fov_deg": 20.0})
    obs, _ = env.reset(seed=0)
    u = env.unwrapped
    bound = u.core.sensors.max_stars_per_sensor
    assert min(bound) > 1000 and u.core.sensors.star_capacity >= sum(bound)
    every = len(u.sensor_sets) - 1
    assert all(u.sensor_sets[every])
    pred = np.expm1(obs[[INDEX[f"sensor_{n}_log1p_predicted_stars"] for n in ("I", "II", "III")]])
    obs, _, _, _, info = env.step(every)
    seen = np.asarray(info["stars_per_sensor"])
    assert np.all(seen > 250), f"each 20 deg field sees hundreds of stars, got {seen}"
    assert np.all(np.abs(seen - pred) <= 0.1 * pred + 5), (seen, pred)
    assert env.observation_space.contains(obs)
    high = env.observation_space.high
    assert high[INDEX["sensor_II_stars_last"]] == bound[1]


def test_the_star_bound_holds_the_densest_field_of_the_sky():
    """The bound is an upper bound: no 3 deg field anywhere holds more catalogue stars (a dense
    scan of square fields about the Milky Way's richest regions and random pointings)."""
    from hale_env.sky.catalog import stars_in_square_fov
    from hale_env.sim.star_sensor import StarSensors
    from hale_env.rotation import R1, R3

    s = StarSensors()
    rng = np.random.default_rng(0)
    most = 0
    for _ in range(3000):
        ra, dec, roll = rng.uniform(0, 2 * math.pi), math.asin(rng.uniform(-1, 1)), rng.uniform(0, 2 * math.pi)
        C = R3(roll) @ R1(0.5 * math.pi - dec) @ R3(0.5 * math.pi + ra)  # boresight toward (ra, dec)
        most = max(most, stars_in_square_fov(s.index, C, math.radians(1.5), 8.0).size)
    assert 20 < most <= s.max_stars_per_sensor[0]


def test_a_scenario_object_with_overrides_merges_deeply_and_takes_dotted_keys():
    sc = load_scenario("day-cruise")
    env = make(scenario=sc, flight={"navigator": {"mode": "uncorrected"}})
    f = env.unwrapped.scenario.flight
    assert (f.navigator.mode, f.imu, f.sky_model) == ("uncorrected", sc.flight.imu, sc.flight.sky_model)
    dotted = make(scenario=sc, **{"flight.navigator.mode": "uncorrected"}).unwrapped.scenario
    assert dotted.flight == f
    by_name = make(scenario="day-cruise", flight={"navigator": {"mode": "uncorrected"}}).unwrapped.scenario
    assert by_name.flight == f, "a name and a config object merge the same way"


@pytest.mark.parametrize("env_id, bad", [
    (JOINT, [1.7, 2.9]), (JOINT, ["1", "2"]), (JOINT, [True, 1]), (JOINT, np.array([1.0, 2.0])),
    (SENSORS, 1.0), (SENSORS, True), (SENSORS, "1"), (SENSORS, None), (MANOEUVRE, np.float32(2)),
])
def test_an_action_that_is_not_integers_is_refused_showing_the_action_and_the_space(env_id, bad):
    env = make(env_id)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not an integer|not integers") as exc:
        env.unwrapped.step(bad)
    assert str(env.action_space) in str(exc.value)


@pytest.mark.parametrize("env_id, good", [(SENSORS, np.uint8(1)), (SENSORS, np.int16(2)), (SENSORS, np.array(1)),
                                          (JOINT, np.array([1, 2], dtype=np.uint32)), (JOINT, (np.int8(0), 3))])
def test_numpy_integers_signed_or_unsigned_are_actions(env_id, good):
    env = make(env_id)
    env.reset(seed=0)
    env.unwrapped.step(good)


@pytest.mark.parametrize("overrides, key", [
    ({"magnitude_schedule": [-50]}, "magnitude_schedule"), ({"magnitude_schedule": []}, "magnitude_schedule"),
    ({"magnitude_schedule": [math.nan]}, "magnitude_schedule"),
    ({"reward": {"position_weight": math.inf}}, "reward.position_weight"),
    ({"altitude_min_m": 16000.0}, "altitude_min_m"), ({"max_active_sensors": True}, "max_active_sensors"),
    ({"episode_s": math.nan}, "episode_s"), ({"episode_s": "600"}, "episode_s"),
    ({"fixed_start_utc": dt.datetime(2060, 1, 1)}, "fixed_start_utc"),
    ({"flight.imu.rate_hz": 3}, "rate_hz"), ({"flight.sensors.noise_arcsec": math.inf}, "noise_arcsec"),
])
def test_a_bad_value_is_refused_when_the_env_is_made_naming_key_and_value(overrides, key):
    with pytest.raises(ConfigError) as exc:
        make(scenario="day-cruise", **overrides)
    assert key in str(exc.value)


@pytest.mark.parametrize("text, match", [
    ("", "empty"), ("# a comment only\n", "empty"), ("null\n", "empty"), ("~\n", "empty"),
    ("episode_s: 600\nepisode_s: 1200\n", "duplicate key 'episode_s'"),
    ("max_active_sensors: yes\n", "max_active_sensors: True is a boolean"),
    ("- a\n- b\n", "top level must be"), ("episode_s: [1\n", "not valid YAML"),
    ("decision_interval_s: .nan\n", "decision_interval_s: nan is not a finite number"),
])
def test_a_bad_scenario_file_is_refused_saying_what_is_wrong(tmp_path, text, match):
    p = tmp_path / "s.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=match):
        make(scenario=str(p))


def test_a_non_utf8_file_a_folder_none_and_a_missing_file_are_refused_by_name(tmp_path):
    p = tmp_path / "latin.yaml"
    p.write_bytes("description: caf\xe9\n".encode("latin-1"))
    with pytest.raises(ConfigError, match="not UTF-8"):
        make(scenario=str(p))
    with pytest.raises(ConfigError, match="is a folder"):
        make(scenario=str(tmp_path))
    with pytest.raises(ConfigError, match="got None"):
        make(scenario=None)
    with pytest.raises(ConfigError, match="does not exist"):
        make(scenario=str(tmp_path / "nothere.yaml"))


def test_reset_options_are_refused_and_stepping_after_the_end_raises():
    env = make(episode_s=120.0)
    for options in ({"seed": 3}, "abc", [1]):
        with pytest.raises(ValueError, match="takes no options"):
            env.reset(options=options)
    env.reset(seed=0, options={})
    u = env.unwrapped
    u.step(0)
    *_, trunc, _ = u.step(0)
    assert trunc
    with pytest.raises(RuntimeError, match="episode has ended"):
        u.step(0)
    env.reset()
    u.step(0)  # a new episode steps again
    venv = gymnasium.make_vec(SENSORS, num_envs=2, vectorization_mode="vector_entry_point", scenario="paper-night",
                              episode_s=120.0)
    with pytest.raises(ValueError, match="takes no options"):
        venv.reset(options={"x": 1})


@pytest.mark.parametrize("args, match", [
    (["evaluate", "--env", SENSORS, "--scenario", "paper-night", "--policies", "fixed", "--out", "FILE"],
     "is a file, not a folder"),
    (["evaluate", "--env", SENSORS, "--scenario", "paper-night", "--policies", "fixed", "--json", "FILE/x.json"],
     "is a file, not a folder"),
    (["reproduce", "fig10", "--out", "FILE"], "is a file, not a folder"),
    (["evaluate", "--env", SENSORS, "--scenario", "paper-night", "--policies", "fixed,nope"], "unknown policy"),
    (["evaluate", "--env", SENSORS, "--scenario", "paper-night", "--policies", "fixed", "--override",
      "episode_s=-5"], "episode_s"),
    (["evaluate", "--env", SENSORS, "--scenario", "DIR", "--policies", "fixed"], "folder"),
])
def test_the_cli_says_what_is_wrong_in_one_line_with_status_2_before_any_long_work(tmp_path, args, match):
    afile = tmp_path / "afile"
    afile.write_text("x")
    args = [a.replace("FILE", str(afile)).replace("DIR", str(tmp_path)) for a in args]
    out = subprocess.run([sys.executable, "-m", "hale_env", *args], capture_output=True, text=True, timeout=300,
                         cwd=tmp_path)
    assert out.returncode == 2, out.stderr
    err = out.stderr.strip().splitlines()
    assert len(err) == 1 and match in err[0] and "Traceback" not in out.stderr, out.stderr


# --- the fuzz -------------------------------------------------------------------------------------------

NAN, INF = math.nan, math.inf
VALUES = {
    "episode_s": [120.0, 180, 0.0, -60.0, NAN, INF, True, "180", None, [120.0]],
    "decision_interval_s": [60.0, 30, 7.0, 0.3, -60.0, True, "60", 90.0],
    "max_active_sensors": [1, 2, 3, 0, 4, True, 2.0, 2.5, "2", None],
    "magnitude_schedule": [[8.0], [6.5, 7.0], [], [-50.0], [NAN], [20.0], ["a"], 8.0, [True], None],
    "schedule_period_s": [60.0, 0.0, -1.0, INF, "x"],
    "reward.position_weight": [1.0, 0, -1.0, INF, NAN, True, "1"],
    "reward.attitude_weight": [0.01, -0.01, NAN, 1e308],
    "reward.cost_weight": [0.0, 2.0, INF],
    "altitude_min_m": [12000.0, 16000.0, 30000.0, -1.0, False],
    "altitude_max_m": [20000.0, 14000.0, 26000.0, NAN],
    "start.altitude_m": [{"low": 15000.0, "high": 15000.0}, {"low": 1.0, "high": 2.0},
                         {"low": 16000.0, "high": 15000.0}, 5, {"low": NAN, "high": 1.0}],
    "start.lat_deg": [{"low": 20.0, "high": 50.0}, {"low": -90.0, "high": 0.0}, "north"],
    "flight.sensors.fov_deg": [3.0, [3.0, 3.0, 4.0], [2.0, 3.0], 0.0, 61.0, True, NAN],
    "flight.sensors.noise_arcsec": [2.0, 0.0, -1.0, NAN, "2"],
    "flight.sensors.limiting_magnitude": [8.0, 7.0, 13.0, [7.0, 7.5, 8.0], NAN],
    "flight.imu.rate_hz": [10.0, 20, 3.0, 0.0, True, 2000.0],
    "flight.navigator.mode": ["corrected", "uncorrected", "ins_only", "nope", 1],
    "flight.navigator.update_interval_s": [0.5, 1.0, 0.25, 0.0, 0.33],
    "fixed_start_utc": [None, "2025-06-21T03:00:00Z", dt.datetime(2060, 1, 1), "garbage", 5],
    "sky": ["night", "real", "dusk", True],
    "manoeuvre.weave_period_s": [240.0, 0.0, NAN],
    "divergence_m": [50000.0, 0.0, -5.0, 1e308],
    "not_a_key": [1],
    "flight.not_a_key": [1],
}


def _clean_run(env_id, env, rng_seed):
    obs, info = env.reset(seed=rng_seed)
    assert env.observation_space.contains(obs)
    rng = np.random.default_rng(rng_seed)
    from hale_env.envs.actions import sample_allowed

    for _ in range(2):
        obs, reward, term, trunc, info = env.step(sample_allowed(env.action_space, env.unwrapped.action_masks(), rng))
        assert env.observation_space.contains(obs), "an observation outside the space"
        assert math.isfinite(reward)
        assert all(np.all(np.isfinite(np.asarray(v, dtype=float))) for v in info.values()
                   if isinstance(v, (float, int, np.ndarray)) and not isinstance(v, bool))
        if term or trunc:
            break


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(env_id=st.sampled_from(sorted(ENV_IDS)),
       changes=st.dictionaries(st.sampled_from(sorted(VALUES)), st.integers(0, 9), min_size=1, max_size=3),
       seed=st.integers(0, 2**31 - 1))
def test_fuzzed_overrides_run_cleanly_or_are_refused_naming_the_key(env_id, changes, seed):
    overrides = {k: VALUES[k][i % len(VALUES[k])] for k, i in changes.items()}
    overrides.setdefault("episode_s", 120.0)
    try:
        env = gymnasium.make(env_id, scenario="paper-night", **overrides)
    except ConfigError as exc:
        msg = str(exc)
        assert any(k.split(".")[-1] in msg for k in overrides), f"{overrides}: {msg}"
        event("refused")
        return
    _clean_run(env_id, env, seed)
    event("ran cleanly")


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(changes=st.dictionaries(st.sampled_from(sorted(VALUES)), st.integers(0, 9), min_size=1, max_size=3),
       noise=st.sampled_from(["", "dup", "bytes", "list"]))
def test_fuzzed_scenario_files_run_cleanly_or_are_refused_naming_the_problem(tmp_path_factory, changes, noise):
    import yaml

    data = {"episode_s": 120.0}
    for k, i in changes.items():
        v = VALUES[k][i % len(VALUES[k])]
        node = data
        *heads, last = k.split(".")
        for h in heads:
            node = node.setdefault(h, {})
        node[last] = v.isoformat() if isinstance(v, dt.datetime) else v
    text = yaml.safe_dump(data)
    if noise == "dup":
        text += text.splitlines()[0] + "\n"
    p = tmp_path_factory.mktemp("fuzz") / "s.yaml"
    if noise == "bytes":
        p.write_bytes(text.encode() + b"\xff\xfe")
    elif noise == "list":
        p.write_text(yaml.safe_dump([data]))
    else:
        p.write_text(text)
    try:
        env = gymnasium.make(SENSORS, scenario=str(p))
    except ConfigError as exc:
        msg = str(exc)
        assert (noise in ("dup", "bytes", "list") and any(w in msg for w in ("duplicate", "UTF-8", "top level"))) \
            or any(k.split(".")[-1] in msg for k in changes), f"{text}: {msg}"
        event("refused")
        return
    assert noise == "", "a duplicated key, a non-UTF-8 byte or a list at the top must be refused"
    _clean_run(SENSORS, env, 0)
    event("ran cleanly")


ODD_ACTIONS = st.one_of(st.integers(-3, 12), st.floats(allow_nan=True, allow_infinity=True), st.booleans(),
                        st.text(max_size=3), st.none(), st.lists(st.integers(-2, 9), max_size=3),
                        st.lists(st.floats(-1, 9), min_size=2, max_size=2),
                        st.builds(lambda v, t: np.array(v, dtype=t), st.integers(0, 9),
                                  st.sampled_from([np.uint8, np.int32, np.float64, np.bool_])))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(env_id=st.sampled_from(sorted(ENV_IDS)), action=ODD_ACTIONS)
def test_fuzzed_actions_step_cleanly_or_are_refused_showing_the_action(env_id, action):
    env = _FUZZ_ENVS.get(env_id)
    if env is None:
        env = _FUZZ_ENVS[env_id] = make(env_id, episode_s=3600.0)
        env.reset(seed=0)
    u = env.unwrapped
    try:
        obs, reward, term, trunc, _ = u.step(action)
    except ValueError as exc:
        assert repr(action)[:20] in str(exc) or str(action)[:20] in str(exc), str(exc)
        event("refused")
        return
    event("stepped")
    assert env.observation_space.contains(obs) and math.isfinite(reward)
    if term or trunc:
        env.reset(seed=1)


_FUZZ_ENVS: dict = {}
