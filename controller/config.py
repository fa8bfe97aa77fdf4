"""[scenario.*]: the paper's three scenarios as configuration tables, the trajectory each
flies, and what the controller process reads of the one configuration (quadlink.config.Config).
Pure."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

from quadlink.common.schema import ConfigError, param
from quadlink.common.signing import SecurityConfig
from quadlink.controller.params import (
    BatteryConfig,
    Failsafe,
    GeometricGains,
    PidGains,
    Table2,
    VehicleConfig,
)
from quadlink.controller.references import Trajectory, fixed_point, spiral, takeoff
from quadlink.sitl.config import SimulatorSettings
from quadlink.sitl.params import Table1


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


def scenario(
    name: str, fp: FixedPointScenario, to: TakeoffScenario, sp: SpiralScenario
) -> tuple[Trajectory, tuple[float, ...], float]:
    """(trajectory, initial (x, y, z, psi), duration [s]) of scenario `name`."""
    if name == "fixed-point":
        return fixed_point(*fp.target), fp.initial, fp.duration_s
    if name == "takeoff":
        return takeoff(to.h, to.T, to.steps), to.initial, to.duration_s
    if name == "spiral":
        return spiral(sp.a, sp.b, sp.omega, sp.climb, sp.psi), sp.initial, sp.duration_s
    raise ConfigError(f"unknown scenario {name!r}; expected one of {list(SCENARIOS)}")


class ControllerSettings(SimulatorSettings, Protocol):
    """The tables the controller process reads (the simulator's too: where it listens, home,
    the loop rates); quadlink.config.Config is one (read-only)."""

    gains: Table2
    pid: PidGains
    geometric: GeometricGains
    failsafe: Failsafe
    vehicle: VehicleConfig
    battery: BatteryConfig
    security: SecurityConfig
    law: Mapping[str, float]  # a plug-in law's parameters ([law])

    @property
    def nominal(self) -> Table1: ...
    def scenario(self, name: str) -> tuple[Trajectory, tuple[float, ...], float]: ...
