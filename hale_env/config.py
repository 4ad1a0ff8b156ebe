"""Typed, validated configuration.

Every config object is a frozen pydantic model that forbids unknown keys, so a typo in a YAML
file or an override is an error that names the key; every numeric field states its range.
Defaults are the paper's values.
"""

from __future__ import annotations

import math
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError, field_validator

M = TypeVar("M", bound="StrictModel")

def _config_dir() -> Path:
    """The project's configuration files (scenarios, IMU presets, agents, sensors, flight plans):
    the wheel's copy, package data of ``hale_env.configs`` found through ``importlib.resources``;
    in a source checkout or an editable install, the repository's top-level ``configs/``, the one
    source the wheel is built from."""
    from importlib.resources import files

    packaged = files("hale_env") / "configs"
    if packaged.is_dir():
        return Path(str(packaged))
    return Path(__file__).resolve().parent.parent / "configs"


CONFIG_DIR = _config_dir()


class ConfigError(ValueError):
    """A configuration that cannot be used; the message names every offending key."""


def _number_shape(annotation) -> str | None:
    """"scalar" for an int or float field (optional or not), "sequence" for a tuple or list of
    them, None otherwise."""
    origin = typing.get_origin(annotation)
    if annotation in (int, float):
        return "scalar"
    if origin in (typing.Union, types.UnionType):
        shapes = {_number_shape(a) for a in typing.get_args(annotation) if a is not type(None)}
        return shapes.pop() if len(shapes) == 1 else None
    if origin in (tuple, list):
        args = [a for a in typing.get_args(annotation) if a is not Ellipsis]
        return "sequence" if args and all(a in (int, float) for a in args) else None
    if origin is typing.Annotated:
        return _number_shape(typing.get_args(annotation)[0])
    return None


def _not_a_number(v) -> str | None:
    if isinstance(v, bool):
        return f"{v!r} is a boolean, not a number"
    if isinstance(v, str):
        return f"{v!r} is text, not a number"
    if isinstance(v, float) and not math.isfinite(v):
        return f"{v!r} is not a finite number"
    return None


class StrictModel(BaseModel):
    """Base of every config: unknown keys are errors, objects are immutable, numbers are numbers
    (a boolean, YAML's ``yes`` included, or a text is not one; NaN and infinities are refused)."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True, allow_inf_nan=False)
    # per field, what to say beside "not a finite number" (a model that knows why a value is wrong)
    non_finite_hints: typing.ClassVar[dict[str, str]] = {}

    @field_validator("*", mode="before")
    @classmethod
    def _numbers_are_numbers(cls, value, info):
        field = cls.model_fields.get(info.field_name)
        shape = _number_shape(field.annotation) if field is not None else None
        if shape == "scalar":
            why = _not_a_number(value)
        elif shape == "sequence" and isinstance(value, (list, tuple)):
            why = next((f"element {k}: {w}" for k, w in ((k, _not_a_number(x)) for k, x in enumerate(value)) if w),
                       None)
        else:
            why = None
        if why:
            hint = cls.non_finite_hints.get(info.field_name)
            raise ValueError(f"{why}: {hint}" if hint and "finite" in why else why)
        return value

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


class _UniqueKeyLoader(yaml.SafeLoader):
    """YAML's safe loader, refusing a key given twice in one mapping (YAML says keys are unique;
    PyYAML would keep the last one without a word)."""


def _mapping_without_duplicates(loader, node, deep=False):
    seen = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise ConfigError(f"duplicate key {key!r} (line {seen[key] + 1} and line {key_node.start_mark.line + 1})")
        seen[key] = key_node.start_mark.line
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping_without_duplicates)


def read_yaml_mapping(path: str | Path, what: str = "a mapping of keys to values") -> dict[str, Any]:
    """The YAML file's top-level mapping; a ConfigError naming the file when it is not a file,
    not UTF-8 text, not valid YAML, empty (or only comments, or null), holds a key twice, or its
    top level is not a mapping (``what`` says what it should map)."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{path}: is a folder, not a YAML file")
    if not path.is_file():
        raise ConfigError(f"{path}: no such file")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    if data is None:
        raise ConfigError(f"{path}: the file is empty (or holds only comments or null); it must be {what}")
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level must be {what}, got {type(data).__name__}")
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
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
        elif "input" in err and not isinstance(err["input"], (dict, BaseModel)) and err["type"] != "value_error":
            msg = f"{msg} (got {err['input']!r})"
        lines.append(f"  {key}: {msg}")
    return "\n".join(lines)


__all__ = ["StrictModel", "ConfigError", "CONFIG_DIR", "deep_merge", "read_yaml_mapping", "format_validation_error"]
