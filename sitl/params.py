"""Table 1 (plant) and the rotor limits, as configuration tables (quadlink.common.schema).
Pure. SI units throughout.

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
-        com_x/y  centre of mass off the rotors' centre, body x, y     m   (not in the paper)
"""

from __future__ import annotations

from dataclasses import dataclass

from quadlink.common.schema import ConfigError, param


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
    # Not in the paper (0: its model): the thrust then acts off the centre of mass and
    # moments the body (sitl.dynamics); quadlink sweep varies it.
    com_x: float = param(0.0, "m", lo=-0.1, hi=0.1, doc="centre of mass along body x")
    com_y: float = param(0.0, "m", lo=-0.1, hi=0.1, doc="centre of mass along body y")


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
