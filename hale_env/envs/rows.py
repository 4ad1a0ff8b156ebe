"""Env ``i`` of a native vector environment, seen as a single environment by a hand-written policy.

A hand-written policy (:mod:`agents.policies`) is built for one environment and reads the
aircraft's own view through ``env.unwrapped``: its estimate, its predicted sky, its filter's
covariance, its candidates. :meth:`hale_env.envs.vector.StarNavVectorEnv.row` gives env ``i`` of a
native vector environment as an object with that same view (a :class:`NavRow` for the StarNav
ids, a :class:`TrackRow` for the pointing task), so that N copies of a policy, one per row, choose
the actions of N flights that the vector environment then flies in one call
(:class:`agents.policies.batch.RowPolicies`; the tuner, :mod:`agents.tuning`, flies every trial's
seeds so).

The row's core (:class:`RowCore`) is flight ``i`` of the vector environment's core as a core of one
flight: every per-flight method and array is that flight's (index 0 is flight ``i``), its
``step`` flies flight ``i`` alone (a policy that tries actions ahead, info-greedy, flies its copy
there and puts the state back), and anything else is an AttributeError naming it, never another
flight's value. The row does not reset, step or render: the vector environment does (a policy
that steps its environment, the lookahead bound, needs single environments). A row's decisions
are bit for bit those of the policy in a single environment on the same seed (the vector
environment flies every flight as the single one does): ``tests/test_tuning.py`` checks it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..flight import Flight
from .star_nav import StarNavEnv
from .star_track import StarTrackEnv

# the core's parts that are one for every flight: read through as they are
_SHARED = frozenset({"scenario", "sensor_sets", "actions", "sensors", "onboard", "sky_on", "route", "speed_mps",
                     "corridor_m", "step_limit", "track_actions", "n_trackers", "K", "layout", "parallel",
                     "_k_rec"})
# the core's methods of one flight, core.method(i, ...): called with index 0, flight i's
_INDEXED = frozenset({"time", "estimated_offsets", "position_sigma_m", "transition", "get_state", "set_state"})
# the core's per-flight arrays: flight i's slice (a view, so it follows the flight)
_SLICED = frozenset({"steps", "alt_cmd", "route_alt_offset", "last", "n_last", "plans", "measured"})


def _only_zero(i: int) -> None:
    if i != 0:
        raise IndexError(f"a row view holds one flight (index 0), got index {i}")


def _row_of(value, i: int):
    """Flight i's part of a per-flight result: an array's rows i:i+1, a tuple's parts so."""
    if isinstance(value, tuple):
        return tuple(_row_of(v, i) for v in value)
    if isinstance(value, np.ndarray) and value.ndim >= 1:
        return value[i:i + 1]
    return value


class RowBatch:
    """The flights' batch as the row's policies read it: the catalogue of navigation stars (one
    for all) and flight i's tracker state and last transition."""

    def __init__(self, batch, i: int):
        self._batch, self._i = batch, int(i)

    @property
    def navigation_stars(self):
        return self._batch.navigation_stars

    def tracker_state(self, i: int):
        _only_zero(i)
        return self._batch.tracker_state(self._i)

    def last_transition(self, i: int):
        _only_zero(i)
        return self._batch.last_transition(self._i)

    def __getattr__(self, name: str):
        raise AttributeError(f"{name!r} of the flights' batch is not part of a row view (env {self._i} of a vector "
                             f"environment); read it from the vector environment")


class RowCore:
    """Flight ``i`` of a :class:`~hale_env.envs.core.StarNavCore` (or the pointing task's core) as a
    core of one flight (see the module docstring)."""

    n = 1

    def __init__(self, core, i: int):
        if not 0 <= int(i) < core.n:
            raise IndexError(f"env index {i} is outside 0..{core.n - 1}")
        self._core, self._i = core, int(i)
        self.batch = RowBatch(core.batch, i)

    def __getattr__(self, name: str):
        core = self.__dict__.get("_core")
        if core is None:
            raise AttributeError(name)
        if name in _SHARED:
            return getattr(core, name)
        if name in _SLICED:
            return getattr(core, name)[self._i:self._i + 1]
        if name in _INDEXED:  # core.method(i, ...) of one flight: index 0 here is flight i there
            method, i = getattr(core, name), self._i

            def of_flight_i(index: int, *args, **kwargs):
                _only_zero(index)
                return method(i, *args, **kwargs)
            return of_flight_i
        raise AttributeError(f"{name!r} of the environment's core is not part of a row view (env {self._i} of a "
                             f"vector environment)")


    @property
    def starts(self) -> list:
        return [self._core.starts[self._i]]

    # the aircraft's view now: flight i's rows of the batched calls (computed once per change of
    # the flights, for every row at once)
    def predicted_sky(self) -> np.ndarray:
        return self._core.predicted_sky()[self._i:self._i + 1]

    def observations(self):
        return _row_of(self._core.observations(), self._i)

    def masks(self, sky: np.ndarray | None = None):
        if sky is not None:
            raise ValueError("a row view computes its masks from its own predicted sky")
        return _row_of(self._core.masks(), self._i)

    def action_masks(self) -> np.ndarray:
        return self._core.action_masks()[self._i:self._i + 1]

    def view(self):
        return _row_of(self._core.view(), self._i)

    def rule_set(self, i: int, sky: np.ndarray | None = None) -> int:
        _only_zero(i)
        sky_i = self.predicted_sky()[0] if sky is None else np.asarray(sky)[0]
        return self._core.sensor_sets.index(self._core._rule_sensors(sky_i))

    def step(self, actions, which) -> dict[str, Any]:
        """Fly flight i alone one decision interval under ``actions[0]`` (``which`` (1,)): the
        result's per-flight arrays are flight i's (index 0)."""
        which = np.asarray(which, dtype=bool).reshape(-1)
        if which.shape != (1,):
            raise ValueError(f"a row view steps one flight: which must be 1 boolean, got shape {which.shape}")
        if len(actions) != 1:
            raise ValueError(f"a row view steps one flight: one action, got {len(actions)}")
        N = self._core.n
        full_which = np.zeros(N, dtype=bool)
        full_which[self._i] = which[0]
        a = np.asarray(actions[0])
        full_actions = np.repeat(a[None, ...], N, axis=0)  # the other rows' actions are not read
        out = self._core.step(full_actions, full_which)
        return {k: _row_of(v, self._i) for k, v in out.items()}

    def info(self, i: int, out):
        raise NotImplementedError("a row view makes no step infos: the vector environment's step does")


class _RowEnv:
    """What both row views share (mixed in before the single environment's class)."""

    def _bind(self, vec, i: int) -> None:
        self._vec, self._row = vec, int(i)
        self.core = RowCore(vec.core, i)
        self.scenario = vec.scenario
        self.onboard = vec.core.onboard
        self.action_space = vec.single_action_space
        self.observation_space = vec.single_observation_space
        self.render_mode = None
        self.spec = vec.spec
        self.flight = Flight.view(vec.core.batch, i)
        self._renderer = None
        self._ended = False
        self._history = {}

    @property
    def np_random(self):
        return self._vec._row_rng(self._row)

    @property
    def unwrapped(self):
        return self

    def reset(self, *, seed=None, options=None):
        raise RuntimeError(f"a row view (env {self._row} of a vector environment) is reset by its vector environment")

    def step(self, action):
        raise RuntimeError(f"a row view (env {self._row} of a vector environment) is stepped by its vector environment "
                           f"(a policy that steps its environment, the lookahead bound, needs single environments)")

    def render(self):
        raise RuntimeError("a row view does not render: make a single environment with render_mode='rgb_array'")

    def close(self):
        pass

    def get_state(self) -> dict[str, Any]:
        return {"core": self.core.get_state(0)}

    def set_state(self, state: dict[str, Any]) -> None:
        self.core.set_state(0, state["core"], self.np_random)

    def __repr__(self) -> str:
        return f"<{type(self).__name__} env {self._row} of {self._vec!r}>"


class NavRow(_RowEnv, StarNavEnv):
    """Env ``i`` of a StarNav vector environment as a single StarNav environment's view."""

    def __init__(self, vec, i: int):
        self._bind(vec, i)
        self.action_family = vec.action_family
        self.sensor_sets = vec.core.sensor_sets
        self.actions = vec.core.actions
        self._sensors = vec.core.sensors


class TrackRow(_RowEnv, StarTrackEnv):
    """Env ``i`` of a StarTrack vector environment as a single StarTrack environment's view."""

    def __init__(self, vec, i: int):
        self._bind(vec, i)

    def tracker_state(self) -> list[dict[str, Any]]:
        return self.core.batch.tracker_state(0)


__all__ = ["NavRow", "RowBatch", "RowCore", "TrackRow"]
