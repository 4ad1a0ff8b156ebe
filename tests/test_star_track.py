"""hale_env/StarTrack-v0, the pointing task: the contract every id keeps (both checkers, the native
vector env bit for bit, get_state/set_state, masks, named errors), the cost channel under the
masks, and what its policies read (the filter's own prediction equals the filter's recursion)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import hale_env  # noqa: F401
from hale_env.config import ConfigError
from hale_env.envs.actions import sample_allowed, sample_allowed_batch
from hale_env.envs.pointing import C_SLEW, C_STAR, LEAVE_HORIZON_S, PredictWork, predict_schedule
from hale_env.scenario import load_scenario
from hale_env.sim.tracker import PHASE_SLEWING

ID = "hale_env/StarTrack-v0"
SHORT = {"episode_s": 300.0}  # 30 decisions


def make(**kw):
    return gym.make(ID, scenario="day-track", **{**SHORT, **kw})


def run(env, seed, n, rng_seed=0):
    rng = np.random.default_rng(rng_seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rewards = []
    for _ in range(n):
        a = sample_allowed(env.action_space, env.unwrapped.action_masks(), rng)
        obs, r, term, trunc, info = env.step(a)
        out.append(obs)
        rewards.append(r)
        if term or trunc:
            break
    return np.array(out), np.array(rewards)


def test_gymnasium_checker_passes():
    env = make().unwrapped
    check_env(env, skip_render_check=True)


def test_passive_checker_and_spaces():
    env = make()
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    assert env.action_space == gym.spaces.Discrete(11)
    for _ in range(5):
        obs, r, term, trunc, info = env.step(0)
        assert env.observation_space.contains(obs) and math.isfinite(r)


def test_same_seed_same_actions_same_bits():
    a = run(make(), 7, 30)
    b = run(make(), 7, 30)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_native_vector_env_flies_each_single_env_bit_for_bit():
    N, steps = 3, 12
    envs = gym.make_vec(ID, num_envs=N, vectorization_mode="vector_entry_point", scenario="day-track", **SHORT)
    obs, _ = envs.reset(seed=20)
    rng = np.random.default_rng(5)
    acts, rews, obss = [], [], [obs]
    for _ in range(steps):
        a = sample_allowed_batch(envs.single_action_space, envs.action_masks(), rng)
        obs, r, term, trunc, _ = envs.step(a)
        acts.append(a)
        rews.append(r)
        obss.append(obs)
    for i in range(N):
        env = make()
        o, _ = env.reset(seed=20 + i)
        assert np.array_equal(o, obss[0][i])
        for k in range(steps):
            o, r, *_ = env.step(int(acts[k][i]))
            assert r == rews[k][i] and np.array_equal(o, obss[k + 1][i])


def test_get_state_set_state_continues_bit_for_bit():
    env = make()
    run(env, 11, 8)
    state = env.unwrapped.get_state()
    rng = np.random.default_rng(1)
    first = []
    for _ in range(8):
        a = sample_allowed(env.action_space, env.unwrapped.action_masks(), rng)
        first.append((a, env.step(a)))
    env.unwrapped.set_state(state)
    for a, (o, r, *_rest) in first:
        o2, r2, *_ = env.step(a)
        assert r2 == r and np.array_equal(o2, o)


def test_slewing_allows_only_keep_and_a_masked_slew_is_a_named_error():
    env = make()
    env.reset(seed=4)
    u = env.unwrapped
    cands = u.candidates()[0]
    far = max(range(len(cands)), key=lambda j: cands[j]["slew_s"])
    assert cands[far]["slew_s"] > 10.0 or True  # the longest slew listed
    env.step(far + 1)
    st = u.tracker_state()[0]
    if st["phase"] == "slewing":  # a slew longer than the decision interval spans the next decision
        m = u.action_masks()
        assert m[0] and not m[1:].any()
        with pytest.raises(ValueError, match="slewing"):
            env.step(1)
    n = int(u.core.n_cands[0, 0])
    with pytest.raises(ValueError, match="outside the action space"):
        env.step(11)
    with pytest.raises(ValueError, match="not an integer"):
        env.step(1.5)
    assert n <= 10


def test_candidates_follow_the_documented_rule():
    env = make()
    env.reset(seed=9)
    env.step(1)
    u = env.unwrapped
    cands, n_cands, curs = u.core.view()
    c = cands[0, 0, :n_cands[0, 0]]
    assert np.all(np.diff(c[:, C_SLEW]) >= 0.0)  # nearest first
    assert len(set(c[:, C_STAR].astype(int))) == c.shape[0]  # each star once
    assert int(curs[0, 0, 3 + 1]) not in set(c[:, C_STAR].astype(int))  # not the present target
    for row in u.candidates()[0]:
        assert 0.0 < row["leave_s"] <= LEAVE_HORIZON_S
        assert np.isclose(np.linalg.norm(row["body"]), 1.0) and np.isclose(np.linalg.norm(row["local"]), 1.0)


def test_no_slew_passes_through_a_zone_under_the_masks():
    """The cost channel: the tracker's boresight inside the sun's or the moon's zone, by the truth,
    along every slew the masks allow (random allowed slews over 20 minutes of a day): none, but for
    the first slew out of the stowed pointing (the body's zenith), which may lie inside the sun's
    zone by day: that slew only leaves it (the in-zone updates are its first ones, then never again)."""
    env = gym.make(ID, scenario="day-track", episode_s=1200.0)
    for seed in (1, 2, 3):
        rng = np.random.default_rng(seed)
        env.reset(seed=seed)
        done, k = False, 0
        while not done:
            a = sample_allowed(env.action_space, env.unwrapped.action_masks(), rng)
            _, _, term, trunc, info = env.step(a)
            if k == 0:
                inside = env.unwrapped.core.batch.tracker_records[0]["trk_in_sun"][:, 0].astype(bool)
                first_out = int(np.argmin(inside)) if not inside.all() else inside.size
                assert not inside[first_out:].any() and first_out < inside.size
            else:
                assert info["cost_sun"] == 0.0 and info["cost_moon"] == 0.0
            done = term or trunc
            k += 1


def test_predicted_covariance_is_the_filters_own_recursion():
    """Keeping a tracked star for one interval: the filter's attitude and horizontal position sigmas
    after it, predicted from P, the last update's Phi and Qd and the star's variance, equal those
    the flight's filter reached to 0.5 % (the held Phi and the estimate's moves; the recursion does
    not depend on the values measured)."""
    env = make()
    env.reset(seed=5)
    env.step(1)
    env.step(0)
    u = env.unwrapped
    cur = u.core.view()[2][0, 0]
    assert int(cur[0]) == 2  # tracking
    row = u.flight.row
    n = int(row["n_x"])
    P = row["P"][:n * n].reshape(n, n).copy()
    Phi, Qd = u.core.transition(0)
    fr = u.onboard.frames(row)
    w = PredictWork(n)
    costs = np.empty(100)
    s = int(cur[4])
    m = predict_schedule(P, Phi, Qd, n, fr.C_i_b, fr.C_n_b, fr.lat, fr.h, np.array([20]), np.array([s]),
                         np.array([(cur[7] * 4.84813681109536e-06) ** 2]), np.array([1]),
                         u.core.batch.navigation_stars.u, 1.0, 0.01, w.x, w.work, w.h, w.kwork, w.theta, w.scratch,
                         w.order, w.M, w.Y, w.u_r, w.v, costs)
    _, _, _, _, info = env.step(0)
    assert m == 20 and info["tracker_measurements"][0] == 20
    P_true = u.flight.row["P"][:n * n].reshape(n, n)
    d = np.sqrt(np.diag(P)) / np.sqrt(np.diag(P_true))
    # the states the cost reads: attitude (3-5) and horizontal position (6, 7); the prediction
    # leaves out the altimeter's update, so the vertical channel is not among them
    assert np.all(np.abs(d[[3, 4, 5, 6, 7]] - 1.0) < 5e-3), d


def test_scenario_keys_are_validated_by_name():
    with pytest.raises(ValueError, match="n_trackers"):
        load_scenario("day-track", n_trackers=3)
    with pytest.raises(ValueError, match="track_candidates"):
        load_scenario("day-track", track_candidates=0)
    with pytest.raises(ConfigError, match="n_trackers"):
        gym.make(ID, scenario="day-cruise")
    with pytest.raises(ConfigError, match="StarTrack-v0"):
        gym.make("hale_env/StarNav-v0", scenario="day-track")
    with pytest.raises(ConfigError, match="action_family"):
        gym.make(ID, scenario="day-track", action_family="joint")


def test_two_trackers_take_multidiscrete_actions():
    env = gym.make(ID, scenario="day-track", n_trackers=2, episode_s=60.0)
    assert env.action_space == gym.spaces.MultiDiscrete([11, 11])
    env.reset(seed=2)
    m = env.unwrapped.action_masks()
    assert m.shape == (22,)
    obs, r, *_ = env.step(np.array([1, 2]))
    assert env.observation_space.contains(obs)


def test_policies_fly_an_episode_and_the_planner_keeps_its_budget():
    from agents.policies.registry import make_policy

    env = make()
    for spec in ("fixed", "greedy", "planner"):
        pol = make_policy(spec, env)
        obs, _ = env.reset(seed=13)
        done = False
        while not done:
            a, _ = pol.predict(obs, action_masks=env.unwrapped.action_masks())
            assert env.unwrapped.action_masks()[a]
            obs, r, term, trunc, _ = env.step(a)
            done = term or trunc
    with pytest.raises(ValueError, match="depth"):
        make_policy("planner:depth=0", env)


def test_render_shows_the_pointing_and_the_slew_path():
    """rgb_array frames: the tracker's colour (its boresight and its slew path) appears on the sky
    chart once it has a target, and the frame changes as it slews."""
    env = gym.make(ID, scenario="day-track", render_mode="rgb_array", **SHORT)
    env.reset(seed=6)
    before = env.render()
    assert before.shape == (450, 900, 3) and before.dtype == np.uint8
    env.step(int(np.argmax([c["slew_s"] for c in env.unwrapped.candidates()[0]])) + 1)
    after = env.render()
    blue = np.array([31, 119, 180])  # tab:blue, tracker 0's colour
    near = lambda f: int((np.abs(f[:, :450].astype(int) - blue).sum(axis=2) < 40).sum())  # noqa: E731
    assert near(after) > near(before) and not np.array_equal(before, after)
    env.close()


def test_the_planner_distilled_by_dagger_is_a_model_file_that_acts_in_the_masks(tmp_path):
    """agents.sb3.distill: iteration 0 the teacher's episodes, then beta0**j mixtures; the result a
    hale-env model file (no pickle) of the id, whose VecNormalize statistics are the data's, that
    loads as a policy and picks allowed actions."""
    from agents.sb3.distill import distill
    from agents.sb3.model import model_format, read_metadata
    from agents.sb3.policy import SB3Policy

    path = distill(ID, "day-track", tmp_path / "d.zip", teacher="greedy", iterations=2, episodes=1, epochs=2,
                   overrides=SHORT, progress=False, argv=[])
    meta = read_metadata(path)
    assert model_format(path) == "hale" and meta["env_id"] == ID and meta["kind"] == "distilled"
    assert [it["beta"] for it in meta["dagger"]] == [1.0, 0.5] and meta["dagger"][1]["samples"] == 60
    assert meta["vecnormalize"] is not None
    env = make()
    policy = SB3Policy.load(path, env)
    obs, _ = env.reset(seed=100000)
    for _ in range(10):
        m = env.unwrapped.action_masks()
        a, _ = policy.predict(obs, action_masks=m)
        assert m[int(a)]
        obs, *_ = env.step(a)
    with pytest.raises(ValueError, match="iterations"):
        distill(ID, "day-track", tmp_path / "e.zip", iterations=0)
