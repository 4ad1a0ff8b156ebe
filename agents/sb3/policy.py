"""A trained Stable-Baselines3 model as a hale-env policy.

:class:`SB3Policy` puts a loaded model behind the ``predict(...)`` every hale-env policy answers,
in the environment's own action space and obeying ``action_masks``; :class:`FrameStack` stacks
the observations of a model trained on stacked ones (SB3's VecFrameStack) as it saw them in
training.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from hale_env.envs.actions import flat_mask, flat_to_multi

from ..common import space_from_description
from .model import (action_space_difference, check_model_fits_its_scenario, frame_stack_of, load_model,
                    load_vecnormalize, model_zip, read_metadata, require_trust, resolve_model_path)

class FrameStack:
    """The last ``k`` observations of each of a batch of episodes side by side, oldest first, as
    SB3's VecFrameStack gives them in training: an episode's first observation sits after
    ``k - 1`` frames of zeros. ``episode_start`` marks the rows whose episode starts with this
    observation; None means none does (as SB3's recurrent ``predict`` reads it), except on the
    first call or a new batch size, which start every row."""

    def __init__(self, k: int):
        self.k = k
        self.stacked: np.ndarray | None = None

    def __call__(self, obs: np.ndarray, episode_start) -> np.ndarray:
        n, width = obs.shape
        fresh = self.stacked is None or self.stacked.shape[0] != n
        if episode_start is None:
            starts = np.full(n, fresh)
        else:
            starts = np.broadcast_to(np.asarray(episode_start, dtype=bool), (n,))
        if fresh:
            if not starts.all():
                raise ValueError(f"a frame-stacked model ({self.k} observations) must be told where its episodes "
                                 f"start: pass episode_start=True with the first observation of each episode")
            self.stacked = np.zeros((n, width * self.k), dtype=obs.dtype)
        self.stacked = np.roll(self.stacked, -width, axis=1)
        self.stacked[starts] = 0
        self.stacked[:, -width:] = obs
        return self.stacked.copy()


class SB3Policy:
    """A trained model behind the ``predict`` of every hale-env policy, acting in the
    environment's own action space.

    ``predict(observation, state=None, episode_start=None, deterministic=True,
    action_masks=None) -> (action, state)`` for one observation or a batch:

    * a DQN model on the flat id of a MultiDiscrete space answers MultiDiscrete actions;
    * observations are normalised by the model's VecNormalize statistics if it was trained so;
    * a model trained on stacked observations (hyperparameter ``frame_stack`` K) is given the
      last K observations of each episode, stacked here as in training (:class:`FrameStack`):
      pass ``episode_start=True`` with an episode's first observation (the evaluation harness
      does, as SB3's ``evaluate_policy`` does);
    * ``action_masks`` (the environment's convention: for MultiDiscrete the component masks
      concatenated) go to MaskablePPO as they are. PPO and A2C, which learned without masks,
      choose the highest-probability allowed action of their action distribution (per component
      for MultiDiscrete, whose components are independent), or sample from that distribution
      renormalised over the allowed actions when ``deterministic=False``; DQN chooses the
      allowed action with the highest Q-value (epsilon-greedy among the allowed actions, with
      the model's final exploration rate, when ``deterministic=False``). Where the model's own
      choice is allowed it is the one returned.
    """

    def __init__(self, model, action_space: spaces.Space | None = None, vecnormalize=None,
                 metadata: dict[str, Any] | None = None, seed: int | None = None):
        from sb3_contrib import MaskablePPO
        from stable_baselines3 import DQN

        self.model = model
        self.action_space = action_space if action_space is not None else model.action_space
        self.metadata = dict(metadata or {})
        k = frame_stack_of(self.metadata)
        self._stack = FrameStack(k) if k > 1 else None
        self.observation_space = model.observation_space
        if k > 1:  # the environment's observation, one frame of the model's; VecFrameStack builds the
            # stacked bounds by np.repeat (each element's bound k times in a row), so every k-th is one frame's
            low, high = model.observation_space.low, model.observation_space.high
            self.observation_space = spaces.Box(low[..., ::k], high[..., ::k], dtype=model.observation_space.dtype)
        self.vecnormalize = vecnormalize
        self._maskable = isinstance(model, MaskablePPO)
        self._dqn = isinstance(model, DQN)
        self._flat = isinstance(self.action_space, spaces.MultiDiscrete) and isinstance(model.action_space, spaces.Discrete)
        problem = action_space_difference(model.action_space, self.action_space)
        if problem:
            raise ValueError(f"action space differs: {problem}")
        self._rng = np.random.default_rng(seed)

    @classmethod
    def load(cls, path: str | Path, env: gym.Env | None = None, seed: int | None = None,
             check_scenario: bool = True, trust: bool = False) -> "SB3Policy":
        """The policy of a model saved by :func:`agents.sb3.model.save_model` (``path``, or
        ``builtin:ID`` for the committed model of an id), checked against ``env`` if given (its
        id and spaces) and, with ``check_scenario``, against the scenario it was trained on: a
        model whose scenario has changed since is refused (:func:`agents.common.scenario_change`).
        A Stable-Baselines3 zip, whose loading unpickles (runs code from the file), is refused
        unless ``trust=True``."""
        path = model_zip(resolve_model_path(path))
        require_trust(path, trust)
        meta = read_metadata(path)
        if check_scenario:
            check_model_fits_its_scenario(path, meta)
        model = load_model(path, env=env, trust=trust)
        if env is not None:
            action_space = env.action_space
        elif "action_space" in meta:
            action_space = space_from_description(meta["action_space"])
        else:
            action_space = model.action_space
        return cls(model, action_space, load_vecnormalize(path, meta, trust=trust), meta, seed)

    @property
    def name(self) -> str:
        return f"sb3-{self.metadata.get('algo', type(self.model).__name__.lower())}"

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True,
                action_masks=None):
        from stable_baselines3.common.utils import is_vectorized_observation

        obs = np.asarray(observation, dtype=self.observation_space.dtype)
        if self.vecnormalize is not None:
            obs = self.vecnormalize.normalize_obs(obs).astype(self.observation_space.dtype)
        vectorized = is_vectorized_observation(obs, self.observation_space)
        if self._stack is not None:
            stacked = self._stack(obs if vectorized else obs[None], episode_start)
            obs, vectorized = (stacked, True) if vectorized else (stacked[0], False)
        if self._maskable:
            action, state = self.model.predict(obs, state, episode_start, deterministic, action_masks=action_masks)
        elif action_masks is None:
            action, state = self.model.predict(obs, state, episode_start, deterministic)
            if self._flat:
                action = flat_to_multi(action, self.action_space.nvec)
        else:
            batch = obs if vectorized else obs[None]
            masks = np.asarray(action_masks, dtype=bool).reshape(batch.shape[0], -1)
            action = self._dqn_masked(batch, masks, deterministic) if self._dqn else self._ac_masked(batch, masks, deterministic)
            if not vectorized:
                action = action[0]
        return np.asarray(action, dtype=np.int64), state

    # masked choices for the algorithms that learned without masks

    def _choose(self, probs: np.ndarray, mask: np.ndarray, deterministic: bool) -> np.ndarray:
        """Per row, the allowed action of highest probability, or one drawn from the allowed ones
        (a row with nothing allowed counts as all allowed)."""
        mask = mask | ~mask.any(axis=1, keepdims=True)
        p = np.where(mask, probs, 0.0)
        if deterministic:
            return np.argmax(np.where(mask, probs, -np.inf), axis=1)
        p = p / p.sum(axis=1, keepdims=True)
        return np.array([self._rng.choice(p.shape[1], p=row) for row in p])

    def _ac_masked(self, obs: np.ndarray, masks: np.ndarray, deterministic: bool) -> np.ndarray:
        import torch as th

        policy = self.model.policy
        policy.set_training_mode(False)
        obs_t, _ = policy.obs_to_tensor(obs)
        with th.no_grad():
            dist = policy.get_distribution(obs_t).distribution
        if isinstance(self.action_space, spaces.Discrete):
            return self._choose(dist.probs.cpu().numpy(), masks, deterministic) + int(self.action_space.start)
        nvec = self.action_space.nvec
        parts = np.split(masks, np.cumsum(nvec)[:-1], axis=1)
        return np.stack([self._choose(d.probs.cpu().numpy(), m, deterministic) for d, m in zip(dist, parts)], axis=1)

    def _dqn_masked(self, obs: np.ndarray, masks: np.ndarray, deterministic: bool) -> np.ndarray:
        import torch as th

        policy = self.model.policy
        policy.set_training_mode(False)
        obs_t, _ = policy.obs_to_tensor(obs)
        with th.no_grad():
            q = policy.q_net(obs_t).cpu().numpy()
        mask = flat_mask(masks, self.action_space.nvec) if self._flat else masks
        mask = mask | ~mask.any(axis=1, keepdims=True)
        best = np.argmax(np.where(mask, q, -np.inf), axis=1)
        if not deterministic:
            explore = self._rng.random(len(best)) < self.model.exploration_rate
            for k in np.flatnonzero(explore):
                best[k] = self._rng.choice(np.flatnonzero(mask[k]))
        if self._flat:
            return flat_to_multi(best, self.action_space.nvec)
        return best + int(getattr(self.action_space, "start", 0))


__all__ = ["FrameStack", "SB3Policy"]
