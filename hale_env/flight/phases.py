"""The phases of the 10 Hz loop of one flight, each a small numba function of the flight's row
``f`` (:data:`~hale_env.flight.state.FLIGHT_DTYPE`), its scratch ``w``
(:data:`~hale_env.flight.state.WORK_DTYPE`) and the batch's constants ``c`` (one record of
:data:`~hale_env.flight.state.CONSTS_DTYPE`; the segment table and the catalogue index are
passed to the one phase that reads each):

* every IMU step (0.1 s): :func:`truth_and_imu` (the truth advances under its command and gives
  the exact increments, the IMU corrupts them), :func:`ins_and_transition` (the INS compensates
  and mechanises, F accumulates into the transition matrix);
* every update (0.5 s): :func:`propagate_covariance`, :func:`star_epoch` (the frames, the sky the
  sensors face, the stars they see and the star measurement), :func:`altimeter_and_feedback`
  (the altimeter's update, the feedback into the INS and the reset of x), :func:`write_record`.

:func:`hale_env.flight.loop.advance_flight` strings them together. The arithmetic is the
paper's navigator of :mod:`hale_env.nav` on the truth of :mod:`hale_env.sim`; these functions
only say in which order, on which row.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..atmosphere import refraction_coefficients_kernel
from ..earth import OMEGA_IE, normal_gravity, radii
from ..nav.cns import correct_refraction_kernel
from ..nav.kalman import (FM_DECAY_A, FM_DECAY_G, FM_INV_TAU_A, FM_INV_TAU_G, FM_Q_ACCEL, FM_Q_GYRO, F_matrix,
                          IDX_ACCEL, IDX_ACCEL_GM, IDX_ATT, IDX_GYRO, IDX_GYRO_GM, IDX_POS, IDX_VEL, N_STATES,
                          add_F_dt, bias_process_noise, cholesky_lower, process_noise, propagate,
                          transition_from_sum, unmodelled_process_noise)
from ..nav.navigator import altimeter_update, star_information, star_update
from ..nav.paper_measurement import paper_star_update
from ..rotation import C_e_n_kernel, C_i_e_kernel, euler_from_C_n_b_kernel, rotvec_to_dcm_kernel
from ..sim.autopilot import G_PITCH_RATE, G_ROLL_RATE, autopilot
from ..sim.imu import imu_measure
from ..sim.sensor_sky import SK_EXCLUDED, SK_IN_MOON, SK_IN_SUN, SK_LOW, SK_MAG, sensor_sky_kernel
from ..sim.star_sensor import field_cones, observe_cached, perturb_direction_kernel, refresh_candidates
from ..sim.star_sensor import apparent_offset
from ..sim.tracker import (PHASE_TRACKING, TP_ACCEL, TP_RATE, boresight_b, gimbal_angles, in_field_of_regard,
                           measurements_completed, path_point, tracker_phase)
from .state import TRK_IDLE, TRK_LOST
from ..sim.trajectory import S_POS, S_T, S_VEL, segment_index, truth_C_b_n, truth_imu_step
from ..sky.ephemeris import aircraft_position_i, moon_direction_from, sun_moon_at
from ..strapdown import matmul3, shift_history, sins_step
from ..units import ARCSEC


@njit(cache=True)
def square(flat, n):
    """The n x n matrix stored in the first n^2 entries of a flat row field (a C-contiguous view)."""
    return flat[:n * n].reshape((n, n))


@njit(cache=True)
def matrices(f, w):
    """The filter's n_x x n_x matrices of flight row ``f`` and scratch ``w`` as views, made once
    per advance (a reshape at 10 Hz costs more than the arithmetic around it): P, F, F_sum, Phi,
    Qd, work, L."""
    n = f.n_x
    return (square(f.P, n), square(w.F, n), square(f.F_sum, n), square(w.Phi, n), square(w.Qd, n), square(w.work, n),
            square(w.L, n))


@njit(cache=True, inline="always")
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
def _is_symmetric_with_positive_diagonal(P):
    n = P.shape[0]
    for i in range(n):
        if not P[i, i] > 0.0:
            return False
        for j in range(i + 1, n):
            if P[i, j] != P[j, i]:
                return False
    return True


@njit(cache=True, inline="always")
def _quadratic_inverse(P, start, m, e):
    """e^T (P[start:start+m, start:start+m])^-1 e for m = 2 or 3, by the block's adjugate (no
    allocation); NaN when the block is singular (a state the filter is told is known exactly,
    e.g. an ideal IMU): |det| <= 1e-12 max(diag)^m."""
    k = start
    a, b, d = P[k, k], P[k, k + 1], P[k + 1, k + 1]
    if m == 2:
        scale = max(a, d)
        det = a * d - b * b
        if not scale > 0.0 or abs(det) <= 1e-12 * scale * scale:
            return np.nan
        return (d * e[0] * e[0] - 2.0 * b * e[0] * e[1] + a * e[1] * e[1]) / det
    c, f, g = P[k, k + 2], P[k + 1, k + 2], P[k + 2, k + 2]
    scale = max(a, max(d, g))
    # the adjugate of [[a, b, c], [b, d, f], [c, f, g]]
    A00, A01, A02 = d * g - f * f, c * f - b * g, b * f - c * d
    A11, A12, A22 = a * g - c * c, b * c - a * f, a * d - b * b
    det = a * A00 + b * A01 + c * A02
    if not scale > 0.0 or abs(det) <= 1e-12 * scale * scale * scale:
        return np.nan
    x, y, z = e[0], e[1], e[2]
    return (A00 * x * x + A11 * y * y + A22 * z * z + 2.0 * (A01 * x * y + A02 * x * z + A12 * y * z)) / det


# --- every IMU step -------------------------------------------------------------------------------


@njit(cache=True)
def truth_and_imu(f, w, c, seg, rng_imu):
    """The truth advances one IMU period under its command (the plan's segment of ``seg``, the
    segment table of :class:`~hale_env.flight.state.FlightConsts`, or the autopilot's guidance)
    and yields the exact increments; the IMU corrupts them (into w.dth, w.dv) and the interval's
    sums grow."""
    truth = f.truth
    dt = c.dt
    if f.cmd_guide_mode == 0:
        i = segment_index(seg[0], truth[S_T] + 0.5 * dt)
        truth_imu_step(truth, f.hist_true, seg[1, i], seg[2, i], seg[3, i], seg[4, i],
                       c.speed, dt, w.dth, w.dv, w.tw)
    else:
        guide = f.cmd_guide
        bank_t, pitch_t = autopilot(truth, guide, c.speed, dt)
        truth_imu_step(truth, f.hist_true, bank_t, pitch_t, guide[G_ROLL_RATE], guide[G_PITCH_RATE],
                       c.speed, dt, w.dth, w.dv, w.tw)
    imu_measure(f.imu_p, f.imu_s, rng_imu, w.dth, w.dv, dt, w.imu_work)
    sums = f.imu_sums
    for a in range(3):
        sums[a] += w.dth[a]
        sums[3 + a] += w.dv[a]


@njit(cache=True)
def ins_and_transition(f, w, c, F, F_sum):
    """The INS compensates its bias estimates (the Gauss-Markov parts decaying), mechanises one
    step, and F dt adds to the interval's sum (``F``, ``F_sum``: the n_x x n_x views of w.F and
    f.F_sum, :func:`matrices`, made once per advance rather than at 10 Hz). True when the step
    ends an update interval."""
    dth, dv = w.dth, w.dv
    bias_hat, fm = f.bias_hat, f.fm
    for a in range(3):
        dth[a] -= (bias_hat[a] + bias_hat[6 + a]) * c.dt
        dv[a] -= (bias_hat[3 + a] + bias_hat[9 + a]) * c.dt
        bias_hat[6 + a] *= fm[FM_DECAY_G]
        bias_hat[9 + a] *= fm[FM_DECAY_A]
    sins_step(f.C_ins, f.vel_ins, f.pos_ins, f.hist_ins, dth, dv, c.dt, w.f_n, w.sw)
    # F_matrix refills its pattern; the rest of the scratch F stays zero (only F_matrix writes it)
    F_matrix(f.pos_ins, f.vel_ins, w.f_n, f.C_ins, F, False, True, fm[FM_INV_TAU_G], fm[FM_INV_TAU_A], False)
    add_F_dt(F_sum, F, c.dt)
    f.sub_step += 1
    if f.sub_step < c.update_every:
        return False
    f.sub_step = 0
    return True


# --- every update -------------------------------------------------------------------------------------


@njit(cache=True)
def propagate_covariance(f, w, c, P, F_sum, Phi, Qd, work):
    """P <- Phi P Phi^T + Qd over the update interval, Phi = I + S + S^2/2 from the interval's sum
    S of F dt (:func:`hale_env.nav.kalman.transition_from_sum`); Qd the white noises, the biases'
    process noise, the unmodelled IMU errors of the interval (its increments), the vertical
    disturbance; then S starts again from zero. P, F_sum, Phi, Qd, work: the n_x x n_x views of
    f.P, f.F_sum, w.Phi, w.Qd, w.work (:func:`matrices`)."""
    n = f.n_x
    fm, sums, pos_ins = f.fm, f.imu_sums, f.pos_ins
    T_upd = c.update_every * c.dt
    process_noise(f.C_ins, fm[FM_Q_GYRO], fm[FM_Q_ACCEL], T_upd, Qd)
    Qd[IDX_VEL + 2, IDX_VEL + 2] += c.q_vertical * T_upd
    bias_process_noise(Qd, fm, T_upd)
    g_T = normal_gravity(pos_ins[0], pos_ins[2]) * T_upd
    dv_off = w.dv_off
    dv_off[0], dv_off[1], dv_off[2] = sums[3], sums[4], sums[5] - g_T
    unmodelled_process_noise(Qd, fm, sums[0:3], dv_off)
    for r in range(6):
        sums[r] = 0.0
    transition_from_sum(F_sum, Phi)
    propagate(P, Phi, Qd, work)
    for r in range(9):  # the rows add_F_dt fills
        for k in range(n):
            F_sum[r, k] = 0.0
    for r in range(N_STATES, n):
        F_sum[r, r] = 0.0


@njit(cache=True)
def star_epoch(f, w, c, index, rng_star, P):
    """The star sensors at the update epoch: the true and the INS frames, the sky each sensor
    faces (exclusion zones, limiting magnitude) from the true state, the stars the running,
    unexcluded sensors see (refracted, in the field, with noise), and the navigator's star
    measurement (refraction corrected about the INS zenith, or not) applied to the filter: the
    attitude residual, or with ``measurement = "paper"`` the CNS solution minus the INS
    (:func:`hale_env.nav.paper_measurement.paper_star_update`); ``index`` the catalogue's
    (:class:`~hale_env.sky.catalog.StarIndex`). Leaves in w: t, the frames, the sky, n_star,
    counts, n_meas, nis."""
    truth, pos_ins = f.truth, f.pos_ins
    C_ie, C_en, T3 = w.C_ie, w.C_en, w.T3
    C_bn_true, C_nb_true, C_nb_ins = w.C_bn_true, w.C_nb_true, w.C_nb_ins
    C_ib_true, C_ib_ins, zeta_i, zeta_b = w.C_ib_true, w.C_ib_ins, w.zeta_i, w.zeta_b
    t = truth[S_T]
    w.t = t
    A = f.A0 + OMEGA_IE * t
    C_i_e_kernel(A, C_ie)
    truth_C_b_n(truth, C_bn_true)
    _transpose(C_bn_true, C_nb_true)
    C_e_n_kernel(truth[S_POS], truth[S_POS + 1], C_en)
    matmul3(C_nb_true, C_en, T3)
    matmul3(T3, C_ie, C_ib_true)
    # true zenith in i: C_e^i (Up in e), Up in e = row 3 of C_e^n
    for r in range(3):
        zeta_i[r] = C_ie[0, r] * C_en[2, 0] + C_ie[1, r] * C_en[2, 1] + C_ie[2, r] * C_en[2, 2]
    _transpose(f.C_ins, C_nb_ins)
    C_e_n_kernel(pos_ins[0], pos_ins[1], C_en)
    matmul3(C_nb_ins, C_en, T3)
    matmul3(T3, C_ie, C_ib_ins)
    for r in range(3):
        zeta_b[r] = C_nb_ins[r, 2]  # Up in b by the INS

    counts = w.counts
    counts[0] = 0
    counts[1] = 0
    counts[2] = 0
    n_star = 0
    n_meas = 0
    nis = 0.0
    C_i_s = w.C_i_s
    for j in range(c.C_b_s.shape[0]):
        matmul3(c.C_b_s[j], C_ib_true, C_i_s[j])
    # the sky the sensors face, from the true state: exclusion zones and limiting magnitudes
    sun_i, moon_r, moon_dir = w.sun_i, w.moon_r, w.moon_dir
    if c.sky_on:
        m = f.eph_n
        eph_t = f.eph_t[:m]
        sun_moon_at(eph_t, f.eph_sun[:m], f.eph_moon[:m], t, sun_i, moon_r)
        frac = np.interp(t, eph_t, f.eph_frac[:m])
        aircraft_position_i(truth[S_POS], truth[S_POS + 1], truth[S_POS + 2], A, w.r_air)
        moon_direction_from(moon_r, w.r_air, moon_dir)
    else:
        frac = 0.0
    sky = w.sky
    sensor_sky_kernel(C_i_s, zeta_i, sun_i, moon_dir, frac, truth[S_POS + 2], c.use_background, f.cmd_mag,
                      c.bg_params, c.excl_params, sky)
    active, effective, mags = f.cmd_active, w.effective, w.mags
    any_active = False
    for j in range(active.shape[0]):
        effective[j] = 1 if (active[j] != 0 and sky[j, SK_EXCLUDED] < 0.5) else 0
        mags[j] = sky[j, SK_MAG]
        any_active = any_active or effective[j] != 0
    if c.mode != 2 and any_active:
        u_a, u_r, v_meas, v_corr, v_true = w.u_a, w.u_r, w.v_meas, w.v_corr, w.v_true
        star_idx, sensor_id = w.star_idx, w.sensor_id
        A_t, B_t = refraction_coefficients_kernel(truth[S_POS + 2], c.true_alpha_A, c.true_model)
        # the catalogue is queried only when a cached cone must be refilled
        if not field_cones(C_i_s, c.tan_half_fov, mags, effective, zeta_i, A_t, B_t, w.cache_n, w.cache_b,
                           w.cache_r, w.cache_mag, w.cones):
            refresh_candidates(index, C_i_s, mags, effective, w.cones, w.cache_idx, w.cache_n, w.cache_b,
                               w.cache_r, w.cache_mag)
        n_star = observe_cached(index, C_i_s, c.tan_half_fov, mags, effective, zeta_i, A_t, B_t, w.cones,
                                w.cache_idx, w.cache_n, w.obs_i, w.obs_f, star_idx, sensor_id, u_a)
        u_cat = index.u
        if n_star > star_idx.shape[0]:  # cannot happen: the buffer is sized from a bound on the fields
            raise ValueError("more stars seen than the star buffer sized from the sensors' configuration holds")
        for l in range(n_star):
            for r in range(3):
                u_r[l, r] = u_cat[star_idx[l], r]
            for r in range(3):
                v_true[r] = C_ib_true[r, 0] * u_a[l, 0] + C_ib_true[r, 1] * u_a[l, 1] + C_ib_true[r, 2] * u_a[l, 2]
            n1 = rng_star.standard_normal()
            n2 = rng_star.standard_normal()
            perturb_direction_kernel(v_true, n1, n2, c.sigma_star, v_meas[l])
            counts[sensor_id[l]] += 1
        if n_star > 0 and c.measurement != 0:  # the paper's: the CNS solution minus the INS (eqs. 35-37, 44-46)
            A_n, B_n = refraction_coefficients_kernel(min(max(pos_ins[2], 0.0), 25000.0), c.nav_alpha_A, c.nav_model)
            n = f.n_x
            n_fields = 0  # the fields that hold a star
            for j in range(counts.shape[0]):
                if counts[j] > 0:
                    n_fields += 1
            n_meas, nis = paper_star_update(f.x[:n], P, u_r[:n_star], v_meas[:n_star], c.mode == 0, C_nb_ins,
                                            pos_ins[0], pos_ins[1], C_ie, A_n, B_n, f.cns_scatter, n_fields,
                                            c.paper_min_fields, v_corr[:n_star], w.hvec[:n], w.kwork[:2 * n])
        elif n_star > 0:
            if c.mode == 0:  # corrected: refraction removed about the INS zenith (Fig. 9)
                A_n, B_n = refraction_coefficients_kernel(min(max(pos_ins[2], 0.0), 25000.0),
                                                          c.nav_alpha_A, c.nav_model)
                correct_refraction_kernel(v_meas[:n_star], zeta_b, A_n, B_n, v_corr[:n_star])
            else:
                v_corr[:n_star] = v_meas[:n_star]
            star_information(u_r, v_corr, n_star, C_ib_ins, w.M, w.Y)
            n = f.n_x
            n_meas, nis = star_update(f.x[:n], P, w.M, w.Y, C_nb_ins, pos_ins[0], c.star_r2,
                                      w.hvec[:n], w.kwork[:2 * n], w.theta_map, w.star_scratch, w.star_order)
    w.n_star = n_star
    w.n_meas = n_meas
    w.nis = nis


@njit(cache=True)
def altimeter_and_feedback(f, w, c, rng_alt, P):
    """The altimeter's update (eq. 36, every mode), then the feedback: the filter's estimate
    corrects the INS velocity, position, attitude and bias compensation, and x is reset (P: the
    view of f.P, :func:`matrices`)."""
    truth = f.truth
    n = f.n_x
    x = f.x[:n]
    h_alt = truth[S_POS + 2] + c.bias_alt + c.sigma_alt * rng_alt.standard_normal()
    w.nis += altimeter_update(x, P, f.pos_ins[2], h_alt, c.alt_r2, w.hvec[:n], w.kwork[:2 * n])

    dvel, dpos, phi, bias_hat = w.dvel, w.dpos, w.phi, f.bias_hat
    vel_ins, pos_ins = f.vel_ins, f.pos_ins
    for r in range(3):
        dvel[r] = -x[IDX_VEL + r]
        dpos[r] = -x[IDX_POS + r]
        vel_ins[r] += dvel[r]
        pos_ins[r] += dpos[r]
        phi[r] = x[IDX_ATT + r]
        bias_hat[r] += x[IDX_GYRO + r]
        bias_hat[3 + r] += x[IDX_ACCEL + r]
        if n > N_STATES:
            bias_hat[6 + r] += x[IDX_GYRO_GM + r]
            bias_hat[9 + r] += x[IDX_ACCEL_GM + r]
    # C_b^n(INS) = (I - [Phi x]) C_b^n  ->  C_b^n = exp([Phi x]) C_b^n(INS)
    C_ins, E, T3 = f.C_ins, w.E, w.T3
    rotvec_to_dcm_kernel(phi, E)
    matmul3(E, C_ins, T3)
    C_ins[:, :] = T3
    shift_history(f.hist_ins, dvel, dpos)
    for r in range(n):
        x[r] = 0.0


@njit(cache=True)
def write_record(f, w, c, rec, full_check, P, L):
    """One row of the record after the update: truth errors, stars, NEES, NIS, loss, the
    filter's sigmas, its health, and the sky of each sensor. The health ``covariance_ok`` is P
    exactly symmetric and positive definite (its Cholesky factor exists) when ``full_check``,
    else P exactly symmetric with a positive diagonal (necessary, and O(n^2) instead of O(n^3)).
    P and L: the views of f.P and w.L (:func:`matrices`)."""
    truth, C_ins, pos_ins, vel_ins = f.truth, f.C_ins, f.pos_ins, f.vel_ins
    C_bn_true, C_nb_ins, E, T3 = w.C_bn_true, w.C_nb_ins, w.E, w.T3
    rec.t = w.t
    psi_i, th_i, ph_i = euler_from_C_n_b_kernel(C_ins.T)
    psi_t, th_t, ph_t = euler_from_C_n_b_kernel(C_bn_true.T)
    d_psi = psi_i - psi_t
    d_psi -= 2.0 * math.pi * math.floor(d_psi / (2.0 * math.pi) + 0.5)
    d_ph = ph_i - ph_t
    d_ph -= 2.0 * math.pi * math.floor(d_ph / (2.0 * math.pi) + 0.5)
    att = rec.attitude_error_arcsec
    att[0] = (th_i - th_t) / ARCSEC
    att[1] = d_ph / ARCSEC
    att[2] = d_psi / ARCSEC
    d_lat = pos_ins[0] - truth[S_POS]
    d_lon = pos_ins[1] - truth[S_POS + 1]
    for r in range(3):
        rec.velocity_error_mps[r] = vel_ins[r] - truth[S_VEL + r]
    rec.position_error_arcsec[0] = d_lat / ARCSEC
    rec.position_error_arcsec[1] = d_lon / ARCSEC
    rec.altitude_error_m = pos_ins[2] - truth[S_POS + 2]
    R_M, R_N = radii(truth[S_POS])
    dn = d_lat * (R_M + truth[S_POS + 2])
    de = d_lon * (R_N + truth[S_POS + 2]) * math.cos(truth[S_POS])
    rec.horizontal_error_m = math.sqrt(dn * dn + de * de)
    for r in range(3):
        rec.truth_position[r] = truth[S_POS + r]
    for j in range(3):
        rec.stars[j] = w.counts[j]
    # NEES: the true error in the filter's convention, against the filter's P
    e2, e3 = w.e2, w.e3
    e2[0], e2[1] = d_lat, d_lon
    rec.nees_position = _quadratic_inverse(P, IDX_POS, 2, e2)
    _transpose(C_ins, C_nb_ins)  # updated INS C_n_b
    matmul3(C_ins, w.C_nb_true, E)  # C_b^n(INS) C_n^b = I - [Phi x]
    e3[0] = 0.5 * (E[2, 1] - E[1, 2])
    e3[1] = 0.5 * (E[0, 2] - E[2, 0])
    e3[2] = 0.5 * (E[1, 0] - E[0, 1])
    for r in range(3):
        e3[r] = -e3[r]
    rec.nees_attitude = _quadratic_inverse(P, IDX_ATT, 3, e3)
    rec.nis = w.nis
    rec.measurements = w.n_meas
    # loss of eq. 26 with the updated INS attitude and zenith, a_l = 1 / n (A11)
    loss = 0.0
    n_star = w.n_star
    if n_star > 0:
        C_en, C_ib_ins, zeta_b, u_r, v_meas = w.C_en, w.C_ib_ins, w.zeta_b, w.u_r, w.v_meas
        C_e_n_kernel(pos_ins[0], pos_ins[1], C_en)
        matmul3(C_nb_ins, C_en, T3)
        matmul3(T3, w.C_ie, C_ib_ins)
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
    rec.loss = loss
    rec.sigma_position_m[0] = math.sqrt(max(P[IDX_POS, IDX_POS], 0.0)) * (R_M + truth[S_POS + 2])
    rec.sigma_position_m[1] = (math.sqrt(max(P[IDX_POS + 1, IDX_POS + 1], 0.0)) * (R_N + truth[S_POS + 2])
                               * math.cos(truth[S_POS]))
    for r in range(3):
        rec.sigma_attitude_arcsec[r] = math.sqrt(max(P[IDX_ATT + r, IDX_ATT + r], 0.0)) / ARCSEC
    if full_check:
        rec.covariance_ok = 1 if _is_positive_definite(P, L) else 0
    else:
        rec.covariance_ok = 1 if _is_symmetric_with_positive_diagonal(P) else 0
    sky = w.sky
    for j in range(3):
        rec.in_sun[j] = 1 if sky[j, SK_IN_SUN] > 0.5 else 0
        rec.in_moon[j] = 1 if sky[j, SK_IN_MOON] > 0.5 else 0
        rec.low_elevation[j] = 1 if sky[j, SK_LOW] > 0.5 else 0
        rec.limiting_magnitude[j] = sky[j, SK_MAG]
        rec.sensor_on[j] = f.cmd_active[j]


# --- the gimballed trackers (every update, after the star sensors) -------------------------------


@njit(cache=True)
def _refract_about(u, zeta, A, B, out):
    """The apparent direction (unit, into out) of the real direction u about the zenith zeta, by the
    refraction of coefficients A, B (eq. 9 solved as the star sensors' stars are: the offset of
    :func:`~hale_env.sim.star_sensor.apparent_offset`, turned toward the zenith with the same
    series). At or below the horizon u is left unrefracted (no tracker measures there: the
    horizon's exclusion zone)."""
    cz = u[0] * zeta[0] + u[1] * zeta[1] + u[2] * zeta[2]
    sz = math.sqrt(max(1.0 - cz * cz, 0.0))
    if cz > 0.0 and sz > 0.0:
        dl = apparent_offset(sz / cz, A, B)
        d2 = dl * dl
        cd = 1.0 - d2 / 2.0 + d2 * d2 / 24.0
        sd = dl * (1.0 - d2 / 6.0 + d2 * d2 / 120.0)
        alpha = (sz * cd - cz * sd) / sz  # sin z_a / sin z_r
        beta = (cz * cd + sz * sd) - cz * alpha
    else:
        alpha, beta = 1.0, 0.0
    for r in range(3):
        out[r] = alpha * u[r] + beta * zeta[r]


@njit(cache=True)
def tracker_epoch(f, w, c, rng_tracker, P, rec):
    """The gimballed trackers at the update epoch (after :func:`star_epoch`, whose frames and sky
    it reads from w). Per tracker with a target: slewing or settling, the gimbal is where its path
    puts it (:func:`~hale_env.sim.tracker.path_point`) and nothing is measured; tracking, the gimbal
    follows the target's true apparent direction (refracted as the star sensors' stars), which is
    measured when it is in the field of regard (gimbal limits, airframe mask), in no exclusion zone,
    detected, and at least one integration has completed since the last measurement: at most one
    measurement per update, the latest integration's (integrations shorter than the update are not
    stacked: the gimbal encoders' error, a part of sigma, is not independent from one to the next),
    the true direction turned across the line of sight by N(0, sigma^2) on two axes (rng_tracker).
    It enters the
    filter as the per-star attitude residual of :func:`~hale_env.nav.navigator.star_update` with
    that star's own variance (corrected for refraction about the INS zenith in the corrected mode,
    as star_epoch's stars): two scalar measurements, none about the line of sight. Adds the scalar
    updates to w.n_meas and their NIS to w.nis; writes one row of TRACKER_RECORD_DTYPE into rec."""
    n_trk = c.n_trackers
    t = w.t
    rec.t = t
    p = c.trk_params
    mask = c.trk_mask[:c.trk_n_mask]
    truth = f.truth
    C_ib_true, zeta_i, C_i_s, g = w.C_ib_true, w.zeta_i, w.trk_C_i_s, w.trk_v
    A_t, B_t = refraction_coefficients_kernel(truth[S_POS + 2], c.true_alpha_A, c.true_model)
    # pass 1: each tracker's phase and gimbal; a tracked target's apparent direction (row 3 of trk_C_i_s)
    for k in range(n_trk):
        s = f.trk_star[k]
        rec.trk_star[k] = s
        rec.trk_measured[k] = 0
        rec.trk_integrations[k] = 0
        rec.trk_sigma_arcsec[k] = 0.0
        for r in range(3):
            C_i_s[k, 2, r] = zeta_i[r]  # a harmless boresight for a tracker not tracking
        if s < 0:
            f.trk_phase[k] = TRK_IDLE  # stowed, shutter closed: no zone to record
            continue
        since = t - f.trk_t0[k]
        phase = tracker_phase(since, f.trk_slew_s[k], f.trk_settle_s[k])
        if phase != PHASE_TRACKING:
            path_point(f.trk_points[k], f.trk_n_points[k], since, p[TP_RATE], p[TP_ACCEL], g)
            f.trk_az[k], f.trk_el[k] = g[0], g[1]
            f.trk_phase[k] = phase
            # where the slew points it, in i (the zones' record): C_i^b^T times the boresight in b
            d_b = w.trk_u_r[0]  # scratch here: pass 2 fills it
            boresight_b(g[0], g[1], d_b)
            for r in range(3):
                C_i_s[k, 2, r] = C_ib_true[0, r] * d_b[0] + C_ib_true[1, r] * d_b[1] + C_ib_true[2, r] * d_b[2]
            continue
        _refract_about(c.nav_u[s], zeta_i, A_t, B_t, C_i_s[k, 2])
        f.trk_phase[k] = PHASE_TRACKING
    if n_trk > 0:
        sensor_sky_kernel(C_i_s[:n_trk], zeta_i, w.sun_i, w.moon_dir, 0.0, truth[S_POS + 2], False, w.trk_cap,
                          c.bg_params, c.excl_params, w.trk_sky[:n_trk])
        for k in range(n_trk):  # the boresight inside the sun's or the moon's zone (the cost channel);
            # a tracker with no target yet is stowed, its shutter closed
            busy = f.trk_star[k] >= 0
            rec.trk_in_sun[k] = 1 if busy and w.trk_sky[k, SK_IN_SUN] > 0.5 else 0
            rec.trk_in_moon[k] = 1 if busy and w.trk_sky[k, SK_IN_MOON] > 0.5 else 0
    # pass 2: the measurements of the tracked targets
    v, v_meas, v_corr, u_r = w.trk_v, w.trk_v_meas, w.trk_v_corr, w.trk_u_r
    pos_ins = f.pos_ins
    for k in range(n_trk):
        if f.trk_phase[k] != PHASE_TRACKING:
            rec.trk_phase[k] = f.trk_phase[k]
            rec.trk_az[k], rec.trk_el[k] = f.trk_az[k], f.trk_el[k]
            continue
        s = f.trk_star[k]
        a = C_i_s[k, 2]
        for r in range(3):
            v[r] = C_ib_true[r, 0] * a[0] + C_ib_true[r, 1] * a[1] + C_ib_true[r, 2] * a[2]
        az, el = gimbal_angles(v)
        f.trk_az[k], f.trk_el[k] = az, el
        rec.trk_az[k], rec.trk_el[k] = az, el
        done = measurements_completed(t - f.trk_t0[k], f.trk_slew_s[k], f.trk_settle_s[k], f.trk_integration_s[k])
        new = done - f.trk_used[k]
        f.trk_used[k] = done  # integrations while the target is out of view are lost, not saved up
        if not in_field_of_regard(az, el, p, mask) or w.trk_sky[k, SK_EXCLUDED] > 0.5:
            f.trk_phase[k] = TRK_LOST
            rec.trk_phase[k] = TRK_LOST
            continue
        rec.trk_phase[k] = PHASE_TRACKING
        if new <= 0 or f.trk_detected[k] == 0 or c.mode == 2:
            continue
        sigma = f.trk_sigma[k]
        n1 = rng_tracker.standard_normal()
        n2 = rng_tracker.standard_normal()
        perturb_direction_kernel(v, n1, n2, sigma, v_meas[0])
        for r in range(3):
            u_r[0, r] = c.nav_u[s, r]
        if c.mode == 0:  # corrected: refraction removed about the INS zenith, as star_epoch's stars
            A_n, B_n = refraction_coefficients_kernel(min(max(pos_ins[2], 0.0), 25000.0), c.nav_alpha_A, c.nav_model)
            correct_refraction_kernel(v_meas, w.zeta_b, A_n, B_n, v_corr)
        else:
            for r in range(3):
                v_corr[0, r] = v_meas[0, r]
        star_information(u_r, v_corr, 1, w.C_ib_ins, w.M, w.Y)
        n = f.n_x
        kept, nis = star_update(f.x[:n], P, w.M, w.Y, w.C_nb_ins, pos_ins[0], sigma * sigma, w.hvec[:n],
                                w.kwork[:2 * n], w.theta_map, w.star_scratch, w.star_order)
        w.n_meas += kept
        w.nis += nis
        rec.trk_measured[k] = 1
        rec.trk_integrations[k] = new
        rec.trk_sigma_arcsec[k] = sigma / ARCSEC


__all__ = ["truth_and_imu", "ins_and_transition", "propagate_covariance", "star_epoch", "altimeter_and_feedback",
           "write_record", "square", "matrices"]
__all__ += ["tracker_epoch"]
