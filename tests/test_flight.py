"""One seeded flight of the deep-integrated navigator: the paper's Sec. 5.3 claims, the filter's
honesty, determinism, and robustness to sensors going blind."""

import numpy as np
import pytest

from hale_env.config import ConfigError
from hale_env.flight import Flight, FlightConfig
from hale_env.flight.record import FIELDS
from hale_env.reproduce import day24, table3
from nees_bands import assert_pooled_nees_within_band  # tests/nees_bands.py

IDEAL = {
    "imu": {"gyro": {"turn_on_bias_deg_per_h": 0, "angle_random_walk_deg_per_sqrt_h": 0},
            "accel": {"turn_on_bias_ug": 0, "velocity_random_walk_ug_per_sqrt_hz": 0}},
    "altimeter": {"noise_m": 0},
    "navigator": {"mode": "ins_only",
                  "initial_error": {"velocity_mps": 0, "attitude_arcsec": 0, "position_arcsec": 0, "altitude_m": 0}},
}


@pytest.fixture(scope="module")
def sensors():
    return Flight(seed=0).sensors


@pytest.fixture(scope="module")
def table3_records(sensors):
    """Ten seeds, corrected and uncorrected, the paper's 4 h flight (paired seeds)."""
    return {mode: [table3.fly(mode, s, sensors)[0] for s in range(10)] for mode in table3.MODES}


def test_an_ideal_imu_keeps_the_ins_on_the_truth():
    """No IMU error, no initial error: two hours of the manoeuvring cycle (the turn at 58 min,
    the climb in the second hour) stay on the truth to rounding. The truth's increments are the
    exact inverse of the mechanisation, so only rounding is left: at most one ulp of the latitude
    (1e-16 rad, 1e-9 m) per step over 72,000 steps, 7e-5 m; as much of the attitude (7e-12 rad,
    1.5e-6"); the free vertical channel (time constant 9.5 min) grows its share (measured:
    4.7e-6 m, 2.1e-5 m, 2.2e-7")."""
    record = Flight(FlightConfig.from_dict(IDEAL), seed=0).advance(7200.0)
    assert np.max(record.horizontal_error_m) < 1e-4
    assert np.max(np.abs(record.altitude_error_m)) < 1e-3
    assert np.max(np.abs(record.attitude_error_arcsec)) < 1e-5


def test_table3_corrected_meets_the_paper_and_uncorrected_is_five_times_worse(table3_records):
    corr = table3.summarise([r.rmse() for r in table3_records["corrected"]])
    unc = table3.summarise([r.rmse() for r in table3_records["uncorrected"]])
    assert corr["total_position_rmse_m"] <= 200.0, f"corrected total position RMSE {corr['total_position_rmse_m']:.0f} m"
    assert max(corr["attitude_rmse_arcsec"]) <= 10.0, f"corrected attitude RMSE {corr['attitude_rmse_arcsec']}"
    ratio = unc["total_position_rmse_m"] / corr["total_position_rmse_m"]
    assert ratio >= 5.0, f"uncorrected only {ratio:.1f} times worse"
    # not one lucky seed: every seed meets the paper's corrected figure within its spread
    assert max(corr["per_seed_total_position_rmse_m"]) < 400.0


def test_the_corrected_loss_is_smaller(table3_records):
    """Fig. 22: the loss function of the corrected method is the smaller. Its floor is the 2"
    noise across the ~65" refraction arc ((2/65)^2 rho^2 ~ 1e-10); the uncorrected attitude error
    of tens of arcseconds lifts F well above that floor."""
    med = {m: np.median(np.concatenate([r.loss for r in rs])) for m, rs in table3_records.items()}
    assert med["corrected"] < 0.25 * med["uncorrected"], med
    assert med["corrected"] < 3e-10, med


def test_the_filter_is_honest_over_twenty_seeds(table3_records, sensors):
    """With Table 2's IMU the seed-averaged NEES of position (2 dof) and attitude (3 dof) stays
    inside the two-sided 95 % chi-square band at least 85 % of the 28 800 update epochs of
    seeds 0-19 (89.9 % and 93.4 %)."""
    extra = [table3.fly("corrected", s, sensors)[0] for s in range(10, 20)]
    c = table3.nees_consistency(table3_records["corrected"] + extra)
    for name, dof in (("position", 2), ("attitude", 3)):
        d = c[name]
        assert d["fraction_inside"] >= 0.85, f"{name} NEES inside its band only {d['fraction_inside']:.1%}"
        assert abs(d["mean_nees"] - dof) < 0.3 * dof, f"{name} mean NEES {d['mean_nees']:.2f}, expected {dof}"


@pytest.mark.parametrize("preset", ["paper-table2-markov", "navigation", "tactical", "mems"])
def test_the_filter_is_honest_with_wandering_and_misreading_imus(sensors, preset):
    """With bias instability, random walks, scale factor, misalignment and g-sensitivity in the
    truth (and only their class, or the written rule, in the filter), the NEES of position and
    attitude pooled over the first hour of 40 seeds stays within 30 % of its dof: neither
    over- nor underconfident by more than a 40-seed sample can tell (the first hour, before the
    turn, leaves each seed's horizontal accelerometer bias unlearned, so it is seed luck that
    spreads the pool: seeds 0-19 draw a y-axis bias of chi-square 43 for 20 dof)."""
    cfg = FlightConfig.from_dict({"imu": {"preset": preset}})
    assert_pooled_nees_within_band((Flight(cfg, seed=seed, sensors=sensors).advance(3600.0) for seed in range(40)),
                                   preset)


def test_the_24_hour_flight_meets_the_papers_bounds(sensors):
    record, _ = day24.fly_day(0, sensors)
    s = day24.hourly(record)
    assert len(s["hourly_position_rmse_m"]) == 24
    assert max(s["hourly_position_rmse_m"]) <= 1500.0
    assert s["max_attitude_error_arcsec"] <= 70.0
    assert s["finite"] and s["covariance_ok"], "NaN, or P lost symmetry or positive definiteness"
    # the stars thin out as M falls from 8.0 to 6.5
    assert s["hourly_mean_stars_per_sensor"][0] > 3 * s["hourly_mean_stars_per_sensor"][-1]


def test_same_seed_same_flight_bit_for_bit(sensors):
    a = Flight(seed=5, sensors=sensors)
    b = Flight(seed=5, sensors=sensors)
    for f in (a, b):
        f.advance(120.0)
        f.advance(60.0, active_sensors=(True, False, True), mag_limit=7.0)
    ra, rb = a.history(), b.history()
    for name in FIELDS:
        assert np.array_equal(getattr(ra, name), getattr(rb, name), equal_nan=True), name
    other = Flight(seed=6, sensors=sensors)
    other.advance(180.0)
    assert not np.array_equal(other.history().horizontal_error_m, ra.horizontal_error_m)


@pytest.mark.parametrize("preset", ["paper-table2", "tactical"])
def test_the_sensor_selection_does_not_change_the_imu_noise(sensors, preset):
    """The IMU's stream is its own: which sensors run changes the star draws only, never the
    IMU's per-flight errors or its wandering biases."""
    cfg = FlightConfig.from_dict({"imu": {"preset": preset}})
    a = Flight(cfg, seed=3, sensors=sensors)
    b = Flight(cfg, seed=3, sensors=sensors)
    a.advance(300.0, active_sensors=(True, True, True))
    b.advance(300.0, active_sensors=(False, True, False))
    assert np.array_equal(a.imu_params, b.imu_params) and np.array_equal(a.imu_state, b.imu_state)
    assert a._rng_imu.bit_generator.state == b._rng_imu.bit_generator.state
    assert a._rng_alt.bit_generator.state == b._rng_alt.bit_generator.state


@pytest.mark.parametrize("active", [(False, False, False), (True, False, False), (False, True, True), (True, True, True)])
def test_any_number_of_sensors_is_fine(sensors, active):
    """0, 1, 2 or 3 sensors: fewer measurements, never a crash or a NaN."""
    f = Flight(seed=1, sensors=sensors)
    r = f.advance(600.0, active_sensors=active)
    for j in range(3):
        if not active[j]:
            assert not r.stars[:, j].any()
    if not any(active):
        assert not r.measurements.any()
    assert np.all(np.isfinite(r.horizontal_error_m)) and np.all(np.isfinite(r.attitude_error_arcsec))
    assert r.covariance_ok.all()


def test_a_sky_too_bright_for_stars_leaves_the_ins_alone(sensors):
    r = Flight(seed=1, sensors=sensors).advance(120.0, mag_limit=-2.0)
    assert not r.stars.any() and not r.measurements.any()


def test_without_stars_the_ins_drifts_and_with_them_it_does_not(sensors):
    """What a decision changes: blind, the INS drifts with the gyro drift (of the order of a
    kilometre an hour for 0.01 deg/h); with sightings it stays near R nabla / g."""
    blind = Flight(FlightConfig.from_dict({"navigator": {"mode": "ins_only"}}), seed=2, sensors=sensors).advance(7200.0)
    seen = Flight(seed=2, sensors=sensors).advance(7200.0)
    assert blind.horizontal_error_m[-1] > 5 * max(seen.horizontal_error_m[-1], 50.0)


@pytest.mark.parametrize("bad, key", [
    ({"navigator": {"mode": "kalman"}}, "navigator.mode"),
    ({"imu": {"accel": {"turn_on_bias_ug": -1}}}, "imu.accel.turn_on_bias_ug"),
    ({"imu": {"preset": "fog"}}, "unknown IMU preset 'fog'"),
    ({"sensors": {"fov_deg": 0}}, "sensors.fov_deg"),
    ({"plan": {"h_m": 30000}}, "plan.h_m"),
    ({"plann": {}}, "plann: unknown key"),
])
def test_invalid_configs_name_the_field(bad, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        FlightConfig.from_dict(bad)


def test_an_update_interval_off_the_imu_grid_is_rejected():
    with pytest.raises(ValueError, match="update_interval_s"):
        Flight(FlightConfig.from_dict({"navigator": {"update_interval_s": 0.25}}))


@pytest.mark.parametrize("kwargs, match", [
    ({"seconds": 0.05}, "seconds"), ({"seconds": -1.0}, "seconds"), ({"seconds": float("nan")}, "seconds"),
    ({"seconds": 1.0, "active_sensors": (True, True)}, "active_sensors"),
    ({"seconds": 1.0, "mag_limit": 9.5}, "mag_limit"),
])
def test_bad_advance_arguments_are_clear_errors(sensors, kwargs, match):
    f = Flight(seed=0, sensors=sensors)
    with pytest.raises(ValueError, match=match):
        f.advance(**kwargs)
