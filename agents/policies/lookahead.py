"""The clairvoyant lookahead: a bound on what any policy could do, not a policy one could fly.

At each decision :class:`LookaheadPolicy` saves the environment's state
(``env.unwrapped.get_state()``), and for every allowed action flies that action followed by
``horizon - 1`` decisions of a default continuation (the greedy sky policy), from the saved
state each time: the true future, the same random streams (IMU noise, star noise, altimeter)
that the real continuation will meet. It returns the action whose rollout earned the highest
return (the lowest index among equals) and puts the state back, so the environment continues
exactly as if nothing had been tried. It sees what no aircraft can (its own future noise), so
it measures the headroom above the heuristics; it costs ``n_actions x horizon`` environment
steps per decision.

With a horizon that reaches the episode's end, its return is at least the continuation's own
on every seed (the continuation's first action is always among those tried, and each new plan
is at least as good as the one before); ``tests/test_lookahead.py`` checks that and that a
decision leaves the environment's continuation bit-identical.

``corridor=True`` (``lookahead:horizon=5,corridor=1``) tries only the manoeuvres that the
heuristics may fly, those predicted to keep the aircraft inside the route's corridor through
the next interval (:func:`agents.policies.corridor_allowed`, by the aircraft's own estimate; the
greedy continuation keeps to it as well): the bound at the heuristics' own route discipline,
against which a learned agent held to "no higher cost" is measured.

``futures=M`` (``lookahead:horizon=5,corridor=1,futures=4``) takes the future's noise away from
it: each candidate's return is the mean over M futures whose random streams (IMU, star and
altimeter noise, the wandering biases' increments) are fresh draws, the same M for every
candidate of a decision (common random numbers, so the candidates are compared on equal
futures), drawn from ``SeedSequence([FUTURES_KEY, the flight's seed, the decision's step])``: the
same seed gives the same choices, and none of the M is the future the aircraft will meet. It
still knows the present truth (the true errors now, which the aircraft does not): between the
bound (M = 0, the true future) and the planner on the aircraft's own model
(``info-greedy:horizon=K``), it splits the bound's edge into what knowing the future's noise
buys and what knowing the present's truth and planning buy. Cost: M times the bound's.
"""

from __future__ import annotations

import itertools

import numpy as np
from gymnasium import spaces

from .base import corridor_allowed
from .heuristic import GreedySkyPolicy

FUTURES_KEY = 0x5EED_F07E  # the futures' own entropy word: no stream of the flight is drawn from it


class LookaheadPolicy:
    """``predict`` like every hale-env policy; ``horizon`` decisions per rollout (default 10);
    ``corridor``: only the manoeuvres predicted to stay inside the route's corridor; ``futures``:
    0 for the true future, M >= 1 for the mean over M fresh ones."""

    def __init__(self, env, horizon: int = 10, corridor: bool = False, futures: int = 0):
        if not (isinstance(horizon, int) and horizon >= 1):
            raise ValueError(f"horizon must be an integer >= 1, got {horizon!r}")
        if not isinstance(corridor, (bool, np.bool_)):
            raise ValueError(f"corridor must be a bool, got {corridor!r}")
        if isinstance(futures, bool) or not isinstance(futures, int) or futures < 0:
            raise ValueError(f"futures must be an integer >= 0 (0: the true future), got {futures!r}")
        self.futures = futures
        self.env = env
        self.unwrapped = env.unwrapped
        self.horizon = horizon
        self.corridor = bool(corridor)
        if hasattr(getattr(self.unwrapped, "core", None), "track_actions"):  # the pointing task: its greedy rule
            from .pointing import TrackGreedyPolicy

            self.continuation = TrackGreedyPolicy(env)
        else:
            self.continuation = GreedySkyPolicy(env)
        space = env.action_space
        if isinstance(space, spaces.Discrete):
            self._candidates = [(int(a),) for a in range(space.n)]
        else:
            self._candidates = list(itertools.product(*(range(int(n)) for n in space.nvec)))
        self._discrete = isinstance(space, spaces.Discrete)
        self._nvec = None if self._discrete else [int(n) for n in space.nvec]

    def _corridor_mask(self, mask: np.ndarray) -> np.ndarray:
        """``mask`` without the manoeuvres :func:`corridor_allowed` rules out now (the manoeuvre
        part of the family's mask: all of it for the manoeuvre family, the second part for the
        joint one; the sensor family has none)."""
        family = getattr(self.unwrapped, "action_family", None)
        if family == "manoeuvre":
            return corridor_allowed(self.env, mask)
        if family == "joint":
            n_sets = self._nvec[0]
            out = mask.copy()
            out[n_sets:] = corridor_allowed(self.env, mask[n_sets:])
            return out
        return mask

    def _allowed(self, cand, mask) -> bool:
        if self._discrete:
            return bool(mask[cand[0]])
        offsets = np.cumsum([0, *self._nvec[:-1]])
        return all(mask[o + c] for o, c in zip(offsets, cand))

    def _action(self, cand):
        return cand[0] if self._discrete else np.array(cand, dtype=np.int64)

    def future_states(self, state) -> list:
        """The states the candidates are flown from: ``[state]`` (the true future) or, with
        ``futures`` = M, M copies of it whose flight's noise streams are fresh draws (see the
        module docstring)."""
        if not self.futures:
            return [state]
        core = state["core"]
        ss = np.random.SeedSequence([FUTURES_KEY, int(core["flight"]["seed"]), int(core["steps"])])
        out = []
        for child in ss.spawn(self.futures):
            streams = tuple(np.random.Generator(np.random.PCG64(g)).bit_generator.state for g in child.spawn(3))
            out.append({**state, "core": {**core, "flight": {**core["flight"], "rng": streams}}})
        return out

    def rollout_return(self, action, state) -> float:
        """The return of ``action`` then the continuation for ``horizon - 1`` decisions, from
        ``state`` (the environment is left in the rollout's last state)."""
        u = self.unwrapped
        u.set_state(state)
        obs, reward, term, trunc, _ = u.step(action)
        total = float(reward)
        for _ in range(self.horizon - 1):
            if term or trunc:
                break
            a, _ = self.continuation.predict(obs, action_masks=u.action_masks())
            obs, reward, term, trunc, _ = u.step(a)
            total += float(reward)
        return total

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True,
                action_masks=None):
        u = self.unwrapped
        mask = np.asarray(u.action_masks() if action_masks is None else action_masks, dtype=bool).reshape(-1)
        if self.corridor:
            mask = self._corridor_mask(mask)
        saved = u.get_state()
        starts = self.future_states(saved)
        best, best_value = None, -np.inf
        for cand in self._candidates:
            if not self._allowed(cand, mask):
                continue
            value = float(np.mean([self.rollout_return(self._action(cand), s) for s in starts]))
            if value > best_value:
                best, best_value = cand, value
        u.set_state(saved)
        if best is None:
            raise RuntimeError("no action is allowed by the mask")
        return self._action(best), state


__all__ = ["LookaheadPolicy"]
