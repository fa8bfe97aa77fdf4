"""The simulator's ground truth of every period compiled by numba: the acceleration (Eq. 1 at the
state, plant.acceleration_at) and the wire frames (frames.to_wire). Pure.

The same functions compiled as they are, without fast-math, their results the pure-Python
path's bit for bit (tests/sitl/test_kernel.py). Why: the truth took 16 us of the simulator's
period in Python (bench/budget_period.py); compiled it takes a few. Without numba, or with
NUMBA_DISABLE_JIT=1, KERNEL is None and plant.acceleration and frames.to_wire run in Python.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from quadlink.common import compiled, frames
from quadlink.common.frames import WireState
from quadlink.sitl import dynamics, mixing, plant
from quadlink.sitl.kernel import T1, airframe_array, airframe_of, as_array, table1_of
from quadlink.sitl.params import Rotors, Table1

X_LEN = 19  # x: the state (12), the rotor speeds (4), the disturbance d(t) (3)
K_LEN = T1 + 13  # k: Table 1 (T1), the airframe's roll, pitch and yaw rows (12), the ground
W_LEN = 22  # a WireState, flat: p_ned, v_ned, a_ned (3 each), q (4), euler, omega, force (3 each)


def truth_of(x: np.ndarray, k: np.ndarray) -> np.ndarray:
    """to_wire of the state and its acceleration, flat (put_wire)."""
    p = table1_of(k)
    af = airframe_of(k[T1 : T1 + 12])
    s = (x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11])
    acc = plant.acceleration_at(s, (x[12], x[13], x[14], x[15]), (x[16], x[17], x[18]), p,
                                k[T1 + 12] == 1.0, af)  # fmt: skip
    out = np.empty(W_LEN)
    put_wire(out, 0, frames.to_wire(s, acc, p.g))
    return out


def put_wire(out: np.ndarray, i: int, w: WireState) -> None:
    """w written flat into out[i : i + W_LEN]."""
    for j in range(3):
        out[i + j], out[i + 3 + j], out[i + 6 + j] = w.p_ned[j], w.v_ned[j], w.a_ned[j]
        out[i + 13 + j], out[i + 16 + j], out[i + 19 + j] = (
            w.euler_frd_ned[j], w.omega_frd[j], w.specific_force_frd[j])  # fmt: skip
    for j in range(4):
        out[i + 9 + j] = w.q_frd_to_ned[j]


def wire_at(v: Sequence[float], i: int) -> WireState:
    """The WireState put_wire wrote at v[i:] (v a list of its floats)."""
    return WireState((v[i], v[i + 1], v[i + 2]), (v[i + 3], v[i + 4], v[i + 5]),
                     (v[i + 6], v[i + 7], v[i + 8]), (v[i + 9], v[i + 10], v[i + 11], v[i + 12]),
                     (v[i + 13], v[i + 14], v[i + 15]), (v[i + 16], v[i + 17], v[i + 18]),
                     (v[i + 19], v[i + 20], v[i + 21]))  # fmt: skip


# What truth_of calls, made callable from compiled code (sitl.period compiles them too).
CALLEES = (
    table1_of, airframe_of, plant.acceleration_at, plant.rests, plant.on_ground, dynamics.eq1_rhs,
    mixing.inputs_from_rotor_speeds, mixing.w_r_of, frames.to_wire, frames.euler_to_frd_ned,
    frames.enu_to_ned, frames.quaternion_from_euler, frames.flu_to_frd, frames.body_rates,
    frames.rotate_to_body, put_wire,
)  # fmt: skip
KERNEL: Callable | None = compiled.njit(truth_of, *CALLEES)


def constants(p: Table1, r: Rotors) -> np.ndarray:
    """truth_of's k for Table 1 p and rotors r."""
    return np.array([*as_array(p), *airframe_array(mixing.AIRFRAMES[r.airframe]),
                     float(r.ground)])  # fmt: skip


class Truth:
    """The wire state of (s, w, d(t)) for one plant: compiled where KERNEL is, else Python."""

    def __init__(self, p: Table1, r: Rotors) -> None:
        self.p, self.r, self.k = p, r, constants(p, r)

    def __call__(self, s: Sequence[float], w: Sequence[float], d_t: Sequence[float]
                 ) -> WireState:  # fmt: skip
        if KERNEL is None:
            a = plant.acceleration_at(s, w, d_t, self.p, self.r.ground,  # type: ignore[arg-type]
                                      mixing.AIRFRAMES[self.r.airframe])  # fmt: skip
            return frames.to_wire(s, a, self.p.g)
        return wire_at(KERNEL(np.array((*s, *w, *d_t)), self.k).tolist(), 0)


def warm() -> str:
    """Compile the kernel now (or load it from numba's cache), not at the first sensors."""
    if KERNEL is not None:
        KERNEL(np.zeros(X_LEN), constants(Table1(), Rotors()))
    return compiled.describe(KERNEL)
