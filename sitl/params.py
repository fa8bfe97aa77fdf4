"""Parameters and their validation: Table 1 (plant) and the rotor limits. Pure.

Every parameter set is a frozen dataclass whose fields carry a unit and a valid range in their
metadata; `from_table` builds one from a TOML table and rejects unknown keys, wrong types and
out-of-range or non-finite values with a `ConfigError` that names the key. SI units throughout.

Symbol   Code     Meaning                                              Unit
m        m        mass                                                 kg
g        g        gravitational acceleration                           m/s^2
Ix..Iz   Ix..Iz   principal moments of inertia                         kg m^2
Jr       Jr       rotor moment of inertia                              kg m^2
l        l        arm length                                           m
kt       kt       thrust coefficient (paper-notes 10: units swapped)   N/(rad/s)^2
kb       kb       drag-torque coefficient (paper-notes 10)             N m/(rad/s)^2
k1..k3   k1..k3   translational drag                                   N s/m
k4..k6   k4..k6   rotational drag, enters as l k_i / I                 N s
C        C        moment coefficient of U4 (Eq. 1, psi row)            1
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field, fields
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


@dataclass(frozen=True, slots=True)
class Table1:
    """Quadcopter parameters, paper Table 1 (Luukkonen 2011's set). SI units."""

    m: float = param(0.468, "kg", lo=0.0, lo_open=True)
    g: float = param(9.8, "m/s^2", lo=0.0)
    Ix: float = param(4.856e-3, "kg m^2", lo=0.0, lo_open=True)
    Iy: float = param(4.856e-3, "kg m^2", lo=0.0, lo_open=True)
    Iz: float = param(8.801e-3, "kg m^2", lo=0.0, lo_open=True)
    Jr: float = param(3.357e-5, "kg m^2", lo=0.0)
    l: float = param(0.225, "m", lo=0.0, lo_open=True)
    # paper-notes 10: Table 1 prints kt in N m/(rad/s)^2 and kb in N/(rad/s)^2; the units are
    # swapped. Luukkonen's b is 1.140e-7; the printed 3.357e-7 repeats Jr's mantissa. The printed
    # value is kept as the default so the paper's runs are reproduced as published.
    kt: float = param(2.980e-6, "N/(rad/s)^2", lo=0.0, lo_open=True)
    kb: float = param(3.357e-7, "N m/(rad/s)^2", lo=0.0, lo_open=True)
    k1: float = param(0.1, "N s/m", lo=0.0)
    k2: float = param(0.1, "N s/m", lo=0.0)
    k3: float = param(0.1, "N s/m", lo=0.0)
    k4: float = param(0.12, "N s", lo=0.0)
    k5: float = param(0.12, "N s", lo=0.0)
    k6: float = param(0.12, "N s", lo=0.0)
    C: float = param(1.0, "1", lo=0.0, lo_open=True)


@dataclass(frozen=True, slots=True)
class Rotors:
    """Rotor speed limits and motor model (the paper gives neither; paper-notes 11).

    omega_max = 1000 rad/s (9 550 rpm): thrust-to-weight 4 kt omega_max^2 / (m g) = 2.6 with
    Table 1, the usual figure for this 0.47 kg, 0.225 m-arm class (920 kV motors on 3S turn 10"
    props at about 9 500 rpm loaded). Hover is sqrt(m g / (4 kt)) = 620 rad/s, so the spiral's
    2.3x hover thrust (paper-notes, claims) runs close to the limit, and saturation shows.
    tau = 0 is the paper's model (rotor speed follows the command instantly).
    """

    omega_max: float = param(1000.0, "rad/s", lo=0.0, lo_open=True)
    omega_min: float = param(0.0, "rad/s", lo=0.0)
    tau: float = param(0.0, "s", lo=0.0, doc="first-order motor lag; 0 = off (paper)")
    ground: bool = param(True, doc="ground plane at z = 0 (rest, touchdown)")
    airframe: str = param(
        "plus",
        choices=("plus", "quad-x"),
        doc="plus: the paper's Eq. 2; quad-x: PX4's numbering (sitl.mixing)",
    )

    def check(self, where: str) -> None:
        """Cross-field checks, after each field has been validated on its own."""
        if self.omega_min >= self.omega_max:
            raise ConfigError(
                f"{where}.omega_min = {self.omega_min} rad/s: must be below omega_max = "
                f"{self.omega_max} rad/s"
            )
