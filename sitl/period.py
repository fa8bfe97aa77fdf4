"""The simulator's lockstep period in one compiled call: the plant advanced one control period
(plant.plant_advance), then the ground truth of the new time (sitl.truth) and what perfect
sensors read of it (sensors.true_readings). Pure.

Nothing here is new physics: period_of composes the very functions of sitl.plant, sitl.kernel,
sitl.truth and sitl.sensors, compiled as they are (without fast-math: the results are the
Python path's bit for bit, tests/sitl/test_kernel.py). It covers the period every lockstep
flight spends most of its time in: in the air from start to end, rotors without a lag. Any
other period (one that starts on or reaches the ground, a motor lag tau > 0) gives None, and
the caller flies it by plant_advance, Truth and true_readings in Python and the kernels they
use. Why one call: around the three kernels of a period the Python (rotor clipping, Eq. 2,
the arrays in and out, the wire state's tuples, the sensors' readings) took about as long as
the kernels themselves (bench/budget_period.py).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from quadlink.common import compiled, frames
from quadlink.common.frames import Readings, Vec3, WireState
from quadlink.sitl import kernel, mixing, plant, sensors, truth
from quadlink.sitl.dynamics import State
from quadlink.sitl.kernel import T1, airframe_array, airframe_of, as_array, table1_of
from quadlink.sitl.params import Rotors, Table1

# k: Table 1 (T1), the airframe's rows (12), omega_min, omega_max [rad/s], h [s], n, the ground
# (1 or 0), the magnetic field in NED [gauss] (3), the home altitude [m AMSL].
K_LEN = T1 + 21
# x: the state (12), the rotor command [rad/s] (4), d(t) at each step's start, midpoint and end
# (9 a step), d(t) at the period's end (3). The result, R_LEN floats: 1.0 if the period was
# flown here (0.0: fly it in Python), the state (12), the rotor speeds (4), the wire state
# (truth.W_LEN), the magnetometer (3), pressure [hPa], pressure altitude [m], temperature [C].
R_LEN = 1 + 12 + 4 + truth.W_LEN + 6


def period_of(x: np.ndarray, k: np.ndarray) -> np.ndarray:
    """One control period in the air: plant_advance's tau = 0 path, then truth_of and
    true_readings at the new time, laid out as K_LEN and R_LEN say."""
    p = table1_of(k)
    af = airframe_of(k[T1 : T1 + 12])
    h, n, ground = k[T1 + 14], int(k[T1 + 15]), k[T1 + 16] == 1.0
    w = plant.clip4((x[12], x[13], x[14], x[15]), k[T1 + 12], k[T1 + 13])
    U1, U2, U3, U4 = mixing.inputs_from_rotor_speeds(w, p, af)
    y = np.empty(12 + 9 * n)
    y[:12] = x[:12]
    y[12:] = x[16 : 16 + 9 * n]
    out = kernel.rk4_steps(y, U1, U2, U3, U4, mixing.w_r_of(w, af), h, n, k[:T1])
    r = np.zeros(R_LEN)
    if ground and (x[2] <= 0.0 or not plant.stays_aloft(out[:, 2])):
        return r  # the ground acts: plant._steps flies it
    r[0] = 1.0
    e = out[n - 1]
    s = (e[0], e[1], e[2], e[3], e[4], e[5], e[6], e[7], e[8], e[9], e[10], e[11])
    b = 16 + 9 * n
    acc = plant.acceleration_at(s, w, (x[b], x[b + 1], x[b + 2]), p, ground, af)
    wire = frames.to_wire(s, acc, p.g)
    rd = sensors.true_readings(wire, (k[T1 + 17], k[T1 + 18], k[T1 + 19]), k[T1 + 20])
    for i in range(12):
        r[1 + i] = s[i]
    for i in range(4):
        r[13 + i] = w[i]
    truth.put_wire(r, 17, wire)
    i = 17 + truth.W_LEN
    r[i], r[i + 1], r[i + 2] = rd.mag_frd_gauss
    r[i + 3], r[i + 4], r[i + 5] = rd.abs_pressure_hpa, rd.pressure_alt_m, rd.temperature_c
    return r


KERNEL: Callable | None = compiled.njit(
    period_of,
    *truth.CALLEES, kernel.rk4_steps, plant.clip4, plant.stays_aloft, sensors.true_readings,
    sensors.magnetometer, sensors.isa_pressure_hpa, sensors.isa_temperature_c,
)  # fmt: skip

Sensed = tuple[State, tuple[float, float, float, float], WireState, Readings]


class Period:
    """period_of for one plant, physics step and sensor site: (state, rotor speeds, wire state,
    perfect readings) after one control period, or None where it does not apply (module
    docstring)."""

    def __init__(self, p: Table1, r: Rotors, h_us: int, n: int, field_ned_gauss: Vec3,
                 home_alt_m: float) -> None:  # fmt: skip
        self.on = KERNEL is not None and r.tau <= 0.0
        self.h, self.n, self.ground = h_us * 1e-6, n, r.ground
        self.k = np.array([*as_array(p), *airframe_array(mixing.AIRFRAMES[r.airframe]),
                           r.omega_min, r.omega_max, self.h, float(n), float(r.ground),
                           *field_ned_gauss, home_alt_m])  # fmt: skip
        assert self.k.shape == (K_LEN,)

    def __call__(self, s: Sequence[float], w_cmd: Sequence[float], t_us: int, t_end_us: int,
                 d: plant.Disturbance) -> Sensed | None:  # fmt: skip
        """The period from t_us to t_end_us under w_cmd held, d the disturbance."""
        if not self.on or (self.ground and s[2] <= 0.0):  # on the ground: plant._steps flies it
            return None
        x = [*s, *w_cmd, *plant.disturbance_samples(d, t_us * 1e-6, self.h, self.n),
             *d(t_end_us * 1e-6)]  # the last: the truth's, at Session.truth's time  # fmt: skip
        v = KERNEL(np.array(x), self.k).tolist()  # type: ignore[misc]
        if v[0] != 1.0:
            return None
        wire = truth.wire_at(v, 17)
        i = 17 + truth.W_LEN
        readings = Readings(wire.specific_force_frd, wire.omega_frd, (v[i], v[i + 1], v[i + 2]),
                            v[i + 3], v[i + 4], v[i + 5])  # fmt: skip
        return State(*v[1:13]), (v[13], v[14], v[15], v[16]), wire, readings


def warm() -> str:
    """Compile the kernel now (or load it from numba's cache), not at the first period."""
    if KERNEL is not None:
        p = Period(Table1(), Rotors(), 1000, 1, (0.2, 0.0, 0.4), 0.0)
        p((0.0, 0.0, 1.0, *(0.0,) * 9), (0.0,) * 4, 0, 1000, lambda t: (0.0, 0.0, 0.0))
    return compiled.describe(KERNEL)
