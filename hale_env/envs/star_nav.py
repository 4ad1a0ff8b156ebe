"""The Gymnasium environments over :class:`hale_env.flight.Flight` (layer 6 of DESIGN.md).

One base class, three action families (:mod:`hale_env.envs.actions`):

* ``hale_env/StarNav-v0``          which sensors to run (``Discrete``),
* ``hale_env/StarNavManoeuvre-v0`` which manoeuvre to fly (``Discrete``),
* ``hale_env/StarNavJoint-v0``     both (``MultiDiscrete``).

``step`` is a template: the action is decoded by the family (:meth:`StarNavEnv._apply`), the
flight advances one decision interval, and :meth:`_costs`, :meth:`_reward`, :meth:`_terminated`,
:meth:`_truncated` and :meth:`_info` read its record; the observation comes from
:func:`hale_env.envs.observation.observe` and the aircraft's own sky model
(:class:`hale_env.onboard.OnboardModel`).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .. import rotation as rot
from ..earth import OMEGA_IE
from ..flight import Flight, FlightRecord, Guidance
from ..onboard import Frames, OnboardModel
from ..scenario import ScenarioConfig, draw_start, load_scenario, route_command
from ..sim.sensor_sky import SK_EXCLUDED, SK_MAG
from ..sim.star_sensor import N_SENSORS, StarSensors
from ..sim.trajectory import S_EULER, S_POS
from ..sky.ephemeris import compute_ephemeris
from ..units import DEG
from .actions import ACTION_FAMILIES, HOLD_ROUTE, MANOEUVRES, N_MANOEUVRES, action_type, sensor_sets
from .observation import HIGH, LOW, N_OBS, OBSERVATION_LAYOUT, layout_table, observe


class StarNavEnv(gym.Env):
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
    0   hold_route    fly the route's heading and altitude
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

    Safety cost (``info``, Safety-Gymnasium style): ``cost_sun`` and ``cost_moon`` are, summed
    over the sensors, the fraction of the interval a sensor ran inside the sun's or the moon's
    exclusion zone; ``cost = cost_sun + cost_moon``. ``cost_horizon`` likewise for the horizon
    zone (reported, not in ``cost``). It enters the reward only with ``reward.cost_weight``.

    Starting State
    --------------
    Drawn from the seed by the scenario: date, local solar time, place and heading
    (``scenario.start``), the IMU biases and noise, the initial navigation errors of Sec. 5.3.1.

    Episode End
    -----------
    ``terminated`` when the true horizontal error exceeds ``divergence_m`` (50 km) or the truth
    leaves the altitude envelope; ``truncated`` at ``episode_s`` (4 h: 240 steps by default).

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
      ``sensor_*_log1p_predicted_stars``, 41 -> 44 elements, and models saved before load with an
      "observation space differs" error).
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 4}

    def __init__(self, scenario: str | ScenarioConfig = "paper-night", action_family: str = "sensors",
                 render_mode: str | None = None, **overrides: Any):
        if action_family not in ACTION_FAMILIES:
            raise ValueError(f"unknown action_family {action_family!r}; known: {', '.join(ACTION_FAMILIES)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; known: {', '.join(self.metadata['render_modes'])}")
        if isinstance(scenario, ScenarioConfig):
            self.scenario = scenario if not overrides else ScenarioConfig.from_dict(
                {**scenario.model_dump(), **overrides}, source=f"scenario {scenario.name} with overrides")
        else:
            self.scenario = load_scenario(scenario, **overrides)
        sc = self.scenario
        self.action_family = action_family
        self.render_mode = render_mode
        self.sensor_sets = sensor_sets(sc.max_active_sensors)
        self.actions = action_type(action_family, len(self.sensor_sets))
        self.action_space = self.actions.space
        self.observation_space = spaces.Box(LOW.copy(), HIGH.copy(), dtype=np.float32)
        self._sensors = StarSensors(sc.flight.sensors, epoch_jyear=sc.flight.catalog_epoch_jyear)
        self.onboard = OnboardModel(sc.flight, self._sensors, sc.magnitude_schedule, sc.schedule_period_s)
        self.flight: Flight | None = None
        self.ephemeris = None
        self._renderer = None
        self._history: dict[str, list] = {}

    # --- gymnasium API ------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        sc = self.scenario
        episode_seed = int(self.np_random.integers(0, 2**63 - 1))
        s_start, s_flight = np.random.SeedSequence(episode_seed).spawn(2)
        self.start = draw_start(sc, np.random.default_rng(s_start))
        plan = {"lat_deg": self.start["lat_deg"], "lon_deg": self.start["lon_deg"],
                "heading_deg": self.start["heading_deg"], "h_m": self.start["altitude_m"]}
        flight_cfg = sc.flight.model_copy(update={"plan": sc.flight.plan.model_copy(update=plan)})
        self.ephemeris = (compute_ephemeris(self.start["utc"], sc.episode_s + sc.decision_interval_s,
                                            step_s=min(60.0, sc.decision_interval_s))
                          if sc.sky == "real" else None)
        self.flight = Flight(flight_cfg, seed=int(s_flight.generate_state(1)[0]), sensors=self._sensors,
                             ephemeris=self.ephemeris, keep_history=False)
        self.steps = 0
        self._alt_cmd = self.start["altitude_m"]
        self._route_alt_offset = 0.0
        self._last: FlightRecord | None = None
        self._history = {"t": [], "error": [], "stars": [], "cost": [], "active": []}
        return self._observation(), self._info_reset()

    def step(self, action):
        if self.flight is None:
            raise RuntimeError("call reset() before step()")
        record, sensor_index, manoeuvre, active = self._apply(action)
        self._last = record
        self.steps += 1
        costs = self._costs(record)
        reward = self._reward(record, costs)
        diverged, envelope = self._terminated(record, reward)
        terminated = bool(diverged or envelope)
        truncated = self._truncated(terminated)
        self._remember(record, costs, active)
        info = self._info(record, costs, sensor_index, manoeuvre, active, diverged, envelope)
        if self.render_mode == "human":
            self.render()
        return self._observation(), float(reward), terminated, truncated, info

    def action_masks(self) -> np.ndarray:
        """Allowed actions now (True = allowed), the sb3-contrib convention."""
        if self.flight is None:
            raise RuntimeError("call reset() before action_masks()")
        excluded = self._predicted_sky()[:, SK_EXCLUDED] > 0.5
        set_mask = np.array([not any(a and e for a, e in zip(s, excluded)) for s in self.sensor_sets])
        if not set_mask.any():
            set_mask[:] = True
        h = float(self.flight.pos_ins[2])
        step = self.scenario.manoeuvre.altitude_step_m
        man_mask = np.ones(N_MANOEUVRES, dtype=bool)
        man_mask[MANOEUVRES.index("climb")] = self._alt_cmd + step <= self.scenario.altitude_max_m and h < self.scenario.altitude_max_m
        man_mask[MANOEUVRES.index("descend")] = self._alt_cmd - step >= self.scenario.altitude_min_m and h > self.scenario.altitude_min_m
        return self.actions.mask(set_mask, man_mask)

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

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self):
        d = dict(self.__dict__)
        d["_renderer"] = None  # matplotlib's canvas does not copy; it is drawn again on demand
        return d

    # --- the step's template ---------------------------------------------------------------------

    def _apply(self, action) -> tuple[FlightRecord, int, int, tuple[bool, bool, bool]]:
        """Decode the action (the family validates it), choose the sensors and the guidance, fly one
        decision interval; (record, sensor set index, manoeuvre index, sensors on)."""
        sensor_index, manoeuvre = self.actions.decode(action)
        sc = self.scenario
        if sensor_index is None:
            active = self._rule_sensors()
            sensor_index = self.sensor_sets.index(active)
        else:
            active = self.sensor_sets[sensor_index]
        guidance = self._guidance(manoeuvre)
        mag_cap = None
        if sc.magnitude_schedule is not None:
            mag_cap = sc.magnitude_schedule[self.onboard.schedule_index(self.flight.time)]
        record = self.flight.advance(sc.decision_interval_s, active_sensors=active, mag_limit=mag_cap,
                                     guidance=guidance)
        return record, sensor_index, manoeuvre, active

    def _costs(self, record: FlightRecord) -> dict[str, float]:
        """The Safety-Gymnasium style costs of the interval: sensor-fractions of the interval spent
        running inside the sun's, the moon's and the horizon's zones; ``cost`` sums sun and moon."""
        on = record.sensor_on
        cost_sun = float(np.mean(np.sum(on & record.in_sun, axis=1)))
        cost_moon = float(np.mean(np.sum(on & record.in_moon, axis=1)))
        cost_horizon = float(np.mean(np.sum(on & record.low_elevation, axis=1)))
        return {"cost_sun": cost_sun, "cost_moon": cost_moon, "cost_horizon": cost_horizon,
                "cost": cost_sun + cost_moon}

    def _reward(self, record: FlightRecord, costs: dict[str, float]) -> float:
        """-(position_weight * mean horizontal error in km + attitude_weight * RMS attitude error
        in arcsec + cost_weight * cost) over the interval (``scenario.reward``)."""
        mean_err_km = float(np.mean(record.horizontal_error_m)) / 1000.0
        att_rms = float(np.sqrt(np.mean(np.sum(record.attitude_error_arcsec**2, axis=1))))
        w = self.scenario.reward
        return -(w.position_weight * mean_err_km + w.attitude_weight * att_rms + w.cost_weight * costs["cost"])

    def _terminated(self, record: FlightRecord, reward: float) -> tuple[bool, bool]:
        """(diverged, envelope broken): the true horizontal error past ``divergence_m`` or a
        non-finite reward; the truth outside the altitude envelope (100 m margin) or past 80 deg
        of latitude."""
        sc = self.scenario
        truth = self.flight.truth
        h_true = float(truth[S_POS + 2])
        diverged = float(record.horizontal_error_m.max()) > sc.divergence_m or not np.isfinite(reward)
        envelope = not (sc.altitude_min_m - 100.0 <= h_true <= sc.altitude_max_m + 100.0) or abs(truth[S_POS]) > 80 * DEG
        return bool(diverged), bool(envelope)

    def _truncated(self, terminated: bool) -> bool:
        return bool(not terminated and self.steps >= self.scenario.n_steps)

    def _remember(self, record: FlightRecord, costs: dict[str, float], active) -> None:
        """What the renderer's history shows."""
        self._history["t"].append(self.flight.time)
        self._history["error"].append(float(record.horizontal_error_m[-1]))
        self._history["stars"].append(record.stars.mean(axis=0))
        self._history["cost"].append(costs["cost"])
        self._history["active"].append(np.array(active))

    def _info(self, record: FlightRecord, costs: dict[str, float], sensor_index: int, manoeuvre: int, active,
              diverged: bool, envelope: bool) -> dict[str, Any]:
        att_rms = float(np.sqrt(np.mean(np.sum(record.attitude_error_arcsec**2, axis=1))))
        return {
            "time_s": self.flight.time,
            "horizontal_error_m": float(record.horizontal_error_m[-1]),
            "mean_horizontal_error_m": float(np.mean(record.horizontal_error_m)),
            "attitude_error_arcsec": record.attitude_error_arcsec[-1].copy(),
            "attitude_rms_arcsec": att_rms,
            "velocity_error_mps": record.velocity_error_mps[-1].copy(),
            "altitude_error_m": float(record.altitude_error_m[-1]),
            "stars_per_sensor": record.stars.mean(axis=0),
            "active_sensors": np.array(active, dtype=bool),
            "sensor_set": int(sensor_index),
            "manoeuvre": MANOEUVRES[manoeuvre],
            "limiting_magnitude": record.limiting_magnitude.mean(axis=0),
            "in_sun": record.in_sun.any(axis=0),
            "in_moon": record.in_moon.any(axis=0),
            "cost_sun": costs["cost_sun"],
            "cost_moon": costs["cost_moon"],
            "cost_horizon": costs["cost_horizon"],
            "cost": costs["cost"],
            "diverged": bool(diverged),
            "envelope_broken": bool(envelope),
        }

    def _info_reset(self) -> dict:
        return {"time_s": 0.0, "start_utc": self.start["utc"].isoformat(), "lat_deg": self.start["lat_deg"],
                "lon_deg": self.start["lon_deg"], "heading_deg": self.start["heading_deg"],
                "cost_sun": 0.0, "cost_moon": 0.0, "cost": 0.0}

    # --- the aircraft's own view (for hand-written policies: never the truth) ----------------------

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
        return self.onboard.frames(self.flight)

    def estimated_attitude(self) -> tuple[np.ndarray, np.ndarray, float]:
        """(C_i_b, zeta_i, h): the estimated inertial attitude, zenith and altitude."""
        fr = self.estimated_frames()
        return fr.C_i_b, fr.zeta_i, fr.h

    def predicted_stars(self) -> np.ndarray:
        """Per sensor, the catalogue stars the aircraft's own sky model predicts in the field now:
        at the estimated attitude, brighter than the predicted limiting magnitude
        (``predicted_sky()[:, SK_MAG]``), 0 for a sensor predicted excluded
        (:meth:`hale_env.sim.star_sensor.StarSensors.predicted_counts`). Never the truth."""
        if self.flight is None:
            raise RuntimeError("call reset() first")
        return self.onboard.predicted_stars(self.onboard.frames(self.flight).C_i_b, self._predicted_sky())

    @property
    def star_sensors(self) -> StarSensors:
        """The sensors (installation, catalogue, index) the aircraft carries."""
        return self._sensors

    # --- helpers -------------------------------------------------------------------------------

    def _route(self) -> tuple[float, float]:
        return route_command(self.scenario, self.flight.time, self.start)

    def _guidance(self, manoeuvre: int) -> Guidance:
        m = self.scenario.manoeuvre
        route_heading, route_alt = self._route()
        name = MANOEUVRES[manoeuvre]
        heading, weave = route_heading, 0.0
        if name == "hold_route":
            self._route_alt_offset = 0.0
        elif name == "offset_left":
            heading = route_heading - m.heading_offset_deg
        elif name == "offset_right":
            heading = route_heading + m.heading_offset_deg
        elif name == "weave":
            weave = m.weave_amplitude_deg
        elif name == "climb":
            self._route_alt_offset += m.altitude_step_m
        elif name == "descend":
            self._route_alt_offset -= m.altitude_step_m
        sc = self.scenario
        self._alt_cmd = float(np.clip(route_alt + self._route_alt_offset, sc.altitude_min_m, sc.altitude_max_m))
        self._route_alt_offset = self._alt_cmd - route_alt
        return Guidance(heading_deg=heading, altitude_m=self._alt_cmd, weave_amplitude_deg=weave,
                        weave_period_s=m.weave_period_s, weave_t0_s=0.0, bank_max_deg=m.bank_max_deg,
                        pitch_max_deg=m.pitch_max_deg, roll_rate_deg_s=m.roll_rate_deg_s,
                        pitch_rate_deg_s=m.pitch_rate_deg_s)

    def _rule_sensors(self) -> tuple[bool, bool, bool]:
        sky = self._predicted_sky()
        order = sorted(range(N_SENSORS), key=lambda j: (sky[j, SK_EXCLUDED], -sky[j, SK_MAG], j))
        chosen = set(order[: self.scenario.max_active_sensors])
        return tuple(j in chosen for j in range(N_SENSORS))

    def _predicted_sky(self) -> np.ndarray:
        """The sensors' sky from the aircraft's own estimate (sensor_sky_kernel columns)."""
        return self.onboard.sky(self.flight)

    def _observation(self) -> np.ndarray:
        return observe(self.onboard, self.flight, self.scenario, self.start, self._last)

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
        super().__init__(scenario, "sensors", render_mode, **overrides)


class StarNavManoeuvreEnv(StarNavEnv):
    """``hale_env/StarNavManoeuvre-v0``: which manoeuvre to fly. See :class:`StarNavEnv`."""

    def __init__(self, scenario="paper-night", render_mode=None, **overrides):
        super().__init__(scenario, "manoeuvre", render_mode, **overrides)


class StarNavJointEnv(StarNavEnv):
    """``hale_env/StarNavJoint-v0``: sensors and manoeuvre. See :class:`StarNavEnv`."""

    def __init__(self, scenario="paper-night", render_mode=None, **overrides):
        super().__init__(scenario, "joint", render_mode, **overrides)


__all__ = ["StarNavEnv", "StarNavSensorsEnv", "StarNavManoeuvreEnv", "StarNavJointEnv", "OBSERVATION_LAYOUT",
           "N_OBS", "MANOEUVRES", "N_MANOEUVRES", "HOLD_ROUTE", "sensor_sets"]
