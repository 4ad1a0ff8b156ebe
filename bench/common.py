"""What the benches share (imported as ``common``: a bench runs as ``python bench/NAME.py``)."""

from __future__ import annotations

import json


def write_json(path: str | None, figures: dict) -> None:
    """Write a bench's figures to ``path`` (``--json PATH``; nothing when None) and say so."""
    if path:
        with open(path, "w") as fh:
            json.dump(figures, fh, indent=2)
        print(f"wrote {path}")
