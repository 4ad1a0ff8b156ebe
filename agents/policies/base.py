"""The interface every hale-env policy answers, and the corridor rule the heuristics keep.

Every policy answers the same call as a Stable-Baselines3 model (Stone Soup's sensor managers
all answer ``choose_actions``; ours all answer ``predict``), so one harness runs all of them::

    action, state = policy.predict(observation, state=None, episode_start=None,
                                   deterministic=True, action_masks=None)

* A policy is built for one environment, ``Policy(env, ...)``; ``env`` may be wrapped. It reads
  the aircraft's own view through ``env.unwrapped`` (the navigator's estimate, the ephemeris, the
  catalogue), never the truth (``flight.truth``, the errors in ``info``). ``observation`` is
  used only for its shape: a single observation gives a single action (a Python ``int`` for
  ``Discrete``, an ``int64`` array for ``MultiDiscrete``); a batch of one (a ``VecEnv`` of one
  environment) gives a batch of one action.
* ``action_masks`` (the sb3-contrib convention; for ``MultiDiscrete`` the two masks
  concatenated) is always respected; without it the policy asks ``env.unwrapped.action_masks()``.
* ``state`` is returned unchanged (the policies are not recurrent); ``deterministic`` is accepted
  for the interface and has no effect (the random policy is random by definition, reproducible
  by its seed).
* ``episode_start=True``, or the environment's clock running back (a ``reset()`` the policy did
  not hear of), starts a new episode: the counters go back to zero.

:class:`Policy` is the base of the hand-written policies (:mod:`agents.policies.heuristic`,
:mod:`agents.policies.info_greedy`). The corridor rule: :func:`corridor_allowed` (the
manoeuvres predicted to keep the aircraft inside the route's corridor through the next
interval, by its own estimate) and :func:`prefer_hold` (hold the route unless another
manoeuvre gains at least a margin).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hale_env.envs.actions import HOLD_ROUTE, MANOEUVRES, N_MANOEUVRES
from hale_env.units import DEG

#: GreedySkyPolicy leaves the route only for at least this fraction more predicted stars.
MANOEUVRE_MARGIN = 0.20
#: The corridor rule shrinks the corridor by this many of the navigator's own 1-sigma horizontal errors.
CORRIDOR_SIGMAS = 3.0


class Policy:
    """The uniform interface: ``predict`` like a Stable-Baselines3 model.

    A subclass says how it chooses each part of an action, given the boolean mask of the allowed
    choices: :meth:`choose_sensor_set` (an index into ``env.unwrapped.sensor_sets``) and
    :meth:`choose_manoeuvre` (an index into ``MANOEUVRES``). :meth:`predict` composes them for
    the environment's action family (``sensors``, ``manoeuvre`` or ``joint``), and :meth:`reset`
    clears the per-episode counters.
    """

    def __init__(self, env):
        self.env = env
        self.unwrapped = env.unwrapped
        self.action_space = env.action_space
        self.family = self.unwrapped.action_family
        self.sensor_sets = [tuple(bool(x) for x in s) for s in self.unwrapped.sensor_sets]
        self.n_sets = len(self.sensor_sets)
        self.budget = max(sum(s) for s in self.sensor_sets)
        self._mask_sizes = {"sensors": (self.n_sets,), "manoeuvre": (N_MANOEUVRES,),
                            "joint": (self.n_sets, N_MANOEUVRES)}[self.family]
        self._last_time: float | None = None
        self.decisions = 0  # decisions taken so far in this episode (distinct clock readings)

    # --- what a subclass provides ----------------------------------------------------------------

    def choose_sensor_set(self, allowed: np.ndarray) -> int:
        raise NotImplementedError

    def choose_manoeuvre(self, allowed: np.ndarray) -> int:
        raise NotImplementedError

    def reset(self) -> None:
        """Start a new episode (clears the counters)."""
        self.decisions = 0

    # --- the interface ---------------------------------------------------------------------------

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True,
                action_masks=None):
        """(action, state) for the environment's current decision; see the module docstring."""
        batched = self._is_batched(observation)
        self._track_episode(episode_start)
        masks = self._split_masks(action_masks)
        if self.family == "sensors":
            action: Any = int(self.choose_sensor_set(masks[0]))
        elif self.family == "manoeuvre":
            action = int(self.choose_manoeuvre(masks[0]))
        else:
            action = np.array([self.choose_sensor_set(masks[0]), self.choose_manoeuvre(masks[1])], dtype=np.int64)
        if batched:
            action = np.asarray(action, dtype=np.int64)[None, ...]
        return action, state

    # --- helpers ---------------------------------------------------------------------------------

    def _is_batched(self, observation) -> bool:
        shape = getattr(self.env, "observation_space", None)
        shape = getattr(shape, "shape", None)
        if observation is None or shape is None:
            return False
        obs_shape = np.shape(observation)
        if len(obs_shape) == len(shape) + 1:
            if obs_shape[0] != 1:
                raise ValueError(f"{type(self).__name__} is built for one environment; got a batch of "
                                 f"{obs_shape[0]} observations")
            return True
        return False

    def _clock(self) -> float:
        flight = self.unwrapped.flight
        if flight is None:
            raise RuntimeError("reset() the environment before asking a policy for an action")
        return float(flight.time)

    def _track_episode(self, episode_start) -> None:
        """Count decisions by distinct readings of the clock, so that asking twice at one
        decision does not advance a schedule; a clock that ran back means a new episode."""
        t = self._clock()
        started = episode_start is not None and bool(np.any(episode_start))
        if started or self._last_time is None or t < self._last_time:
            self.reset()
        elif t > self._last_time:
            self.decisions += 1
        self._last_time = t

    def _split_masks(self, action_masks) -> list[np.ndarray]:
        if action_masks is None:
            action_masks = self.unwrapped.action_masks()
        m = np.asarray(action_masks, dtype=bool).reshape(-1)
        if m.size != sum(self._mask_sizes):
            raise ValueError(f"action_masks has {m.size} elements; the {self.family} action space needs "
                             f"{sum(self._mask_sizes)} ({' + '.join(map(str, self._mask_sizes))})")
        parts = np.split(m, np.cumsum(self._mask_sizes)[:-1])
        for part in parts:
            if not part.any():
                raise ValueError(f"action_masks allows no action: {m.astype(int).tolist()}")
        return parts

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.unwrapped.scenario.name}, {self.family})"


def corridor_allowed(env, allowed: np.ndarray, sigmas: float = CORRIDOR_SIGMAS) -> np.ndarray:
    """``allowed`` without the manoeuvres predicted to leave the route's corridor in the next
    interval, for the environment's flight now (:func:`corridor_allowed_at` on its scenario, its
    navigator's estimated offsets from the route and its filter's position sigmas, the corridor
    shrunk by ``sigmas`` of them)."""
    u = env.unwrapped
    if u.scenario.route.corridor_km is None:
        return allowed
    return corridor_allowed_at(u.scenario, *u.estimated_route_offsets(), u.position_sigma_m(), allowed, sigmas)


def corridor_allowed_at(sc, x: float, lag: float, sigma_m, allowed: np.ndarray,
                        sigmas: float = CORRIDOR_SIGMAS) -> np.ndarray:
    """``allowed`` without the manoeuvres predicted to leave the corridor of scenario ``sc`` in the
    next interval T, by the aircraft's estimated offset x from the planned track and lag L behind the
    planned position: the offsets end at x -+ V T sin(heading_offset) and lag V T (1 -
    cos(heading_offset)) more; the weave (its heading command alternating by +-amplitude every
    half period P) swings by up to its peak-to-peak V sin(amplitude) P / 2 from x and lags
    V T (1 - cos(amplitude)) more; climb and descend fly the route heading, so x stays where it
    is (their path angle's lag, some metres an interval, is not counted): they are allowed while
    |x| is inside the limit, so that an aircraft past it is not held out there by altitude
    steps; hold_route (it steers back to the track) is always allowed. Both limits are shrunk by
    ``sigmas`` (:data:`CORRIDOR_SIGMAS`, 3) times the navigator's own 1-sigma horizontal position
    error ``sigma_m`` (north, east; the truth's offsets differ from the estimated ones by the
    navigation error): the corridor rule's margin, a tunable parameter of the policies that keep
    it. No corridor: unchanged."""
    if sc.route.corridor_km is None:
        return allowed
    out = np.array(allowed, dtype=bool)
    m = sc.manoeuvre
    margin = sigmas * math.hypot(*sigma_m)
    v, T, limit = sc.flight.plan.speed_mps, sc.decision_interval_s, 1000.0 * sc.route.corridor_km - margin
    lag_limit = math.inf if sc.route.lag_km is None else 1000.0 * sc.route.lag_km - margin
    off, amp = m.heading_offset_deg * DEG, m.weave_amplitude_deg * DEG
    shift = v * T * math.sin(off)
    swing = v * math.sin(amp) * m.weave_period_s / 2.0
    off_lag_ok = lag + v * T * (1.0 - math.cos(off)) <= lag_limit
    out[MANOEUVRES.index("offset_left")] &= abs(x - shift) <= limit and off_lag_ok
    out[MANOEUVRES.index("offset_right")] &= abs(x + shift) <= limit and off_lag_ok
    out[MANOEUVRES.index("weave")] &= abs(x) + swing <= limit and lag + v * T * (1.0 - math.cos(amp)) <= lag_limit
    for name in ("climb", "descend"):
        out[MANOEUVRES.index(name)] &= abs(x) <= limit
    return out


def prefer_hold(scores: np.ndarray, allowed: np.ndarray, margin: float = MANOEUVRE_MARGIN) -> int:
    """The manoeuvre to fly: the allowed one with the highest score (the lowest index among
    equals), unless hold_route is allowed and the best gains less than ``margin`` over it."""
    scores = np.asarray(scores, dtype=float)
    candidates = np.flatnonzero(allowed)
    best = int(candidates[np.argmax(scores[candidates])])
    if allowed[HOLD_ROUTE]:
        hold = scores[HOLD_ROUTE]
        if not (scores[best] > hold and scores[best] >= (1.0 + margin) * hold):
            return HOLD_ROUTE
    return best


__all__ = ["CORRIDOR_SIGMAS", "MANOEUVRE_MARGIN", "Policy", "corridor_allowed", "corridor_allowed_at", "prefer_hold"]
