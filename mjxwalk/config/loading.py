"""Configs from YAML: loading, ``--set`` overrides and type checks, then validation.

``load`` and ``from_dict`` build a ``Config`` from a mapping, checking every value against its
field's type (an int is accepted where a float is expected) and then every section's ranges; an
unknown key, a wrong type or a bad value raises ``ConfigError`` with a one-line message naming the
key, which the CLIs print without a traceback. ``to_dict`` is the way back, for ``config.yaml``.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from pathlib import Path
from typing import Any

import yaml

from mjxwalk.config.schema import Config
from mjxwalk.errors import ConfigError


def _coerce(value: Any, annotation: Any, where: str) -> Any:
    """Checks ``value`` against a field's type; ints are accepted where floats are expected."""
    if dataclasses.is_dataclass(annotation):
        if not isinstance(value, dict):
            raise ConfigError(f"{where} must be a mapping, got {type(value).__name__}")
        return _build(annotation, value, where)
    if annotation is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if annotation in (int, float, str, bool):
        if isinstance(value, bool) != (annotation is bool) or not isinstance(value, annotation):
            raise ConfigError(f"{where} must be {annotation.__name__}, got {value!r}")
        return value
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin in (types.UnionType, typing.Union):
        for option in args:
            try:
                return _coerce(value, option, where)
            except ConfigError:
                continue
        names = " or ".join(a.__name__ for a in args)
        raise ConfigError(f"{where} must be {names}, got {value!r}")
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where} must be a list, got {value!r}")
        return tuple(_coerce(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
    raise TypeError(f"unsupported config annotation {annotation!r} at {where}")


def _build(cls: type, raw: dict, where: str):
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(raw) - names)
    if unknown:
        raise ConfigError(f"unknown key {where}.{unknown[0]} (known: {', '.join(sorted(names))})")
    kwargs = {k: _coerce(v, hints[k], f"{where}.{k}") for k, v in raw.items()}
    return cls(**kwargs)


def _apply_override(raw: dict, assignment: str) -> None:
    """Applies one ``--set a.b=value`` to the raw mapping (the value is parsed as YAML)."""
    if "=" not in assignment:
        raise ConfigError(f"--set expects key=value, got {assignment!r}")
    dotted, text = assignment.split("=", 1)
    keys = dotted.strip().split(".")
    if not all(keys):
        raise ConfigError(f"--set has an empty key in {assignment!r}")
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ConfigError(
            f"--set {dotted}: cannot parse {text!r} ({err.__class__.__name__})"
        ) from None
    node = raw
    for k in keys[:-1]:
        child = node.setdefault(k, {})
        if not isinstance(child, dict):
            raise ConfigError(f"--set {dotted}: {k} is not a section")
        node = child
    node[keys[-1]] = value


def from_dict(raw: dict, overrides: typing.Sequence[str] = ()) -> Config:
    """Builds and validates a ``Config`` from a mapping plus ``key=value`` overrides."""
    raw = _deep_copy(raw)
    for assignment in overrides:
        _apply_override(raw, assignment)
    config = _build(Config, raw, "config")
    config.validate()
    return config


def load(path: str | Path, overrides: typing.Sequence[str] = ()) -> Config:
    """Reads a YAML config file; raises ``ConfigError`` for any problem with it."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config file not found: {path}")
    try:
        raw = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark else ""
        raise ConfigError(f"{path} is not valid YAML{at}") from None
    if not isinstance(raw, dict):
        raise ConfigError(f"{path} must hold a mapping at the top level")
    return from_dict(raw, overrides)


def to_dict(config: Config) -> dict:
    """The config as plain data (tuples as lists), for saving next to a run."""

    def plain(value):
        if isinstance(value, dict):
            return {k: plain(v) for k, v in value.items()}
        if isinstance(value, tuple | list):
            return [plain(v) for v in value]
        return value

    return plain(dataclasses.asdict(config))


def _deep_copy(raw: Any) -> Any:
    if isinstance(raw, dict):
        return {k: _deep_copy(v) for k, v in raw.items()}
    if isinstance(raw, list):
        return [_deep_copy(v) for v in raw]
    return raw
