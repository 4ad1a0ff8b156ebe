"""The project on the Gymnasium that ray[rllib] 2.60 pins (1.2.2), while it runs on 1.4 by
default: the environment contract and the vector env's tests pass there too, in a fresh virtual
environment that shadows this interpreter's Gymnasium with 1.2.2 (everything else borrowed)."""

import subprocess
import venv
from pathlib import Path

from venv_helpers import borrow_site_packages  # tests/venv_helpers.py

REPO = Path(__file__).resolve().parent.parent
RLLIB_GYMNASIUM = "1.2.2"



def test_the_envs_pass_their_tests_on_the_gymnasium_rllib_pins(tmp_path):
    env_dir = tmp_path / "venv"
    venv.create(env_dir, system_site_packages=True, with_pip=True)
    borrow_site_packages(env_dir)
    python = str(env_dir / "bin" / "python")
    out = subprocess.run([python, "-m", "pip", "install", "--quiet", f"gymnasium=={RLLIB_GYMNASIUM}"],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    version = subprocess.run([python, "-c", "import gymnasium; print(gymnasium.__version__)"], capture_output=True,
                             text=True, timeout=120).stdout.strip()
    assert version == RLLIB_GYMNASIUM
    out = subprocess.run([python, "-m", "pytest", "-q", "-p", "no:cacheprovider", "tests/test_envs.py",
                          "tests/test_vector.py"], cwd=REPO, capture_output=True, text=True, timeout=1200)
    assert out.returncode == 0, out.stdout[-4000:]
    assert " passed" in out.stdout and "failed" not in out.stdout
