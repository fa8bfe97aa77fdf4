"""One configuration for every quadlink process: a TOML file read into frozen dataclasses.

Tables: [plant] (Table 1), [rotor], [gains] (Table 2 and the hybrid controller's open choices),
[pid], [geometric] (the SE(3) law's), [sweep] (quadlink sweep's uncertainty), [security] (MAVLink
signing), [sim], [disturbance],
[scenario.fixed_point], [scenario.takeoff], [scenario.spiral], and an optional [controller_model]
(Table 1 keys: the controller's nominal model, for mismatch studies; absent, the controller knows
the plant), and an optional [law] (a plug-in law's own parameters, numbers by the law's names:
controller.plugins). Every default equals the paper's tables; config/paper.toml writes them out.
Unknown tables or keys and bad values raise ConfigError.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from math import inf
from pathlib import Path
from typing import Any

from quadlink.bridge.params import BridgeConfig, ZenohConfig
from quadlink.common.schema import ConfigError, as_table, from_table
from quadlink.common.signing import SecurityConfig
from quadlink.controller.config import FixedPointScenario, SpiralScenario, TakeoffScenario, scenario
from quadlink.controller.params import (
    BatteryConfig,
    Failsafe,
    GeometricGains,
    PidGains,
    Table2,
    VehicleConfig,
)
from quadlink.controller.references import Trajectory
from quadlink.sitl.config import SimConfig, SitlConfig
from quadlink.sitl.disturbances import DisturbanceConfig
from quadlink.sitl.params import Rotors, Table1
from quadlink.sitl.sensors import SensorNoise
from quadlink.uncertainty import Uncertainty


@dataclass(frozen=True, slots=True)
class Config:
    """Everything a quadlink process reads from its configuration file."""

    plant: Table1 = field(default_factory=Table1)
    rotor: Rotors = field(default_factory=Rotors)
    gains: Table2 = field(default_factory=Table2)
    pid: PidGains = field(default_factory=PidGains)
    geometric: GeometricGains = field(default_factory=GeometricGains)
    sim: SimConfig = field(default_factory=SimConfig)
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    fixed_point: FixedPointScenario = field(default_factory=FixedPointScenario)
    takeoff: TakeoffScenario = field(default_factory=TakeoffScenario)
    spiral: SpiralScenario = field(default_factory=SpiralScenario)
    sitl: SitlConfig = field(default_factory=SitlConfig)
    sensor_noise: SensorNoise = field(default_factory=SensorNoise)
    failsafe: Failsafe = field(default_factory=Failsafe)
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    battery: BatteryConfig = field(default_factory=BatteryConfig)
    security: SecurityConfig = field(default_factory=SecurityConfig)
    bridge: BridgeConfig = field(default_factory=BridgeConfig)
    zenoh: ZenohConfig = field(default_factory=ZenohConfig)
    sweep: Uncertainty = field(default_factory=Uncertainty)
    controller_model: Table1 | None = None
    law: Mapping[str, float] = field(default_factory=dict)

    @property
    def nominal(self) -> Table1:
        """The controller's model of the plant."""
        return self.controller_model if self.controller_model is not None else self.plant

    def scenario(self, name: str) -> tuple[Trajectory, tuple[float, ...], float]:
        """(trajectory, initial (x, y, z, psi), duration [s]) of scenario `name`."""
        return scenario(name, self.fixed_point, self.takeoff, self.spiral)


_TABLES = {
    "plant": Table1, "rotor": Rotors, "gains": Table2, "pid": PidGains,
    "geometric": GeometricGains, "sim": SimConfig,
    "disturbance": DisturbanceConfig, "sitl": SitlConfig, "sensor_noise": SensorNoise,
    "failsafe": Failsafe, "vehicle": VehicleConfig, "battery": BatteryConfig,
    "bridge": BridgeConfig, "zenoh": ZenohConfig, "sweep": Uncertainty,
    "security": SecurityConfig,
}  # fmt: skip
_SCENARIO_TABLES = {
    "fixed_point": FixedPointScenario, "takeoff": TakeoffScenario, "spiral": SpiralScenario,
}  # fmt: skip


def config_from_dict(doc: Mapping[str, Any]) -> Config:
    """Config from a parsed TOML document; missing tables take the paper's defaults."""
    known = [*_TABLES, "scenario", "controller_model", "law"]
    unknown = sorted(set(doc) - set(known))
    if unknown:
        raise ConfigError(f"unknown table(s) {', '.join(map(repr, unknown))}; expected {known}")
    kw: dict[str, Any] = {
        name: from_table(cls, doc.get(name, {}), name) for name, cls in _TABLES.items()
    }
    scen = doc.get("scenario", {})
    if not isinstance(scen, Mapping):
        raise ConfigError("[scenario] must be a table")
    unknown = sorted(set(scen) - set(_SCENARIO_TABLES))
    if unknown:
        raise ConfigError(
            f"[scenario] unknown table(s) {', '.join(map(repr, unknown))}; "
            f"expected {list(_SCENARIO_TABLES)}"
        )
    for name, cls in _SCENARIO_TABLES.items():
        kw[name] = from_table(cls, scen.get(name, {}), f"scenario.{name}")
    if "controller_model" in doc:
        base = as_table(kw["plant"])
        base.update(doc["controller_model"])
        kw["controller_model"] = from_table(Table1, base, "controller_model")
    kw["law"] = _law_table(doc.get("law", {}))
    return Config(**kw)


def _law_table(table: Any) -> dict[str, float]:
    """[law]: numbers (booleans as 0/1) by name; the law itself says which names it has."""
    if not isinstance(table, Mapping):
        raise ConfigError("[law] must be a table")
    out = {}
    for k, v in table.items():
        if isinstance(v, bool) or not isinstance(v, int | float) or v != v or abs(v) == inf:
            raise ConfigError(f"[law] {k} = {v!r}: must be a finite number (or true/false)")
        out[k] = float(v)
    return out


def load_config(path: str | Path | None) -> Config:
    """Read a TOML configuration file (None: the file QUADLINK_CONFIG names, else the paper's
    defaults; containers set QUADLINK_CONFIG)."""
    if path is None:
        path = os.environ.get("QUADLINK_CONFIG") or None
    if path is None:
        return Config()
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as e:
        raise ConfigError(f"cannot read config file {str(path)!r}: {e.strerror}") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML: {e}") from None
    try:
        return config_from_dict(doc)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from None


def config_to_toml(cfg: Config) -> str:
    """cfg as TOML text (what config/paper.toml holds for the defaults)."""

    def value(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return f'"{v}"'
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)

    out = []
    sections = [(n, getattr(cfg, n)) for n in _TABLES]
    sections += [(f"scenario.{n}", getattr(cfg, n)) for n in _SCENARIO_TABLES]
    if cfg.controller_model is not None:
        sections.append(("controller_model", cfg.controller_model))
    for name, obj in sections:
        out.append(f"[{name}]")
        meta = {f.name: f.metadata for f in fields(obj)}
        for k, v in as_table(obj).items():
            note = ", ".join(x for x in (meta[k].get("unit"), meta[k].get("doc")) if x)
            line = f"{k} = {value(v)}"
            out.append(f"{line:<40} # {note}" if note else line)
        out.append("")
    if cfg.law:
        out += ["[law]", *(f"{k} = {v!r}" for k, v in cfg.law.items()), ""]
    return "\n".join(out)
