"""Flights in Python: :class:`FlightBatch` (N flights of one configuration, advanced in one numba
call, parallel over flights) and :class:`Flight` (one seeded flight, a batch of one).

Randomness (docs/architecture.md): four streams per flight spawned from one SeedSequence(seed): IMU (its
per-flight errors and sample noise), star sensor noise, altimeter noise, initial errors. Changing
the sensor selection changes only what the star stream is used for, never the IMU noise of the
flight. Same seed and same calls give bit-identical results, alone or in a batch, on any number
of threads.

The state of a flight is one row of :data:`~hale_env.flight.state.FLIGHT_DTYPE` plus the states of
its three in-flight random streams: :meth:`FlightBatch.get_state` / :meth:`FlightBatch.set_state`
save and restore it, small and picklable, and the continuation is bit-identical.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numba
import numpy as np
from numba.typed import List as TypedList

from ..atmosphere import MODEL_CODE
from ..nav.navigator import MODE_CODE, star_sigma
from ..nav.paper_measurement import MEASUREMENT_CODE
from ..rotation import C_n_b_from_euler, rotvec_to_dcm_kernel
from ..sim.autopilot import G_SIZE, Guidance
from ..sim.imu import draw_imu
from ..sim.star_sensor import N_SENSORS, StarSensors
from ..sim.trajectory import S_EULER, S_POS, S_T, S_VEL, segment_table, truth_init
from ..sky.background import params as background_params
from ..sky.ephemeris import Ephemeris, EphemerisStream
from ..strapdown import init_history
from ..units import ARCSEC, DEG
from .config import FlightConfig, filter_imu_model
from .loop import advance_batch, advance_serial
from .record import RECORD_DTYPE, TRACKER_RECORD_DTYPE, FlightRecord, TrackerRecord
from .state import CONSTS_DTYPE, EPH_WINDOW, FLIGHT_DTYPE, FlightConsts, work_dtype
from .tracking import TrackerCommand, fill_tracker_consts, init_tracker_row
from .tracking import point_tracker as _point_tracker, tracker_state as _tracker_state


def make_consts(cfg: FlightConfig, sensors: StarSensors, sky_on: bool, check_every_update: bool = True) -> FlightConsts:
    """The constants of a batch of flights of ``cfg`` with ``sensors``."""
    dt = cfg.imu.dt
    steps = cfg.navigator.update_interval_s / dt
    if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
        raise ValueError(f"navigator.update_interval_s = {cfg.navigator.update_interval_s} s must be a whole "
                         f"number of IMU periods ({dt} s)")
    r, n = cfg.sensors.refraction, cfg.navigator.refraction
    alt_sigma = cfg.navigator.altimeter_noise_m or max(cfg.altimeter.noise_m, 0.01)
    k = np.zeros(1, CONSTS_DTYPE)
    row = k[0]
    row["dt"], row["update_every"], row["mode"] = float(dt), int(round(steps)), MODE_CODE[cfg.navigator.mode]
    row["measurement"] = MEASUREMENT_CODE[cfg.navigator.measurement]
    row["paper_min_fields"] = int(cfg.navigator.paper_min_fields)
    row["speed"], row["sky_on"], row["use_background"] = float(cfg.plan.speed_mps), bool(sky_on), cfg.sky_model == "background"
    row["bg_params"] = background_params(cfg.sky_background)
    row["excl_params"] = cfg.exclusion.params()
    row["true_alpha_A"], row["true_model"] = float(r.alpha_A), MODEL_CODE[r.model]
    row["nav_alpha_A"], row["nav_model"] = float(n.alpha_A), MODEL_CODE[n.model]
    row["star_r2"] = float(star_sigma(cfg.navigator, cfg.sensors.noise_arcsec) ** 2)
    row["sigma_alt"], row["bias_alt"] = float(cfg.altimeter.noise_m), float(cfg.altimeter.bias_m)
    row["alt_r2"], row["q_vertical"] = float(alt_sigma ** 2), float(cfg.navigator.vertical_accel_psd)
    row["C_b_s"], row["tan_half_fov"] = sensors.C_b_s, sensors.tan_half_fov
    row["sigma_star"], row["check_every_update"] = float(sensors.sigma), bool(check_every_update)
    # the segment table as one (5, n + 1) array: the n + 1 start times, and the n targets and ramp
    # rates padded with a NaN that segment_index (clipped to n - 1) never reaches
    t_start, *per_segment = segment_table(cfg.plan)
    seg = np.full((5, t_start.shape[0]), np.nan)
    seg[0] = t_start
    for row_i, column in enumerate(per_segment, start=1):
        seg[row_i, :-1] = column
    fill_tracker_consts(row, cfg, sensors.catalog)
    return FlightConsts(k=k, seg=seg, index=sensors.index)


class FlightBatch:
    """N flights of one configuration and one sensor suite, advanced together.

    ``FlightBatch(config, n, sensors=None, sky=False)`` allocates the rows; :meth:`start` (re)starts
    flight i from its seed, its own start (latitude, longitude, altitude, heading: the plan's by
    default) and, with ``sky``, its ephemeris; :meth:`advance` flies every flight for the same
    time with its own command and returns one array of :data:`RECORD_DTYPE` rows per flight.
    """

    def __init__(self, config: FlightConfig | None = None, n: int = 1, sensors: StarSensors | None = None,
                 sky: bool = False, parallel: bool = True, check_every_update: bool = True):
        self.config = cfg = config or FlightConfig()
        if cfg.sky_model == "background" and not sky:
            raise ValueError("sky_model = 'background' needs an ephemeris (hale_env.sky.ephemeris.compute_ephemeris)")
        if n < 1:
            raise ValueError(f"a batch needs at least one flight, got n = {n}")
        self.sensors = sensors or StarSensors(cfg.sensors, epoch_jyear=cfg.catalog_epoch_jyear)
        if sensors is not None and sensors.config != cfg.sensors:
            raise ValueError("the StarSensors passed in were built from another StarSensorConfig")
        self.sky = bool(sky)
        self.parallel = bool(parallel)  # threads over flights (numba's NUMBA_NUM_THREADS) when n > 1
        # the record's covariance_ok: the full positive-definiteness test on every row, or (False,
        # as the environments fly) on the last row of each advance() and the O(n^2) symmetry and
        # diagonal test on the others
        self.check_every_update = bool(check_every_update)
        self.consts = make_consts(cfg, self.sensors, self.sky, self.check_every_update)
        self.dt = cfg.imu.dt
        self.update_every = self.consts.update_every
        self.imu_model = filter_imu_model(cfg.imu)
        self._fm = self.imu_model.vector(self.dt)
        self.n = int(n)
        self.rows = np.zeros(self.n, FLIGHT_DTYPE)
        # the star buffers sized from the sensors' configuration (a bound no field can exceed)
        self.work_dtype = work_dtype(self.sensors.star_capacity, self.sensors.candidate_capacity)
        self._work = np.zeros(self.n, self.work_dtype)
        self._work["cache_n"] = -1  # the sensors' candidate caches start empty
        # counts every change of the flights' state (start, advance, set_state, set_ephemeris): a
        # value computed from the rows (the onboard model's predicted sky) is current while it holds
        self.version = 0
        self.seeds = [None] * self.n
        self.ephemerides: list[Ephemeris | EphemerisStream | None] = [None] * self.n
        self._eph_first = np.zeros(self.n, dtype=np.int64)  # sample index of each window's first entry
        self._gens = [[None] * self.n for _ in range(4)]  # imu, star, altimeter, tracker Generators
        # the gimballed trackers (flight.tracking): the model the commands plan with, the
        # navigation stars, and the last advance's tracker rows (TRACKER_RECORD_DTYPE, (N, rows))
        self.n_trackers = int(cfg.trackers.n)
        self.tracker, self.navigation_stars = fill_tracker_consts(np.zeros(1, CONSTS_DTYPE)[0], cfg,
                                                                  self.sensors.catalog)
        self.tracker_records = np.zeros((self.n, 0), TRACKER_RECORD_DTYPE)
        self.tracker_written = np.zeros(self.n, dtype=np.int64)
        self._typed = None

    # --- starting a flight ----------------------------------------------------------------------

    def start(self, i: int, seed: int, start: dict | None = None, ephemeris: Ephemeris | EphemerisStream | None = None) -> None:
        """(Re)start flight ``i`` at t = 0 from ``seed``: its four random streams, the truth at its
        start (``start``: lat_deg, lon_deg, h_m, heading_deg, default the plan's), its IMU's
        drawn errors, the INS with the initial errors of Sec. 5.3.1 and the filter's P0; with
        ``sky``, its ephemeris (the real sun and moon, and the Earth's rotation angle at t0)."""
        self.version += 1
        cfg = self.config
        if self.sky and ephemeris is None:
            raise ValueError("this batch flies under the real sky: start() needs the flight's ephemeris")
        self.rows[i:i + 1] = np.zeros(1, FLIGHT_DTYPE)
        self._work[i:i + 1] = np.zeros(1, self.work_dtype)
        self._work[i]["cache_n"] = -1
        row = self.rows[i]
        seed = int(seed)
        self.seeds[i] = seed
        ss = np.random.SeedSequence(seed)
        # the tracker's stream is spawned fifth: the first four are those of a flight without one
        s_imu, s_star, s_alt, s_init, s_trk = ss.spawn(5)
        gens = (np.random.Generator(np.random.PCG64(s_imu)), np.random.Generator(np.random.PCG64(s_star)),
                np.random.Generator(np.random.PCG64(s_alt)), np.random.Generator(np.random.PCG64(s_trk)))
        rng_init = np.random.Generator(np.random.PCG64(s_init))
        for k in range(4):
            self._gens[k][i] = gens[k]
        init_tracker_row(row, self.tracker)
        self._typed = None

        plan = cfg.plan
        p = {"lat_deg": plan.lat_deg, "lon_deg": plan.lon_deg, "h_m": plan.h_m, "heading_deg": plan.heading_deg}
        p.update(start or {})
        # the Earth's rotation angle at t0: the ephemeris's (the real sky of a date) or the plan's
        self.ephemerides[i] = ephemeris
        row["A0"] = float(ephemeris.A0) if ephemeris is not None else plan.A0_deg * DEG
        if ephemeris is not None:
            self._fill_window(i, 0)
        else:
            row["eph_n"] = 2

        # the truth at t0
        truth = row["truth"]
        truth_init(truth, p["lat_deg"] * DEG, p["lon_deg"] * DEG, p["h_m"], p["heading_deg"] * DEG, plan.speed_mps)
        init_history(row["hist_true"], truth[S_VEL:S_VEL + 3], truth[S_POS:S_POS + 3])

        # the IMU of this flight (its errors, drawn), and the filter's model of it (from the spec)
        row["imu_p"], row["imu_s"] = draw_imu(cfg.imu, gens[0])
        row["fm"] = self._fm

        # the INS at t0, with the initial errors of Sec. 5.3.1
        ie = cfg.navigator.initial_error
        sig = np.array([ie.velocity_mps] * 3 + [ie.attitude_arcsec * ARCSEC] * 3
                       + [ie.position_arcsec * ARCSEC] * 2 + [ie.altitude_m])
        err = sig * (rng_init.standard_normal(9) if ie.random else np.ones(9))
        C_b_n_true = C_n_b_from_euler(*truth[S_EULER:S_EULER + 3]).T
        E = np.empty((3, 3))
        rotvec_to_dcm_kernel(-err[3:6], E)  # (I - [Phi x]) to first order
        row["C_ins"] = np.ascontiguousarray(E @ C_b_n_true)
        row["vel_ins"] = truth[S_VEL:S_VEL + 3] + err[0:3]
        row["pos_ins"] = truth[S_POS:S_POS + 3] + err[6:9]
        init_history(row["hist_ins"], row["vel_ins"], row["pos_ins"])

        # the filter
        n_x = self.imu_model.n_states
        row["n_x"] = n_x
        row["P"][:n_x * n_x] = np.diag(np.concatenate([sig**2, self.imu_model.p0_biases()])).ravel()

    # --- the ephemeris window -------------------------------------------------------------------

    def _fill_window(self, i: int, first: int) -> None:
        eph = self.ephemerides[i]
        m = min(EPH_WINDOW, eph.n_samples - first)
        row = self.rows[i]
        row["eph_n"] = m
        row["eph_t"][:m], row["eph_sun"][:m], row["eph_moon"][:m], row["eph_frac"][:m] = eph.window(first, m)
        self._eph_first[i] = first

    def set_ephemeris(self, i: int, ephemeris: Ephemeris | EphemerisStream) -> None:
        """Fly flight i under another sky from now on (the same table layout: tests and what-ifs);
        the Earth rotation angle at t0 stays the flight's."""
        self.version += 1
        if not self.sky:
            raise ValueError("this batch flies without a sky (night): it has no ephemeris to replace")
        self.ephemerides[i] = ephemeris
        self._fill_window(i, int(self._eph_first[i]))

    def _cover(self, i: int, t0: float, t1: float) -> None:
        """Slide flight i's ephemeris window so that it holds the samples around [t0, t1]."""
        eph = self.ephemerides[i]
        if eph is None:
            return
        step, n = eph.step_s, eph.n_samples
        need_lo = max(0, int(math.floor(t0 / step)) - 1)
        need_hi = min(n - 1, int(math.ceil(t1 / step)) + 1)
        if need_hi - need_lo + 1 > EPH_WINDOW:
            raise ValueError(f"an interval of {t1 - t0} s spans more than the {EPH_WINDOW} ephemeris samples a "
                             f"flight holds ({EPH_WINDOW * step} s); advance in shorter intervals")
        first = int(self._eph_first[i])
        if need_lo < first or need_hi >= first + int(self.rows[i]["eph_n"]):
            self._fill_window(i, need_lo)

    # --- flying -----------------------------------------------------------------------------------

    def _typed_lists(self):
        if self._typed is None:
            if any(g is None for g in self._gens[0]):
                raise RuntimeError("every flight of the batch must be started (start(i, seed)) before advance()")
            self._typed = tuple(TypedList(g) for g in self._gens)
        return self._typed

    def steps_for(self, seconds: float) -> int:
        n_steps = seconds / self.dt
        if not (np.isfinite(n_steps) and n_steps > 0 and abs(n_steps - round(n_steps)) < 1e-6):
            raise ValueError(f"seconds = {seconds!r} must be a positive whole number of IMU periods ({self.dt} s)")
        return int(round(n_steps))

    def advance(self, seconds: float, active: np.ndarray | None = None, mag_limit: np.ndarray | None = None,
                guidance: np.ndarray | None = None, which: np.ndarray | None = None,
                records_out: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Fly every flight (or those ``which`` (N,) bool selects) ``seconds`` more (a whole
        number of IMU periods). ``active`` (N, 3) bool: the sensors on (default all);
        ``mag_limit`` (N, 3): caps of the limiting magnitude (default the sensors' own);
        ``guidance`` (N, G_SIZE) autopilot vectors (:meth:`hale_env.sim.autopilot.Guidance.vector`),
        or None to fly the plan's segments. ``records_out``: an (N, R) array of RECORD_DTYPE to
        write the rows into (R at least the rows of the interval; the rows of a flight left alone
        are not touched) instead of a new one.

        Returns (records (N, rows) of RECORD_DTYPE, rows written (N,), 0 for a flight left alone)."""
        self.version += 1
        n_steps = self.steps_for(seconds)
        N = self.n
        run = np.ones(N, dtype=np.uint8) if which is None else np.asarray(which, dtype=np.uint8)
        if run.shape != (N,):
            raise ValueError(f"which must be {N} booleans, got shape {run.shape}")
        act = np.ones((N, N_SENSORS), dtype=np.bool_) if active is None else np.asarray(active, dtype=np.bool_)
        if act.shape != (N, N_SENSORS):
            raise ValueError(f"active must be ({N}, {N_SENSORS}) booleans (sensors I, II, III per flight), "
                             f"got shape {act.shape}")
        if not self.config.trackers.wide_field_sensors:  # a tracker flight: the strapdown sensors do not fly
            act = np.zeros((N, N_SENSORS), dtype=np.bool_)
        mags = (np.broadcast_to(self.sensors.mag_limit, (N, N_SENSORS)) if mag_limit is None
                else np.broadcast_to(np.asarray(mag_limit, dtype=float), (N, N_SENSORS)))
        if np.any(~np.isfinite(mags)) or np.any(mags > self.sensors.catalog.mag_limit):
            raise ValueError(f"mag_limit {mag_limit!r} must be finite and no fainter than the catalogue's cut "
                             f"{self.sensors.catalog.mag_limit}")
        rows = self.rows
        sel = run.astype(bool)
        every = bool(sel.all())
        pick = slice(None) if every else sel  # every flight: plain assignments, no boolean indexing
        rows["cmd_active"][pick] = act if every else act[sel]
        rows["cmd_mag"][pick] = mags if every else mags[sel]
        if guidance is None:
            rows["cmd_guide_mode"][pick] = 0
            rows["cmd_guide"][pick] = 0.0
        else:
            g = np.asarray(guidance, dtype=float)
            if g.shape != (N, G_SIZE):
                raise ValueError(f"guidance must be ({N}, {G_SIZE}) autopilot vectors, got shape {g.shape}")
            rows["cmd_guide_mode"][pick] = 1
            rows["cmd_guide"][pick] = g if every else g[sel]
        for i in np.flatnonzero(sel):
            t = float(rows[i]["truth"][S_T])
            self._cover(i, t, t + seconds)
        n_rows = int(np.max((rows["sub_step"] + n_steps) // self.update_every))
        if records_out is None:
            records = np.zeros((N, n_rows), RECORD_DTYPE)
        else:
            if not (isinstance(records_out, np.ndarray) and records_out.dtype == RECORD_DTYPE and records_out.ndim == 2
                    and records_out.shape[0] == N and records_out.shape[1] >= n_rows
                    and records_out.flags.c_contiguous):
                raise ValueError(f"records_out must be a C-contiguous ({N}, >= {n_rows}) array of RECORD_DTYPE, got "
                                 f"{getattr(records_out, 'dtype', type(records_out))} of shape "
                                 f"{getattr(records_out, 'shape', None)}")
            records = records_out[:, :n_rows]
        written = np.zeros(N, dtype=np.int64)
        rng_imu, rng_star, rng_alt, rng_trk = self._typed_lists()
        trk_records = np.zeros((N, n_rows if self.n_trackers else 0), TRACKER_RECORD_DTYPE)
        if self.parallel and N > 1:
            # one flight per chunk, taken by whichever thread is free (flights differ in cost)
            previous = numba.set_parallel_chunksize(1)
            try:
                advance_batch(rows, self._work, records, self.consts, n_steps, rng_imu, rng_star, rng_alt, rng_trk,
                              trk_records, run, written)
            finally:
                numba.set_parallel_chunksize(previous)
        else:
            advance_serial(rows, self._work, records, self.consts, n_steps, rng_imu, rng_star, rng_alt, rng_trk,
                           trk_records, run, written)
        self.tracker_records, self.tracker_written = trk_records, written
        return records, written

    # --- state --------------------------------------------------------------------------------------

    def time(self, i: int = 0) -> float:
        return float(self.rows[i]["truth"][S_T])

    # --- the gimballed trackers (flight.tracking) -------------------------------------------------

    def point_tracker(self, i: int, k: int, star: int | str) -> TrackerCommand:
        """Command tracker ``k`` of flight ``i`` to slew now to the navigation star ``star`` (an index
        of :data:`~hale_env.sim.tracker.NAVIGATION_STARS` or its name), planned on the truth's
        geometry (:func:`hale_env.flight.tracking.point_tracker`); a ValueError when it cannot."""
        self.version += 1
        return _point_tracker(self.rows[i], self.tracker, self.navigation_stars, self.n_trackers, self.sky, k, star)

    def last_transition(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """(Phi, Qd), (n_x, n_x) copies: the filter's transition matrix and process noise of flight
        i's last Kalman update (scratch of the last advance: read it before another advance)."""
        n = int(self.rows[i]["n_x"])
        w = self._work[i]
        return w["Phi"][:n * n].reshape(n, n).copy(), w["Qd"][:n * n].reshape(n, n).copy()

    def tracker_state(self, i: int) -> list[dict[str, Any]]:
        """What each tracker of flight ``i`` is doing now (:func:`hale_env.flight.tracking.tracker_state`)."""
        return _tracker_state(self.rows[i], self.tracker, self.navigation_stars, self.n_trackers, self.sky)

    def get_state(self, i: int) -> dict[str, Any]:
        """Flight i's state: its row and its random streams (small, picklable)."""
        return {"row": self.rows[i].copy(), "seed": self.seeds[i], "ephemeris": self.ephemerides[i],
                "eph_first": int(self._eph_first[i]),
                "rng": tuple(self._gens[k][i].bit_generator.state for k in range(3)),
                "rng_tracker": self._gens[3][i].bit_generator.state}

    def set_state(self, i: int, state: dict[str, Any]) -> None:
        """Put back what :meth:`get_state` returned (for this batch's configuration)."""
        self.version += 1
        self.rows[i] = state["row"]
        self.seeds[i] = state["seed"]
        self.ephemerides[i] = state["ephemeris"]
        self._eph_first[i] = state["eph_first"]
        for k in range(3):
            if self._gens[k][i] is None:
                self._gens[k][i] = np.random.Generator(np.random.PCG64())
                self._typed = None
            self._gens[k][i].bit_generator.state = state["rng"][k]
        if self._gens[3][i] is None:
            self._gens[3][i] = np.random.Generator(np.random.PCG64())
            self._typed = None
        if "rng_tracker" in state:
            self._gens[3][i].bit_generator.state = state["rng_tracker"]
        elif self.n_trackers:
            raise ValueError("this state has no tracker stream (rng_tracker): it was saved from a flight without "
                             "trackers, and this batch's flights carry them")

    def __getstate__(self):
        d = dict(self.__dict__)
        d["_typed"] = None  # numba's typed lists are rebuilt from the Generators
        return d

    def __setstate__(self, d):
        self.__dict__.update(d)


class Flight:
    """One seeded flight of the paper's navigator: a :class:`FlightBatch` of one, or a
    view of one row of a batch (:meth:`view`).

    Parameters
    ----------
    config : FlightConfig, optional
        The paper's 4 h setting by default.
    seed : int
        Seeds the four random streams (IMU, star noise, altimeter, initial errors).
    sensors : StarSensors, optional
        A prebuilt sensor suite (catalogue and index) to share between flights.
    ephemeris : Ephemeris, optional
        The real sun and moon (needed by ``sky_model = "background"``).
    keep_history : bool
        Keep every record for :meth:`history` (default True; an environment passes False, so
        that a flight's memory does not grow with its length).

    ``advance(seconds, active_sensors=(True, True, True), mag_limit=None, guidance=None)`` flies
    the next ``seconds`` (a whole number of IMU periods) and returns a :class:`FlightRecord`.
    """

    def __init__(self, config: FlightConfig | None = None, seed: int = 0, sensors: StarSensors | None = None,
                 ephemeris: Ephemeris | EphemerisStream | None = None, keep_history: bool = True):
        cfg = config or FlightConfig()
        if cfg.sky_model == "background" and ephemeris is None:
            raise ValueError("sky_model = 'background' needs an ephemeris (hale_env.sky.ephemeris.compute_ephemeris)")
        self.batch = FlightBatch(cfg, 1, sensors=sensors, sky=ephemeris is not None)
        self.batch.start(0, seed, ephemeris=ephemeris)
        self.i = 0
        self.keep_history = keep_history
        self._records: list[FlightRecord] = []

    @classmethod
    def view(cls, batch: FlightBatch, i: int) -> "Flight":
        """Flight ``i`` of ``batch`` as a Flight (its state is the batch's row; advance() flies
        that flight alone)."""
        obj = cls.__new__(cls)
        obj.batch, obj.i, obj.keep_history, obj._records = batch, int(i), False, []
        return obj

    # the configuration and the parts a user reads (views into the flight's row)
    config = property(lambda self: self.batch.config)
    sensors = property(lambda self: self.batch.sensors)
    seed = property(lambda self: self.batch.seeds[self.i])
    dt = property(lambda self: self.batch.dt)
    update_every = property(lambda self: self.batch.update_every)
    mode = property(lambda self: self.batch.config.navigator.mode)
    imu_model = property(lambda self: self.batch.imu_model)
    row = property(lambda self: self.batch.rows[self.i], doc="the flight's state (FLIGHT_DTYPE)")
    truth = property(lambda self: self.batch.rows[self.i]["truth"], doc="the truth state (trajectory.S_* layout)")
    C_ins = property(lambda self: self.batch.rows[self.i]["C_ins"], doc="the INS attitude C_b^n")
    vel_ins = property(lambda self: self.batch.rows[self.i]["vel_ins"], doc="the INS velocity, E-N-U, m/s")
    pos_ins = property(lambda self: self.batch.rows[self.i]["pos_ins"], doc="the INS position (lat, lon, h)")
    bias_hat = property(lambda self: self.batch.rows[self.i]["bias_hat"], doc="the INS's bias compensation")
    imu_params = property(lambda self: self.batch.rows[self.i]["imu_p"], doc="the IMU's drawn errors (sim.imu.P_*)")
    imu_state = property(lambda self: self.batch.rows[self.i]["imu_s"], doc="the IMU's wandering biases (sim.imu.W_*)")
    A0 = property(lambda self: float(self.batch.rows[self.i]["A0"]), doc="the Earth rotation angle at t0, rad")

    @property
    def ephemeris(self) -> Ephemeris | EphemerisStream | None:
        return self.batch.ephemerides[self.i]

    @ephemeris.setter
    def ephemeris(self, ephemeris: Ephemeris | EphemerisStream) -> None:
        self.batch.set_ephemeris(self.i, ephemeris)

    @property
    def x(self) -> np.ndarray:
        n = int(self.row["n_x"])
        return self.row["x"][:n]

    @property
    def P(self) -> np.ndarray:
        """The filter's covariance (n_x, n_x), a view into the flight's row."""
        n = int(self.row["n_x"])
        return self.row["P"][:n * n].reshape(n, n)

    def last_star_epoch(self) -> tuple[np.ndarray, np.ndarray]:
        """The stars of the last star epoch, as the navigator received them: their catalogue
        directions u_r (n, 3) in i and their measured apparent directions (n, 3) in b (copies;
        n = 0 when no star was seen). What a study of the CNS solutions an epoch allows reads."""
        w = self.batch._work[self.i]
        n = int(w["n_star"])
        return w["u_r"][:n].copy(), w["v_meas"][:n].copy()

    @property
    def _rng_imu(self) -> np.random.Generator:
        return self.batch._gens[0][self.i]

    @property
    def _rng_alt(self) -> np.random.Generator:
        return self.batch._gens[2][self.i]

    @property
    def time(self) -> float:
        """Seconds flown since t0."""
        return self.batch.time(self.i)

    def advance(self, seconds: float, active_sensors: Sequence[bool] = (True, True, True),
                mag_limit: float | Sequence[float] | None = None, guidance: Guidance | None = None) -> FlightRecord:
        """Fly ``seconds`` more with the given sensors on; return the interval's record.

        ``mag_limit`` (one value or one per sensor) overrides the configured limiting magnitudes
        for this interval (the paper's 24 h schedule); with ``sky_model = "background"`` it caps
        the background model's. ``guidance`` hands the truth to the autopilot for the interval
        (the environments' manoeuvres); without it the flight plan's segments are flown.
        """
        b = self.batch
        b.steps_for(seconds)
        active = np.asarray(active_sensors, dtype=np.bool_)
        if active.shape != (N_SENSORS,):
            raise ValueError(f"active_sensors must give {N_SENSORS} booleans (sensors I, II, III), got {active_sensors!r}")
        N = b.n
        mags = None if mag_limit is None else np.broadcast_to(
            np.broadcast_to(np.asarray(mag_limit, dtype=float), (N_SENSORS,)), (N, N_SENSORS))
        guide = None if guidance is None else np.broadcast_to(guidance.vector(), (N, G_SIZE))
        which = np.zeros(N, dtype=bool)
        which[self.i] = True
        records, written = b.advance(seconds, np.broadcast_to(active, (N, N_SENSORS)), mags, guide, which)
        record = FlightRecord(records[self.i, :written[self.i]])
        if self.keep_history:
            self._records.append(record)
            if b.n_trackers:
                self._tracker_rows.append(self.tracker_record)
        return record

    # the gimballed trackers (flight.tracking)

    @property
    def _tracker_rows(self) -> list[TrackerRecord]:
        if "_tracker_history" not in self.__dict__:
            self.__dict__["_tracker_history"] = []
        return self.__dict__["_tracker_history"]

    @property
    def tracker_record(self) -> TrackerRecord:
        """The trackers' rows of the last :meth:`advance` (TRACKER_RECORD_DTYPE, one per update;
        none for a flight without trackers)."""
        b = self.batch
        n = int(b.tracker_written[self.i]) if b.n_trackers else 0
        return TrackerRecord(b.tracker_records[self.i, :n].copy())

    def tracker_history(self) -> TrackerRecord:
        """Every tracker row so far (with ``keep_history``)."""
        return TrackerRecord.concatenate(self._tracker_rows)

    def point_tracker(self, k: int, star: int | str) -> TrackerCommand:
        """Command tracker ``k`` to slew now to the navigation star ``star`` (index or name):
        :meth:`FlightBatch.point_tracker`."""
        return self.batch.point_tracker(self.i, k, star)

    def tracker_state(self) -> list[dict[str, Any]]:
        """What each tracker is doing now: :meth:`FlightBatch.tracker_state`."""
        return self.batch.tracker_state(self.i)

    def history(self) -> FlightRecord:
        """Every row so far (with ``keep_history``)."""
        return FlightRecord.concatenate(self._records)

    def get_state(self) -> dict[str, Any]:
        """The flight's state (its row and random streams): small and picklable."""
        return self.batch.get_state(self.i)

    def set_state(self, state: dict[str, Any]) -> None:
        """Put back what :meth:`get_state` returned; the continuation is bit-identical."""
        self.batch.set_state(self.i, state)


__all__ = ["FlightBatch", "Flight", "make_consts"]
