"""The sky-background model: its calibration, its shape, its Moon term and its contract."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hale_env.atmosphere import isa_pressure
from hale_env.config import ConfigError
from hale_env.sky.background import (
    SkyBackgroundConfig,
    boresight_sun_angle,
    limiting_magnitude,
    limiting_magnitude_kernel,
    params,
    plot_background,
)
from hale_env.units import DEG

NO_MOON = dict(moon_elevation=-90 * DEG, moon_angle=180 * DEG, moon_fraction=0.0)


def M_of(sun_el_deg, sun_angle_deg, h=15e3, z_deg=70.0, config=None, **moon):
    kw = {**NO_MOON, **moon}
    return limiting_magnitude(sun_el_deg * DEG, sun_angle_deg * DEG, h=h, boresight_zenith=z_deg * DEG,
                              config=config, **kw)


def reference_M(e_s, th_s, e_m, th_m, f, h, z, c: SkyBackgroundConfig):
    """The module docstring's eqs. 1-2, written afresh in numpy with the ISA pressure itself."""
    def log10_g(e):
        return -c.twilight_slope_dex_per_deg * c.twilight_width_deg * np.logaddexp(
            0.0, (c.twilight_knee_deg - e / DEG) / c.twilight_width_deg)

    def phase(th):
        g = c.hg_asymmetry
        return 0.75 * (1 + np.maximum(np.cos(th), 0) ** 2) + c.mie_weight * (1 - g * g) / (
            1 + g * g - 2 * g * np.cos(th)) ** 1.5

    def path(zz):
        return 1.0 / (np.maximum(np.cos(zz), 0.0) + c.horizon_offset)

    x_ref = 10 ** ((c.m_dark - c.m_ref) / c.k_mag_per_dex) - 1
    ref = 10 ** log10_g(c.ref_sun_elevation_deg * DEG) * phase(c.ref_sun_angle_deg * DEG)
    alpha = np.arccos(2 * f - 1) / DEG
    moon = c.moon_to_sun_brightness * 10 ** (-0.4 * (c.moon_phase_mag_per_deg * alpha
                                                     + c.moon_phase_mag_per_deg4 * alpha**4))
    sky = 10 ** log10_g(e_s) * phase(th_s) + moon * 10 ** log10_g(e_m) * phase(th_m)
    ratio = x_ref * sky / ref * isa_pressure(h) / isa_pressure(c.ref_altitude_m) * path(z) / path(
        c.ref_boresight_zenith_deg * DEG)
    return c.m_dark - c.k_mag_per_dex * np.log10(1 + ratio)


# --- calibration ----------------------------------------------------------------------------------


def test_daytime_calibration_point_gives_the_papers_lowest_M_exactly():
    # 15 km, Sun 30 deg high, boresight 90 deg from it at zenith distance 70 deg
    M = M_of(30.0, 90.0, h=15e3, z_deg=70.0)
    assert M == pytest.approx(6.5, abs=1e-12), f"M at the calibration point is {M!r}, not 6.5"


def test_night_sky_gives_the_papers_M_8_for_every_pointing_in_the_flight_envelope():
    # Sun below -18 deg, no Moon: every Sun angle, every boresight zenith distance, 12-20 km
    e = np.array([-18.0, -25.0, -45.0, -90.0])[:, None, None, None]
    th = np.linspace(0.0, 180.0, 61)[None, :, None, None]
    z = np.linspace(0.0, 180.0, 61)[None, None, :, None]
    h = np.array([12e3, 15e3, 20e3])[None, None, None, :]
    M = M_of(e, th, h=h, z_deg=z)
    worst = float(np.max(np.abs(M - 8.0)))
    assert worst < 1e-3, f"night M departs from 8.0 by {worst:.2e} (worst pointing)"
    assert np.all(M <= 8.0), "a sky can only lower M below the dark-sky 8.0"


def test_calibration_follows_the_config():
    c = SkyBackgroundConfig(m_dark=7.5, m_ref=6.0, ref_boresight_zenith_deg=60.0)
    assert M_of(30.0, 90.0, z_deg=60.0, config=c) == pytest.approx(6.0, abs=1e-12)
    assert M_of(-30.0, 90.0, config=c) == pytest.approx(7.5, abs=1e-3)


# --- shape ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("sun_angle_deg, z_deg", [(90.0, 70.0), (30.0, 85.0), (150.0, 20.0)])
def test_M_is_smooth_through_twilight(sun_angle_deg, z_deg):
    # dM/de from finite differences on -20..+2 deg. Between neighbours a continuous M changes
    # by O(step) and a C1 one's derivative by O(step): halving the step halves both largest
    # changes, where a jump in M, or a kink, would not shrink.
    def largest_changes(step):
        e = np.arange(-20.0, 2.0 + step / 2, step)
        M = M_of(e, sun_angle_deg, z_deg=z_deg)
        D = np.diff(M) / step
        return float(np.max(np.abs(np.diff(M)))), float(np.max(np.abs(np.diff(D)))), float(np.max(np.abs(D)))

    dM_big, dD_big, _ = largest_changes(0.02)
    dM_small, dD_small, D_max = largest_changes(0.01)
    assert dM_small < 0.6 * dM_big, f"M changes by {dM_small:.2e} at 0.01 deg vs {dM_big:.2e} at 0.02: a jump"
    assert dD_small < 0.6 * dD_big, f"dM/de changes by {dD_small:.2e} at 0.01 deg vs {dD_big:.2e}: not C1"
    # the slope is bounded by k s = 0.5625 mag/deg (where the sky dominates)
    assert 0.1 < D_max < 1.25 * 0.45 + 1e-6, f"steepest twilight slope {D_max:.3f} mag/deg"


def test_M_falls_as_the_sun_rises_and_rises_with_the_angle_from_the_sun():
    e = np.linspace(-20.0, 60.0, 161)
    for th in (10.0, 45.0, 90.0, 180.0):
        assert np.all(np.diff(M_of(e, th)) < 0), f"M not falling with the Sun's elevation at {th} deg"
    th = np.linspace(0.0, 180.0, 181)
    for e_s, z, h in [(30.0, 70.0, 15e3), (5.0, 30.0, 12e3), (-5.0, 89.0, 20e3), (60.0, 0.0, 15e3)]:
        M = M_of(e_s, th, h=h, z_deg=z)
        assert np.all(np.diff(M) > 0), f"M not increasing with the Sun angle at e={e_s}, z={z}, h={h}"
    assert M_of(30.0, 30.0) < 6.0 < 6.5 < M_of(30.0, 180.0), "the aureole near the Sun should cost stars"


def test_M_rises_with_altitude_and_falls_toward_the_horizon():
    h = np.linspace(0.0, 25e3, 251)
    for th in (30.0, 90.0, 180.0):
        assert np.all(np.diff(M_of(30.0, th, h=h)) > 0), f"M not increasing with altitude at {th} deg"
    z = np.linspace(0.0, 90.0, 91)
    assert np.all(np.diff(M_of(30.0, 90.0, z_deg=z)) < 0), "M not falling toward the horizon"
    # beyond the horizon (toward the dip) the horizon value holds
    assert M_of(30.0, 90.0, z_deg=93.0) == pytest.approx(M_of(30.0, 90.0, z_deg=90.0), abs=1e-12)


# --- the Moon ---------------------------------------------------------------------------------------


def test_the_moon_lowers_M_only_a_little_and_only_when_it_is_up():
    full_near = dict(moon_elevation=40 * DEG, moon_angle=20 * DEG, moon_fraction=1.0)
    dark = M_of(-30.0, 90.0)
    lit = M_of(-30.0, 90.0, **full_near)
    assert 0.0 < dark - lit < 0.01, f"a full Moon 20 deg away lowers the night M by {dark - lit:.2e}"
    set_moon = M_of(-30.0, 90.0, **{**full_near, "moon_elevation": -20 * DEG})
    assert dark - set_moon < 1e-9, f"a set Moon still lowers M by {dark - set_moon:.2e}"
    assert M_of(-30.0, 90.0, **{**full_near, "moon_fraction": 0.0}) == dark, "a new Moon must add nothing"
    f = np.linspace(0.0, 1.0, 21)
    M = M_of(-30.0, 90.0, **{**full_near, "moon_fraction": f})
    assert np.all(np.diff(M) < 0), "a fuller Moon must brighten the sky"
    th = np.linspace(5.0, 180.0, 36)
    assert np.all(np.diff(M_of(-30.0, 90.0, **{**full_near, "moon_angle": th * DEG})) > 0)
    day = M_of(30.0, 90.0) - M_of(30.0, 90.0, **full_near)
    assert 0.0 <= day < 1e-4, f"by day the Moon lowers M by {day:.2e}"


# --- contract ---------------------------------------------------------------------------------------


def test_kernel_equals_the_numpy_wrapper_and_the_documented_formula():
    rng = np.random.default_rng(7)
    n = 400
    args = dict(
        sun_elevation=rng.uniform(-90, 90, n) * DEG, sun_angle=rng.uniform(0, 180, n) * DEG,
        moon_elevation=rng.uniform(-90, 90, n) * DEG, moon_angle=rng.uniform(0, 180, n) * DEG,
        moon_fraction=rng.uniform(0, 1, n), h=rng.uniform(0, 25e3, n),
        boresight_zenith=rng.uniform(0, 180, n) * DEG,
    )
    c = SkyBackgroundConfig(moon_to_sun_brightness=1e-3)  # a bright Moon, so its term shows
    p = params(c)
    wrapped = limiting_magnitude(**args, config=c)
    kernel = np.array([limiting_magnitude_kernel(*(a[k] for a in args.values()), p) for k in range(n)])
    assert np.array_equal(wrapped, kernel), "the wrapper and the scalar kernel disagree"
    ref = reference_M(*args.values(), c)
    high = args["h"] >= 11e3  # ln P is exactly linear in h above the tropopause
    assert np.max(np.abs(wrapped - ref)[high]) < 1e-10, "kernel departs from eqs. 1-2 above 11 km"
    assert np.max(np.abs(wrapped - ref)) < 1e-5, "kernel's pressure table departs from the ISA"


def test_wrapper_broadcasts_and_returns_a_float_for_scalars():
    M = M_of(np.linspace(-10, 10, 5)[:, None], np.array([30.0, 90.0, 150.0]), z_deg=70.0)
    assert M.shape == (5, 3)
    assert isinstance(M_of(30.0, 90.0), float)
    assert boresight_sun_angle(0.0, 0.0, 0.0, math.pi / 2) == pytest.approx(math.pi / 2)


@pytest.mark.parametrize(
    "field, value",
    [("m_dark", -1.0), ("hg_asymmetry", 1.2), ("twilight_width_deg", 0.0), ("horizon_offset", -0.1),
     ("ref_altitude_m", 30e3), ("m_ref", 8.5), ("twilight_slope_dex_per_deg", "steep")],
)
def test_bad_config_values_name_their_field(field, value):
    with pytest.raises(ConfigError, match=field):
        SkyBackgroundConfig.from_dict({field: value})


def test_unknown_config_key_is_an_error():
    with pytest.raises(ConfigError, match="twilight_knee"):
        SkyBackgroundConfig.from_dict({"twilight_knee": -4.0})


@pytest.mark.parametrize("name, value", [("sun_angle", 4.0), ("h", 30e3), ("moon_fraction", 1.5),
                                         ("sun_elevation", float("nan")), ("boresight_zenith", -0.1)])
def test_bad_arguments_name_themselves(name, value):
    args = dict(sun_elevation=0.5, sun_angle=1.0, moon_elevation=-1.0, moon_angle=2.0, moon_fraction=0.5,
                h=15e3, boresight_zenith=1.0)
    args[name] = value
    with pytest.raises(ValueError, match=name):
        limiting_magnitude(**args)


def test_plot_background_writes_a_png(tmp_path):
    out = plot_background(tmp_path / "background.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000
