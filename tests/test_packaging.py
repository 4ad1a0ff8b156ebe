"""hale-env installs anywhere: the sdist and the wheel carry configs/, and the wheel, installed
into a fresh virtual environment and run from a folder outside the repository, makes and steps
every id x scenario and runs the CLI's reproduce and evaluate."""

import os
import subprocess
import sys
import tarfile
import tomllib
import venv
import zipfile
from pathlib import Path

from venv_helpers import borrow_site_packages  # tests/venv_helpers.py


REPO = Path(__file__).resolve().parent.parent



def test_pyproject_lists_every_package_of_the_tree():
    listed = set(tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    tree = {".".join(p.parent.relative_to(REPO).parts) for top in ("hale_env", "agents")
            for p in (REPO / top).rglob("__init__.py") if "__pycache__" not in p.parts}
    assert listed == tree | {"hale_env.configs"}, "pyproject.toml's packages must match the tree"


def _run(cmd, cwd, env=None, timeout=900):
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, f"{' '.join(map(str, cmd))} failed:\n{out.stdout[-3000:]}\n{out.stderr[-3000:]}"
    return out.stdout


CHECK = r"""
import sys, gymnasium, numpy as np
import hale_env
from hale_env.config import CONFIG_DIR
from hale_env.envs import NAV_IDS as ENV_IDS  # the StarNav ids: StarTrack-v0's contract is tests/test_star_track.py
from hale_env.envs.actions import sample_allowed
from hale_env.scenario import SCENARIO_DIR
prefix = sys.argv[1]
assert hale_env.__file__.startswith(prefix), ("not the wheel's hale_env", hale_env.__file__)
assert str(CONFIG_DIR).startswith(prefix), ("configs not from the wheel", CONFIG_DIR)
scenarios = sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))
assert scenarios == ["dawn-24h", "day-cruise", "day-cruise-south", "day-random", "day-track", "night-track",
                     "paper-night"], scenarios
track = ["day-track", "night-track"]
cases = [(e, sc) for e in sorted(ENV_IDS) for sc in scenarios if sc not in track]
cases += [("hale_env/StarTrack-v0", sc) for sc in track]
for env_id, sc in cases:
        env = gymnasium.make(env_id, scenario=sc, episode_s=120.0)
        obs, _ = env.reset(seed=0)
        for _ in range(2):
            m = env.unwrapped.action_masks()
            obs, r, te, tr, info = env.step(sample_allowed(env.action_space, m, np.random.default_rng(0)))
            assert env.observation_space.contains(obs) and np.isfinite(r)
        env.close()
        print("ok", env_id, sc)
"""


def test_the_wheel_installs_in_a_fresh_venv_and_runs_from_outside_the_repository(tmp_path):
    dist = tmp_path / "dist"
    # the sdist, then the wheel built from it (as pip builds from an sdist): both must carry configs/
    _run([sys.executable, "-m", "build", "--no-isolation", "--outdir", str(dist), str(REPO)], cwd=tmp_path)
    (sdist,), (wheel,) = dist.glob("*.tar.gz"), dist.glob("*.whl")
    with tarfile.open(sdist) as t:
        assert any(n.endswith("configs/scenarios/day-cruise.yaml") for n in t.getnames())
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
    for kind in ("scenarios", "imu", "agents", "sensors", "flight"):
        assert any(n.startswith(f"hale_env/configs/{kind}/") and n.endswith(".yaml") for n in names), kind
    committed = sorted(p.name for p in (REPO / "agents" / "models").glob("*.zip"))
    assert committed and all(f"agents/models/{name}" in names for name in committed), "the wheel lacks a committed model"
    # a fresh venv: its own site-packages first; the heavy dependencies (numba, torch...) are
    # borrowed from this interpreter's, and the wheel goes in without them (--no-deps)
    env_dir = tmp_path / "venv"
    venv.create(env_dir, system_site_packages=True, with_pip=True)
    borrow_site_packages(env_dir)
    python = env_dir / "bin" / "python"
    _run([python, "-m", "pip", "install", "--no-deps", "--no-index", "--quiet", str(wheel)], cwd=tmp_path)
    site = _run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd=tmp_path).strip()
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = _run([python, "-c", CHECK, site], cwd=outside, env=env)
    assert out.count("ok ") == 3 * 5 + 2, out  # every StarNav id x its scenarios, StarTrack-v0 x its two
    hale = env_dir / "bin" / "hale-env"
    _run([hale, "reproduce", "fig10", "--out", str(outside / "fig10"), "--no-plot", "--no-progress"], cwd=outside,
         env=env)
    assert (outside / "fig10" / "fig10.json").is_file()
    _run([hale, "evaluate", "--env", "hale_env/StarNav-v0", "--scenario", "day-cruise", "--policies",
          "fixed,greedy,ppo=builtin:StarNav-v0", "--episodes", "2", "--override", "episode_s=300", "--out",
          str(outside / "eval"), "--no-plot", "--no-progress"], cwd=outside, env=env)
    assert (outside / "eval" / "evaluation.json").is_file()  # the committed model, found in the wheel
