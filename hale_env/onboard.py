"""What the aircraft knows and predicts (layer 5 of DESIGN.md, beside the flight): the one copy of
the aircraft's own sky model that the environments' observations and masks and every
hand-written policy use. It reads the navigator's estimate (the INS position and attitude, the
filter's clock), the ephemeris and the catalogue, never the truth.

* :meth:`OnboardModel.frames`: the estimated frames at the flight's time: latitude, longitude,
  altitude, the Earth rotation angle, C_n^b, C_i^b, the zenith in i and C_i^n;
* :meth:`OnboardModel.sun_moon`: the sun's direction, the moon's topocentric direction and its
  illuminated fraction at the estimated position (zero vectors without a real sky);
* :meth:`OnboardModel.magnitude_caps`: the sensors' own limiting magnitudes, capped by the
  scenario's fixed schedule (the paper's 24 h run) where it has one;
* :meth:`OnboardModel.sky`: per sensor, the columns of
  :func:`hale_env.sim.sensor_sky.sensor_sky_kernel` (angles from the sun and the moon,
  elevation, exclusion flags, limiting magnitude) at the estimated attitude or any hypothetical
  one;
* :meth:`OnboardModel.predicted_stars`: per sensor, the catalogue stars in its field at an
  attitude, brighter than the predicted limiting magnitude, 0 when predicted excluded;
* :func:`turned_about_vertical`: the attitude after a heading change, pitch and roll kept (what a
  planner predicts a manoeuvre leads to).
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np

from . import rotation as rot
from .earth import OMEGA_IE
from .flight import Flight, FlightConfig
from .sim.sensor_sky import SK_EXCLUDED, SK_MAG, SK_SIZE, sensor_sky_kernel
from .sim.star_sensor import N_SENSORS, StarSensors
from .sky.background import params as background_params
from .sky.ephemeris import aircraft_position_i, moon_direction_from, sun_moon_at


class Frames(NamedTuple):
    """The navigator's estimated frames at one time."""

    t: float  # s since the start
    lat: float  # rad
    lon: float  # rad
    h: float  # m
    A: float  # Earth rotation angle, rad
    C_n_b: np.ndarray
    C_i_b: np.ndarray
    zeta_i: np.ndarray  # the estimated zenith in i
    C_i_n: np.ndarray


def turned_about_vertical(C_i_b: np.ndarray, C_i_n: np.ndarray, dpsi: float) -> np.ndarray:
    """The attitude C_i_b after a heading change dpsi (rad, East positive), pitch and roll kept.

    C_n_b = R2(phi_r) R1(theta) R3(-psi) (SPEC sec. 1), so a heading psi + dpsi is
    C_n_b R3(-dpsi), and C_i_b' = C_n_b R3(-dpsi) C_i_n with C_n_b = C_i_b C_i_n^T.
    """
    return C_i_b @ C_i_n.T @ rot.R3(-dpsi) @ C_i_n


class OnboardModel:
    """The aircraft's own sky model for flights of one configuration and sensor suite.

    ``magnitude_schedule`` (per ``schedule_period_s``) caps the limiting magnitudes as the
    paper's fixed schedule does; None for no schedule.
    """

    def __init__(self, config: FlightConfig, sensors: StarSensors, magnitude_schedule: Sequence[float] | None = None,
                 schedule_period_s: float = 14400.0):
        self.config = config
        self.sensors = sensors
        self.magnitude_schedule = None if magnitude_schedule is None else tuple(float(m) for m in magnitude_schedule)
        self.schedule_period_s = float(schedule_period_s)
        self.use_background = config.sky_model == "background"
        self.bg_params = np.ascontiguousarray(background_params(config.sky_background))
        self.excl_params = np.ascontiguousarray(config.exclusion.params())

    # --- the estimate ------------------------------------------------------------------------------

    def frames(self, flight: Flight) -> Frames:
        """The estimated frames of ``flight`` now."""
        t = flight.time
        lat, lon, h = (float(v) for v in flight.pos_ins)
        A = flight.A0 + OMEGA_IE * t
        C_n_b = flight.C_ins.T
        C_i_b = rot.C_i_b_from_relative(C_n_b, A, lat, lon)
        zeta_i = rot.C_i_e(A).T @ rot.unit_from_lonlat(lon, lat)
        C_i_n = rot.C_e_n(lat, lon) @ rot.C_i_e(A)
        return Frames(t, lat, lon, h, A, C_n_b, np.ascontiguousarray(C_i_b), np.ascontiguousarray(zeta_i), C_i_n)

    def sun_moon(self, flight: Flight, frames: Frames) -> tuple[np.ndarray, np.ndarray, float]:
        """(sun direction, topocentric moon direction, moon's illuminated fraction) at the
        estimated position, from the flight's ephemeris; zero vectors and 0 without one."""
        sun = np.zeros(3)
        moon = np.zeros(3)
        frac = 0.0
        e = flight.ephemeris
        if e is not None:
            moon_r = np.zeros(3)
            sun_moon_at(e.t_s, e.sun_i, e.moon_r_i, frames.t, sun, moon_r)
            r_air = np.empty(3)
            aircraft_position_i(frames.lat, frames.lon, frames.h, frames.A, r_air)
            moon_direction_from(moon_r, r_air, moon)
            frac = float(np.interp(frames.t, e.t_s, e.moon_illuminated_fraction))
        return sun, moon, frac

    def magnitude_caps(self, t: float) -> np.ndarray:
        """The limiting magnitudes the sensors may reach at time t: their own, capped by the
        schedule's value of the period."""
        cap = np.asarray(self.sensors.mag_limit, dtype=float).copy()
        if self.magnitude_schedule is not None:
            cap = np.minimum(cap, self.magnitude_schedule[self.schedule_index(t)])
        return cap

    def schedule_index(self, t: float) -> int:
        """The schedule period t falls in (the last one holds)."""
        return min(int(t // self.schedule_period_s), len(self.magnitude_schedule) - 1)

    # --- predictions -------------------------------------------------------------------------------

    def sky(self, flight: Flight, C_i_b: np.ndarray | None = None, frames: Frames | None = None) -> np.ndarray:
        """Per sensor, the sensor_sky_kernel columns (SK_*) at the attitude C_i_b (default the
        estimated one) and the estimated position and time."""
        if frames is None:
            frames = self.frames(flight)
        if C_i_b is None:
            C_i_b = frames.C_i_b
        sun, moon, frac = self.sun_moon(flight, frames)
        C_i_s = np.ascontiguousarray(self.sensors.C_b_s @ C_i_b)
        out = np.zeros((N_SENSORS, SK_SIZE))
        sensor_sky_kernel(C_i_s, frames.zeta_i, sun, moon, frac, min(max(frames.h, 0.0), 25000.0),
                          self.use_background, self.magnitude_caps(frames.t), self.bg_params, self.excl_params, out)
        return out

    def predicted_stars(self, C_i_b: np.ndarray, sky: np.ndarray) -> np.ndarray:
        """Per sensor, the catalogue stars predicted in the field at C_i_b with the sky ``sky``
        (:meth:`sky`): brighter than its SK_MAG, 0 where SK_EXCLUDED
        (:meth:`hale_env.sim.star_sensor.StarSensors.predicted_counts`)."""
        return self.sensors.predicted_counts(C_i_b, sky[:, SK_MAG], sky[:, SK_EXCLUDED] > 0.5)


__all__ = ["OnboardModel", "Frames", "turned_about_vertical"]
