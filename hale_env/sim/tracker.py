"""A gimballed narrow-field star tracker: its slews, what it may point at, and what it detects.

One telescope on an azimuth-elevation gimbal on top of the airframe looks at one star at a time,
picked from a short list of bright navigation stars (:func:`navigation_stars`). Each measurement
is the star's direction in b (centroid plus the gimbal's encoders), which the navigator takes as
its usual per-star attitude residual: two measurements across the line of sight, none about it.
This module is the sensor's physics; the flight state (pointing, slew target, time left) lives in
the flight layer. Numbers come from ``configs/sensors/tracker-*.yaml`` (:func:`load_tracker`),
each cited there. Angles in radians and times in seconds inside, degrees / arcseconds / mm at
the edges (the config fields say their units in their names).

Gimbal and frames
-----------------
The gimbal's azimuth ``A`` turns about +Z_b from +Y_b (forward) toward +X_b (right), as the
strapdown sensors' installation azimuth (:mod:`hale_env.sim.star_sensor`); its elevation ``E``
is measured from the X_b-Y_b plane toward +Z_b (up). The boresight in b is::

    d_b(A, E) = (cos E sin A, cos E cos A, sin E),   C_b_t = R1(E - 90 deg) R3(-A)         (1)

(row 3 of C_b_t is d_b). A direction is in the field of regard when its elevation is within
``elevation_limits_deg``, some azimuth A + 360 k is within ``azimuth_limits_deg`` (none: a slip
ring, any azimuth), and no ``airframe_mask`` sector holds it: a sector blocks the directions
whose azimuth lies on the arc from ``azimuth_from_deg`` to ``azimuth_to_deg`` (counted toward
+X_b) and whose elevation is below ``below_elevation_deg`` (the tail and engine behind a
top-mounted tracker, the wings beside it). The mask blocks the view, not the motion: a slew may
sweep through a masked sector (nothing is measured during a slew).

Slews (closed form)
-------------------
Each axis moves by the time-optimal profile under its rate limit w and acceleration limit a:
accelerate at a, coast at w, brake at a (bang-coast-bang), or, when the distance d is too short
to reach w, accelerate and brake (triangular). The time for a distance d::

    T(d) = 2 sqrt(d / a)          for d <= w^2 / a   (triangular)                           (2)
    T(d) = d / w + w / a          for d >  w^2 / a   (trapezoidal)

Both axes start together, each on its own profile; a leg ends when the slower axis arrives
(T_leg = max(T(|dA|), T(|dE|))), and the slew ends with ``settle_s`` of settling. Nothing is
measured while slewing or settling (:func:`tracker_phase`, :func:`measurements_completed`).
The azimuth goes the shortest way the limits allow: with a slip ring the shorter of the two ways
round; within limits, the nearest A + 360 k inside them (a target across a cable-wrap stop goes
the long way).

Exclusion along the slew
------------------------
The sun's and the moon's zones (:class:`~hale_env.sim.sensor_sky.ExclusionConfig`, the same
angles as the strapdown sensors', each only when its body is above the dip of the horizon) hold
for the boresight along the whole path, not only at its end. :func:`path_clear` tests a path by
samples close enough that the boresight, whose angular speed is at most sqrt(2) w (both axes
at full rate), moves by at most 2 ``PATH_MARGIN`` between two samples: every sample at least
``PATH_MARGIN`` (0.1 deg) outside a zone's angle means every point of the path is outside it.
(A slew that starts inside a zone, the sun having drifted onto a dwelling tracker, may leave it
by a path whose sampled angle from the body never decreases until it is out.) The sun and the
moon are held fixed in b during the slew: they move 0.004 deg/s against the stars, and the body
turns little in cruise (a turn at 0.75 deg/s moves them by that; a caller that slews while
turning should widen the zones accordingly).

When the direct path crosses a zone, :func:`plan_slew_kernel` goes round it: it tries, fastest
first, the paths of up to three legs, for each admissible azimuth way (shortest, and the long way
round where the limits allow): direct; elevation first then azimuth; azimuth first then
elevation; over the top (up to the upper elevation limit, across, down); under (down to the lower
limit, across, up). The first clear one is the slew (its time the sum of its legs, one settle at
the end); when none is clear the slew is *not allowed* (the caller masks it). This is a fixed
set, not a search: a path outside it may be clear when all of these are not.

Detection and noise
-------------------
Photometry is in the Johnson V band: a star of magnitude m gives (Hipparcos Hp taken as V, an
approximation of a few tenths of a magnitude for red stars)::

    S = F0 10^(-0.4 m) pi (D / 2)^2 eta QE            electrons per second                (3)

with F0 the band's zero-point photon flux, D the aperture, eta the optics' (and window's)
throughput and QE the detector's quantum efficiency. The sky in the boresight's direction comes
from the existing daytime sky model (:mod:`hale_env.sky.background`), which gives each direction
a limiting magnitude M through B / B_night = X_ref f(geometry), f = 1 at its calibration point
(15 km, sun 30 deg high, 90 deg from it, zenith distance 70 deg). Inverting its eq. (1) gives
f(geometry) = (10^((M_dark - M) / k) - 1) / X_ref exactly, the sky relative to that point; the
model's own scattering ingredients (Rayleigh plus its aerosol aureole, the path factor a(z), the
pressure column) fix it in absolute terms by single scattering of sunlight in the thin air above
the aircraft::

    L_ref / F_sun = tau_R(0) (P(h_ref) / P_0) p(theta_ref) a(z_ref) g(e_ref) / (4 pi)  per sr   (4)

tau_R(0) the sea-level Rayleigh optical depth in the band, F_sun the sun's flux (V = -26.76), so
the sky's surface brightness at the calibration point is mu_ref = 6.48 V mag / arcsec^2 (8.0 at
20 km toward the zenith, 60 deg from a sun 30 deg high). Light scattered back up from
the ground and clouds below is not in the model (it would brighten the sky by tens of percent,
a tenth of a magnitude or two off the limiting magnitude). The night sky's own glow
(``night_sky_mag_arcsec2``) is added. The sky and the dark current per pixel::

    B = F0 10^(-0.4 mu) Omega_px pi (D / 2)^2 eta QE,   Omega_px = (pixel scale)^2         (5)

The PSF is a Gaussian of ``psf_fwhm_px`` (sigma = FWHM / 2.3548, no finer than the diffraction
limit 1.03 lambda / D), centred on a pixel: ``n_eff = 1 / sum p_i^2`` over its pixel fractions
p_i (King 1983, PASP 95, 163: the noise-equivalent area of PSF-fitting photometry, 4 pi sigma^2
when well sampled) and the peak pixel's fraction p_0. The camera exposes each frame for
(auto-exposure on the star it has slewed to)::

    t_f = clip(fill Q / (B + D + p_0 S), t_min, t_max)                                      (6)

(Q the full well, ``well_fill_fraction`` of it for the brightest pixel); a star whose brightest
pixel overflows Q even at t_min is *saturated* and not measured. Over an integration T of
N = T / t_f frames (N real: a last partial frame's read noise counted pro rata, which keeps the
SNR continuous and monotone in T and in the star's flux), the CCD equation (Howell 2006,
Handbook of CCD Astronomy, 2nd ed., eq. 4.4, with n_pix = n_eff)::

    SNR(T) = S T / sqrt(S T + n_eff ((B + D) T + R^2 T / t_f))                             (7)

so SNR grows as sqrt(T) in every regime of a stack of frames; within one frame the read noise
term makes it grow as T where it dominates (:func:`ccd_snr`). Integration time rule: the tracker
integrates until the SNR reaches ``target_snr``, T = target^2 (S + n_eff V) / S^2 with
V = B + D + R^2 / t_f, at least one frame and at most ``max_integration_s``. A star is
*detected* when SNR(T_max) >= ``snr_threshold`` (and it is not saturated); its measurement then
comes every T seconds while the tracker dwells on it. Centroid noise per focal-plane axis, from
the Cramer-Rao bound of a Gaussian PSF in its photon-limited and background-limited limits
(Mendez, Silva and Lobos 2014, PASP 126, 798), summed::

    sigma_c^2 = sigma_psf^2 / (S T) + 8 pi sigma_psf^4 V T / (S T)^2       (pixels^2)      (8)

i.e. between 1 and sqrt(2) times sigma_psf / SNR; then a per-measurement systematic
``centroid_systematic_px`` (pixel-phase and calibration residuals) and the gimbal encoders'
``encoder_noise_arcsec`` are added in quadrature::

    sigma = sqrt((sigma_c^2 + sigma_sys^2) (pixel scale)^2 + sigma_enc^2)   per axis     (9)

(the azimuth encoder's error moves the line of sight by cos E times itself; taking it whole
keeps the noise isotropic about the line of sight, as the navigator's residual assumes, and
bounds it from above.)

Not modelled: the gimbal's installation misalignment and axis non-orthogonality (static biases),
the window's and the airflow's optical effects, the star's colour (a red filter buys contrast
by day), the stars other than the target inside the field, atmospheric refraction (a few
arcseconds to arcminutes, which the flight applies to the truth and the navigator corrects, as
for the strapdown sensors).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numba import njit
from pydantic import Field, field_validator, model_validator
from scipy.special import erf

from ..atmosphere import isa_pressure
from ..config import CONFIG_DIR, StrictModel, deep_merge, read_yaml_mapping
from ..rotation import R1, R3
from ..sky.background import SkyBackgroundConfig, _log10_twilight, _path, _phase
from ..sky.catalog import StarCatalog, load_catalog
from ..units import ARCSEC, DEG
from .sensor_sky import (SK_EXCLUDED, SK_IN_MOON, SK_IN_SUN, SK_LOW, SK_MAG, SK_SIZE, ExclusionConfig,
                         sensor_sky_kernel)
from .star_sensor import perturb_direction_kernel

TRACKER_PRESET_DIR = CONFIG_DIR / "sensors"
TRACKER_PREFIX = "tracker-"
ARCSEC2_PER_SR = (1.0 / ARCSEC) ** 2  # 4.25e10
FWHM_PER_SIGMA = 2.0 * math.sqrt(2.0 * math.log(2.0))  # 2.3548
AIRY_FWHM_PER_LAMBDA_D = 1.029  # the Airy disc's FWHM in lambda / D (Born & Wolf, Principles of Optics, 8.5.2)
PATH_MARGIN = 0.1 * DEG  # the path test's sampling margin (module docstring)
BOUND_DEPTH = 6  # the halvings of a leg path_clear's bound tries before it samples
MAX_PATH_POINTS = 4  # start, up to two waypoints, target

PHASE_SLEWING, PHASE_SETTLING, PHASE_TRACKING = 0, 1, 2


# --- configuration -----------------------------------------------------------------------------------


class PhotometricBandConfig(StrictModel):
    """The band the tracker sees the stars and the sky in; the defaults are Johnson V."""

    name: str = Field("V", min_length=1, max_length=16, description="the band's name (for messages)")
    zero_point_photons_m2_s: float = Field(
        8.8e9, gt=0.0, le=1e12,
        description="photons per m^2 per s of a magnitude-0 star over the band (V: Bessell et al. 1998, "
                    "f_lambda = 3.631e-9 erg/cm^2/s/A at 5448 A, 996 photons/cm^2/s/A, times 88 nm)")
    effective_wavelength_nm: float = Field(550.0, gt=100.0, le=20000.0,
                                           description="for the diffraction limit of the PSF")
    sun_magnitude: float = Field(-26.76, ge=-30.0, le=-20.0,
                                 description="the sun's apparent magnitude in the band (V: Willmer 2018)")
    rayleigh_optical_depth: float = Field(
        0.0973, gt=0.0, le=2.0,
        description="vertical Rayleigh optical depth of the whole atmosphere at sea level "
                    "(550 nm: Bodhaine et al. 1999)")
    night_sky_mag_arcsec2: float = Field(
        21.9, ge=10.0, le=30.0,
        description="the night sky's own surface brightness, mag/arcsec^2 (V at a dark site: Benn & Ellison 1998)")


class MaskSector(StrictModel):
    """A sector of the airframe that blocks the view: azimuths on the arc from ``azimuth_from_deg`` to
    ``azimuth_to_deg`` (counted from +Y_b toward +X_b), elevations below ``below_elevation_deg``."""

    what: str = Field("", max_length=64, description="what blocks (for messages and charts)")
    azimuth_from_deg: float = Field(ge=-360.0, le=360.0)
    azimuth_to_deg: float = Field(ge=-360.0, le=360.0)
    below_elevation_deg: float = Field(ge=-90.0, le=90.0)

    @model_validator(mode="after")
    def _arc(self):
        if self.azimuth_from_deg == self.azimuth_to_deg:
            raise ValueError("azimuth_from_deg and azimuth_to_deg are equal: an empty arc (give 0 and 360 for "
                             "all azimuths)")
        return self


def _ordered_pair(v, name: str, lo: float, hi: float) -> tuple[float, float]:
    a, b = v
    if not (lo <= a < b <= hi):
        raise ValueError(f"{name} must be [low, high] with {lo:g} <= low < high <= {hi:g}, got {list(v)}")
    return v


class TrackerConfig(StrictModel):
    """A gimballed narrow-field star tracker (module docstring); every field in its unit."""

    # optics
    aperture_mm: float = Field(gt=0.0, le=2000.0, description="clear aperture diameter")
    focal_length_mm: float = Field(gt=0.0, le=50000.0, description="effective focal length")
    field_of_view_deg: float = Field(gt=0.0, le=20.0, description="full width of the square field read out")
    throughput: float = Field(gt=0.0, le=1.0, description="optics, window and filter transmission in the band")
    psf_fwhm_px: float = Field(gt=0.0, le=50.0, description="FWHM of the (Gaussian) star image, pixels")
    # detector
    pixel_pitch_um: float = Field(gt=0.0, le=100.0)
    quantum_efficiency: float = Field(gt=0.0, le=1.0, description="in the band")
    read_noise_e: float = Field(ge=0.0, le=1000.0, description="per pixel per frame, electrons rms")
    dark_current_e_s: float = Field(ge=0.0, le=1e6, description="per pixel, electrons per second")
    full_well_e: float = Field(gt=0.0, le=1e8, description="per pixel")
    well_fill_fraction: float = Field(0.5, gt=0.0, le=1.0,
                                      description="auto-exposure: the brightest pixel's target fill of the well")
    min_frame_s: float = Field(gt=0.0, le=10.0, description="the shortest exposure of one frame")
    max_frame_s: float = Field(gt=0.0, le=10.0, description="the longest exposure of one frame")
    # detection and noise
    snr_threshold: float = Field(gt=0.0, le=1000.0, description="a star is detected when its SNR reaches this")
    target_snr: float = Field(gt=0.0, le=10000.0, description="the integration stops when the SNR reaches this")
    max_integration_s: float = Field(gt=0.0, le=600.0, description="the longest integration on one star")
    centroid_systematic_px: float = Field(0.0, ge=0.0, le=10.0,
                                          description="per-measurement centroid error beyond the photon noise")
    encoder_noise_arcsec: float = Field(ge=0.0, le=3600.0, description="1-sigma per gimbal axis")
    # gimbal
    slew_rate_deg_s: float = Field(gt=0.0, le=3600.0, description="rate limit of each axis")
    slew_accel_deg_s2: float = Field(gt=0.0, le=1e5, description="acceleration limit of each axis")
    settle_s: float = Field(ge=0.0, le=60.0, description="settling after a slew, before the first frame")
    azimuth_limits_deg: tuple[float, float] | None = Field(
        None, description="[low, high] gimbal azimuth (a cable wrap, up to two turns), or null for a slip ring")
    elevation_limits_deg: tuple[float, float] = Field((0.0, 90.0), description="[low, high] gimbal elevation")
    airframe_mask: tuple[MaskSector, ...] = Field((), description="sectors the airframe blocks")
    band: PhotometricBandConfig = Field(default_factory=PhotometricBandConfig)

    @field_validator("azimuth_limits_deg")
    @classmethod
    def _az_limits(cls, v):
        if v is None:
            return v
        _ordered_pair(v, "azimuth_limits_deg", -360.0, 360.0)
        if v[1] - v[0] > 720.0:
            raise ValueError(f"azimuth_limits_deg spans {v[1] - v[0]:g} deg, more than two turns")
        return v

    @field_validator("elevation_limits_deg")
    @classmethod
    def _el_limits(cls, v):
        return _ordered_pair(v, "elevation_limits_deg", -90.0, 90.0)

    @model_validator(mode="after")
    def _consistent(self):
        if self.max_frame_s < self.min_frame_s:
            raise ValueError(f"max_frame_s ({self.max_frame_s:g} s) is shorter than min_frame_s "
                             f"({self.min_frame_s:g} s)")
        if self.max_integration_s < self.max_frame_s:
            raise ValueError(f"max_integration_s ({self.max_integration_s:g} s) is shorter than one frame of "
                             f"max_frame_s ({self.max_frame_s:g} s)")
        if self.target_snr < self.snr_threshold:
            raise ValueError(f"target_snr ({self.target_snr:g}) is below snr_threshold ({self.snr_threshold:g}): "
                             "the integration would stop before the star counts as detected")
        diffraction = self.diffraction_fwhm_px
        if self.psf_fwhm_px < diffraction:
            raise ValueError(f"psf_fwhm_px ({self.psf_fwhm_px:g}) is finer than the diffraction limit of the "
                             f"aperture, {diffraction:.3g} px (1.03 lambda / D at "
                             f"{self.band.effective_wavelength_nm:g} nm)")
        return self

    @property
    def pixel_scale_arcsec(self) -> float:
        return self.pixel_pitch_um * 1e-3 / self.focal_length_mm / ARCSEC

    @property
    def diffraction_fwhm_px(self) -> float:
        lam_over_d = self.band.effective_wavelength_nm * 1e-9 / (self.aperture_mm * 1e-3)
        return AIRY_FWHM_PER_LAMBDA_D * lam_over_d / ARCSEC / self.pixel_scale_arcsec


def tracker_preset_names() -> list[str]:
    """The tracker presets of configs/sensors/ (file stems, ``tracker-*``)."""
    return sorted(p.stem for p in TRACKER_PRESET_DIR.glob(f"{TRACKER_PREFIX}*.yaml"))


def load_tracker(name_or_path: str | Path, **overrides: Any) -> TrackerConfig:
    """The tracker of ``configs/sensors/tracker-NAME.yaml`` (NAME with or without the ``tracker-``
    prefix) or of a YAML file's path, with nested or dotted overrides; a ConfigError naming the
    file and every bad key."""
    path = Path(name_or_path)
    if not (path.suffix in (".yaml", ".yml") and path.is_file()):
        stem = str(name_or_path)
        stem = stem if stem.startswith(TRACKER_PREFIX) else TRACKER_PREFIX + stem
        path = TRACKER_PRESET_DIR / f"{stem}.yaml"
        if not path.is_file():
            raise ValueError(f"unknown tracker preset {str(name_or_path)!r}; known presets: "
                             f"{', '.join(tracker_preset_names())}")
    data = read_yaml_mapping(path)
    if overrides:
        data = deep_merge(data, overrides)
    return TrackerConfig.from_dict(data, source=str(path) + (" with overrides" if overrides else ""))


# --- the parameter vector of the kernels --------------------------------------------------------------

(TP_SIGNAL0, TP_PIX_AREA, TP_PIX_RAD, TP_N_EFF, TP_PEAK, TP_SIGMA_PSF, TP_DARK, TP_READ2, TP_WELL, TP_FILL_WELL,
 TP_FRAME_MIN, TP_FRAME_MAX, TP_THRESHOLD, TP_TARGET, TP_T_MAX, TP_SYS_PX, TP_ENCODER, TP_SKY_REF, TP_SKY_NIGHT,
 TP_M_DARK, TP_K, TP_X_REF, TP_RATE, TP_ACCEL, TP_SETTLE, TP_AZ_LIMITED, TP_AZ_LO, TP_AZ_HI, TP_EL_LO,
 TP_EL_HI) = range(30)
TP_SIZE = 30


def psf_pixel_fractions(fwhm_px: float) -> tuple[float, float]:
    """(n_eff, p_0) of a Gaussian PSF of ``fwhm_px`` centred on a pixel: the effective number of
    pixels 1 / sum p_i^2 (King 1983) and the central pixel's fraction of the light."""
    sigma = fwhm_px / FWHM_PER_SIGMA
    half = int(math.ceil(8.0 * sigma)) + 1
    edges = (np.arange(-half, half + 2) - 0.5) / (math.sqrt(2.0) * sigma)
    q = 0.5 * np.diff(erf(edges))  # 1-D pixel fractions, k = -half .. half
    s2 = float(np.sum(q * q))
    return 1.0 / (s2 * s2), float(q[half] ** 2)


def reference_sky_flux(band: PhotometricBandConfig, sky: SkyBackgroundConfig) -> float:
    """The sky's surface brightness at the background model's calibration point, as the flux of
    magnitude-0 stars per arcsec^2 (10^(-0.4 mu_ref)), by eq. (4) of the module docstring."""
    s_ln = sky.twilight_slope_dex_per_deg * sky.twilight_width_deg
    g_ref = 10.0 ** _log10_twilight(sky.ref_sun_elevation_deg * DEG, s_ln, sky.twilight_knee_deg * DEG,
                                     sky.twilight_width_deg * DEG)
    p_ref = _phase(sky.ref_sun_angle_deg * DEG, sky.mie_weight, sky.hg_asymmetry)
    a_ref = _path(sky.ref_boresight_zenith_deg * DEG, sky.horizon_offset)
    column = float(isa_pressure(sky.ref_altitude_m) / isa_pressure(0.0))
    per_sr = band.rayleigh_optical_depth * column * p_ref * a_ref * g_ref / (4.0 * math.pi)
    return 10.0 ** (-0.4 * band.sun_magnitude) * per_sr / ARCSEC2_PER_SR


def tracker_params(cfg: TrackerConfig, sky: SkyBackgroundConfig | None = None) -> np.ndarray:
    """The float64 vector the kernels read (layout: the ``TP_*`` indices)."""
    sky = sky if sky is not None else SkyBackgroundConfig()
    p = np.zeros(TP_SIZE)
    area = math.pi * (0.5e-3 * cfg.aperture_mm) ** 2
    p[TP_SIGNAL0] = cfg.band.zero_point_photons_m2_s * area * cfg.throughput * cfg.quantum_efficiency
    scale = cfg.pixel_scale_arcsec
    p[TP_PIX_AREA] = scale * scale
    p[TP_PIX_RAD] = scale * ARCSEC
    p[TP_N_EFF], p[TP_PEAK] = psf_pixel_fractions(cfg.psf_fwhm_px)
    p[TP_SIGMA_PSF] = cfg.psf_fwhm_px / FWHM_PER_SIGMA
    p[TP_DARK] = cfg.dark_current_e_s
    p[TP_READ2] = cfg.read_noise_e ** 2
    p[TP_WELL] = cfg.full_well_e
    p[TP_FILL_WELL] = cfg.well_fill_fraction * cfg.full_well_e
    p[TP_FRAME_MIN] = cfg.min_frame_s
    p[TP_FRAME_MAX] = cfg.max_frame_s
    p[TP_THRESHOLD] = cfg.snr_threshold
    p[TP_TARGET] = cfg.target_snr
    p[TP_T_MAX] = cfg.max_integration_s
    p[TP_SYS_PX] = cfg.centroid_systematic_px
    p[TP_ENCODER] = cfg.encoder_noise_arcsec * ARCSEC
    p[TP_SKY_REF] = reference_sky_flux(cfg.band, sky)
    p[TP_SKY_NIGHT] = 10.0 ** (-0.4 * cfg.band.night_sky_mag_arcsec2)
    p[TP_M_DARK] = sky.m_dark
    p[TP_K] = sky.k_mag_per_dex
    p[TP_X_REF] = 10.0 ** ((sky.m_dark - sky.m_ref) / sky.k_mag_per_dex) - 1.0
    p[TP_RATE] = cfg.slew_rate_deg_s * DEG
    p[TP_ACCEL] = cfg.slew_accel_deg_s2 * DEG
    p[TP_SETTLE] = cfg.settle_s
    if cfg.azimuth_limits_deg is not None:
        p[TP_AZ_LIMITED] = 1.0
        p[TP_AZ_LO], p[TP_AZ_HI] = cfg.azimuth_limits_deg[0] * DEG, cfg.azimuth_limits_deg[1] * DEG
    p[TP_EL_LO], p[TP_EL_HI] = cfg.elevation_limits_deg[0] * DEG, cfg.elevation_limits_deg[1] * DEG
    return p


def mask_array(cfg: TrackerConfig) -> np.ndarray:
    """The airframe mask as (k, 3) rad: azimuth from, arc length (0, 2 pi], elevation below."""
    out = np.zeros((len(cfg.airframe_mask), 3))
    for j, s in enumerate(cfg.airframe_mask):
        start = math.fmod(s.azimuth_from_deg, 360.0) % 360.0
        length = (s.azimuth_to_deg - s.azimuth_from_deg) % 360.0 or 360.0
        out[j] = start * DEG, length * DEG, s.below_elevation_deg * DEG
    return out


# --- the slew profile -----------------------------------------------------------------------------------


@njit(cache=True)
def axis_time(d, w, a):
    """The time-optimal time to move one axis by |d| from rest to rest under rate w and
    acceleration a: 2 sqrt(|d| / a) (triangular) or |d| / w + w / a (trapezoidal), eq. (2)."""
    d = abs(d)
    if d * a <= w * w:
        return 2.0 * math.sqrt(d / a)
    return d / w + w / a


@njit(cache=True)
def axis_displacement(t, d, w, a):
    """How far the axis has moved, signed like d, t seconds into its profile (clamped to [0, d])."""
    s = 1.0 if d >= 0.0 else -1.0
    d = abs(d)
    if t <= 0.0:
        return 0.0
    T = axis_time(d, w, a)
    if t >= T:
        return s * d
    if d * a <= w * w:
        half = 0.5 * T
        if t <= half:
            return s * 0.5 * a * t * t
        r = T - t
        return s * (d - 0.5 * a * r * r)
    t1 = w / a
    if t <= t1:
        return s * 0.5 * a * t * t
    if t <= T - t1:
        return s * (w * t - 0.5 * w * t1)
    r = T - t
    return s * (d - 0.5 * a * r * r)


@njit(cache=True)
def slew_time(d_az, d_el, w, a):
    """One leg, both axes together: the slower axis's time."""
    return max(axis_time(d_az, w, a), axis_time(d_el, w, a))


@njit(cache=True)
def path_time(points, n, w, a):
    """The time of the path through points[0..n-1] (gimbal azimuth, elevation), leg by leg."""
    T = 0.0
    for k in range(n - 1):
        T += slew_time(points[k + 1, 0] - points[k, 0], points[k + 1, 1] - points[k, 1], w, a)
    return T


@njit(cache=True)
def path_point(points, n, t, w, a, out):
    """The gimbal angles at t seconds into the path (held at the end), into out[0:2]."""
    for k in range(n - 1):
        dA = points[k + 1, 0] - points[k, 0]
        dE = points[k + 1, 1] - points[k, 1]
        T = slew_time(dA, dE, w, a)
        if t < T or k == n - 2:
            out[0] = points[k, 0] + axis_displacement(t, dA, w, a)
            out[1] = points[k, 1] + axis_displacement(t, dE, w, a)
            return
        t -= T
    out[0] = points[0, 0]
    out[1] = points[0, 1]


@njit(cache=True, inline="always")
def boresight_b(az, el, out):
    """d_b(A, E), eq. (1), into out[0:3]."""
    ce = math.cos(el)
    out[0] = ce * math.sin(az)
    out[1] = ce * math.cos(az)
    out[2] = math.sin(el)


@njit(cache=True, inline="always")
def _angle(d, v):
    return math.acos(min(1.0, max(-1.0, d[0] * v[0] + d[1] * v[1] + d[2] * v[2])))


@njit(cache=True)
def _legs_clear_by_bound(points, n, w, a, sun_b, z_sun, moon_b, z_moon):
    """True when every point of the path lies farther than z_sun from sun_b and z_moon from moon_b
    (a negative z: no zone), proven without samples: along a stretch of a leg whose axes turn by dA
    and dE (each monotonically: an axis's profile never turns back) the boresight moves by at most
    L = |dE| + c |dA| of arc, c the largest cos(elevation) on it, so each of its points lies within
    L / 2 of one of its ends; a stretch whose two ends are farther out than L / 2 is clear, and one
    that is not is halved, BOUND_DEPTH times at most. False: not proven (the caller samples)."""
    d = np.empty(3)
    # a stack of stretches: (t0, t1, A0, E0, A1, E1, sun angle 0, 1, moon angle 0, 1, depth)
    stack = np.empty((2 * BOUND_DEPTH + 2, 11))
    for k in range(n - 1):
        A0, E0 = points[k, 0], points[k, 1]
        dA, dE = points[k + 1, 0] - A0, points[k + 1, 1] - E0
        T = slew_time(dA, dE, w, a)
        boresight_b(A0, E0, d)
        s0, m0 = _angle(d, sun_b), _angle(d, moon_b)
        boresight_b(points[k + 1, 0], points[k + 1, 1], d)
        s1, m1 = _angle(d, sun_b), _angle(d, moon_b)
        stack[0, 0], stack[0, 1], stack[0, 2], stack[0, 3] = 0.0, T, A0, E0
        stack[0, 4], stack[0, 5], stack[0, 6], stack[0, 7] = points[k + 1, 0], points[k + 1, 1], s0, s1
        stack[0, 8], stack[0, 9], stack[0, 10] = m0, m1, 0.0
        top = 1
        while top > 0:
            top -= 1
            t0, t1, a0, e0, a1, e1 = stack[top, 0], stack[top, 1], stack[top, 2], stack[top, 3], stack[top, 4], \
                stack[top, 5]
            sa, sb, ma, mb, depth = stack[top, 6], stack[top, 7], stack[top, 8], stack[top, 9], stack[top, 10]
            c_max = 1.0 if e0 * e1 <= 0.0 else math.cos(min(abs(e0), abs(e1)))
            half = 0.5 * (abs(e1 - e0) + c_max * abs(a1 - a0))
            if (z_sun < 0.0 or min(sa, sb) - half > z_sun) and (z_moon < 0.0 or min(ma, mb) - half > z_moon):
                continue
            if depth >= BOUND_DEPTH:
                return False
            tm = 0.5 * (t0 + t1)
            am, em = A0 + axis_displacement(tm, dA, w, a), E0 + axis_displacement(tm, dE, w, a)
            boresight_b(am, em, d)
            sm, mm = _angle(d, sun_b), _angle(d, moon_b)
            for row in ((t0, tm, a0, e0, am, em, sa, sm, ma, mm), (tm, t1, am, em, a1, e1, sm, sb, mm, mb)):
                for c in range(10):
                    stack[top, c] = row[c]
                stack[top, 10] = depth + 1.0
                top += 1
    return True


@njit(cache=True)
def path_clear(points, n, w, a, sun_b, cos_sun, moon_b, cos_moon):
    """True when no point of the path through points[0..n-1] comes within a zone: the sun's
    (cos of its exclusion angle ``cos_sun``; pass cos_sun > 1 for no sun) and the moon's, both
    unit vectors in b. Sampled so that the boresight moves at most 2 PATH_MARGIN between samples
    (module docstring); a path starting inside a zone must leave it without its sampled angle
    from the body ever decreasing."""
    g = np.empty(2)
    d = np.empty(3)
    # first a sufficient test that needs no samples (:func:`_legs_clear_by_bound`); what it cannot
    # prove clear, the samples decide
    z_sun = math.acos(min(cos_sun, 1.0)) + PATH_MARGIN if cos_sun <= 1.0 else -1.0
    z_moon = math.acos(min(cos_moon, 1.0)) + PATH_MARGIN if cos_moon <= 1.0 else -1.0
    if _legs_clear_by_bound(points, n, w, a, sun_b, z_sun, moon_b, z_moon):
        return True
    T = path_time(points, n, w, a)
    step = 2.0 * PATH_MARGIN / (math.sqrt(2.0) * w)
    m = int(math.ceil(T / step)) + 1
    if m < 2:
        m = 2
    # cos(zone + margin): a sample must be this far out; zones wider than 180 deg - margin cover all
    c_sun = math.cos(min(math.acos(min(cos_sun, 1.0)) + PATH_MARGIN, math.pi)) if cos_sun <= 1.0 else 2.0
    c_moon = math.cos(min(math.acos(min(cos_moon, 1.0)) + PATH_MARGIN, math.pi)) if cos_moon <= 1.0 else 2.0
    # a path that starts outside both zones is clear iff no sample is inside one: the same samples,
    # visited coarse to fine (every 64th, then 16th, 4th, each), find one inside soon when the
    # path crosses a zone; one that starts inside a zone is walked in order (the leaving rule)
    path_point(points, n, 0.0, w, a, g)
    boresight_b(g[0], g[1], d)
    if d[0] * sun_b[0] + d[1] * sun_b[1] + d[2] * sun_b[2] <= c_sun and \
            d[0] * moon_b[0] + d[1] * moon_b[1] + d[2] * moon_b[2] <= c_moon:
        stride = 64
        while stride >= 1:
            for k in range(0, m, stride):
                if stride < 64 and k % (4 * stride) == 0:
                    continue  # visited at the coarser stride
                path_point(points, n, T * k / (m - 1), w, a, g)
                boresight_b(g[0], g[1], d)
                if (d[0] * sun_b[0] + d[1] * sun_b[1] + d[2] * sun_b[2] > c_sun
                        or d[0] * moon_b[0] + d[1] * moon_b[1] + d[2] * moon_b[2] > c_moon):
                    return False
            stride //= 4
        return True
    leaving_sun = False
    leaving_moon = False
    last_sun = 2.0
    last_moon = 2.0
    for k in range(m):
        t = T * k / (m - 1)
        path_point(points, n, t, w, a, g)
        boresight_b(g[0], g[1], d)
        cs = d[0] * sun_b[0] + d[1] * sun_b[1] + d[2] * sun_b[2]
        cm = d[0] * moon_b[0] + d[1] * moon_b[1] + d[2] * moon_b[2]
        in_sun = cs > c_sun
        in_moon = cm > c_moon
        if k == 0:
            leaving_sun = in_sun
            leaving_moon = in_moon
        if in_sun:
            if not leaving_sun or cs > last_sun:
                return False
        else:
            leaving_sun = False
        if in_moon:
            if not leaving_moon or cm > last_moon:
                return False
        else:
            leaving_moon = False
        last_sun = cs
        last_moon = cm
    return True


@njit(cache=True, inline="always")
def _mod_2pi(x):
    """x wrapped to [0, 2 pi)."""
    two_pi = 2.0 * math.pi
    r = x - two_pi * math.floor(x / two_pi)
    return r if r < two_pi else 0.0


@njit(cache=True)
def azimuth_ways(az0, az_dir, p, out):
    """The admissible signed azimuth moves from gimbal azimuth az0 to the direction of azimuth
    az_dir, shortest first, into out[0:2]; returns how many (0, 1 or 2)."""
    two_pi = 2.0 * math.pi
    if p[TP_AZ_LIMITED] < 0.5:
        d = _mod_2pi(az_dir - az0)
        if d > math.pi:
            d -= two_pi
        out[0] = d
        out[1] = d - two_pi if d > 0.0 else d + two_pi
        return 2 if d != 0.0 else 1
    lo, hi = p[TP_AZ_LO], p[TP_AZ_HI]
    # the gimbal angles of the direction inside the limits (at most three for two turns), nearest first
    c = az_dir + two_pi * math.ceil((lo - az_dir) / two_pi)
    k = 0
    while c <= hi + 1e-12:
        d = c - az0
        if k < 2:
            out[k] = d
            k += 1
        elif abs(d) < abs(out[1]):
            out[1] = d
        if k == 2 and abs(out[1]) < abs(out[0]):
            out[0], out[1] = out[1], out[0]
        c += two_pi
    return k


@njit(cache=True)
def plan_slew_kernel(p, az0, el0, az_dir, el_t, sun_b, cos_sun, moon_b, cos_moon, points, work):
    """The fastest clear path (module docstring) from gimbal angles (az0, el0) to the direction
    (az_dir, el_t), into points[0..n-1] (MAX_PATH_POINTS rows); returns (n, slew time s), or
    (0, inf) when the target is outside the gimbal's limits or no path is clear (not allowed).
    work: a (2 * 5, MAX_PATH_POINTS, 2) scratch of candidate paths."""
    w, a = p[TP_RATE], p[TP_ACCEL]
    if el_t < p[TP_EL_LO] - 1e-12 or el_t > p[TP_EL_HI] + 1e-12:
        return 0, math.inf
    el_t = min(max(el_t, p[TP_EL_LO]), p[TP_EL_HI])
    ways = np.empty(2)
    n_ways = azimuth_ways(az0, az_dir, p, ways)
    lengths = np.zeros(work.shape[0], dtype=np.int64)
    times = np.full(work.shape[0], math.inf)
    c = 0
    for i in range(n_ways):
        az_t = az0 + ways[i]
        for pattern in range(5):
            P = work[c]
            P[0, 0], P[0, 1] = az0, el0
            if pattern == 0:  # direct
                m = 1
            elif pattern == 1:  # elevation first
                P[1, 0], P[1, 1] = az0, el_t
                m = 2
            elif pattern == 2:  # azimuth first
                P[1, 0], P[1, 1] = az_t, el0
                m = 2
            else:  # over the top, or under
                e = p[TP_EL_HI] if pattern == 3 else p[TP_EL_LO]
                P[1, 0], P[1, 1] = az0, e
                P[2, 0], P[2, 1] = az_t, e
                m = 3
            P[m, 0], P[m, 1] = az_t, el_t
            lengths[c] = m + 1
            times[c] = path_time(P, m + 1, w, a)
            c += 1
    order = np.argsort(times[:c], kind="mergesort")  # stable: ties go to the simpler path
    for j in range(c):
        i = order[j]
        if path_clear(work[i], lengths[i], w, a, sun_b, cos_sun, moon_b, cos_moon):
            for r in range(lengths[i]):
                points[r, 0] = work[i, r, 0]
                points[r, 1] = work[i, r, 1]
            return lengths[i], times[i]
    return 0, math.inf


@njit(cache=True)
def tracker_phase(t, slew_s, settle_s):
    """What the tracker does t seconds after a slew was commanded: PHASE_SLEWING, PHASE_SETTLING
    (no measurement in either) or PHASE_TRACKING (integrating on the star)."""
    if t < slew_s:
        return PHASE_SLEWING
    if t < slew_s + settle_s:
        return PHASE_SETTLING
    return PHASE_TRACKING


@njit(cache=True)
def measurements_completed(t, slew_s, settle_s, integration_s):
    """How many measurements of the target are complete t seconds after the slew was commanded:
    none while slewing and settling, then one per ``integration_s`` of tracking."""
    dwell = t - slew_s - settle_s
    if dwell < integration_s:
        return 0
    return int(math.floor(dwell / integration_s))


# --- field of regard ----------------------------------------------------------------------------------


@njit(cache=True)
def gimbal_angles(v_b):
    """(azimuth, elevation) of a unit direction in b (azimuth in (-pi, pi], 0 at the zenith)."""
    return math.atan2(v_b[0], v_b[1]), math.asin(min(1.0, max(-1.0, v_b[2])))


@njit(cache=True)
def in_field_of_regard(az, el, p, mask):
    """True when the direction (az, el) is within the gimbal's limits and no mask sector blocks it."""
    if el < p[TP_EL_LO] or el > p[TP_EL_HI]:
        return False
    two_pi = 2.0 * math.pi
    if p[TP_AZ_LIMITED] > 0.5:
        first = az + two_pi * math.ceil((p[TP_AZ_LO] - az) / two_pi)
        if first > p[TP_AZ_HI]:
            return False
    for j in range(mask.shape[0]):
        if el < mask[j, 2]:
            if _mod_2pi(az - mask[j, 0]) <= mask[j, 1]:
                return False
    return True


# --- detection and noise -------------------------------------------------------------------------------


@njit(cache=True)
def ccd_snr(signal_e, sky_e_px, dark_e_px, read_noise_e, n_pix, n_frames):
    """The CCD equation (Howell 2006, eq. 4.4): S / sqrt(S + n_pix (B + D + n_frames R^2)), with S
    the star's electrons, B and D the sky's and the dark current's per pixel over the whole
    integration and R the read noise of each of n_frames frames."""
    return signal_e / math.sqrt(signal_e + n_pix * (sky_e_px + dark_e_px + n_frames * read_noise_e * read_noise_e))


@njit(cache=True)
def sky_flux_from_model_mag(M, p):
    """The sky's surface brightness (flux of magnitude-0 stars per arcsec^2) in a direction where the
    background model gives the limiting magnitude M (module docstring, eq. 4), plus the night sky."""
    ratio = math.expm1(math.log(10.0) * (p[TP_M_DARK] - M) / p[TP_K])
    if ratio < 0.0:
        ratio = 0.0
    return p[TP_SKY_REF] * ratio / p[TP_X_REF] + p[TP_SKY_NIGHT]


# columns of star_measurement_kernel's output
SM_SNR, SM_INTEGRATION, SM_FRAME, SM_SIGMA, SM_DETECTED, SM_SATURATED, SM_SIGNAL, SM_SKY = range(8)
SM_SIZE = 8


@njit(cache=True)
def star_measurement_kernel(mag, sky_flux, p, out):
    """One star of magnitude ``mag`` against a sky of ``sky_flux`` (:func:`sky_flux_from_model_mag`):
    into out[SM_*]: the SNR at the chosen integration, the integration (s), the frame exposure (s),
    the measurement's 1-sigma per axis (rad), detected (1/0), saturated (1/0), the star's and the
    sky's electrons per second (eqs. 3-9 of the module docstring)."""
    S = p[TP_SIGNAL0] * 10.0 ** (-0.4 * mag)
    B = p[TP_SIGNAL0] * sky_flux * p[TP_PIX_AREA]
    D = p[TP_DARK]
    peak = B + D + p[TP_PEAK] * S
    t_f = p[TP_FILL_WELL] / peak
    saturated = peak * p[TP_FRAME_MIN] > p[TP_WELL]
    t_f = min(max(t_f, p[TP_FRAME_MIN]), p[TP_FRAME_MAX])
    V = B + D + p[TP_READ2] / t_f  # per-pixel variance per second of integration
    n_eff = p[TP_N_EFF]
    target = p[TP_TARGET]
    T = target * target * (S + n_eff * V) / (S * S)
    T = min(max(T, t_f), p[TP_T_MAX])
    snr = S * math.sqrt(T) / math.sqrt(S + n_eff * V)
    thr = p[TP_THRESHOLD]
    detected = (not saturated) and S * S * p[TP_T_MAX] >= thr * thr * (S + n_eff * V)
    sig = p[TP_SIGMA_PSF]
    ST = S * T
    var_c = sig * sig / ST + 8.0 * math.pi * sig ** 4 * V * T / (ST * ST) + p[TP_SYS_PX] * p[TP_SYS_PX]
    px = p[TP_PIX_RAD]
    out[SM_SNR] = snr
    out[SM_INTEGRATION] = T
    out[SM_FRAME] = t_f
    out[SM_SIGMA] = math.sqrt(var_c * px * px + p[TP_ENCODER] * p[TP_ENCODER])
    out[SM_DETECTED] = 1.0 if detected else 0.0
    out[SM_SATURATED] = 1.0 if saturated else 0.0
    out[SM_SIGNAL] = S
    out[SM_SKY] = B


@njit(cache=True)
def _measure_all(mags, fluxes, p, out):
    for j in range(mags.shape[0]):
        star_measurement_kernel(mags[j], fluxes[j], p, out[j])


@njit(cache=True)
def _regard_all(v_b, p, mask, az, el, ok):
    for j in range(v_b.shape[0]):
        az[j], el[j] = gimbal_angles(v_b[j])
        ok[j] = in_field_of_regard(az[j], el[j], p, mask)


# --- navigation stars --------------------------------------------------------------------------------

NAVIGATION_STARS: tuple[tuple[str, int], ...] = (
    ("Alpheratz", 677), ("Ankaa", 2081), ("Schedar", 3179), ("Diphda", 3419), ("Achernar", 7588),
    ("Hamal", 9884), ("Acamar", 13847), ("Menkar", 14135), ("Mirfak", 15863), ("Aldebaran", 21421),
    ("Rigel", 24436), ("Capella", 24608), ("Bellatrix", 25336), ("Elnath", 25428), ("Alnilam", 26311),
    ("Betelgeuse", 27989), ("Canopus", 30438), ("Sirius", 32349), ("Adhara", 33579), ("Procyon", 37279),
    ("Pollux", 37826), ("Avior", 41037), ("Suhail", 44816), ("Miaplacidus", 45238), ("Alphard", 46390),
    ("Regulus", 49669), ("Dubhe", 54061), ("Denebola", 57632), ("Gienah", 59803), ("Acrux", 60718),
    ("Gacrux", 61084), ("Alioth", 62956), ("Spica", 65474), ("Alkaid", 67301), ("Hadar", 68702),
    ("Menkent", 68933), ("Arcturus", 69673), ("Rigil Kentaurus", 71683), ("Zubenelgenubi", 72622),
    ("Kochab", 72607), ("Alphecca", 76267), ("Antares", 80763), ("Atria", 82273), ("Sabik", 84012),
    ("Shaula", 85927), ("Rasalhague", 86032), ("Eltanin", 87833), ("Kaus Australis", 90185), ("Vega", 91262),
    ("Nunki", 92855), ("Altair", 97649), ("Peacock", 100751), ("Deneb", 102098), ("Enif", 107315),
    ("Al Na'ir", 109268), ("Fomalhaut", 113368), ("Markab", 113963), ("Polaris", 11767),
)
"""The 57 selected stars of the Nautical Almanac (HM Nautical Almanac Office and US Naval
Observatory, *The Nautical Almanac*, the star tables; numbered 1-57 in this order) and Polaris,
by Hipparcos number: the short list an astro-inertial tracker chooses from."""


class NavigationStars(NamedTuple):
    names: tuple[str, ...]
    hip: np.ndarray  # (n,)
    u: np.ndarray  # (n, 3) unit directions in i at the catalogue's epoch
    mag: np.ndarray  # (n,) Hp


def navigation_stars(catalog: StarCatalog | None = None, epoch_jyear: float = 2025.0) -> NavigationStars:
    """The navigation stars (:data:`NAVIGATION_STARS`) from the Hipparcos-2 catalogue, in the list's
    order. A ValueError names any the catalogue lacks (cut too bright)."""
    catalog = catalog if catalog is not None else load_catalog(epoch_jyear=epoch_jyear, mag_limit=4.0)
    row = {int(h): i for i, h in enumerate(catalog.hip)}
    missing = [name for name, h in NAVIGATION_STARS if h not in row]
    if missing:
        raise ValueError(f"the catalogue (cut at Hp {catalog.mag_limit:g}) lacks the navigation stars {missing}")
    idx = np.array([row[h] for _, h in NAVIGATION_STARS])
    return NavigationStars(tuple(n for n, _ in NAVIGATION_STARS), catalog.hip[idx].copy(), catalog.u[idx].copy(),
                           catalog.mag[idx].copy())


# --- the Python face ---------------------------------------------------------------------------------


class SlewPlan(NamedTuple):
    """A slew: allowed, the gimbal path (n, 2) rad (start, waypoints, target), the slew's and the
    settle's time (s). Not allowed: an empty path and infinite times."""

    allowed: bool
    points: np.ndarray
    slew_s: float
    settle_s: float

    @property
    def total_s(self) -> float:
        return self.slew_s + self.settle_s


class CandidateView(NamedTuple):
    """What the tracker would do with each candidate star (arrays over the candidates)."""

    az: np.ndarray  # gimbal azimuth of the star, rad
    el: np.ndarray  # gimbal elevation, rad
    in_regard: np.ndarray  # within the gimbal limits and not behind the airframe
    in_sun: np.ndarray
    in_moon: np.ndarray
    low: np.ndarray  # below the minimum elevation above the local horizon
    sky_mag_arcsec2: np.ndarray  # the sky's surface brightness in the star's direction
    snr: np.ndarray
    integration_s: np.ndarray
    sigma_arcsec: np.ndarray
    saturated: np.ndarray
    detected: np.ndarray  # in regard, in no zone, not saturated, SNR >= threshold


class Tracker:
    """One gimballed tracker: its config, the kernels' parameters, the exclusion zones and the sky
    model it sees by.

    Parameters
    ----------
    config : TrackerConfig
    exclusion : ExclusionConfig, optional (the strapdown sensors' zones: sun 30, moon 10, horizon 10 deg)
    sky : SkyBackgroundConfig, optional (the daytime sky model)
    """

    def __init__(self, config: TrackerConfig, exclusion: ExclusionConfig | None = None,
                 sky: SkyBackgroundConfig | None = None):
        from ..sky.background import params as background_params

        self.config = config
        self.exclusion = exclusion if exclusion is not None else ExclusionConfig()
        self.sky = sky if sky is not None else SkyBackgroundConfig()
        self.params = tracker_params(config, self.sky)
        self.mask = mask_array(config)
        self.excl_params = self.exclusion.params()
        self.bg_params = background_params(self.sky)
        self._work = np.zeros((10, MAX_PATH_POINTS, 2))

    # the gimbal

    def installation(self, az: float, el: float) -> np.ndarray:
        """C_b_t at gimbal angles (az, el) rad (eq. 1): row 3 is the boresight in b."""
        return R1(el - 0.5 * math.pi) @ R3(-az)

    def plan_slew(self, az0: float, el0: float, target_b, sun_b=None, moon_b=None) -> SlewPlan:
        """The slew from gimbal angles (az0, el0) rad to the unit direction ``target_b`` (in b): the
        fastest clear path of the module docstring, or not allowed. ``sun_b``/``moon_b``: the
        directions in b of a sun / moon whose zone holds (above the horizon dip), else None."""
        v = np.asarray(target_b, dtype=float)
        az_t, el_t = gimbal_angles(v / np.linalg.norm(v))
        sun, cs = self._zone(sun_b, self.exclusion.exclusion_sun_deg)
        moon, cm = self._zone(moon_b, self.exclusion.exclusion_moon_deg)
        points = np.empty((MAX_PATH_POINTS, 2))
        n, T = plan_slew_kernel(self.params, float(az0), float(el0), az_t, el_t, sun, cs, moon, cm, points, self._work)
        if n == 0:
            return SlewPlan(False, np.empty((0, 2)), math.inf, math.inf)
        return SlewPlan(True, points[:n].copy(), float(T), self.config.settle_s)

    @staticmethod
    def _zone(direction, angle_deg):
        if direction is None:
            return np.zeros(3), 2.0
        v = np.asarray(direction, dtype=float)
        return v / np.linalg.norm(v), math.cos(angle_deg * DEG)

    def path_angles(self, plan: SlewPlan, t) -> np.ndarray:
        """The gimbal angles (..., 2) rad at times t (s) into the slew (held at the target after it)."""
        t = np.asarray(t, dtype=float)
        out = np.empty(t.shape + (2,))
        flat, res = t.ravel(), out.reshape(-1, 2)
        for k in range(flat.size):
            path_point(plan.points, plan.points.shape[0], float(flat[k]), self.params[TP_RATE], self.params[TP_ACCEL],
                       res[k])
        return out

    def path_boresight(self, plan: SlewPlan, t) -> np.ndarray:
        """The boresight in b (..., 3) at times t into the slew (for checks and the sky chart)."""
        g = self.path_angles(plan, t)
        az, el = g[..., 0], g[..., 1]
        return np.stack([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)], axis=-1)

    # the sky and the stars

    def view(self, C_i_b, zeta_i, sun_i, moon_dir_i, moon_fraction: float, h: float, u_i, mag) -> CandidateView:
        """Each candidate star (unit directions u_i (n, 3) in i, magnitudes mag (n,)) at the attitude
        C_i_b, the zenith zeta_i (unit, in i), the sun's direction sun_i and the moon's topocentric
        moon_dir_i (zero vectors for none), its illuminated fraction and the altitude h (m): field of
        regard, the exclusion zones (:func:`~hale_env.sim.sensor_sky.sensor_sky_kernel`, the
        strapdown sensors' own), the sky there (the background model), SNR, integration, noise and
        detection."""
        C_i_b = np.asarray(C_i_b, dtype=float)
        if C_i_b.shape != (3, 3) or not np.all(np.isfinite(C_i_b)):
            raise ValueError(f"C_i_b must be a finite 3x3 matrix, got shape {C_i_b.shape}")
        u = np.ascontiguousarray(np.atleast_2d(np.asarray(u_i, dtype=float)))
        mags = np.ascontiguousarray(np.atleast_1d(np.asarray(mag, dtype=float)))
        n = u.shape[0]
        if u.shape != (n, 3) or mags.shape != (n,):
            raise ValueError(f"u_i must be (n, 3) and mag (n,), got {u.shape} and {mags.shape}")
        v_b = np.ascontiguousarray(u @ C_i_b.T)
        az, el, ok = np.empty(n), np.empty(n), np.empty(n, dtype=np.bool_)
        _regard_all(v_b, self.params, self.mask, az, el, ok)
        C_i_s = np.zeros((n, 3, 3))
        C_i_s[:, 2, :] = u  # the kernel reads only the boresight row
        sky = np.empty((n, SK_SIZE))
        sensor_sky_kernel(C_i_s, np.ascontiguousarray(zeta_i, dtype=float), np.ascontiguousarray(sun_i, dtype=float),
                          np.ascontiguousarray(moon_dir_i, dtype=float), float(moon_fraction), float(h), True,
                          np.full(n, np.inf), self.bg_params, self.excl_params, sky)
        flux = np.array([sky_flux_from_model_mag(M, self.params) for M in sky[:, SK_MAG]])
        meas = np.empty((n, SM_SIZE))
        _measure_all(mags, flux, self.params, meas)
        excluded = sky[:, SK_EXCLUDED] > 0.5
        detected = ok & ~excluded & (meas[:, SM_DETECTED] > 0.5)
        return CandidateView(az, el, ok, sky[:, SK_IN_SUN] > 0.5, sky[:, SK_IN_MOON] > 0.5, sky[:, SK_LOW] > 0.5,
                             -2.5 * np.log10(flux), meas[:, SM_SNR], meas[:, SM_INTEGRATION],
                             meas[:, SM_SIGMA] / ARCSEC, meas[:, SM_SATURATED] > 0.5, detected)

    def measure(self, mag, sky_mag_arcsec2) -> np.ndarray:
        """:func:`star_measurement_kernel` for stars of magnitudes ``mag`` against skies of
        ``sky_mag_arcsec2`` (broadcast together): an array (..., SM_SIZE)."""
        m, mu = np.broadcast_arrays(np.asarray(mag, dtype=float), np.asarray(sky_mag_arcsec2, dtype=float))
        out = np.empty(m.shape + (SM_SIZE,))
        _measure_all(np.ascontiguousarray(m).ravel(), np.ascontiguousarray(10.0 ** (-0.4 * mu)).ravel(), self.params,
                     out.reshape(-1, SM_SIZE))
        return out

    def limiting_magnitude(self, sky_mag_arcsec2: float) -> float:
        """The faintest magnitude detected against a sky of ``sky_mag_arcsec2`` (SNR at the longest
        integration equal to the threshold), by bisection on the monotone SNR (to 1e-10 mag)."""
        def detected(m):
            return self.measure(m, sky_mag_arcsec2)[SM_DETECTED] > 0.5

        hi = 30.0
        if detected(hi):
            raise ValueError(f"a star of magnitude {hi:g} is detected against this sky: no threshold within reach")
        lo = hi - 0.5
        while not detected(lo):  # the faint side is monotone: step brighter until detected
            lo -= 0.5
            if lo < -10.0:
                raise ValueError("no star brighter than magnitude -10 is detected against this sky "
                                 "(saturated, or the SNR threshold is beyond reach)")
        hi = lo + 0.5
        while hi - lo > 1e-10:
            mid = 0.5 * (lo + hi)
            if detected(mid):
                lo = mid
            else:
                hi = mid
        return lo

    def measure_direction(self, v_true_b, sigma_rad: float, rng: np.random.Generator) -> np.ndarray:
        """The measured direction in b: the true unit direction turned by N(0, sigma^2) about each of
        two axes across it (two normals drawn from rng; nothing about the line of sight)."""
        v = np.ascontiguousarray(v_true_b, dtype=float)
        out = np.empty(3)
        n1, n2 = rng.standard_normal(2)
        perturb_direction_kernel(v, float(n1), float(n2), float(sigma_rad), out)
        return out


__all__ = [
    "TrackerConfig", "MaskSector", "PhotometricBandConfig", "Tracker", "SlewPlan", "CandidateView",
    "NavigationStars", "NAVIGATION_STARS", "navigation_stars", "load_tracker", "tracker_preset_names",
    "tracker_params", "mask_array", "psf_pixel_fractions", "reference_sky_flux", "axis_time", "axis_displacement",
    "slew_time", "path_time", "path_point", "path_clear", "plan_slew_kernel", "azimuth_ways", "tracker_phase",
    "measurements_completed", "gimbal_angles", "in_field_of_regard", "ccd_snr", "sky_flux_from_model_mag",
    "star_measurement_kernel", "boresight_b", "PHASE_SLEWING", "PHASE_SETTLING", "PHASE_TRACKING",
    "PATH_MARGIN", "MAX_PATH_POINTS", "TP_SIZE", "SM_SNR", "SM_INTEGRATION", "SM_FRAME", "SM_SIGMA",
    "SM_DETECTED", "SM_SATURATED", "SM_SIGNAL", "SM_SKY", "SM_SIZE",
]
