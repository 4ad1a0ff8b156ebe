"""A hand-written policy over a native vector environment: one copy per env, one call for all.

A hand-written policy is built for one environment (:mod:`agents.policies.base`). ``RowPolicies``
builds one copy per env of a native vector environment, each on that env's row view
(:meth:`hale_env.envs.vector.StarNavVectorEnv.row`), and answers ``predict`` for the batch: the
(N, ...) observations, masks and ``episode_start`` in, the N actions out, each row's the copy's
choice for its flight. The vector environment then flies the N flights in one call, so a trial of
the tuner (:mod:`agents.tuning`) or an evaluation's batch costs one batched flight per decision,
and each row's actions are those the policy takes in a single environment on the same seed::

    envs = gymnasium.make_vec("hale_env/StarNav-v0", num_envs=8, vectorization_mode="vector_entry_point",
                              scenario="day-cruise")
    policy = RowPolicies(envs, lambda env: GreedySkyPolicy(env, margin=0.3))
    results = agents.evaluation.rollout(policy, envs, seeds=range(8))

A finished row (``live`` False, which :func:`agents.evaluation.rollout` passes) is not asked: its
action is the first its mask allows (the vector environment ignores it and resets the env).
"""

from __future__ import annotations

from typing import Callable

import numpy as np


class RowPolicies:
    """``factory(row_env)`` per env of ``envs`` (a native vector environment); ``predict`` for all."""

    accepts_live = True  # agents.evaluation.rollout tells which rows are still flying

    def __init__(self, envs, factory: Callable, name: str | None = None):
        if not callable(getattr(envs, "row", None)):
            raise TypeError(f"RowPolicies needs a native hale-env vector environment (with row(i)), got {envs!r}")
        self.envs = envs
        self.rows = [factory(envs.row(i)) for i in range(envs.num_envs)]
        for p in self.rows:
            if hasattr(p, "reset_episode"):
                raise ValueError(f"{type(p).__name__} draws its random numbers per episode: fly it in single "
                                 f"environments")
        self.name = name or getattr(self.rows[0], "name", None) or type(self.rows[0]).__name__

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True,
                action_masks=None, live=None):
        n = self.envs.num_envs
        obs = np.asarray(observation)
        if obs.shape[0] != n:
            raise ValueError(f"RowPolicies over {n} envs got {obs.shape[0]} observations")
        masks = np.asarray(self.envs.action_masks() if action_masks is None else action_masks, dtype=bool)
        masks = masks.reshape(n, -1)
        start = np.zeros(n, dtype=bool) if episode_start is None else np.asarray(episode_start, dtype=bool).reshape(n)
        live = np.ones(n, dtype=bool) if live is None else np.asarray(live, dtype=bool).reshape(n)
        space = self.envs.single_action_space
        actions = []
        for i in range(n):
            if live[i]:
                a, _ = self.rows[i].predict(obs[i], state=None, episode_start=np.array([start[i]]),
                                            deterministic=deterministic, action_masks=masks[i])
            else:
                a = _first_allowed(space, masks[i])
            actions.append(np.asarray(a, dtype=np.int64))
        return np.stack(actions), state


def _first_allowed(space, mask: np.ndarray):
    """The first action each part of ``mask`` allows (an idle row's placeholder)."""
    nvec = np.atleast_1d(getattr(space, "nvec", getattr(space, "n", None)))
    parts = np.split(mask, np.cumsum(nvec)[:-1])
    first = [int(np.flatnonzero(p)[0]) if p.any() else 0 for p in parts]
    return first[0] if nvec.size == 1 and not hasattr(space, "nvec") else np.array(first, dtype=np.int64)


__all__ = ["RowPolicies"]
