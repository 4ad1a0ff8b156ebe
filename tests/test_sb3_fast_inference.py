"""The numpy actor (agents/sb3/policy.py, MlpActor) answers the model's own deterministic
decision: on the observations every committed model meets when it flies its own id, with the
environment's masks, other masks (rows with nothing allowed among them) and none, and on the
batch of them at once, its actions are the ones Stable-Baselines3's torch path gives; so are those
of models that learned without masks (PPO, A2C; tanh and ReLU; Discrete and MultiDiscrete). A
model outside the form it covers is answered through torch."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from torch import nn

import hale_env  # noqa: F401
from agents.sb3 import SB3Policy
from agents.sb3.model import builtin_dir, read_metadata
from agents.sb3.policy import MlpActor

COMMITTED = sorted(p.name for p in builtin_dir().glob("*.zip"))
STEPS = {"hale_env/StarTrack-v0": 60}  # decisions flown per seed (10 s each there, 60 s elsewhere)


def _both(path, env):
    fast = SB3Policy.load(path, env)
    slow = SB3Policy.load(path, env, fast=False)
    assert fast._actor is not None and slow._actor is None
    return fast, slow


def _other_masks(rng: np.random.Generator, n: int, width: int) -> np.ndarray:
    masks = rng.random((n, width)) < 0.5
    masks[0] = False  # nothing allowed: sb3-contrib's masked distribution answers 0
    masks[1] = True
    return masks


@pytest.mark.parametrize("name", COMMITTED)
def test_every_committed_model_decides_the_same_in_numpy_as_in_torch_on_its_own_flights(name):
    """Two short flights of the model's id flown by the model (torch's answers flown); at every
    decision both paths' actions with the env's mask, with no mask, and with random masks."""
    meta = read_metadata(builtin_dir() / name)
    env_id = meta["env_id"]
    env = gym.make(env_id, scenario=meta["scenario"])
    fast, slow = _both(builtin_dir() / name, env)
    rng = np.random.default_rng(7)
    seen, masks_seen = [], []
    for seed in (100000, 100001):
        obs, _ = env.reset(seed=seed)
        for _ in range(STEPS.get(env_id, 25)):
            mask = env.unwrapped.action_masks()
            a_slow, _ = slow.predict(obs, action_masks=mask)
            a_fast, _ = fast.predict(obs, action_masks=mask)
            assert np.array_equal(a_fast, a_slow) and a_fast.dtype == a_slow.dtype == np.int64
            assert np.array_equal(fast.predict(obs)[0], slow.predict(obs)[0])
            seen.append(obs)
            masks_seen.append(mask)
            obs, _, term, trunc, _ = env.step(a_slow)
            if term or trunc:
                break
    batch, masks = np.stack(seen), np.stack(masks_seen)
    assert len(batch) >= 40
    if fast.vecnormalize is not None:  # the normalisation written out is VecNormalize's, to the bit
        expected = fast.vecnormalize.normalize_obs(batch).astype(np.float32)
        assert np.array_equal(fast._normalised(batch), expected)
        assert np.array_equal(fast._normalised(batch[3]), expected[3])
    assert np.array_equal(fast.predict(batch, action_masks=masks)[0], slow.predict(batch, action_masks=masks)[0])
    # the batch answer is every row's own answer
    rows = np.stack([fast.predict(o, action_masks=m)[0] for o, m in zip(batch, masks)])
    assert np.array_equal(fast.predict(batch, action_masks=masks)[0], rows)
    other = _other_masks(rng, len(batch), masks.shape[1])
    a_fast, a_slow = fast.predict(batch, action_masks=other)[0], slow.predict(batch, action_masks=other)[0]
    assert np.array_equal(a_fast, a_slow)
    # nothing allowed (row 0): the masked distribution's uniform answer, action 0 (of each component)
    assert not np.any(a_fast[0])
    # the environment's masks are obeyed
    actions = fast.predict(batch, action_masks=masks)[0].reshape(len(batch), -1)
    space = env.action_space
    nvec = np.atleast_1d(space.nvec if isinstance(space, gym.spaces.MultiDiscrete) else space.n)
    offsets = np.concatenate([[0], np.cumsum(nvec)[:-1]])
    assert masks[np.arange(len(batch))[:, None], actions + offsets].all()
    env.close()


@pytest.mark.parametrize("algo,activation,env_id", [
    ("ppo", nn.Tanh, "hale_env/StarNav-v0"),
    ("a2c", nn.ReLU, "hale_env/StarNav-v0"),
    ("ppo", nn.ReLU, "hale_env/StarNavJoint-v0"),
    ("maskable-ppo", nn.Tanh, "hale_env/StarNavJoint-v0"),
])
def test_models_that_learned_with_or_without_masks_decide_the_same_in_numpy(algo, activation, env_id):
    """Untrained networks (any weights must agree): random observations in the box, the env's
    action space, random masks with an empty row, and none. Without masks learned, a row with
    nothing allowed counts as all allowed (the model's own choice), as SB3Policy reads it."""
    from sb3_contrib import MaskablePPO
    from stable_baselines3 import A2C, PPO

    env = gym.make(env_id, scenario="day-cruise")
    cls = {"ppo": PPO, "a2c": A2C, "maskable-ppo": MaskablePPO}[algo]
    model = cls("MlpPolicy", env, seed=3, device="cpu",
                policy_kwargs={"net_arch": [32, 24], "activation_fn": activation})
    fast, slow = SB3Policy(model, env.action_space), SB3Policy(model, env.action_space, fast=False)
    assert fast._actor is not None
    rng = np.random.default_rng(11)
    box = env.observation_space
    obs = rng.uniform(box.low, box.high, size=(400, box.shape[0])).astype(np.float32)
    width = int(np.sum(env.action_space.nvec)) if hasattr(env.action_space, "nvec") else int(env.action_space.n)
    masks = _other_masks(rng, len(obs), width)
    assert np.array_equal(fast.predict(obs, action_masks=masks)[0], slow.predict(obs, action_masks=masks)[0])
    assert np.array_equal(fast.predict(obs)[0], slow.predict(obs)[0])
    assert np.array_equal(fast.predict(obs[5], action_masks=masks[5])[0], slow.predict(obs[5], action_masks=masks[5])[0])
    env.close()


def test_a_model_outside_the_numpy_form_is_answered_through_torch():
    """An activation MlpActor does not cover (ELU) and DQN: no numpy actor; the answers are the
    model's torch ones."""
    from stable_baselines3 import DQN, PPO

    env = gym.make("hale_env/StarNav-v0", scenario="day-cruise")
    elu = PPO("MlpPolicy", env, seed=0, device="cpu", policy_kwargs={"net_arch": [16], "activation_fn": nn.ELU})
    assert MlpActor.of(elu) is None
    policy = SB3Policy(elu, env.action_space)
    assert policy._actor is None
    obs, _ = env.reset(seed=1)
    with torch.no_grad():
        expected, _ = elu.predict(obs, deterministic=True)
    assert int(policy.predict(obs)[0]) == int(expected)
    dqn = DQN("MlpPolicy", env, seed=0, device="cpu", learning_starts=0, buffer_size=100)
    assert MlpActor.of(dqn) is None and SB3Policy(dqn, env.action_space)._actor is None
    env.close()


def test_a_mask_of_the_wrong_size_is_an_error_naming_the_shapes():
    env = gym.make("hale_env/StarNav-v0", scenario="day-cruise")
    policy = SB3Policy.load("builtin:StarNav-v0", env)
    obs, _ = env.reset(seed=2)
    with pytest.raises(ValueError, match=r"action_masks has shape \(5,\).*need 6 entries each"):
        policy.predict(obs, action_masks=np.ones(5, dtype=bool))
    with pytest.raises(ValueError, match=r"action_masks has shape \(3, 6\); 2 observation\(s\)"):
        policy.predict(np.stack([obs, obs]), action_masks=np.ones((3, 6), dtype=bool))
    env.close()
