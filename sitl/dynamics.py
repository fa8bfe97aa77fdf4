"""Eq. 1: the nonlinear quadcopter model, corrected per shared/paper-notes.md items 1-4. Pure.

Frame: inertial x, y, z with z up; Z-Y-X Euler angles (phi, theta, psi). Euler-angle rates stand
in for body rates, as Eq. 1 does. Units: SI (m, s, kg, rad, N, N m) throughout.

Symbol   Code       Meaning                                          Unit
U1..U4   U1..U4     thrust and the three moment inputs (Eq. 2)       N, N, N, N m
w_r      w_r        Eq. 3 rotor speed combination                    rad/s
d1..d3   d          disturbance accelerations (Table 3)              m/s^2
others   p.*        Table 1 (sitl.params.Table1)

Centre of mass (not in the paper, whose model has it at the rotors' centre; Table 1's com_x,
com_y default 0): with it at r_c = (com_x, com_y, 0) in the body, the thrust U1 b3 acts at -r_c
from it and moments the body by -r_c x U1 e3 = U1 (-com_y, com_x, 0); the laws' model leaves it
out (it is the paper's), so it is a disturbance to them.

Rotor spin directions (paper-notes 2): Eq. 2's yaw row gives rotors 2 and 4 a positive reaction
torque about +z, so rotors 2 and 4 spin about -z (clockwise seen from above) and rotors 1 and 3
about +z (counter-clockwise). Eq. 3 counts 2 and 4 positive, so the rotors' angular momentum
about body z is h = -Jr w_r e3.
"""

from __future__ import annotations

from math import cos, sin
from typing import NamedTuple

from quadlink.sitl.params import Table1


class State(NamedTuple):
    """Eq. 1 state. Positions in m, angles in rad, rates in m/s and rad/s."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    phi: float = 0.0
    theta: float = 0.0
    psi: float = 0.0
    x_dot: float = 0.0
    y_dot: float = 0.0
    z_dot: float = 0.0
    phi_dot: float = 0.0
    theta_dot: float = 0.0
    psi_dot: float = 0.0


# The gyroscopic moment on the body is -Omega x h = Jr w_r (q, -p, 0) (module docstring), hence +1
# on roll and -1 on pitch: the printed signs. paper-notes 2 restores the missing body rate.
GYRO_SIGN = +1.0


def eq1_rhs(
    s: tuple[float, ...],
    U1: float,
    U2: float,
    U3: float,
    U4: float,
    w_r: float,
    d: tuple[float, float, float],
    p: Table1,
) -> tuple[float, ...]:
    """Time derivative of state `s` (State field order) under inputs U and disturbance d. Pure."""
    x, y, z, phi, theta, psi, x_dot, y_dot, z_dot, phi_dot, theta_dot, psi_dot = s
    m, Ix, Iy, Iz, Jr, l = p.m, p.Ix, p.Iy, p.Iz, p.Jr, p.l
    c_phi, s_phi = cos(phi), sin(phi)
    c_theta, s_theta = cos(theta), sin(theta)
    c_psi, s_psi = cos(psi), sin(psi)

    T = U1 / m  # thrust acceleration [m/s^2]
    x_ddot = T * (c_phi * s_theta * c_psi + s_phi * s_psi) - p.k1 / m * x_dot + d[0]
    y_ddot = T * (c_phi * s_theta * s_psi - s_phi * c_psi) - p.k2 / m * y_dot + d[1]  # note 1
    z_ddot = T * (c_phi * c_theta) - p.g - p.k3 / m * z_dot + d[2]

    # The rotational rows as moment balances, I * angle_ddot = sum of moments: each term is the
    # paper's term times that axis' inertia (one division per row instead of four).
    phi_ddot = (
        theta_dot * psi_dot * (Iy - Iz)
        + GYRO_SIGN * Jr * theta_dot * w_r  # paper-notes 2: theta_dot was missing
        + l * U2
        - l * p.k4 * phi_dot
        - U1 * p.com_y  # thrust off the centre of mass (module docstring); 0 in the paper
    ) / Ix
    theta_ddot = (
        phi_dot * psi_dot * (Iz - Ix)  # paper-notes 3: phi_dot psi_dot, not theta_dot psi_dot
        - GYRO_SIGN * Jr * phi_dot * w_r  # paper-notes 2: over Iy, not Ix
        + l * U3
        - l * p.k5 * theta_dot
        + U1 * p.com_x
    ) / Iy  # paper-notes 4: the drag term over Iy, not Ix
    psi_ddot = (
        phi_dot * theta_dot * (Ix - Iy) + p.C * U4 - l * p.k6 * psi_dot
    ) / Iz  # paper-notes 4: the drag term over Iz, not Ix
    return (
        x_dot, y_dot, z_dot, phi_dot, theta_dot, psi_dot,
        x_ddot, y_ddot, z_ddot, phi_ddot, theta_ddot, psi_ddot,
    )  # fmt: skip


def rotational_energy(s: State, p: Table1) -> float:
    """(Ix phi_dot^2 + Iy theta_dot^2 + Iz psi_dot^2) / 2  [J]; Eq. 1's coupling does no work."""
    return 0.5 * (p.Ix * s.phi_dot**2 + p.Iy * s.theta_dot**2 + p.Iz * s.psi_dot**2)
