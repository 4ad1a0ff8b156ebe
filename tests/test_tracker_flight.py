"""The gimballed star tracker flown by the flight: its configuration, its gimbal state in the
flight's row, no measurement while it slews and settles, one measurement per integration (at
most one per update), two measurements per star (across the line of sight, none about it), a
filter that stays on the truth with an ideal IMU and is honest with the paper's, and the
determinism of the flights (the tracker's noise a fifth stream)."""

import math

import numpy as np
import pytest

from hale_env.config import ConfigError
from hale_env.flight import Flight, FlightBatch, FlightConfig
from hale_env.flight.record import FlightRecord
from hale_env.flight.tracking import STAR_NAMES, truth_geometry
from hale_env.nav.kalman import IDX_ATT
from hale_env.sim.tracker import PHASE_SETTLING, PHASE_SLEWING, PHASE_TRACKING, gimbal_angles
from hale_env.units import ARCSEC, DEG
from nees_bands import assert_pooled_nees_within_band  # tests/nees_bands.py

TRACKER_ONLY = {"trackers": {"n": 1, "wide_field_sensors": False}}
# two navigation stars high in the night sky of the default plan's start (40 N, 120 E, A0 59.03 deg),
# about 90 deg apart in the gimbal's azimuth, both above 50 deg for the first hour
PAIR = ("Alioth", "Arcturus")
UPDATE_S = 0.5


def _alternate(flight, minutes, every_s=60.0):
    """The fixed alternation between the two stars of PAIR, one slew every ``every_s``."""
    records = []
    for j in range(int(minutes * 60 / every_s)):
        flight.point_tracker(0, PAIR[j % 2])
        records.append(flight.advance(every_s))
    return FlightRecord.concatenate(records)


@pytest.fixture(scope="module")
def sensors():
    return Flight(FlightConfig.from_dict(TRACKER_ONLY), seed=0).sensors


def test_a_flight_carries_no_tracker_by_default_and_a_record_without_them_reads_the_same():
    cfg = FlightConfig()
    assert cfg.trackers.n == 0 and cfg.trackers.is_default
    recorded = cfg.model_dump()
    recorded.pop("trackers")  # a configuration recorded before flights carried trackers
    assert FlightConfig.from_dict(recorded) == cfg
    with_one = FlightConfig.from_dict(TRACKER_ONLY)
    assert with_one.model_dump()["trackers"]["n"] == 1
    assert FlightConfig.from_dict(with_one.model_dump()) == with_one


@pytest.mark.parametrize("bad, key", [({"n": 3}, "trackers.n"), ({"preset": "no-such"}, "unknown tracker preset"),
                                      ({"overrides": {"slew_rate_deg_s": -1.0}}, "slew_rate_deg_s"),
                                      ({"spin": 1}, "trackers.spin")])
def test_a_bad_tracker_key_is_an_error_that_names_it(bad, key):
    with pytest.raises(ConfigError, match=key):
        FlightConfig.from_dict({"trackers": bad})


def test_the_gimbal_state_lives_in_the_flight_row_and_the_stars_are_the_catalogues(sensors):
    f = Flight(FlightConfig.from_dict(TRACKER_ONLY), seed=1, sensors=sensors)
    assert f.tracker_state()[0]["phase"] == "idle" and f.row["trk_star"][0] == -1
    cmd = f.point_tracker(0, "Alioth")
    assert f.row["trk_star"][0] == STAR_NAMES.index("Alioth") == cmd.star
    assert f.row["trk_slew_s"][0] == cmd.slew_s and f.row["trk_settle_s"][0] == cmd.settle_s
    # the consts' navigation stars are the catalogue's (the star sensors' own)
    k = f.batch.consts.k[0]
    hip = sensors.catalog.hip.tolist()
    assert np.array_equal(k["nav_u"][cmd.star], sensors.catalog.u[hip.index(f.batch.navigation_stars.hip[cmd.star])])
    f.advance(30.0)
    s = f.tracker_state()[0]
    assert s["phase"] == "tracking" and s["slew_left_s"] == 0.0 and s["settle_left_s"] == 0.0
    # the gimbal points at the star through the truth's attitude (its apparent direction: within refraction)
    v_b = truth_geometry(f.row, False).C_i_b @ f.batch.navigation_stars.u[cmd.star]
    az, el = gimbal_angles(np.ascontiguousarray(v_b))
    assert abs(s["az_deg"] - az / DEG) < 0.01 and abs(s["el_deg"] - el / DEG) < 0.01


def test_nothing_is_measured_during_the_slew_and_the_settle_then_one_measurement_per_integration(sensors):
    """A tracker whose integration (Arcturus to an SNR of 7000: 1.5 s) is longer than the update interval: at
    every update the measurements so far are the integrations completed since the settle ended,
    floor((t - t0 - slew - settle) / T), none before; and nothing else measures (the strapdown
    sensors off)."""
    cfg = FlightConfig.from_dict({"trackers": {"n": 1, "wide_field_sensors": False,
                                               "overrides": {"target_snr": 7000.0}}})
    f = Flight(cfg, seed=2, sensors=sensors)
    f.advance(2.0)
    t0 = f.time
    cmd = f.point_tracker(0, "Arcturus")
    assert cmd.detected and cmd.integration_s > 2 * UPDATE_S and cmd.slew_s > 2 * UPDATE_S
    record = f.advance(40.0)
    tr = f.tracker_record
    since = tr.t - t0
    ready = cmd.slew_s + cmd.settle_s
    phase = tr.trk_phase[:, 0]
    assert np.all(phase[since < cmd.slew_s] == PHASE_SLEWING)
    assert np.all(phase[(since >= cmd.slew_s) & (since < ready)] == PHASE_SETTLING)
    assert np.all(phase[since >= ready] == PHASE_TRACKING)
    measured = tr.trk_measured[:, 0]
    assert not measured[since < ready + cmd.integration_s].any()
    assert np.all(record.measurements[~measured] == 0) and np.all(record.stars == 0)
    expected = np.floor(np.maximum(since - ready, 0.0) / cmd.integration_s)
    assert np.array_equal(np.cumsum(measured), expected)
    tracking_s = since[-1] - ready
    assert abs(measured.sum() / tracking_s - 1.0 / cmd.integration_s) < 1.0 / tracking_s


def test_a_short_integration_gives_one_measurement_per_update(sensors):
    """A bright star by night integrates in a few hundredths of a second: once tracking, every
    update measures it once (the rate is the update rate, 2 Hz), each with the star's own sigma."""
    f = Flight(FlightConfig.from_dict(TRACKER_ONLY), seed=3, sensors=sensors)
    cmd = f.point_tracker(0, "Alioth")
    assert cmd.integration_s < UPDATE_S
    f.advance(30.0)
    tr = f.tracker_record
    tracking = tr.t >= cmd.slew_s + cmd.settle_s + cmd.integration_s
    assert np.all(tr.trk_measured[tracking, 0]) and not tr.trk_measured[~tracking, 0].any()
    assert np.sum(tracking) / (tracking.sum() * UPDATE_S) == 1.0 / UPDATE_S
    assert np.all(tr.trk_sigma_arcsec[tracking, 0] == cmd.sigma_arcsec)


def _attitude_covariance_in_tracker_frame(f):
    s = f.tracker_state()[0]
    C_b_t = f.batch.tracker.installation(s["az_deg"] * DEG, s["el_deg"] * DEG)
    C = C_b_t @ f.C_ins.T  # n -> b -> tracker; Phi is in n
    return C @ f.P[IDX_ATT:IDX_ATT + 3, IDX_ATT:IDX_ATT + 3] @ C.T


def test_one_star_gives_two_measurements_across_the_line_of_sight_none_about_it(sensors):
    """The first measurement of a star: two scalar updates. A star measures psi = theta - Phi across
    its line of sight (the attitude error Phi and the zenith's theta from the position error), so
    with priors of 1" on each and a sigma of 1.0" the attitude variance across the line of sight
    falls to 1 - 1 / (1 + 1 + 1) = 2/3 of its prior, less where the position's share is smaller
    (measured 0.66 and 0.58 in the tracker's frame x, y), while the variance about it (z) changes
    only through its correlation with the position states, by less than 1e-6. Against the same
    update with the star not measured (not detected)."""
    f = Flight(FlightConfig.from_dict(TRACKER_ONLY), seed=4, sensors=sensors)
    cmd = f.point_tracker(0, "Alioth")
    before = math.ceil((cmd.slew_s + cmd.settle_s + cmd.integration_s) / UPDATE_S) - 1
    f.advance(before * UPDATE_S)
    saved = f.get_state()
    measured = f.advance(UPDATE_S)
    assert f.tracker_record.trk_measured[0, 0] and measured.measurements[0] == 2
    P_meas = _attitude_covariance_in_tracker_frame(f)
    f.set_state(saved)
    f.row["trk_detected"][0] = 0
    assert f.advance(UPDATE_S).measurements[0] == 0
    P_none = _attitude_covariance_in_tracker_frame(f)
    ratio = np.diag(P_meas) / np.diag(P_none)
    assert np.all(ratio[:2] < 0.7), ratio
    assert abs(ratio[2] - 1.0) < 1e-6, ratio


def test_two_trackers_give_four_measurements_per_update(sensors):
    cfg = FlightConfig.from_dict({"trackers": {"n": 2, "wide_field_sensors": False}})
    f = Flight(cfg, seed=5, sensors=sensors)
    a, b = f.point_tracker(0, PAIR[0]), f.point_tracker(1, PAIR[1])
    record = f.advance(30.0)
    tr = f.tracker_record
    both = tr.t >= max(a.slew_s + a.settle_s + a.integration_s, b.slew_s + b.settle_s + b.integration_s)
    assert np.all(tr.trk_measured[both]) and np.all(record.measurements[both] == 4)


def test_a_tracker_flight_with_an_ideal_imu_stays_on_the_truth(sensors):
    """No IMU error and an INS that starts on the truth, a filter told 1" and 1" of attitude and
    position uncertainty, and a tracker of 0.006" (no encoder or calibration error, its photon
    noise only) alternating between two stars for an hour: the refraction the truth puts on the
    star and the navigator takes off agree, so the INS stays on the truth within the tracker's own
    noise, on the sky and on the ground (sigma times the Earth's radius, 0.18 m; measured
    0.0046" and 0.14 m at worst over the hour). The uncorrected navigator, which leaves the
    refraction in, is pulled tens of kilometres off by the same measurements."""
    errors = {}
    for mode in ("corrected", "uncorrected"):
        cfg = FlightConfig.from_dict({
            "imu": {"gyro": {"turn_on_bias_deg_per_h": 0, "angle_random_walk_deg_per_sqrt_h": 0},
                    "accel": {"turn_on_bias_ug": 0, "velocity_random_walk_ug_per_sqrt_hz": 0}},
            "altimeter": {"noise_m": 0},
            "navigator": {"mode": mode, "initial_error": {"velocity_mps": 0, "attitude_arcsec": 0,
                                                          "position_arcsec": 0, "altitude_m": 0}},
            "trackers": {"n": 1, "wide_field_sensors": False,
                         "overrides": {"encoder_noise_arcsec": 0.0, "centroid_systematic_px": 0.0}}})
        f = Flight(cfg, seed=0, sensors=sensors)
        f.P[:8, :8] = np.diag([0.1 ** 2] * 3 + [ARCSEC ** 2] * 5)  # the filter's prior; the INS is on the truth
        f.P[8, 8] = 1.0
        record = _alternate(f, 60)
        sigma = f.tracker_history().trk_sigma_arcsec.max()
        errors[mode] = (np.max(np.abs(record.attitude_error_arcsec)), np.max(record.horizontal_error_m), sigma)
    att, horizontal, sigma = errors["corrected"]
    assert sigma < 0.01
    assert att < sigma and horizontal < sigma * ARCSEC * 6.371e6, errors
    assert errors["uncorrected"][1] > 1000.0, errors


def test_the_tracker_flight_is_honest_pooled_over_forty_seeds(sensors):
    """The paper's IMU, the tracker alone (1.0" per axis), the fixed alternation between two stars
    90 deg apart in azimuth, a slew a minute, the first hour (the plan's turn at 58 min in it): the
    NEES of position (2 dof) and attitude (3 dof) pooled over 40 seeds within 30 % of the dof, as
    the IMU presets are read (tests/test_flight.py: the first hour leaves each seed's horizontal
    accelerometer bias unlearned, so single seeds spread widely; measured 2.17 and 3.25)."""
    cfg = FlightConfig.from_dict(TRACKER_ONLY)
    assert_pooled_nees_within_band((_alternate(Flight(cfg, seed=seed, sensors=sensors), 60) for seed in range(40)),
                                   "the tracker flight")


def test_a_tracker_flight_is_the_same_alone_in_a_batch_and_continued_from_its_state(sensors):
    cfg = FlightConfig.from_dict({"trackers": {"n": 1}})  # the strapdown sensors fly too
    alone = Flight(cfg, seed=7, sensors=sensors)
    alone.point_tracker(0, "Alioth")
    a1 = alone.advance(20.0)
    saved = alone.get_state()
    a2 = alone.advance(20.0)
    assert (a1.stars.sum() > 0) and alone.tracker_history().trk_measured.any()
    batch = FlightBatch(cfg, 2, sensors=sensors)
    batch.start(0, 6)
    batch.start(1, 7)
    batch.point_tracker(1, 0, "Alioth")
    rec, _ = batch.advance(20.0)
    assert rec[1].tobytes() == a1.rows.tobytes()
    rec, _ = batch.advance(20.0)
    assert rec[1].tobytes() == a2.rows.tobytes()
    alone.set_state(saved)
    assert alone.advance(20.0).rows.tobytes() == a2.rows.tobytes()


def test_the_tracker_stream_leaves_the_other_streams_alone(sensors):
    """A tracker flight whose tracker never measures flies as the flight without one, to the bit."""
    plain = Flight(seed=8, sensors=sensors).advance(60.0)
    idle = Flight(FlightConfig.from_dict({"trackers": {"n": 2}}), seed=8, sensors=sensors).advance(60.0)
    assert plain.rows.tobytes() == idle.rows.tobytes()


def test_the_commands_refuse_what_the_tracker_cannot_do(sensors):
    with pytest.raises(ValueError, match="carries no tracker"):
        Flight(seed=0, sensors=sensors).point_tracker(0, "Alioth")
    f = Flight(FlightConfig.from_dict(TRACKER_ONLY), seed=0, sensors=sensors)
    with pytest.raises(ValueError, match="unknown navigation star"):
        f.point_tracker(0, "Betelgeuze")
    with pytest.raises(ValueError, match="tracker must be 0 to 0"):
        f.point_tracker(1, "Alioth")
    # a star below the airframe's horizon is outside the gimbal's elevation limits
    C_i_b = truth_geometry(f.row, False).C_i_b
    below = int(np.argmin((C_i_b @ f.batch.navigation_stars.u.T)[2]))
    with pytest.raises(ValueError, match="cannot slew"):
        f.point_tracker(0, below)
    f.point_tracker(0, "Alioth")
    with pytest.raises(ValueError, match="is slewing"):
        f.point_tracker(0, "Arcturus")


def test_a_target_behind_the_airframe_is_tracked_but_not_measured(sensors):
    """The mask blocks the view, not the motion: with the airframe hiding everything below 89 deg
    of gimbal elevation, the slew to a star is allowed, and once settled the tracker is on it but
    the target is out of view ("lost": phase 3) and nothing is measured."""
    cfg = FlightConfig.from_dict({"trackers": {"n": 1, "wide_field_sensors": False, "overrides": {"airframe_mask": [
        {"what": "everything", "azimuth_from_deg": 0.0, "azimuth_to_deg": 360.0, "below_elevation_deg": 89.0}]}}})
    f = Flight(cfg, seed=9, sensors=sensors)
    cmd = f.point_tracker(0, "Alioth")
    assert cmd.detected and not cmd.in_view
    record = f.advance(20.0)
    tr = f.tracker_record
    assert np.all(tr.trk_phase[tr.t >= cmd.slew_s + cmd.settle_s, 0] == 3)
    assert not tr.trk_measured.any() and np.all(record.measurements == 0)
    assert f.tracker_state()[0]["phase"] == "lost"
