"""One configuration for every quadlink process: a TOML file read into frozen dataclasses.

Tables: [plant] (Table 1), [rotor], [gains] (Table 2 and the hybrid controller's open choices),
[pid], [sim], [disturbance], [scenario.fixed_point], [scenario.takeoff], [scenario.spiral], and
an optional [controller_model] (Table 1 keys: the controller's nominal model, for mismatch
studies; absent, the controller knows the plant). Every default equals the paper's tables;
config/paper.toml writes them out. Unknown tables or keys and bad values raise ConfigError.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from bridge.params import BridgeConfig, ZenohConfig
from controller.params import Failsafe, PidGains, Table2
from controller.references import Trajectory, fixed_point, spiral, takeoff
from sitl.disturbances import DisturbanceConfig
from sitl.frames import Home
from sitl.params import ConfigError, Rotors, Table1, as_table, from_table, param
from sitl.sensors import SensorNoise


@dataclass(frozen=True, slots=True)
class SimConfig:
    """Loop rates: RK4 physics and the controller's zero-order-hold period."""

    physics_rate_hz: float = param(1000.0, "Hz", lo=0.0, lo_open=True)
    control_rate_hz: float = param(250.0, "Hz", lo=0.0, lo_open=True)

    def check(self, where: str) -> None:
        """The control period must be a whole number of physics steps of whole microseconds."""
        n = self.physics_rate_hz / self.control_rate_hz
        if abs(n - round(n)) > 1e-9 or round(n) < 1:
            raise ConfigError(
                f"{where}.physics_rate_hz / control_rate_hz = {n:g}: must be a whole number >= 1"
            )
        if abs(1e6 / self.physics_rate_hz - round(1e6 / self.physics_rate_hz)) > 1e-6:
            raise ConfigError(f"{where}.physics_rate_hz: the step must be whole microseconds")

    @property
    def physics_dt_us(self) -> int:
        """Physics step [us]."""
        return round(1e6 / self.physics_rate_hz)

    @property
    def substeps(self) -> int:
        """Physics steps per control period."""
        return round(self.physics_rate_hz / self.control_rate_hz)

    @property
    def control_dt_us(self) -> int:
        """Control period [us]: a whole number of physics steps."""
        return self.physics_dt_us * self.substeps


@dataclass(frozen=True, slots=True)
class FixedPointScenario:
    """Paper, fixed-point flight: target (x, y, z, psi) = (15, 8, 5, 1)."""

    target: tuple[float, float, float, float] = param((15.0, 8.0, 5.0, 1.0), "m, m, m, rad")
    initial: tuple[float, float, float, float] = param((0.0, 0.0, 0.0, 0.0), "m, m, m, rad")
    duration_s: float = param(20.0, "s", lo=0.0, lo_open=True)


@dataclass(frozen=True, slots=True)
class TakeoffScenario:
    """Paper, take-off staircase z = h floor(t / T); h and T are not given in the paper."""

    h: float = param(1.0, "m", lo=0.0, lo_open=True)
    T: float = param(5.0, "s", lo=0.0, lo_open=True)
    steps: int = param(4, lo=1)
    initial: tuple[float, float, float, float] = param((0.0, 0.0, 0.0, 0.0), "m, m, m, rad")
    duration_s: float = param(25.0, "s", lo=0.0, lo_open=True)


@dataclass(frozen=True, slots=True)
class SpiralScenario:
    """Paper, spiral: x = a cos(omega t), y = b sin(omega t), z = climb t, psi = psi."""

    a: float = param(5.0, "m")
    b: float = param(3.0, "m")
    omega: float = param(2.0, "rad/s")
    climb: float = param(0.4, "m/s")
    psi: float = param(0.2, "rad")
    initial: tuple[float, float, float, float] = param((0.0, 0.0, 0.0, 0.0), "m, m, m, rad")
    duration_s: float = param(20.0, "s", lo=0.0, lo_open=True)


SCENARIOS = ("fixed-point", "takeoff", "spiral")


@dataclass(frozen=True, slots=True)
class SitlConfig:
    """[sitl]: the simulator process (`quadlink sitl`), PX4's simulator MAVLink interface.

    Port 4560 + instance and system id 1 + instance, as PX4 SITL numbers its instances.
    state_interval_us: HIL_STATE_QUATERNION period, 0 = every step, -1 = off (a peer changes it
    with MAV_CMD_SET_MESSAGE_INTERVAL; PX4 asks for 5000 us).
    """

    instance: int = param(0, lo=0, hi=99)
    bind: str = param("127.0.0.1", doc="listen address (0.0.0.0 in containers)")
    port_base: int = param(4560, lo=0, hi=65435, doc="0: any free port (tests)")
    transport: str = param("tcp", choices=("tcp", "udp"), doc="udp: the first sender is the peer")
    udp_idle_s: float = param(5.0, "s", lo=0.0, lo_open=True, doc="a silent UDP peer is gone")
    udp_peer: str = param("", doc="host:port to send to first (PX4 -u); empty: first sender")
    lockstep: bool = param(True, doc="one plant step per HIL_ACTUATOR_CONTROLS")
    speed_factor: float = param(1.0, "x real time", lo=0.0, lo_open=True)
    actuator_timeout_s: float = param(0.5, "s", lo=0.0, lo_open=True, doc="real-time failsafe")
    lockstep_log_s: float = param(2.0, "s", lo=0.0, lo_open=True, doc="log a stalled wait")
    lockstep_timeout_s: float = param(0.0, "s", lo=0.0, doc="drop a stalled peer; 0 = never")
    on_reconnect: str = param("fresh", choices=("fresh", "resume"))
    initial: tuple[float, float, float, float] = param(
        (0.0, 0.0, 0.0, 0.0), "m, m, m, rad", doc="x, y, z, psi of a fresh flight"
    )
    gps_rate_hz: float = param(10.0, "Hz", lo=0.0, lo_open=True)
    state_interval_us: int = param(0, "us", lo=-1)
    home_lat_deg: float = param(47.397742, "deg", lo=-90.0, hi=90.0)  # PX4 SITL's home
    home_lon_deg: float = param(8.545594, "deg", lo=-180.0, hi=180.0)
    home_alt_m: float = param(488.0, "m")
    # The Earth's field at the default home (WMM: declination 3 deg, inclination 64 deg).
    mag_field_ned_gauss: tuple[float, float, float] = param((0.2097, 0.0110, 0.4300), "gauss")

    def check(self, where: str) -> None:
        """udp_peer is empty or host:port."""
        if self.udp_peer:
            host, _, port = self.udp_peer.rpartition(":")
            if not port.isdigit() or not 0 < int(port) < 65536:
                raise ConfigError(f"{where}.udp_peer = {self.udp_peer!r}: must be host:port")

    @property
    def port(self) -> int:
        """TCP port of this instance."""
        return self.port_base + self.instance

    @property
    def sysid(self) -> int:
        """MAVLink system id of this instance."""
        return 1 + self.instance

    @property
    def home(self) -> Home:
        """The geodetic origin of the local frame."""
        return Home(self.home_lat_deg, self.home_lon_deg, self.home_alt_m)


@dataclass(frozen=True, slots=True)
class Config:
    """Everything a quadlink process reads from its configuration file."""

    plant: Table1 = field(default_factory=Table1)
    rotor: Rotors = field(default_factory=Rotors)
    gains: Table2 = field(default_factory=Table2)
    pid: PidGains = field(default_factory=PidGains)
    sim: SimConfig = field(default_factory=SimConfig)
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    fixed_point: FixedPointScenario = field(default_factory=FixedPointScenario)
    takeoff: TakeoffScenario = field(default_factory=TakeoffScenario)
    spiral: SpiralScenario = field(default_factory=SpiralScenario)
    sitl: SitlConfig = field(default_factory=SitlConfig)
    sensor_noise: SensorNoise = field(default_factory=SensorNoise)
    failsafe: Failsafe = field(default_factory=Failsafe)
    bridge: BridgeConfig = field(default_factory=BridgeConfig)
    zenoh: ZenohConfig = field(default_factory=ZenohConfig)
    controller_model: Table1 | None = None

    @property
    def nominal(self) -> Table1:
        """The controller's model of the plant."""
        return self.controller_model if self.controller_model is not None else self.plant

    def scenario(self, name: str) -> tuple[Trajectory, tuple[float, ...], float]:
        """(trajectory, initial (x, y, z, psi), duration [s]) of scenario `name`."""
        if name == "fixed-point":
            c = self.fixed_point
            return fixed_point(*c.target), c.initial, c.duration_s
        if name == "takeoff":
            t = self.takeoff
            return takeoff(t.h, t.T, t.steps), t.initial, t.duration_s
        if name == "spiral":
            s = self.spiral
            return spiral(s.a, s.b, s.omega, s.climb, s.psi), s.initial, s.duration_s
        raise ConfigError(f"unknown scenario {name!r}; expected one of {list(SCENARIOS)}")


_TABLES = {
    "plant": Table1, "rotor": Rotors, "gains": Table2, "pid": PidGains, "sim": SimConfig,
    "disturbance": DisturbanceConfig, "sitl": SitlConfig, "sensor_noise": SensorNoise,
    "failsafe": Failsafe, "bridge": BridgeConfig, "zenoh": ZenohConfig,
}  # fmt: skip
_SCENARIO_TABLES = {
    "fixed_point": FixedPointScenario, "takeoff": TakeoffScenario, "spiral": SpiralScenario,
}  # fmt: skip


def config_from_dict(doc: Mapping[str, Any]) -> Config:
    """Config from a parsed TOML document; missing tables take the paper's defaults."""
    known = [*_TABLES, "scenario", "controller_model"]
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
    return Config(**kw)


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
    return "\n".join(out)


def with_overrides(cfg: Config, **tables: Mapping[str, Any]) -> Config:
    """cfg with some fields of some tables replaced, validated like a file."""
    kw = {}
    for name, changes in tables.items():
        base = as_table(getattr(cfg, name))
        base.update(changes)
        cls = type(getattr(cfg, name))
        kw[name] = from_table(cls, base, name)
    return replace(cfg, **kw)
