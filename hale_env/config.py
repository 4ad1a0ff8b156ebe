"""Typed, validated configuration.

Every config object is a frozen pydantic model that forbids unknown keys, so a typo in a YAML
file or an override is an error that names the key; every numeric field states its range.
Defaults are the paper's values.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError

M = TypeVar("M", bound="StrictModel")

# The project's configuration files (scenarios, IMU presets, agents, sensors, flight plans).
CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"


class ConfigError(ValueError):
    """A configuration that cannot be used; the message names every offending key."""


class StrictModel(BaseModel):
    """Base of every config: unknown keys are errors, objects are immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)

    @classmethod
    def from_dict(cls: type[M], data: dict[str, Any] | None, source: str = "config") -> M:
        """Validate a mapping; raise ConfigError naming each bad key and why."""
        try:
            return cls.model_validate(data or {})
        except ValidationError as exc:
            raise ConfigError(format_validation_error(exc, source)) from None

    @classmethod
    def from_yaml(cls: type[M], path: str | Path) -> M:
        path = Path(path)
        return cls.from_dict(read_yaml_mapping(path), source=str(path))

    def replace(self: M, **changes: Any) -> M:
        """A validated copy with some fields changed."""
        return type(self).from_dict({**self.model_dump(), **changes})


def read_yaml_mapping(path: str | Path, what: str = "a mapping of keys to values") -> dict[str, Any]:
    """The YAML file's top-level mapping ({} for an empty file); a ConfigError naming the file
    when it is not valid YAML or its top level is not a mapping (``what`` says what it should map)."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level must be {what}")
    return data


def deep_merge(base: dict, changes: dict) -> dict:
    """``base`` with ``changes`` merged in, nested mappings merged key by key; a dotted key
    (``"flight.navigator.mode"``) is the nested one. Neither argument is modified."""
    out = dict(base)
    for key, value in changes.items():
        if isinstance(key, str) and "." in key:
            head, rest = key.split(".", 1)
            key, value = head, {rest: value}
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def format_validation_error(exc: ValidationError, source: str) -> str:
    lines = [f"{source}: invalid configuration"]
    for err in exc.errors():
        key = ".".join(str(p) for p in err["loc"]) or "<root>"
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
        lines.append(f"  {key}: {msg}")
    return "\n".join(lines)


__all__ = ["StrictModel", "ConfigError", "CONFIG_DIR", "deep_merge", "read_yaml_mapping", "format_validation_error"]
