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
        try:
            data = yaml.safe_load(path.read_text())
        except yaml.YAMLError as exc:
            raise ConfigError(f"{path}: not valid YAML: {exc}") from None
        if data is not None and not isinstance(data, dict):
            raise ConfigError(f"{path}: the top level must be a mapping of keys to values")
        return cls.from_dict(data, source=str(path))

    def replace(self: M, **changes: Any) -> M:
        """A validated copy with some fields changed."""
        return type(self).from_dict({**self.model_dump(), **changes})


def format_validation_error(exc: ValidationError, source: str) -> str:
    lines = [f"{source}: invalid configuration"]
    for err in exc.errors():
        key = ".".join(str(p) for p in err["loc"]) or "<root>"
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
        lines.append(f"  {key}: {msg}")
    return "\n".join(lines)


__all__ = ["StrictModel", "ConfigError", "format_validation_error"]
