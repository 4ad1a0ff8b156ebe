"""What a trained model of either backend (Stable-Baselines3, RLlib) records and is checked by.

* :func:`run_dir`, the run's own folder ``OUT/NAME`` (``NAME_2``, ``NAME_3`` ... when taken);
* :func:`versions`, the versions of the packages a run used;
* :func:`train_command`, the ``hale-env train`` command line a model records (its overrides as
  ``--override KEY=VALUE``, the value in YAML's flow style, as the CLI parses it back);
* :func:`describe_space` / :func:`space_from_description`, a space in the metadata and back;
* :func:`scenario_change`, whether the scenario a model was trained on still resolves to the
  configuration recorded at training (a model trained before its scenario's physics changed no
  longer fits it);
* :func:`check_env_id`, a ValueError naming the hale-env ids for an id Gymnasium does not know;
* :class:`ModelFileError` and :class:`UntrustedModelError`, a model file that cannot be read, or
  whose loading would unpickle (run code) and was not trusted;
* :func:`atomic_write` and :func:`atomic_open`, a file written whole or not at all (a temporary
  file in the same folder, flushed to disk, then renamed over the target with ``os.replace``: a
  run cut short leaves the old file or the new one, never half of one).

Nothing here imports a learning library: both backends, and the evaluation harness, build on it.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import platform
import shlex
import tempfile
from pathlib import Path
from typing import Any, Iterable

import gymnasium as gym
import numpy as np
from gymnasium import spaces


def check_env_id(env_id: str) -> None:
    """ValueError listing the hale-env ids when ``env_id`` is not a registered Gymnasium id."""
    if env_id not in gym.registry:
        from hale_env.envs import ENV_IDS

        raise ValueError(f"unknown environment id {env_id!r}; hale-env ids: {', '.join(ENV_IDS)}")


# --- model files ---------------------------------------------------------------------------------

class ModelFileError(ValueError):
    """A model file that cannot be read as one: the message names the file and what is wrong."""


class UntrustedModelError(ModelFileError):
    """A model whose loading would unpickle (run code from the file), refused without ``trust=True``."""


# --- files written whole or not at all ------------------------------------------------------------

@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w", **kwargs):
    """A file object writing to a temporary file beside ``path``, renamed over ``path`` when the
    block ends without error (flushed and fsync'ed first); on an error (a full disk, say) the
    temporary file is removed and ``path`` keeps what it held."""
    path = Path(path)
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open writes a whole file: mode 'w' or 'wb', not {mode!r}")
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.chmod(tmp, path.stat().st_mode & 0o7777 if path.exists() else 0o666 & ~_umask())
        with os.fdopen(fd, mode, **kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: str | Path, data: bytes | str) -> Path:
    """``data`` written to ``path`` whole or not at all (:func:`atomic_open`)."""
    with atomic_open(path, "wb" if isinstance(data, bytes) else "w") as fh:
        fh.write(data)
    return Path(path)


# --- a run's folder, versions and command line ---------------------------------------------------

def run_dir(out_dir: Path, name: str) -> Path:
    """A new folder ``out_dir/name``, or ``name_2``, ``name_3`` ... when taken (a run never
    overwrites another)."""
    path, k = out_dir / name, 1
    while path.exists():
        k += 1
        path = out_dir / f"{name}_{k}"
    path.mkdir(parents=True)
    return path


def versions(packages: Iterable[str]) -> dict[str, str]:
    """hale_env's version, then each of ``packages`` (importable names), numpy's and Python's."""
    import hale_env

    out = {"hale_env": hale_env.__version__}
    for name in packages:
        out[name] = importlib.import_module(name).__version__
    out.update(numpy=np.__version__, python=platform.python_version())
    return out


def override_words(overrides: dict | None) -> list[str]:
    """``--override KEY=VALUE`` per scenario override, the value in YAML's flow style (what the
    CLI's ``--override`` reads back to the same value)."""
    import yaml

    words: list[str] = []
    for key, value in (overrides or {}).items():
        text = yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()
        words += ["--override", f"{key}={text}"]
    return words


def train_command(words: Iterable[str]) -> str:
    """``hale-env train WORDS...`` as one shell-quoted line."""
    return shlex.join(["hale-env", "train", *map(str, words)])


# --- spaces in the metadata --------------------------------------------------------------------

def describe_space(space: spaces.Space) -> dict[str, Any]:
    """A JSON description of a space, enough to rebuild it (:func:`space_from_description`)."""
    if isinstance(space, spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n), "start": int(space.start), "repr": repr(space)}
    if isinstance(space, spaces.MultiDiscrete):
        return {"type": "MultiDiscrete", "nvec": space.nvec.tolist(), "repr": repr(space)}
    if isinstance(space, spaces.Box):
        return {"type": "Box", "shape": list(space.shape), "dtype": str(space.dtype),
                "low": space.low.tolist(), "high": space.high.tolist(), "repr": repr(space)}
    raise TypeError(f"no description for space {space}")


def space_from_description(d: dict[str, Any]) -> spaces.Space:
    if d["type"] == "Discrete":
        return spaces.Discrete(d["n"], start=d.get("start", 0))
    if d["type"] == "MultiDiscrete":
        return spaces.MultiDiscrete(d["nvec"])
    if d["type"] == "Box":
        return spaces.Box(np.array(d["low"], dtype=d["dtype"]), np.array(d["high"], dtype=d["dtype"]),
                          dtype=d["dtype"])
    raise ValueError(f"unknown space type {d['type']!r}")


# --- does a model still fit its scenario ---------------------------------------------------------

def _differences(old: Any, new: Any, prefix: str = "") -> list[str]:
    """The dotted keys at which two JSON-like values differ."""
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for key in sorted(set(old) | set(new), key=str):
            out += _differences(old.get(key), new.get(key), f"{prefix}{key}.")
        return out
    return [] if old == new else [prefix.rstrip(".") or "<root>"]


def scenario_change(meta: dict[str, Any]) -> str | None:
    """None if the scenario a model was trained on (its name and overrides in the metadata)
    still resolves to the configuration recorded at training; else what changed. A model trained
    before a scenario's physics changed (say its IMU) no longer fits it."""
    from hale_env.config import ConfigError
    from hale_env.scenario import ScenarioConfig, load_scenario

    recorded = meta.get("scenario_config")
    name = meta.get("scenario", "?")
    if recorded is None:
        return (f"its metadata records no scenario configuration (saved before hale-env recorded it), so it cannot "
                f"be checked against scenario {name!r} as the scenario is now")
    try:
        current = load_scenario(name, **(meta.get("overrides") or {})).model_dump(mode="json")
    except ConfigError as exc:
        return f"its scenario {name!r} no longer loads: {exc}"
    try:
        # a key added to the scenarios since (absent from the record) takes its default, which
        # keeps the behaviour the model was trained on: only a value the model saw can be stale
        recorded = ScenarioConfig.from_dict(recorded, source="the model's recorded scenario").model_dump(mode="json")
    except ConfigError:
        pass  # a key removed or renamed since: compared as recorded, it shows as a change
    changed = _differences(recorded, current)
    if changed:
        more = f" and {len(changed) - 6} more" if len(changed) > 6 else ""
        return f"scenario {name!r} has changed since it was trained: {', '.join(changed[:6])}{more}"
    return None


__all__ = ["ModelFileError", "UntrustedModelError", "atomic_open", "atomic_write", "check_env_id", "describe_space", "override_words", "run_dir", "scenario_change", "space_from_description",
           "train_command", "versions"]
