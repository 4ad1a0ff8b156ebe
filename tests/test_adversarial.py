"""Configurations and episode ends under an adversarial user: nothing hangs, nothing is read as
something else, nothing non-finite gets through, and nothing runs that was not asked. Every
refusal is the project's ConfigError (or the environment's own error after an episode's end),
short, and names the file or the key.

The inputs are small: a refusal must come from the reader's rules (no anchors, a bounded depth,
numbers that are numbers), never from a timeout."""

import datetime as dt
import math
import subprocess
import sys

import gymnasium
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hale_env  # noqa: F401  (registers the ids)
from hale_env.config import MAX_YAML_DEPTH, ConfigError, check_finite, parse_yaml_value, read_yaml_mapping
from hale_env.envs import NAV_IDS as ENV_IDS  # the StarNav ids: StarTrack-v0's contract is tests/test_star_track.py
from hale_env.scenario import REWARD_WEIGHT_MAX, RewardConfig, ScenarioConfig, check_override_key, load_scenario
from hale_env.sim.imu import IMUConfig

SENSORS, MANOEUVRE, JOINT = "hale_env/StarNav-v0", "hale_env/StarNavManoeuvre-v0", "hale_env/StarNavJoint-v0"
SHORT = 500  # a refusal's message is at most this long, whatever the size of the input


def refused(call, *names, exc_type=ConfigError) -> str:
    """The message of the error ``call()`` raises: of ``exc_type``, short, naming every name."""
    with pytest.raises(exc_type) as info:
        call()
    msg = str(info.value)
    assert len(msg) < SHORT, f"{len(msg)} characters: {msg[:300]}..."
    for name in names:
        assert name in msg, f"{name!r} not in {msg!r}"
    return msg


def scenario_file(tmp_path, text: str, name: str = "s.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def laughs(levels: int) -> str:
    """The "billion laughs": each level an anchored list of nine aliases of the one before (nine to
    the ``levels`` strings once expanded); the last level is the value of ``episode_s``."""
    lines = ['l0: &l0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for k in range(1, levels):
        lines.append(f"l{k}: &l{k} [" + ", ".join([f"*l{k - 1}"] * 9) + "]")
    lines.append(f"episode_s: *l{levels - 1}")
    return "\n".join(lines) + "\n"


# --- the YAML reader ----------------------------------------------------------------------------------


def test_the_billion_laughs_in_a_scenario_file_is_refused_at_its_first_anchor(tmp_path):
    """Four levels (6561 strings once expanded): the old reader expanded them and the error quoted
    the whole expansion; anchors are refused before anything expands."""
    p = scenario_file(tmp_path, laughs(4), "laughs.yaml")
    refused(lambda: load_scenario(p), str(p), "line 1", "anchor")


LAUGHS_VALUE = "[&a [lol, lol, lol, lol, lol, lol, lol, lol, lol], &b [*a, *a, *a, *a, *a, *a, *a, *a, *a], " \
               "[*b, *b, *b, *b, *b, *b, *b, *b, *b]]"  # one line, as an --override VALUE


def test_the_billion_laughs_in_an_override_value_is_refused():
    refused(lambda: parse_yaml_value(LAUGHS_VALUE, "--override episode_s"), "--override episode_s", "anchor")
    refused(lambda: parse_yaml_value("*a", "--override episode_s"), "--override episode_s", "alias")
    refused(lambda: parse_yaml_value(laughs(3), "--override x"), "--override x", "anchor")


def test_no_committed_config_uses_an_anchor_the_reader_refuses():
    """The reader refuses anchors and aliases; the project's own files (but rl-zoo3.yaml, read by
    rl-zoo3's own loader) read with it."""
    from hale_env.config import CONFIG_DIR

    files = sorted(p for p in CONFIG_DIR.rglob("*.yaml") if p.name != "rl-zoo3.yaml")
    assert len(files) >= 15
    for p in files:
        assert isinstance(read_yaml_mapping(p), dict)


@pytest.mark.parametrize("depth", [MAX_YAML_DEPTH + 1, 1000, 20000])
def test_deep_nesting_is_refused_by_name_before_the_recursion_limit(tmp_path, depth):
    p = scenario_file(tmp_path, "episode_s: " + "[" * depth + "]" * depth + "\n")
    refused(lambda: load_scenario(p), str(p), "episode_s", "deep")
    refused(lambda: parse_yaml_value("{a: " * depth + "1" + "}" * depth, "--override a"), "--override a", "deep")


def test_nesting_up_to_the_bound_is_read():
    assert parse_yaml_value("[" * MAX_YAML_DEPTH + "]" * MAX_YAML_DEPTH, "v") is not None


@pytest.mark.parametrize("text", ["? [a, b]\n: 1\n", "? {a: 1}\n: 1\n", "start:\n  ? [low, high]\n  : 1\n"])
def test_a_list_or_a_mapping_as_a_key_is_refused(tmp_path, text):
    p = scenario_file(tmp_path, text)
    refused(lambda: load_scenario(p), str(p), "key")


@pytest.mark.parametrize("value, key", [
    ("2025-13-01", "start.date_first"), ("2025-02-30", "start.date_first"), ("0", "start.date_first"),
    ("20250621", "start.date_first"), ("2025", "start.date_first"), ("2025-06-21T03:00:00", "start.date_first"),
    ("-1.5", "start.date_first"), ("yes", "start.date_first"),
])
def test_a_bad_date_or_a_number_as_a_date_is_refused_naming_file_and_key(tmp_path, value, key):
    p = scenario_file(tmp_path, f"start:\n  date_first: {value}\n  date_last: 2025-12-31\n")
    refused(lambda: load_scenario(p), str(p), key)


@pytest.mark.parametrize("value", ["0", "1742472000", "2025-03-20T25:00:00Z", "2025-03-20T12:00:00 UTC", "noon"])
def test_a_bad_start_instant_or_a_number_as_one_is_refused(tmp_path, value):
    p = scenario_file(tmp_path, f"fixed_start_utc: {value}\n")
    refused(lambda: load_scenario(p), str(p), "fixed_start_utc")


def test_dates_written_as_dates_still_read_as_dates(tmp_path):
    p = scenario_file(tmp_path, "start:\n  date_first: 2025-06-21\n  date_last: 2025-06-22\n"
                                "fixed_start_utc: 2025-03-20T12:00:00Z\n")
    sc = load_scenario(p)
    assert (sc.start.date_first, sc.start.date_last) == (dt.date(2025, 6, 21), dt.date(2025, 6, 22))
    assert sc.fixed_start_utc == dt.datetime(2025, 3, 20, 12, tzinfo=dt.timezone.utc)
    assert load_scenario("paper-night").fixed_start_utc == dt.datetime(2025, 3, 20, 12, tzinfo=dt.timezone.utc)
    # the Python API: date objects, and the same text
    by_object = load_scenario("paper-night", **{"start.date_first": dt.date(2025, 2, 1)})
    assert by_object.start.date_first == dt.date(2025, 2, 1)
    assert load_scenario("paper-night", **{"start.date_first": "2025-02-01"}).start.date_first == dt.date(2025, 2, 1)
    refused(lambda: load_scenario("paper-night", **{"start.date_first": 0}), "start.date_first")


@pytest.mark.parametrize("key, value", [
    ("episode_s", "4:00"), ("decision_interval_s", "1:00"), ("divergence_m", "50:00:00"),
    ("decision_interval_s", "030"),
    ("schedule_period_s", "1:0:0"), ("episode_s", "!!float 4:00"), ("max_active_sensors", "!!int 0o2"),
])
def test_sexagesimal_and_octal_numbers_are_not_read_as_numbers(tmp_path, key, value):
    """YAML 1.1 reads ``4:00`` as 240 and ``030`` as 24: both are refused where a number is meant."""
    p = scenario_file(tmp_path, f"{key}: {value}\n")
    refused(lambda: load_scenario(p), str(p), key)


def test_text_that_looks_like_base_60_stays_text_where_text_is_meant():
    assert parse_yaml_value("4:00", "v") == "4:00" and parse_yaml_value("2025-06-21", "v") == "2025-06-21"
    assert parse_yaml_value("{description: 4:00}", "v") == {"description": "4:00"}
    assert load_scenario("paper-night", description="4:00").description == "4:00"


def test_numbers_read_as_numbers():
    """What the configs write reads as before (decimal ints and floats, .inf and .nan as floats for
    the model to refuse by name, booleans), and 1e-4 (YAML 1.2's float) is a float too."""
    cases = {"12": 12, "-3": -3, "0": 0, "0x10": 16, "1_000": 1000, "3.0e-4": 3.0e-4, "1.": 1.0, ".5": 0.5,
             "-2.5": -2.5, "1e-4": 1e-4, "2E+3": 2000.0, "true": True, "no": False, "~": None, "null": None}
    for text, want in cases.items():
        got = parse_yaml_value(text, "v")
        assert got == want and type(got) is type(want), (text, got)
    assert parse_yaml_value(".inf", "v") == math.inf and math.isnan(parse_yaml_value(".nan", "v"))


@pytest.mark.parametrize("text, match", [
    ("a: 1\na: 2\n", "duplicate key 'a'"), ("a: [1\n", "not valid YAML"), ("a: !!binary aGVsbG8=\n", "binary"),
    ("a: !!set {x, y}\n", "set"), ("a: !!timestamp 2025-01-01\n", "timestamp"),
    ("a: !!python/name:os.system\n", "YAML"),
    ("a: 1" + "0" * 5000 + "\n", "digits"),
])
def test_other_malformed_files_are_refused_naming_the_file(tmp_path, text, match):
    p = scenario_file(tmp_path, text)
    refused(lambda: read_yaml_mapping(p), str(p), match)


def test_a_file_larger_than_any_configuration_is_refused_before_it_is_parsed(tmp_path):
    p = scenario_file(tmp_path, "description: " + "x" * 2_000_000 + "\n")
    refused(lambda: read_yaml_mapping(p), str(p), "more than any configuration")
    refused(lambda: parse_yaml_value("x" * 2_000_000, "--override a"), "--override a", "more than any configuration")


def test_a_validation_error_quotes_a_short_excerpt_of_a_long_input():
    huge = list(range(100_000))
    refused(lambda: load_scenario("paper-night", episode_s=huge), "episode_s")
    refused(lambda: load_scenario("paper-night", episode_s="x" * 100_000), "episode_s")
    refused(lambda: load_scenario("paper-night", magnitude_schedule=["x"] * 10_000), "magnitude_schedule")
    refused(lambda: load_scenario("paper-night", **{"a" * 10_000: 1}), "unknown key")


YAML_KEYS = ("episode_s", "decision_interval_s", "divergence_m", "schedule_period_s", "max_active_sensors")


@settings(max_examples=60, deadline=None)
@given(key=st.sampled_from(YAML_KEYS), hours=st.integers(0, 99), minutes=st.integers(0, 59),
       seconds=st.none() | st.integers(0, 59))
def test_fuzzed_base_60_numbers_are_refused_naming_the_key(key, hours, minutes, seconds):
    text = f"{hours}:{minutes:02d}" + ("" if seconds is None else f":{seconds:02d}")
    value = parse_yaml_value(text, "v")
    assert value == text
    refused(lambda: ScenarioConfig.from_dict({key: value}, source="s.yaml"), "s.yaml", key)


@settings(max_examples=60, deadline=None)
@given(anchor=st.from_regex(r"[a-z]{1,8}", fullmatch=True), where=st.sampled_from(YAML_KEYS),
       copies=st.integers(1, 20), form=st.sampled_from(["list", "map", "scalar"]))
def test_fuzzed_anchors_and_aliases_are_refused_wherever_they_are(anchor, where, copies, form):
    value = {"list": f"&{anchor} [1, 2]", "map": f"&{anchor} {{k: 1}}", "scalar": f"&{anchor} 1"}[form]
    text = f"{where}: {value}\n" + "".join(f"k{i}: *{anchor}\n" for i in range(copies))
    refused(lambda: parse_yaml_value(text, "--scenario f.yaml"), "--scenario f.yaml", anchor)


@settings(max_examples=25, deadline=None)
@given(depth=st.integers(MAX_YAML_DEPTH + 1, 5000), kind=st.sampled_from("[{"))
def test_fuzzed_deep_nesting_is_refused(depth, kind):
    text = ("[" * depth + "]" * depth) if kind == "[" else ("{a: " * depth + "1" + "}" * depth)
    refused(lambda: parse_yaml_value(text, "f.yaml"), "f.yaml", "deep")


@settings(max_examples=60, deadline=None)
@given(day=st.dates(dt.date(1900, 1, 1), dt.date(2049, 12, 31)))
def test_fuzzed_dates_read_as_the_date_they_write(day):
    value = parse_yaml_value(day.isoformat(), "v")
    sc = ScenarioConfig.from_dict({"start": {"date_first": value, "date_last": "2049-12-31"}})
    assert sc.start.date_first == day


@settings(max_examples=60, deadline=None)
@given(value=st.integers(-10**12, 10**12) | st.floats(allow_nan=True, allow_infinity=True),
       key=st.sampled_from(["date_first", "date_last"]))
def test_fuzzed_numbers_are_not_dates(value, key):
    refused(lambda: ScenarioConfig.from_dict({"start": {key: value}}, source="s.yaml"), "s.yaml", f"start.{key}")


# --- finite and bounded numbers -----------------------------------------------------------------------

WEIGHTS = ("position_weight", "attitude_weight", "cost_weight", "route_weight", "power_weight")


@pytest.mark.parametrize("weight", WEIGHTS)
@pytest.mark.parametrize("value", [1e308, 1e7, -1e308, math.inf, -math.inf, math.nan])
def test_a_reward_weight_outside_its_bound_or_not_finite_is_refused(weight, value):
    overrides = {f"reward.{weight}": value}
    if weight == "route_weight":
        overrides["route.corridor_km"] = 5.0
    refused(lambda: load_scenario("paper-night", **overrides), f"reward.{weight}")


def test_the_override_of_the_issue_is_refused_in_its_cli_spelling():
    value = parse_yaml_value("1e308", "--override reward.attitude_weight")
    assert value == 1e308
    refused(lambda: load_scenario("paper-night", **{"reward.attitude_weight": value}), "reward.attitude_weight")


def test_the_weights_bound_keeps_the_longest_episodes_return_finite_in_float32():
    """The derivation of RewardConfig's bound, from the configuration's own bounds: with every
    weight at its largest and every quantity of an interval at its largest, the return of the
    longest episode (7 days of 1 ms decisions) stays far inside float32 (the learners' buffers)."""
    f = ScenarioConfig.model_fields
    episode_max = next(m.le for m in f["episode_s"].metadata if hasattr(m, "le"))
    interval_max = next(m.le for m in f["decision_interval_s"].metadata if hasattr(m, "le"))
    imu_rate_max = next(m.le for m in IMUConfig.model_fields["rate_hz"].metadata if hasattr(m, "le"))
    steps = episode_max * imu_rate_max  # a decision is a whole number of IMU samples
    divergence_max = next(m.le for m in f["divergence_m"].metadata if hasattr(m, "le"))
    error_km = divergence_max / 1000.0
    attitude_arcsec = math.sqrt(3.0) * 180.0 * 3600.0  # each Euler-angle error within +-180 deg
    power = 3 * interval_max  # sensor-seconds
    cost = 3 * 3 + 1 + power  # sun, moon, horizon (3 sensors each), route, power
    per_step = REWARD_WEIGHT_MAX * (error_km + attitude_arcsec + cost + 1 + power)
    for name in WEIGHTS:
        assert next(m.le for m in RewardConfig.model_fields[name].metadata if hasattr(m, "le")) == REWARD_WEIGHT_MAX
    assert steps * per_step < 1e-10 * float(np.finfo(np.float32).max)


@settings(max_examples=80, deadline=None)
@given(weight=st.sampled_from(WEIGHTS), value=st.floats(allow_nan=True, allow_infinity=True) | st.integers()
       | st.booleans() | st.text(max_size=5))
def test_fuzzed_weights_are_inside_their_bound_or_refused_naming_the_key(weight, value):
    try:
        w = RewardConfig.from_dict({weight: value}, source="reward")
    except ConfigError as exc:
        assert weight in str(exc) and len(str(exc)) < SHORT
        return
    got = getattr(w, weight)
    assert math.isfinite(got) and 0.0 <= got <= REWARD_WEIGHT_MAX


@pytest.mark.parametrize("overrides, key", [
    ({"divergence_m": 1e308}, "divergence_m"), ({"schedule_period_s": 1e308}, "schedule_period_s"),
    ({"route": [{"duration_s": 1e308}]}, "route.legs.0.duration_s"),
    ({"flight.imu.gyro.bias_instability_deg_per_h": 0.1, "flight.imu.gyro.bias_correlation_time_s": 1e300},
     "bias_correlation_time_s"),
    ({"flight.imu.accel.bias_instability_ug": 1.0, "flight.imu.accel.bias_correlation_time_s": 5e-324},
     "bias_correlation_time_s"),
])
def test_other_unbounded_numbers_are_bounded(overrides, key):
    refused(lambda: load_scenario("paper-night", **overrides), key)


def test_check_finite_names_every_non_finite_number_in_a_hyperparameter_mapping(tmp_path):
    p = scenario_file(tmp_path, "default:\n  learning_rate: .inf\n  normalize: {clip_obs: .nan}\n  gamma: 0.99\n",
                      "ppo.yaml")
    data = read_yaml_mapping(p)
    msg = refused(lambda: check_finite(data, str(p)), str(p), "default.learning_rate", "default.normalize.clip_obs")
    assert "gamma" not in msg
    check_finite({"default": {"learning_rate": 3e-4, "net_arch": [64, 64], "policy": "MlpPolicy", "x": None}}, "c")


def test_the_hyperparameter_check_refuses_an_infinite_learning_rate(tmp_path):
    """configs/agents/*.yaml: ``learning_rate: .inf`` passed ``a number > 0``."""
    from agents.sb3.hyperparameters import load_hyperparameters

    p = scenario_file(tmp_path, "default:\n  learning_rate: .inf\n", "ppo.yaml")
    refused(lambda: load_hyperparameters("ppo", SENSORS, p), "learning_rate")


# --- the reward checked each step ---------------------------------------------------------------------


@pytest.mark.parametrize("vector", [False, True])
def test_a_reward_that_is_not_finite_is_an_error_naming_the_flight(vector):
    """A weight past its bound cannot be configured, but a config that skipped validation
    (pydantic's ``model_copy(update=...)`` does not validate) can carry one: its reward of -inf is
    refused by the step instead of returned (before: -inf, and the episode ended as diverged)."""
    sc = load_scenario("paper-night", episode_s=180.0)
    bad = sc.model_copy(update={"reward": sc.reward.model_copy(update={"attitude_weight": math.inf})})
    if vector:
        env = gymnasium.make_vec(SENSORS, num_envs=2, vectorization_mode="vector_entry_point", scenario=bad)
        env.reset(seed=0)
        refused(lambda: env.step(np.array([0, 1])), "reward", "flight 0", "attitude_weight=inf",
                exc_type=FloatingPointError)
    else:
        env = gymnasium.make(SENSORS, scenario=bad)
        env.reset(seed=0)
        refused(lambda: env.step(0), "reward", "flight 0", "attitude_weight=inf", exc_type=FloatingPointError)


# --- episode ends and keys that are not scenario keys -----------------------------------------------


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_a_step_after_a_time_limits_truncation_is_refused_like_one_after_the_envs_own(env_id):
    env = gymnasium.make(env_id, max_episode_steps=2, episode_s=600.0)
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, dtype=np.int64) if env.action_space.shape else 0
    assert env.step(action)[3] is False
    *_, truncated, _ = env.step(action)
    assert truncated
    with pytest.raises(RuntimeError, match="episode has ended") as through_limit:
        env.step(action)
    env.reset(seed=1)
    env.step(action)  # a new episode steps again
    own = gymnasium.make(env_id, episode_s=120.0)  # the env's own truncation after 2 steps
    own.reset(seed=0)
    own.step(action)
    assert own.step(action)[3]
    with pytest.raises(RuntimeError) as by_env:
        own.step(action)
    assert str(by_env.value) == str(through_limit.value)


def test_a_time_limit_longer_than_the_episode_leaves_the_envs_own_end():
    env = gymnasium.make(SENSORS, max_episode_steps=50, episode_s=120.0)
    env.reset(seed=0)
    env.step(0)
    assert env.step(0)[3]
    with pytest.raises(RuntimeError, match="episode has ended"):
        env.step(0)


@pytest.mark.parametrize("env_id", [SENSORS, JOINT])
def test_make_vec_honours_max_episode_steps_as_the_single_env_under_a_time_limit_does(env_id):
    """K steps, then truncated, then (next-step autoreset) a new episode: env i flies what a
    single env made with the same max_episode_steps and seed s + i flies."""
    K = 2
    venv = gymnasium.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", max_episode_steps=K,
                              episode_s=600.0)
    singles = [gymnasium.make(env_id, max_episode_steps=K, episode_s=600.0) for _ in range(2)]
    obs, _ = venv.reset(seed=10)
    for i, s in enumerate(singles):
        o, _ = s.reset(seed=10 + i)
        assert np.array_equal(o, obs[i])
    actions = np.zeros((2, *venv.single_action_space.shape), dtype=np.int64)
    for k in range(K):
        obs, rewards, term, trunc, _ = venv.step(actions)
        for i, s in enumerate(singles):
            o, r, te, tr, _ = s.step(actions[i] if actions.ndim > 1 else int(actions[i]))
            assert np.array_equal(o, obs[i]) and r == rewards[i] and (te, tr) == (term[i], trunc[i])
    assert trunc.all() and not term.any()
    obs, rewards, term, trunc, _ = venv.step(actions)  # the autoreset step
    assert not trunc.any() and np.all(rewards == 0.0)
    assert np.all(venv.unwrapped.core.steps == 0)


@pytest.mark.parametrize("bad", [0, -5, 2.5, True, "2"])
def test_make_vec_refuses_a_max_episode_steps_that_is_not_a_positive_integer(bad):
    refused(lambda: gymnasium.make_vec(SENSORS, num_envs=1, vectorization_mode="vector_entry_point",
                                       max_episode_steps=bad, episode_s=120.0), "max_episode_steps",
            exc_type=ValueError)


@pytest.mark.parametrize("env_id, family", [(SENSORS, "joint"), (MANOEUVRE, "sensors"), (JOINT, "joint")])
def test_action_family_given_to_an_id_that_fixes_it_is_refused_by_name(env_id, family):
    refused(lambda: gymnasium.make(env_id, action_family=family), "action_family", env_id)
    refused(lambda: gymnasium.make_vec(env_id, num_envs=1, vectorization_mode="vector_entry_point",
                                       action_family=family), "action_family", env_id)


@pytest.mark.parametrize("key, why", [
    ("action_family", "environment id"), ("max_episode_steps", "gymnasium.make"), ("render_mode", "gymnasium.make"),
    ("scenario", "--scenario"), ("num_envs", "not a scenario key"), ("nope.deeper", "not a scenario key"),
    ("", "not a scenario key"),
])
def test_an_override_key_that_is_not_a_scenario_key_is_refused_saying_why(key, why):
    refused(lambda: check_override_key(key), repr(key.split(".")[0]), why)


def test_scenario_keys_pass_the_override_key_check():
    for key in ("episode_s", "flight.imu.preset", "reward.attitude_weight", "start.date_first",
                *ScenarioConfig.model_fields):
        check_override_key(key)


# --- the command line ---------------------------------------------------------------------------------


@pytest.mark.parametrize("override, names", [
    pytest.param("action_family=joint", ("action_family",), id="action_family"),
    pytest.param("episode_s=" + LAUGHS_VALUE, ("episode_s", "anchor"), id="laughs"),
    pytest.param("episode_s=" + "[" * 5000, ("episode_s", "deep"), id="deep"),
    pytest.param("episode_s=4:00", ("episode_s",), id="base-60"),
    pytest.param("reward.attitude_weight=1e308", ("reward.attitude_weight",), id="weight"),
    pytest.param("start.date_first=0", ("start.date_first",), id="date"),
    pytest.param("max_episode_steps=2", ("max_episode_steps",), id="make-argument"),
])
def test_the_cli_refuses_a_bad_override_in_one_short_line(tmp_path, override, names):
    out = subprocess.run([sys.executable, "-m", "hale_env", "evaluate", "--env", SENSORS, "--scenario", "paper-night",
                          "--policies", "fixed", "--episodes", "1", "--no-plot", "--no-progress",
                          "--out", str(tmp_path), "--override", override],
                         capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert out.returncode == 2, out.stderr[-2000:]
    err = out.stderr.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in out.stderr, out.stderr[-2000:]
    assert len(err[0]) < SHORT + 100 and all(n in err[0] for n in names), err[0]
