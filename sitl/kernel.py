"""The plant's inner loop compiled by numba: n RK4 steps of Eq. 1 with the inputs held. Pure.

Nothing here is new physics. Eq. 1 is sitl.dynamics.eq1_rhs, the same source compiled; the RK4
step is sitl.integrate's tableau, written element by element into one reused array (array
expressions would allocate a temporary for each operation). The operations and their order are
those of the pure-Python path (plant._steps over integrate.rk4_step), without fast-math and so
without fused multiply-adds: the results are the same bit for bit (tests/sitl/test_kernel.py).
Ground contact stays in plant._steps, which gives a period in which the vehicle touches the
ground to the pure-Python path.

Why compiled: at 12 states each Python float operation costs tens of nanoseconds boxed, and
the four RK4 steps of a control period took 55 us of the lockstep loop's 250 (bench/); compiled
they take about 2 us. Without numba, or with numba's own NUMBA_DISABLE_JIT=1 (the benchmarks'
baseline), KERNEL is None and the plant runs in Python alone. quadlink.common.compiled keeps
numba's cache in step with every source compiled here, eq1_rhs's included.
"""

from __future__ import annotations

from collections import namedtuple
from collections.abc import Callable
from dataclasses import astuple, fields

import numpy as np

from quadlink.common import compiled
from quadlink.sitl.dynamics import eq1_rhs
from quadlink.sitl.mixing import Airframe
from quadlink.sitl.params import Table1

# Table 1 as a namedtuple: the attribute access eq1_rhs does (p.m, p.Ix, ...) compiles on it.
Table1Tuple = namedtuple("Table1Tuple", [f.name for f in fields(Table1)])  # type: ignore[misc]


def as_array(p: Table1) -> np.ndarray:
    """Table 1 as the kernel takes it (an array crosses into compiled code fastest)."""
    return np.array(astuple(p), dtype=np.float64)


def table1_of(a: np.ndarray) -> tuple:
    """Table1Tuple of as_array's array, written out as compiled code needs it."""
    return Table1Tuple(a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9], a[10], a[11],
                       a[12], a[13], a[14], a[15], a[16], a[17])  # fmt: skip


# Table 1's length in the kernels' arrays: what follows it is laid out from here.
T1 = len(Table1Tuple._fields)
assert T1 == 18, "table1_of lists every field of Table 1"


def airframe_array(af: Airframe) -> tuple[float, ...]:
    """An airframe's roll, pitch and yaw rows, 12 floats, as the kernels take them."""
    return (*af.roll, *af.pitch, *af.yaw)


def airframe_of(a: np.ndarray) -> Airframe:
    """The Airframe of airframe_array's floats (its name is not needed in compiled code)."""
    return Airframe("", (a[0], a[1], a[2], a[3]), (a[4], a[5], a[6], a[7]),
                    (a[8], a[9], a[10], a[11]))  # fmt: skip


def rk4_steps(x: np.ndarray, U1: float, U2: float, U3: float, U4: float, w_r: float, h: float,
              n: int, pa: np.ndarray) -> np.ndarray:  # fmt: skip
    """n RK4 steps of h [s] of Eq. 1 with U1..U4 and w_r held: x[:12] is the state, x[12 + 9 j:]
    the disturbance at step j's start, midpoint and end (3 each); pa is Table 1 (as_array). The
    state after each step: an (n, 12) array (plant._steps reads the heights for ground contact).
    """
    p = table1_of(pa)
    out = np.empty((n, 12))
    y = x[:12].copy()
    yk = np.empty(12)  # the stage's argument: the only other array, reused (no temporaries)
    h2 = 0.5 * h
    h6 = h / 6.0
    for j in range(n):
        b = 12 + 9 * j
        d_start, d_mid, d_end = x[b : b + 3], x[b + 3 : b + 6], x[b + 6 : b + 9]
        k1 = eq1_rhs(y, U1, U2, U3, U4, w_r, d_start, p)
        for i in range(12):
            yk[i] = y[i] + h2 * k1[i]
        k2 = eq1_rhs(yk, U1, U2, U3, U4, w_r, d_mid, p)
        for i in range(12):
            yk[i] = y[i] + h2 * k2[i]
        k3 = eq1_rhs(yk, U1, U2, U3, U4, w_r, d_mid, p)
        for i in range(12):
            yk[i] = y[i] + h * k3[i]
        k4 = eq1_rhs(yk, U1, U2, U3, U4, w_r, d_end, p)
        for i in range(12):
            y[i] = y[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
        out[j] = y
    return out


KERNEL: Callable | None = compiled.njit(rk4_steps, eq1_rhs, table1_of)


def warm() -> str:
    """Compile the kernel now (or load it from numba's cache), not at the first step; says
    which plant runs."""
    if KERNEL is not None:
        KERNEL(np.zeros(21), 0.0, 0.0, 0.0, 0.0, 0.0, 1e-3, 1, as_array(Table1()))
    return compiled.describe(KERNEL)
