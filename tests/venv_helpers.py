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
