"""One seeded flight: truth, IMU, star sensors, altimeter and the deep-integrated navigator,
advanced together (layer 5 of DESIGN.md; no Gymnasium here).

``Flight(config, seed).advance(seconds, active_sensors)`` runs the 10 Hz loop inside one numba
call and returns what happened in the interval, one row per Kalman update (2 Hz by default):
the truth errors of the navigation solution, the stars each sensor saw, the filter's own
consistency figures (normalised estimation errors squared, NEES) and the loss of eq. 26.

Per IMU step (0.1 s): the truth advances under the active segment's command and gives the exact
IMU increments (:mod:`hale_env.sim.trajectory`); the IMU corrupts them with its error model
(:func:`hale_env.sim.imu.imu_measure`: turn-on biases, bias instability, random walks, scale
factor, misalignment, g-sensitivity); the INS compensates the filter's bias estimates and
mechanises (:mod:`hale_env.nav.sins`); the transition matrix accumulates F
(:mod:`hale_env.nav.kalman`).
Per update (0.5 s): the covariance is propagated; the sensors observe the catalogue from the true
state (refracted, in the field, with noise); the navigator forms its star measurement
(:mod:`hale_env.nav.navigator`) and the altimeter's; the filter updates, feeds back and resets.

The filter knows its IMU through an :class:`~hale_env.nav.kalman.InertialErrorModel` made from
the spec sheet by :func:`filter_imu_model`; what it does not model is process noise by a
written rule (there).

Randomness (DESIGN.md): four streams spawned from one SeedSequence(seed): IMU (its per-flight
errors and sample noise), star sensor noise, altimeter noise, initial errors. Changing the sensor selection
changes only what the star stream is used for, never the IMU noise of the flight. Same seed and
same calls give bit-identical results.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Literal, Sequence

import numpy as np
from numba import njit
from pydantic import Field

from .atmosphere import MODEL_CODE, refraction_coefficients_kernel
from .config import StrictModel
from .earth import OMEGA_IE, normal_gravity, radii
from .nav.cns import correct_refraction_kernel
from .nav.kalman import (FM_DECAY_A, FM_DECAY_G, FM_INV_TAU_A, FM_INV_TAU_G, FM_Q_ACCEL, FM_Q_GYRO, F_matrix,
                         IDX_ACCEL, IDX_ACCEL_GM, IDX_ATT, IDX_GYRO, IDX_GYRO_GM, IDX_POS, IDX_VEL, N_STATES,
                         InertialErrorModel, accumulate_transition, bias_process_noise, cholesky_lower,
                         process_noise, propagate, unmodelled_process_noise)
from .nav.navigator import MODE_CODE, NavigatorConfig, altimeter_update, star_information, star_sigma, star_update
from .nav.sins import HIST_SIZE, init_history, shift_history, sins_step
from .nav.sins import _matmul3 as _matmul  # the one 3x3 product of the hot loops (out must not alias)
from .rotation import (C_e_n_kernel, C_i_e_kernel, C_n_b_from_euler, euler_from_C_n_b_kernel, rotvec_to_dcm_kernel)
from .sim.imu import (DEG_PER_H_PER_G, DEG_PER_H_PER_SQRT_H, DEG_PER_SQRT_H, PPM, UG_PER_SQRT_H, UG_PER_SQRT_HZ,
                      AltimeterConfig, IMUConfig, draw_imu, imu_measure)
from .sim.star_sensor import N_SENSORS, StarSensorConfig, StarSensors, observe_kernel, perturb_direction_kernel
from .sim.sensor_sky import SK_EXCLUDED, SK_IN_MOON, SK_IN_SUN, SK_LOW, SK_MAG, SK_SIZE, ExclusionConfig, sensor_sky_kernel
from .sim.trajectory import (S_EULER, S_POS, S_T, S_VEL, TRUTH_SIZE, FlightPlanConfig, segment_index, segment_table,
                             truth_C_b_n, truth_imu_step, truth_init)
from .sky.background import SkyBackgroundConfig, params as background_params
from .sky.ephemeris import Ephemeris, aircraft_position_i, moon_direction_from, sun_moon_at
from .units import ARCSEC, DEG, DEG_PER_HOUR, G0, MICRO_G

MAX_STARS = 256  # stars per update, all sensors; far above the ~25 at M = 8.0


class FlightConfig(StrictModel):
    """Everything one flight needs; every default is the paper's (Sec. 5.3, Table 2)."""

    plan: FlightPlanConfig = Field(default_factory=FlightPlanConfig)
    sensors: StarSensorConfig = Field(default_factory=StarSensorConfig)
    imu: IMUConfig = Field(default_factory=IMUConfig)
    altimeter: AltimeterConfig = Field(default_factory=AltimeterConfig)
    navigator: NavigatorConfig = Field(default_factory=NavigatorConfig)
    exclusion: ExclusionConfig = Field(default_factory=ExclusionConfig)
    sky_model: Literal["fixed", "background"] = Field(
        "fixed", description="limiting magnitudes: fixed (the sensors' own, or advance's mag_limit) or from the "
                             "sky-background model (needs an ephemeris)")
    sky_background: SkyBackgroundConfig = Field(default_factory=SkyBackgroundConfig)
    catalog_epoch_jyear: float = Field(2025.0, ge=1900.0, le=2200.0, description="epoch of the star positions")


@dataclass(frozen=True)
class Guidance:
    """A command for the truth's autopilot: fly ``heading_deg`` at ``altitude_m`` as coordinated
    manoeuvres (bank at most ``bank_max_deg``, pitch at most ``pitch_max_deg``, roll and pitch
    rates limited), optionally weaving: the heading command alternates by +-``weave_amplitude_deg``
    every half ``weave_period_s``. Heading rate command ``k_psi`` times the heading error, climb
    rate ``k_h`` times the altitude error, both limited."""

    heading_deg: float
    altitude_m: float
    weave_amplitude_deg: float = 0.0
    weave_period_s: float = 240.0
    weave_t0_s: float = 0.0
    bank_max_deg: float = 10.0
    pitch_max_deg: float = 2.0
    roll_rate_deg_s: float = 1.0
    pitch_rate_deg_s: float = 0.1
    k_psi: float = 0.05
    k_h: float = 1.0 / 60.0

    def vector(self) -> np.ndarray:
        for name in ("bank_max_deg", "pitch_max_deg", "roll_rate_deg_s", "pitch_rate_deg_s", "k_psi", "k_h",
                     "weave_period_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"Guidance.{name} = {value!r} must be positive")
        if not 0.0 < self.bank_max_deg < 60.0 or not 0.0 < self.pitch_max_deg < 20.0:
            raise ValueError("Guidance: bank_max_deg must be in (0, 60) and pitch_max_deg in (0, 20)")
        if not np.isfinite(self.heading_deg) or not (0.0 <= self.altitude_m <= 25000.0):
            raise ValueError(f"Guidance: heading_deg must be finite and altitude_m within 0-25000 m, got "
                             f"{self.heading_deg!r}, {self.altitude_m!r}")
        g = np.zeros(G_SIZE)
        g[G_PSI] = self.heading_deg * DEG
        g[G_H] = self.altitude_m
        g[G_WEAVE_AMP] = self.weave_amplitude_deg * DEG
        g[G_WEAVE_PERIOD] = self.weave_period_s
        g[G_WEAVE_T0] = self.weave_t0_s
        g[G_BANK_MAX] = self.bank_max_deg * DEG
        g[G_PITCH_MAX] = self.pitch_max_deg * DEG
        g[G_ROLL_RATE] = self.roll_rate_deg_s * DEG
        g[G_PITCH_RATE] = self.pitch_rate_deg_s * DEG
        g[G_K_PSI] = self.k_psi
        g[G_K_H] = self.k_h
        return g


@dataclass
class FlightRecord:
    """One row per Kalman update of an interval. Errors are INS minus truth.

    t (s); attitude_error_arcsec (n, 3): pitch, roll, yaw; velocity_error_mps (n, 3): E, N, U;
    position_error_arcsec (n, 2): lat, lon; altitude_error_m (n,); horizontal_error_m (n,);
    stars (n, 3): stars seen per sensor; nees_position (n,) (2 dof: lat, lon) and
    nees_attitude (n,) (3 dof: Phi) after the update; nis (n,) and measurements (n,): the summed
    normalised innovation squared and the number of scalar star measurements; loss (n,): eq. 26
    with the updated INS attitude and zenith (0 without stars); sigma_position_m (n, 2) and
    sigma_attitude_arcsec (n, 3): the filter's 1-sigma; covariance_ok (n,): P symmetric and
    positive definite after the update; per sensor (n, 3): in_sun, in_moon, low_elevation (the
    exclusion zones, from the true state), limiting_magnitude, sensor_on (commanded on).
    """

    t: np.ndarray
    attitude_error_arcsec: np.ndarray
    velocity_error_mps: np.ndarray
    position_error_arcsec: np.ndarray
    altitude_error_m: np.ndarray
    horizontal_error_m: np.ndarray
    stars: np.ndarray
    nees_position: np.ndarray
    nees_attitude: np.ndarray
    nis: np.ndarray
    measurements: np.ndarray
    loss: np.ndarray
    sigma_position_m: np.ndarray
    sigma_attitude_arcsec: np.ndarray
    covariance_ok: np.ndarray
    in_sun: np.ndarray
    in_moon: np.ndarray
    low_elevation: np.ndarray
    limiting_magnitude: np.ndarray
    sensor_on: np.ndarray

    def __len__(self) -> int:
        return int(self.t.size)

    @classmethod
    def concatenate(cls, records: Sequence["FlightRecord"]) -> "FlightRecord":
        return cls(**{f.name: np.concatenate([getattr(r, f.name) for r in records]) for f in fields(cls)})

    def window(self, t0: float, t1: float) -> "FlightRecord":
        """The rows with t0 < t <= t1."""
        keep = (self.t > t0) & (self.t <= t1)
        return type(self)(**{f.name: getattr(self, f.name)[keep] for f in fields(self)})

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


# indices of the per-update record array written by the kernel
R_T, R_ATT, R_VEL, R_POS, R_HOR, R_STARS, R_NEES_P, R_NEES_A, R_NIS, R_NMEAS, R_LOSS, R_SIG_P, R_SIG_A, R_OK = (
    0, 1, 4, 7, 10, 11, 14, 15, 16, 17, 18, 19, 21, 24)
R_IN_SUN, R_IN_MOON, R_LOW, R_MAG, R_ON = 25, 28, 31, 34, 37
R_SIZE = 40

# the guidance vector of the autopilot (guide_mode 1)
G_PSI, G_H, G_WEAVE_AMP, G_WEAVE_PERIOD, G_WEAVE_T0, G_BANK_MAX, G_PITCH_MAX, G_ROLL_RATE, G_PITCH_RATE, G_K_PSI, G_K_H = range(11)
G_SIZE = 11


@njit(cache=True)
def _transpose(A, out):
    for i in range(3):
        for j in range(3):
            out[i, j] = A[j, i]


@njit(cache=True)
def _is_positive_definite(P, L):
    """True if P is exactly symmetric and its Cholesky factor (into L) exists."""
    n = P.shape[0]
    for i in range(n):
        for j in range(i + 1, n):
            if P[i, j] != P[j, i]:
                return False
    return cholesky_lower(P, L)


@njit(cache=True)
def _quadratic_inverse(P, start, m, e):
    """e^T (P[start:start+m, start:start+m])^-1 e (m = 2 or 3); NaN when that block of P is
    singular (a state the filter is told is known exactly, e.g. an ideal IMU)."""
    S = np.empty((m, m))
    for i in range(m):
        for j in range(m):
            S[i, j] = P[start + i, start + j]
    scale = 0.0
    for i in range(m):
        scale = max(scale, S[i, i])
    if not scale > 0.0 or abs(np.linalg.det(S)) <= 1e-12 * scale**m:
        return np.nan
    return float(e @ np.linalg.solve(S, e))


@njit(cache=True)
def autopilot(truth, guide, speed, dt):
    """(bank target, pitch target) that steer the truth toward the commanded heading and altitude
    as coordinated manoeuvres inside the limits of ``guide`` (see :class:`Guidance`)."""
    psi_c = guide[G_PSI]
    if guide[G_WEAVE_AMP] > 0.0 and guide[G_WEAVE_PERIOD] > 0.0:
        phase = math.sin(2.0 * math.pi * (truth[S_T] - guide[G_WEAVE_T0]) / guide[G_WEAVE_PERIOD])
        psi_c += guide[G_WEAVE_AMP] if phase >= 0.0 else -guide[G_WEAVE_AMP]
    e = psi_c - truth[S_EULER]
    e -= 2.0 * math.pi * math.floor(e / (2.0 * math.pi) + 0.5)
    rate_max = G0 * math.tan(guide[G_BANK_MAX]) / speed
    rate = min(max(guide[G_K_PSI] * e, -rate_max), rate_max)
    bank = math.atan(speed * rate / G0)
    climb_max = speed * math.sin(guide[G_PITCH_MAX])
    climb = min(max(guide[G_K_H] * (guide[G_H] - truth[S_POS + 2]), -climb_max), climb_max)
    pitch = math.asin(climb / speed)
    return bank, pitch


@njit(cache=True)
def advance_kernel(n_steps, dt, update_every, mode, A0,
                   seg_t, seg_bank, seg_pitch, seg_roll_rate, seg_pitch_rate, speed, guide_mode, guide,
                   sky_on, eph_t, eph_sun, eph_moon, eph_frac, use_background, bg_params, excl_params,
                   truth, hist_true, C_ins, vel_ins, pos_ins, hist_ins, bias_hat, imu_sums,
                   x, P, Phi_acc, sub_step,
                   imu_p, imu_s, rng_imu, fm,
                   index, C_b_s, tan_half_fov, mag_limit, active, sigma_star, rng_star,
                   true_alpha_A, true_model, nav_alpha_A, nav_model, star_r2,
                   sigma_alt, bias_alt, alt_r2, rng_alt, q_vertical, records):
    """The 10 Hz loop of one interval (see the module docstring). Returns the rows written."""
    # work arrays (allocated once per call, not per step)
    dth = np.empty(3)
    dv = np.empty(3)
    f_n = np.empty(3)
    n_x = P.shape[0]  # 15 states, or 21 with the Gauss-Markov parts
    F = np.zeros((n_x, n_x))
    Qd = np.empty((n_x, n_x))
    work = np.empty((n_x, n_x))
    L = np.zeros((n_x, n_x))
    hvec = np.empty(n_x)
    kwork = np.empty(2 * n_x)
    dv_off = np.empty(3)
    theta_map = np.empty((3, 3))
    C_bn_true = np.empty((3, 3))
    C_nb_true = np.empty((3, 3))
    C_nb_ins = np.empty((3, 3))
    C_en = np.empty((3, 3))
    C_ie = np.empty((3, 3))
    T3 = np.empty((3, 3))
    C_ib_true = np.empty((3, 3))
    C_ib_ins = np.empty((3, 3))
    C_i_s = np.empty((C_b_s.shape[0], 3, 3))
    E = np.empty((3, 3))
    zeta_i = np.empty(3)
    zeta_b = np.empty(3)
    v_true = np.empty(3)
    M = np.empty((3, 3))
    Y = np.empty(3)
    cand = np.empty(4096, dtype=np.int64)
    star_idx = np.empty(MAX_STARS, dtype=np.int64)
    sensor_id = np.empty(MAX_STARS, dtype=np.int64)
    u_a = np.empty((MAX_STARS, 3))
    u_r = np.empty((MAX_STARS, 3))
    v_meas = np.empty((MAX_STARS, 3))
    v_corr = np.empty((MAX_STARS, 3))
    dvel = np.empty(3)
    dpos = np.empty(3)
    phi = np.empty(3)
    e2 = np.empty(2)
    e3 = np.empty(3)
    sun_i = np.zeros(3)
    moon_r = np.zeros(3)
    moon_dir = np.zeros(3)
    r_air = np.empty(3)
    sky = np.zeros((C_b_s.shape[0], SK_SIZE))
    effective = np.empty(active.shape[0], dtype=np.bool_)
    mags = np.empty(mag_limit.shape[0])
    n_rows = 0

    for k in range(n_steps):
        # --- truth and IMU ------------------------------------------------------------------
        if guide_mode == 0:
            i = segment_index(seg_t, truth[S_T] + 0.5 * dt)
            truth_imu_step(truth, hist_true, seg_bank[i], seg_pitch[i], seg_roll_rate[i], seg_pitch_rate[i],
                           speed, dt, dth, dv)
        else:
            bank_t, pitch_t = autopilot(truth, guide, speed, dt)
            truth_imu_step(truth, hist_true, bank_t, pitch_t, guide[G_ROLL_RATE], guide[G_PITCH_RATE],
                           speed, dt, dth, dv)
        imu_measure(imu_p, imu_s, rng_imu, dth, dv, dt)
        for a in range(3):
            imu_sums[a] += dth[a]
            imu_sums[3 + a] += dv[a]
        # the INS compensates its estimates: constant parts, and the Gauss-Markov parts decaying
        for a in range(3):
            dth[a] -= (bias_hat[a] + bias_hat[6 + a]) * dt
            dv[a] -= (bias_hat[3 + a] + bias_hat[9 + a]) * dt
            bias_hat[6 + a] *= fm[FM_DECAY_G]
            bias_hat[9 + a] *= fm[FM_DECAY_A]
        # --- INS and the transition matrix ---------------------------------------------------
        sins_step(C_ins, vel_ins, pos_ins, hist_ins, dth, dv, dt, f_n)
        F_matrix(pos_ins, vel_ins, f_n, C_ins, F, False, True, fm[FM_INV_TAU_G], fm[FM_INV_TAU_A])
        accumulate_transition(Phi_acc, F, dt)
        sub_step[0] += 1
        if sub_step[0] < update_every:
            continue
        sub_step[0] = 0

        # --- the update epoch ------------------------------------------------------------------
        T_upd = update_every * dt
        process_noise(C_ins, fm[FM_Q_GYRO], fm[FM_Q_ACCEL], T_upd, Qd)
        Qd[IDX_VEL + 2, IDX_VEL + 2] += q_vertical * T_upd
        bias_process_noise(Qd, fm, T_upd)
        g_T = normal_gravity(pos_ins[0], pos_ins[2]) * T_upd
        dv_off[0], dv_off[1], dv_off[2] = imu_sums[3], imu_sums[4], imu_sums[5] - g_T
        unmodelled_process_noise(Qd, fm, imu_sums[0:3], dv_off)
        for r in range(6):
            imu_sums[r] = 0.0
        propagate(P, Phi_acc, Qd, work)
        for r in range(n_x):
            for c in range(n_x):
                Phi_acc[r, c] = 1.0 if r == c else 0.0
        t = truth[S_T]
        A = A0 + OMEGA_IE * t
        C_i_e_kernel(A, C_ie)
        truth_C_b_n(truth, C_bn_true)
        _transpose(C_bn_true, C_nb_true)
        C_e_n_kernel(truth[S_POS], truth[S_POS + 1], C_en)
        _matmul(C_nb_true, C_en, T3)
        _matmul(T3, C_ie, C_ib_true)
        # true zenith in i: C_e^i (Up in e), Up in e = row 3 of C_e^n
        for r in range(3):
            zeta_i[r] = C_ie[0, r] * C_en[2, 0] + C_ie[1, r] * C_en[2, 1] + C_ie[2, r] * C_en[2, 2]
        _transpose(C_ins, C_nb_ins)
        C_e_n_kernel(pos_ins[0], pos_ins[1], C_en)
        _matmul(C_nb_ins, C_en, T3)
        _matmul(T3, C_ie, C_ib_ins)
        for r in range(3):
            zeta_b[r] = C_nb_ins[r, 2]  # Up in b by the INS

        counts0 = 0
        counts1 = 0
        counts2 = 0
        n_star = 0
        n_meas = 0
        nis = 0.0
        for j in range(C_b_s.shape[0]):
            _matmul(C_b_s[j], C_ib_true, C_i_s[j])
        # the sky the sensors face, from the true state: exclusion zones and limiting magnitudes
        if sky_on:
            sun_moon_at(eph_t, eph_sun, eph_moon, t, sun_i, moon_r)
            frac = np.interp(t, eph_t, eph_frac)
            aircraft_position_i(truth[S_POS], truth[S_POS + 1], truth[S_POS + 2], A, r_air)
            moon_direction_from(moon_r, r_air, moon_dir)
        else:
            frac = 0.0
        sensor_sky_kernel(C_i_s, zeta_i, sun_i, moon_dir, frac, truth[S_POS + 2], use_background, mag_limit,
                          bg_params, excl_params, sky)
        any_active = False
        for j in range(active.shape[0]):
            effective[j] = active[j] and sky[j, SK_EXCLUDED] < 0.5
            mags[j] = sky[j, SK_MAG]
            any_active = any_active or effective[j]
        if mode != 2 and any_active:
            A_t, B_t = refraction_coefficients_kernel(truth[S_POS + 2], true_alpha_A, true_model)
            n_star = observe_kernel(index, C_i_s, tan_half_fov, mags, effective, zeta_i, A_t, B_t,
                                    cand, star_idx, sensor_id, u_a)
            n_star = min(n_star, MAX_STARS)
            for l in range(n_star):
                for r in range(3):
                    u_r[l, r] = index.u[star_idx[l], r]
                for r in range(3):
                    v_true[r] = C_ib_true[r, 0] * u_a[l, 0] + C_ib_true[r, 1] * u_a[l, 1] + C_ib_true[r, 2] * u_a[l, 2]
                n1 = rng_star.standard_normal()
                n2 = rng_star.standard_normal()
                perturb_direction_kernel(v_true, n1, n2, sigma_star, v_meas[l])
                if sensor_id[l] == 0:
                    counts0 += 1
                elif sensor_id[l] == 1:
                    counts1 += 1
                else:
                    counts2 += 1
            if n_star > 0:
                if mode == 0:  # corrected: refraction removed about the INS zenith (Fig. 9)
                    A_n, B_n = refraction_coefficients_kernel(min(max(pos_ins[2], 0.0), 25000.0),
                                                              nav_alpha_A, nav_model)
                    correct_refraction_kernel(v_meas[:n_star], zeta_b, A_n, B_n, v_corr[:n_star])
                else:
                    v_corr[:n_star] = v_meas[:n_star]
                star_information(u_r, v_corr, n_star, C_ib_ins, M, Y)
                n_meas, nis = star_update(x, P, M, Y, C_nb_ins, pos_ins[0], star_r2, hvec, kwork, theta_map)
        # altimeter (eq. 36); every mode, as the paper takes h from the altimeter
        h_alt = truth[S_POS + 2] + bias_alt + sigma_alt * rng_alt.standard_normal()
        nis += altimeter_update(x, P, pos_ins[2], h_alt, alt_r2, hvec, kwork)

        # --- feedback and reset ---------------------------------------------------------------
        for r in range(3):
            dvel[r] = -x[IDX_VEL + r]
            dpos[r] = -x[IDX_POS + r]
            vel_ins[r] += dvel[r]
            pos_ins[r] += dpos[r]
            phi[r] = x[IDX_ATT + r]
            bias_hat[r] += x[IDX_GYRO + r]
            bias_hat[3 + r] += x[IDX_ACCEL + r]
            if n_x > N_STATES:
                bias_hat[6 + r] += x[IDX_GYRO_GM + r]
                bias_hat[9 + r] += x[IDX_ACCEL_GM + r]
        # C_b^n(INS) = (I - [Phi x]) C_b^n  ->  C_b^n = exp([Phi x]) C_b^n(INS)
        rotvec_to_dcm_kernel(phi, E)
        _matmul(E, C_ins, T3)
        C_ins[:, :] = T3
        shift_history(hist_ins, dvel, dpos)
        for r in range(n_x):
            x[r] = 0.0

        # --- record ------------------------------------------------------------------------
        rec = records[n_rows]
        rec[R_T] = t
        psi_i, th_i, ph_i = euler_from_C_n_b_kernel(C_ins.T)
        psi_t, th_t, ph_t = euler_from_C_n_b_kernel(C_bn_true.T)
        d_psi = psi_i - psi_t
        d_psi -= 2.0 * math.pi * math.floor(d_psi / (2.0 * math.pi) + 0.5)
        d_ph = ph_i - ph_t
        d_ph -= 2.0 * math.pi * math.floor(d_ph / (2.0 * math.pi) + 0.5)
        rec[R_ATT + 0] = th_i - th_t
        rec[R_ATT + 1] = d_ph
        rec[R_ATT + 2] = d_psi
        for r in range(3):
            rec[R_VEL + r] = vel_ins[r] - truth[S_VEL + r]
            rec[R_POS + r] = pos_ins[r] - truth[S_POS + r]
        R_M, R_N = radii(truth[S_POS])
        dn = rec[R_POS] * (R_M + truth[S_POS + 2])
        de = rec[R_POS + 1] * (R_N + truth[S_POS + 2]) * math.cos(truth[S_POS])
        rec[R_HOR] = math.sqrt(dn * dn + de * de)
        rec[R_STARS + 0] = counts0
        rec[R_STARS + 1] = counts1
        rec[R_STARS + 2] = counts2
        # NEES: the true error in the filter's convention, against the filter's P
        e2[0], e2[1] = rec[R_POS], rec[R_POS + 1]
        rec[R_NEES_P] = _quadratic_inverse(P, IDX_POS, 2, e2)
        _transpose(C_ins, C_nb_ins)  # updated INS C_n_b
        _matmul(C_ins, C_nb_true, E)  # C_b^n(INS) C_n^b = I - [Phi x]
        e3[0] = 0.5 * (E[2, 1] - E[1, 2])
        e3[1] = 0.5 * (E[0, 2] - E[2, 0])
        e3[2] = 0.5 * (E[1, 0] - E[0, 1])
        for r in range(3):
            e3[r] = -e3[r]
        rec[R_NEES_A] = _quadratic_inverse(P, IDX_ATT, 3, e3)
        rec[R_NIS] = nis
        rec[R_NMEAS] = n_meas
        # loss of eq. 26 with the updated INS attitude and zenith, a_l = 1 / n (A11)
        loss = 0.0
        if n_star > 0:
            C_e_n_kernel(pos_ins[0], pos_ins[1], C_en)
            _matmul(C_nb_ins, C_en, T3)
            _matmul(T3, C_ie, C_ib_ins)
            for r in range(3):
                zeta_b[r] = C_nb_ins[r, 2]
            for l in range(n_star):
                vr0 = C_ib_ins[0, 0] * u_r[l, 0] + C_ib_ins[0, 1] * u_r[l, 1] + C_ib_ins[0, 2] * u_r[l, 2]
                vr1 = C_ib_ins[1, 0] * u_r[l, 0] + C_ib_ins[1, 1] * u_r[l, 1] + C_ib_ins[1, 2] * u_r[l, 2]
                vr2 = C_ib_ins[2, 0] * u_r[l, 0] + C_ib_ins[2, 1] * u_r[l, 1] + C_ib_ins[2, 2] * u_r[l, 2]
                wa0, wa1, wa2 = v_meas[l, 0], v_meas[l, 1], v_meas[l, 2]
                s = ((wa1 * vr2 - wa2 * vr1) * zeta_b[0] + (wa2 * vr0 - wa0 * vr2) * zeta_b[1]
                     + (wa0 * vr1 - wa1 * vr0) * zeta_b[2])
                loss += s * s
            loss /= n_star
        rec[R_LOSS] = loss
        rec[R_SIG_P + 0] = math.sqrt(max(P[IDX_POS, IDX_POS], 0.0)) * (R_M + truth[S_POS + 2])
        rec[R_SIG_P + 1] = (math.sqrt(max(P[IDX_POS + 1, IDX_POS + 1], 0.0)) * (R_N + truth[S_POS + 2])
                            * math.cos(truth[S_POS]))
        for r in range(3):
            rec[R_SIG_A + r] = math.sqrt(max(P[IDX_ATT + r, IDX_ATT + r], 0.0))
        rec[R_OK] = 1.0 if _is_positive_definite(P, L) else 0.0
        for j in range(C_b_s.shape[0]):
            rec[R_IN_SUN + j] = sky[j, SK_IN_SUN]
            rec[R_IN_MOON + j] = sky[j, SK_IN_MOON]
            rec[R_LOW + j] = sky[j, SK_LOW]
            rec[R_MAG + j] = sky[j, SK_MAG]
            rec[R_ON + j] = 1.0 if active[j] else 0.0
        n_rows += 1
    return n_rows


def _to_record(rows: np.ndarray) -> FlightRecord:
    return FlightRecord(
        t=rows[:, R_T].copy(),
        attitude_error_arcsec=rows[:, R_ATT:R_ATT + 3] / ARCSEC,
        velocity_error_mps=rows[:, R_VEL:R_VEL + 3].copy(),
        position_error_arcsec=rows[:, R_POS:R_POS + 2] / ARCSEC,
        altitude_error_m=rows[:, R_POS + 2].copy(),
        horizontal_error_m=rows[:, R_HOR].copy(),
        stars=rows[:, R_STARS:R_STARS + 3].astype(np.int64),
        nees_position=rows[:, R_NEES_P].copy(),
        nees_attitude=rows[:, R_NEES_A].copy(),
        nis=rows[:, R_NIS].copy(),
        measurements=rows[:, R_NMEAS].astype(np.int64),
        loss=rows[:, R_LOSS].copy(),
        sigma_position_m=rows[:, R_SIG_P:R_SIG_P + 2].copy(),
        sigma_attitude_arcsec=rows[:, R_SIG_A:R_SIG_A + 3] / ARCSEC,
        covariance_ok=rows[:, R_OK] > 0.5,
        in_sun=rows[:, R_IN_SUN:R_IN_SUN + 3] > 0.5,
        in_moon=rows[:, R_IN_MOON:R_IN_MOON + 3] > 0.5,
        low_elevation=rows[:, R_LOW:R_LOW + 3] > 0.5,
        limiting_magnitude=rows[:, R_MAG:R_MAG + 3].copy(),
        sensor_on=rows[:, R_ON:R_ON + 3] > 0.5,
    )


def filter_imu_model(cfg: IMUConfig) -> InertialErrorModel:
    """The filter's model of an IMU of spec ``cfg`` (what a navigation engineer tunes from the
    data sheet; the flight's own errors are drawn from the same spec, never told to the filter).

    Modelled as the truth's class: the white noises (q = N^2), the turn-on biases (P0 = sigma^2),
    the bias random walks (q = K^2, F = 0) and the Gauss-Markov instabilities (their own states,
    F = -1/tau, q = 2 sigma^2 / tau, P0 = sigma^2).

    Not modelled (no scale-factor, misalignment or g-sensitivity states), covered by this rule:

    1. The part that is constant in b while the aircraft cruises, level or in a coordinated turn
       (specific force ~1 g along body z), is a bias and is added to the bias states' P0: the
       g-sensitivity at 1 g to each gyro axis, (sigma_G g)^2, and the z accelerometer's scale
       factor at 1 g, (sigma_k g)^2. (The accelerometers' misalignment matrix is lower triangular,
       see :mod:`hale_env.sim.imu`, so 1 g along z couples into no other axis.)
    2. The part that follows the manoeuvre is white process noise per update, isotropic: for an
       update interval with angle increment dtheta and velocity increment dv (both in b) and
       dv_off = dv - g T z_b, the attitude gets (sigma_kg^2 + sigma_mg^2)|dtheta|^2 +
       sigma_G^2 |dv_off|^2 and the velocity (sigma_ka^2 + sigma_ma^2)|dv_off|^2 per axis, bounds
       of the variance of dK dtheta, G dv_off and dK_a dv_off for independent matrix elements.
       It is zero in straight and level flight (dtheta ~ Earth rate x T) and bites in turns: a
       90 deg turn with 300 ppm misreads the heading by 97".
    """
    g, a = cfg.gyro, cfg.accel
    sig_gs = g.g_sensitivity_deg_per_h_per_g * DEG_PER_H_PER_G
    p0_g = (g.turn_on_bias_deg_per_h * DEG_PER_HOUR) ** 2 + (sig_gs * G0) ** 2
    p0_a = (a.turn_on_bias_ug * MICRO_G) ** 2
    return InertialErrorModel(
        q_gyro=(g.angle_random_walk_deg_per_sqrt_h * DEG_PER_SQRT_H) ** 2,
        q_accel=(a.velocity_random_walk_ug_per_sqrt_hz * UG_PER_SQRT_HZ) ** 2,
        p0_gyro_bias=(p0_g, p0_g, p0_g),
        p0_accel_bias=(p0_a, p0_a, p0_a + (a.scale_factor_ppm * PPM * G0) ** 2),
        q_gyro_rw=(g.rate_random_walk_deg_per_h_per_sqrt_h * DEG_PER_H_PER_SQRT_H) ** 2,
        q_accel_rw=(a.bias_random_walk_ug_per_sqrt_h * UG_PER_SQRT_H) ** 2,
        sigma_gyro_gm=g.bias_instability_deg_per_h * DEG_PER_HOUR, tau_gyro_gm=g.bias_correlation_time_s,
        sigma_accel_gm=a.bias_instability_ug * MICRO_G, tau_accel_gm=a.bias_correlation_time_s,
        unmodelled_gyro=(g.scale_factor_ppm * PPM) ** 2 + (g.misalignment_arcsec * ARCSEC) ** 2,
        unmodelled_gsens=sig_gs ** 2,
        unmodelled_accel=(a.scale_factor_ppm * PPM) ** 2 + (a.misalignment_arcsec * ARCSEC) ** 2,
    )


class Flight:
    """One seeded flight of the paper's navigator (layer 5).

    Parameters
    ----------
    config : FlightConfig, optional
        The paper's 4 h setting by default.
    seed : int
        Seeds the four random streams (IMU, star noise, altimeter, initial errors).
    sensors : StarSensors, optional
        A prebuilt sensor suite (catalogue and index) to share between flights.

    ``advance(seconds, active_sensors=(True, True, True), mag_limit=None)`` flies the next
    ``seconds`` (a whole number of update intervals) and returns a :class:`FlightRecord`.
    """

    def __init__(self, config: FlightConfig | None = None, seed: int = 0, sensors: StarSensors | None = None,
                 ephemeris: Ephemeris | None = None):
        self.config = cfg = config or FlightConfig()
        if cfg.sky_model == "background" and ephemeris is None:
            raise ValueError("sky_model = 'background' needs an ephemeris (hale_env.sky.ephemeris.compute_ephemeris)")
        self.ephemeris = ephemeris
        # the Earth's rotation angle at t0: the ephemeris's (the real sky of a date) or the plan's
        self.A0 = float(ephemeris.A0) if ephemeris is not None else cfg.plan.A0_deg * DEG
        if ephemeris is not None:
            self._eph = (np.ascontiguousarray(ephemeris.t_s, dtype=float), np.ascontiguousarray(ephemeris.sun_i),
                         np.ascontiguousarray(ephemeris.moon_r_i), np.ascontiguousarray(ephemeris.moon_illuminated_fraction))
        else:
            self._eph = (np.zeros(2), np.zeros((2, 3)), np.zeros((2, 3)), np.zeros(2))
        self._bg = np.ascontiguousarray(background_params(cfg.sky_background))
        self._excl = np.ascontiguousarray(cfg.exclusion.params())
        self.seed = int(seed)
        ss = np.random.SeedSequence(self.seed)
        s_imu, s_star, s_alt, s_init = ss.spawn(4)
        self._rng_imu = np.random.Generator(np.random.PCG64(s_imu))
        self._rng_star = np.random.Generator(np.random.PCG64(s_star))
        self._rng_alt = np.random.Generator(np.random.PCG64(s_alt))
        rng_init = np.random.Generator(np.random.PCG64(s_init))

        self.sensors = sensors or StarSensors(cfg.sensors, epoch_jyear=cfg.catalog_epoch_jyear)
        if sensors is not None and sensors.config != cfg.sensors:
            raise ValueError("the StarSensors passed in were built from another StarSensorConfig")
        self.dt = cfg.imu.dt
        steps = cfg.navigator.update_interval_s / self.dt
        if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
            raise ValueError(f"navigator.update_interval_s = {cfg.navigator.update_interval_s} s must be a whole "
                             f"number of IMU periods ({self.dt} s)")
        self.update_every = int(round(steps))
        self.mode = cfg.navigator.mode
        plan = cfg.plan
        self._seg = tuple(np.ascontiguousarray(a) for a in segment_table(plan))

        # the truth at t0
        self.truth = np.empty(TRUTH_SIZE)
        truth_init(self.truth, plan.lat_deg * DEG, plan.lon_deg * DEG, plan.h_m, plan.heading_deg * DEG, plan.speed_mps)
        self.hist_true = np.empty(HIST_SIZE)
        init_history(self.hist_true, self.truth[S_VEL:S_VEL + 3], self.truth[S_POS:S_POS + 3])

        # the IMU of this flight (its errors, drawn), and the filter's model of it (from the spec)
        self.imu_params, self.imu_state = draw_imu(cfg.imu, self._rng_imu)
        self.imu_model = filter_imu_model(cfg.imu)
        self._fm = self.imu_model.vector(self.dt)

        # the INS at t0, with the initial errors of Sec. 5.3.1
        ie = cfg.navigator.initial_error
        sig = np.array([ie.velocity_mps] * 3 + [ie.attitude_arcsec * ARCSEC] * 3
                       + [ie.position_arcsec * ARCSEC] * 2 + [ie.altitude_m])
        err = sig * (rng_init.standard_normal(9) if ie.random else np.ones(9))
        C_b_n_true = C_n_b_from_euler(*self.truth[S_EULER:S_EULER + 3]).T
        E = np.empty((3, 3))
        rotvec_to_dcm_kernel(-err[3:6], E)  # (I - [Phi x]) to first order
        self.C_ins = np.ascontiguousarray(E @ C_b_n_true)
        self.vel_ins = self.truth[S_VEL:S_VEL + 3] + err[0:3]
        self.pos_ins = self.truth[S_POS:S_POS + 3] + err[6:9]
        self.hist_ins = np.empty(HIST_SIZE)
        init_history(self.hist_ins, self.vel_ins, self.pos_ins)
        # the INS's bias compensation: drift, bias (constant parts), drift, bias (Gauss-Markov parts)
        self.bias_hat = np.zeros(12)
        self._imu_sums = np.zeros(6)  # the update interval's measured dtheta and dv, for the unmodelled noise

        # the filter
        n_x = self.imu_model.n_states
        self.x = np.zeros(n_x)
        self.P = np.diag(np.concatenate([sig**2, self.imu_model.p0_biases()]))
        self.Phi_acc = np.eye(n_x)
        self._sub = np.zeros(1, dtype=np.int64)

        r = cfg.sensors.refraction
        n = cfg.navigator.refraction
        self._refr = (r.alpha_A, MODEL_CODE[r.model], n.alpha_A, MODEL_CODE[n.model])
        self._star_r2 = star_sigma(cfg.navigator, cfg.sensors.noise_arcsec) ** 2
        alt_sigma = cfg.navigator.altimeter_noise_m or max(cfg.altimeter.noise_m, 0.01)
        self._alt_r2 = alt_sigma**2
        self._records: list[FlightRecord] = []

    @property
    def time(self) -> float:
        """Seconds flown since t0."""
        return float(self.truth[S_T])

    def advance(self, seconds: float, active_sensors: Sequence[bool] = (True, True, True),
                mag_limit: float | Sequence[float] | None = None, guidance: Guidance | None = None) -> FlightRecord:
        """Fly ``seconds`` more with the given sensors on; return the interval's record.

        ``mag_limit`` (one value or one per sensor) overrides the configured limiting magnitudes
        for this interval (the paper's 24 h schedule); with ``sky_model = "background"`` it caps
        the background model's. ``guidance`` hands the truth to the autopilot for the interval
        (the environments' manoeuvres); without it the flight plan's segments are flown.
        """
        n_steps = seconds / self.dt
        if not (np.isfinite(n_steps) and n_steps > 0 and abs(n_steps - round(n_steps)) < 1e-6):
            raise ValueError(f"seconds = {seconds!r} must be a positive whole number of IMU periods ({self.dt} s)")
        n_steps = int(round(n_steps))
        active = np.asarray(active_sensors, dtype=np.bool_)
        if active.shape != (N_SENSORS,):
            raise ValueError(f"active_sensors must give {N_SENSORS} booleans (sensors I, II, III), got {active_sensors!r}")
        mags = self.sensors.mag_limit if mag_limit is None else np.broadcast_to(
            np.asarray(mag_limit, dtype=float), (N_SENSORS,)).copy()
        if np.any(~np.isfinite(mags)) or np.any(mags > self.sensors.catalog.mag_limit):
            raise ValueError(f"mag_limit {mag_limit!r} must be finite and no fainter than the catalogue's cut "
                             f"{self.sensors.catalog.mag_limit}")
        n_rows = (self._sub[0] + n_steps) // self.update_every
        rows = np.zeros((n_rows, R_SIZE))
        s = self.sensors
        cfg = self.config
        guide = guidance.vector() if guidance is not None else np.zeros(G_SIZE)
        written = advance_kernel(
            n_steps, self.dt, self.update_every, MODE_CODE[self.mode], self.A0,
            *self._seg, cfg.plan.speed_mps, 1 if guidance is not None else 0, guide,
            self.ephemeris is not None, *self._eph, cfg.sky_model == "background", self._bg, self._excl,
            self.truth, self.hist_true, self.C_ins, self.vel_ins, self.pos_ins, self.hist_ins,
            self.bias_hat, self._imu_sums, self.x, self.P, self.Phi_acc, self._sub,
            self.imu_params, self.imu_state, self._rng_imu, self._fm, s.index, s.C_b_s, s.tan_half_fov, np.ascontiguousarray(mags), active,
            s.sigma, self._rng_star, *self._refr, self._star_r2,
            cfg.altimeter.noise_m, cfg.altimeter.bias_m, self._alt_r2, self._rng_alt,
            cfg.navigator.vertical_accel_psd, rows)
        assert written == n_rows
        record = _to_record(rows)
        self._records.append(record)
        return record

    def history(self) -> FlightRecord:
        """Every row so far."""
        return FlightRecord.concatenate(self._records) if self._records else _to_record(np.zeros((0, R_SIZE)))


__all__ = ["FlightConfig", "FlightRecord", "Flight", "Guidance", "advance_kernel", "autopilot", "filter_imu_model"]
