"""Typed run configuration: YAML loading, ``--set`` overrides and validation, all up front.

Every key a YAML file may hold is a field below; an unknown key, a value of the wrong type or a
value out of range raises ``ConfigError`` with a one-line message naming the key, which the CLIs
print without a traceback.
"""

from __future__ import annotations

import dataclasses
import typing
from pathlib import Path
from typing import Any

import yaml

from mjxwalk.atlas import CONTACT_SETS

PHASES = ("high_level", "mixed_level", "low_level")


class ConfigError(ValueError):
    """A configuration problem, described in one line."""


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """Physics settings."""

    contacts: str = "full"  # "full" (feet and fall geometry), "feet" or "none"
    joint_noise: float = 0.02  # rad, half-width of the start-pose jitter

    def validate(self, where: str) -> None:
        if self.contacts not in CONTACT_SETS:
            raise ConfigError(
                f"{where}.contacts must be one of {list(CONTACT_SETS)}, got {self.contacts!r}"
            )
        if not 0.0 <= self.joint_noise <= 0.5:
            raise ConfigError(
                f"{where}.joint_noise must be in [0, 0.5] rad, got {self.joint_noise}"
            )


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Environment batch."""

    num_envs: int = 256  # episodes stepped in parallel

    def validate(self, where: str) -> None:
        if self.num_envs < 1:
            raise ConfigError(f"{where}.num_envs must be >= 1, got {self.num_envs}")


@dataclasses.dataclass(frozen=True)
class DemoConfig:
    """The standing demo that ``mjxwalk.train`` runs until the trainer exists."""

    seconds: float = 10.0  # simulated time
    report_every_s: float = 1.0  # simulated time between progress lines

    def validate(self, where: str) -> None:
        if self.seconds <= 0:
            raise ConfigError(f"{where}.seconds must be > 0, got {self.seconds}")
        if not 0 < self.report_every_s <= self.seconds:
            raise ConfigError(
                f"{where}.report_every_s must be in (0, seconds], got {self.report_every_s}"
            )


@dataclasses.dataclass(frozen=True)
class Config:
    """A whole run."""

    phase: str = "low_level"
    seed: int = 0
    env: EnvConfig = dataclasses.field(default_factory=EnvConfig)
    sim: SimConfig = dataclasses.field(default_factory=SimConfig)
    demo: DemoConfig = dataclasses.field(default_factory=DemoConfig)

    def validate(self, where: str = "config") -> None:
        if self.phase not in PHASES:
            raise ConfigError(f"{where}.phase must be one of {list(PHASES)}, got {self.phase!r}")
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if dataclasses.is_dataclass(value):
                value.validate(f"{where}.{field.name}")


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
    """The config as plain data, for saving next to a run."""
    return dataclasses.asdict(config)


def _deep_copy(raw: Any) -> Any:
    if isinstance(raw, dict):
        return {k: _deep_copy(v) for k, v in raw.items()}
    if isinstance(raw, list):
        return [_deep_copy(v) for v in raw]
    return raw
