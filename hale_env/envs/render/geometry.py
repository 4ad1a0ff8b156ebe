"""The geometry of the sky chart: the azimuthal equidistant projection of the local horizon
frame, the true outlines of the sensors' square fields, small circles and exclusion regions."""

from __future__ import annotations

import math

import numpy as np

from matplotlib.path import Path

from hale_env.units import DEG

SENSOR_NAMES = ("I", "II", "III")

#: Colours (hex) used by the renderer; tests and docs refer to them by key.
COLORS = {
    "sky": "#0c1930",
    "horizon": "#c9d2e3",
    "ring": "#2c3e60",
    "min_elevation": "#8fa3c7",
    "active": "#2fd27a",  # on and clear
    "excluded": "#ff3b30",  # inside a sun / moon / horizon exclusion zone (on or off)
    "off": "#8d939e",  # off and clear
    "sun": "#ffc400",
    "moon": "#d9e1ee",
    "star": "#ffffff",
    "excluded_bg": "#4a1420",
    "error": "#1f3f8f",
    "cost": "#c0392b",
    # identity colours of the sensors in the history panels
    "I": "#1f77b4",
    "II": "#ff7f0e",
    "III": "#9467bd",
}

_HALF_PI = 0.5 * math.pi


# ----------------------------------------------------------------------------------------------
# Geometry
# ----------------------------------------------------------------------------------------------


def _enu(az, el):
    """Unit vectors (..., 3) in ENU from azimuth (from North toward East) and elevation."""
    az = np.asarray(az, dtype=float)
    el = np.asarray(el, dtype=float)
    ce = np.cos(el)
    return np.stack([ce * np.sin(az), ce * np.cos(az), np.sin(el)], axis=-1)


def _az_el(v):
    """Azimuth (0..2pi) and elevation of ENU vectors (..., 3) (need not be unit)."""
    v = np.asarray(v, dtype=float)
    norm = np.linalg.norm(v, axis=-1)
    az = np.mod(np.arctan2(v[..., 0], v[..., 1]), 2.0 * math.pi)
    el = np.arcsin(np.clip(v[..., 2] / norm, -1.0, 1.0))
    return az, el


def _local_axes(az, el):
    """Unit ENU vectors of increasing azimuth and of increasing elevation at (az, el)."""
    az = np.asarray(az, dtype=float)
    el = np.asarray(el, dtype=float)
    zero = np.zeros_like(az)
    e_az = np.stack([np.cos(az), -np.sin(az), zero], axis=-1)
    se = np.sin(el)
    e_el = np.stack([-se * np.sin(az), -se * np.cos(az), np.cos(el)], axis=-1)
    return e_az, e_el


def project(az, el):
    """Chart coordinates (x, y) of directions (az, el), radians; the horizon is the unit circle.

    Azimuthal equidistant about the zenith: ``r = (pi/2 - el) / (pi/2)``; North up (+y), East
    left (-x). Defined for the whole sphere but the nadir (below-horizon points land at r > 1).
    """
    az = np.asarray(az, dtype=float)
    el = np.asarray(el, dtype=float)
    r = (_HALF_PI - el) / _HALF_PI
    return -r * np.sin(az), r * np.cos(az)


def az_el_roll_from_axes(boresight_enu, edge_axis_enu):
    """(az, el, roll) of a sensor from its boresight and one edge axis of its square field.

    ``edge_axis_enu`` is a sensor-frame axis parallel to one pair of the field's edges (x_s or
    y_s), expressed in ENU. ``roll`` is the convention of :attr:`RenderState.sensor_roll`: zero
    when the field's edges lie along the local elevation and azimuth directions, positive for a
    right-handed rotation about the outward boresight, which turns the edge axis from the
    elevation direction (toward the zenith) toward increasing azimuth. As the field is square,
    roll matters only modulo 90 deg.
    """
    b = np.asarray(boresight_enu, dtype=float)
    b = b / np.linalg.norm(b)
    az, el = _az_el(b)
    e_az, e_el = _local_axes(az, el)
    a = np.asarray(edge_axis_enu, dtype=float)
    roll = math.atan2(float(a @ e_az), float(a @ e_el))
    return float(az), float(el), roll


def field_outline(az, el, roll, fov_deg, samples_per_edge=8):
    """Projected outline of a square field: chart coordinates (4 * samples_per_edge + 1, 2).

    The field is the set of directions ``b + u f1 + v f2`` with ``|u|, |v| <= tan(fov/2)`` (a
    square detector behind a pinhole); its edges are great-circle arcs, sampled and projected.
    """
    b = _enu(az, el)
    e_az, e_el = _local_axes(az, el)
    c, s = math.cos(roll), math.sin(roll)
    f1 = c * e_el + s * e_az
    f2 = -s * e_el + c * e_az
    t = math.tan(0.5 * float(fov_deg) * DEG)
    k = np.linspace(-1.0, 1.0, samples_per_edge, endpoint=False)
    # walk the square's boundary counter-clockwise in (u, v): four edges, closed at the end
    u = np.concatenate([np.ones_like(k), -k, -np.ones_like(k), k, [1.0]]) * t
    v = np.concatenate([k, np.ones_like(k), -k, -np.ones_like(k), [-1.0]]) * t
    d = b[None, :] + u[:, None] * f1[None, :] + v[:, None] * f2[None, :]
    daz, del_ = _az_el(d)
    x, y = project(daz, del_)
    return np.column_stack([x, y])


def small_circle(az, el, radius, n=180):
    """Points (n, 3) in ENU on the small circle of angular ``radius`` about (az, el)."""
    c = _enu(az, el)
    e_az, e_el = _local_axes(az, el)
    th = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    return (
        math.cos(radius) * c[None, :]
        + math.sin(radius) * (np.cos(th)[:, None] * e_el[None, :] + np.sin(th)[:, None] * e_az[None, :])
    )


def _signed_area(xy):
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


_BIG = 5.0  # a square far outside the chart, for regions that contain the nadir
_BIG_SQUARE = np.array([[-_BIG, -_BIG], [_BIG, -_BIG], [_BIG, _BIG], [-_BIG, _BIG]])


def exclusion_path(az, el, radius, n=180):
    """Path (chart coordinates) of the cap within ``radius`` of (az, el), or None if unseen.

    The caller clips it to the horizon disc, so only the part above the horizon shows. The
    projection is a bijection of the sphere without the nadir onto the disc r < 2, so a cap that
    avoids the nadir projects to the inside of its projected rim; a cap that contains the nadir
    projects to the *outside* of its rim, drawn as a big square with the rim as a hole.
    """
    if not radius > 0.0:
        return None
    if el < 0.0 and -el >= radius:  # wholly below the horizon
        return None
    pts = small_circle(az, el, min(radius, math.pi - 1e-6), n)
    paz, pel = _az_el(pts)
    x, y = project(paz, pel)
    rim = np.column_stack([x, y])
    contains_nadir = (_HALF_PI + el) < radius
    if not contains_nadir:
        verts = np.vstack([rim, rim[:1]])
        codes = np.full(len(verts), Path.LINETO, dtype=Path.code_type)
        codes[0] = Path.MOVETO
        codes[-1] = Path.CLOSEPOLY
        return Path(verts, codes)
    outer = _BIG_SQUARE
    if (_signed_area(outer) > 0) == (_signed_area(rim) > 0):
        rim = rim[::-1]
    verts = np.vstack([outer, outer[:1], rim, rim[:1]])
    codes = np.full(len(verts), Path.LINETO, dtype=Path.code_type)
    codes[0] = Path.MOVETO
    codes[len(outer)] = Path.CLOSEPOLY
    codes[len(outer) + 1] = Path.MOVETO
    codes[-1] = Path.CLOSEPOLY
    return Path(verts, codes)


# ----------------------------------------------------------------------------------------------
# State
# ----------------------------------------------------------------------------------------------


__all__ = ["SENSOR_NAMES", "COLORS", "project", "az_el_roll_from_axes", "field_outline", "small_circle",
           "exclusion_path"]
