"""A trained Stable-Baselines3 model as a hale-env policy.

:class:`SB3Policy` puts a loaded model behind the ``predict(...)`` every hale-env policy answers,
in the environment's own action space and obeying ``action_masks``; :class:`FrameStack` stacks
the observations of a model trained on stacked ones (SB3's VecFrameStack) as it saw them in
training; :class:`MlpActor` is the actor network of an MLP actor-critic model in numpy, which
answers a deterministic decision without torch's per-call overhead (one observation: some
20 microseconds against Stable-Baselines3's ``predict`` of 0.5 ms).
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


def _relu(x: np.ndarray) -> np.ndarray:
    return np.maximum(x, np.float32(0.0))


class MlpActor:
    """The actor of an MLP actor-critic model (PPO, A2C, MaskablePPO with ``MlpPolicy``) in numpy:
    the policy network's layers and the action head, their weights copied once as float32 (the
    dtype torch computes in), answering the deterministic action of a batch of observations.

    The answer is the model's: per row (per component for MultiDiscrete) the allowed action of
    the highest logit, with a disallowed logit replaced by -1e8 as sb3-contrib's masked
    distribution replaces it, so that a row with nothing allowed answers 0 as it does; the
    softmax that torch applies before its argmax is monotone and is left out. The matrix
    products are numpy's (OpenBLAS) rather than torch's, so a logit may differ from torch's in
    its last bits; the actions agree unless two allowed logits agree to float32 rounding
    (tests/test_sb3_fast_inference.py compares them on flown observations of every committed
    model).

    :meth:`of` returns None for a model outside that form (another feature extractor, an
    activation other than tanh, ReLU or identity, a continuous or recurrent policy, a
    non-vector observation), which :class:`SB3Policy` then answers through torch."""

    _MASKED = np.float32(-1e8)

    def __init__(self, layers: list, head: tuple[np.ndarray, np.ndarray], nvec: np.ndarray, discrete: bool,
                 start: int):
        self.layers = layers  # [(W^T (in, out), b (out,), activation or None), ...]
        self.head = head
        self.nvec = nvec  # the components' action counts; one component for Discrete
        self.discrete = discrete
        self.start = int(start)
        self.width = int(nvec.sum())  # logits (and mask entries) per observation
        self._cuts = np.cumsum(nvec)[:-1]  # where one component's logits end and the next's begin

    @classmethod
    def of(cls, model) -> "MlpActor | None":
        """The numpy actor of ``model``, or None where the model is not of the form it covers."""
        try:
            from stable_baselines3.common.distributions import CategoricalDistribution, MultiCategoricalDistribution
            from stable_baselines3.common.policies import ActorCriticPolicy
            from stable_baselines3.common.preprocessing import is_image_space
            from stable_baselines3.common.torch_layers import FlattenExtractor
            from torch import nn
        except ImportError:  # pragma: no cover - the [rl] extra brings them
            return None
        kinds: tuple = (ActorCriticPolicy,)
        try:
            from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy
            kinds += (MaskableActorCriticPolicy,)
        except ImportError:  # pragma: no cover - the [rl] extra brings it
            pass
        policy = getattr(model, "policy", None)
        if type(policy).__name__.startswith("Recurrent") or not isinstance(policy, kinds):
            return None
        space = policy.observation_space
        if (not isinstance(space, spaces.Box) or len(space.shape) != 1 or is_image_space(space)
                or not np.issubdtype(space.dtype, np.floating)):
            return None
        extractor = policy.pi_features_extractor
        if type(extractor) is not FlattenExtractor:
            return None
        if not isinstance(policy.action_dist, (CategoricalDistribution, MultiCategoricalDistribution)):
            # sb3-contrib's masked distributions are their own classes: match them by name
            if type(policy.action_dist).__name__ not in ("MaskableCategoricalDistribution",
                                                            "MaskableMultiCategoricalDistribution"):
                return None
        activations = {nn.Tanh: np.tanh, nn.ReLU: _relu, nn.Identity: None}
        layers: list = []
        for module in policy.mlp_extractor.policy_net:
            if type(module) is nn.Linear:
                layers.append([module.weight.detach().cpu().numpy().astype(np.float32).T.copy(),
                               module.bias.detach().cpu().numpy().astype(np.float32).copy(), None])
            elif type(module) in activations and layers and layers[-1][2] is None:
                layers[-1][2] = activations[type(module)]
            else:
                return None
        net = policy.action_net
        if type(net) is not nn.Linear:
            return None
        head = (net.weight.detach().cpu().numpy().astype(np.float32).T.copy(),
                net.bias.detach().cpu().numpy().astype(np.float32).copy())
        action_space = policy.action_space
        discrete = isinstance(action_space, spaces.Discrete)
        if discrete:
            nvec, start = np.array([int(action_space.n)]), int(action_space.start)
        elif isinstance(action_space, spaces.MultiDiscrete) and action_space.nvec.ndim == 1 \
                and not np.any(getattr(action_space, "start", 0)):
            nvec, start = np.asarray(action_space.nvec, dtype=np.int64), 0
        else:
            return None
        if head[0].shape[1] != int(nvec.sum()):
            return None
        return cls([tuple(layer) for layer in layers], head, nvec, discrete, start)

    def logits(self, obs: np.ndarray) -> np.ndarray:
        """(n, sum of the action counts) float32 logits of the (n, d) observations."""
        x = np.asarray(obs, dtype=np.float32)
        for w, b, act in self.layers:
            x = x @ w + b
            if act is not None:
                x = act(x)
        w, b = self.head
        return x @ w + b

    def act(self, obs: np.ndarray, masks: np.ndarray | None = None, empty_allows_all: bool = False) -> np.ndarray:
        """The deterministic actions of the (n, d) observations: (n,) for Discrete, (n, k) for
        MultiDiscrete; ``masks`` (n, sum of the counts) bool, the components' masks side by side.
        A row (a component) with nothing allowed answers 0, as sb3-contrib's masked distribution
        does, or with ``empty_allows_all`` its highest logit, as :class:`SB3Policy` reads a mask
        for a model that learned without masks."""
        logits = self.logits(obs)
        if masks is not None:
            masks = np.asarray(masks, dtype=bool).reshape(logits.shape)
        if self.discrete:  # one component: no split (the decision's hot path)
            parts, mparts = [logits], [masks]
        else:
            parts = np.split(logits, self._cuts, axis=1)
            mparts = [None] * len(parts) if masks is None else np.split(masks, self._cuts, axis=1)
        out = []
        for part, m in zip(parts, mparts):
            if m is not None:
                if empty_allows_all:
                    m = m | ~m.any(axis=1, keepdims=True)
                part = np.where(m, part, self._MASKED)
            out.append(np.argmax(part, axis=1))
        if self.discrete:
            return out[0] + self.start
        return np.stack(out, axis=1)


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
      choice is allowed it is the one returned;
    * with ``fast`` (the default) a deterministic decision of an MLP actor-critic model is
      answered by :class:`MlpActor`, the actor's weights as they were when this policy was made,
      in numpy; with ``fast=False``, a stochastic decision or a model of another form, through
      torch.
    """

    def __init__(self, model, action_space: spaces.Space | None = None, vecnormalize=None,
                 metadata: dict[str, Any] | None = None, seed: int | None = None, fast: bool = True):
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
        # deterministic decisions of an MLP actor-critic in numpy (MlpActor), the rest through torch
        self._actor = MlpActor.of(model) if fast and not self._dqn else None

    @classmethod
    def load(cls, path: str | Path, env: gym.Env | None = None, seed: int | None = None,
             check_scenario: bool = True, trust: bool = False, fast: bool = True) -> "SB3Policy":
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
        return cls(model, action_space, load_vecnormalize(path, meta, trust=trust), meta, seed, fast)

    @property
    def name(self) -> str:
        return f"sb3-{self.metadata.get('algo', type(self.model).__name__.lower())}"

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True,
                action_masks=None):
        from stable_baselines3.common.utils import is_vectorized_observation

        obs = np.asarray(observation, dtype=self.observation_space.dtype)
        if self.vecnormalize is not None:
            obs = self._normalised(obs)
        vectorized = is_vectorized_observation(obs, self.observation_space)
        if self._stack is not None:
            stacked = self._stack(obs if vectorized else obs[None], episode_start)
            obs, vectorized = (stacked, True) if vectorized else (stacked[0], False)
        if self._actor is not None and deterministic and state is None:
            batch = obs if vectorized else obs[None]
            masks = None
            if action_masks is not None:
                masks = np.asarray(action_masks, dtype=bool)
                width = self._actor.width
                if masks.size != batch.shape[0] * width:
                    raise ValueError(f"action_masks has shape {masks.shape}; {batch.shape[0]} observation(s) of this "
                                     f"model's action space {self.action_space} need {width} entries each")
                masks = masks.reshape(batch.shape[0], width)
            action = self._actor.act(batch, masks, empty_allows_all=not self._maskable)
            if not vectorized:
                action = action[0]
        elif self._maskable:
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

    def _normalised(self, obs: np.ndarray) -> np.ndarray:
        """``obs`` normalised by the model's VecNormalize statistics: for one array of
        statistics VecNormalize's own arithmetic (clip((obs - mean) / sqrt(var + eps))) written
        out, without the deep copy its ``normalize_obs`` makes of the input first."""
        vn = self.vecnormalize
        rms = getattr(vn, "obs_rms", None)
        if vn.norm_obs and isinstance(obs, np.ndarray) and hasattr(rms, "mean") and hasattr(rms, "var"):
            out = np.clip((obs - rms.mean) / np.sqrt(rms.var + vn.epsilon), -vn.clip_obs, vn.clip_obs)
        else:
            out = vn.normalize_obs(obs)
        return out.astype(self.observation_space.dtype)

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


__all__ = ["FrameStack", "MlpActor", "SB3Policy"]
