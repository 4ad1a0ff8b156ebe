"""The Sun, the Moon and the Earth rotation angle, against ERFA (pyerfa) as the independent source.

ERFA's models are independent of DE421: eraEpv00 (VSOP2000 simplified, Earth position within
11.2 km of DE405 over 1900-2100, i.e. 0.015" seen from the Earth) for the Sun, eraMoon98 (Meeus,
RMS 2.9", worst 18.3" against ELP/MPP02 over 1950-2100) for the Moon, and the IAU 2006/2000A
celestial-to-terrestrial matrix eraC2t06a for the Earth's orientation.
"""

from __future__ import annotations

import datetime as dt
import math
import pickle
import warnings

import erfa
import numpy as np
import pytest

from hale_env import rotation
from hale_env.earth import OMEGA_IE, WGS84_A
from hale_env.sky import ephemeris as ephem_mod
from hale_env.sky.ephemeris import (
    aircraft_position_i,
    compute_ephemeris,
    local_elevation_azimuth,
    moon_direction_from,
    moon_fraction_at,
    sun_moon_at,
)
from hale_env.units import ARCSEC, DEG

UTC = dt.timezone.utc
AU_PER_DAY_C = erfa.CMPS * 86400.0 / erfa.DAU  # the speed of light in au/day
DATES = [
    dt.datetime(1990, 1, 1, 0, 0, tzinfo=UTC),
    dt.datetime(2000, 6, 21, 6, 0, tzinfo=UTC),
    dt.datetime(2013, 11, 3, 12, 0, tzinfo=UTC),
    dt.datetime(2025, 3, 20, 12, 0, tzinfo=UTC),
    dt.datetime(2040, 12, 1, 18, 0, tzinfo=UTC),
]


def angle_between(a, b) -> np.ndarray:
    a = np.asarray(a, float) / np.linalg.norm(a, axis=-1, keepdims=True)
    b = np.asarray(b, float) / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def wrap(x):
    return (np.asarray(x) + np.pi) % (2.0 * np.pi) - np.pi


def tt_two_part(ephem):
    """(whole, fraction) TT Julian dates of the episode's samples, from skyfield's t0."""
    ts, _ = ephem_mod._skyfield()
    t0 = ts.from_datetime(ephem.start_utc)
    return t0, t0.whole, t0.tt_fraction + ephem.t_s / 86400.0


def erfa_astrometric(jd1, jd2, geocentric_of):
    """ERFA's geocentric astrometric position (au) of a body: its barycentric position at the
    retarded time t - tau minus the Earth's barycentric position at t (what skyfield's
    ``observe`` computes; no aberration). ``geocentric_of(jd1, jd2)`` gives its geometric
    geocentric position."""
    _, pvb = erfa.epv00(jd1, jd2)
    earth_b = pvb["p"]
    tau = np.linalg.norm(geocentric_of(jd1, jd2), axis=-1) / AU_PER_DAY_C
    for _ in range(3):  # converges to far below a millimetre
        _, pvb_r = erfa.epv00(jd1, jd2 - tau)
        body_b = pvb_r["p"] + geocentric_of(jd1, jd2 - tau)
        tau = np.linalg.norm(body_b - earth_b, axis=-1) / AU_PER_DAY_C
    return body_b - earth_b


def sun_geocentric(jd1, jd2):
    pvh, _ = erfa.epv00(jd1, jd2)
    return -pvh["p"]


def moon_geocentric(jd1, jd2):
    return erfa.moon98(jd1, jd2)["p"]


@pytest.fixture(scope="module")
def episodes():
    """A 30-day episode, hourly, at each test date: 3600 samples in all."""
    return [compute_ephemeris(d, 30 * 86400.0, step_s=3600.0) for d in DATES]


# --- the Sun and the Moon against ERFA -----------------------------------------------------------


def test_sun_direction_matches_erfa_epv00_astrometric_to_a_tenth_of_an_arcsecond(episodes):
    # The tolerance: eraEpv00's Earth is within 11.2 km of DE405 (0.015" at 1 au) and DE421
    # differs from DE405 by far less; TT stands for TDB (1.7 ms, 50 m of Earth motion).
    # 0.1" is five times that budget, and 200 times below the 20.5" of annual aberration, so
    # this test also pins that sun_i is astrometric, not apparent.
    worst = 0.0
    for e in episodes:
        _, jd1, jd2 = tt_two_part(e)
        ref = erfa_astrometric(jd1, jd2, sun_geocentric)
        err = angle_between(e.sun_i, ref).max() / ARCSEC
        worst = max(worst, err)
        assert err < 0.1, f"Sun from {e.start_utc:%Y-%m-%d}: {err:.4f}\" from ERFA's astrometric Sun"
    assert np.allclose(np.linalg.norm(episodes[0].sun_i, axis=1), 1.0, atol=1e-15), "sun_i not unit"


def test_moon_position_matches_erfa_moon98_astrometric_within_its_published_accuracy(episodes):
    # eraMoon98's own worst case is 18.3" in direction (RMS 2.9") and 31.7 km in distance;
    # 25" and 40 km leave a margin for DE421 - ELP/MPP02. Both sides are astrometric: the
    # geometric Moon differs by up to ~20" (the Earth's barycentric motion during the 1.3 s
    # light time, which aberration would cancel in the apparent place).
    all_err = []
    for e in episodes:
        _, jd1, jd2 = tt_two_part(e)
        ref = erfa_astrometric(jd1, jd2, moon_geocentric) * erfa.DAU
        err = angle_between(e.moon_r_i, ref) / ARCSEC
        dist = np.abs(np.linalg.norm(e.moon_r_i, axis=1) - np.linalg.norm(ref, axis=1))
        all_err.append(err)
        assert err.max() < 25.0, f"Moon from {e.start_utc:%Y-%m-%d}: {err.max():.1f}\" from ERFA's"
        assert dist.max() < 40e3, f"Moon distance from {e.start_utc:%Y-%m-%d}: {dist.max()/1e3:.1f} km off"
    rms = float(np.sqrt(np.mean(np.concatenate(all_err) ** 2)))
    assert rms < 6.0, f"Moon RMS {rms:.2f}\" against ERFA, expected near eraMoon98's 2.9\""


# --- the Earth rotation angle --------------------------------------------------------------------


@pytest.mark.parametrize("start", DATES)
def test_A0_is_the_gcrs_right_ascension_of_the_itrs_x_axis_as_erfa_c2t06a_gives_it(start):
    # With the same TT and UT1, eraC2t06a (IAU 2006/2000A, zero polar motion) and skyfield
    # agree to micro-arcseconds; 1 mas leaves room for skyfield's own nutation series.
    e = compute_ephemeris(start, 60.0, step_s=60.0)
    ts, _ = ephem_mod._skyfield()
    t0 = ts.from_datetime(e.start_utc)
    rc2t = erfa.c2t06a(t0.whole, t0.tt_fraction, t0.whole, t0.ut1_fraction, 0.0, 0.0)
    A0_erfa = math.atan2(rc2t[0, 1], rc2t[0, 0])
    assert 0.0 <= e.A0 < 2.0 * math.pi
    diff = abs(wrap(e.A0 - A0_erfa)) / ARCSEC
    assert diff < 1e-3, f"A0 at {start:%Y-%m-%d}: {diff:.2e}\" from eraC2t06a's Greenwich meridian"


@pytest.mark.parametrize("start", DATES)
def test_A0_is_the_earth_rotation_angle_not_gast_because_i_has_gcrs_axes(start):
    # The exact relation is A0 = atan2 of the ITRS x axis projected on the GCRS equator. As
    # angles: A0 = ERA - s + delta, |delta| <= d^2 / 4 (d the tilt of the true pole from the
    # GCRS z axis, the projection of the tilted equator), below 1" over 1990-2040; and
    # A0 - GAST = EO, the equation of the origins (-0.32 deg in 2025).
    e = compute_ephemeris(start, 60.0, step_s=60.0)
    ts, _ = ephem_mod._skyfield()
    t0 = ts.from_datetime(e.start_utc)
    tt1, tt2, ut1, ut2 = t0.whole, t0.tt_fraction, t0.whole, t0.ut1_fraction
    era = erfa.era00(ut1, ut2)
    s = erfa.s06a(tt1, tt2)
    eo = erfa.eo06a(tt1, tt2)
    gast = erfa.gst06a(ut1, ut2, tt1, tt2)
    d = math.acos(erfa.c2t06a(tt1, tt2, ut1, ut2, 0.0, 0.0)[2, 2])
    delta = abs(wrap(e.A0 - (era - s)))
    assert delta <= d * d / 4.0 + 1e-3 * ARCSEC, (
        f"A0 - (ERA - s) = {delta / ARCSEC:.3f}\" exceeds d^2/4 = {d * d / 4 / ARCSEC:.3f}\" "
        f"(pole tilt {d / DEG:.3f} deg) at {start:%Y-%m-%d}"
    )
    off = abs(wrap(e.A0 - gast - eo))
    assert off < 1.0 * ARCSEC, f"A0 - GAST differs from EO by {off / ARCSEC:.3f}\" at {start:%Y-%m-%d}"


def test_the_earth_rotation_model_follows_the_real_earth_over_a_day():
    # A(t) = A0 + OMEGA_IE t against the real ITRS x axis 24 h later: OMEGA_IE differs from the
    # ERA rate by 2.6 mas/day; the real axis also wanders by the changing d^2/4 (< 1"), and
    # UTC-UT1 drifts by ~1 ms/day (15 mas). 1" bounds all of it.
    start = dt.datetime(2025, 6, 1, tzinfo=UTC)
    e0 = compute_ephemeris(start, 60.0)
    e1 = compute_ephemeris(start + dt.timedelta(days=1), 60.0)
    diff = abs(wrap(e0.A0 + OMEGA_IE * 86400.0 - e1.A0))
    assert diff < 1.0 * ARCSEC, f"A0 + OMEGA_IE t is {diff / ARCSEC:.3f}\" off the real Earth after a day"


# --- interpolation --------------------------------------------------------------------------------


def test_interpolated_sun_and_moon_match_a_direct_computation_between_samples():
    coarse = compute_ephemeris(dt.datetime(2025, 3, 20, 12), 7200.0, step_s=60.0)
    fine = compute_ephemeris(dt.datetime(2025, 3, 20, 12), 7200.0, step_s=30.0)
    sun, moon = np.empty(3), np.empty(3)
    worst_sun = worst_moon = 0.0
    for k in range(1, fine.t_s.size - 1, 2):  # the midpoints of the coarse grid
        sun_moon_at(coarse.t_s, coarse.sun_i, coarse.moon_r_i, fine.t_s[k], sun, moon)
        worst_sun = max(worst_sun, angle_between(sun, fine.sun_i[k]))
        worst_moon = max(worst_moon, np.linalg.norm(moon - fine.moon_r_i[k]))
        assert abs(np.linalg.norm(sun) - 1.0) < 1e-15, "interpolated Sun not renormalised"
    assert worst_sun < 1e-4 * ARCSEC, f"Sun interpolation error {worst_sun / ARCSEC:.2e}\""
    assert worst_moon < 5.0, f"Moon interpolation error {worst_moon:.2f} m"


def test_interpolation_clamps_outside_the_table_and_hits_samples_exactly():
    e = compute_ephemeris(dt.datetime(2025, 1, 1), 600.0, step_s=60.0)
    assert e.t_s[0] == 0.0 and e.t_s[-1] >= 600.0 and np.all(np.diff(e.t_s) == 60.0)
    sun, moon = np.empty(3), np.empty(3)
    for t, k in [(-100.0, 0), (0.0, 0), (180.0, 3), (1e6, -1)]:
        sun_moon_at(e.t_s, e.sun_i, e.moon_r_i, t, sun, moon)
        assert np.allclose(sun, e.sun_i[k], atol=1e-15) and np.allclose(moon, e.moon_r_i[k], rtol=1e-15), (
            f"at t = {t} s expected sample {k}"
        )
        assert moon_fraction_at(e.t_s, e.moon_illuminated_fraction, t) == pytest.approx(
            e.moon_illuminated_fraction[k], abs=1e-15
        )
    assert not e.sun_i.flags.writeable, "the tables of a frozen Ephemeris must be read-only"


# --- geometry at a place --------------------------------------------------------------------------


def test_aircraft_position_is_the_wgs84_geodetic_point_rotated_by_C_e_i():
    lat, lon, h, A = 40.0 * DEG, 120.0 * DEG, 15_000.0, 59.03 * DEG
    r_e = erfa.gd2gc(1, lon, lat, h)  # ERFA's WGS-84 geodetic to geocentric
    expected = rotation.C_i_e(A).T @ r_e
    out = np.empty(3)
    aircraft_position_i(lat, lon, h, A, out)
    assert np.allclose(out, expected, atol=1e-6), f"r_i off by {np.linalg.norm(out - expected):.2e} m"


def test_topocentric_moon_differs_from_geocentric_by_the_parallax():
    e = compute_ephemeris(dt.datetime(2025, 3, 20, 0), 2 * 86400.0, step_s=600.0)
    lat, lon, h = 40.0 * DEG, 120.0 * DEG, 15_000.0
    r_ac, topo = np.empty(3), np.empty(3)
    parallax = []
    for k, t in enumerate(e.t_s):
        A = e.A0 + OMEGA_IE * t
        aircraft_position_i(lat, lon, h, A, r_ac)
        moon = e.moon_r_i[k]
        moon_direction_from(moon, r_ac, topo)
        p = angle_between(topo, moon)
        # The law of sines in the triangle Earth centre - aircraft - Moon: the side rho (the
        # aircraft's geocentric distance) faces the parallax p, the side d (the Moon's geocentric
        # distance) faces pi - z, z the topocentric zenith distance from the geocentric radius:
        # sin p = rho sin z / d.
        rho, d = np.linalg.norm(r_ac), np.linalg.norm(moon)
        z = angle_between(r_ac, topo)
        exact = math.asin(rho * math.sin(z) / d)
        assert abs(p - exact) < 1e-9, f"parallax {p / DEG:.6f} deg, law of sines {exact / DEG:.6f} deg"
        # the textbook form with the equatorial radius R_E: rho / R_E - 1 is 0.1 % at 40 deg, 15 km
        approx = math.asin(WGS84_A * math.sin(z) / d)
        assert abs(p - approx) < 0.005 * approx + 1e-9, f"parallax {p / DEG:.4f} vs ~{approx / DEG:.4f} deg"
        parallax.append(p)
    assert 0.85 * DEG < max(parallax) < 1.03 * DEG, f"largest parallax {max(parallax) / DEG:.3f} deg"


def test_sun_culminates_at_90_deg_minus_latitude_at_the_equinox():
    # March equinox 2024-03-20 03:06 UTC: the Sun's declination stays within 0.2 deg of zero
    # that day, so its highest elevation at latitude phi is 90 - |phi| (to 0.2 deg; the R3(A)
    # model's 0.14 deg pole tilt adds at most that much). It culminates due South north of the
    # equator and due North south of it.
    e = compute_ephemeris(dt.datetime(2024, 3, 19, 15, 6), 86400.0, step_s=60.0)
    A = e.A0 + OMEGA_IE * e.t_s
    for lat_deg, lon_deg in [(40.0, 120.0), (60.0, -75.0), (10.0, 0.0), (-35.0, 150.0)]:
        el, az = local_elevation_azimuth(e.sun_i, lat_deg * DEG, lon_deg * DEG, A)
        k = int(np.argmax(el))
        assert abs(el[k] / DEG - (90.0 - abs(lat_deg))) < 0.5, (
            f"Sun culminates at {el[k] / DEG:.3f} deg at latitude {lat_deg}, expected {90 - abs(lat_deg)}"
        )
        expected_az = 180.0 if lat_deg > 0 else 0.0
        assert abs(wrap(az[k] - expected_az * DEG)) < 1.0 * DEG, f"culmination azimuth {az[k] / DEG:.2f} deg"
        assert abs(np.min(el) / DEG + (90.0 - abs(lat_deg))) < 0.5, "lower culmination not at -(90 - |lat|)"


def test_sun_transits_greenwich_at_the_equation_of_time():
    # On 2024-03-20 the equation of time is -7.5 min (the almanac's solar noon at Greenwich is
    # 12:07:30 UTC, +-10 s). 1 min is 0.25 deg of Earth rotation.
    start = dt.datetime(2024, 3, 20, 11, 30)
    e = compute_ephemeris(start, 3600.0, step_s=10.0)
    _, az = local_elevation_azimuth(e.sun_i, 51.48 * DEG, 0.0, e.A0 + OMEGA_IE * e.t_s)
    k = int(np.argmax(az >= np.pi))  # first sample at or past due South
    t_transit = e.t_s[k - 1] + (np.pi - az[k - 1]) / (az[k] - az[k - 1]) * (e.t_s[k] - e.t_s[k - 1])
    noon = start + dt.timedelta(seconds=float(t_transit))
    expected = dt.datetime(2024, 3, 20, 12, 7, 30)
    assert abs((noon - expected).total_seconds()) < 60.0, f"Sun transits Greenwich at {noon:%H:%M:%S} UTC"


def test_local_elevation_azimuth_of_the_local_axes():
    lat, lon, A = 40.0 * DEG, 120.0 * DEG, 1.0
    C_n_i = rotation.transpose(rotation.C_e_n(lat, lon) @ rotation.C_i_e(A))
    up, north, east = C_n_i[:, 2], C_n_i[:, 1], C_n_i[:, 0]
    el, _ = local_elevation_azimuth(up, lat, lon, A)
    assert el == pytest.approx(math.pi / 2, abs=1e-12)
    el, az = local_elevation_azimuth(np.stack([north, east, -north]), lat, lon, A)
    assert np.allclose(el, 0.0, atol=1e-12) and np.allclose(az, [0.0, np.pi / 2, np.pi], atol=1e-12), (
        f"North, East, South at azimuths {az / DEG} deg"
    )
    assert np.all((0.0 <= az) & (az < 2.0 * np.pi)), "azimuth must lie in [0, 2 pi)"


# --- the Moon's phase ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "when, full",
    [
        (dt.datetime(2000, 1, 21, 4, 41), True),  # total lunar eclipse
        (dt.datetime(2024, 1, 25, 17, 54), True),
        (dt.datetime(2017, 8, 21, 18, 30), False),  # total solar eclipse
        (dt.datetime(2024, 4, 8, 18, 21), False),  # total solar eclipse
    ],
)
def test_moon_is_full_or_new_on_known_dates(when, full):
    f = compute_ephemeris(when, 60.0).moon_illuminated_fraction[0]
    if full:
        assert f > 0.99, f"Moon at the full moon of {when:%Y-%m-%d} is only {f:.4f} illuminated"
    else:
        assert f < 0.01, f"Moon at the new moon of {when:%Y-%m-%d} is {f:.4f} illuminated"


# --- arguments and loading ------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(start_utc="2025-01-01", duration_s=60.0), "start_utc"),
        (dict(start_utc=dt.datetime(1850, 1, 1), duration_s=60.0), "start_utc"),
        (dict(start_utc=dt.datetime(2060, 1, 1), duration_s=60.0), "start_utc"),
        (dict(start_utc=dt.datetime(2050, 12, 31), duration_s=2 * 86400.0), "duration_s"),
        (dict(start_utc=dt.datetime(2025, 1, 1), duration_s=0.0), "duration_s"),
        (dict(start_utc=dt.datetime(2025, 1, 1), duration_s=float("nan")), "duration_s"),
        (dict(start_utc=dt.datetime(2025, 1, 1), duration_s=60.0, step_s=-1.0), "step_s"),
        (dict(start_utc=dt.datetime(2025, 1, 1), duration_s=60.0, step_s=True), "step_s"),
        (dict(start_utc=dt.datetime(2025, 1, 1), duration_s=86400.0, step_s=1e-6), "step_s"),
    ],
)
def test_bad_arguments_name_themselves(kwargs, name):
    with pytest.raises(ValueError, match=name):
        compute_ephemeris(**kwargs)


def test_naive_start_means_utc_and_other_zones_are_converted():
    naive = compute_ephemeris(dt.datetime(2025, 3, 20, 12), 60.0)
    beijing = compute_ephemeris(dt.datetime(2025, 3, 20, 20, tzinfo=dt.timezone(dt.timedelta(hours=8))), 60.0)
    assert naive.start_utc == beijing.start_utc == dt.datetime(2025, 3, 20, 12, tzinfo=UTC)
    assert naive.start_utc.tzinfo == UTC
    assert naive.A0 == beijing.A0 and np.array_equal(naive.sun_i, beijing.sun_i)


def test_loading_is_cached_silent_and_offline():
    ephem_mod._skyfield.cache_clear()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the expired-finals2000A.all warning must not escape
        compute_ephemeris(dt.datetime(2025, 1, 1), 60.0)
    assert ephem_mod._skyfield() is ephem_mod._skyfield(), "DE421 must be loaded once per process"


def test_the_streamed_ephemeris_is_the_whole_table_bit_for_bit_and_pickles_small():
    """EphemerisStream (what an environment's flight holds) computes 6 h chunks as the flight
    reaches them; every window equals the whole table's samples, across chunk boundaries, and a
    pickled stream carries its grid, not its chunks."""
    start = dt.datetime(2026, 6, 21, 3, 0)
    whole = compute_ephemeris(start, 2 * 86400.0, step_s=60.0)
    stream = ephem_mod.EphemerisStream(start, 2 * 86400.0, step_s=60.0)
    assert stream.n_samples == whole.n_samples and stream.A0 == whole.A0
    for first, m in [(0, 8), (355, 10), (2870, 11), (1000, 1)]:
        for a, b in zip(stream.window(first, m), whole.window(first, m)):
            assert np.array_equal(a, b)
    assert len(stream._chunks) <= 2, "at most the chunk in use and the one before it are held"
    for t in (0.0, 21599.5, 86400.0, whole.duration_s):
        for a, b in zip(stream.at(t), whole.at(t)):
            assert np.array_equal(a, b)
    thawed = pickle.loads(pickle.dumps(stream))
    assert thawed._chunks == {} and len(pickle.dumps(stream)) < 2000
    for a, b in zip(thawed.window(700, 30), whole.window(700, 30)):
        assert np.array_equal(a, b)
    with pytest.raises(ValueError, match="outside the grid"):
        stream.window(whole.n_samples - 2, 5)
