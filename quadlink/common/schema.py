"""Configuration tables: typed, unit-carrying, validated dataclasses read from TOML. Pure.

Every parameter set of every process is a frozen dataclass whose fields carry a unit and a valid
range in their metadata (`param`); `from_table` builds one from a TOML table and rejects unknown
keys, wrong types and out-of-range or non-finite values with a `ConfigError` that names the key.
Each layer defines its own tables (quadlink.sitl.params and .config, quadlink.controller.params
and .config, quadlink.bridge.params); quadlink.config puts them together into the one file every
process reads.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import MISSING, field, fields, replace
from typing import Any, TypeVar

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration value or file is invalid; the message names the key."""


def param(
    default: Any,
    unit: str = "",
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    choices: tuple[str, ...] | None = None,
    doc: str = "",
    strings: bool = False,
) -> Any:
    """A dataclass field with a unit, a valid range [lo, hi] (lo excluded if lo_open) or choices;
    strings: a list of strings of any length (a tuple default is otherwise a fixed-length list of
    numbers)."""
    meta = {"unit": unit, "lo": lo, "hi": hi, "lo_open": lo_open, "choices": choices, "doc": doc,
            "strings": strings}  # fmt: skip
    if isinstance(default, list | tuple):
        return field(default_factory=lambda: tuple(default), metadata=meta)
    return field(default=default, metadata=meta)


def _check_number(where: str, value: Any, meta: Mapping[str, Any]) -> None:
    if not math.isfinite(value):
        raise ConfigError(f"{where} = {value!r}: must be a finite number")
    lo, hi = meta.get("lo"), meta.get("hi")
    unit = f" {meta['unit']}" if meta.get("unit") else ""
    if lo is not None and (value <= lo if meta.get("lo_open") else value < lo):
        rel = ">" if meta.get("lo_open") else ">="
        raise ConfigError(f"{where} = {value!r}{unit}: must be {rel} {lo}")
    if hi is not None and value > hi:
        raise ConfigError(f"{where} = {value!r}{unit}: must be <= {hi}")


def validate(obj: Any, where: str) -> None:
    """Raise ConfigError unless every field of dataclass `obj` has the declared type and range."""
    for f in fields(obj):
        value = getattr(obj, f.name)
        key = f"{where}.{f.name}"
        default = f.default if f.default is not MISSING else f.default_factory()  # type: ignore[misc]
        meta = f.metadata
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise ConfigError(f"{key} = {value!r}: must be true or false")
        elif isinstance(default, int):
            if isinstance(value, bool) or not isinstance(value, int):
                raise ConfigError(f"{key} = {value!r}: must be an integer")
            _check_number(key, float(value), meta)
        elif isinstance(default, float):
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(f"{key} = {value!r}: must be a number")
            _check_number(key, float(value), meta)
        elif isinstance(default, str):
            if not isinstance(value, str):
                raise ConfigError(f"{key} = {value!r}: must be a string")
            choices = meta.get("choices")
            if choices and value not in choices:
                raise ConfigError(f"{key} = {value!r}: must be one of {list(choices)}")
        elif isinstance(default, tuple) and meta.get("strings"):
            if not isinstance(value, tuple) or not all(isinstance(v, str) for v in value):
                raise ConfigError(f"{key} = {value!r}: must be a list of strings")
        elif isinstance(default, tuple):
            if not isinstance(value, tuple) or len(value) != len(default):
                raise ConfigError(f"{key} = {value!r}: must be a list of {len(default)} numbers")
            for i, v in enumerate(value):
                if isinstance(v, bool) or not isinstance(v, int | float):
                    raise ConfigError(f"{key}[{i}] = {v!r}: must be a number")
                _check_number(f"{key}[{i}]", float(v), meta)


def from_table(cls: type[T], table: Mapping[str, Any], where: str) -> T:
    """Build dataclass `cls` from a TOML table; unknown keys and bad values raise ConfigError."""
    if not isinstance(table, Mapping):
        raise ConfigError(f"[{where}] must be a table, got {type(table).__name__}")
    names = [f.name for f in fields(cls)]  # type: ignore[arg-type]
    unknown = sorted(set(table) - set(names))
    if unknown:
        raise ConfigError(
            f"[{where}] unknown key(s) {', '.join(repr(k) for k in unknown)}; "
            f"expected one of {names}"
        )
    kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in table.items()}
    obj = cls(**kwargs)
    validate(obj, where)
    check = getattr(obj, "check", None)
    if check is not None:
        check(where)
    return obj


def as_table(obj: Any) -> dict[str, Any]:
    """The TOML table of dataclass `obj` (inverse of from_table)."""
    return {
        f.name: list(v) if isinstance(v := getattr(obj, f.name), tuple) else v for f in fields(obj)
    }


def with_overrides(cfg: T, **tables: Mapping[str, Any]) -> T:
    """cfg (a dataclass of tables) with some fields of some tables replaced, validated like a
    file."""
    kw = {}
    for name, changes in tables.items():
        base = as_table(getattr(cfg, name))
        base.update(changes)
        cls = type(getattr(cfg, name))
        kw[name] = from_table(cls, base, name)
    return replace(cfg, **kw)  # type: ignore[type-var]
