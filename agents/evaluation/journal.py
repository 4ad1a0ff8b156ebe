"""An evaluation's episodes as they end: ``OUT/evaluation.episodes.jsonl``, so that nothing flown
is lost when a run is cut short and ``hale-env evaluate --resume`` goes on from where it stopped.

The journal is JSON lines, each appended and flushed to disk as it is written: the first line
names the run (``{"journal": "hale-env evaluation", "format_version": 1, "run": {...}}``: the
environment id, scenario, overrides, first seed, episodes and the policy specs), every other line
is one episode's record (:class:`~agents.evaluation.episode.EpisodeResult`: policy, seed, metrics,
the decisions' times and errors with their dtypes, the policy's decision time). JSON writes a
float by its shortest repr, which reads back to the same float: an episode read back is the
episode flown, bit for bit, so a resumed run's report is the uncut run's.

A line cut short by a crash (the last one, written without its newline) is dropped on reading, and
the file is cut back to its last whole line before anything is appended.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from .episode import EpisodeResult

JOURNAL_NAME = "evaluation.episodes.jsonl"
KIND = "hale-env evaluation"
FORMAT_VERSION = 1


def journal_path(out_dir: str | Path) -> Path:
    return Path(out_dir) / JOURNAL_NAME


def record_to_json(r: EpisodeResult) -> dict[str, Any]:
    return {"policy": r.policy, "seed": int(r.seed), "metrics": r.metrics,
            "t_h": np.asarray(r.t_h).tolist(), "t_h_dtype": str(np.asarray(r.t_h).dtype),
            "error_m": np.asarray(r.error_m).tolist(), "error_m_dtype": str(np.asarray(r.error_m).dtype),
            "decision_s": r.decision_s}


def record_from_json(d: dict[str, Any]) -> EpisodeResult:
    return EpisodeResult(d["policy"], int(d["seed"]), dict(d["metrics"]),
                         np.asarray(d["t_h"], dtype=d["t_h_dtype"]), np.asarray(d["error_m"], dtype=d["error_m_dtype"]),
                         d.get("decision_s"))


def read_journal(path: str | Path) -> tuple[dict[str, Any] | None, list[EpisodeResult], int]:
    """(the run it names, its episodes, the byte length of its whole lines) of the journal at
    ``path``; (None, [], 0) when there is none. A damaged line other than a last one cut short is
    a ValueError naming the file and the line."""
    path = Path(path)
    if not path.exists():
        return None, [], 0
    data = path.read_bytes()
    whole = data.rfind(b"\n") + 1  # a last line without its newline was cut short: dropped
    lines = data[:whole].splitlines()
    if not lines:
        return None, [], 0
    try:
        head = json.loads(lines[0])
    except ValueError:
        raise ValueError(f"{path}: line 1 is not the journal's header (not JSON)") from None
    if not isinstance(head, dict) or head.get("journal") != KIND:
        raise ValueError(f"{path}: not a hale-env evaluation journal (its first line names no run)")
    records = []
    for k, line in enumerate(lines[1:], start=2):
        try:
            records.append(record_from_json(json.loads(line)))
        except (ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"{path}: line {k} is not an episode's record ({type(exc).__name__}: {exc})") from None
    return head["run"], records, whole


class Journal:
    """The journal of one run, opened for appending (:meth:`append` writes and flushes a record)."""

    def __init__(self, path: str | Path, run: dict[str, Any], keep_bytes: int = 0):
        self.path = Path(path)
        if keep_bytes:
            with open(self.path, "r+b") as fh:  # a line cut short by a crash goes before we append
                fh.truncate(keep_bytes)
            self._fh = open(self.path, "a", encoding="utf-8")
        else:
            self._fh = open(self.path, "w", encoding="utf-8")
            self._write({"journal": KIND, "format_version": FORMAT_VERSION, "run": run})

    def _write(self, obj: dict) -> None:
        self._fh.write(json.dumps(obj, allow_nan=False) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def append(self, record: EpisodeResult) -> None:
        self._write(record_to_json(record))

    def extend(self, records: Iterable[EpisodeResult]) -> None:
        for r in records:
            self.append(r)

    def close(self) -> None:
        self._fh.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


__all__ = ["JOURNAL_NAME", "Journal", "journal_path", "read_journal", "record_from_json", "record_to_json"]
