"""The frame: :class:`Renderer` draws a :class:`~hale_env.envs.render.state.RenderState` on its own
Agg canvas (never pyplot), the artists made once and only their data changed per frame."""

from __future__ import annotations

import math

import numpy as np

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, PathPatch, Rectangle
from matplotlib.path import Path

from hale_env.units import DEG, HOUR

from .geometry import COLORS, SENSOR_NAMES, exclusion_path, field_outline, project
from .state import RenderState
from .viewer import HumanViewer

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


__all__ = ["Renderer"]
