"""The sky background, and the limiting magnitude it leaves each star sensor.

Model
-----
A star sensor detects a star when its signal stands out of the noise of the background in its
pixels; with the background ``B`` dominating that noise, S/N ~ F / sqrt(B), so the faintest
detectable flux grows as sqrt(B) and the limiting magnitude falls by ``k = 1.25`` per decade of
background. ``B_night`` is the sensor's own noise floor at night, where the paper's M = 8.0
holds; the sky adds ``B``::

    M = M_dark - k log10(1 + B / B_night)                                             (1)

    B / B_night = X_ref (P(h) / P(h_ref)) (a(z) / a(z_ref))
                  [ g(e_sun) p(theta_sun) + r_moon phi(f) g(e_moon) p(theta_moon) ]
                  / (g(e_ref) p(theta_ref))                                            (2)

Every factor is a standard single-scattering ingredient:

* ``P(h) / P(h_ref)``, ISA pressure (``atmosphere.isa_pressure``): the sky's brightness is
  proportional to the column of air above the aircraft, which is optically thin at 12-20 km
  (Rayleigh optical depth 0.015 at 550 nm above 15 km).
* ``a(z) = 1 / (cos z + c_h)``: the path through that air along the boresight, at zenith
  distance z; ``c_h`` caps the growth at the horizon (``a(90 deg) / a(0) = (1 + c_h) / c_h``,
  26 for c_h = 0.04: the Chapman grazing air mass above 15 km is ~40, and extinction along it,
  optical depth ~0.5, takes away part of the gain). For z beyond 90 deg (the sky between the
  horizon and the dip, 3.9 deg at 15 km, or the Earth) the horizon value is kept.
* ``log10 g(e) = -s w ln(1 + exp((e_knee - e) / w))``, the twilight factor in the source's
  elevation e: a softplus, smooth (C-infinity), saturating at g = 1 by day and falling
  ``s`` decades per degree once the source is well below ``e_knee``. The knee sits near the
  dip of the horizon seen from altitude (-3.9 deg at 15 km), where the air above the aircraft
  starts to enter the Earth's shadow.
* ``p(theta) = 0.75 (1 + max(cos theta, 0)^2) + w_mie HG(theta; g_HG)``, the phase function in
  the angle theta between the boresight and the source: Rayleigh scattering plus an aerosol
  aureole, Henyey-Greenstein ``HG = (1 - g^2) / (1 + g^2 - 2 g cos theta)^1.5``. Rayleigh's
  backward rise (its value at 180 deg is twice that at 90 deg) is dropped: the sky is held at
  its 90 deg level beyond 90 deg, so that M increases monotonically with the angle from the
  Sun (pointing further from the Sun never costs stars, which a policy can rely on). That
  drop is C1 (the derivative of cos^2 is zero at 90 deg) and understates the anti-solar sky by
  at most a factor of 2 in B (0.38 mag where the sky dominates).
* The Moon: the same factors at its own elevation and angle, times ``r_moon``, the full
  Moon's brightness relative to the Sun's (V = -12.74 against -26.74: 2.5e-6), and
  ``phi(f) = 10^(-0.4 (c1 alpha + c4 alpha^4))``, the lunar phase law of Krisciunas & Schaefer
  (1991, PASP 103, 1033), alpha = acos(2 f - 1) the phase angle in degrees from the
  illuminated fraction f. The moonlit sky is 14 magnitudes below the sunlit one, so the term is
  tiny (about 1e-4 mag at night for a full Moon 20 deg from the boresight); glare from the
  Moon itself is the exclusion zone's business, not the background's.
* ``X_ref = 10^((M_dark - M_ref) / k) - 1`` is solved from the calibration point: at
  h_ref = 15 km, the Sun e_ref = 30 deg high, the boresight theta_ref = 90 deg from it at
  z_ref = 70 deg (the sensors' installation angle alpha_s), M = M_ref = 6.5, the lowest M of the
  paper's 24 h run; so (1) gives exactly 6.5 there.

Calibrated values (the defaults of ``SkyBackgroundConfig``): M_dark = 8.0, k = 1.25,
M_ref = 6.5 so X_ref = 14.8489; s = 0.45 dex/deg, e_knee = -4 deg, w = 2 deg; w_mie = 0.5,
g_HG = 0.7; c_h = 0.04; r_moon = 2.5e-6, c1 = 0.026 mag/deg, c4 = 4e-9 mag/deg^4.

Consequences, all tested: at the reference geometry M = 6.63 at sunset (e = 0), 7.18 at the
knee, 7.63 at -6 deg, 7.99 at -10 deg; once the Sun is below -18 deg (and the Moon down)
M = 8.0 to within 1e-3 for every boresight and Sun angle at 12-20 km (the worst, the horizon
under the Sun at 12 km, is 7.6e-4 below; s = 0.45 rather than a ground-level ~0.4 dex/deg is
what makes this hold everywhere). By day at 15 km: 5.9 at 30 deg from the Sun (the exclusion
edge), 6.8 at the zenith, 5.3 on the horizon 90 deg from the Sun.

The kernel takes the pressure ratio from a table of ln(P(h) / P(h_ref)) every 100 m from 0 to
25 km, built by ``params`` from ``atmosphere.isa_pressure``; ln P is exactly linear in h above
the tropopause (a node at 11 km) and within 3e-6 of it below, so the table reproduces the ISA
without a second copy of its formula.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numba import njit
from pydantic import Field, ValidationInfo, field_validator

from ..atmosphere import ISA_H_MAX_M, ISA_H_MIN_M, isa_pressure
from ..config import StrictModel
from ..units import DEG


class SkyBackgroundConfig(StrictModel):
    """Coefficients of the sky-background model (module docstring, eqs. 1-2)."""

    m_dark: float = Field(
        8.0, ge=0.0, le=20.0, description="limiting magnitude with a dark sky (paper: 8.0)"
    )
    m_ref: float = Field(
        6.5, ge=0.0, le=20.0, description="limiting magnitude at the calibration point (paper's lowest: 6.5)"
    )
    k_mag_per_dex: float = Field(
        1.25, gt=0.0, le=5.0, description="magnitudes lost per decade of background (1.25: S/N ~ F/sqrt(B))"
    )
    ref_sun_elevation_deg: float = Field(30.0, ge=0.0, le=90.0, description="calibration: Sun elevation")
    ref_sun_angle_deg: float = Field(
        90.0, gt=0.0, le=180.0, description="calibration: boresight-Sun angle"
    )
    ref_altitude_m: float = Field(
        15_000.0, ge=ISA_H_MIN_M, le=ISA_H_MAX_M, description="calibration: altitude"
    )
    ref_boresight_zenith_deg: float = Field(
        70.0, ge=0.0, le=90.0, description="calibration: boresight zenith distance"
    )
    twilight_slope_dex_per_deg: float = Field(
        0.45, gt=0.0, le=2.0, description="fall of the sky in deep twilight, decades per degree"
    )
    twilight_knee_deg: float = Field(
        -4.0, ge=-18.0, le=10.0, description="source elevation where the twilight fall begins"
    )
    twilight_width_deg: float = Field(2.0, gt=0.0, le=10.0, description="width of the twilight knee")
    mie_weight: float = Field(
        0.5, ge=0.0, le=10.0, description="aerosol (Henyey-Greenstein) weight beside Rayleigh"
    )
    hg_asymmetry: float = Field(
        0.7, ge=0.0, le=0.95, description="Henyey-Greenstein asymmetry g of the aureole"
    )
    horizon_offset: float = Field(0.04, gt=0.0, le=1.0, description="c_h of a(z) = 1/(cos z + c_h)")
    moon_to_sun_brightness: float = Field(
        2.5e-6, ge=0.0, le=1e-3, description="full Moon / Sun brightness (V -12.74 vs -26.74)"
    )
    moon_phase_mag_per_deg: float = Field(
        0.026, ge=0.0, le=1.0, description="lunar phase law, linear term (Krisciunas & Schaefer 1991)"
    )
    moon_phase_mag_per_deg4: float = Field(
        4e-9, ge=0.0, le=1e-6, description="lunar phase law, quartic term"
    )

    @field_validator("m_ref")
    @classmethod
    def _ref_brighter_than_dark(cls, v: float, info: ValidationInfo) -> float:
        m_dark = info.data.get("m_dark")
        if m_dark is not None and not v < m_dark:
            raise ValueError(f"must be below m_dark = {m_dark} (the calibration point is a bright sky)")
        return v


# --- the parameter vector for numba ---------------------------------------------------------------

(
    _M_DARK, _K, _X_REF, _S_LN, _KNEE, _WIDTH, _LOG10_G_REF, _MIE, _HG_G, _P_REF, _C_H, _A_REF,
    _R_MOON, _PHASE_C1, _PHASE_C4, _H_STEP, _N_TABLE,
) = range(17)
_TABLE = 17  # ln(P(h) / P(h_ref)) at h = 0, 100, ..., 25 000 m
_TABLE_STEP_M = 100.0


@njit(cache=True)
def _log10_twilight(e, s_ln, knee, width):
    """log10 g(e) = -s w ln(1 + exp((knee - e) / w)), written as s_ln = s w (decades), overflow-safe."""
    x = (knee - e) / width
    if x > 30.0:
        sp = x + math.log1p(math.exp(-x))
    else:
        sp = math.log1p(math.exp(x))
    return -s_ln * sp


@njit(cache=True)
def _phase(theta, mie, g):
    """p(theta): Rayleigh held flat beyond 90 deg, plus a Henyey-Greenstein aureole."""
    c = math.cos(theta)
    cp = c if c > 0.0 else 0.0
    return 0.75 * (1.0 + cp * cp) + mie * (1.0 - g * g) / (1.0 + g * g - 2.0 * g * c) ** 1.5


@njit(cache=True)
def _path(z, c_h):
    """a(z) = 1 / (cos z + c_h), z clamped to [0, 90 deg]."""
    c = math.cos(z)
    return 1.0 / ((c if c > 0.0 else 0.0) + c_h)


def params(config: SkyBackgroundConfig | None = None) -> np.ndarray:
    """The float64 vector that ``limiting_magnitude_kernel`` reads (layout: the ``_*`` indices)."""
    c = config if config is not None else SkyBackgroundConfig()
    s_ln = c.twilight_slope_dex_per_deg * c.twilight_width_deg  # dex (degree units cancel)
    knee, width = c.twilight_knee_deg * DEG, c.twilight_width_deg * DEG
    h_nodes = np.arange(0.0, ISA_H_MAX_M + 0.5 * _TABLE_STEP_M, _TABLE_STEP_M)
    log_p = np.log(isa_pressure(h_nodes) / isa_pressure(c.ref_altitude_m))
    head = np.empty(_TABLE)
    head[_M_DARK] = c.m_dark
    head[_K] = c.k_mag_per_dex
    head[_X_REF] = 10.0 ** ((c.m_dark - c.m_ref) / c.k_mag_per_dex) - 1.0
    head[_S_LN] = s_ln
    head[_KNEE] = knee
    head[_WIDTH] = width
    head[_LOG10_G_REF] = _log10_twilight(c.ref_sun_elevation_deg * DEG, s_ln, knee, width)
    head[_MIE] = c.mie_weight
    head[_HG_G] = c.hg_asymmetry
    head[_P_REF] = _phase(c.ref_sun_angle_deg * DEG, c.mie_weight, c.hg_asymmetry)
    head[_C_H] = c.horizon_offset
    head[_A_REF] = _path(c.ref_boresight_zenith_deg * DEG, c.horizon_offset)
    head[_R_MOON] = c.moon_to_sun_brightness
    head[_PHASE_C1] = c.moon_phase_mag_per_deg
    head[_PHASE_C4] = c.moon_phase_mag_per_deg4
    head[_H_STEP] = _TABLE_STEP_M
    head[_N_TABLE] = log_p.size
    return np.concatenate([head, log_p])


@njit(cache=True)
def _log_pressure_ratio(h, p):
    """ln(P(h) / P(h_ref)) by linear interpolation in the table (h clamped to 0-25 km)."""
    n = int(p[_N_TABLE])
    x = h / p[_H_STEP]
    if x <= 0.0:
        return p[_TABLE]
    if x >= n - 1:
        return p[_TABLE + n - 1]
    k = int(x)
    w = x - k
    return (1.0 - w) * p[_TABLE + k] + w * p[_TABLE + k + 1]


@njit(cache=True)
def limiting_magnitude_kernel(sun_elevation, sun_angle, moon_elevation, moon_angle, moon_fraction,
                              h, boresight_zenith, params):
    """The limiting magnitude M of a sensor (eqs. 1-2 of the module docstring).

    Angles in radians: the Sun's and Moon's elevations, their angles from the boresight, the
    boresight's zenith distance; moon_fraction the Moon's illuminated fraction; h in m.
    """
    p = params
    log10_g_ref = p[_LOG10_G_REF]
    sky = 10.0 ** (_log10_twilight(sun_elevation, p[_S_LN], p[_KNEE], p[_WIDTH]) - log10_g_ref) * (
        _phase(sun_angle, p[_MIE], p[_HG_G])
    )
    if p[_R_MOON] > 0.0 and moon_fraction > 0.0:
        f = min(moon_fraction, 1.0)
        alpha_deg = math.acos(max(-1.0, min(1.0, 2.0 * f - 1.0))) / (math.pi / 180.0)
        phase_law = 10.0 ** (-0.4 * (p[_PHASE_C1] * alpha_deg + p[_PHASE_C4] * alpha_deg**4))
        sky += p[_R_MOON] * phase_law * 10.0 ** (
            _log10_twilight(moon_elevation, p[_S_LN], p[_KNEE], p[_WIDTH]) - log10_g_ref
        ) * _phase(moon_angle, p[_MIE], p[_HG_G])
    ratio = p[_X_REF] * sky / p[_P_REF] * math.exp(_log_pressure_ratio(h, p)) * (
        _path(boresight_zenith, p[_C_H]) / p[_A_REF]
    )
    return p[_M_DARK] - p[_K] * math.log10(1.0 + ratio)


@njit(cache=True)
def _map_kernel(e_s, th_s, e_m, th_m, f, h, z, params, out):
    for k in range(out.size):
        out[k] = limiting_magnitude_kernel(e_s[k], th_s[k], e_m[k], th_m[k], f[k], h[k], z[k], params)


# --- numpy API --------------------------------------------------------------------------------


_HALF_PI = 0.5 * math.pi
_RANGES = {  # argument: (low, high, unit)
    "sun_elevation": (-_HALF_PI, _HALF_PI, "rad"),
    "sun_angle": (0.0, math.pi, "rad"),
    "moon_elevation": (-_HALF_PI, _HALF_PI, "rad"),
    "moon_angle": (0.0, math.pi, "rad"),
    "moon_fraction": (0.0, 1.0, ""),
    "h": (ISA_H_MIN_M, ISA_H_MAX_M, "m"),
    "boresight_zenith": (0.0, math.pi, "rad"),
}
_ANGLE_SLACK = 1e-9  # rounding in an arccos or arcsin may step just past a bound


def limiting_magnitude(sun_elevation, sun_angle, moon_elevation, moon_angle, moon_fraction, h,
                       boresight_zenith, config: SkyBackgroundConfig | None = None):
    """Array version of ``limiting_magnitude_kernel``: the arguments broadcast together.

    Raises ValueError naming the first argument outside its range (angles in radians, h in m).
    Returns a float or an array of the broadcast shape.
    """
    args = dict(sun_elevation=sun_elevation, sun_angle=sun_angle, moon_elevation=moon_elevation,
                moon_angle=moon_angle, moon_fraction=moon_fraction, h=h, boresight_zenith=boresight_zenith)
    arrays = {}
    for name, value in args.items():
        a = np.asarray(value, dtype=float)
        lo, hi, unit = _RANGES[name]
        slack = 0.0 if name in ("h", "moon_fraction") else _ANGLE_SLACK
        bad = ~((a >= lo - slack) & (a <= hi + slack))
        if np.any(bad):
            first = a[bad].flat[0] if a.ndim else float(a)
            raise ValueError(f"{name} = {first!r} is outside [{lo:g}, {hi:g}] {unit}".rstrip())
        arrays[name] = a
    b = np.broadcast_arrays(*arrays.values())
    flat = [np.ascontiguousarray(x).ravel() for x in b]
    out = np.empty(b[0].size)
    _map_kernel(*flat, params(config), out)
    return out.reshape(b[0].shape)[()]


def boresight_sun_angle(boresight_elevation, boresight_azimuth, sun_elevation, sun_azimuth):
    """The angle between two directions given by elevation and azimuth (rad), e.g. a boresight
    and the Sun: cos theta = sin e1 sin e2 + cos e1 cos e2 cos(az1 - az2)."""
    c = np.sin(boresight_elevation) * np.sin(sun_elevation) + np.cos(boresight_elevation) * np.cos(
        sun_elevation
    ) * np.cos(np.asarray(boresight_azimuth) - sun_azimuth)
    return np.arccos(np.clip(c, -1.0, 1.0))[()]


def plot_background(path, config: SkyBackgroundConfig | None = None) -> Path:
    """Write a PNG of the model: (a) M against Sun elevation, (b) M on the sky for the Sun 30 deg
    high, (c) M against altitude. Returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    no_moon = dict(moon_elevation=-_HALF_PI, moon_angle=math.pi, moon_fraction=0.0)
    fig = plt.figure(figsize=(15, 4.8))

    ax = fig.add_subplot(1, 3, 1)
    e = np.linspace(-25.0, 60.0, 400)
    for theta in (30.0, 60.0, 90.0, 120.0, 180.0):
        M = limiting_magnitude(e * DEG, theta * DEG, h=15e3, boresight_zenith=70 * DEG,
                               config=config, **no_moon)
        ax.plot(e, M, label=f"{theta:.0f} deg from the Sun")
    ax.axvspan(-18, 0, color="0.9", zorder=0)
    ax.set(xlabel="Sun elevation (deg)", ylabel="limiting magnitude M",
           title="(a) 15 km, boresight zenith distance 70 deg")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)

    ax = fig.add_subplot(1, 3, 2, projection="polar")
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)
    az = np.linspace(0.0, 2 * np.pi, 181)
    z = np.linspace(0.0, 90.0, 91)
    AZ, Z = np.meshgrid(az, z)
    sun_el, sun_az = 30.0 * DEG, np.pi
    theta = boresight_sun_angle(_HALF_PI - Z * DEG, AZ, sun_el, sun_az)
    M = limiting_magnitude(sun_el, theta, h=15e3, boresight_zenith=Z * DEG, config=config, **no_moon)
    mesh = ax.pcolormesh(AZ, Z, M, shading="auto", cmap="viridis")
    ax.plot([sun_az], [60.0], marker="*", color="orange", markersize=14)
    ax.set_rmax(90.0)
    ax.set_title("(b) M on the sky, Sun 30 deg high (star), 15 km\nazimuth from N, radius = zenith distance")
    fig.colorbar(mesh, ax=ax, pad=0.1, shrink=0.8, label="M")

    ax = fig.add_subplot(1, 3, 3)
    hh = np.linspace(12e3, 20e3, 100)
    for theta in (30.0, 90.0, 180.0):
        M = limiting_magnitude(30 * DEG, theta * DEG, h=hh, boresight_zenith=70 * DEG,
                               config=config, **no_moon)
        ax.plot(hh / 1e3, M, label=f"{theta:.0f} deg from the Sun")
    ax.set(xlabel="altitude (km)", ylabel="limiting magnitude M",
           title="(c) Sun 30 deg high, zenith distance 70 deg")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)

    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


__all__ = [
    "SkyBackgroundConfig", "params", "limiting_magnitude_kernel", "limiting_magnitude",
    "boresight_sun_angle", "plot_background",
]
