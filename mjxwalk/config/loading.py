"""Configs from YAML: loading, ``--set`` overrides and type checks, then validation.

``load`` and ``from_dict`` build a ``Config`` from a mapping, checking every value against its
field's type (an int is accepted where a float is expected, and every float must be finite) and
then every section's ranges; an unknown key, a wrong type or a bad value raises ``ConfigError``
with a one-line message naming the key, which the CLIs print without a traceback. ``to_dict`` is
the way back, for ``config.yaml``.

YAML files and ``--set`` values are read with ``YamlLoader``: PyYAML's safe loader (YAML 1.1),
plus YAML 1.2's floats (``1e-4``, ``1e6``, ``1.0e6``, which YAML 1.1 reads as strings), and
refusing a mapping that holds the same key twice.
"""

from __future__ import annotations

import dataclasses
import math
import re
import stat
import types
import typing
from pathlib import Path
from typing import Any

import yaml

from mjxwalk import paths
from mjxwalk.config.schema import POSITIVE_OR_AUTO, Config
from mjxwalk.errors import ConfigError, UserError

#: YAML 1.2's float literals that YAML 1.1 reads as strings: an exponent without a dot or without
#: a sign (``1e-4``, ``1e6``, ``1.0e6``, ``.5e3``). Integers and YAML 1.1's floats keep the
#: resolvers they have, which come first.
_FLOAT_12 = re.compile(
    r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$",
)


class DuplicateKeyError(yaml.YAMLError):
    """A YAML mapping holds the same key twice."""

    def __init__(self, key: Any, first: int, second: int):
        super().__init__(f"key {key!r} is given twice, at lines {first} and {second}")
        self.key, self.first, self.second = key, first, second


class YamlLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` plus YAML 1.2's exponent floats, refusing duplicate keys."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue  # "<<: *base" merges may be overridden by design
                key, line = self.construct_object(key_node, deep=True), key_node.start_mark.line
                try:
                    if key in seen:
                        raise DuplicateKeyError(key, seen[key] + 1, line + 1)
                    seen[key] = line
                except TypeError:
                    continue  # an unhashable key: the base class says so
        return super().construct_mapping(node, deep=deep)


YamlLoader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_12, list("-+0123456789."))


def parse_yaml(text: str) -> Any:
    """``text`` read with ``YamlLoader``; raises ``yaml.YAMLError`` (``DuplicateKeyError`` for a
    key given twice)."""
    return yaml.load(text, Loader=YamlLoader)


def _coerce(value: Any, annotation: Any, where: str) -> Any:
    """Checks ``value`` against a field's type; ints are accepted where floats are expected, and
    every float must be finite (no NaN or infinity)."""
    if dataclasses.is_dataclass(annotation):
        if not isinstance(value, dict):
            raise ConfigError(f"{where} must be a mapping, got {type(value).__name__}")
        return _build(annotation, value, where)
    if annotation is float:
        return _finite_float(value, where)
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
        if set(args) == {int, str}:  # a count or "auto", the only such keys
            raise ConfigError(f"{where} {POSITIVE_OR_AUTO}, got {value!r}")
        names = " or ".join(a.__name__ for a in args)
        raise ConfigError(f"{where} must be {names}, got {value!r}")
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where} must be a list, got {value!r}")
        return tuple(_coerce(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
    raise TypeError(f"unsupported config annotation {annotation!r} at {where}")


def _finite_float(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{where} must be float, got {value!r}")
    try:
        number = float(value)
    except OverflowError:  # an int beyond any float
        number = math.inf
    if not math.isfinite(number):
        raise ConfigError(f"{where} must be finite, got {value!r}")
    return number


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
        value = parse_yaml(text)
    except DuplicateKeyError as err:
        raise ConfigError(f"--set {dotted}: {err}") from None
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
    try:
        st = paths.probe(path, f"config {path}")
    except UserError as err:
        raise ConfigError(str(err)) from None
    if st is None:
        raise ConfigError(f"config file not found: {path}")
    if stat.S_ISDIR(st.st_mode):
        raise ConfigError(f"config {path} is a folder, not a YAML file")
    if not stat.S_ISREG(st.st_mode):
        # /dev/null, a named pipe: reading one would give nothing, or wait for a writer
        raise ConfigError(f"config {path} is not a regular file: it is {paths.kind(st)}")
    try:
        raw = parse_yaml(path.read_bytes().decode("utf-8"))
    except (UnicodeDecodeError, yaml.reader.ReaderError):
        raise ConfigError(f"{path} is not a text YAML file (not UTF-8 text)") from None
    except DuplicateKeyError as err:
        raise ConfigError(f"{path}: {err}") from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark else ""
        raise ConfigError(f"{path} is not valid YAML{at}") from None
    if raw is None:
        raise ConfigError(f"{path} is an empty config: it holds no keys")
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
