"""The plant step: Eq. 2 mixing, Eq. 1 integrated by RK4, motor lag and ground contact. Pure.

Composition only; each equation lives in its own module (dynamics, mixing, integrate).
Ground model (not in the paper, whose runs start in the air at z = 0): a plane at z = 0 with
inelastic, high-friction contact. A vehicle on the ground (z <= 0, z_dot <= 0) rests, every
rate zero, while its vertical thrust acceleration U1/m cos(phi) cos(theta) + d3 does not exceed
g; when a step would take it below z = 0 it touches down: z = 0 and every rate zero. Tilted less
than TIP_OVER from upright (phi, theta) it stands level on its legs (psi kept); beyond, it lies as
it fell (a crash, a rotor lost). Without the legs, a hover's sign() chatter at touchdown left a
resting vehicle pitched 17 deg (seen under docker compose), and the next take-off thrust
sideways along the ground into the geofence.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from math import cos, exp, radians

import numpy as np

from quadlink.sitl.dynamics import State, eq1_rhs
from quadlink.sitl.integrate import rk4_step
from quadlink.sitl.kernel import KERNEL, as_array
from quadlink.sitl.mixing import AIRFRAMES, PLUS, Airframe, inputs_from_rotor_speeds, w_r_of
from quadlink.sitl.params import Rotors, Table1

Disturbance = Callable[[float], tuple[float, float, float]]
Rotor4 = tuple[float, float, float, float]


def clip_rotors(w_cmd: Sequence[float], r: Rotors) -> Rotor4:
    """The command clipped to [omega_min, omega_max]: a rotor cannot do more."""
    return clip4(w_cmd, r.omega_min, r.omega_max)


def clip4(w: Sequence[float], lo: float, hi: float) -> Rotor4:
    """Four rotor speeds clipped to [lo, hi] (written out: a generator cost 1.7 us a period)."""
    return (min(hi, max(lo, w[0])), min(hi, max(lo, w[1])), min(hi, max(lo, w[2])),
            min(hi, max(lo, w[3])))  # fmt: skip


def rotor_step(w: Rotor4, w_cmd: Rotor4, h: float, r: Rotors) -> Rotor4:
    """Rotor speeds after h [s] under the clipped command through the first-order lag tau (exact
    for a command held over h); tau = 0 follows at once (the paper's model)."""
    c = clip_rotors(w_cmd, r)
    if r.tau <= 0.0:
        return c
    return lag4(w, c, exp(-h / r.tau))


def lag4(w: Rotor4, c: Rotor4, a: float) -> Rotor4:
    """c + (w - c) a, rotor by rotor: the exact first-order response over a step, a = exp(-h /
    tau) (written out, as quadlink.batch compiles it)."""
    return (c[0] + (w[0] - c[0]) * a, c[1] + (w[1] - c[1]) * a, c[2] + (w[2] - c[2]) * a,
            c[3] + (w[3] - c[3]) * a)  # fmt: skip


def disturbance_samples(d: Disturbance, t: float, h: float, n: int) -> list[float]:
    """d at the start, midpoint and end of each of n RK4 steps of h from t (the times rk4_step
    evaluates it at), flat, as the compiled kernels take them."""
    h2, x = 0.5 * h, []
    for j in range(n):
        tj = t + j * h
        x += d(tj)
        x += d(tj + h2)
        x += d(tj + h)
    return x


def stays_aloft(z: Sequence[float]) -> bool:
    """The heights after each step of a period that started in the air: z > 0 before the last
    step and z >= 0 after it, so the ground never acted."""
    n = len(z)
    for j in range(n - 1):
        if not z[j] > 0.0:
            return False
    return z[n - 1] >= 0.0


def on_ground(s: Sequence[float]) -> bool:
    """z <= 0 and not rising."""
    return s[2] <= 0.0 and s[8] <= 0.0


def rests(s: Sequence[float], U1: float, d3: float, p: Table1) -> bool:
    """On the ground, with vertical thrust acceleration not above g: the ground carries it."""
    return on_ground(s) and U1 / p.m * cos(s[3]) * cos(s[4]) + d3 <= p.g


TIP_OVER = radians(30.0)  # the tilt from upright beyond which the legs no longer right it
_COS_TIP_OVER = cos(TIP_OVER)


def _stopped(s: Sequence[float]) -> State:
    """s on the ground plane, every rate zero: level on its legs, or as it fell beyond
    TIP_OVER."""
    return State(*stopped(s))


def stopped(s: Sequence[float]) -> tuple[float, ...]:
    """_stopped's state as a plain tuple (quadlink.batch compiles this)."""
    if cos(s[3]) * cos(s[4]) >= _COS_TIP_OVER:  # cos of the tilt of the body z axis
        return (s[0], s[1], 0.0, 0.0, 0.0, s[5], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    return (s[0], s[1], 0.0, s[3], s[4], s[5], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def plant_step(
    s: Sequence[float],
    w: Rotor4,
    t: float,
    h: float,
    p: Table1,
    d: Disturbance,
    ground: bool = True,
    af: Airframe = PLUS,
) -> State:
    """State after one RK4 step of h [s] from time t [s], rotor speeds w [rad/s] held (ZOH)."""
    return State(*_steps(s, w, t, h, 1, p, d, ground, af))


def _steps(
    s: Sequence[float],
    w: Rotor4,
    t: float,
    h: float,
    n: int,
    p: Table1,
    d: Disturbance,
    ground: bool,
    af: Airframe,
) -> Sequence[float]:
    """n RK4 steps of h with w held: the inner loop, on plain sequences (compiled where
    sitl.kernel can, with the same results)."""
    U1, U2, U3, U4 = inputs_from_rotor_speeds(w, p, af)
    w_r = w_r_of(w, af)
    if KERNEL is not None and not (ground and s[2] <= 0.0):
        x = [*s, *disturbance_samples(d, t, h, n)]
        out = KERNEL(np.array(x), U1, U2, U3, U4, w_r, h, n, _table1_array(p))
        # In the air throughout: the loop below would have done exactly this. A period that
        # reaches the ground is flown below.
        if not ground or stays_aloft(out[:, 2].tolist()):
            return out[-1].tolist()

    def f(tau: float, y: Sequence[float]) -> tuple[float, ...]:
        return eq1_rhs(y, U1, U2, U3, U4, w_r, d(tau), p)

    for j in range(n):
        tj = t + j * h
        if ground and s[2] <= 0.0 and rests(s, U1, d(tj)[2], p):  # z first: cheap in flight
            s = _stopped(s)
            continue
        s = rk4_step(f, tj, s, h)
        if ground and s[2] < 0.0:
            s = _stopped(s)
    return s


_cached: tuple[Table1 | None, np.ndarray | None] = (None, None)


def _table1_array(p: Table1) -> np.ndarray:
    """p as the kernel takes it, converted once for the Table 1 in use."""
    global _cached
    if _cached[0] is not p:
        _cached = (p, as_array(p))
    return _cached[1]  # type: ignore[return-value]


def plant_advance(
    s: Sequence[float],
    w: Rotor4,
    w_cmd: Rotor4,
    t_us: int,
    h_us: int,
    n: int,
    p: Table1,
    r: Rotors,
    d: Disturbance,
) -> tuple[State, Rotor4]:
    """(state, rotor speeds) after n physics steps of h_us [us] from t_us with w_cmd held.

    With tau = 0 the rotors take the clipped command at once and the n steps share one Eq. 2
    evaluation; with a motor lag each step integrates at the rotor speeds of its midpoint (exact
    first-order response; holding them is then an O((h / tau)^2) error) and ends at the exact
    end-of-step speeds.
    """
    h = h_us * 1e-6
    af = AIRFRAMES[r.airframe]
    if r.tau <= 0.0:
        w = clip_rotors(w_cmd, r)
        return State(*_steps(s, w, t_us * 1e-6, h, n, p, d, r.ground, af)), w
    for j in range(n):
        w_mid = rotor_step(w, w_cmd, 0.5 * h, r)
        s = _steps(s, w_mid, (t_us + j * h_us) * 1e-6, h, 1, p, d, r.ground, af)
        w = rotor_step(w, w_cmd, h, r)
    return State(*s), w


def acceleration(
    s: Sequence[float], w: Rotor4, t: float, p: Table1, d: Disturbance, r: Rotors
) -> tuple[float, float, float]:
    """Inertial acceleration (x_ddot, y_ddot, z_ddot) [m/s^2] at s under rotor speeds w: what
    an accelerometer integrates; zero while the vehicle rests on the ground (if there is one)."""
    return acceleration_at(s, w, d(t), p, r.ground, AIRFRAMES[r.airframe])


def acceleration_at(s: Sequence[float], w: Rotor4, dt: Sequence[float], p: Table1, ground: bool,
                    af: Airframe) -> tuple[float, float, float]:  # fmt: skip
    """acceleration with the disturbance dt = d(t) given and a ground plane or none (sitl.truth
    compiles this)."""
    U1, U2, U3, U4 = inputs_from_rotor_speeds(w, p, af)
    if ground and rests(s, U1, dt[2], p):
        return (0.0, 0.0, 0.0)
    a = eq1_rhs(s, U1, U2, U3, U4, w_r_of(w, af), dt, p)
    return (a[6], a[7], a[8])
