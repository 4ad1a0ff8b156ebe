"""Tests of the frame renderer (hale_env/envs/render/)."""

import dataclasses
import math
import subprocess
import sys
import warnings

import numpy as np
import pytest

from hale_env.envs import render as R
from hale_env.envs.render import COLORS, RenderState, Renderer
from hale_env.units import HOUR

DEG = math.pi / 180.0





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
        b = R.geometry._enu(az[j], el[j])
        e_az, e_el = R.geometry._local_axes(az[j], el[j])
        h = math.tan(1.4 * DEG)
        u = rng.uniform(-h, h, k)
        v = rng.uniform(-h, h, k)
        d = b[None, :] + u[:, None] * e_el[None, :] + v[:, None] * e_az[None, :]
        saz, sel = R.geometry._az_el(d)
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


def rgb(hex_color):
    h = hex_color.lstrip("#")
    return np.array([int(h[i:i + 2], 16) for i in (0, 2, 4)], dtype=float)


def near_color(frame, col, row, color, half=3, tol=40.0):
    """Boolean mask of the pixels within `half` of (col, row) whose colour is within tol."""
    c, r = int(round(col)), int(round(row))
    patch = frame[max(r - half, 0):r + half + 1, max(c - half, 0):c + half + 1].astype(float)
    return np.linalg.norm(patch - rgb(color), axis=-1) < tol


def quiet_state(**kw):
    """A state with the sensors far from the sun/moon test positions and nothing else."""
    base = dict(
        time_s=3600.0, episode_s=6 * 3600.0, title="test",
        sensor_az_el=np.array([[0.0, 70.0], [120.0, 70.0], [240.0, 70.0]]) * DEG,
        sensor_roll=np.zeros(3), fov_deg=np.full(3, 3.0), active=np.ones(3, bool),
        excluded=np.zeros(3, bool), limiting_magnitude=np.full(3, 7.0),
        sun_az_el=None, moon_az_el=None,
    )
    base.update(kw)
    return RenderState(**base)


@pytest.fixture(scope="module")
def renderer():
    r = Renderer()
    yield r
    r.close()


def test_frame_shape_dtype_and_fresh(renderer):
    s = example_state()
    f1 = renderer.draw(s)
    f2 = renderer.draw(s)
    assert f1.shape == (480, 1000, 3) and f1.dtype == np.uint8
    assert f1 is not f2 and not np.shares_memory(f1, f2)
    assert not np.shares_memory(f1, np.asarray(renderer._canvas.buffer_rgba()))
    assert np.array_equal(f1, f2)  # same state, same picture
    f1[:] = 0
    assert renderer.draw(s).any()
    # the frame is not blank: the sky disc and the history are drawn
    assert (np.linalg.norm(f2.astype(float) - rgb(COLORS["sky"]), axis=-1) < 10).mean() > 0.1


def test_other_size():
    r = Renderer(width=640, height=360, dpi=80)
    f = r.draw(example_state())
    r.close()
    assert f.shape == (360, 640, 3) and f.dtype == np.uint8


@pytest.mark.parametrize("az_deg, el_deg", [(135.0, 30.0), (300.0, 62.0), (20.0, 8.0)])
def test_sun_drawn_at_projected_location(renderer, az_deg, el_deg):
    sun = np.array([az_deg, el_deg]) * DEG
    frame = renderer.draw(quiet_state(sun_az_el=sun, exclusion_sun_deg=20.0))
    col, row = renderer.sky_to_pixel(*sun)
    assert near_color(frame, col, row, COLORS["sun"], half=2).all()
    # the opposite point of the sky has no sun colour
    col2, row2 = renderer.sky_to_pixel(sun[0] + math.pi, sun[1])
    assert not near_color(frame, col2, row2, COLORS["sun"], half=4).any()


def test_chart_orientation_north_up_east_left(renderer):
    c0, r0 = renderer.sky_to_pixel(0.0, math.pi / 2)
    cn, rn = renderer.sky_to_pixel(0.0, 0.0)
    ce, re_ = renderer.sky_to_pixel(math.pi / 2, 0.0)
    assert rn < r0 - 100 and abs(cn - c0) < 1  # North up
    assert ce < c0 - 100 and abs(re_ - r0) < 1  # East left
    # azimuthal equidistant: elevation 45 deg is half way to the horizon
    c45, _ = renderer.sky_to_pixel(math.pi / 2, math.pi / 4)
    assert c45 == pytest.approx(0.5 * (c0 + ce), abs=0.5)
    # the moon too
    moon = np.array([250.0, 40.0]) * DEG
    frame = renderer.draw(quiet_state(moon_az_el=moon))
    assert near_color(frame, *renderer.sky_to_pixel(*moon), COLORS["moon"], half=2).all()


@pytest.mark.parametrize("active", [True, False])
def test_excluded_sensor_drawn_in_excluded_colour(renderer, active):
    where = np.array([60.0, 45.0]) * DEG
    az_el = np.array([[0.0, 70.0], [60.0, 45.0], [240.0, 70.0]]) * DEG
    act = np.array([True, active, True])
    col, row = renderer.sky_to_pixel(*where)

    frame = renderer.draw(quiet_state(sensor_az_el=az_el, active=act,
                                      excluded=np.array([False, True, False])))
    red = near_color(frame, col, row, COLORS["excluded"], half=10, tol=60)
    assert red.sum() >= 8

    frame = renderer.draw(quiet_state(sensor_az_el=az_el, active=act, excluded=np.zeros(3, bool)))
    assert near_color(frame, col, row, COLORS["excluded"], half=10, tol=60).sum() == 0
    other = COLORS["active"] if active else COLORS["off"]
    assert near_color(frame, col, row, other, half=10, tol=60).sum() >= 8


def test_empty_history_and_below_horizon_sun(renderer):
    s = quiet_state(sun_az_el=np.array([100.0 * DEG, -12.3 * DEG]),
                    moon_az_el=np.array([10.0 * DEG, -40.0 * DEG]), time_s=0.0)
    assert len(s.hist_t_s) == 0
    frame = renderer.draw(s)
    assert frame.shape == (480, 1000, 3)
    assert renderer._sun_legend.get_text() == "sun below horizon (el -12.3 deg)"
    assert renderer._moon_legend.get_text() == "moon below horizon (el -40.0 deg)"
    assert not renderer._sun_disc.get_visible()
    # the exclusion cap of a sun 12 deg down pokes 18 deg above the horizon
    col, row = renderer.sky_to_pixel(100.0 * DEG, 10.0 * DEG)
    patch = frame[int(row) - 2:int(row) + 3, int(col) - 2:int(col) + 3].astype(float)
    sky = rgb(COLORS["sky"])
    assert np.all(patch[..., 0] > sky[0] + 15)  # tinted by the translucent sun colour
    # no sun or moon at all, one-row history, NaN error: still draws
    one = quiet_state(hist_t_s=[600.0], hist_error_m=[np.nan], hist_stars=[[1, 2, 3]],
                      hist_cost=[0.0], hist_active=[[True, False, True]])
    assert renderer.draw(one).shape == (480, 1000, 3)


def test_zenith_and_horizon_fields_and_exclusion_geometry():
    # a square field's corners are atan(sqrt(2) tan(h)) from the boresight
    for az, el in [(0.3, math.pi / 2), (2.0, 0.02), (4.0, 0.7)]:
        out = R.field_outline(az, el, 0.4, 3.0, samples_per_edge=8)
        assert out.shape == (33, 2) and np.allclose(out[0], out[-1])
        x0, y0 = R.project(az, el)
        r = np.hypot(out[:, 0] - x0, out[:, 1] - y0)
        assert r.max() < 3.0 / 90 * 1.7
    # roll convention round trip
    az, el, roll = 1.1, 0.5, 0.3
    b = R.geometry._enu(az, el)
    e_az, e_el = R.geometry._local_axes(az, el)
    edge = math.cos(roll) * e_el + math.sin(roll) * e_az
    got = R.az_el_roll_from_axes(b, edge)
    assert np.allclose(got, (az, el, roll))
    # exclusion caps
    assert R.exclusion_path(1.0, -0.5, 0.3) is None  # wholly below the horizon
    p = R.exclusion_path(1.0, 0.5, 0.3)
    assert p.contains_point(R.project(1.0, 0.5))
    assert not p.contains_point(R.project(1.0 + math.pi, 0.5))
    # a cap that contains the nadir is the outside of its projected rim: a square with a hole
    nadir = R.exclusion_path(200 * DEG, -40 * DEG, 60 * DEG)
    assert (nadir.codes == nadir.MOVETO).sum() == 2


def test_nadir_cap_rendered_as_the_part_above_the_horizon(renderer):
    # sun 40 deg down, 60 deg exclusion: the cap reaches 20 deg up at the sun's azimuth
    s = quiet_state(sun_az_el=np.array([200.0, -40.0]) * DEG, exclusion_sun_deg=60.0)
    frame = renderer.draw(s).astype(float)
    sky = rgb(COLORS["sky"])

    def tinted(az_deg, el_deg):
        col, row = renderer.sky_to_pixel(az_deg * DEG, el_deg * DEG)
        return frame[int(row), int(col), 0] > sky[0] + 15

    assert tinted(200, 10) and tinted(200, 3) and tinted(170, 5)
    # (points off the rings and spokes of the chart)
    assert not tinted(200, 36) and not tinted(20, 45) and not tinted(20, 5) and not tinted(10, 80)


def test_the_history_panel_redraws_as_it_grows():
    """Fifty frames of a growing history, on one renderer: each frame is fresh and the history
    part changes as rows are added (the artists are reused, their data replaced). The time per
    frame is bench/bench_render.py's."""
    r = Renderer()
    full = example_state(n_steps=50)
    frames = []
    for n in (1, 25, 50):
        s = dataclasses.replace(
            full, time_s=float(full.hist_t_s[n - 1]), hist_t_s=full.hist_t_s[:n],
            hist_error_m=full.hist_error_m[:n], hist_stars=full.hist_stars[:n],
            hist_cost=full.hist_cost[:n], hist_active=full.hist_active[:n],
        )
        frames.append(r.draw(s))
    r.close()
    assert all(f.shape == (480, 1000, 3) for f in frames)
    right = slice(700, 1000)  # the history panels
    assert not np.array_equal(frames[0][:, right], frames[1][:, right])
    assert not np.array_equal(frames[1][:, right], frames[2][:, right])


def test_show_headless_writes_png_and_warns_once(monkeypatch, tmp_path):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.setattr(R.viewer.tempfile, "tempdir", str(tmp_path))
    v = R.HumanViewer()
    frame = Renderer(width=200, height=100).draw(example_state())
    with pytest.warns(RuntimeWarning, match="no GUI backend"):
        v.show(frame)
    from PIL import Image

    assert v.png_path is not None and v.png_path.startswith(str(tmp_path))
    assert np.array_equal(np.asarray(Image.open(v.png_path)), frame)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # warned once: no more warnings
        v.show(frame[::-1])
        assert np.array_equal(np.asarray(Image.open(v.png_path)), frame[::-1])  # latest frame
    with warnings.catch_warnings(record=True):
        v.show(np.zeros((3, 3)))  # garbage never raises
        v.show("not a frame")
    v.show(frame)  # and does not stop later frames
    assert np.array_equal(np.asarray(Image.open(v.png_path)), frame)
    v.close()
    R.show(frame)  # the module-level viewer


def test_headless_subprocess_without_pyplot():
    code = (
        "import sys\n"
        "import numpy as np\n"
        "from hale_env.envs.render import Renderer, RenderState\n"
        "s = RenderState(time_s=60.0, episode_s=3600.0, title='t', sensor_az_el=np.full((3, 2), 1.0),\n"
        "                sensor_roll=np.zeros(3), fov_deg=np.full(3, 3.0), active=np.ones(3, bool),\n"
        "                excluded=np.zeros(3, bool), limiting_magnitude=np.full(3, 7.0))\n"
        "f = Renderer().draw(s)\n"
        "assert f.shape == (480, 1000, 3)\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
        "print('ok')\n"
    )
    env = {k: v for k, v in __import__("os").environ.items() if k not in ("DISPLAY", "MPLBACKEND")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"
