"""Typed, validated configuration from YAML.

Each component declares its parameters as a (nested) dataclass whose fields carry a doc string and
optional bounds via :func:`param`. :func:`load_config` reads a YAML file (default: the shipped one in
``config/``), rejects unknown keys, checks types and ranges, and returns the dataclass. The same
field metadata drives ROS parameter declaration (:func:`flatten`) and the docs.

Errors name the file, the dotted key and the value, e.g.::

    config/world.yaml: ego.wheelbase = -1.0 is out of range [0.5, 10.0]
"""

from __future__ import annotations

import dataclasses
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

import yaml

from gp3_ros.core.errors import ConfigError
from gp3_ros.core.paths import config_dir

T = TypeVar("T")


def param(default: Any, doc: str, lo: float | None = None, hi: float | None = None,
          choices: typing.Sequence[Any] | None = None) -> Any:
    """A config field: default, one-line documentation and optional bounds (inclusive)."""
    meta = {"doc": doc, "lo": lo, "hi": hi, "choices": tuple(choices) if choices else None}
    if isinstance(default, (list, dict)):
        return dataclasses.field(default_factory=lambda d=default: typing.cast(Any, type(d))(d),
                                 metadata=meta)
    if dataclasses.is_dataclass(default):
        return dataclasses.field(default_factory=lambda d=default: dataclasses.replace(d),
                                 metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def section(cls: type, doc: str) -> Any:
    """A nested config section (a dataclass with its own defaults)."""
    return dataclasses.field(default_factory=cls, metadata={"doc": doc, "lo": None, "hi": None,
                                                            "choices": None})


def _check_scalar(value: Any, tp: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    if tp is Any:
        return value
    if origin is typing.Union or origin is types.UnionType:
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _check_scalar(value, a, where)
            except ConfigError as e:
                errors.append(str(e))
        raise ConfigError(errors[0] if errors else f"{where} = {value!r} has the wrong type")
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where} = {value!r} must be a list")
        (item_tp, *_) = typing.get_args(tp) or (Any,)
        return [_check_scalar(v, item_tp, f"{where}[{i}]") for i, v in enumerate(value)]
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{where} = {value!r} must be a mapping")
        _, val_tp = typing.get_args(tp) or (Any, Any)
        return {str(k): _check_scalar(v, val_tp, f"{where}.{k}") for k, v in value.items()}
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where} = {value!r} must be true or false")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where} = {value!r} must be an integer")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where} = {value!r} must be a number")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where} = {value!r} must be a string")
        return value
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value, where)
    return value


def from_dict(cls: type[T], data: Any, where: str = "") -> T:
    """Build dataclass ``cls`` from a mapping, validating every key (``where`` prefixes errors)."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{where or 'config'} = {data!r} must be a mapping")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        key = f"{where}.{unknown[0]}" if where else unknown[0]
        raise ConfigError(f"{key} is not a known parameter (known: {', '.join(sorted(fields))})")
    kwargs = {}
    for name, f in fields.items():
        key = f"{where}.{name}" if where else name
        if name not in data:
            continue
        value = _check_scalar(data[name], hints[name], key)
        meta = f.metadata
        if meta.get("choices") and value not in meta["choices"]:
            raise ConfigError(f"{key} = {value!r} must be one of {list(meta['choices'])}")
        lo, hi = meta.get("lo"), meta.get("hi")
        values = value if isinstance(value, list) else [value]
        for v in values:
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                if (lo is not None and v < lo) or (hi is not None and v > hi):
                    rng = f"[{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
                    raise ConfigError(f"{key} = {v!r} is out of range {rng}")
        kwargs[name] = value
    obj = cls(**kwargs)
    validate = getattr(obj, "validate", None)
    if callable(validate):
        try:
            validate()
        except ConfigError as e:
            raise ConfigError(f"{where + ': ' if where else ''}{e}") from None
    return obj


def load_config(cls: type[T], path: str | Path | None, default_name: str) -> T:
    """Load ``cls`` from ``path`` (or the shipped ``config/<default_name>``) and validate it.

    A user file may give only the keys it changes; missing keys keep their documented defaults.
    """
    p = Path(path) if path is not None else config_dir() / default_name
    if not p.is_file():
        raise ConfigError(f"config file {p} does not exist")
    try:
        data = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark else ""
        raise ConfigError(f"{p}: malformed YAML{at}") from None
    try:
        return from_dict(cls, data)
    except ConfigError as e:
        raise ConfigError(f"{p}: {e}") from None


def to_dict(obj: Any) -> Any:
    """The plain-data form of a config dataclass (for YAML dumps, checkpoints and JSON reports)."""
    return dataclasses.asdict(obj) if dataclasses.is_dataclass(obj) else obj


def flatten(obj: Any, prefix: str = "") -> dict[str, tuple[Any, str]]:
    """``{"section.key": (value, doc)}`` for every leaf: used to declare ROS parameters."""
    out: dict[str, tuple[Any, str]] = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        key = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value):
            out.update(flatten(value, key + "."))
        else:
            out[key] = (value, f.metadata.get("doc", ""))
    return out


def unflatten(flat: dict[str, Any]) -> dict[str, Any]:
    """Inverse of :func:`flatten` on values: ``{"a.b": 1}`` -> ``{"a": {"b": 1}}``."""
    out: dict[str, Any] = {}
    for key, value in flat.items():
        node = out
        *parents, leaf = key.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = value
    return out


def describe(cls: type, prefix: str = "") -> list[tuple[str, Any, str]]:
    """Rows of (key, default, doc) for documentation tables."""
    rows = []
    obj = cls()
    for key, (value, doc) in flatten(obj, prefix).items():
        rows.append((key, value, doc))
    return rows
