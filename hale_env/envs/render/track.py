"""The frame of the pointing task (``hale_env/StarTrack-v0``, ``render_mode="rgb_array"``).

Left, the sky chart of :mod:`hale_env.envs.render` (the upper hemisphere in the local horizon
frame, azimuthal equidistant about the zenith, North up, East left) with what the aircraft's own
model shows: the candidate stars, numbered as the action names them (1..K) and sized by magnitude,
each tracker's boresight (a cross) and its present slew path from its start to its target (the
gimbal's path in the body frame carried to the local frame by the estimated attitude), the sun
and the moon with their exclusion circles, the minimum-elevation ring. Right, the horizontal
navigation error (the truth's, m, log scale) against time.

One :class:`TrackRenderer` owns one matplotlib Figure on the Agg canvas (never ``pyplot``), so it
works headless; a frame is a fresh (height, width, 3) uint8 array.
"""

from __future__ import annotations

import numpy as np

from ...flight.tracking import STAR_NAMES
from ...sim.tracker import path_point, TP_ACCEL, TP_RATE
from ...units import DEG
from ..pointing import C_E, C_MAG, T_PHASE, T_STAR
from .geometry import _az_el, exclusion_path, project

TRACKER_COLOURS = ("tab:blue", "tab:purple")
PATH_SAMPLES = 40


def _local(C_n_b: np.ndarray, v_b: np.ndarray) -> np.ndarray:
    """ENU directions (..., 3) of body directions v_b (..., 3): C_b^n v_b."""
    return np.asarray(v_b) @ C_n_b


def _boresight(az, el):
    ce = np.cos(el)
    return np.stack([ce * np.sin(az), ce * np.cos(az), np.sin(el)], axis=-1)


class TrackRenderer:
    """The pointing task's frames (module docstring); ``width`` x ``height`` pixels."""

    def __init__(self, width: int = 900, height: int = 450, dpi: int = 100):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.width, self.height = int(width), int(height)
        self.fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        self.ax_sky = self.fig.add_axes((0.02, 0.06, 0.47, 0.86))
        self.ax_err = self.fig.add_axes((0.58, 0.14, 0.39, 0.74))

    def draw(self, env) -> np.ndarray:
        from matplotlib.patches import Circle, PathPatch

        u = env
        core = u.core
        row = u.flight.row
        fr = u.onboard.frames(row)
        cands, n_cands, curs = core.view()
        ax = self.ax_sky
        ax.clear()
        ax.set_aspect("equal")
        ax.set_xlim(-1.08, 1.08)
        ax.set_ylim(-1.08, 1.08)
        ax.axis("off")
        horizon = Circle((0, 0), 1.0, facecolor="#0b1a33", edgecolor="k", lw=1.0)
        ax.add_patch(horizon)
        for el_deg in (30, 60):
            ax.add_patch(Circle((0, 0), 1 - el_deg / 90, fill=False, ec="#44556b", lw=0.5))
        ex = core.scenario.flight.exclusion
        ax.add_patch(Circle((0, 0), 1 - ex.min_elevation_deg / 90, fill=False, ec="#8899aa", lw=0.7, ls="--"))
        ax.text(0, 1.03, "N", ha="center", va="bottom", fontsize=8)
        ax.text(-1.03, 0, "E", ha="right", va="center", fontsize=8)
        # the sun and the moon with their zones
        sun, moon, _ = u.onboard.sun_moon(row, fr)
        for vec, radius, colour in ((sun, ex.exclusion_sun_deg, "gold"), (moon, ex.exclusion_moon_deg, "silver")):
            if not np.any(vec):
                continue
            az, el = _az_el(fr.C_i_n @ vec)
            path = exclusion_path(float(az), float(el), radius * DEG)
            if path is not None:
                patch = PathPatch(path, facecolor=colour, alpha=0.25, edgecolor=colour, lw=0.8)
                ax.add_patch(patch)
                patch.set_clip_path(horizon)
            if el > 0:
                ax.plot(*project(az, el), "o", color=colour, ms=9, zorder=5)
        # the candidates, numbered as the actions name them
        for k in range(core.n_trackers):
            for j in range(int(n_cands[0, k])):
                c = cands[0, k, j]
                az, el = _az_el(c[C_E:C_E + 3])
                x, y = project(az, el)
                ms = max(2.0, 7.0 - 1.2 * float(c[C_MAG]))
                ax.plot(x, y, "o", color="white", ms=ms, zorder=6)
                ax.annotate(str(j + 1), (x, y), xytext=(3, 3), textcoords="offset points", fontsize=7,
                            color=TRACKER_COLOURS[k])
        # each tracker: its slew path and its boresight
        p = core.batch.tracker.params
        t = float(u.flight.time)
        g = np.empty(2)
        for k in range(core.n_trackers):
            colour = TRACKER_COLOURS[k]
            s = int(row["trk_star"][k])
            if s >= 0:
                n_pts = int(row["trk_n_points"][k])
                T = float(row["trk_slew_s"][k])
                pts = []
                for q in np.linspace(0.0, T, PATH_SAMPLES):
                    path_point(row["trk_points"][k], n_pts, float(q), p[TP_RATE], p[TP_ACCEL], g)
                    pts.append((g[0], g[1]))
                pts = np.array(pts)
                az, el = _az_el(_local(fr.C_n_b, _boresight(pts[:, 0], pts[:, 1])))
                ax.plot(*project(az, el), "-", color=colour, lw=1.2, zorder=7)
            b = _local(fr.C_n_b, _boresight(float(curs[0, k, 2]), float(curs[0, k, 3])))
            az, el = _az_el(b)
            ax.plot(*project(az, el), "+", color=colour, ms=14, mew=2, zorder=8)
            phase = ("idle", "slewing", "settling", "tracking", "lost")[int(curs[0, k, T_PHASE]) + 1]
            target = STAR_NAMES[int(curs[0, k, T_STAR])] if curs[0, k, T_STAR] >= 0 else "none"
            ax.text(-1.08, -1.02 - 0.07 * k, f"tracker {k}: {phase}, {target}", fontsize=7, color=colour)
        ax.set_title(f"{core.scenario.name}   t = {t / 3600.0:.2f} h", fontsize=9)
        # the error history
        axe = self.ax_err
        axe.clear()
        hist = u._history
        if hist["t"]:
            axe.semilogy(np.asarray(hist["t"]) / 3600.0, np.maximum(hist["error"], 1e-3), color="k", lw=1.0)
        axe.set_xlim(0.0, core.scenario.episode_s / 3600.0)
        axe.set_xlabel("time, h", fontsize=8)
        axe.set_ylabel("horizontal error, m", fontsize=8)
        axe.tick_params(labelsize=7)
        self.canvas.draw()
        frame = np.array(np.asarray(self.canvas.buffer_rgba())[:, :, :3], dtype=np.uint8, copy=True)
        if frame.shape[:2] != (self.height, self.width):
            out = np.full((self.height, self.width, 3), 255, dtype=np.uint8)
            h, w = min(self.height, frame.shape[0]), min(self.width, frame.shape[1])
            out[:h, :w] = frame[:h, :w]
            frame = out
        return frame


    def close(self) -> None:
        self.fig.clear()


def draw_track(env) -> np.ndarray:
    """A frame of the StarTrack environment ``env`` (its renderer made on the first call)."""
    if env._renderer is None:
        env._renderer = TrackRenderer()
    return env._renderer.draw(env)


__all__ = ["TrackRenderer", "draw_track"]
