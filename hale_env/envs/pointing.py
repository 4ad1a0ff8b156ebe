"""The pointing task's onboard side: what the aircraft knows of its gimballed trackers' next stars,
how a command reaches the gimbal, and what its own filter predicts of a sequence of stars.

Everything here reads the navigator's estimate (its attitude, position and clock), the ephemeris
window of the flight's row, the tracker's own model and the navigation stars, never the truth
(:mod:`hale_env.onboard` is the same rule for the strapdown sensors).

Candidates (:func:`view_flight`)
--------------------------------
At a decision, per tracker, the navigation stars (:data:`hale_env.sim.tracker.NAVIGATION_STARS`)
are tested at the estimated attitude, in this order: in the field of regard (the gimbal's limits
and the airframe mask), outside the sun's, the moon's and the horizon's zones, predicted
detected (signal-to-noise at the longest integration against the sky model in that direction:
:func:`~hale_env.sim.tracker.star_measurement_kernel`), not the tracker's present target, and
reachable by a clear slew from the gimbal's present angles (:func:`~hale_env.sim.tracker.plan_slew_kernel`,
round the zones or not at all). The K candidates are those of shortest slew plus settle time
(ties by the star's index in the list): the nearest first, so that the slot a star takes moves
little from one decision to the next. Per candidate the view holds its direction in b and in the
local East-North-Up frame, its magnitude, its predicted SNR, integration and noise, its slew plus
settle time and the time until it leaves view: the first multiple of :data:`LEAVE_STEP_S`, up to
:data:`LEAVE_HORIZON_S`, at which the Earth's rotation has carried it out of the field of regard or
below the horizon's zone, the local attitude and the position held (the aircraft holds its route;
its own motion turns the sky by some 2 deg an hour against the Earth's 15). The sun's and moon's
zones do not move against the stars within that time (1 deg a day; the moon's 0.5 deg an hour
is neglected), so a star out of them stays out; the sky's brightness in its direction is taken
as it is now.

A command (:func:`command_row`) plans the same slew on the same estimate and writes it into the
flight's row; the truth's gimbal follows that path (in b), and the star it lands on is measured by
the truth's loop (:func:`hale_env.flight.phases.tracker_epoch`) when it is really in view. The
integration time and noise are fixed by the command from the predicted sky (the aircraft sets its
exposure by what it predicts; the truth's sky in that direction differs by the attitude's error,
arcseconds, nothing at the sky model's scale).

Predicted covariance (:func:`predict_schedule`)
-----------------------------------------------
The Kalman filter's covariance does not depend on the values it measures, only on when and what
it measures, so a sequence of stars can be scored on the filter's own model without flying it:
per update (0.5 s) P <- Phi P Phi^T + Qd, and on an update with a measurement the per-star
attitude residual's scalar updates (:func:`~hale_env.nav.navigator.star_information`,
:func:`~hale_env.nav.navigator.star_update`) with the star's own variance, the same functions the
flight calls. Phi and Qd are those of the flight's last update, held over the horizon (a cruise
at constant speed: the INS's transition changes little in a minute), and the measurement's
geometry is the present estimate's. The altimeter's update, which holds the vertical channel,
is left out: the cost reads the attitude and the horizontal position only, whose sigmas it moves
little (``tests/test_star_track.py``: within 0.5 % of the flight's over an interval). The cost of an update, in the reward's terms, is
``position_weight * sqrt(sigma_N^2 + sigma_E^2) / 1 km + attitude_weight * sqrt(sigma_phi_x^2 +
sigma_phi_y^2 + sigma_phi_z^2) / 1 arcsec`` with the filter's sigmas in place of the errors it
cannot know.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..earth import radii
from ..nav.kalman import IDX_ATT, IDX_POS, propagate
from ..nav.navigator import star_information, star_update
from ..onboard import estimated_frames, sun_moon_estimated
from ..sim.sensor_sky import SK_EXCLUDED, SK_MAG, SK_SIZE, horizon_dip, sensor_sky_kernel
from ..sim.tracker import (MAX_PATH_POINTS, boresight_b, PHASE_SETTLING, PHASE_SLEWING, PHASE_TRACKING, SM_DETECTED,
                           SM_INTEGRATION, SM_SIGMA, SM_SIZE, SM_SNR, TP_SETTLE, gimbal_angles,
                           in_field_of_regard, plan_slew_kernel, sky_flux_from_model_mag, star_measurement_kernel)
from ..earth import OMEGA_IE
from ..flight.state import N_NAV_STARS, TRK_IDLE, TRK_LOST
from ..units import ARCSEC

LEAVE_STEP_S = 60.0
LEAVE_HORIZON_S = 1800.0

# a candidate's columns
(C_STAR, C_BX, C_BY, C_BZ, C_E, C_N, C_U, C_MAG, C_SNR, C_SLEW, C_INTEG, C_SIGMA, C_LEAVE, C_AZ, C_EL,
 C_SIZE) = range(16)
# a tracker's present state: phase, time left of slew and settle, gimbal az and el, the present
# target (star, or -1), its leave time, its predicted SNR, its noise (arcsec), its integration,
# detected, the line of sight in b (the target's, or the boresight's), the filter's attitude
# 1-sigma about it and across it (rad)
(T_PHASE, T_LEFT, T_AZ, T_EL, T_STAR, T_LEAVE, T_SNR, T_SIGMA, T_INTEG, T_DETECTED, T_BX, T_BY, T_BZ, T_SIG_LOS,
 T_SIG_ACROSS, T_SIZE) = range(16)


@njit(cache=True)
def _leave_time(u, C_i_b, zeta_i, p, mask, sin_min_el):
    """The first multiple of LEAVE_STEP_S (up to LEAVE_HORIZON_S) at which the star of unit
    direction u (in i) has left the field of regard or the horizon's zone, the local attitude and
    position held: C_i^b(t + d) = C_i^b(t) R3(w d) (the Earth angle grows by w d)."""
    t = LEAVE_STEP_S
    v = np.empty(3)
    while t <= LEAVE_HORIZON_S:
        a = OMEGA_IE * t
        c, s = math.cos(a), math.sin(a)
        r0, r1, r2 = c * u[0] + s * u[1], -s * u[0] + c * u[1], u[2]
        for i in range(3):
            v[i] = C_i_b[i, 0] * r0 + C_i_b[i, 1] * r1 + C_i_b[i, 2] * r2
        az, el = gimbal_angles(v)
        if not in_field_of_regard(az, el, p, mask) or r0 * zeta_i[0] + r1 * zeta_i[1] + r2 * zeta_i[2] < sin_min_el:
            return t
        t += LEAVE_STEP_S
    return LEAVE_HORIZON_S


@njit(cache=True)
def _zones(C_i_b, zeta_i, sun, moon, h, excl, sun_b, moon_b):
    """The sun's and the moon's directions in b where their zones hold (above the dip of the
    horizon), else zero vectors; returns (cos of the sun's zone, cos of the moon's) (2.0: none)."""
    dip = horizon_dip(h)
    cs, cm = 2.0, 2.0
    for r in range(3):
        sun_b[r] = 0.0
        moon_b[r] = 0.0
    if abs(sun[0]) + abs(sun[1]) + abs(sun[2]) > 0.0:
        if math.asin(min(1.0, max(-1.0, sun[0] * zeta_i[0] + sun[1] * zeta_i[1] + sun[2] * zeta_i[2]))) > -dip:
            for r in range(3):
                sun_b[r] = C_i_b[r, 0] * sun[0] + C_i_b[r, 1] * sun[1] + C_i_b[r, 2] * sun[2]
            cs = excl[0]
    if abs(moon[0]) + abs(moon[1]) + abs(moon[2]) > 0.0:
        if math.asin(min(1.0, max(-1.0, moon[0] * zeta_i[0] + moon[1] * zeta_i[1] + moon[2] * zeta_i[2]))) > -dip:
            for r in range(3):
                moon_b[r] = C_i_b[r, 0] * moon[0] + C_i_b[r, 1] * moon[1] + C_i_b[r, 2] * moon[2]
            cm = excl[1]
    return cs, cm


@njit(cache=True)
def _estimated_sky(f, oc, excl, M, V):
    """The aircraft's own geometry of flight row f now, once for all its trackers' stars: into M
    (4, 3, 3) C_n^b, C_i^b, C_i^n and a scratch; into V (5, 3) the zenith in i, the sun's and the
    moon's directions in i (zero vectors for none), and in b where their zones hold (:func:`_zones`).
    Returns (t, lat, h, the moon's illuminated fraction, cos of the sun's zone, of the moon's)."""
    t, lat, lon, h, A = estimated_frames(f, M[0], M[1], V[0], M[2], M[3])
    frac = sun_moon_estimated(f, oc.sky_on, t, lat, lon, h, A, V[1], V[2])
    cs, cm = _zones(M[1], V[0], V[1], V[2], h, excl, V[3], V[4])
    return t, lat, h, frac, cs, cm


@njit(cache=True)
def _star_view(u, mag, C_i_b, zeta_i, sun, moon, frac, h, c, C1, sky1, meas, v, caps):
    """One star at the estimated attitude: fills v (its direction in b), sky1, meas; returns
    (az, el, in regard, excluded, detected). caps: (1,) inf (the sky kernel's fixed magnitude,
    unused with the background)."""
    p = c.trk_params
    mask = c.trk_mask[:c.trk_n_mask]
    for i in range(3):
        v[i] = C_i_b[i, 0] * u[0] + C_i_b[i, 1] * u[1] + C_i_b[i, 2] * u[2]
    az, el = gimbal_angles(v)
    ok = in_field_of_regard(az, el, p, mask)
    if not ok:
        return az, el, False, True, False
    if u[0] * zeta_i[0] + u[1] * zeta_i[1] + u[2] * zeta_i[2] < c.excl_params[2]:  # below the horizon's zone
        return az, el, True, True, False
    for i in range(3):
        C1[0, 2, i] = u[i]
    sensor_sky_kernel(C1, zeta_i, sun, moon, frac, h, True, caps, c.bg_params, c.excl_params, sky1)
    excluded = sky1[0, SK_EXCLUDED] > 0.5
    star_measurement_kernel(mag, sky_flux_from_model_mag(sky1[0, SK_MAG], p), p, meas)
    return az, el, True, excluded, meas[SM_DETECTED] > 0.5


@njit(cache=True)
def view_flight(f, c, oc, n_trk, K, cand, n_cand, cur):
    """Every tracker k of the flight row f at its present time (the module docstring): its
    candidates into cand[k] (K, C_SIZE; rows past the count zero, C_STAR -1), their count into
    n_cand[k], its present state into cur[k] (T_SIZE), the filter's attitude sigmas about its line
    of sight (the target's, or the boresight's without one) and across it included."""
    M = np.empty((4, 3, 3))
    V = np.empty((5, 3))
    t, lat, h, frac, cs, cm = _estimated_sky(f, oc, c.excl_params, M, V)
    C_n_b, C_i_b = M[0], M[1]
    zeta_i, sun, moon, sun_b, moon_b = V[0], V[1], V[2], V[3], V[4]
    C_i_n = M[2]
    p = c.trk_params
    mask = c.trk_mask[:c.trk_n_mask]
    sin_min_el = c.excl_params[2]
    C1 = np.zeros((1, 3, 3))
    sky1 = np.empty((1, SK_SIZE))
    meas = np.empty(SM_SIZE)
    v = np.empty(3)
    caps = np.full(1, np.inf)
    points = np.empty((MAX_PATH_POINTS, 2))
    work = np.empty((10, MAX_PATH_POINTS, 2))
    totals = np.empty(N_NAV_STARS)
    keep = np.empty((N_NAV_STARS, 8))  # per star: v (3), az, el, SNR, integration, sigma
    settle = p[TP_SETTLE]
    for k in range(n_trk):
        # the tracker now
        s_now = f.trk_star[k]
        phase = f.trk_phase[k]
        left = 0.0
        if s_now >= 0:
            end = f.trk_t0[k] + f.trk_slew_s[k] + f.trk_settle_s[k]
            left = max(end - t, 0.0)
            if phase != TRK_LOST:
                since = t - f.trk_t0[k]
                if since < f.trk_slew_s[k]:
                    phase = PHASE_SLEWING
                elif since < f.trk_slew_s[k] + f.trk_settle_s[k]:
                    phase = PHASE_SETTLING
                else:
                    phase = PHASE_TRACKING
        else:
            phase = TRK_IDLE
        az0, el0 = f.trk_az[k], f.trk_el[k]
        ck = cur[k]
        for r in range(T_SIZE):
            ck[r] = 0.0
        ck[T_PHASE], ck[T_LEFT], ck[T_AZ], ck[T_EL], ck[T_STAR] = phase, left, az0, el0, s_now
        if s_now >= 0:
            _star_view(c.nav_u[s_now], c.nav_mag[s_now], C_i_b, zeta_i, sun, moon, frac, h, c, C1, sky1, meas, v,
                       caps)
            ck[T_LEAVE] = _leave_time(c.nav_u[s_now], C_i_b, zeta_i, p, mask, sin_min_el)
            ck[T_SNR], ck[T_SIGMA], ck[T_INTEG] = meas[SM_SNR], meas[SM_SIGMA] / ARCSEC, meas[SM_INTEGRATION]
            ck[T_DETECTED] = 1.0 if f.trk_detected[k] else 0.0
        else:
            boresight_b(az0, el0, v)
        ck[T_BX], ck[T_BY], ck[T_BZ] = v[0], v[1], v[2]
        ck[T_SIG_LOS], ck[T_SIG_ACROSS] = los_sigmas(f.P, f.n_x, C_n_b, v)
        # the candidates: every eligible star with its slew, then the K nearest in slew time
        for s in range(N_NAV_STARS):
            totals[s] = np.inf
            if s == s_now:
                continue
            az, el, ok, excluded, detected = _star_view(c.nav_u[s], c.nav_mag[s], C_i_b, zeta_i, sun, moon, frac, h,
                                                        c, C1, sky1, meas, v, caps)
            if not ok or excluded or not detected:
                continue
            n_pts, T_slew = plan_slew_kernel(p, az0, el0, az, el, sun_b, cs, moon_b, cm, points, work)
            if n_pts > 0:
                totals[s] = T_slew + settle
                keep[s, 0], keep[s, 1], keep[s, 2], keep[s, 3], keep[s, 4] = v[0], v[1], v[2], az, el
                keep[s, 5], keep[s, 6], keep[s, 7] = meas[SM_SNR], meas[SM_INTEGRATION], meas[SM_SIGMA]
        order = np.argsort(totals, kind="mergesort")
        ca = cand[k]
        for r in range(K):
            for q in range(C_SIZE):
                ca[r, q] = 0.0
            ca[r, C_STAR] = -1.0
        n = 0
        for j in range(K):
            s = order[j]
            if not totals[s] < np.inf:
                break
            row = ca[n]
            row[C_STAR] = s
            row[C_BX], row[C_BY], row[C_BZ] = keep[s, 0], keep[s, 1], keep[s, 2]
            u = c.nav_u[s]
            for r in range(3):  # the local ENU frame: C_i^n u
                row[C_E + r] = C_i_n[r, 0] * u[0] + C_i_n[r, 1] * u[1] + C_i_n[r, 2] * u[2]
            row[C_MAG] = c.nav_mag[s]
            row[C_SNR] = keep[s, 5]
            row[C_SLEW] = totals[s]
            row[C_INTEG] = keep[s, 6]
            row[C_SIGMA] = keep[s, 7] / ARCSEC
            row[C_LEAVE] = _leave_time(u, C_i_b, zeta_i, p, mask, sin_min_el)
            row[C_AZ], row[C_EL] = keep[s, 3], keep[s, 4]
            n += 1
        n_cand[k] = n


@njit(cache=True)
def view_serial(rows, k_rec, oc, n_trk, which, K, cands, n_cands, curs):
    for i in range(rows.shape[0]):
        if which[i]:
            view_flight(rows[i], k_rec[0], oc, n_trk, K, cands[i], n_cands[i], curs[i])


@njit(cache=True, parallel=True)
def view_batch(rows, k_rec, oc, n_trk, which, K, cands, n_cands, curs):
    for i in prange(rows.shape[0]):
        if which[i]:
            view_flight(rows[i], k_rec[0], oc, n_trk, K, cands[i], n_cands[i], curs[i])


@njit(cache=True)
def command_row(f, c, oc, k, s, integration_s, sigma_arcsec, detected):
    """Command tracker k of the flight row f to slew to navigation star s now, planned at the
    estimated attitude from the gimbal's present angles round the zones (as :func:`view_flight`
    plans it), with the exposure the view predicted. Returns the slew plus settle time, or -1.0
    when no clear slew reaches it (the row unchanged)."""
    M = np.empty((4, 3, 3))
    V = np.empty((5, 3))
    t, lat, h, frac, cs, cm = _estimated_sky(f, oc, c.excl_params, M, V)
    C_i_b, sun_b, moon_b = M[1], V[3], V[4]
    p = c.trk_params
    v = np.empty(3)
    u = c.nav_u[s]
    for i in range(3):
        v[i] = C_i_b[i, 0] * u[0] + C_i_b[i, 1] * u[1] + C_i_b[i, 2] * u[2]
    az, el = gimbal_angles(v)
    points = np.empty((MAX_PATH_POINTS, 2))
    work = np.empty((10, MAX_PATH_POINTS, 2))
    n_pts, T_slew = plan_slew_kernel(p, f.trk_az[k], f.trk_el[k], az, el, sun_b, cs, moon_b, cm, points, work)
    if n_pts == 0:
        return -1.0
    f.trk_star[k] = s
    f.trk_t0[k] = t
    for r in range(MAX_PATH_POINTS):
        f.trk_points[k, r, 0] = points[r, 0] if r < n_pts else 0.0
        f.trk_points[k, r, 1] = points[r, 1] if r < n_pts else 0.0
    f.trk_n_points[k] = n_pts
    f.trk_slew_s[k] = T_slew
    f.trk_settle_s[k] = p[TP_SETTLE]
    f.trk_integration_s[k] = integration_s
    f.trk_sigma[k] = sigma_arcsec * ARCSEC
    f.trk_detected[k] = detected
    f.trk_used[k] = 0
    f.trk_phase[k] = PHASE_SLEWING
    return T_slew + p[TP_SETTLE]


@njit(cache=True)
def los_sigmas(P, n, C_n_b, v_b):
    """(1-sigma about the line of sight v_b (unit, in b), 1-sigma across it, RMS of the two
    axes), rad, of the filter's attitude error (its psi states, in n) of the flat covariance P."""
    # the line of sight in n: C_b^n v_b = C_n_b^T v_b
    l0 = C_n_b[0, 0] * v_b[0] + C_n_b[1, 0] * v_b[1] + C_n_b[2, 0] * v_b[2]
    l1 = C_n_b[0, 1] * v_b[0] + C_n_b[1, 1] * v_b[1] + C_n_b[2, 1] * v_b[2]
    l2 = C_n_b[0, 2] * v_b[0] + C_n_b[1, 2] * v_b[1] + C_n_b[2, 2] * v_b[2]
    l = (l0, l1, l2)
    along = 0.0
    trace = 0.0
    for r in range(3):
        trace += P[(IDX_ATT + r) * n + IDX_ATT + r]
        for q in range(3):
            along += l[r] * P[(IDX_ATT + r) * n + IDX_ATT + q] * l[q]
    along = max(along, 0.0)
    across = max(trace - along, 0.0) * 0.5
    return math.sqrt(along), math.sqrt(across)


# --- the filter's prediction -------------------------------------------------------------------------


@njit(cache=True)
def update_cost(P, n, lat, h, w_pos, w_att):
    """The cost of one update in the reward's terms, from the filter's sigmas (module docstring); P (n, n)."""
    R_M, R_N = radii(lat)
    sn = math.sqrt(max(P[IDX_POS, IDX_POS], 0.0)) * (R_M + h)
    se = math.sqrt(max(P[IDX_POS + 1, IDX_POS + 1], 0.0)) * (R_N + h) * math.cos(lat)
    att = 0.0
    for r in range(3):
        att += max(P[IDX_ATT + r, IDX_ATT + r], 0.0)
    return w_pos * math.sqrt(sn * sn + se * se) / 1000.0 + w_att * math.sqrt(att) / ARCSEC


class PredictWork:
    """Scratch of :func:`predict_schedule` for a filter of n states (allocated once per policy)."""

    def __init__(self, n: int):
        from ..nav.navigator import STAR_SCRATCH

        self.x = np.zeros(n)
        self.Pm = np.zeros((n, n))
        self.work = np.zeros((n, n))
        self.h = np.zeros(n)
        self.kwork = np.zeros(2 * n)
        self.theta = np.zeros((3, 3))
        self.scratch = np.zeros(STAR_SCRATCH)
        self.order = np.zeros(3, dtype=np.int64)
        self.M = np.zeros((3, 3))
        self.Y = np.zeros(3)
        self.u_r = np.zeros((1, 3))
        self.v = np.zeros((1, 3))


@njit(cache=True)
def predict_schedule(P, Phi, Qd, n, C_i_b, C_n_b, lat, h, seg_updates, seg_star, seg_sigma2, seg_every, u_stars,
                     w_pos, w_att, x, work, hvec, kwork, theta, scratch, order, M, Y, u_r, v, costs):
    """Carry the flat n x n covariance P (in place, as an (n, n) array) through a schedule of
    segments: segment j lasts seg_updates[j] updates and, when seg_star[j] >= 0, measures the
    star of unit direction u_stars[seg_star[j]] (in i) on every seg_every[j]-th of its updates
    with variance seg_sigma2[j] (rad^2). Writes each update's cost (:func:`update_cost`) into
    costs (at least the schedule's updates); returns the number of updates."""
    m = 0
    for j in range(seg_updates.shape[0]):
        s = seg_star[j]
        if s >= 0:
            for r in range(3):
                u_r[0, r] = u_stars[s, r]
            for r in range(3):
                v[0, r] = C_i_b[r, 0] * u_r[0, 0] + C_i_b[r, 1] * u_r[0, 1] + C_i_b[r, 2] * u_r[0, 2]
        for q in range(seg_updates[j]):
            propagate(P, Phi, Qd, work)
            if s >= 0 and (q + 1) % seg_every[j] == 0:
                star_information(u_r, v, 1, C_i_b, M, Y)
                for r in range(n):
                    x[r] = 0.0
                star_update(x, P, M, Y, C_n_b, lat, seg_sigma2[j], hvec, kwork, theta, scratch, order)
            costs[m] = update_cost(P, n, lat, h, w_pos, w_att)
            m += 1
    return m


__all__ = ["command_batch", "slew_table", "view_flight", "view_serial", "view_batch", "command_row", "los_sigmas", "predict_schedule", "update_cost",
           "PredictWork", "LEAVE_STEP_S", "LEAVE_HORIZON_S", "C_SIZE", "T_SIZE", "C_STAR", "C_SLEW", "C_LEAVE",
           "C_INTEG", "C_SIGMA", "C_SNR", "C_MAG", "C_BX", "C_E", "C_AZ", "C_EL", "T_PHASE", "T_LEFT", "T_AZ", "T_EL",
           "T_STAR", "T_LEAVE", "T_SNR", "T_SIGMA", "T_INTEG", "T_DETECTED", "T_BX", "T_SIG_LOS", "T_SIG_ACROSS"]


@njit(cache=True)
def slew_table(f, c, oc, cands, n, out):
    """out[a, b] (n x n): the slew plus settle time from candidate a's gimbal angles to candidate
    b's (the stars where they are now, at the estimated attitude, round the zones; inf where no
    clear slew), for the first n rows of cands (K, C_SIZE)."""
    M = np.empty((4, 3, 3))
    V = np.empty((5, 3))
    t, lat, h, frac, cs, cm = _estimated_sky(f, oc, c.excl_params, M, V)
    sun_b, moon_b = V[3], V[4]
    p = c.trk_params
    points = np.empty((MAX_PATH_POINTS, 2))
    work = np.empty((10, MAX_PATH_POINTS, 2))
    for a in range(n):
        for b in range(n):
            if a == b:
                out[a, b] = 0.0
                continue
            m, T_slew = plan_slew_kernel(p, cands[a, C_AZ], cands[a, C_EL], cands[b, C_AZ], cands[b, C_EL], sun_b, cs,
                                         moon_b, cm, points, work)
            out[a, b] = T_slew + p[TP_SETTLE] if m > 0 else np.inf


@njit(cache=True)
def command_batch(rows, k_rec, oc, chosen, cands, out):
    """The slews the actions ``chosen`` (N, T: 0 keep, k candidate k - 1 of ``cands``) command, flight
    by flight (:func:`command_row`); out (N, T): each slew's total time, 0 for keep, -1 where no
    clear slew reached the star (that tracker's row unchanged)."""
    for i in range(chosen.shape[0]):
        for k in range(chosen.shape[1]):
            a = chosen[i, k]
            out[i, k] = 0.0
            if a > 0:
                c = cands[i, k, a - 1]
                out[i, k] = command_row(rows[i], k_rec[0], oc, k, int(c[C_STAR]), c[C_INTEG], c[C_SIGMA], True)
