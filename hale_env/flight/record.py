"""What a flight reports: one row per Kalman update, a numpy structured array of
:data:`RECORD_DTYPE` written by the 10 Hz loop (:func:`hale_env.flight.phases.write_record`), and
:class:`FlightRecord`, the rows of one flight with a field per attribute.

Errors are INS minus truth. Fields (per row):

=======================  =======  ====================================================================
field                    shape    meaning
=======================  =======  ====================================================================
t                                 time since the start, s
attitude_error_arcsec    (3,)     pitch, roll, yaw error
velocity_error_mps       (3,)     E, N, U velocity error
position_error_arcsec    (2,)     latitude, longitude error
altitude_error_m                  altitude error
horizontal_error_m                horizontal position error
stars                    (3,)     stars seen per sensor (int)
nees_position                     normalised estimation error squared of (lat, lon), 2 dof, after the update
nees_attitude                     NEES of Phi, 3 dof
nis                               summed normalised innovation squared of the update
measurements                      scalar star measurements of the update (int)
loss                              eq. 26 with the updated INS attitude and zenith (0 without stars)
sigma_position_m         (2,)     the filter's 1-sigma north, east error
sigma_attitude_arcsec    (3,)     the filter's 1-sigma Phi
covariance_ok                     P symmetric and positive definite after the update (a batch made with
                                  ``check_every_update=False``, as the environments make theirs: on
                                  each advance's last row; on the others P symmetric with a
                                  positive diagonal)
in_sun, in_moon          (3,)     the sensor's boresight inside the sun's / moon's exclusion zone (truth)
low_elevation            (3,)     the boresight below the horizon limit (truth)
limiting_magnitude       (3,)     the sensor's limiting magnitude
sensor_on                (3,)     the sensor was commanded on
truth_position           (3,)     the truth's geodetic latitude, longitude (rad) and altitude (m)
=======================  =======  ====================================================================
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

RECORD_DTYPE = np.dtype([
    ("t", np.float64),
    ("attitude_error_arcsec", np.float64, (3,)),
    ("velocity_error_mps", np.float64, (3,)),
    ("position_error_arcsec", np.float64, (2,)),
    ("altitude_error_m", np.float64),
    ("horizontal_error_m", np.float64),
    ("stars", np.int64, (3,)),
    ("nees_position", np.float64),
    ("nees_attitude", np.float64),
    ("nis", np.float64),
    ("measurements", np.int64),
    ("loss", np.float64),
    ("sigma_position_m", np.float64, (2,)),
    ("sigma_attitude_arcsec", np.float64, (3,)),
    ("covariance_ok", np.uint8),
    ("in_sun", np.uint8, (3,)),
    ("in_moon", np.uint8, (3,)),
    ("low_elevation", np.uint8, (3,)),
    ("limiting_magnitude", np.float64, (3,)),
    ("sensor_on", np.uint8, (3,)),
    ("truth_position", np.float64, (3,)),
], align=True)
FIELDS = RECORD_DTYPE.names
# flags, stored as 0 / 1 bytes (numba's records hold no boolean arrays) and read as booleans
FLAGS = ("covariance_ok", "in_sun", "in_moon", "low_elevation", "sensor_on")


class FlightRecord:
    """The rows of one flight (a 1-D array of :data:`RECORD_DTYPE`), each field an attribute:
    ``record.horizontal_error_m`` is an (n,) array, ``record.stars`` an (n, 3) one."""

    __slots__ = ("rows",)

    def __init__(self, rows: np.ndarray):
        rows = np.asarray(rows)
        if rows.dtype != RECORD_DTYPE or rows.ndim != 1:
            raise TypeError(f"a FlightRecord holds a 1-D array of RECORD_DTYPE, got {rows.dtype} of shape {rows.shape}")
        self.rows = rows

    def __getattr__(self, name: str) -> np.ndarray:
        if name in FLAGS:
            return self.rows[name].view(np.bool_)
        if name in FIELDS:
            return self.rows[name]
        raise AttributeError(f"FlightRecord has no field {name!r}; fields: {', '.join(FIELDS)}")

    def __len__(self) -> int:
        return int(self.rows.shape[0])

    def __getstate__(self):
        return self.rows

    def __setstate__(self, rows):
        self.rows = rows

    @classmethod
    def empty(cls) -> "FlightRecord":
        return cls(np.zeros(0, RECORD_DTYPE))

    @classmethod
    def concatenate(cls, records: Sequence["FlightRecord"]) -> "FlightRecord":
        return cls(np.concatenate([r.rows for r in records])) if records else cls.empty()

    def window(self, t0: float, t1: float) -> "FlightRecord":
        """The rows with t0 < t <= t1."""
        t = self.rows["t"]
        return type(self)(self.rows[(t > t0) & (t <= t1)])

    def rmse(self) -> dict:
        """RMSE over the rows, in the paper's Table 3 units."""
        def r(a):
            return np.sqrt(np.mean(np.square(a), axis=0))
        return {
            "attitude_rmse_arcsec": r(self.attitude_error_arcsec).tolist(),
            "velocity_rmse_mps": r(self.velocity_error_mps).tolist(),
            "position_rmse_arcsec": r(self.position_error_arcsec).tolist(),
            "total_position_rmse_m": float(r(self.horizontal_error_m)),
        }



# --- the trackers' record ------------------------------------------------------------------------

TRACKER_RECORD_DTYPE = np.dtype([
    ("t", np.float64),
    ("trk_star", np.int64, (2,)),
    ("trk_phase", np.int64, (2,)),
    ("trk_measured", np.uint8, (2,)),
    ("trk_integrations", np.int64, (2,)),
    ("trk_sigma_arcsec", np.float64, (2,)),
    ("trk_az", np.float64, (2,)),
    ("trk_el", np.float64, (2,)),
    ("trk_in_sun", np.uint8, (2,)),
    ("trk_in_moon", np.uint8, (2,)),
], align=True)
"""One row per Kalman update of a flight that carries gimballed trackers, written by
:func:`hale_env.flight.phases.tracker_epoch` beside the row of :data:`RECORD_DTYPE` of the same
update (a record of its own, so that the flights without trackers record what they always have).
Per tracker (columns beyond the flight's trackers are zero):

===================  ======  ==========================================================================
field                shape   meaning
===================  ======  ==========================================================================
t                            time since the start, s
trk_star             (2,)    the target, an index of sim.tracker.NAVIGATION_STARS (-1: none yet)
trk_phase            (2,)    -1 no target, 0 slewing, 1 settling, 2 tracking, 3 tracking but the target
                             out of view (behind the airframe, past a gimbal limit, in an exclusion zone)
trk_measured         (2,)    the target was measured at this update
trk_integrations     (2,)    integrations completed since the last update (a measurement is the latest's)
trk_sigma_arcsec     (2,)    the measurement's 1-sigma per axis across the line of sight
trk_az, trk_el       (2,)    the gimbal's azimuth and elevation, rad
trk_in_sun           (2,)    the boresight (on its target, along its slew or at rest) inside the sun's
                             exclusion zone, by the truth (the environment's cost channel)
trk_in_moon          (2,)    likewise the moon's
===================  ======  ==========================================================================
"""


class TrackerRecord(FlightRecord):
    """The rows of :data:`TRACKER_RECORD_DTYPE` of one flight, each field an attribute."""

    __slots__ = ()

    def __init__(self, rows: np.ndarray):
        rows = np.asarray(rows)
        if rows.dtype != TRACKER_RECORD_DTYPE or rows.ndim != 1:
            raise TypeError(f"a TrackerRecord holds a 1-D array of TRACKER_RECORD_DTYPE, got {rows.dtype} of shape "
                            f"{rows.shape}")
        self.rows = rows

    def __getattr__(self, name: str) -> np.ndarray:
        if name == "trk_measured":
            return self.rows[name].view(np.bool_)
        if name in TRACKER_RECORD_DTYPE.names:
            return self.rows[name]
        raise AttributeError(f"TrackerRecord has no field {name!r}; fields: {', '.join(TRACKER_RECORD_DTYPE.names)}")

    @classmethod
    def empty(cls) -> "TrackerRecord":
        return cls(np.zeros(0, TRACKER_RECORD_DTYPE))

    def rmse(self) -> dict:
        raise TypeError("a TrackerRecord holds no errors; the flight's FlightRecord does")


__all__ = ["RECORD_DTYPE", "FlightRecord", "FIELDS", "FLAGS"]
__all__ += ["TRACKER_RECORD_DTYPE", "TrackerRecord"]
