"""Eq. 2 (rotor mixing) and Eq. 3 (gyroscopic rotor speed), with the inverse, per airframe. Pure.

The paper's Eq. 2 is a plus airframe. Rotor positions, read off its rows in the paper's z-up
frame (body x forward, y left): a thrust f at (rx, ry) gives the moment (ry f, -rx f, 0), so
U2 = kt (w1^2 - w3^2) (roll) puts rotor 1 on +y (left) and rotor 3 on -y (right), and
U3 = kt (w4^2 - w2^2) (pitch) puts rotor 4 on -x (back) and rotor 2 on +x (front): 1, 2, 3, 4
go clockwise seen from above (left, front, right, back), each at arm length l.
U4 = kb (-w1^2 + w2^2 - w3^2 + w4^2): rotors 2 and 4 turn clockwise seen from above (their
reaction torque on the body is +z), 1 and 3 counter-clockwise (sitl.dynamics, paper-notes 2).

Quad-X, in PX4's numbering (its quadrotor-x airframes and the Gazebo iris model): motor 1
front-right CCW, 2 rear-left CCW, 3 front-left CW, 4 rear-right CW, arms at 45 degrees, so each
rotor's lever arm about x and y is l / sqrt(2). HIL_ACTUATOR_CONTROLS.controls[i] drives rotor
i + 1 of the airframe in use.

Each airframe is four rows of coefficients, U1 = kt sum(w_i^2), U2 = kt sum(roll_i w_i^2),
U3 = kt sum(pitch_i w_i^2), U4 = kb sum(yaw_i w_i^2), with yaw_i = +1 for a clockwise rotor;
Eq. 3 generalises to w_r = sum(yaw_i w_i). The rows are orthogonal, which makes the inverse a
sum of rows. Units: rad/s, N, N m.
"""

from __future__ import annotations

from math import sqrt
from typing import NamedTuple

import numpy as np

from quadlink.sitl.params import Table1

Rotor4 = tuple[float, float, float, float]


class Airframe(NamedTuple):
    """Rotor geometry as the coefficients of Eq. 2's rows (module docstring)."""

    name: str
    roll: Rotor4
    pitch: Rotor4
    yaw: Rotor4  # +1: the rotor turns clockwise seen from above


_R2 = 1.0 / sqrt(2.0)
PLUS = Airframe("plus", roll=(1.0, 0.0, -1.0, 0.0), pitch=(0.0, -1.0, 0.0, 1.0),
                yaw=(-1.0, 1.0, -1.0, 1.0))  # fmt: skip
QUAD_X = Airframe("quad-x", roll=(-_R2, _R2, _R2, -_R2), pitch=(-_R2, _R2, -_R2, _R2),
                  yaw=(-1.0, -1.0, 1.0, 1.0))  # fmt: skip
AIRFRAMES = {a.name: a for a in (PLUS, QUAD_X)}


def mixing_matrix(p: Table1, af: Airframe = PLUS) -> np.ndarray:
    """Eq. 2: [U1, U2, U3, U4] = B @ [w1^2, w2^2, w3^2, w4^2]. For the plus airframe:
    [[kt, kt, kt, kt], [kt, 0, -kt, 0], [0, -kt, 0, kt], [-kb, kb, -kb, kb]]."""
    kt, kb = p.kt, p.kb
    return np.array([[kt] * 4, [kt * c for c in af.roll], [kt * c for c in af.pitch],
                     [kb * c for c in af.yaw]])  # fmt: skip


def inputs_from_rotor_speeds(w: Rotor4, p: Table1, af: Airframe = PLUS
                             ) -> tuple[float, float, float, float]:  # fmt: skip
    """Eq. 2 row by row: (U1, U2, U3, U4) from rotor speeds w [rad/s]."""
    w1s, w2s, w3s, w4s = w[0] * w[0], w[1] * w[1], w[2] * w[2], w[3] * w[3]
    kt, kb = p.kt, p.kb
    r, q, y = af.roll, af.pitch, af.yaw
    U1 = kt * (w1s + w2s + w3s + w4s)
    U2 = kt * (r[0] * w1s + r[1] * w2s + r[2] * w3s + r[3] * w4s)
    U3 = kt * (q[0] * w1s + q[1] * w2s + q[2] * w3s + q[3] * w4s)
    U4 = kb * (y[0] * w1s + y[1] * w2s + y[2] * w3s + y[3] * w4s)
    return U1, U2, U3, U4


def w_r_of(w: Rotor4, af: Airframe = PLUS) -> float:
    """Eq. 3: w_r = -w1 + w2 - w3 + w4 for the plus airframe, sum(yaw_i w_i) in general [rad/s]."""
    y = af.yaw
    return y[0] * w[0] + y[1] * w[1] + y[2] * w[2] + y[3] * w[3]


def _norm2(row: Rotor4) -> float:
    return row[0] * row[0] + row[1] * row[1] + row[2] * row[2] + row[3] * row[3]


def split_inverse(U1: float, U2: float, U3: float, U4: float, p: Table1, af: Airframe = PLUS
                  ) -> tuple[float, Rotor4, Rotor4]:  # fmt: skip
    """The inverse of Eq. 2 in three parts, w_i^2 = T + rp_i + yaw_i: returns (T, rp, yaw).

    Orthogonal rows: w^2 = sum over rows of U_row row / (k_row |row|^2). For the plus airframe,
    T = U1/(4 kt), rp = (U2, -U3, -U2, U3)/(2 kt), yaw = (-U4, U4, -U4, U4)/(4 kb).
    """
    T = U1 / (4.0 * p.kt)
    a = U2 / (p.kt * _norm2(af.roll))
    b = U3 / (p.kt * _norm2(af.pitch))
    c = U4 / (p.kb * _norm2(af.yaw))
    r, q, y = af.roll, af.pitch, af.yaw
    rp = (a * r[0] + b * q[0], a * r[1] + b * q[1], a * r[2] + b * q[2], a * r[3] + b * q[3])
    return T, rp, (c * y[0], c * y[1], c * y[2], c * y[3])


def rotor_speeds_squared(U1: float, U2: float, U3: float, U4: float, p: Table1,
                         af: Airframe = PLUS) -> Rotor4:  # fmt: skip
    """Inverse of Eq. 2: (w1^2, ..., w4^2) [(rad/s)^2] that produce (U1, U2, U3, U4) exactly."""
    T, rp, yaw = split_inverse(U1, U2, U3, U4, p, af)
    return (T + rp[0] + yaw[0], T + rp[1] + yaw[1], T + rp[2] + yaw[2], T + rp[3] + yaw[3])
