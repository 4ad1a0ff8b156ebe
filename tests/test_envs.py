"""The Gymnasium environments honour the environment contract of docs/architecture.md."""

import subprocess
import sys
import warnings

import gymnasium
from gymnasium.utils.env_checker import check_env as gym_check_env
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import hale_env  # noqa: F401  (registers the ids)
from hale_env.config import ConfigError
from hale_env.envs import NAV_IDS as ENV_IDS  # the StarNav ids: StarTrack-v0's contract is tests/test_star_track.py
from hale_env.envs.star_nav import MANOEUVRES, N_OBS, OBSERVATION_LAYOUT, StarNavEnv, sensor_sets
from hale_env.scenario import load_scenario

SCENARIOS = ("paper-night", "day-cruise", "day-cruise-south", "day-random", "dawn-24h")
SHORT = {"episode_s": 600.0}  # ten decisions, for the tests that run whole episodes


def make(env_id, scenario, **kw):
    return gymnasium.make(env_id, scenario=scenario, **kw)


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_both_env_checkers_pass_without_a_warning(env_id, scenario):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = make(env_id, scenario, **SHORT)
        gym_check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=True)
        env.close()


def test_ids_register_in_a_fresh_process():
    code = ("import gymnasium; env = gymnasium.make('hale_env:hale_env/StarNav-v0', episode_s=120.0); "
            "obs, info = env.reset(seed=0); assert obs.shape == (%d,); print('ok')" % N_OBS)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and "ok" in out.stdout, out.stderr[-2000:]


def test_async_vector_env_runs_and_same_seed_same_everything():
    kw = dict(num_envs=4, vectorization_mode="async", scenario="day-cruise", episode_s=300.0)
    runs = []
    for _ in range(2):
        envs = gymnasium.make_vec("hale_env/StarNav-v0", **kw)
        obs, _ = envs.reset(seed=11)
        trace = [obs]
        rng = np.random.default_rng(0)
        for _ in range(5):
            obs, rew, term, trunc, info = envs.step(rng.integers(0, envs.single_action_space.n, size=4))
            trace += [obs, rew, term, trunc, info["horizontal_error_m"], info["cost"]]
        envs.close()
        runs.append(trace)
    for a, b in zip(*runs):
        assert np.array_equal(a, b), "same seed and actions must give identical results"
    assert not np.array_equal(runs[0][0][0], runs[0][0][1]), "the four sub-environments must differ"


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_same_seed_same_actions_same_results(env_id):
    traces = []
    for _ in range(2):
        env = make(env_id, "day-cruise", **SHORT)
        obs, info = env.reset(seed=3)
        env.action_space.seed(5)
        trace = [obs, info["start_utc"]]
        done = False
        while not done:
            mask = env.unwrapped.action_masks()
            action = env.action_space.sample(mask=_sample_mask(env, mask))
            obs, r, term, trunc, info = env.step(action)
            trace += [obs, r, term, trunc] + [np.asarray(v) for k, v in sorted(info.items())]
            done = term or trunc
        traces.append(trace)
        env.close()
    assert len(traces[0]) == len(traces[1])
    for a, b in zip(*traces):
        assert np.array_equal(np.asarray(a), np.asarray(b)), "not bit-identical"


def _sample_mask(env, mask):
    space = env.action_space
    if isinstance(space, gymnasium.spaces.Discrete):
        return mask.astype(np.int8)
    n0 = space.nvec[0]
    return (mask[:n0].astype(np.int8), mask[n0:].astype(np.int8))


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(env_id=st.sampled_from(sorted(ENV_IDS)), scenario=st.sampled_from(SCENARIOS), seed=st.integers(0, 2**31 - 1))
def test_random_masked_actions_keep_observations_finite_and_inside_the_space(env_id, scenario, seed):
    env = make(env_id, scenario, **SHORT)
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    assert env.observation_space.contains(obs)
    done, steps = False, 0
    while not done:
        mask = env.unwrapped.action_masks()
        assert mask.any()
        action = env.action_space.sample(mask=_sample_mask(env, mask))
        obs, reward, term, trunc, info = env.step(action)
        steps += 1
        bad = [OBSERVATION_LAYOUT[k][0] for k in np.flatnonzero(~((obs >= env.observation_space.low) & (obs <= env.observation_space.high)))]
        assert not bad, f"observation elements outside the space: {bad}"
        assert np.isfinite(reward) and isinstance(reward, float)
        assert isinstance(term, bool) and isinstance(trunc, bool)
        assert info["cost"] >= 0.0
        done = term or trunc
    assert trunc and steps == 10, "a short episode ends by truncation at its length, never after one step"
    env.close()


@pytest.mark.parametrize("env_id, bad, match", [
    ("hale_env/StarNav-v0", 99, "outside the action space"), ("hale_env/StarNav-v0", -1, "outside the action space"),
    ("hale_env/StarNav-v0", 1.5, "1.5 .float. is not an integer"),
    ("hale_env/StarNavManoeuvre-v0", 6, "outside the action space"),
    ("hale_env/StarNavJoint-v0", [0, 9], "outside the action space"),
    ("hale_env/StarNavJoint-v0", [0], "outside the action space")])
def test_an_action_outside_the_space_is_a_clear_error(env_id, bad, match):
    env = make(env_id, "paper-night", **SHORT)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.unwrapped.step(bad)


def _sun_on_sensor(env, j):
    """Replace the sky of the episode by a fixed sun on sensor j's boresight (from the truth)."""
    from hale_env import rotation as rot
    from hale_env.sim.trajectory import S_EULER, S_POS
    from hale_env.sky.ephemeris import Ephemeris

    u = env.unwrapped
    f = u.flight
    lat, lon = f.truth[S_POS], f.truth[S_POS + 1]
    C_i_b = rot.C_i_b_from_relative(rot.C_n_b_from_euler(*f.truth[S_EULER:S_EULER + 3]), f.A0, lat, lon)
    bore_i = u._sensors.boresights_b()[j] @ C_i_b
    e = u.ephemeris.whole()  # the flight's streamed sun and moon as one table, to change
    n = e.t_s.size
    fake = Ephemeris(start_utc=e.start_utc, step_s=e.step_s, t_s=e.t_s, sun_i=np.tile(bore_i, (n, 1)),
                     moon_r_i=e.moon_r_i, moon_illuminated_fraction=e.moon_illuminated_fraction, A0=e.A0)
    u.ephemeris = fake
    f.ephemeris = fake  # the flight's truth flies under it too


def test_a_sensor_pointed_at_the_sun_sees_no_stars_is_masked_and_costs():
    env = make("hale_env/StarNav-v0", "day-cruise", **SHORT)
    env.reset(seed=1)
    _sun_on_sensor(env, 0)
    u = env.unwrapped
    sets = u.sensor_sets
    mask = u.action_masks()
    for k, s in enumerate(sets):
        assert mask[k] == (not s[0]), f"set {s}: mask {mask[k]}"
    with_I = sets.index((True, True, False))
    obs, reward, term, trunc, info = env.step(with_I)
    assert info["stars_per_sensor"][0] == 0.0, "sensor I looked into the sun and still saw stars"
    assert info["in_sun"][0] and info["cost_sun"] > 0.9 and info["cost"] >= info["cost_sun"]
    assert not info["in_sun"][1], "sensor II is 109 deg from sensor I: it is not in the sun's zone"
    without_I = sets.index((False, True, True))
    *_, info = env.step(without_I)
    assert info["cost_sun"] == 0.0


def test_manoeuvres_turn_and_climb_the_truth():
    env = make("hale_env/StarNavManoeuvre-v0", "paper-night", **SHORT)
    env.reset(seed=0)
    u = env.unwrapped
    from hale_env.sim.trajectory import S_EULER, S_POS

    psi0, h0 = u.flight.truth[S_EULER], u.flight.truth[S_POS + 2]
    for _ in range(3):
        env.step(MANOEUVRES.index("offset_right"))
    assert np.degrees(u.flight.truth[S_EULER] - psi0) == pytest.approx(30.0, abs=1.0)
    for _ in range(5):
        env.step(MANOEUVRES.index("climb"))
    assert u.flight.truth[S_POS + 2] - h0 > 400.0
    assert abs(np.degrees(u.flight.truth[S_EULER + 2])) <= 10.0 + 1e-9  # bank inside the envelope


def test_the_observation_layout_is_documented_element_by_element():
    doc = StarNavEnv.__doc__
    assert len(OBSERVATION_LAYOUT) == N_OBS
    for name, *_ in OBSERVATION_LAYOUT:
        assert name in doc, f"{name} missing from the docstring"
    for section in ("Description", "Action Space", "Observation Space", "Rewards", "Starting State",
                    "Episode End", "Arguments", "Version History"):
        assert section in doc


def test_sensor_sets_respect_the_budget():
    assert sensor_sets(2) == [(True, False, False), (False, True, False), (False, False, True),
                              (True, True, False), (True, False, True), (False, True, True)]
    assert len(sensor_sets(3)) == 7 and len(sensor_sets(1)) == 3


@pytest.mark.parametrize("kwargs, match", [
    ({"scenario": "no-such-scenario"}, "known scenarios: dawn-24h, day-cruise, day-cruise-south, day-random, day-track, night-track, paper-night"),
    ({"scenario": "day-cruise", "max_active_sensors": 4}, "max_active_sensors"),
    ({"scenario": "day-cruise", "decision_interval_s": 7.0}, "episode_s"),
    ({"scenario": "day-cruise", "flight": {"navigator": {"mode": "exact"}}}, r"flight\.navigator\.mode"),
    ({"scenario": "day-cruise", "rewards": {}}, "rewards: unknown key"),
])
def test_bad_scenarios_and_overrides_name_the_key(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        gymnasium.make("hale_env/StarNav-v0", **kwargs)


def test_a_bad_scenario_file_names_the_key(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("name: bad\nsky: night\nmax_active_sensor: 2\n")
    with pytest.raises(ConfigError, match="max_active_sensor: unknown key"):
        load_scenario(p)


def test_rgb_array_render_is_a_frame():
    env = make("hale_env/StarNavJoint-v0", "day-cruise", render_mode="rgb_array", **SHORT)
    env.reset(seed=2)
    env.step(env.action_space.sample())
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    env.close()


def fixed_pair_errors(pairs, seeds):
    """Mean horizontal error (m) of each fixed sensor pair over whole day-cruise episodes."""
    env = gymnasium.make("hale_env/StarNav-v0", scenario="day-cruise")
    u = env.unwrapped
    out = {}
    for pair in pairs:
        action = u.sensor_sets.index(pair)
        errors = []
        for seed in seeds:
            env.reset(seed=seed)
            done, e = False, []
            while not done:
                _, _, term, trunc, info = env.step(action)
                e.append(info["mean_horizontal_error_m"])
                done = term or trunc
            errors.append(np.mean(e))
        out[pair] = float(np.mean(errors))
    env.close()
    return out


def test_the_problem_is_real_the_sensor_choice_matters_by_day():
    """In day-cruise, over 10 seeds, the best and the worst fixed sensor pair differ by at least
    1.5 times in mean position error."""
    pairs = [(True, True, False), (True, False, True), (False, True, True)]
    errors = fixed_pair_errors(pairs, range(1000, 1010))
    best, worst = min(errors.values()), max(errors.values())
    assert worst >= 1.5 * best, f"fixed pairs {errors}: worst / best = {worst / best:.2f}"


def _field_count_brute_force(u_i, mag, C_i_s, tan_half, limit):
    """Catalogue stars inside a square field, by the definition, over the whole catalogue."""
    s = u_i @ C_i_s.T
    inside = (s[:, 2] > 0) & (np.abs(s[:, 0]) <= tan_half * s[:, 2]) & (np.abs(s[:, 1]) <= tan_half * s[:, 2])
    return int(np.count_nonzero(inside & (mag <= limit)))


@pytest.mark.parametrize("scenario", ["paper-night", "day-cruise"])
def test_the_predicted_stars_are_the_catalogue_stars_in_each_estimated_field(scenario):
    """The observation's predicted stars: the catalogue stars inside each sensor's square field at
    the estimated attitude, brighter than the predicted limiting magnitude (by brute force over
    the whole catalogue), 0 for a sensor predicted excluded."""
    from hale_env.envs.observation import INDEX as _G
    from hale_env.sim.sensor_sky import SK_EXCLUDED, SK_MAG

    env = make("hale_env/StarNav-v0", scenario, **SHORT)
    obs, _ = env.reset(seed=2)
    u = env.unwrapped
    s = u.star_sensors
    for _ in range(6):
        C_i_b = u.estimated_attitude()[0]
        sky = u.predicted_sky()
        for j, name in enumerate(("I", "II", "III")):
            if sky[j, SK_EXCLUDED] > 0.5:
                want = 0
            else:
                want = _field_count_brute_force(s.index.u, s.index.mag, s.C_b_s[j] @ C_i_b,
                                                float(s.tan_half_fov[j]), float(sky[j, SK_MAG]))
            assert u.predicted_stars()[j] == want, f"sensor {name}"
            assert float(np.expm1(obs[_G[f"sensor_{name}_log1p_predicted_stars"]])) == pytest.approx(want, abs=1e-4)
        obs, *_ = env.step(int(np.flatnonzero(u.action_masks())[-1]))
    if scenario == "day-cruise":  # a sensor in the sun's zone predicts no stars
        _sun_on_sensor(env, 1)
        assert u.predicted_sky()[1, SK_EXCLUDED] == 1.0
        assert u.predicted_stars()[1] == 0 and u.predicted_stars()[[0, 2]].sum() > 0
        assert u._observation()[_G["sensor_II_log1p_predicted_stars"]] == 0.0


def test_the_predicted_stars_are_what_the_running_sensors_then_see():
    """At the first star update after a decision (the estimate is arcseconds from the truth) the
    running sensors see the predicted stars, to a star at a field's edge (refraction, 0.5 s of
    flight). Day cruise, 10 seeds (places, dates, headings), 4 decisions each."""
    env = make("hale_env/StarNav-v0", "day-cruise", **SHORT)
    diffs, total = [], 0
    for seed in range(10):
        env.reset(seed=seed)
        u = env.unwrapped
        for _ in range(4):
            predicted = u.predicted_stars().copy()
            allowed = np.flatnonzero(u.action_masks())
            k = max(allowed, key=lambda a: sum(n for n, on in zip(predicted, u.sensor_sets[a]) if on))
            env.step(int(k))
            on = np.array(u.sensor_sets[k])
            diffs.extend(np.abs(u._last.stars[0] - predicted)[on])
            total += predicted[on].sum()
    diffs = np.array(diffs)
    assert total > len(diffs), f"too few stars to test: {total} over {len(diffs)} fields"
    assert diffs.max() <= 1, f"predicted and seen differ by more than a star at the edge: {diffs.max()}"
    assert diffs.mean() < 0.2, f"predicted and seen differ too often: mean |diff| {diffs.mean():.2f}"


@pytest.mark.parametrize("scenario, override, weights", [
    ("paper-night", None, (1.0, 0.0, 0.0)),   # the defaults: position only
    ("day-cruise", None, (1.0, 0.01, 0.0)),   # the scenario's documented weights (docs/environments.md, day-cruise.yaml)
    ("day-cruise", (0.5, 0.02, 3.0), (0.5, 0.02, 3.0)),
])
def test_the_reward_is_minus_the_weighted_navigation_error_of_the_interval(scenario, override, weights):
    kw = {} if override is None else {"reward": dict(zip(("position_weight", "attitude_weight", "cost_weight"), override))}
    env = make("hale_env/StarNav-v0", scenario, **SHORT, **kw)
    env.reset(seed=4)
    wp, wa, wc = weights
    for k in range(3):
        _, reward, _, _, info = env.step(k)
        want = -(wp * info["mean_horizontal_error_m"] / 1000.0 + wa * info["attitude_rms_arcsec"] + wc * info["cost"])
        assert reward == pytest.approx(want, rel=1e-12, abs=1e-15)


def test_the_training_family_holds_day_cruise_and_leaves_the_held_out_family_out():
    """day-random (the randomised daytime family a learned agent may train on) contains every
    start day-cruise can draw, and none that day-cruise-south (the held-out family) can: its
    latitudes stop at 20 S, where the held-out ones begin; all else (aircraft, IMU, route, reward)
    is day-cruise's."""
    rnd, cruise, south = (load_scenario(n) for n in ("day-random", "day-cruise", "day-cruise-south"))
    for key in ("local_solar_hour", "lat_deg", "lon_deg", "heading_deg", "altitude_m"):
        a, c = getattr(rnd.start, key), getattr(cruise.start, key)
        assert a.low <= c.low and c.high <= a.high, key
    assert rnd.start.date_first <= cruise.start.date_first and cruise.start.date_last <= rnd.start.date_last
    assert south.start.lat_deg.high <= rnd.start.lat_deg.low  # disjoint: 20-50 S against 20 S - 60 N
    assert (rnd.start.heading_deg.low, rnd.start.heading_deg.high) == (0.0, 360.0)
    same = ("route", "reward", "flight", "episode_s", "decision_interval_s", "max_active_sensors", "sky")
    for key in same:
        assert getattr(rnd, key) == getattr(cruise, key), key
    rng = np.random.default_rng(0)
    from hale_env.scenario import draw_start

    lats = [draw_start(rnd, rng)["lat_deg"] for _ in range(2000)]
    assert min(lats) >= -20.0 and max(lats) <= 60.0


@pytest.mark.parametrize("scenario", ["paper-night", "day-cruise"])
def test_the_filter_covariance_is_the_navigators_own_and_what_its_sigmas_say(scenario):
    """``filter_covariance()`` is the filter's P: symmetric positive definite, a copy; the
    observation's attitude sigmas and ``position_sigma_m()`` are its diagonal (the latter through
    the WGS84 radii of curvature at the estimated latitude, in closed form)."""
    env = make("hale_env/StarNav-v0", scenario, **SHORT)
    obs, _ = env.reset(seed=3)
    u = env.unwrapped
    for step in range(3):
        P = u.filter_covariance()
        n = P.shape[0]
        assert P.shape == (n, n) and n in (15, 21)
        assert np.array_equal(P, P.T)
        np.linalg.cholesky(P)  # positive definite
        sigma_phi_arcsec = np.sqrt(np.diag(P)[3:6]) / (np.pi / 180.0 / 3600.0)
        for k, axis in enumerate("xyz"):
            got = obs[[name for name, *_ in OBSERVATION_LAYOUT].index(f"log10_sigma_phi_{axis}_arcsec")]
            assert got == pytest.approx(np.log10(sigma_phi_arcsec[k]), rel=2 ** -23)  # float32's resolution
        lat, h = float(u.flight.pos_ins[0]), float(u.flight.pos_ins[2])
        a, e2 = 6378137.0, (1.0 / 298.257223563) * (2.0 - 1.0 / 298.257223563)
        w = 1.0 - e2 * np.sin(lat) ** 2
        R_N, R_M = a / np.sqrt(w), a * (1.0 - e2) / w ** 1.5
        north, east = u.position_sigma_m()
        assert north == pytest.approx(np.sqrt(P[6, 6]) * (R_M + h), rel=1e-12)
        assert east == pytest.approx(np.sqrt(P[7, 7]) * (R_N + h) * np.cos(lat), rel=1e-12)
        P[:] = 0.0  # a copy: the filter's own is untouched
        assert np.array_equal(u.filter_covariance().diagonal() > 0, np.ones(n, bool))
        obs, *_ = env.step(0)
    with pytest.raises(RuntimeError, match="reset"):
        make("hale_env/StarNav-v0", scenario).unwrapped.filter_covariance()
