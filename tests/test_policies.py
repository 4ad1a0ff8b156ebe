"""The hand-written policies answer like Stable-Baselines3 models and keep their stated rules."""

import contextlib
import dataclasses

import gymnasium
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import hale_env  # noqa: F401  (registers the ids)
from agents.policies import (HAND_WRITTEN, LOADERS, MANOEUVRE_MARGIN, FixedSchedulePolicy, GreedySkyPolicy,
                             RandomPolicy, make_policy, prefer_hold, register_loader, turned_about_vertical)
from hale_env import rotation as rot
from hale_env.envs import NAV_IDS as ENV_IDS  # the StarNav ids: StarTrack-v0's contract is tests/test_star_track.py
from hale_env.envs.star_nav import MANOEUVRES
from hale_env.sim.sensor_sky import SK_EXCLUDED, SK_MAG
from hale_env.sim.trajectory import S_T
from hale_env.sky.catalog import stars_in_square_fov

SENSORS_ID, MANOEUVRE_ID, JOINT_ID = "hale_env/StarNav-v0", "hale_env/StarNavManoeuvre-v0", "hale_env/StarNavJoint-v0"
SCENARIOS = ("paper-night", "day-cruise")
SPECS = ("fixed", "fixed:period=3", "random:seed=7", "greedy")
EPISODE_STEPS = 10
I_II, I_III, II_III, I_II_III = (True, True, False), (True, False, True), (False, True, True), (True, True, True)

_ENVS: dict = {}


def env_for(env_id, scenario):
    """One 10-decision environment per (id, scenario), shared by the tests (reset by each)."""
    key = (env_id, scenario)
    if key not in _ENVS:
        _ENVS[key] = gymnasium.make(env_id, scenario=scenario, episode_s=600.0)
    return _ENVS[key]


def sun_on_sensor(env, j):
    """Replace the episode's sun by a fixed one on sensor j's boresight, as the aircraft's own
    estimate sees it (the truth's sky gets the same sun, so the flight stays consistent)."""
    u = env.unwrapped
    C_i_b = u.estimated_attitude()[0]
    bore_i = u.star_sensors.C_b_s[j][2] @ C_i_b
    e = u.ephemeris.whole()  # the flight's streamed sun and moon as one table, to change
    fake = dataclasses.replace(e, sun_i=np.tile(bore_i, (e.t_s.size, 1)))
    u.ephemeris = fake
    f = u.flight
    f.ephemeris = fake  # the flight's truth flies under it too


def split_masks(u, masks):
    n_sets = len(u.sensor_sets)
    if u.action_family == "sensors":
        return masks, None
    if u.action_family == "manoeuvre":
        return None, masks
    return masks[:n_sets], masks[n_sets:]


def allowed(u, action, masks) -> bool:
    set_mask, man_mask = split_masks(u, masks)
    if u.action_family == "sensors":
        return bool(set_mask[action])
    if u.action_family == "manoeuvre":
        return bool(man_mask[action])
    return bool(set_mask[action[0]] and man_mask[action[1]])


def assert_in_space(env, action):
    if isinstance(env.action_space, gymnasium.spaces.Discrete):
        assert isinstance(action, int), f"a Discrete action must be an int, got {type(action).__name__}"
    else:
        assert isinstance(action, np.ndarray) and action.dtype == np.int64 and action.shape == (2,), repr(action)
    assert env.action_space.contains(action), f"{action!r} is outside {env.action_space}"


# --- the contract: every policy, every id, whole episodes ------------------------------------------


@pytest.mark.parametrize("spec", SPECS)
@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), scenario=st.sampled_from(SCENARIOS),
       sun=st.sampled_from([None, 0, 1, 2]), pass_masks=st.booleans())
def test_every_policy_keeps_to_the_masks_over_whole_episodes(env_id, spec, seed, scenario, sun, pass_masks):
    env = env_for(env_id, scenario)
    obs, _ = env.reset(seed=seed)
    u = env.unwrapped
    if sun is not None and u.ephemeris is not None:
        sun_on_sensor(env, sun)  # a sensor in the sun: the masks bite
    policy = make_policy(spec, env)
    state_in = object()
    steps, start, done = 0, True, False
    while not done:
        masks = u.action_masks()
        action, state = policy.predict(obs, state=state_in, episode_start=start,
                                       action_masks=masks if pass_masks else None)
        start = False
        assert state is state_in, "predict must hand the state back (the policies are not recurrent)"
        assert_in_space(env, action)
        assert allowed(u, action, masks), f"{spec} took {action!r}, masked by {masks.astype(int).tolist()}"
        obs, reward, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        steps += 1
    assert steps == EPISODE_STEPS


@pytest.mark.parametrize("spec", SPECS)
@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
@settings(max_examples=15, deadline=None)
@given(data=st.data())
def test_every_policy_keeps_to_any_mask_it_is_given(env_id, spec, data):
    env = env_for(env_id, "day-cruise")
    obs, _ = env.reset(seed=data.draw(st.integers(0, 1000), label="seed"))
    u = env.unwrapped
    sizes = {"sensors": [len(u.sensor_sets)], "manoeuvre": [len(MANOEUVRES)],
             "joint": [len(u.sensor_sets), len(MANOEUVRES)]}[u.action_family]
    parts = [np.array(data.draw(st.lists(st.booleans(), min_size=n, max_size=n).filter(any), label=f"mask{n}"))
             for n in sizes]
    masks = np.concatenate(parts)
    action, _ = make_policy(spec, env).predict(obs, action_masks=masks)
    assert_in_space(env, action)
    assert allowed(u, action, masks), f"{spec} took {action!r} against the mask {masks.astype(int).tolist()}"


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_a_batch_of_one_observation_gets_a_batch_of_one_action(env_id):
    env = env_for(env_id, "day-cruise")
    obs, _ = env.reset(seed=0)
    for spec in SPECS:
        single, _ = make_policy(spec, env).predict(obs)
        batch, _ = make_policy(spec, env).predict(obs[None], action_masks=env.unwrapped.action_masks()[None])
        assert isinstance(batch, np.ndarray) and batch.shape == (1,) + np.shape(single), f"{spec}: {batch!r}"
        assert np.array_equal(batch[0], single)
    with pytest.raises(ValueError, match="one environment"):
        make_policy("fixed", env).predict(np.stack([obs, obs]))


def test_a_mask_of_the_wrong_size_or_allowing_nothing_is_refused():
    env = env_for(JOINT_ID, "day-cruise")
    obs, _ = env.reset(seed=0)
    policy = make_policy("fixed", env)
    with pytest.raises(ValueError, match="needs 12"):
        policy.predict(obs, action_masks=np.ones(6, bool))
    no_manoeuvre = np.r_[np.ones(6, bool), np.zeros(6, bool)]
    with pytest.raises(ValueError, match="allows no action"):
        policy.predict(obs, action_masks=no_manoeuvre)


# --- the fixed schedule ----------------------------------------------------------------------------


def run(env, policy, seed, steps=EPISODE_STEPS, masks=lambda u: None):
    obs, _ = env.reset(seed=seed)
    actions = []
    for k in range(steps):
        action, _ = policy.predict(obs, episode_start=k == 0, action_masks=masks(env.unwrapped))
        actions.append(action)
        obs, *_ = env.step(action)
    return actions


def all_allowed(u):
    return np.ones(u.action_masks().size, dtype=bool)


def test_the_fixed_schedule_rotates_over_the_full_budget_sets():
    env = env_for(SENSORS_ID, "day-cruise")  # a budget of 2
    u = env.unwrapped
    actions = run(env, FixedSchedulePolicy(env, period_steps=3), seed=4, masks=all_allowed)
    assert [u.sensor_sets[a] for a in actions] == [I_II] * 3 + [I_III] * 3 + [II_III] * 3 + [I_II]
    actions = run(env, FixedSchedulePolicy(env), seed=4, masks=all_allowed)  # period 10 by default
    assert [u.sensor_sets[a] for a in actions] == [I_II] * 10

    env = env_for(JOINT_ID, "paper-night")  # a budget of 3: always all three, on the route
    actions = run(env, make_policy("fixed:period=2", env), seed=4)
    assert all(env.unwrapped.sensor_sets[a[0]] == I_II_III and MANOEUVRES[a[1]] == "hold_route" for a in actions)
    env = env_for(MANOEUVRE_ID, "day-cruise")
    assert run(env, make_policy("fixed", env), seed=4) == [MANOEUVRES.index("hold_route")] * EPISODE_STEPS


def test_a_masked_fixed_set_gives_way_to_the_next_in_the_rotation():
    env = env_for(SENSORS_ID, "day-cruise")
    obs, _ = env.reset(seed=0)
    u = env.unwrapped
    sets = u.sensor_sets
    policy = FixedSchedulePolicy(env)

    def mask(*forbidden):
        return np.array([s not in forbidden for s in sets])

    def chosen(m):
        return sets[policy.predict(obs, action_masks=m)[0]]

    assert chosen(mask()) == I_II
    assert chosen(mask(I_II)) == I_III
    assert chosen(mask(I_II, I_III)) == II_III
    assert chosen(mask(I_II, I_III, II_III)) in {(True, False, False), (False, True, False), (False, False, True)}
    only_III = np.array([s == (False, False, True) for s in sets])
    assert chosen(only_III) == (False, False, True)
    # in the third period the rotation order is II+III, then I+II
    policy = FixedSchedulePolicy(env, period_steps=3)
    for _ in range(6):
        obs, *_ = env.step(policy.predict(obs, action_masks=mask())[0])
    assert chosen(mask(II_III)) == I_II and sets[policy.scheduled_set()] == II_III


def test_the_fixed_schedule_restarts_with_each_episode():
    env = env_for(SENSORS_ID, "day-cruise")
    sets = env.unwrapped.sensor_sets
    policy = FixedSchedulePolicy(env, period_steps=1)
    obs, _ = env.reset(seed=0)
    seen = []
    for _ in range(5):
        action, _ = policy.predict(obs, action_masks=all_allowed(env.unwrapped))
        again, _ = policy.predict(obs, action_masks=all_allowed(env.unwrapped))
        assert again == action, "asking twice at one decision must not advance the schedule"
        seen.append(sets[action])
        obs, *_ = env.step(action)
    assert seen == [I_II, I_III, II_III, I_II, I_III]
    obs, _ = env.reset(seed=1)  # the policy is not told: the clock ran back
    assert sets[policy.predict(obs, action_masks=all_allowed(env.unwrapped))[0]] == I_II
    obs, *_ = env.step(sets.index(I_II))
    assert sets[policy.predict(obs, action_masks=all_allowed(env.unwrapped))[0]] == I_III
    obs, *_ = env.step(sets.index(I_III))
    assert sets[policy.predict(obs, episode_start=True, action_masks=all_allowed(env.unwrapped))[0]] == I_II


@contextlib.contextmanager
def sky_forbidden(env):
    """Every door to the aircraft's sky model raises while inside."""
    u = env.unwrapped

    def refuse(*args, **kwargs):
        raise AssertionError("the fixed schedule looked at the sky")

    class Refusing:
        def __getattr__(self, name):
            refuse()

    with pytest.MonkeyPatch.context() as mp:
        for name in ("predicted_sky", "_predicted_sky", "estimated_attitude", "estimated_frames", "predicted_stars"):
            mp.setattr(u, name, refuse)
        mp.setattr(u, "onboard", Refusing())  # the aircraft's sky model
        for name in ("ephemeris", "star_sensors"):  # properties of the class
            mp.setattr(type(u), name, property(refuse))
        yield


@pytest.mark.parametrize("env_id", [SENSORS_ID, JOINT_ID])
def test_the_fixed_schedule_never_looks_at_the_sky(env_id):
    env = env_for(env_id, "day-cruise")
    policy = FixedSchedulePolicy(env, period_steps=2)
    obs, _ = env.reset(seed=2)
    plain = []
    for _ in range(6):
        masks = all_allowed(env.unwrapped)
        with sky_forbidden(env):
            action, _ = policy.predict(obs, action_masks=masks)
        plain.append(np.asarray(action).tolist())
        obs, *_ = env.step(action)
    # the same schedule under a sun parked on sensor I: the same sets, unless masked
    obs, _ = env.reset(seed=2)
    sun_on_sensor(env, 0)
    u = env.unwrapped
    sets = u.sensor_sets
    for k in range(6):
        masks = u.action_masks()
        action, _ = policy.predict(obs, episode_start=k == 0, action_masks=masks)
        a = np.asarray(action).tolist()
        want = plain[k]
        set_mask, _ = split_masks(u, masks)
        want_set = want if env_id == SENSORS_ID else want[0]
        got_set = a if env_id == SENSORS_ID else a[0]
        if set_mask[want_set]:
            assert a == want, f"decision {k}: the sky changed the schedule ({a} against {want})"
        else:  # I+II and I+III run sensor I, in the sun: II+III is the only allowed pair
            assert sets[want_set][0] and sets[got_set] == II_III, f"decision {k}: {sets[got_set]}"
        obs, *_ = env.step(action)


# --- the random policy ---------------------------------------------------------------------------


def test_the_random_policy_is_reproducible_by_its_seed_and_uniform_over_the_allowed():
    env = env_for(JOINT_ID, "day-cruise")
    a = run(env, RandomPolicy(env, seed=11), seed=5)
    b = run(env, make_policy("random:seed=11", env), seed=5)
    c = run(env, RandomPolicy(env, seed=12), seed=5)
    assert [x.tolist() for x in a] == [x.tolist() for x in b], "the same seed must give the same actions"
    assert [x.tolist() for x in a] != [x.tolist() for x in c], "another seed should give other actions"

    env = env_for(SENSORS_ID, "day-cruise")
    obs, _ = env.reset(seed=0)
    policy = RandomPolicy(env, seed=0)
    mask = np.array([True, False, True, False, True, False])
    draws = np.array([policy.predict(obs, action_masks=mask)[0] for _ in range(3000)])
    counts = np.bincount(draws, minlength=6)
    assert counts[~mask].sum() == 0
    # binomial(3000, 1/3): sd 26; 5 sd either side
    assert np.all(np.abs(counts[mask] - 1000) < 130), f"not uniform over the allowed sets: {counts}"


# --- the greedy sky policy -----------------------------------------------------------------------


def stars_by_definition(u):
    """Per sensor, from the aircraft's own sky: catalogue stars in the square field of the estimated
    attitude brighter than the predicted limiting magnitude, 0 when predicted excluded."""
    C_i_b = u.estimated_attitude()[0]
    sky = u.predicted_sky()
    s = u.star_sensors
    out = []
    for j in range(3):
        if sky[j, SK_EXCLUDED] > 0.5:
            out.append(0)
        else:
            half = float(np.arctan(s.tan_half_fov[j]))
            out.append(len(stars_in_square_fov(s.index, s.C_b_s[j] @ C_i_b, half, max(float(sky[j, SK_MAG]), -2.0))))
    return np.array(out)


@pytest.mark.parametrize("seed", [0, 3])
def test_greedy_runs_the_allowed_set_with_the_most_predicted_stars_by_day(seed):
    env = env_for(JOINT_ID, "day-cruise")
    obs, _ = env.reset(seed=seed)
    u = env.unwrapped
    policy = GreedySkyPolicy(env)
    gaps = []
    for _ in range(6):
        masks = u.action_masks()
        set_mask, _ = split_masks(u, masks)
        stars = stars_by_definition(u)
        assert np.array_equal(policy.predicted_stars(), stars)
        per_set = np.array([sum(n for n, on in zip(stars, s) if on) for s in u.sensor_sets])
        action, _ = policy.predict(obs, action_masks=masks)
        assert per_set[action[0]] >= per_set[set_mask].max(), (
            f"chose {u.sensor_sets[action[0]]} with {per_set[action[0]]} stars; allowed best {per_set[set_mask].max()}")
        gaps.append(per_set[set_mask].max() - per_set[set_mask].min())
        obs, *_ = env.step(action)
    assert max(gaps) > 0, "the allowed sets never differed: the test did not test a choice"


@pytest.mark.parametrize("env_id", [SENSORS_ID, JOINT_ID])
@pytest.mark.parametrize("j", [0, 1, 2])
def test_greedy_keeps_the_sensor_in_the_sun_off(env_id, j):
    env = env_for(env_id, "day-cruise")
    obs, _ = env.reset(seed=6)
    sun_on_sensor(env, j)
    u = env.unwrapped
    assert u.predicted_sky()[j, SK_EXCLUDED] == 1.0
    policy = GreedySkyPolicy(env)
    for masks in (u.action_masks(), all_allowed(u)):  # even if the masks let it
        action, _ = policy.predict(obs, action_masks=masks)
        chosen = u.sensor_sets[action if env_id == SENSORS_ID else action[0]]
        assert not chosen[j], f"greedy ran sensor {j + 1}, pointed at the sun: {chosen}"
        assert sum(chosen) == 2, f"two sensors clear of the sun, and greedy ran {chosen}"
    # a sky without a predicted star anywhere: every set ties, and the pair clear of the sun wins
    policy.predicted_stars = lambda *args, **kwargs: np.zeros(3)
    action, _ = policy.predict(obs, action_masks=all_allowed(u))
    chosen = u.sensor_sets[action if env_id == SENSORS_ID else action[0]]
    assert not chosen[j] and sum(chosen) == 2, f"on a tie greedy ran {chosen}, sensor {j + 1} in the sun"


def test_greedy_holds_the_route_unless_a_manoeuvre_gains_the_margin():
    allowed = np.ones(len(MANOEUVRES), dtype=bool)
    hold, left, right = (MANOEUVRES.index(n) for n in ("hold_route", "offset_left", "offset_right"))
    assert MANOEUVRE_MARGIN == pytest.approx(0.2)
    assert prefer_hold([10, 11.9, 0, 0, 10, 10], allowed) == hold
    assert prefer_hold([10, 12, 0, 0, 10, 10], allowed) == left
    assert prefer_hold([10, 12, 13, 0, 10, 10], allowed) == right
    assert prefer_hold([0, 0, 0, 0, 0, 0], allowed) == hold
    assert prefer_hold([0, 1, 0, 0, 0, 0], allowed) == left
    no_hold = allowed.copy()
    no_hold[hold] = False
    assert prefer_hold([10, 5, 6, 0, 4, 4], no_hold) == right


def test_a_heading_change_turns_the_attitude_about_the_local_vertical():
    A, lat, lon = 1.1, 0.6, 2.0
    C_i_n = rot.C_e_n(lat, lon) @ rot.C_i_e(A)
    C_n_b = rot.C_n_b_from_euler(4.0, 0.03, -0.1)
    C_i_b = C_n_b @ C_i_n
    turned = turned_about_vertical(C_i_b, C_i_n, np.radians(30.0))
    psi, theta, phi_r = rot.euler_from_C_n_b(turned @ C_i_n.T)
    assert np.degrees(rot.wrap_pi(psi - 4.0)) == pytest.approx(30.0, abs=1e-9)
    assert (theta, phi_r) == pytest.approx((0.03, -0.1), abs=1e-12)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_greedys_hypothetical_sky_is_the_environments_at_the_estimated_attitude(scenario):
    env = env_for(JOINT_ID, scenario)
    env.reset(seed=8)
    env.step(env.action_space.sample())
    u = env.unwrapped
    policy = GreedySkyPolicy(env)
    C_i_b = u.estimated_attitude()[0]
    np.testing.assert_allclose(policy.sky_at(C_i_b), u.predicted_sky(), rtol=0, atol=1e-9,
                               err_msg="agents.policies has fallen out of step with StarNavEnv._predicted_sky")
    if u.ephemeris is not None:
        sun_on_sensor(env, 1)
        np.testing.assert_allclose(policy.sky_at(C_i_b), u.predicted_sky(), rtol=0, atol=1e-9)


def test_greedy_reads_the_estimate_and_never_the_truth():
    env = env_for(JOINT_ID, "day-cruise")
    obs, _ = env.reset(seed=2)
    for _ in range(3):
        obs, *_ = env.step(env.action_space.sample())
    u = env.unwrapped
    f = u.flight
    policy = GreedySkyPolicy(env)

    def decide():
        masks = u.action_masks()
        action, _ = policy.predict(obs, action_masks=masks)
        return action.tolist(), policy.predicted_stars().tolist(), policy.manoeuvre_scores(masks[6:]).tolist()

    honest = decide()
    # the truth, twice wrong: NaN (any use would show), and a plausible other aircraft (heading
    # turned half round, 20 deg away); the clock stays, the aircraft knows the time
    nan_truth = np.full_like(f.truth, np.nan)
    other = f.truth.copy()
    other[1:4] += [0.35, -0.35, 3000.0]
    other[7] += np.pi
    row = f.row  # the flight's state: the truth and the IMU's true errors live in it
    saved = row.copy()
    last = u.core.last  # the last decision's records hold the truth's errors and its sky flags
    saved_last = last.copy()
    for fake in (nan_truth, other):
        fake[S_T] = f.truth[S_T]
        try:
            row["truth"] = fake
            row["hist_true"] = np.nan
            row["imu_p"] = np.nan  # the true IMU errors
            row["imu_s"] = np.nan
            for name in ("attitude_error_arcsec", "velocity_error_mps", "position_error_arcsec",
                         "altitude_error_m", "horizontal_error_m", "nees_position", "nees_attitude"):
                last[name] = np.nan
            for name in ("in_sun", "in_moon", "low_elevation"):
                last[name] = 1 - saved_last[name]
            with pytest.MonkeyPatch.context() as mp:
                mp.setattr(u, "_history", {})
                assert decide() == honest, "the greedy policy's choice moved with the truth"
        finally:
            f.batch.rows[0] = saved
            last[...] = saved_last
    # and it does read the aircraft's own estimate: turn the navigator half round
    C_n_b = f.C_ins.T.copy()
    try:
        row["C_ins"] = (C_n_b @ rot.R3(-np.pi)).T
        assert decide()[1] != honest[1], "the predicted stars did not follow the estimated attitude"
    finally:
        f.batch.rows[0] = saved


# --- building policies from specs ----------------------------------------------------------------


def test_make_policy_reads_the_specs_and_names_what_it_knows():
    env = env_for(JOINT_ID, "day-cruise")
    env.reset(seed=0)
    assert isinstance(make_policy("fixed", env), FixedSchedulePolicy)
    assert make_policy("fixed:period=20", env).period_steps == 20
    assert make_policy("random:seed=3", env).seed == 3
    assert make_policy("greedy:margin=0.5", env).margin == 0.5
    assert isinstance(make_policy(" greedy ", env), GreedySkyPolicy)
    with pytest.raises(ValueError, match="unknown policy 'sarsa'.*fixed, random, greedy"):
        make_policy("sarsa", env)
    with pytest.raises(ValueError, match="unknown policy 'ppo'"):
        make_policy("ppo=runs/ppo.zip", env)
    with pytest.raises(ValueError, match="known options: period"):
        make_policy("fixed:seed=3", env)
    with pytest.raises(ValueError, match="not a valid int"):
        make_policy("fixed:period=2.5", env)
    with pytest.raises(ValueError, match="positive integer"):
        make_policy("fixed:period=0", env)
    assert set(HAND_WRITTEN) == {"fixed", "random", "greedy", "lookahead", "info-greedy"}


def test_a_registered_loader_builds_name_equals_path_specs(monkeypatch):
    env = env_for(SENSORS_ID, "day-cruise")
    env.reset(seed=0)
    monkeypatch.setattr("agents.policies.registry.LOADERS", dict(LOADERS))
    register_loader("ppo", lambda e, path: FixedSchedulePolicy(e, period_steps=len(path)))
    assert make_policy("ppo=abcd", env).period_steps == 4
    register_loader("broken", lambda e, path: None)
    with pytest.raises(TypeError, match="not a policy"):
        make_policy("broken=x", env)
    with pytest.raises(ValueError):
        register_loader("fixed", lambda e, path: None)
    # a loader by its entry point is resolved when a policy is made, not when it is registered
    register_loader("later", "no_such_module_of_hale_env:load")
    with pytest.raises(ModuleNotFoundError, match="no_such_module_of_hale_env"):
        make_policy("later=x", env)
    with pytest.raises(ValueError, match="'module:attribute'"):
        register_loader("bad", "no colon")


def test_the_registry_names_every_hand_written_policy_by_an_entry_point_that_builds_it():
    """HAND_WRITTEN holds "module:Class" strings (resolved when a policy is made, so the registry
    imports no policy module); each names a class whose instances answer predict."""
    from agents.policies import load_entry_point

    env = env_for(SENSORS_ID, "day-cruise")
    env.reset(seed=0)
    for name, (entry_point, _) in HAND_WRITTEN.items():
        assert isinstance(entry_point, str) and ":" in entry_point, name
        cls = load_entry_point(entry_point)
        assert isinstance(cls, type) and isinstance(make_policy(name, env), cls), name
        assert callable(getattr(cls, "predict", None)), name


def test_a_policy_list_keeps_each_policys_options_together():
    from agents.policies import split_policy_list

    assert split_policy_list("fixed, lookahead:horizon=5,corridor=1,greedy,ppo=agents/m.zip,random:seed=3") == [
        "fixed", "lookahead:horizon=5,corridor=1", "greedy", "ppo=agents/m.zip", "random:seed=3"]
    # a key that is no option of the policy before it stays a spec of its own (and fails by name later)
    assert split_policy_list("lookahead:horizon=5,seed=1") == ["lookahead:horizon=5", "seed=1"]
    assert split_policy_list("greedy,,fixed") == ["greedy", "fixed"]


def test_a_hand_written_policy_may_run_under_a_label_of_its_own():
    """LABEL=NAME:options: two variants of one policy in one evaluation, each reported under its
    label; NAME=PATH stays a model's spec."""
    from agents.evaluation import build_name, build_policy
    from agents.policies.info_greedy import InfoGreedyPolicy
    from agents.policies import split_policy_list, unlabelled

    specs = split_policy_list("info-greedy,plan5=info-greedy:horizon=5,bound=lookahead:horizon=3,corridor=1,ppo=m.zip")
    assert specs == ["info-greedy", "plan5=info-greedy:horizon=5", "bound=lookahead:horizon=3,corridor=1", "ppo=m.zip"]
    assert [build_name(s) for s in specs] == ["info-greedy", "plan5", "bound", "ppo"]
    assert unlabelled("ppo=m.zip") == (None, "ppo=m.zip")
    env = gymnasium.make("hale_env/StarNavManoeuvre-v0", scenario="day-cruise")
    name, policy = build_policy(specs[1], env)
    assert name == "plan5" and isinstance(policy, InfoGreedyPolicy) and policy.horizon == 5
    name, bound = build_policy(specs[2], env)
    assert name == "bound" and bound.horizon == 3 and bound.corridor
    with pytest.raises(ValueError, match="empty label"):
        unlabelled(" =greedy")
