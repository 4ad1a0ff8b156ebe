"""Rendering of a hale-env episode: a sky chart of the three star sensors beside the history.

One frame (``Renderer.draw``) has three parts:

* **Sky chart** (left): the upper hemisphere in the aircraft's local horizon frame, in an
  azimuthal equidistant projection: the zenith at the centre, the horizon at the edge, the
  distance from the centre proportional to the zenith distance. North is up and **East is on
  the left**, as the sky looks to an observer lying on their back with their head to the South
  (the star-chart convention; the chart is a view *from below*). Drawn on it: the horizon, faint
  elevation rings at 30 and 60 deg, the minimum-elevation ring (dashed), each sensor's square
  field as its true projected outline (the four edges of the square, which are great-circle
  arcs, sampled and projected), labelled I, II, III with its limiting magnitude and coloured by
  state (green: on and clear; red: inside an exclusion zone, whether on or off; grey: off), the
  stars each sensor saw (sized by magnitude), the sun and the moon as discs (not to scale) with
  their exclusion circles (small circles of the exclusion radius on the sphere, projected; only
  the part above the horizon is shown, which includes the part that a body *below* the horizon
  pushes above it). A body below the horizon is not drawn; a corner note gives its elevation.
* **Field zooms** (middle): each sensor's field magnified, in the same projection and
  orientation as the chart, with the stars it saw; the background turns red when the field is
  excluded.
* **History** (right): the horizontal navigation error (log scale, m) against time in hours;
  below it the stars each sensor saw per decision step, the cost per step, and a strip of which
  sensors were on.

The renderer owns one :class:`matplotlib.figure.Figure` on the Agg canvas (never ``pyplot``), so
it works headless and inside subprocesses (``gymnasium.make_vec(..., "async")``). The artists are
made once and only their data change per frame; a frame of 1000 x 480 takes a few tens of ms.

For ``render_mode="human"`` :func:`show` (or :meth:`Renderer.show`) puts the frame in an
interactive matplotlib window when a GUI backend is available; headless, it writes the frame to
one PNG file in a temporary directory (overwritten at every call, so it always holds the latest
frame) and warns once with the path. It never raises.

Conventions of :class:`RenderState`: angles in radians except the fields named ``*_deg``;
azimuth from North toward East; elevation above the local horizontal (the ENU frame ``n`` of
the design notes). A history row ``i`` describes the decision step that *ends* at
``hist_t_s[i]`` (seconds from the start of the episode).
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import warnings
from dataclasses import dataclass, field

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, PathPatch, Rectangle
from matplotlib.path import Path

from hale_env.units import DEG, HOUR

__all__ = [
    "RenderState",
    "Renderer",
    "HumanViewer",
    "show",
    "project",
    "field_outline",
    "small_circle",
    "az_el_roll_from_axes",
    "example_state",
    "COLORS",
]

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


def _empty_stars():
    return [np.zeros((0, 2)) for _ in range(3)]


def _empty_mags():
    return [np.zeros(0) for _ in range(3)]


@dataclass
class RenderState:
    """Everything one frame shows. Angles in radians unless the name ends in ``_deg``.

    Sky geometry is in the aircraft's local horizon frame: azimuth from North toward East,
    elevation above the horizontal.

    Attributes:
        time_s: time since the start of the episode, s.
        episode_s: length of the episode, s (sets the time axis; <= 0: fit the history).
        title: free text after the time in the title line (scenario, policy, ...).
        sensor_az_el: (3, 2) boresight azimuth and elevation of sensors I, II, III.
        sensor_roll: (3,) rotation of each square field about its boresight; see
            :func:`az_el_roll_from_axes` for the convention and for computing it.
        fov_deg: (3,) full width of each square field, deg.
        active: (3,) bool, sensor on.
        excluded: (3,) bool, boresight inside a sun, moon or horizon exclusion zone.
        limiting_magnitude: (3,) each sensor's limiting magnitude now.
        stars_az_el: 3 arrays (k_j, 2): az, el of the stars sensor j saw in the last step.
        star_mag: 3 arrays (k_j,): their magnitudes.
        sun_az_el, moon_az_el: (2,) or None.
        exclusion_sun_deg, exclusion_moon_deg: exclusion radii (half-angles), deg.
        min_elevation_deg: the lowest elevation a boresight may have, deg.
        hist_t_s: (n,) end time of each decision step so far, s from the episode start.
        hist_error_m: (n,) horizontal navigation error at that time, m.
        hist_stars: (n, 3) stars each sensor saw in that step.
        hist_cost: (n,) safety cost of that step.
        hist_active: (n, 3) bool, sensors on in that step.
    """

    time_s: float
    episode_s: float
    title: str
    sensor_az_el: np.ndarray
    sensor_roll: np.ndarray
    fov_deg: np.ndarray
    active: np.ndarray
    excluded: np.ndarray
    limiting_magnitude: np.ndarray
    stars_az_el: list = field(default_factory=_empty_stars)
    star_mag: list = field(default_factory=_empty_mags)
    sun_az_el: np.ndarray | None = None
    moon_az_el: np.ndarray | None = None
    exclusion_sun_deg: float = 30.0
    exclusion_moon_deg: float = 15.0
    min_elevation_deg: float = 10.0
    hist_t_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    hist_error_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    hist_stars: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    hist_cost: np.ndarray = field(default_factory=lambda: np.zeros(0))
    hist_active: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), dtype=bool))

    def __post_init__(self):
        self.sensor_az_el = np.asarray(self.sensor_az_el, dtype=float).reshape(3, 2)
        self.sensor_roll = np.broadcast_to(np.asarray(self.sensor_roll, dtype=float), (3,))
        self.fov_deg = np.broadcast_to(np.asarray(self.fov_deg, dtype=float), (3,))
        self.active = np.broadcast_to(np.asarray(self.active, dtype=bool), (3,))
        self.excluded = np.broadcast_to(np.asarray(self.excluded, dtype=bool), (3,))
        self.limiting_magnitude = np.broadcast_to(
            np.asarray(self.limiting_magnitude, dtype=float), (3,)
        )
        if len(self.stars_az_el) != 3 or len(self.star_mag) != 3:
            raise ValueError("stars_az_el and star_mag must hold one array per sensor (3)")
        self.stars_az_el = [np.asarray(s, dtype=float).reshape(-1, 2) for s in self.stars_az_el]
        self.star_mag = [np.asarray(m, dtype=float).reshape(-1) for m in self.star_mag]
        for j in range(3):
            if len(self.stars_az_el[j]) != len(self.star_mag[j]):
                raise ValueError(f"sensor {j}: {len(self.stars_az_el[j])} stars but "
                                 f"{len(self.star_mag[j])} magnitudes")
        if self.sun_az_el is not None:
            self.sun_az_el = np.asarray(self.sun_az_el, dtype=float).reshape(2)
        if self.moon_az_el is not None:
            self.moon_az_el = np.asarray(self.moon_az_el, dtype=float).reshape(2)
        self.hist_t_s = np.asarray(self.hist_t_s, dtype=float).reshape(-1)
        n = len(self.hist_t_s)
        self.hist_error_m = np.asarray(self.hist_error_m, dtype=float).reshape(n)
        self.hist_stars = np.asarray(self.hist_stars, dtype=float).reshape(n, 3)
        self.hist_cost = np.asarray(self.hist_cost, dtype=float).reshape(n)
        self.hist_active = np.asarray(self.hist_active, dtype=bool).reshape(n, 3)


# ----------------------------------------------------------------------------------------------
# Renderer
# ----------------------------------------------------------------------------------------------


def _star_sizes(mag, scale):
    """Marker areas (points^2) for magnitudes: brighter is bigger, ~x1.7 per magnitude."""
    mag = np.asarray(mag, dtype=float)
    return np.clip(scale * 10.0 ** (-0.24 * (mag - 5.0)), 0.12 * scale, 4.0 * scale)


def _step_bounds(t):
    """Start and end of each history step (rows end at t[i]; the first starts one step before)."""
    if len(t) == 0:
        return t, t
    if len(t) > 1:
        dt0 = t[1] - t[0]
    else:
        dt0 = t[0]
    start = np.empty_like(t)
    start[1:] = t[:-1]
    start[0] = max(t[0] - dt0, 0.0) if t[0] > 0 else t[0]
    return start, t


def _step_xy(t_h, start_h, values):
    """Vertices of a step curve holding values[i] over [start_h[i], t_h[i]]."""
    n = len(t_h)
    if n == 0:
        return np.zeros(0), np.zeros(0)
    x = np.empty(2 * n)
    y = np.empty(2 * n)
    x[0::2] = start_h
    x[1::2] = t_h
    y[0::2] = values
    y[1::2] = values
    return x, y


class Renderer:
    """Draws :class:`RenderState` frames into RGB arrays with one reusable Agg figure.

    ``draw(state)`` returns a fresh ``(height, width, 3)`` ``uint8`` array. ``sky_to_pixel`` gives
    the (column, row) at which a sky direction appears in the frame.
    """

    def __init__(self, width: int = 1000, height: int = 480, dpi: int = 100):
        self.width = int(width)
        self.height = int(height)
        self.dpi = float(dpi)
        self._fig = Figure(figsize=(self.width / self.dpi, self.height / self.dpi), dpi=self.dpi,
                           facecolor="white")
        self._canvas = FigureCanvasAgg(self._fig)
        self._viewer = None
        self._cache = {}
        self._build()

    # -- construction ---------------------------------------------------------------------------

    def _build(self):
        fig = self._fig
        W, H = self.width, self.height
        fs = 8.0

        self._title = fig.text(0.008, 0.985, "", ha="left", va="top", fontsize=10.5,
                               fontweight="bold", color="#111111")

        # sky chart: an axes whose data limits keep circles round for any figure size
        sky_rect = [0.004, 0.01, 0.455, 0.905]
        ax = fig.add_axes(sky_rect)
        w_px, h_px = sky_rect[2] * W, sky_rect[3] * H
        half_y = 1.075
        half_x = half_y * w_px / h_px
        ax.set_xlim(-half_x, half_x)
        ax.set_ylim(-half_y, half_y)
        ax.set_axis_off()
        ax.set_autoscale_on(False)
        self._ax_sky = ax
        disc = Circle((0, 0), 1.0, facecolor=COLORS["sky"], edgecolor=COLORS["horizon"],
                      linewidth=1.6, zorder=0)
        ax.add_patch(disc)
        self._disc = disc
        for el_deg in (30.0, 60.0):
            r = (90.0 - el_deg) / 90.0
            ax.add_patch(Circle((0, 0), r, fill=False, edgecolor=COLORS["ring"], linewidth=0.7,
                                zorder=0.5))
            ax.text(0.0, -r - 0.012, f"{el_deg:.0f}°", color="#5d7196", fontsize=6.5,
                    ha="center", va="top", zorder=0.6)
        for a in np.arange(0.0, 180.0, 45.0) * DEG:
            x, y = project(np.array([a, a + math.pi]), np.zeros(2))
            ax.add_line(Line2D(x, y, color=COLORS["ring"], linewidth=0.5, zorder=0.5))
        ax.plot([0], [0], marker="+", color="#5d7196", markersize=5, zorder=0.6)
        self._min_el_ring = Circle((0, 0), 1.0, fill=False, edgecolor=COLORS["min_elevation"],
                                   linewidth=0.9, linestyle=(0, (4, 3)), zorder=0.7)
        ax.add_patch(self._min_el_ring)
        for name, az in (("N", 0.0), ("E", 90.0), ("S", 180.0), ("W", 270.0)):
            x, y = project(az * DEG, -3.2 * DEG)
            ax.text(float(x), float(y), name, fontsize=10, fontweight="bold", color="#33415c",
                    ha="center", va="center")

        # corner texts
        ax.text(-half_x + 0.01, half_y - 0.01, "sky from below\nzenith at centre, E left",
                fontsize=fs - 0.5, color="#33415c", ha="left", va="top")
        self._min_el_text = ax.text(-half_x + 0.01, half_y - 0.135, "", fontsize=fs - 0.5,
                                    color="#5a6d92", ha="left", va="top")
        y0 = half_y - 0.01
        legend = [("● on, clear", COLORS["active"]), ("● excluded", COLORS["excluded"]),
                  ("● off", COLORS["off"])]
        for i, (txt, col) in enumerate(legend):
            ax.text(half_x - 0.01, y0 - 0.062 * i, txt, fontsize=fs - 0.5, color=col,
                    ha="right", va="top", fontweight="bold")
        self._sun_legend = ax.text(-half_x + 0.01, -half_y + 0.075, "", fontsize=fs - 0.5,
                                   color="#b58900", ha="left", va="bottom")
        self._moon_legend = ax.text(-half_x + 0.01, -half_y + 0.01, "", fontsize=fs - 0.5,
                                    color="#6c7a91", ha="left", va="bottom")
        self._counts_text = ax.text(half_x - 0.01, -half_y + 0.01, "", fontsize=fs - 0.5,
                                    color="#33415c", ha="right", va="bottom")

        # sun and moon: exclusion caps (clipped to the horizon disc) and discs
        def cap(color, z):
            p = PathPatch(Path(np.zeros((1, 2))), facecolor=color + "30", edgecolor=color + "e0",
                          linewidth=1.1, zorder=z)
            ax.add_patch(p)
            p.set_clip_path(disc)
            p.set_visible(False)
            return p

        self._sun_cap = cap(COLORS["sun"], 1.0)
        self._moon_cap = cap(COLORS["moon"], 1.1)
        self._sun_disc = Circle((0, 0), 0.036, facecolor=COLORS["sun"], edgecolor="#fff3b0",
                                linewidth=0.8, zorder=3.0, visible=False)
        self._moon_disc = Circle((0, 0), 0.03, facecolor=COLORS["moon"], edgecolor="#ffffff",
                                 linewidth=0.6, zorder=3.0, visible=False)
        ax.add_patch(self._sun_disc)
        ax.add_patch(self._moon_disc)
        self._sun_disc.set_clip_path(disc)
        self._moon_disc.set_clip_path(disc)

        # sensors: outlines and labels
        self._fields = []
        self._field_labels = []
        for j in range(3):
            ln = Line2D([], [], linewidth=1.6, zorder=4.0, solid_joinstyle="miter")
            ax.add_line(ln)
            self._fields.append(ln)
            t = ax.text(0, 0, "", fontsize=fs, fontweight="bold", zorder=5.0)
            self._field_labels.append(t)
        self._sky_stars = ax.scatter(np.zeros(0), np.zeros(0), s=np.zeros(0),
                                     c=COLORS["star"], linewidths=0, zorder=4.5)
        self._sky_stars.set_clip_path(disc)

        # field zooms
        self._zoom_axes = []
        self._zoom_lines = []
        self._zoom_stars = []
        self._zoom_titles = []
        self._zoom_bgs = []
        zx, zw = 0.478, 0.092
        zh = zw * W / H  # square in pixels
        gap = (0.905 - 0.02 - 3 * zh) / 3.0
        fig.text(zx + 0.5 * zw, 0.925, "fields (zoom)", fontsize=fs, ha="center", va="bottom",
                 color="#33415c")
        for j in range(3):
            bottom = 0.905 - (j + 1) * (zh + gap) + 0.005
            zax = fig.add_axes([zx, bottom, zw, zh])
            zax.set_axis_off()  # no static content: background and border are one dynamic patch
            zax.set_autoscale_on(False)
            bg = Rectangle((0, 0), 1, 1, transform=zax.transAxes, facecolor=COLORS["sky"],
                           edgecolor="#33415c", linewidth=0.8, zorder=-1, clip_on=False)
            zax.add_patch(bg)
            self._zoom_bgs.append(bg)
            ln = Line2D([], [], linewidth=1.8, zorder=3)
            zax.add_line(ln)
            sc = zax.scatter(np.zeros(0), np.zeros(0), s=np.zeros(0), c=COLORS["star"],
                             edgecolors="#9fb6e0", linewidths=0.4, zorder=4)
            tt = fig.text(zx + 0.5 * zw, bottom + zh + 0.006, "", fontsize=fs - 0.5,
                          ha="center", va="bottom", fontweight="bold", linespacing=1.05)
            self._zoom_axes.append(zax)
            self._zoom_lines.append(ln)
            self._zoom_stars.append(sc)
            self._zoom_titles.append(tt)

        # history
        hx, hw = 0.655, 0.335
        ax_err = fig.add_axes([hx, 0.535, hw, 0.37])
        ax_st = fig.add_axes([hx, 0.315, hw, 0.19], sharex=ax_err)
        ax_cost = fig.add_axes([hx, 0.175, hw, 0.115], sharex=ax_err)
        ax_strip = fig.add_axes([hx, 0.085, hw, 0.07], sharex=ax_err)
        self._ax_err, self._ax_st, self._ax_cost, self._ax_strip = ax_err, ax_st, ax_cost, ax_strip
        for a in (ax_err, ax_st, ax_cost, ax_strip):
            a.set_autoscale_on(False)
            a.tick_params(labelsize=fs - 0.5, length=2.5, pad=1.5)
            a.grid(True, color="#e3e6ec", linewidth=0.6)
            a.set_axisbelow(True)
            for sp in ("top", "right"):
                a.spines[sp].set_visible(False)
        for a in (ax_err, ax_st, ax_cost):
            a.tick_params(labelbottom=False)
        ax_err.set_yscale("log")
        ax_err.set_ylabel("horiz. error [m]", fontsize=fs, labelpad=2)
        ax_st.set_ylabel("stars / step", fontsize=fs, labelpad=2)
        ax_cost.set_ylabel("cost", fontsize=fs, labelpad=2)
        ax_strip.set_xlabel("time [h]", fontsize=fs, labelpad=1)
        ax_strip.set_ylim(0.0, 3.0)
        ax_strip.set_yticks([2.5, 1.5, 0.5])
        ax_strip.set_yticklabels(list(SENSOR_NAMES))
        ax_strip.tick_params(axis="y", length=0)
        ax_strip.grid(False)
        ax_strip.set_ylabel("on", fontsize=fs, labelpad=2)
        self._err_line = Line2D([], [], color=COLORS["error"], linewidth=1.3)
        ax_err.add_line(self._err_line)
        self._err_now = ax_err.text(0.99, 0.97, "", transform=ax_err.transAxes, ha="right",
                                    va="top", fontsize=fs, color=COLORS["error"])
        self._star_lines = []
        for j, name in enumerate(SENSOR_NAMES):
            ln = Line2D([], [], color=COLORS[name], linewidth=1.1, label=name)
            ax_st.add_line(ln)
            self._star_lines.append(ln)
        ax_st.legend(handles=self._star_lines, loc="upper left", ncol=3, fontsize=fs - 1,
                     frameon=False, handlelength=1.2, columnspacing=0.8, borderaxespad=0.1)
        self._cost_line = Line2D([], [], color=COLORS["cost"], linewidth=1.1)
        ax_cost.add_line(self._cost_line)
        self._cost_total = ax_cost.text(0.99, 0.95, "", transform=ax_cost.transAxes, ha="right",
                                        va="top", fontsize=fs - 0.5, color=COLORS["cost"])
        self._strip = PolyCollection([], linewidths=0)
        ax_strip.add_collection(self._strip)
        self._now_lines = []
        for a in (ax_err, ax_st, ax_cost, ax_strip):
            ln = a.axvline(0.0, color="#888888", linewidth=0.8, linestyle=":")
            self._now_lines.append(ln)
        self._empty_text = ax_err.text(0.5, 0.5, "no history yet", transform=ax_err.transAxes,
                                       ha="center", va="center", fontsize=fs + 1, color="#999999")

        # Everything that changes per frame is "animated": the full figure draw (ticks, labels,
        # grids, chart furniture: the slow part) runs only when an axis limit changes, and is
        # cached; a frame restores that background and draws only these artists on top.
        self._dynamic = [
            self._title, self._min_el_ring, self._min_el_text, self._sun_legend,
            self._moon_legend, self._counts_text, self._sun_cap, self._moon_cap, self._sun_disc,
            self._moon_disc, *self._fields, *self._field_labels, self._sky_stars,
            *self._zoom_bgs, *self._zoom_lines, *self._zoom_stars, *self._zoom_titles,
            self._err_line, self._err_now, *self._star_lines, self._cost_line, self._cost_total,
            self._strip, *self._now_lines, self._empty_text,
        ]
        self._dynamic.sort(key=lambda a: a.get_zorder())  # stable: ties keep the order above
        for a in self._dynamic:
            a.set_animated(True)
        self._background = None

    # -- per-frame updates ----------------------------------------------------------------------

    def _set_lim(self, ax, key, lim):
        """set_xlim / set_ylim only when the value changes; a change redraws the background."""
        if self._cache.get(key) != lim:
            self._cache[key] = lim
            self._background = None
            if key.endswith("x"):
                ax.set_xlim(*lim)
            else:
                ax.set_ylim(*lim)

    def _state_color(self, active, excluded):
        if excluded:
            return COLORS["excluded"]
        return COLORS["active"] if active else COLORS["off"]

    def _update_sky(self, s: RenderState):
        min_el = float(s.min_elevation_deg)
        self._min_el_ring.set_radius(max((90.0 - min_el) / 90.0, 0.0))
        self._min_el_text.set_text(f"- - min elevation {min_el:.0f}°")

        notes = []
        for body, azel, radius_deg, cap, disc, legend, lname in (
            ("sun", s.sun_az_el, s.exclusion_sun_deg, self._sun_cap, self._sun_disc,
             self._sun_legend, "sun"),
            ("moon", s.moon_az_el, s.exclusion_moon_deg, self._moon_cap, self._moon_disc,
             self._moon_legend, "moon"),
        ):
            if azel is None or not np.all(np.isfinite(azel)):
                cap.set_visible(False)
                disc.set_visible(False)
                legend.set_text("")
                continue
            az, el = float(azel[0]), float(azel[1])
            path = exclusion_path(az, el, float(radius_deg) * DEG)
            if path is None:
                cap.set_visible(False)
            else:
                cap.set_path(path)
                cap.set_visible(True)
            if el >= 0.0:
                x, y = project(az, el)
                disc.center = (float(x), float(y))
                disc.set_visible(True)
                legend.set_text(f"● {lname} el {el / DEG:.1f} deg, excl. {radius_deg:.0f}°")
            else:
                disc.set_visible(False)
                legend.set_text(f"{lname} below horizon (el {el / DEG:.1f} deg)")
            notes.append(lname)

        xs, ys, sizes = [], [], []
        for j in range(3):
            az, el = s.sensor_az_el[j]
            outline = field_outline(az, el, float(s.sensor_roll[j]), float(s.fov_deg[j]))
            col = self._state_color(bool(s.active[j]), bool(s.excluded[j]))
            ln = self._fields[j]
            ln.set_data(outline[:, 0], outline[:, 1])
            ln.set_color(col)
            ln.set_linewidth(1.8 if s.active[j] else 1.2)
            cx, cy = float(project(az, el)[0]), float(project(az, el)[1])
            # label on the side of the field facing the zenith, so that it stays on the chart
            r = math.hypot(cx, cy)
            dx, dy = (-cx / r, -cy / r) if r > 0.12 else (1.0, 0.0)
            ext = float(np.max(np.abs(outline - (cx, cy)))) + 0.025
            lab = self._field_labels[j]
            lab.set_position((cx + dx * ext, cy + dy * ext))
            lab.set_ha("left" if dx > 0.45 else ("right" if dx < -0.45 else "center"))
            lab.set_va("bottom" if dy > 0.45 else ("top" if dy < -0.45 else "center"))
            lab.set_text(f"{SENSOR_NAMES[j]} · {s.limiting_magnitude[j]:.1f} mag")
            lab.set_color(col)

            st = s.stars_az_el[j]
            if len(st):
                sx, sy = project(st[:, 0], st[:, 1])
            else:
                sx = sy = np.zeros(0)
            xs.append(sx)
            ys.append(sy)
            sizes.append(s.star_mag[j])

            # zoom
            zax = self._zoom_axes[j]
            cxy = np.array([float(cx), float(cy)])
            half = 1.3 * float(np.max(np.abs(outline - cxy)))
            if not half > 0:
                half = 0.02
            zax.set_xlim(cxy[0] - half, cxy[0] + half)
            zax.set_ylim(cxy[1] - half, cxy[1] + half)
            self._zoom_bgs[j].set_facecolor(COLORS["excluded_bg"] if s.excluded[j] else COLORS["sky"])
            zl = self._zoom_lines[j]
            zl.set_data(outline[:, 0], outline[:, 1])
            zl.set_color(col)
            zs = self._zoom_stars[j]
            zs.set_offsets(np.column_stack([sx, sy]))
            zs.set_sizes(_star_sizes(s.star_mag[j], 14.0))
            state = "EXCLUDED" if s.excluded[j] else ("on" if s.active[j] else "off")
            self._zoom_titles[j].set_text(
                f"{SENSOR_NAMES[j]}  {state}\nM≤{s.limiting_magnitude[j]:.1f}  ·  {len(st)} ★"
            )
            self._zoom_titles[j].set_color(col)

        x = np.concatenate(xs)
        y = np.concatenate(ys)
        self._sky_stars.set_offsets(np.column_stack([x, y]))
        self._sky_stars.set_sizes(_star_sizes(np.concatenate(sizes), 2.2))
        total = int(sum(len(a) for a in s.stars_az_el))
        self._counts_text.set_text(f"{total} stars seen this step")

    def _update_history(self, s: RenderState):
        t = s.hist_t_s
        n = len(t)
        t_end = max(float(s.episode_s), float(s.time_s), float(t[-1]) if n else 0.0)
        if not t_end > 0:
            t_end = 1.0
        self._set_lim(self._ax_err, "err_x", (0.0, t_end / HOUR))
        start, end = _step_bounds(t)
        t_h, start_h = end / HOUR, start / HOUR
        now_h = float(s.time_s) / HOUR
        for ln in self._now_lines:
            ln.set_xdata([now_h, now_h])

        # error
        err = np.where(np.isfinite(s.hist_error_m), s.hist_error_m, np.nan)
        err_pos = np.maximum(err, 1e-3)
        self._err_line.set_data(t_h, err_pos)
        good = err_pos[np.isfinite(err_pos)]
        if len(good):
            lo = 10.0 ** math.floor(math.log10(float(good.min())))
            hi = 10.0 ** math.ceil(math.log10(float(good.max()) * 1.0001))
            if hi <= lo:
                hi = lo * 10.0
            self._err_now.set_text(f"now {err[-1]:.0f} m" if np.isfinite(err[-1]) else "")
        else:
            lo, hi = 10.0, 1e4
            self._err_now.set_text("")
        self._set_lim(self._ax_err, "err_y", (lo, hi))
        self._empty_text.set_visible(n == 0)

        # stars per sensor
        smax = 5.0
        for j in range(3):
            x, y = _step_xy(t_h, start_h, s.hist_stars[:, j])
            self._star_lines[j].set_data(x, y)
        if n:
            smax = max(smax, float(np.nanmax(s.hist_stars)) * 1.35 + 0.5)
        self._set_lim(self._ax_st, "st_y", (0.0, float(math.ceil(smax))))

        # cost
        x, y = _step_xy(t_h, start_h, s.hist_cost)
        self._cost_line.set_data(x, y)
        cmax = max(1.0, float(np.nanmax(s.hist_cost)) * 1.2) if n else 1.0
        self._set_lim(self._ax_cost, "cost_y", (0.0, cmax))
        self._cost_total.set_text(f"total {np.nansum(s.hist_cost):.3g}" if n else "")

        # active strip: one rectangle per run of consecutive active steps
        verts, colors = [], []
        for j in range(3):
            a = s.hist_active[:, j]
            if not a.any():
                continue
            d = np.diff(np.concatenate([[0], a.astype(np.int8), [0]]))
            run_start = np.flatnonzero(d == 1)
            run_end = np.flatnonzero(d == -1) - 1
            y0, y1 = 2 - j + 0.12, 3 - j - 0.12
            for r0, r1 in zip(run_start, run_end):
                x0, x1 = start_h[r0], t_h[r1]
                verts.append([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
                colors.append(COLORS[SENSOR_NAMES[j]])
        self._strip.set_verts(verts)
        self._strip.set_facecolor(colors if colors else "none")

    def draw(self, state: RenderState) -> np.ndarray:
        """Render one frame; a fresh (height, width, 3) uint8 array."""
        s = state
        ep = f" of {s.episode_s / HOUR:.1f} h" if s.episode_s > 0 else ""
        self._title.set_text(f"t = {s.time_s / HOUR:.2f} h{ep}"
                             + (f"   |   {s.title}" if s.title else ""))
        self._update_sky(s)
        self._update_history(s)
        canvas = self._canvas
        if self._background is None:
            canvas.draw()  # static layer only (the dynamic artists are animated)
            self._background = canvas.copy_from_bbox(self._fig.bbox)
        else:
            canvas.restore_region(self._background)
        renderer = canvas.get_renderer()
        for a in self._dynamic:
            a.draw(renderer)
        buf = np.asarray(canvas.buffer_rgba())
        frame = np.array(buf[:, :, :3], dtype=np.uint8, copy=True)
        if frame.shape[:2] != (self.height, self.width):  # rounding of figsize * dpi
            out = np.full((self.height, self.width, 3), 255, dtype=np.uint8)
            h = min(self.height, frame.shape[0])
            w = min(self.width, frame.shape[1])
            out[:h, :w] = frame[:h, :w]
            frame = out
        return frame

    def sky_to_pixel(self, az, el):
        """(column, row) in the frame of the sky direction (az, el), radians."""
        x, y = project(az, el)
        dx, dy = self._ax_sky.transData.transform((float(x), float(y)))
        return float(dx), float(self.height - dy)

    def show(self, frame: np.ndarray) -> None:
        """Display ``frame`` for render_mode="human" (see :class:`HumanViewer`)."""
        if self._viewer is None:
            self._viewer = HumanViewer()
        self._viewer.show(frame)

    def close(self) -> None:
        """Release the figure (and the human viewer, if any)."""
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
        self._fig.clear()
        self._cache.clear()
        self._background = None


# ----------------------------------------------------------------------------------------------
# Human display
# ----------------------------------------------------------------------------------------------


def _gui_backend_available() -> bool:
    """True if an interactive matplotlib backend can open a window here (imports pyplot)."""
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        return False
    try:
        import matplotlib.pyplot as plt

        backend = plt.get_backend().lower()
    except Exception:
        return False
    try:
        from matplotlib.backends import BackendFilter, backend_registry

        interactive = {b.lower() for b in backend_registry.list_builtin(BackendFilter.INTERACTIVE)}
    except Exception:  # matplotlib < 3.9
        import matplotlib.rcsetup as rcsetup

        interactive = {b.lower() for b in getattr(rcsetup, "interactive_bk", [])}
    interactive -= {"nbagg", "webagg"}
    return backend in interactive


class HumanViewer:
    """Shows frames in a matplotlib window; headless, writes them to a PNG and warns once.

    The PNG is one file in a temporary directory, overwritten at every call so that it always
    holds the latest frame. Nothing here raises: a failing window falls back to the PNG, and a
    failing PNG write is reported by one warning.
    """

    def __init__(self):
        self._mode = None  # None (not yet decided) | "gui" | "png"
        self._plt = None
        self._fig = None
        self._im = None
        self.png_path = None
        self._warned = False

    def _warn(self, msg):
        if not self._warned:
            self._warned = True
            warnings.warn(msg, RuntimeWarning, stacklevel=4)

    def _open_window(self, frame):
        import matplotlib.pyplot as plt

        self._plt = plt
        h, w = frame.shape[:2]
        self._fig = plt.figure("hale-env", figsize=(w / 100.0, h / 100.0), dpi=100)
        ax = self._fig.add_axes([0, 0, 1, 1])
        ax.set_axis_off()
        self._im = ax.imshow(frame, interpolation="nearest")
        self._fig.show()

    def _show_gui(self, frame):
        plt = self._plt
        if self._fig is None or not plt.fignum_exists(self._fig.number):
            self._open_window(frame)
        else:
            self._im.set_data(frame)
        self._fig.canvas.draw_idle()
        self._fig.canvas.start_event_loop(0.001)

    def _show_png(self, frame):
        if self.png_path is None:
            self.png_path = os.path.join(tempfile.mkdtemp(prefix="hale_env_render_"), "frame.png")
            self._warn(f"hale_env: no GUI backend for render_mode='human'; writing the frames to "
                       f"{self.png_path} (overwritten each call)")
        from PIL import Image

        Image.fromarray(np.ascontiguousarray(frame, dtype=np.uint8)).save(
            self.png_path, compress_level=1
        )

    def show(self, frame: np.ndarray) -> None:
        try:
            frame = np.asarray(frame)
            if frame.ndim != 3 or frame.shape[2] not in (3, 4) or frame.size == 0:
                self._warn(f"hale_env: show() wants an (H, W, 3) image, got shape {frame.shape}")
                return
            if frame.dtype != np.uint8:
                frame = np.clip(np.nan_to_num(frame), 0, 255).astype(np.uint8)
            if self._mode is None:
                self._mode = "gui" if _gui_backend_available() else "png"
                if self._mode == "gui":
                    try:
                        self._open_window(frame)
                    except Exception as exc:
                        self._warn(f"hale_env: could not open a window ({exc!r}); "
                                   "falling back to PNG")
                        self._mode = "png"
            if self._mode == "gui":
                try:
                    self._show_gui(frame)
                    return
                except Exception as exc:
                    self._warn(f"hale_env: display failed ({exc!r}); falling back to PNG")
                    self._mode = "png"
            if self._mode == "png":
                self._show_png(frame)
        except Exception as exc:  # never crash the episode for a display problem
            self._warn(f"hale_env: cannot show the frame ({exc!r})")

    def close(self) -> None:
        try:
            if self._fig is not None and self._plt is not None:
                self._plt.close(self._fig)
        except Exception:
            pass
        self._fig = None
        self._im = None


_default_viewer: HumanViewer | None = None


def show(frame: np.ndarray) -> None:
    """Display a frame for render_mode="human" with a module-wide :class:`HumanViewer`."""
    global _default_viewer
    if _default_viewer is None:
        _default_viewer = HumanViewer()
    _default_viewer.show(frame)


# ----------------------------------------------------------------------------------------------
# Example
# ----------------------------------------------------------------------------------------------


def example_state(seed: int = 0, n_steps: int = 96, step_s: float = 600.0) -> RenderState:
    """A plausible synthetic state (triangular sensors, low sun, moon up), for demos and tests."""
    rng = np.random.default_rng(seed)
    heading = 35.0 * DEG
    az = np.mod(heading + np.array([0.0, 120.0, 240.0]) * DEG, 2 * math.pi)
    el = np.full(3, 20.0 * DEG)
    sensor_az_el = np.column_stack([az, el])
    roll = np.array([0.0, 0.2, -0.3])
    fov = np.full(3, 3.0)
    sun = np.array([az[1] + 8.0 * DEG, 14.0 * DEG])
    moon = np.array([300.0 * DEG, 52.0 * DEG])
    excluded = np.array([False, True, False])
    active = np.array([True, True, False])
    mlim = np.array([7.1, 6.2, 7.4])
    stars, mags = [], []
    for j in range(3):
        k = 0 if (excluded[j] or not active[j]) else int(rng.integers(3, 8))
        b = _enu(az[j], el[j])
        e_az, e_el = _local_axes(az[j], el[j])
        h = math.tan(1.4 * DEG)
        u = rng.uniform(-h, h, k)
        v = rng.uniform(-h, h, k)
        d = b[None, :] + u[:, None] * e_el[None, :] + v[:, None] * e_az[None, :]
        saz, sel = _az_el(d)
        stars.append(np.column_stack([saz, sel]))
        mags.append(rng.uniform(3.0, mlim[j], k))
    n = n_steps
    t = (np.arange(n) + 1) * step_s
    err = 64.0 + 900.0 * np.exp(-t / 7000.0) + 25.0 * np.abs(rng.standard_normal(n))
    blind = slice(int(0.42 * n), int(0.54 * n))  # all sensors off for a while: the INS drifts
    err[blind] += np.linspace(0, 600, len(err[blind]))
    hist_active = np.ones((n, 3), dtype=bool)
    hist_active[:, 2] = (np.arange(n) // 12) % 2 == 0
    hist_active[blind, :] = False
    hist_stars = rng.poisson(5.0, (n, 3)) * hist_active
    hist_cost = np.zeros(n)
    hist_cost[rng.random(n) < 0.08] = 1.0
    return RenderState(
        time_s=float(t[-1]), episode_s=24 * HOUR, title="StarNav-v0 · triangular · greedy policy",
        sensor_az_el=sensor_az_el, sensor_roll=roll, fov_deg=fov, active=active,
        excluded=excluded, limiting_magnitude=mlim, stars_az_el=stars, star_mag=mags,
        sun_az_el=sun, moon_az_el=moon, exclusion_sun_deg=30.0, exclusion_moon_deg=15.0,
        min_elevation_deg=10.0, hist_t_s=t, hist_error_m=err, hist_stars=hist_stars,
        hist_cost=hist_cost, hist_active=hist_active,
    )


if __name__ == "__main__":  # python -m hale_env.envs.render [out.png]
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(tempfile.gettempdir(),
                                                              "render_example.png")
    r = Renderer()
    from PIL import Image

    Image.fromarray(r.draw(example_state())).save(out)
    print(out)
