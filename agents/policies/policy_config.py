"""A hand-written policy's parameters as a YAML file: what ``hale-env tune`` writes, what
``NAME:config=PATH`` loads.

::

    # configs/policies/greedy_StarNav-v0_day-cruise.yaml (written by hale-env tune)
    policy: greedy
    env_id: hale_env/StarNav-v0
    scenario: day-cruise
    params: {sun_weight: 1.7, moon_weight: -0.4, elevation_weight: 3.1, magnitude_weight: 0.2}
    study: {...}      # the study's record: its storage, trials, seeds, value, the held-out result

``greedy:config=PATH`` (``PATH`` a file, or the name of one in ``configs/policies/`` without its
``.yaml``) builds the policy with ``params``; the file is read by the project's YAML reader
(:func:`hale_env.config.read_yaml_mapping`: no aliases, no YAML 1.1 coercions), its ``policy``
must be the spec's name and its ``env_id`` the environment's (the parameters were fitted to that
id's actions; another scenario is allowed), and every parameter is checked against the policy's
schema (:mod:`agents.policies.params`: known, finite, inside its range). An option given both in
the spec and in the file is a ValueError: one source per number.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hale_env.config import CONFIG_DIR, ConfigError, dump_yaml, read_yaml_mapping

from .params import check_params, tunable_parameters

POLICY_CONFIG_DIR = CONFIG_DIR / "policies"
KEYS = ("policy", "env_id", "scenario", "params", "study")


def resolve_config_path(text: str) -> Path:
    """A policy config's path: ``text`` itself when it names a file (or has a folder or a
    suffix), else ``configs/policies/TEXT.yaml``; a ConfigError listing the shipped ones when
    neither exists."""
    path = Path(text)
    if path.is_file() or path.suffix or len(path.parts) > 1:
        return path
    shipped = POLICY_CONFIG_DIR / f"{text}.yaml"
    if shipped.is_file():
        return shipped
    known = sorted(p.stem for p in POLICY_CONFIG_DIR.glob("*.yaml")) if POLICY_CONFIG_DIR.is_dir() else []
    raise ConfigError(f"no policy config {text!r}: not a file, nor one of configs/policies/ "
                      f"({', '.join(known) or 'none shipped'})")


def read_policy_config(text: str) -> dict[str, Any]:
    """The policy config at ``text`` (:func:`resolve_config_path`), its keys checked."""
    path = resolve_config_path(text)
    data = read_yaml_mapping(path, "a policy config (policy, env_id, params, ...)")
    unknown = sorted(set(data) - set(KEYS))
    if unknown:
        raise ConfigError(f"{path}: unknown key(s) {', '.join(unknown)}; a policy config has {', '.join(KEYS)}")
    for key in ("policy", "env_id", "params"):
        if key not in data:
            raise ConfigError(f"{path}: no {key!r}; a policy config has {', '.join(KEYS)}")
    if not isinstance(data["params"], dict):
        raise ConfigError(f"{path}: params must be a mapping of parameter names to numbers, got "
                          f"{type(data['params']).__name__}")
    for key in ("policy", "env_id"):
        if not isinstance(data[key], str):
            raise ConfigError(f"{path}: {key} must be a string, got {data[key]!r}")
    data["path"] = str(path)
    return data


def config_kwargs(name: str, cls, env, text: str) -> dict[str, Any]:
    """The keyword arguments of policy ``name`` (class ``cls``) for ``env`` from the config at
    ``text``, checked (module docstring)."""
    data = read_policy_config(text)
    where = data["path"]
    if data["policy"] != name:
        raise ConfigError(f"{where}: a config of policy {data['policy']!r}, given to {name!r}")
    env_id = getattr(getattr(env, "spec", None), "id", None)
    if env_id is not None and data["env_id"] != env_id:
        raise ConfigError(f"{where}: its parameters were fitted to {data['env_id']}, not {env_id} (another id "
                          f"chooses other actions); tune it on {env_id}")
    try:
        return check_params(tunable_parameters(cls, env), data["params"], where)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def write_policy_config(path: str | Path, policy: str, env_id: str, scenario: str, params: dict,
                        study: dict | None = None) -> Path:
    """Write a policy config (atomically: a temporary file, then a rename)."""
    from ..common import atomic_write

    path = Path(path)
    body = {"policy": policy, "env_id": env_id, "scenario": scenario, "params": params}
    if study is not None:
        body["study"] = study
    text = (f"# {policy} on {env_id} / {scenario}, written by hale-env tune: load it as {policy}:config=PATH (this "
            f"file), or {policy}:config={path.stem} from configs/policies/\n" + dump_yaml(body, sort_keys=False))
    atomic_write(path, text)
    return path


__all__ = ["POLICY_CONFIG_DIR", "config_kwargs", "read_policy_config", "resolve_config_path", "write_policy_config"]
