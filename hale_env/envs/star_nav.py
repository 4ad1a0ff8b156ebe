"""The Gymnasium environments over :class:`hale_env.flight.Flight` (docs/architecture.md: the environments).

One base class, three action families (:mod:`hale_env.envs.actions`):

* ``hale_env/StarNav-v0``          which sensors to run (``Discrete``),
* ``hale_env/StarNavManoeuvre-v0`` which manoeuvre to fly (``Discrete``),
* ``hale_env/StarNavJoint-v0``     both (``MultiDiscrete``).

A single environment is :class:`~hale_env.envs.core.StarNavCore` with one flight, the native
vector environment (:mod:`hale_env.envs.vector`) the same with N: :meth:`StarNavCore.step
<hale_env.envs.core.StarNavCore.step>` decodes the action by its family, flies one decision
interval, and ends it in one numba pass over the flights (:mod:`hale_env.envs.outcome`), whose
template :func:`~hale_env.envs.outcome.interval_end_row` reads the interval's record: the
truth's offsets from the plan, then :func:`~hale_env.envs.outcome.costs_row`,
:func:`~hale_env.envs.outcome.reward_row` and :func:`~hale_env.envs.outcome.terminated_row`.
The same pass makes the next observation (:func:`hale_env.envs.observation.observe_row`) from
the aircraft's own sky model (:mod:`hale_env.onboard`).
"""

from __future__ import annotations

import math
import sys
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.wrappers import TimeLimit

from .. import rotation as rot
from ..earth import OMEGA_IE
from ..flight import Flight
from ..onboard import Frames
from ..config import ConfigError, deep_merge, excerpt
from ..scenario import ScenarioConfig, load_scenario
from ..sim.star_sensor import N_SENSORS, StarSensors
from ..sim.trajectory import S_EULER, S_POS
from .actions import ACTION_FAMILIES, HOLD_ROUTE, MANOEUVRES, N_MANOEUVRES, sensor_sets
from .core import StarNavCore
from .observation import N_OBS, observation_bounds, OBSERVATION_LAYOUT, layout_table

HISTORY_ROWS = 1440  # the decisions the rendered history shows (24 h at 60 s); older ones drop out


EPISODE_ENDED = "the episode has ended (terminated or truncated): call reset() before step()"
ID_OF_FAMILY = {"sensors": "hale_env/StarNav-v0", "manoeuvre": "hale_env/StarNavManoeuvre-v0",
                "joint": "hale_env/StarNavJoint-v0"}
WRAPPER_FRAMES = 16  # the most wrappers' step calls looked through for a TimeLimit


def ended_by_time_limit(env: gym.Env) -> bool:
    """True when this step of ``env`` comes through a Gymnasium TimeLimit that has truncated the
    episode already (``gymnasium.make(id, max_episode_steps=K)``, step K + 1). TimeLimit steps
    the environment before it counts, and Gymnasium gives an environment no other way to see the
    wrappers made above it (a wrapper in the registration's ``additional_wrappers`` would run
    after TimeLimit, but make_vec's vector_entry_point mode refuses those), so this looks through
    the calling frames, the wrappers' ``step`` calls, for one."""
    try:
        frame = sys._getframe(2)  # who called env.step: a wrapper's step, or the caller's own code
    except ValueError:  # step is the first Python frame of its thread: nothing above it
        return False
    for _ in range(WRAPPER_FRAMES):
        if frame is None:
            return False
        name = frame.f_code.co_name
        if name == "env_step_passive_checker":  # PassiveEnvChecker's first step goes through it
            frame = frame.f_back
            continue
        owner = frame.f_locals.get("self") if name == "step" else None
        if not isinstance(owner, gym.Wrapper) or owner.unwrapped is not env:
            return False
        if isinstance(owner, TimeLimit):
            elapsed, limit = getattr(owner, "_elapsed_steps", None), getattr(owner, "_max_episode_steps", None)
            if elapsed is not None and limit is not None and elapsed >= limit:
                return True
        frame = frame.f_back
    return False


def refuse_action_family(family: str, kwargs: dict[str, Any]) -> None:
    """An id fixes its action family: ``action_family`` among its keyword arguments (an override,
    ``--override action_family=joint``) is a ConfigError that names it."""
    if "action_family" in kwargs:
        others = ", ".join(f"{i} ({f})" for f, i in ID_OF_FAMILY.items())
        raise ConfigError(f"{ID_OF_FAMILY[family]}: action_family={excerpt(kwargs['action_family'], 40)} is not an "
                          f"override: the environment id fixes the action family ({family}); the ids: {others}")


def refuse_tracker_scenario(sc: ScenarioConfig) -> None:
    """The StarNav ids choose the wide-field sensors and the manoeuvres: a scenario with trackers
    (``n_trackers`` > 0) is the pointing task's, a ConfigError that says so."""
    if sc.n_trackers > 0:
        raise ConfigError(f"scenario {sc.name!r} has n_trackers = {sc.n_trackers}: a scenario with gimballed "
                          "trackers is the pointing task's (hale_env/StarTrack-v0); the StarNav ids fly the "
                          "wide-field sensors")


def check_reset_options(options) -> None:
    """``reset(options=...)``: None or an empty mapping; anything else is a ValueError."""
    if options is None or (isinstance(options, dict) and not options):
        return
    raise ValueError(f"reset() takes no options (the scenario fixes the episode; pass overrides when making the "
                     f"environment), got options={options!r}")


def make_scenario(scenario: str | ScenarioConfig, overrides: dict[str, Any]) -> ScenarioConfig:
    """The scenario of a name, a path or a config object, with the overrides applied."""
    if isinstance(scenario, ScenarioConfig):
        # the same merge as for a name or a path: nested mappings key by key, dotted keys nested
        return scenario if not overrides else ScenarioConfig.from_dict(
            deep_merge(scenario.model_dump(), overrides), source=f"scenario {scenario.name} with overrides")
    return load_scenario(scenario, **overrides)


class CoreEnv(gym.Env):
    """A single environment over one :class:`~hale_env.envs.core.StarNavCore` of one flight (the
    StarNav ids' and the pointing task's): the episode's reset, step and end, the masks, the state
    and the filter's covariance. A subclass makes ``self.core``, ``self.flight = None``,
    ``self._ended``, ``self._renderer`` and ``self._history`` in its ``__init__`` and says what its
    renderer's history keeps (:meth:`_new_history`, :meth:`_remember`)."""

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode. ``options`` takes no keys (the scenario fixes the episode; make the
        environment with overrides to change it): a non-empty one is a ValueError."""
        check_reset_options(options)
        super().reset(seed=seed)
        self._ended = False
        self.core.reset_flight(0, self.np_random)
        self.flight = Flight.view(self.core.batch, 0)
        self._history = self._new_history()
        return self._observation(), self.core.info_reset(0)

    def step(self, action):
        if self.flight is None:
            raise RuntimeError("call reset() before step()")
        if self._ended or ended_by_time_limit(self):
            raise RuntimeError(EPISODE_ENDED)
        out = self.core.step([action], np.ones(1, dtype=bool))
        self._ended = bool(out["terminated"][0] or out["truncated"][0])
        info = self.core.info(0, out)
        self._remember(info)
        if self.render_mode == "human":
            self.render()
        return (self._observation(), float(out["reward"][0]), bool(out["terminated"][0]), bool(out["truncated"][0]),
                info)

    def action_masks(self) -> np.ndarray:
        """Allowed actions now (True = allowed), the sb3-contrib convention."""
        if self.flight is None:
            raise RuntimeError("call reset() before action_masks()")
        return self.core.action_masks()[0]

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self):
        d = dict(self.__dict__)
        d["_renderer"] = None  # matplotlib's canvas does not copy; it is drawn again on demand
        return d

    # --- save and restore ------------------------------------------------------------------------

    def get_state(self) -> dict[str, Any]:
        """The episode's state: the flight's row and random streams, the environment's
        per-episode values and its generator (small and picklable). :meth:`set_state` puts it
        back; the continuation is bit-identical."""
        if self.flight is None:
            raise RuntimeError("call reset() before get_state()")
        return {"core": self.core.get_state(0), "history": {k: list(v) for k, v in self._history.items()},
                "ended": self._ended}

    def set_state(self, state: dict[str, Any]) -> None:
        """Put back what :meth:`get_state` returned (from this environment or a copy of it)."""
        self.core.set_state(0, state["core"], self.np_random)
        self.flight = Flight.view(self.core.batch, 0)
        self._history = {k: list(v) for k, v in state["history"].items()}
        self._ended = bool(state["ended"])

    # --- the aircraft's own view -----------------------------------------------------------------

    @property
    def steps(self) -> int:
        """Decisions taken in this episode."""
        return int(self.core.steps[0])

    @property
    def start(self) -> dict:
        """The episode's drawn start (utc, lat_deg, lon_deg, heading_deg, altitude_m)."""
        return self.core.starts[0]

    def filter_covariance(self) -> np.ndarray:
        """The navigator's own error covariance now: its Kalman filter's P, (n, n), n the filter's
        states (15, or 21 with the wandering biases; :mod:`hale_env.nav.kalman` orders them), a
        copy. What the aircraft believes of its errors, never the truth's errors."""
        if self.flight is None:
            raise RuntimeError("call reset() first")
        return self.flight.P.copy()

    def _observation(self) -> np.ndarray:
        return self.core.observations()[0][0]

    def _new_history(self) -> dict[str, list]:
        raise NotImplementedError

    def _remember(self, info: dict) -> None:
        raise NotImplementedError


class StarNavEnv(CoreEnv):
    """Star-sensor pointing for a HALE UAV: which sensors to run, which manoeuvre to fly.

    Description
    -----------
    A high-altitude long-endurance UAV navigates by a strapdown IMU and three strapdown star
    sensors fused by the deep-integrated navigator of Gao et al. (J. Navigation 2022): a 15-state
    Kalman filter fed, at 2 Hz, by star sightings corrected for atmospheric refraction (see
    :mod:`hale_env.flight`). Without sightings the INS drifts (0.01 deg/h of gyro drift is of the
    order of a kilometre per hour); by day the sky is bright, fewer stars pass the limiting
    magnitude, and a sensor inside the sun's (30 deg), the moon's (10 deg) or the horizon's
    (10 deg) exclusion zone sees none. A power budget allows ``max_active_sensors`` at a time.
    Every ``decision_interval_s`` (60 s) the agent picks the sensors and/or the manoeuvre.

    Action Space
    ------------
    ``StarNav-v0``: ``Discrete(n_sets)``, an index into :attr:`sensor_sets` (all non-empty subsets
    of at most ``max_active_sensors`` sensors; for a budget of 2: 0 I, 1 II, 2 III, 3 I+II,
    4 I+III, 5 II+III; a budget of 3 adds 6 I+II+III). The aircraft holds its route.

    ``StarNavManoeuvre-v0``: ``Discrete(6)``, the manoeuvre primitives, flown by the truth's
    autopilot as coordinated manoeuvres (bank at most ``manoeuvre.bank_max_deg``, pitch at most
    ``manoeuvre.pitch_max_deg``, altitude kept within ``altitude_min_m``-``altitude_max_m``):

    ==  ============  ===================================================================
    0   hold_route    fly the route's heading and altitude; past half the route's corridor (by
                      the aircraft's own estimate) turn back towards the planned track
    1   offset_left   fly the route heading minus ``heading_offset_deg`` (30 deg)
    2   offset_right  fly the route heading plus ``heading_offset_deg``
    3   weave         S-turns about the route heading, +-``weave_amplitude_deg``, period ``weave_period_s``
    4   climb         raise the altitude command by ``altitude_step_m`` (500 m), on the route heading
    5   descend       lower the altitude command by ``altitude_step_m``, on the route heading
    ==  ============  ===================================================================

    The sensors then run by a fixed rule: the ``max_active_sensors`` sensors with the highest
    predicted limiting magnitude among those not predicted excluded.

    ``StarNavJoint-v0``: ``MultiDiscrete([n_sets, 6])``, both. ``action_masks()`` (sb3-contrib
    convention; for MultiDiscrete the two masks concatenated) masks the sensor sets that contain
    a sensor predicted inside an exclusion zone (all sets stay allowed if every one does), and
    climb/descend when the step would leave the altitude envelope. An action outside the space
    is a ``ValueError``.

    Observation Space
    -----------------
    ``Box(float32, (N_OBS,))``, only what the aircraft knows on board: its navigator's estimate
    and covariance, time, the sun and moon (ephemeris) seen through the estimated attitude and
    position, per sensor the predicted limiting magnitude and exclusion flag and the catalogue
    stars its own sky model predicts in the field (:meth:`predicted_stars`), and the star counts
    and innovations of the last interval. Never the truth.

{OBS_TABLE}

    Rewards
    -------
    ``-(position_weight * mean horizontal position error of the interval in km + attitude_weight
    * RMS attitude error of the interval in arcsec + cost_weight * cost)``; by default the
    negative mean horizontal error in km (``scenario.reward``); ``day-cruise`` weights the attitude
    0.01 per arcsec (1" as 10 m), the error that answers a sensor choice at once. The truth errors
    are in ``info``.

    ``reward.route_weight * cost_route + reward.power_weight * cost_power`` enter it when the
    scenario weights them (``day-cruise``: an interval outside the corridor weighs as 1 km of
    error).

    Costs (``info``, Safety-Gymnasium style): ``cost_sun`` and ``cost_moon`` are, summed over the
    sensors, the fraction of the interval a sensor ran inside the sun's or the moon's exclusion
    zone, ``cost_horizon`` likewise for the horizon zone; ``cost_route`` the fraction of the
    interval the truth spent outside the route's corridor (``route.corridor_km`` across the
    planned ground track, ``route.lag_km`` behind or ahead of the planned position;
    :mod:`hale_env.envs.route`), ``cost_power`` the sensor-seconds run. ``cost`` sums those the
    scenario names (``reward.cost_terms``, default sun and moon). ``info`` also carries the
    truth's ``cross_track_m`` (right of the planned track) and ``along_track_lag_m`` (behind the
    planned position) at the interval's end; the observation carries the navigator's estimates
    of both.

    Starting State
    --------------
    Drawn from the seed by the scenario: date, local solar time, place and heading
    (``scenario.start``), the IMU biases and noise, the initial navigation errors of Sec. 5.3.1.

    Episode End
    -----------
    ``terminated`` when the true horizontal error of an update exceeds ``divergence_m`` (50 km)
    (``info["diverged"]``), or when the truth leaves the altitude envelope
    (``altitude_min_m``-``altitude_max_m`` with 100 m of margin) or passes 80 deg of latitude
    (``info["envelope_broken"]``); ``truncated`` at ``episode_s`` (4 h: 240 steps by default), or
    after ``max_episode_steps`` steps given to ``gymnasium.make`` or ``make_vec``. A step after
    the end, the environment's or a TimeLimit's, is a RuntimeError until ``reset()``; a reward
    that is not finite is a FloatingPointError (the reward's weights are bounded so that it is
    finite while the navigation is).

    Arguments
    ---------
    ``gymnasium.make("hale_env/StarNav-v0", scenario="day-cruise", render_mode=None, **overrides)``:
    ``scenario`` a name in configs/scenarios (``paper-night``, ``day-cruise``, ``dawn-24h``), a
    path to a YAML file, or a :class:`~hale_env.scenario.ScenarioConfig`; ``overrides`` change
    scenario keys (``max_active_sensors=3``, ``decision_interval_s=30``,
    ``flight={{"navigator": {{"mode": "uncorrected"}}}}``); a bad key or value is a ConfigError
    naming it. ``render_mode``: ``"rgb_array"`` (a sky chart beside the error history) or
    ``"human"``.

    Version History
    ---------------
    * v0: initial release (not yet published; during its development the observation gained
      ``sensor_*_log1p_predicted_stars``, 41 -> 44 elements, then ``route_cross_track`` and
      ``route_along_track_lag``, 44 -> 46, and models saved before load with an "observation
      space differs" error; later the native vector environment's step infos gained
      ``stars_per_sensor``, the single environment's, its observations, rewards and ends unchanged).
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 4}

    def __init__(self, scenario: str | ScenarioConfig = "paper-night", action_family: str = "sensors",
                 render_mode: str | None = None, **overrides: Any):
        if action_family not in ACTION_FAMILIES:
            raise ValueError(f"unknown action_family {action_family!r}; known: {', '.join(ACTION_FAMILIES)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; known: {', '.join(self.metadata['render_modes'])}")
        self.scenario = make_scenario(scenario, overrides)
        self.action_family = action_family
        self.render_mode = render_mode
        refuse_tracker_scenario(self.scenario)
        self.core = StarNavCore(self.scenario, action_family, n=1)
        self.sensor_sets = self.core.sensor_sets
        self.actions = self.core.actions
        self.action_space = self.actions.space
        self.observation_space = spaces.Box(*observation_bounds(self.core.sensors.max_stars_per_sensor), dtype=np.float32)
        self.onboard = self.core.onboard
        self._sensors = self.core.sensors
        self.flight: Flight | None = None
        self._renderer = None
        self._ended = False
        self._history: dict[str, list] = {}

    # --- gymnasium API ------------------------------------------------------------------------

    def action_masks(self) -> np.ndarray:
        """Allowed actions now (True = allowed), the sb3-contrib convention: the sensor sets
        with no sensor predicted inside an exclusion zone (all sets if every one has), climb and
        descend inside the altitude envelope."""
        return super().action_masks()

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        from .render import Renderer, show

        if self._renderer is None:
            self._renderer = Renderer()
        frame = self._renderer.draw(self._render_state())
        if self.render_mode == "human":
            show(frame)
            return None
        return frame

    # --- the aircraft's own view (for hand-written policies: never the truth) ----------------------

    @property
    def ephemeris(self):
        return None if self.flight is None else self.flight.ephemeris

    @ephemeris.setter
    def ephemeris(self, ephemeris) -> None:
        self.flight.ephemeris = ephemeris

    def predicted_sky(self) -> np.ndarray:
        """Per sensor, from the navigator's estimate and the ephemeris (never the truth): columns of
        :func:`hale_env.sim.sensor_sky.sensor_sky_kernel` (SK_SUN_ANGLE, SK_MOON_ANGLE,
        SK_ELEVATION, SK_IN_SUN, SK_IN_MOON, SK_LOW, SK_EXCLUDED, SK_MAG)."""
        if self.flight is None:
            raise RuntimeError("call reset() first")
        return self._predicted_sky()

    def estimated_frames(self) -> Frames:
        """The navigator's estimated frames now (:meth:`hale_env.onboard.OnboardModel.frames`)."""
        if self.flight is None:
            raise RuntimeError("call reset() first")
        return self.onboard.frames(self.flight.row)

    def estimated_attitude(self) -> tuple[np.ndarray, np.ndarray, float]:
        """(C_i_b, zeta_i, h): the estimated inertial attitude, zenith and altitude."""
        fr = self.estimated_frames()
        return fr.C_i_b, fr.zeta_i, fr.h

    def predicted_stars(self) -> np.ndarray:
        """Per sensor, the catalogue stars the aircraft's own sky model predicts in the field now:
        at the estimated attitude, brighter than the predicted limiting magnitude
        (``predicted_sky()[:, SK_MAG]``), 0 for a sensor predicted excluded. Never the truth."""
        if self.flight is None:
            raise RuntimeError("call reset() first")
        return self.onboard.predicted_stars(self.estimated_frames().C_i_b, self._predicted_sky())

    def estimated_route_offsets(self) -> tuple[float, float]:
        """(cross, lag), m: the navigator's estimated offset right of the planned ground track and
        lag behind the planned position now (:mod:`hale_env.envs.route`; ``info["cross_track_m"]``
        and ``info["along_track_lag_m"]`` are the truth's)."""
        if self.flight is None:
            raise RuntimeError("call reset() first")
        return self.core.estimated_offsets(0)

    def position_sigma_m(self) -> tuple[float, float]:
        """The navigator's own 1-sigma (north, east) position error now, m (its filter's P)."""
        if self.flight is None:
            raise RuntimeError("call reset() first")
        return self.core.position_sigma_m(0)

    @property
    def star_sensors(self) -> StarSensors:
        """The sensors (installation, catalogue, index) the aircraft carries."""
        return self._sensors

    # --- helpers -------------------------------------------------------------------------------

    def _predicted_sky(self) -> np.ndarray:
        return self.core.predicted_sky()[0]

    @property
    def _last(self):
        """The last interval's record (None before the first step)."""
        from ..flight import FlightRecord

        n = int(self.core.n_last[0])
        return None if n == 0 else FlightRecord(self.core.last[0, :n])

    def _new_history(self) -> dict[str, list]:
        return {k: [] for k in ("t", "error", "stars", "cost", "active")}

    def _remember(self, info: dict) -> None:
        """What the renderer's history shows (its last HISTORY_ROWS decisions)."""
        h = self._history
        h["t"].append(info["time_s"])
        h["error"].append(info["horizontal_error_m"])
        h["stars"].append(np.asarray(info["stars_per_sensor"]))
        h["cost"].append(info["cost"])
        h["active"].append(np.asarray(info["active_sensors"]))
        if len(h["t"]) > HISTORY_ROWS:
            for v in h.values():
                del v[0]

    def _render_state(self):
        from .render import RenderState

        f = self.flight
        truth = f.truth
        lat, lon, h = float(truth[S_POS]), float(truth[S_POS + 1]), float(truth[S_POS + 2])
        A = f.A0 + OMEGA_IE * f.time
        C_n_b = rot.C_n_b_from_euler(*truth[S_EULER:S_EULER + 3])
        C_i_b = rot.C_i_b_from_relative(C_n_b, A, lat, lon)
        C_i_n = rot.C_e_n(lat, lon) @ rot.C_i_e(A)
        zeta_i = C_i_n[2]
        sun, moon, frac = self.onboard.sun_moon(self.flight, Frames(f.time, lat, lon, h, A, C_n_b, C_i_b, zeta_i, C_i_n))

        def az_el(v_n):
            return np.array([math.atan2(v_n[0], v_n[1]), math.asin(float(np.clip(v_n[2], -1, 1)))])

        C_b_n = C_n_b.T
        bores = self._sensors.boresights_b() @ C_b_n.T
        sensor_az_el = np.array([az_el(b) for b in bores])
        # roll of each square field on the chart: the angle of X_s from the local horizontal
        roll = np.zeros(N_SENSORS)
        for j in range(N_SENSORS):
            x_n = C_b_n @ self._sensors.C_b_s[j][0]
            roll[j] = math.atan2(x_n[2], math.hypot(x_n[0], x_n[1]))
        last = self._last
        active = np.array(self._history["active"][-1]) if self._history["active"] else np.zeros(N_SENSORS, bool)
        mags = last.limiting_magnitude[-1] if last is not None else self._sensors.mag_limit
        excluded = (last.in_sun[-1] | last.in_moon[-1] | last.low_elevation[-1]) if last is not None else np.zeros(3, bool)
        stars_az_el, star_mag = [], []
        on = active & ~excluded
        obs = self._sensors.observe(C_i_b, zeta_i, h, noise=False, active=on, mag_limit=np.minimum(mags, self._sensors.catalog.mag_limit))
        u_n = (obs.v_a_true @ C_i_b) @ C_i_n.T
        for j in range(N_SENSORS):
            sel = obs.sensor == j
            stars_az_el.append(np.array([az_el(v) for v in u_n[sel]]).reshape(-1, 2))
            star_mag.append(obs.mag[sel])
        hist = self._history
        ex = self.scenario.flight.exclusion
        return RenderState(
            time_s=f.time, episode_s=self.scenario.episode_s,
            title=f"{self.scenario.name} | {self.start['utc']:%Y-%m-%d %H:%M} UTC start",
            sensor_az_el=sensor_az_el, sensor_roll=roll, fov_deg=np.asarray(self.scenario.flight.sensors.fov_deg),
            active=active, excluded=excluded, limiting_magnitude=np.asarray(mags),
            stars_az_el=stars_az_el, star_mag=star_mag,
            sun_az_el=az_el(C_i_n @ sun) if sun.any() else None,
            moon_az_el=az_el(C_i_n @ moon) if moon.any() else None,
            exclusion_sun_deg=ex.exclusion_sun_deg, exclusion_moon_deg=ex.exclusion_moon_deg,
            min_elevation_deg=ex.min_elevation_deg,
            hist_t_s=np.array(hist["t"]), hist_error_m=np.array(hist["error"]),
            hist_stars=np.array(hist["stars"]).reshape(-1, 3), hist_cost=np.array(hist["cost"]),
            hist_active=np.array(hist["active"], dtype=bool).reshape(-1, 3),
        )


StarNavEnv.__doc__ = StarNavEnv.__doc__.replace("{OBS_TABLE}", layout_table(OBSERVATION_LAYOUT)).replace("{{", "{").replace("}}", "}")


class StarNavSensorsEnv(StarNavEnv):
    """``hale_env/StarNav-v0``: which sensors to run. See :class:`StarNavEnv`."""

    def __init__(self, scenario="paper-night", render_mode=None, **overrides):
        refuse_action_family("sensors", overrides)
        super().__init__(scenario, "sensors", render_mode, **overrides)


class StarNavManoeuvreEnv(StarNavEnv):
    """``hale_env/StarNavManoeuvre-v0``: which manoeuvre to fly. See :class:`StarNavEnv`."""

    def __init__(self, scenario="paper-night", render_mode=None, **overrides):
        refuse_action_family("manoeuvre", overrides)
        super().__init__(scenario, "manoeuvre", render_mode, **overrides)


class StarNavJointEnv(StarNavEnv):
    """``hale_env/StarNavJoint-v0``: sensors and manoeuvre. See :class:`StarNavEnv`."""

    def __init__(self, scenario="paper-night", render_mode=None, **overrides):
        refuse_action_family("joint", overrides)
        super().__init__(scenario, "joint", render_mode, **overrides)


__all__ = ["CoreEnv", "StarNavEnv", "StarNavSensorsEnv", "StarNavManoeuvreEnv", "StarNavJointEnv", "OBSERVATION_LAYOUT",
           "N_OBS", "MANOEUVRES", "N_MANOEUVRES", "HOLD_ROUTE", "sensor_sets"]
