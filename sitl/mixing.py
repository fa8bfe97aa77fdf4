"""Eq. 2 (rotor mixing, plus airframe) and Eq. 3 (gyroscopic rotor speed), with the inverse. Pure.

Rotor positions, read off Eq. 2's rows in the paper's z-up frame: a thrust f at (rx, ry) gives the
moment (ry f, -rx f, 0), so U2 = kt (w1^2 - w3^2) (roll) puts rotor 1 on +y and rotor 3 on -y, and
U3 = kt (w4^2 - w2^2) (pitch) puts rotor 4 on -x and rotor 2 on +x: 1, 2, 3, 4 go clockwise seen
from above (+y, +x, -y, -x), each at arm length l. U4 = kb (-w1^2 + w2^2 - w3^2 + w4^2); spin
directions are in sitl.dynamics. Units: rad/s, N, N m.
"""

from __future__ import annotations

import numpy as np

from sitl.params import Table1


def mixing_matrix(p: Table1) -> np.ndarray:
    """Eq. 2: [U1, U2, U3, U4] = B @ [w1^2, w2^2, w3^2, w4^2]."""
    kt, kb = p.kt, p.kb
    return np.array(
        [
            [kt, kt, kt, kt],
            [kt, 0.0, -kt, 0.0],
            [0.0, -kt, 0.0, kt],
            [-kb, kb, -kb, kb],
        ]
    )


def inputs_from_rotor_speeds(
    w: tuple[float, float, float, float], p: Table1
) -> tuple[float, float, float, float]:
    """Eq. 2 row by row: (U1, U2, U3, U4) from rotor speeds w [rad/s]."""
    w1s, w2s, w3s, w4s = w[0] * w[0], w[1] * w[1], w[2] * w[2], w[3] * w[3]
    kt, kb = p.kt, p.kb
    U1 = kt * (w1s + w2s + w3s + w4s)
    U2 = kt * (w1s - w3s)
    U3 = kt * (w4s - w2s)
    U4 = kb * (-w1s + w2s - w3s + w4s)
    return U1, U2, U3, U4


def w_r_of(w: tuple[float, float, float, float]) -> float:
    """Eq. 3: w_r = -w1 + w2 - w3 + w4  [rad/s]."""
    return -w[0] + w[1] - w[2] + w[3]


def rotor_speeds_squared(
    U1: float, U2: float, U3: float, U4: float, p: Table1
) -> tuple[float, float, float, float]:
    """Inverse of Eq. 2: (w1^2, ..., w4^2) [(rad/s)^2] that produce (U1, U2, U3, U4) exactly.

    The three parts (thrust, roll/pitch, yaw) are returned summed; controller.allocation keeps
    them apart to saturate one before the other.
    """
    T = U1 / (4.0 * p.kt)
    r = U2 / (2.0 * p.kt)
    q = U3 / (2.0 * p.kt)
    y = U4 / (4.0 * p.kb)
    return T + r - y, T - q + y, T - r - y, T + q + y
