"""What the benches share (imported as ``common``: a bench runs as ``python bench/NAME.py``)."""

from __future__ import annotations

import json
import platform


def write_json(path: str | None, figures: dict) -> None:
    """Write a bench's figures to ``path`` (``--json PATH``; nothing when None) and say so."""
    if path:
        with open(path, "w") as fh:
            json.dump(figures, fh, indent=2)
        print(f"wrote {path}")


def cpu_name() -> str:
    """The processor's model name (Linux's /proc/cpuinfo), else what ``platform`` knows."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()
