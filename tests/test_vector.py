"""The native vector environment flies what N single environments fly, bit for bit; episodes
save and restore exactly; environments copy and pickle (also after render)."""

import copy
import pickle

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import hale_env  # noqa: F401  (registers the ids)
from hale_env.envs import NAV_IDS as ENV_IDS  # the StarNav ids: StarTrack-v0's contract is tests/test_star_track.py
from hale_env.envs.actions import sample_allowed
from hale_env.envs.star_nav import N_OBS

IDS = sorted(ENV_IDS)
EPISODE = {"episode_s": 300.0}  # five decisions: a dozen steps cross two autoresets


def single(env_id, **kw):
    return gymnasium.make(env_id, scenario="day-cruise", **{**EPISODE, **kw})


def vector(env_id, n, **kw):
    return gymnasium.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", scenario="day-cruise",
                              **{**EPISODE, **kw})


def n_mask(space):
    return int(space.n) if isinstance(space, gymnasium.spaces.Discrete) else int(space.nvec.sum())


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("env_id", IDS)
def test_the_vector_env_is_n_single_envs_bit_for_bit_across_autoresets(env_id, mode):
    n = 3
    venv = vector(env_id, n, autoreset_mode=mode)
    envs = [single(env_id) for _ in range(n)]
    assert venv.metadata["autoreset_mode"] == mode
    assert venv.single_observation_space == envs[0].observation_space
    assert venv.single_action_space == envs[0].action_space
    obs, _ = venv.reset(seed=5)
    assert obs.shape == (n, N_OBS) and obs.dtype == np.float32 and venv.observation_space.contains(obs)
    for i, e in enumerate(envs):
        o, _ = e.reset(seed=5 + i)
        assert np.array_equal(obs[i], o)
    assert not np.array_equal(obs[0], obs[1]), "the envs must fly different episodes"
    rng = np.random.default_rng(1)
    pending = np.zeros(n, bool)
    ends = 0
    for _ in range(13):
        masks = venv.action_masks()
        assert masks.shape == (n, n_mask(venv.single_action_space)) and masks.dtype == bool
        for i, e in enumerate(envs):
            assert np.array_equal(masks[i], e.unwrapped.action_masks())
        actions = [sample_allowed(venv.single_action_space, masks[i], rng) for i in range(n)]
        obs, rew, term, trunc, info = venv.step(np.array(actions))
        assert venv.observation_space.contains(obs)
        for i, e in enumerate(envs):
            if pending[i]:  # NEXT_STEP: this step reset env i and ignored its action
                o, _ = e.reset()
                assert rew[i] == 0.0 and not term[i] and not trunc[i]
                assert not info.get("_horizontal_error_m", np.zeros(n, bool))[i]
            else:
                o, r, te, tr, inf = e.step(actions[i])
                assert (rew[i], term[i], trunc[i]) == (r, te, tr)
                assert info["horizontal_error_m"][i] == inf["horizontal_error_m"] and info["_horizontal_error_m"][i]
                assert info["cost"][i] == inf["cost"]
                if te or tr:
                    ends += 1
                    if mode == AutoresetMode.SAME_STEP:
                        assert info["_final_obs"][i] and np.array_equal(info["final_obs"][i], o)
                        assert info["final_info"]["horizontal_error_m"][i] == inf["horizontal_error_m"]
                        o, _ = e.reset()
            assert np.array_equal(obs[i], o), f"env {i} differs from its single environment"
        pending = (term | trunc) if mode == AutoresetMode.NEXT_STEP else np.zeros(n, bool)
    assert ends >= 2 * n, "the run must cross every env's autoreset at least twice"


def test_the_vector_env_honours_gymnasiums_vector_contract():
    """What Gymnasium's vector API promises: batched spaces, per-key info masks, seeding that
    repeats, and errors that name a wrong call."""
    venv = vector("hale_env/StarNav-v0", 2)
    assert venv.num_envs == 2
    assert venv.observation_space == gymnasium.vector.utils.batch_space(venv.single_observation_space, 2)
    assert venv.action_space == gymnasium.vector.utils.batch_space(venv.single_action_space, 2)
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros(2, dtype=np.int64))
    a, _ = venv.reset(seed=7)
    b, _ = venv.reset(seed=7)
    c, _ = venv.reset(seed=[7, 8])
    assert np.array_equal(a, b) and np.array_equal(a, c)
    with pytest.raises(ValueError, match="one action per env"):
        venv.step(np.zeros(3, dtype=np.int64))
    for wrong in (0, np.int64(1), None, [], np.zeros((), dtype=np.int64)):  # a single env's action, or none
        with pytest.raises(ValueError, match=r"one action per env \(2\)"):
            venv.step(wrong)
    with pytest.raises(ValueError, match="one seed per env"):
        venv.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="autoreset_mode"):
        vector("hale_env/StarNav-v0", 2, autoreset_mode="sometimes")
    _, rew, term, trunc, info = venv.step(venv.action_space.sample())
    assert rew.shape == term.shape == trunc.shape == (2,) and rew.dtype == np.float64
    assert term.dtype == trunc.dtype == bool
    for key in ("horizontal_error_m", "cost", "sensor_set"):
        assert info[key].shape == (2,) and info[f"_{key}"].all()
    venv.close()


def test_the_sb3_adapter_passes_sb3s_checks_and_never_sees_a_nan():
    """SB3's VecEnv contract through agents.sb3.vec.HaleVecEnv: spaces, dones with
    terminal_observation and TimeLimit.truncated at the episode's end, masks per env, and no NaN
    or inf in observations or rewards (SB3's VecCheckNan raises on one)."""
    pytest.importorskip("sb3_contrib")
    from sb3_contrib.common.maskable.utils import get_action_masks
    from stable_baselines3.common.vec_env import VecCheckNan

    from agents.sb3.vec import HaleVecEnv

    venv = VecCheckNan(HaleVecEnv("hale_env/StarNav-v0", "day-cruise", 2, overrides=EPISODE), raise_exception=True)
    venv.seed(3)
    obs = venv.reset()
    assert obs.shape == (2, N_OBS) and venv.observation_space.contains(obs[0])
    rng = np.random.default_rng(0)
    dones_seen = 0
    for step in range(6):
        masks = get_action_masks(venv)
        assert masks.shape == (2, 6)
        obs, rew, dones, infos = venv.step(np.array([sample_allowed(venv.action_space, m, rng) for m in masks]))
        assert len(infos) == 2 and rew.shape == dones.shape == (2,)
        for i in np.flatnonzero(dones):
            dones_seen += 1
            assert infos[i]["TimeLimit.truncated"] is True
            assert infos[i]["terminal_observation"].shape == (N_OBS,)
            assert not np.array_equal(infos[i]["terminal_observation"], obs[i]), "the new episode's first obs"
    assert dones_seen == 2, "both 5-decision episodes end at the fifth step"
    venv.close()


def test_maskable_ppo_learns_the_same_weights_on_the_native_and_the_process_vector_env(tmp_path):
    """hale-env train's default (the native vector env) flies exactly what SB3's own vector env of
    single environments flies: the same short MaskablePPO run gives the same weights, bit for bit."""
    pytest.importorskip("sb3_contrib")
    import torch

    from agents.sb3 import algo_class, make_vec_env

    torch.set_num_threads(1)
    weights = []
    for vec in ("native", "dummy"):
        venv = make_vec_env("hale_env/StarNav-v0", "day-cruise", n_envs=2, seed=4, algo="maskable-ppo",
                            overrides=EPISODE, vec=vec, monitor_dir=tmp_path / vec)
        model = algo_class("maskable-ppo")("MlpPolicy", venv, n_steps=16, batch_size=16, n_epochs=1, seed=4,
                                           device="cpu")
        model.learn(total_timesteps=64)
        weights.append([p.detach().clone() for p in model.policy.parameters()])
        venv.close()
    for a, b in zip(*weights):
        assert torch.equal(a, b), "native and DummyVecEnv training must give identical weights"


def _fly(env, actions):
    trace = []
    for a in actions:
        o, r, te, tr, info = env.step(a)
        trace += [o, r, te, tr, info["horizontal_error_m"], info["attitude_rms_arcsec"], info["cost"]]
    return trace


def _same(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert np.array_equal(np.asarray(x), np.asarray(y)), "the continuation is not bit-identical"


@pytest.mark.parametrize("env_id", IDS)
def test_set_state_continues_bit_for_bit_here_and_in_another_env(env_id):
    env = single(env_id, episode_s=1200.0)
    env.reset(seed=3)
    rng = np.random.default_rng(2)
    space = env.action_space
    for _ in range(4):
        env.step(sample_allowed(space, env.unwrapped.action_masks(), rng))
    blob = pickle.dumps(env.unwrapped.get_state())
    assert len(blob) < 100_000, f"a saved state should be small, got {len(blob)} bytes"
    actions = [sample_allowed(space, np.ones(n_mask(space), bool), rng) for _ in range(6)]
    first = _fly(env, actions)
    env.unwrapped.set_state(pickle.loads(blob))
    _same(first, _fly(env, actions))
    other = single(env_id, episode_s=1200.0)
    other.reset(seed=99)
    other.unwrapped.set_state(pickle.loads(blob))
    _same(first, _fly(other, actions))


def test_a_vector_envs_flight_saved_and_restored_in_another_slot_continues_bit_for_bit():
    a = vector("hale_env/StarNav-v0", 3, episode_s=1200.0)
    a.reset(seed=1)
    for _ in range(3):
        a.step(np.array([1, 2, 3]))
    saved = pickle.loads(pickle.dumps(a.get_state(2)))
    b = vector("hale_env/StarNav-v0", 2, episode_s=1200.0)
    b.reset(seed=50)
    b.set_state(0, saved)
    for k in range(5):
        oa, ra, *_ = a.step(np.array([0, 1, k % 6]))
        ob, rb, *_ = b.step(np.array([k % 6, 4]))
        assert np.array_equal(oa[2], ob[0]) and ra[2] == rb[0]


def test_an_env_copies_and_pickles_after_render_and_the_copies_fly_the_same():
    env = single("hale_env/StarNav-v0", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(1)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3
    twin = copy.deepcopy(env)
    thawed = pickle.loads(pickle.dumps(env))
    outs = [e.step(4)[:2] for e in (env, twin, thawed)]
    for o, r in outs[1:]:
        assert np.array_equal(o, outs[0][0]) and r == outs[0][1]
    assert np.array_equal(twin.render(), env.render()), "a copy draws what the original draws"


def test_an_episodes_memory_does_not_grow_with_its_length():
    """A 7-day episode holds the sun and moon a chunk at a time, as a 4 h one does: its saved
    state is no larger (bench/bench_memory.py measures what the flight holds)."""
    sizes = {}
    for ep in (4 * 3600.0, 7 * 86400.0):
        env = single("hale_env/StarNav-v0", episode_s=ep)
        env.reset(seed=0)
        for _ in range(3):
            env.step(0)
        sizes[ep] = len(pickle.dumps(env.unwrapped.get_state()))
    assert sizes[7 * 86400.0] <= 1.10 * sizes[4 * 3600.0], sizes


@pytest.mark.parametrize("env_id", ["hale_env/StarNav-v0", "hale_env/StarNavManoeuvre-v0"])
def test_the_vector_envs_filter_covariances_are_each_single_envs_bit_for_bit(env_id):
    """``filter_covariance()`` (N, n, n) holds in row i what the single environment seeded s + i
    gives, step after step."""
    n = 2
    venv = vector(env_id, n)
    envs = [single(env_id) for _ in range(n)]
    with pytest.raises(RuntimeError, match="reset"):
        venv.filter_covariance()
    venv.reset(seed=11)
    for i, e in enumerate(envs):
        e.reset(seed=11 + i)
    rng = np.random.default_rng(2)
    for _ in range(3):
        P = venv.filter_covariance()
        assert P.shape[0] == n and P.shape[1] == P.shape[2]
        for i, e in enumerate(envs):
            assert np.array_equal(P[i], e.unwrapped.filter_covariance())
        P[:] = 0.0  # a copy
        assert (venv.filter_covariance().diagonal(axis1=1, axis2=2) > 0).all()
        masks = venv.action_masks()
        actions = np.array([sample_allowed(venv.single_action_space, masks[i], rng) for i in range(n)])
        venv.step(actions)
        for i, e in enumerate(envs):
            e.step(actions[i])
    P = venv.filter_covariance()
    assert np.array_equal(P[0], envs[0].unwrapped.filter_covariance())
    assert not np.array_equal(P[0], P[1]), "the envs must fly different episodes (the same P0, then their own)"


def test_the_sb3_adapter_hands_on_each_flights_filter_covariance():
    from agents.sb3.vec import HaleVecEnv

    adapter = HaleVecEnv("hale_env/StarNav-v0", "day-cruise", 2, EPISODE)
    adapter.seed(7)
    adapter.reset()
    env = single("hale_env/StarNav-v0")
    env.reset(seed=8)
    for _ in range(2):
        P = adapter.filter_covariance()
        assert P.shape[0] == 2 and np.array_equal(P[1], env.unwrapped.filter_covariance())
        adapter.step(np.array([0, 0]))
        env.step(0)
