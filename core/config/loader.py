"""Typed, validated configuration from TOML files.

Every configuration section is a frozen dataclass. Its fields carry their type and, where it
matters, a physical check in the field metadata::

    mass: float = field(metadata=check(gt=0.0, unit="kg"))

`load_section(cls, path)` reads one TOML file into such a dataclass and refuses, with a
`ConfigError` that names the file, the key and the reason, any unknown key, missing key, wrong
type or value outside its physical range. Nothing is coerced silently except int -> float.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, Literal, TypeVar

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration value was refused. The message names file, key and reason."""

    def __init__(self, source: str, key: str, reason: str):
        self.source = source
        self.key = key
        self.reason = reason
        super().__init__(f"{source}: {key}: {reason}")

    def __reduce__(self):
        # Rebuilt from its three parts: a refusal raised in a worker process (campaigns) must
        # reach the parent, where the default pickling (the message alone) fails to unpickle.
        return type(self), (self.source, self.key, self.reason)


def check(
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    length: int | None = None,
    unit: str = "",
    doc: str = "",
) -> dict[str, Any]:
    """Field metadata: bounds on a number (or on every element of a tuple), a tuple length,
    the unit and a one-line meaning. Use as ``field(metadata=check(gt=0, unit="kg"))``."""
    return {"gt": gt, "ge": ge, "lt": lt, "le": le, "length": length, "unit": unit, "doc": doc}


def _check_bounds(value: float, meta: dict[str, Any], source: str, key: str) -> None:
    if not math.isfinite(value):
        raise ConfigError(source, key, f"must be finite (got {value})")
    unit = f" {meta['unit']}" if meta.get("unit") else ""
    if meta.get("gt") is not None and not value > meta["gt"]:
        raise ConfigError(source, key, f"must be > {meta['gt']}{unit} (got {value})")
    if meta.get("ge") is not None and not value >= meta["ge"]:
        raise ConfigError(source, key, f"must be >= {meta['ge']}{unit} (got {value})")
    if meta.get("lt") is not None and not value < meta["lt"]:
        raise ConfigError(source, key, f"must be < {meta['lt']}{unit} (got {value})")
    if meta.get("le") is not None and not value <= meta["le"]:
        raise ConfigError(source, key, f"must be <= {meta['le']}{unit} (got {value})")


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _convert(value: Any, tp: Any, meta: dict[str, Any], source: str, key: str) -> Any:
    """Convert one TOML value to the annotated type `tp`, or raise ConfigError."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _convert(value, inner, meta, source, key)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(source, key, f"must be a table (got {type(value).__name__})")
        return _build(tp, value, source, key + ".")
    if origin is Literal:
        if value not in args:
            allowed = ", ".join(repr(a) for a in args)
            raise ConfigError(source, key, f"must be one of {allowed} (got {value!r})")
        return value
    if origin is tuple:
        if not isinstance(value, list):
            raise ConfigError(source, key, f"must be an array (got {type(value).__name__})")
        if len(args) == 2 and args[1] is Ellipsis:
            if meta.get("length") is not None and len(value) != meta["length"]:
                raise ConfigError(source, key, f"must have {meta['length']} elements (got {len(value)})")
            return tuple(_convert(v, args[0], meta, source, f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(source, key, f"must have {len(args)} elements (got {len(value)})")
        return tuple(_convert(v, a, meta, source, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(source, key, f"must be a table (got {type(value).__name__})")
        return {k: _convert(v, args[1], meta, source, f"{key}.{k}") for k, v in value.items()}
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(source, key, f"must be a number (got {type(value).__name__} {value!r})")
        value = float(value)
        _check_bounds(value, meta, source, key)
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(source, key, f"must be an integer (got {type(value).__name__} {value!r})")
        _check_bounds(float(value), meta, source, key)
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(source, key, f"must be true or false (got {type(value).__name__} {value!r})")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(source, key, f"must be a string (got {type(value).__name__} {value!r})")
        return value
    raise TypeError(f"unsupported config field type {_type_name(tp)} at {key}")


def _build(cls: type[T], data: dict[str, Any], source: str, prefix: str = "") -> T:
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    toml_names = {f.metadata.get("toml", f.name): f.name for f in fields.values()}
    unknown = sorted(set(data) - set(toml_names))
    if unknown:
        known = ", ".join(sorted(toml_names))
        raise ConfigError(source, prefix + unknown[0], f"unknown key (known keys here: {known})")
    kwargs = {}
    for toml_name, name in toml_names.items():
        f = fields[name]
        key = prefix + toml_name
        if toml_name not in data:
            if f.default is not dataclasses.MISSING:
                continue
            if f.default_factory is not dataclasses.MISSING:
                continue
            raise ConfigError(source, key, "missing")
        kwargs[name] = _convert(data[toml_name], hints[name], dict(f.metadata), source, key)
    obj = cls(**kwargs)
    validate = getattr(obj, "validate", None)
    if validate is not None:
        try:
            validate()
        except ConfigError:
            raise
        except ValueError as err:
            raise ConfigError(source, prefix.rstrip(".") or "(file)", str(err)) from None
    return obj


def build_section(cls: type[T], data: dict[str, Any], source: str) -> T:
    """Build dataclass `cls` from an already parsed TOML table; `source` names it in errors."""
    return _build(cls, data, source)


def read_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file; a syntax error becomes a ConfigError naming the file."""
    path = Path(path)
    try:
        with path.open("rb") as stream:
            return tomllib.load(stream)
    except FileNotFoundError:
        raise ConfigError(str(path), "(file)", "not found") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(str(path), "(file)", f"not valid TOML: {err}") from None


def load_section(cls: type[T], path: Path) -> T:
    """Read TOML file `path` into dataclass `cls`, validated."""
    return _build(cls, read_toml(path), str(path))


def to_plain(obj: Any) -> Any:
    """A dataclass tree as plain dicts/lists, for printing and hashing."""
    if dataclasses.is_dataclass(obj):
        return {f.metadata.get("toml", f.name): to_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_plain(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_plain(v) for k, v in obj.items()}
    return obj
