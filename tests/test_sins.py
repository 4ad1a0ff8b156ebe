"""The strapdown mechanisation: an ideal IMU keeps it on the truth, its errors follow the textbook
laws of an unaided INS (Schuler). The IMU error model is tested in test_imu.py."""

import math

import numpy as np
import pytest

from hale_env import earth
from hale_env import strapdown
from hale_env.nav import sins
from hale_env.rotation import rotation_angle
from hale_env.sim import trajectory as tj
from hale_env.units import ARCSEC, DEG, DEG_PER_HOUR, MICRO_G

DT = 0.1
NO_VERTICAL_REF = np.empty((0, 2))
WORK = strapdown.work_array()


def _position_error_m(pos, ref):
    """(north, east, up) position error in metres, per row."""
    R_M, R_N = np.vectorize(earth.radii)(ref[:, 0])
    north = (pos[:, 0] - ref[:, 0]) * (R_M + ref[:, 2])
    east = (pos[:, 1] - ref[:, 1]) * (R_N + ref[:, 2]) * np.cos(ref[:, 0])
    return np.stack([north, east, pos[:, 2] - ref[:, 2]], axis=1)


def _run_ins(truth, k0, dtheta, dv, vertical_ref=NO_VERTICAL_REF):
    """An INS started exactly on the truth at sample k0 (state and history)."""
    return sins.sins_integrate(truth["C_b_n"][k0].copy(), truth["vel"][k0].copy(), truth["pos"][k0].copy(),
                               truth["hist"][k0].copy(), dtheta, dv, DT, vertical_ref)


# --- an ideal IMU -------------------------------------------------------------------------------


def test_ideal_imu_keeps_the_ins_on_the_truth_for_an_hour():
    # t = 3000 s to 6600 s of the paper cycle: the end of the East leg, the 90 deg turn to North,
    # and the +1 km climb. The inverse is exact, so only rounding remains; the vertical channel,
    # unstable with time constant sqrt(R / 2g) ~ 570 s, amplifies it by e^(3600/570) ~ 550.
    truth = tj.simulate_truth(tj.FlightPlanConfig(), duration_s=6600.0)
    k0 = int(3000.0 / DT)
    C, vel, pos, f_n = _run_ins(truth, k0, truth["dtheta"][k0:], truth["dv"][k0:])
    dpos = np.linalg.norm(_position_error_m(pos, truth["pos"][k0:]), axis=1).max()
    datt = rotation_angle(truth["C_b_n"][k0:], C).max() / ARCSEC
    dvel = np.abs(vel - truth["vel"][k0:]).max()
    msg = f"ideal INS over 1 h: max position error {dpos:.2e} m, attitude {datt:.2e} arcsec, velocity {dvel:.2e} m/s"
    print(msg)
    assert dpos < 1.0 and datt < 0.01, msg
    # f_n_out is the specific force of the step: about +g up in level flight
    assert f_n[0, 2] == pytest.approx(earth.normal_gravity(truth["pos"][k0, 0], truth["pos"][k0, 2]), rel=1e-3)


def test_increments_from_truth_inverts_sins_step_exactly():
    rng = np.random.default_rng(7)
    for _ in range(50):
        C = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        C *= np.sign(np.linalg.det(C))
        vel = rng.normal(size=3) * 50.0
        pos = np.array([rng.uniform(-1.3, 1.3), rng.uniform(-3, 3), rng.uniform(0, 2e4)])
        hist = np.concatenate([vel + rng.normal(size=3) * 0.1, pos + [1e-6, -1e-6, 0.3],
                               rng.normal(size=3) * 1e-2, rng.normal(size=3)])
        dtheta, dv = rng.normal(size=3) * 1e-2, rng.normal(size=3) * 2.0
        C1, vel1, pos1, hist1, f = C.copy(), vel.copy(), pos.copy(), hist.copy(), np.empty(3)
        sins.sins_step(C1, vel1, pos1, hist1, dtheta, dv, DT, f, WORK)
        hist2, dth2, dv2 = hist.copy(), np.empty(3), np.empty(3)
        sins.increments_from_truth(C, C1, vel, vel1, pos, hist2, DT, dth2, dv2, WORK)
        np.testing.assert_allclose(dth2, dtheta, rtol=0, atol=1e-15, err_msg="angle increment not recovered")
        np.testing.assert_allclose(dv2, dv, rtol=0, atol=1e-12, err_msg="velocity increment not recovered")
        np.testing.assert_allclose(hist2, hist1, rtol=1e-15, atol=1e-12, err_msg="history not advanced as sins_step")


# --- history maintenance ------------------------------------------------------------------------


def test_init_history_is_zero_order():
    hist = np.full(12, np.nan)
    vel, pos = np.array([1.0, 2.0, 3.0]), np.array([0.5, 1.5, 100.0])
    sins.init_history(hist, vel, pos)
    np.testing.assert_array_equal(hist, np.concatenate([vel, pos, np.zeros(6)]))


def test_feedback_correction_with_shift_history_puts_the_ins_back_on_the_truth():
    # an INS off the truth by a constant (dvel, dpos), history included, is corrected by the
    # feedback; shifting the history too makes it follow the truth again, while a stale history
    # makes the midpoint extrapolation see the correction as motion
    truth = tj.simulate_truth(tj.FlightPlanConfig(), duration_s=3700.0)
    k0 = int(3500.0 / DT)  # in the turn
    dvel = np.array([0.1, -0.1, 0.1])
    dpos = np.array([1e-6, -2e-6, 50.0])
    vel, pos, hist = truth["vel"][k0] + dvel, truth["pos"][k0] + dpos, truth["hist"][k0].copy()
    hist[0:3] += dvel
    hist[3:6] += dpos
    for shift, should_follow in ((True, True), (False, False)):
        v, p, h = vel - dvel, pos - dpos, hist.copy()
        if shift:
            sins.shift_history(h, -dvel, -dpos)
        C, v_out, p_out, _ = sins.sins_integrate(truth["C_b_n"][k0].copy(), v, p, h, truth["dtheta"][k0:k0 + 600],
                                                 truth["dv"][k0:k0 + 600], DT, NO_VERTICAL_REF)
        err = np.linalg.norm(_position_error_m(p_out, truth["pos"][k0:k0 + 601]), axis=1).max()
        if should_follow:
            assert err < 1e-6, f"with shift_history the corrected INS is {err:.2e} m off the truth"
        else:
            # one step with the midpoint height off by 25 m: gravity off by 25 x 3.086e-6 m/s^2
            # for 0.1 s, i.e. 7.7e-6 m/s, which is 4.6e-4 m after the 60 s run
            assert err > 2e-4, f"a stale history should disturb the INS by ~5e-4 m, error {err:.2e} m"


# --- errors of an unaided INS: Schuler ----------------------------------------------------------


def _level_flight(lat_deg, heading_deg, duration_s):
    plan = tj.FlightPlanConfig(lat_deg=lat_deg, heading_deg=heading_deg, segments=[tj.level(duration_s)])
    return tj.simulate_truth(plan)


def _biased_run(truth, accel_bias_n=None, gyro_drift_n=None):
    """An INS fed the truth increments plus a bias constant in n (the attitude is constant),
    with its vertical channel slaved to the truth height (see sins_integrate)."""
    C_n_b = np.swapaxes(truth["C_b_n"][:-1], 1, 2)
    dtheta, dv = truth["dtheta"].copy(), truth["dv"].copy()
    if accel_bias_n is not None:
        dv += (C_n_b @ np.asarray(accel_bias_n)) * DT
    if gyro_drift_n is not None:
        dtheta += (C_n_b @ np.asarray(gyro_drift_n)) * DT
    ref = np.stack([truth["pos"][:, 2], truth["vel"][:, 2]], axis=1)
    _, _, pos, _ = _run_ins(truth, 0, dtheta, dv, ref)
    return pos[:, 0] - truth["pos"][:, 0]


def _schuler(lat, h=15000.0):
    """w_s = sqrt(g / (R_M + h)): the north channel's Schuler frequency."""
    R_M, _ = earth.radii(lat)
    g = earth.normal_gravity(lat, h)
    return math.sqrt(g / (R_M + h)), g


def test_north_accelerometer_bias_gives_the_schuler_oscillation_at_the_equator():
    # dL = (b/g)(1 - cos w_s t). Flying East on the equator the Foucault rate
    # w sin(lat) + vE tan(lat)/R is zero, and in the azimuth equation the tilt and the position
    # error enter with opposite signs and cancel, so the closed form holds to second order in
    # b/g (~1e-5): the tolerance 1e-3 b/g leaves room for rounding only
    T, b = 7200.0, 10.0 * MICRO_G
    truth = _level_flight(0.0, 90.0, T)
    dL = _biased_run(truth, accel_bias_n=[0.0, b, 0.0])
    w_s, g = _schuler(0.0)
    assert 2 * math.pi / w_s / 60.0 == pytest.approx(84.4, abs=0.5), "Schuler period ~84.4 min"
    closed = (b / g) * (1.0 - np.cos(w_s * truth["t"]))
    dev = np.abs(dL - closed).max() / (b / g)
    assert dev < 1e-3, f"latitude error off (b/g)(1 - cos w_s t) by {dev:.2e} b/g over 2 h"


def test_north_accelerometer_bias_at_the_paper_latitude_shows_foucault_modulation():
    # at 40 N the Schuler loop turns at the Foucault rate W = w sin(lat) + vE tan(lat)/(R_N + h).
    # The Foucault pendulum solution (d2z/dt2 + 2iW dz/dt + w_s^2 z = i b, z = east + i north):
    #   north = (b/w_s^2)[1 - cos Wt cos w't - (W/w') sin Wt sin w't],  w' = sqrt(w_s^2 + W^2).
    # It departs from (b/g)(1 - cos w_s t) by at most (1 - cos WT) + (W/w_s) sin WT, and the
    # 24 h coupling through the azimuth error it leaves out is of order (w T)^2 (w / w_s) b/g.
    T, b, lat = 7200.0, 10.0 * MICRO_G, 40.0 * DEG
    truth = _level_flight(40.0, 90.0, T)
    dL = _biased_run(truth, accel_bias_n=[0.0, b, 0.0])
    t = truth["t"]
    w_s, g = _schuler(lat)
    _, R_N = earth.radii(lat)
    W = earth.OMEGA_IE * math.sin(lat) + 60.0 * math.tan(lat) / (R_N + 15000.0)
    w1 = math.sqrt(w_s ** 2 + W ** 2)
    schuler = (b / g) * (1.0 - np.cos(w_s * t))
    foucault = (b / g) * (1.0 - np.cos(W * t) * np.cos(w1 * t) - (W / w1) * np.sin(W * t) * np.sin(w1 * t))
    coupling = (earth.OMEGA_IE * T) ** 2 * earth.OMEGA_IE / w_s
    dev_s = np.abs(dL - schuler).max() / (b / g)
    dev_f = np.abs(dL - foucault).max() / (b / g)
    tol_s = (1.0 - math.cos(W * T)) + (W / w_s) * math.sin(W * T) + coupling
    assert dev_s < tol_s, f"off the Schuler closed form by {dev_s:.3f} b/g (allowed {tol_s:.3f})"
    assert dev_f < coupling, f"off the Foucault-modulated form by {dev_f:.4f} b/g (allowed {coupling:.4f})"


def test_east_gyro_drift_gives_the_textbook_latitude_ramp():
    # a tilt drift eps about East: dL = -eps (t - sin(w_s t)/w_s), the ~R eps (1.1 km/h for
    # 0.01 deg/h) position ramp of an unaided INS. Through the azimuth error the horizontal
    # Earth and transport rate w_N = w cos(lat) + vE/(R_N + h) bends it by eps w_N^2 t^3 / 6:
    # the first form must hold within that bend, the second (with it) within 1 % of eps T
    T, eps = 7200.0, 0.01 * DEG_PER_HOUR
    truth = _level_flight(0.0, 90.0, T)
    dL = _biased_run(truth, gyro_drift_n=[eps, 0.0, 0.0])
    t = truth["t"]
    w_s, _ = _schuler(0.0)
    _, R_N = earth.radii(0.0)
    w_N = earth.OMEGA_IE + 60.0 / (R_N + 15000.0)
    ramp = -eps * (t - np.sin(w_s * t) / w_s)
    bent = ramp + eps * w_N ** 2 * t ** 3 / 6.0
    dev = np.abs(dL - ramp).max() / (eps * T)
    dev_bent = np.abs(dL - bent).max() / (eps * T)
    drift_km = abs(dL[-1]) * earth.WGS84_A / 1000.0
    bend = (w_N * T) ** 2 / 6.0
    assert dev < bend + 0.01, f"off -eps (t - sin(w_s t)/w_s) by {dev:.3f} eps T (allowed {bend + 0.01:.3f})"
    assert dev_bent < 0.01, f"off the Earth-rate-bent ramp by {dev_bent:.4f} eps T"
    assert 1.9 < drift_km < 2.3, f"0.01 deg/h should drift ~1.1 km/h, got {drift_km:.2f} km in 2 h"
