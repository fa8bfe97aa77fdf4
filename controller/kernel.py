"""The controller's work of every period compiled by numba: the hybrid laws' control period
(hybrid_step, allocation, Eq. 3) and the state from ODOMETRY. Pure.

Nothing here is a new law. hybrid_period runs the hybrid branch of controller.flight's
control_step on the very functions of controller.laws, controller.allocation and sitl.mixing,
compiled as they are (quadlink.common.compiled makes them callable from compiled code); only
the arguments arrive as arrays, which cross into compiled code fastest, and are rebuilt into
the tuples those functions take. numba compiles without fast-math, so without fused
multiply-adds or reassociation, and its math functions are the C library's, as CPython's are:
the commands are the pure-Python path's bit for bit (tests/controller/test_kernel.py). The
command filter's discretisation (scipy's expm) stays in Python, computed once per (wn, dt).

Why compiled: the hybrid-bl laws and allocation took 47-69 us of each lockstep period
(bench/budget_period.py), the largest part of the controller's work, and the state from
ODOMETRY 13 us more; compiled they take a few. Without numba, or with NUMBA_DISABLE_JIT=1,
KERNEL and STATE_FROM_ODOMETRY are None and the Python code runs.
"""

from __future__ import annotations

from collections import namedtuple
from collections.abc import Callable, Sequence
from dataclasses import astuple, fields

import numpy as np

from quadlink.common import compiled, frames
from quadlink.common import mavlink_codec as codec
from quadlink.controller import allocation, laws
from quadlink.controller.params import Table2
from quadlink.controller.references import Ref
from quadlink.sitl import mixing
from quadlink.sitl.kernel import T1, airframe_array, airframe_of, as_array, table1_of
from quadlink.sitl.params import Rotors, Table1

# Table 2 as a namedtuple: the attribute access the laws do (k.M1, k.switching) compiles on it.
Table2Tuple = namedtuple("Table2Tuple", [f.name for f in fields(Table2)])  # type: ignore[misc]
T2 = len(Table2Tuple._fields)  # Table 2's length in the arrays
assert Table2Tuple._fields.index("switching") == 7 and T2 == 20, (
    "table2_of rebuilds Table 2 field by field"
)


def table2_of(g: np.ndarray) -> tuple:
    """Table2Tuple of gains_array's array, written out as compiled code needs it."""
    return Table2Tuple(g[0], g[1], g[2], g[3], g[4], g[5], g[6],
                       "sat" if g[7] == 1.0 else "sign", g[8], g[9], g[10], g[11], g[12],
                       g[13], g[14], g[15], g[16], g[17], g[18] == 1.0, g[19])  # fmt: skip


def gains_array(k: Table2) -> np.ndarray:
    """Table 2 as hybrid_period takes it: switching as 1.0 for "sat", 0.0 for "sign" (a string
    argument costs 8 us to cross into compiled code), attitude_feedforward as 1.0 or 0.0."""
    return np.array([float(v == "sat") if isinstance(v, str) else float(v) for v in astuple(k)])


# The float64 arrays hybrid_period takes and gives, by offset.
X_LEN = 39  # x: the state (12), the reference (x, y, z: 5 each; psi: 3), HybridState (9)
# k: Table 1 (T1), Table 2 (T2), the filter (Ad by rows, Bd: 12), the airframe's roll, pitch and
# yaw rows (12), then lo, hi [(rad/s)^2] and dt [s]
K_LEN = T1 + T2 + 27
R_LEN = 31  # result: HybridOutput (15), HybridState but w_r (8), Allocation (7), w_r (1)


def hybrid_period(x: np.ndarray, k: np.ndarray) -> np.ndarray:
    """One hybrid control period, controller.flight's control_step for the hybrid laws: the
    laws (hybrid_filtered), allocation (allocate_squared) and Eq. 3 of the speeds allocated,
    on arrays laid out as X_LEN, K_LEN and R_LEN say."""
    p = table1_of(k)
    gains = table2_of(k[T1 : T1 + T2])
    f = k[T1 + T2 : T1 + T2 + 12]
    F = ((f[0], f[1], f[2]), (f[3], f[4], f[5]), (f[6], f[7], f[8])), (f[9], f[10], f[11])
    af = airframe_of(k[T1 + T2 + 12 : T1 + T2 + 24])
    s = (x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11])
    ref = Ref((x[12], x[13], x[14], x[15], x[16]), (x[17], x[18], x[19], x[20], x[21]),
              (x[22], x[23], x[24], x[25], x[26]), (x[27], x[28], x[29]))  # fmt: skip
    c = laws.HybridState(x[30], x[31], (x[32], x[33], x[34]), (x[35], x[36], x[37]), x[38])
    out, c_next = laws.hybrid_filtered(s, ref, c, k[T1 + T2 + 26], p, gains, F)
    al = allocation.allocate_squared(out.U1, out.U2, out.U3, out.U4, p, af, k[T1 + T2 + 24],
                                     k[T1 + T2 + 25])  # fmt: skip
    r = np.empty(R_LEN)
    for i in range(15):
        r[i] = out[i]
    r[15], r[16] = c_next.xi1, c_next.xi2
    for i in range(3):
        r[17 + i], r[20 + i] = c_next.f_phi[i], c_next.f_theta[i]
    for i in range(4):
        r[23 + i] = al.w[i]
    r[27], r[28], r[29] = al.thrust_scale, al.rp_scale, al.yaw_scale
    r[30] = mixing.w_r_of(al.w, af)
    return r


KERNEL: Callable | None = compiled.njit(
    hybrid_period,
    table1_of, table2_of, airframe_of, laws.hybrid_filtered, laws.switch, laws.altitude_law,
    laws.thrust,
    laws.position_law, laws.limit_tilt, laws.limit_thrust, laws.attitude_from_acceleration,
    laws._add, laws._atan2,
    laws.attitude_feedforward, laws._feedforward, laws.filter_apply, laws.wrap_pi,
    laws.attitude_laws, allocation.allocate_squared, allocation._max_scale,
    mixing.split_inverse, mixing._norm2, mixing.w_r_of,
)  # fmt: skip


def _state_from_odometry(x: float, y: float, z: float, qw: float, qx: float, qy: float,
                         qz: float, vx: float, vy: float, vz: float, rollspeed: float,
                         pitchspeed: float, yawspeed: float) -> tuple[float, ...]:  # fmt: skip
    return codec.state_from_odometry(x, y, z, (qw, qx, qy, qz), (vx, vy, vz),
                                     (rollspeed, pitchspeed, yawspeed))  # fmt: skip


# mavlink_codec.state_from_odometry compiled: the controller's state from ODOMETRY every period
# (13 us in Python; floats are the cheapest arguments to pass in).
STATE_FROM_ODOMETRY: Callable | None = compiled.njit(
    _state_from_odometry,
    codec.state_from_odometry, frames.euler_from_quaternion, frames.rotate_to_world,
    frames.from_wire, frames.ned_to_enu, frames.euler_from_frd_ned, frames.flu_to_frd,
    frames.euler_rates,
)  # fmt: skip


def state_from_odometry(x: float, y: float, z: float, q: Sequence[float],
                        v_body_frd: Sequence[float], omega_frd: Sequence[float]
                        ) -> tuple[float, ...]:  # fmt: skip
    """mavlink_codec.state_from_odometry, by STATE_FROM_ODOMETRY where it is compiled."""
    if STATE_FROM_ODOMETRY is None:
        qt, vt, wt = tuple(q), tuple(v_body_frd), tuple(omega_frd)
        return codec.state_from_odometry(x, y, z, qt, vt, wt)  # type: ignore[arg-type]
    return STATE_FROM_ODOMETRY(x, y, z, q[0], q[1], q[2], q[3], *v_body_frd, *omega_frd)


def constants(p: Table1, k: Table2, r: Rotors, dt: float) -> np.ndarray:
    """hybrid_period's k for the nominal model p, gains k, rotors r and period dt [s]."""
    (a, b, c), B = laws.command_filter(k.attitude_filter_wn, dt)
    out = np.array([*as_array(p), *gains_array(k), *a, *b, *c, *B,
                    *airframe_array(mixing.AIRFRAMES[r.airframe]), r.omega_min**2,
                    r.omega_max**2, dt])  # fmt: skip
    assert out.shape == (K_LEN,)
    return out


_cached: tuple[tuple | None, np.ndarray] = (None, np.empty(0))


def hybrid(s: tuple[float, ...], ref: Ref, c: laws.HybridState, dt: float, p: Table1,
           k: Table2, r: Rotors) -> tuple[laws.HybridOutput, laws.HybridState,
                                          allocation.Allocation]:  # fmt: skip
    """hybrid_step, allocate and the next state's w_r by KERNEL: what control_step's Python
    path computes, bit for bit. The constants are made once for the (p, k, r, dt) in use."""
    global _cached
    key = _cached[0]
    if key is None or key[0] is not p or key[1] is not k or key[2] is not r or key[3] != dt:
        _cached = ((p, k, r, dt), constants(p, k, r, dt))
    x = np.array((*s, *ref.x, *ref.y, *ref.z, *ref.psi, c.xi1, c.xi2, *c.f_phi, *c.f_theta,
                  c.w_r))  # fmt: skip
    v = KERNEL(x, _cached[1]).tolist()  # type: ignore[misc]
    return (laws.HybridOutput(*v[:15]),
            laws.HybridState(v[15], v[16], (v[17], v[18], v[19]), (v[20], v[21], v[22]), v[30]),
            allocation.Allocation((v[23], v[24], v[25], v[26]), v[27], v[28], v[29]))  # fmt: skip


def warm() -> str:
    """Compile the kernel now (or load it from numba's cache), not at the first period; says
    which laws run."""
    if KERNEL is not None:
        KERNEL(np.zeros(X_LEN), constants(Table1(), Table2(), Rotors(), 0.004))
    if STATE_FROM_ODOMETRY is not None:
        STATE_FROM_ODOMETRY(*(0.0,) * 3, 1.0, *(0.0,) * 9)
    return compiled.describe(KERNEL)
