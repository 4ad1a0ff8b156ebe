"""The project on the Gymnasium that ray[rllib] 2.60 pins (1.2.2), while it runs on 1.4 by
default: the environment contract and the vector env's tests pass there too, and so do the RLlib
checks (tests/rllib_checks.py: a short PPO run, its checkpoint evaluated as ``rllib=PATH``), in a
fresh virtual environment that shadows this interpreter's Gymnasium with 1.2.2 and adds
``ray[rllib]`` at this interpreter's Ray version (everything else borrowed)."""

import importlib.metadata
import os
import subprocess
from pathlib import Path

import pytest

from venv_helpers import venv_with  # tests/venv_helpers.py

REPO = Path(__file__).resolve().parent.parent
RLLIB_GYMNASIUM = "1.2.2"
RLLIB_FLOOR = "2.60.0"  # pyproject's [rllib] extra: ray[rllib]>=2.60


def _ray_version() -> str:
    """This interpreter's Ray (the [ray] extra), so that pip adds only RLlib's own dependencies."""
    try:
        return importlib.metadata.version("ray")
    except importlib.metadata.PackageNotFoundError:
        return RLLIB_FLOOR


@pytest.fixture(scope="module")
def pinned_python(tmp_path_factory):
    return venv_with(tmp_path_factory.mktemp("pin") / "venv",
                     [f"gymnasium=={RLLIB_GYMNASIUM}", f"ray[rllib]=={_ray_version()}"])


def test_the_envs_pass_their_tests_on_the_gymnasium_rllib_pins(pinned_python):
    version = subprocess.run([pinned_python, "-c", "import gymnasium; print(gymnasium.__version__)"],
                             capture_output=True, text=True, timeout=120).stdout.strip()
    assert version == RLLIB_GYMNASIUM
    out = subprocess.run([pinned_python, "-m", "pytest", "-q", "-p", "no:cacheprovider", "tests/test_envs.py",
                          "tests/test_vector.py"], cwd=REPO, capture_output=True, text=True, timeout=1200)
    assert out.returncode == 0, out.stdout[-4000:]
    assert " passed" in out.stdout and "failed" not in out.stdout


def test_rllib_trains_and_its_checkpoint_evaluates_on_the_pins(pinned_python):
    # the Ray workers (env runners) import hale_env and agents from the source tree, as this run does
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}
    out = subprocess.run([pinned_python, "-m", "pytest", "-q", "-p", "no:cacheprovider", "tests/rllib_checks.py"],
                         cwd=REPO, env=env, capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-2000:]
    assert " passed" in out.stdout and "failed" not in out.stdout and "skipped" not in out.stdout
