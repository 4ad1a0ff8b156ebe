"""What the tests that build a virtual environment share."""

import sys
from pathlib import Path


def borrow_site_packages(env_dir: Path) -> None:
    """Let the venv at ``env_dir`` see this interpreter's installed packages after its own (when
    this interpreter is itself a venv, system_site_packages alone would show the base's): a .pth
    of plain paths, whose own .pth files (an editable install's finder) are not run."""
    import sysconfig

    own = env_dir / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
    paths = dict.fromkeys(sysconfig.get_paths()[k] for k in ("purelib", "platlib"))
    (own / "zz_borrowed.pth").write_text("".join(f"{p}\n" for p in paths))


def venv_with(env_dir: Path, requirements: list[str], timeout: float = 900.0) -> str:
    """A fresh venv at ``env_dir`` that borrows this interpreter's packages and has
    ``requirements`` installed over them (pip); returns its python. A failed install fails the test."""
    import subprocess
    import venv

    venv.create(env_dir, system_site_packages=True, with_pip=True)
    borrow_site_packages(env_dir)
    python = str(env_dir / "bin" / "python")
    out = subprocess.run([python, "-m", "pip", "install", "--quiet", *requirements], capture_output=True, text=True,
                         timeout=timeout)
    assert out.returncode == 0, out.stderr[-2000:]
    return python
