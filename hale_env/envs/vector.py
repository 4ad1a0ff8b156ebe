"""The native vector environment: N flights in one process, advanced by one numba call parallel
over flights (threads, the GIL released), for every id:

    envs = gymnasium.make_vec("hale_env/StarNav-v0", num_envs=16, vectorization_mode="vector_entry_point",
                              scenario="day-cruise")

It is a :class:`gymnasium.vector.VectorEnv` with Gymnasium 1.x's next-step autoreset
(``metadata["autoreset_mode"] = AutoresetMode.NEXT_STEP``): after an episode ends, the next
``step`` resets that env (its action is ignored; reward 0, not terminated, not truncated) and
returns its first observation. ``autoreset_mode=AutoresetMode.SAME_STEP`` (or ``"same_step"``)
resets an env in the step that ends its episode instead: the step returns the new episode's
first observation, the last one in ``infos["final_obs"]`` and that step's single-env info in
``infos["final_info"]`` (masked by ``infos["_final_obs"]``), as ``SyncVectorEnv`` does in that
mode. ``reset(seed=s)`` seeds env i with ``s + i``, as
``SyncVectorEnv`` does, so env i flies exactly what a single environment reset with seed
``s + i`` and given the same actions flies, bit for bit. ``max_episode_steps=K`` (make_vec's
argument) truncates each flight's episode after K steps, as Gymnasium's TimeLimit does a single
environment's (``gymnasium.make(id, max_episode_steps=K)``).

``action_masks()`` returns the (N, n) masks (sb3-contrib convention), ``filter_covariance()`` the
(N, n, n) covariances of the navigators' filters (as the single environment's); ``get_state(i)`` /
``set_state(i, state)`` save and restore one env; ``row(i)`` is env i as a single environment's
view, for a hand-written policy (:mod:`hale_env.envs.rows`). Threads: ``NUMBA_NUM_THREADS`` (default: the
cores). Stable-Baselines3 consumes it through :class:`agents.sb3.vec.HaleVecEnv`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..scenario import ScenarioConfig
from .actions import ACTION_FAMILIES
from .core import StarNavCore
from .observation import observation_bounds
from .star_nav import check_reset_options, make_scenario, refuse_action_family, refuse_tracker_scenario

# the per-step info keys, as (N,) arrays with their "_key" masks (Gymnasium's vector convention)
INFO_KEYS = ("time_s", "horizontal_error_m", "mean_horizontal_error_m", "attitude_rms_arcsec", "altitude_error_m",
             "stars_per_sensor", "sensor_set", "cost_sun", "cost_moon", "cost_horizon", "cost_route", "cost_power", "cost", "cross_track_m",
             "along_track_lag_m", "diverged", "envelope_broken")


def _autoreset_mode(value) -> AutoresetMode:
    """NEXT_STEP or SAME_STEP, from the enum or its name or value in any case ("same_step")."""
    modes = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)
    for m in modes:
        if value is m or (isinstance(value, str) and value.replace("_", "").lower() in (m.name.replace("_", "").lower(),
                                                                                       m.value.lower())):
            return m
    raise ValueError(f"autoreset_mode must be AutoresetMode.NEXT_STEP or SAME_STEP ('next_step' / 'same_step'), "
                     f"got {value!r}")


class StarNavVectorEnv(VectorEnv):
    """N environments of one id and one scenario in one process (see the module docstring)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, scenario: str | ScenarioConfig = "paper-night", action_family: str = "sensors",
                 render_mode: str | None = None, autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 max_episode_steps: int | None = None, **overrides: Any):
        mode = _autoreset_mode(autoreset_mode)
        self.autoreset_mode = mode
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        if action_family not in ACTION_FAMILIES:
            raise ValueError(f"unknown action_family {action_family!r}; known: {', '.join(ACTION_FAMILIES)}")
        if render_mode is not None:
            raise ValueError("the native vector environment does not render; make single environments "
                             "(gymnasium.make(..., render_mode='rgb_array')) to watch an episode")
        if int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        self.num_envs = int(num_envs)
        self.scenario = make_scenario(scenario, overrides)
        self.action_family = action_family
        self.render_mode = None
        self.core = self._make_core()
        self.max_episode_steps = _max_episode_steps(max_episode_steps)
        if self.max_episode_steps is not None:
            self.core.step_limit = min(self.core.step_limit, self.max_episode_steps)
        self.sensor_sets = self.core.sensor_sets
        self.single_action_space, self.single_observation_space = self._spaces()
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._rngs = [None] * self.num_envs
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._started = False

    info_keys = INFO_KEYS

    def _make_core(self) -> StarNavCore:
        refuse_tracker_scenario(self.scenario)
        return StarNavCore(self.scenario, self.action_family, n=self.num_envs)

    def _spaces(self) -> tuple[spaces.Space, spaces.Box]:
        return (self.core.actions.space,
                spaces.Box(*observation_bounds(self.core.sensors.max_stars_per_sensor), dtype=np.float32))

    # --- the vector API --------------------------------------------------------------------------

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        """Reset every env: ``seed`` an int (env i gets seed + i), a list of one seed (or None) per
        env, or None (fresh entropy the first time, then each env's own generator). ``options``
        takes no keys, as the single environment's."""
        check_reset_options(options)
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"reset(seed=...) needs one seed per env ({self.num_envs}), got {len(seeds)}")
        infos: dict[str, Any] = {}
        for i, s in enumerate(seeds):
            if s is not None or self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(s)
            self.core.reset_flight(i, self._rngs[i])
            infos = self._add_info(infos, self.core.info_reset(i), i)
        self._autoreset[:] = False
        self._started = True
        obs, _, _ = self.core.observations()
        return obs, infos

    def step(self, actions):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        if actions is None:
            raise ValueError(f"step() needs one action per env ({self.num_envs}), got None")
        actions = np.asarray(actions) if not isinstance(actions, np.ndarray) else actions
        if actions.ndim == 0 or actions.shape[0] != self.num_envs:
            raise ValueError(f"step() needs one action per env ({self.num_envs}), got shape {actions.shape}")
        resetting = self._autoreset.copy()
        which = ~resetting
        infos: dict[str, Any] = {}
        for i in np.flatnonzero(resetting):
            self.core.reset_flight(i, self._rngs[i])
            infos = self._add_info(infos, self.core.info_reset(i), i)
        out = self.core.step(actions, which)
        obs, _, _ = self.core.observations()
        terminated = out["terminated"].copy()
        truncated = out["truncated"].copy()
        rewards = out["reward"].astype(np.float64)
        if which.any():
            # each sensor's stars, averaged over the interval (the single environment's info), (N, 3)
            out["stars_per_sensor"] = out["records"]["stars"].mean(axis=1)
            every = bool(which.all())
            for key in self.info_keys:
                infos = self._add_vector_info(infos, key, out[key], which, every)
        done = terminated | truncated
        if self.autoreset_mode == AutoresetMode.SAME_STEP and done.any():
            for i in np.flatnonzero(done):
                infos = self._add_info(infos, {"final_obs": obs[i].copy(), "final_info": self.core.info(i, out)}, i)
                self.core.reset_flight(i, self._rngs[i])
                infos = self._add_info(infos, self.core.info_reset(i), i)
            obs, _, _ = self.core.observations()
            done[:] = False
        self._autoreset = done
        return obs, rewards, terminated, truncated, infos

    def close_extras(self, **kwargs):
        pass

    # --- masks and state ---------------------------------------------------------------------------

    def action_masks(self) -> np.ndarray:
        """(num_envs, n): each env's allowed actions now (sb3-contrib convention)."""
        return self.core.action_masks()

    def filter_covariance(self) -> np.ndarray:
        """(num_envs, n, n): each env's navigator's error covariance now, its Kalman filter's P (n
        its states, 15 or 21; a copy), as the single environment's ``filter_covariance()``. What
        the aircraft believes of its errors, never the truth's errors."""
        self._check_started("filter_covariance")
        rows = self.core.batch.rows
        n = int(rows[0]["n_x"])
        return rows["P"][:, :n * n].reshape(self.num_envs, n, n).copy()

    def _check_started(self, what: str) -> None:
        if not self._started:
            raise RuntimeError(f"call reset() before {what}()")

    def get_state(self, i: int) -> dict[str, Any]:
        """Env i's episode (its flight, its per-episode values, its generator): small, picklable."""
        return {"core": self.core.get_state(i), "autoreset": bool(self._autoreset[i])}

    def set_state(self, i: int, state: dict[str, Any]) -> None:
        self.core.set_state(i, state["core"], self._row_rng(i))
        self._autoreset[i] = state["autoreset"]
        self._started = True

    def _row_rng(self, i: int) -> np.random.Generator:
        if self._rngs[i] is None:
            self._rngs[i], _ = seeding.np_random(0)
        return self._rngs[i]

    def row(self, i: int):
        """Env i as a single environment's view (:mod:`hale_env.envs.rows`): what a hand-written
        policy reads of it (its estimate, predicted sky, masks, filter, candidates) and its state,
        flight i's; reset and step stay the vector environment's. Made once per env."""
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < self.num_envs:
            raise IndexError(f"env index {i!r} is outside 0..{self.num_envs - 1}")
        views = self.__dict__.setdefault("_row_views", {})
        if int(i) not in views:
            from .rows import NavRow, TrackRow

            views[int(i)] = (TrackRow if hasattr(self.core, "track_actions") else NavRow)(self, int(i))
        return views[int(i)]

    # --- infos ---------------------------------------------------------------------------------------

    def _add_vector_info(self, infos, key, values, mask, every):
        rows = mask.reshape(mask.shape + (1,) * (np.ndim(values) - 1))  # a per-env vector's rows
        if key not in infos:
            infos[key] = np.array(values) if every else np.where(rows, values, np.zeros_like(values))
            infos[f"_{key}"] = mask.copy()
        else:
            infos[key] = np.where(rows, values, infos[key])
            infos[f"_{key}"] = infos[f"_{key}"] | mask
        return infos


def _max_episode_steps(value) -> int | None:
    """make_vec's ``max_episode_steps``: None or -1 (no limit, as for gymnasium.make) or a
    positive integer; anything else is a ValueError that names it."""
    if value is None or (isinstance(value, (int, np.integer)) and not isinstance(value, bool) and value == -1):
        return None
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool) and value >= 1:
        return int(value)
    raise ValueError(f"max_episode_steps must be a positive integer (or None or -1: no limit), got {value!r}")


def vector_entry_point(action_family: str):
    """The ``vector_entry_point`` of one id: ``make_vec(id, num_envs, vectorization_mode=
    "vector_entry_point", **kwargs)`` builds a :class:`StarNavVectorEnv` of that family
    (``max_episode_steps`` truncates each flight's episode after that many steps, as TimeLimit
    does for ``gymnasium.make``; ``action_family`` is the id's, not an argument)."""
    def make(num_envs: int = 1, **kwargs) -> StarNavVectorEnv:
        refuse_action_family(action_family, kwargs)
        return StarNavVectorEnv(num_envs=num_envs, action_family=action_family, **kwargs)
    return make


class StarTrackVectorEnv(StarNavVectorEnv):
    """N environments of ``hale_env/StarTrack-v0`` in one process (the module docstring; the
    actions and observations are :class:`~hale_env.envs.star_track.StarTrackEnv`'s)."""

    info_keys = tuple(k for k in INFO_KEYS if k != "sensor_set")

    def __init__(self, num_envs: int = 1, scenario: str | ScenarioConfig = "day-track", **kwargs: Any):
        if "action_family" in kwargs:
            from ..config import ConfigError

            raise ConfigError("hale_env/StarTrack-v0: action_family is not an override: the pointing task's action "
                              "is keep or slew")
        super().__init__(num_envs=num_envs, scenario=scenario, action_family="sensors", **kwargs)

    def _make_core(self):
        from .star_track import StarTrackCore

        return StarTrackCore(self.scenario, n=self.num_envs)

    def _spaces(self):
        return self.core.track_actions.space, spaces.Box(*self.core.observation_bounds(), dtype=np.float32)

    def candidates_view(self):
        """(candidates (N, T, K, C_SIZE), counts (N, T), trackers' states (N, T, T_SIZE)) now."""
        self._check_started("candidates_view")
        return self.core.view()


def make_track_vec(num_envs: int = 1, **kwargs) -> StarTrackVectorEnv:
    return StarTrackVectorEnv(num_envs=num_envs, **kwargs)


def make_sensors_vec(num_envs: int = 1, **kwargs) -> StarNavVectorEnv:
    return vector_entry_point("sensors")(num_envs, **kwargs)


def make_manoeuvre_vec(num_envs: int = 1, **kwargs) -> StarNavVectorEnv:
    return vector_entry_point("manoeuvre")(num_envs, **kwargs)


def make_joint_vec(num_envs: int = 1, **kwargs) -> StarNavVectorEnv:
    return vector_entry_point("joint")(num_envs, **kwargs)


__all__ = ["StarNavVectorEnv", "StarTrackVectorEnv", "make_track_vec", "INFO_KEYS", "make_sensors_vec", "make_manoeuvre_vec", "make_joint_vec"]
