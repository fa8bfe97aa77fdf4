"""Reference trajectories r(t) with analytic derivatives. Pure.

Each trajectory returns a `Ref`: for x, y, z the tuple (pos, vel, acc, jerk, snap) in m, m/s,
m/s^2, m/s^3, m/s^4, and for psi (pos, vel, acc) in rad, rad/s, rad/s^2. The hybrid laws use
acc (Theorems 1-3, paper-notes 5 and 6); jerk and snap feed the attitude feedforward
(paper-notes 7). `jumps` lists the times where the reference steps (for the step metrics).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from math import cos, floor, hypot, inf, sin
from typing import NamedTuple

import numpy as np
from numpy.polynomial import polynomial as P

Axis = tuple[float, float, float, float, float]


class Ref(NamedTuple):
    """Desired x, y, z (pos, vel, acc, jerk, snap) and psi (pos, vel, acc) at one instant."""

    x: Axis
    y: Axis
    z: Axis
    psi: tuple[float, float, float]


def hold(value: float) -> Axis:
    """A constant: value with zero derivatives."""
    return (value, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Trajectory:
    """r(t), the times at which r steps, and the time from which r stays constant."""

    name: str
    r: Callable[[float], Ref]
    jumps: tuple[float, ...] = (0.0,)
    end: float = inf


def fixed_point(x: float, y: float, z: float, psi: float) -> Trajectory:
    """Paper, fixed-point flight: (x1d, y1d, z1d, psi1d) held from t = 0."""
    ref = Ref(hold(x), hold(y), hold(z), (psi, 0.0, 0.0))
    return Trajectory("fixed-point", lambda t: ref, end=0.0)


def takeoff(h: float, T: float, steps: int) -> Trajectory:
    """Paper, take-off: z1d = h floor(t / T), x1d = y1d = psi1d = 0, for `steps` steps.

    The paper gives neither h nor T; the defaults (config) are h = 1 m, T = 5 s. The staircase
    has no derivatives between its steps (the laws see pure steps, as the paper's did).
    """
    zero = hold(0.0)

    def r(t: float) -> Ref:
        k = min(max(floor(t / T), 0), steps)
        return Ref(zero, zero, hold(h * k), (0.0, 0.0, 0.0))

    return Trajectory("takeoff", r, tuple(k * T for k in range(steps + 1)), steps * T)


def spiral(a: float, b: float, omega: float, climb: float, psi: float) -> Trajectory:
    """Paper, spiral: x1d = a cos(omega t), y1d = b sin(omega t), z1d = climb t, psi1d = psi.

    The paper's values: a = 5 m, b = 3 m, omega = 2 rad/s, climb = 0.4 m/s, psi = 0.2 rad.
    """
    w, w2, w3, w4 = omega, omega**2, omega**3, omega**4

    def r(t: float) -> Ref:
        c, s = cos(w * t), sin(w * t)
        return Ref(
            (a * c, -a * w * s, -a * w2 * c, a * w3 * s, a * w4 * c),
            (b * s, b * w * c, -b * w2 * s, -b * w3 * c, b * w4 * s),
            (climb * t, climb, 0.0, 0.0, 0.0),
            (psi, 0.0, 0.0),
        )

    return Trajectory("spiral", r)


# Rest-to-rest septic s(u) = 35u^4 - 84u^5 + 70u^6 - 20u^7 on u in [0, 1]: position, velocity,
# acceleration and jerk are continuous at the waypoints (all zero there), snap is bounded.
SEPTIC = (0.0, 0.0, 0.0, 0.0, 35.0, -84.0, 70.0, -20.0)
SEPTIC_PEAK_SPEED = 2.1875  # s'(1/2): the segment's peak speed is 2.1875 D / T


def _poly_derivatives(c: Sequence[float], u: float, n: int) -> list[float]:
    """Values of the polynomial sum c_k u^k and its first n derivatives at u (Horner)."""
    out = []
    coeffs = list(c)
    for _ in range(n + 1):
        v = 0.0
        for ck in reversed(coeffs):
            v = v * u + ck
        out.append(v)
        coeffs = [k * ck for k, ck in enumerate(coeffs)][1:] or [0.0]
    return out


def septic(u: float) -> list[float]:
    """s(u), s', s'', s''', s'''' of the rest-to-rest septic, u clipped to [0, 1]."""
    if u <= 0.0:
        return [0.0, 0.0, 0.0, 0.0, 0.0]
    if u >= 1.0:
        return [1.0, 0.0, 0.0, 0.0, 0.0]
    return _poly_derivatives(SEPTIC, u, 4)


def waypoints(
    points: Sequence[tuple[float, float, float, float]],
    speed: float | Sequence[float],
    hold_s: float = 0.0,
    start: tuple[float, float, float, float] | None = None,
) -> Trajectory:
    """Straight segments between (x, y, z, psi) waypoints, each a rest-to-rest septic whose peak
    speed is `speed` [m/s] (one for all, or one per segment; at least 1 s long), with a hold of
    hold_s [s] at every waypoint.

    psi moves along each segment with the same septic profile; the yaw change is wrapped to
    (-pi, pi] so the vehicle turns the short way.
    """
    from math import atan2

    if not points:
        raise ValueError("waypoints: need at least one point")
    pts = [start, *points] if start else list(points)
    speeds = [speed] * (len(pts) - 1) if isinstance(speed, int | float) else list(speed)
    if len(speeds) != len(pts) - 1 or not all(v > 0.0 for v in speeds):
        raise ValueError(f"waypoint speeds {speeds} m/s: one > 0 per segment")
    segments = []  # (t0, T, p0, delta)
    t0, p0 = 0.0, pts[0]
    for p1, v in zip(pts[1:], speeds, strict=True):
        D = hypot(p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2])
        T = max(1.0, SEPTIC_PEAK_SPEED * D / v)
        dpsi = atan2(sin(p1[3] - p0[3]), cos(p1[3] - p0[3]))
        delta = (p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2], dpsi)
        segments.append((t0, T, p0, delta))
        t0 += T + hold_s
        p0 = (p1[0], p1[1], p1[2], p0[3] + dpsi)
    last = p0

    def r(t: float) -> Ref:
        for t_s, T, p0, delta in segments:
            if t < t_s + T:
                s = septic((t - t_s) / T)
                k = [s[i] / T**i for i in range(5)]
                ax = [tuple(p0[j] * (i == 0) + delta[j] * k[i] for i in range(5)) for j in range(4)]
                return Ref(ax[0], ax[1], ax[2], ax[3][:3])  # type: ignore[arg-type]
            if t < t_s + T + hold_s:
                p = (p0[0] + delta[0], p0[1] + delta[1], p0[2] + delta[2], p0[3] + delta[3])
                return Ref(hold(p[0]), hold(p[1]), hold(p[2]), (p[3], 0.0, 0.0))
        return Ref(hold(last[0]), hold(last[1]), hold(last[2]), (last[3], 0.0, 0.0))

    return Trajectory("waypoints", r, end=max(0.0, t0 - hold_s))


ORBIT_RAMP_S = 3.0  # s: the angular speed ramps up this long (septic), so nothing steps


def orbit(
    centre: tuple[float, float],
    radius: float,
    speed: float,
    z: float,
    theta0: float,
    psi0: float,
    turn_yaw: bool,
) -> Trajectory:
    """A circle of `radius` [m] about `centre` (x, y) at height z [m], entered from rest at the
    angle theta0 [rad]: theta(t) = theta0 + (speed / radius) T S(t / T), with S the integral of
    the rest-to-rest septic over T = ORBIT_RAMP_S (then a constant rate), so position is
    continuous through snap. speed [m/s] > 0 turns counter-clockwise seen from above (the
    paper's frame, z up), < 0 clockwise. The heading starts at psi0 and, with turn_yaw, turns
    with theta (front to the centre or along the circle, as psi0 was chosen), else stays.
    """
    cx, cy = centre
    w = speed / radius  # rad/s, once ramped up
    T = ORBIT_RAMP_S
    # theta(t) on the ramp: w * T * S(u), S the integral of the septic s over [0, u].
    S = [0.0, *[c / (k + 1) for k, c in enumerate(SEPTIC)]]  # integral's coefficients
    S1 = sum(S)  # S(1): the angle the ramp covers, in units of w T

    def angle(t: float) -> tuple[float, float, float, float, float]:
        if t <= 0.0:
            return (theta0, 0.0, 0.0, 0.0, 0.0)
        if t >= T:
            return (theta0 + w * T * S1 + w * (t - T), w, 0.0, 0.0, 0.0)
        d = _poly_derivatives(S, t / T, 4)
        th = tuple(theta0 * (i == 0) + w * T * d[i] / T**i for i in range(5))
        return th  # type: ignore[return-value]

    def r(t: float) -> Ref:
        th, th1, th2, th3, th4 = angle(t)
        c, s = cos(th), sin(th)
        # d^k/dt^k of (cos th, sin th), by the chain rule to the fourth derivative.
        dc = (
            c,
            -s * th1,
            -c * th1**2 - s * th2,
            s * th1**3 - 3 * c * th1 * th2 - s * th3,
            c * th1**4 + 6 * s * th1**2 * th2 - 3 * c * th2**2 - 4 * c * th1 * th3 - s * th4,
        )
        ds = (
            s,
            c * th1,
            -s * th1**2 + c * th2,
            -c * th1**3 - 3 * s * th1 * th2 + c * th3,
            s * th1**4 - 6 * c * th1**2 * th2 - 3 * s * th2**2 - 4 * s * th1 * th3 + c * th4,
        )
        x = tuple(cx * (i == 0) + radius * dc[i] for i in range(5))
        y = tuple(cy * (i == 0) + radius * ds[i] for i in range(5))
        psi = (psi0 + th - theta0, th1, th2) if turn_yaw else (psi0, 0.0, 0.0)
        return Ref(x, y, hold(z), psi)  # type: ignore[arg-type]

    return Trajectory("orbit", r)


BRAKE_ACC = 5.0  # m/s^2: a stop from speed v lasts max(1 s, 1.5 v / BRAKE_ACC)


def _stop_axis(p0: float, v0: float, a0: float, j0: float, T: float) -> list[float]:
    """Coefficients of the septic on u in [0, T] that starts at (p0, v0, a0, j0), is at rest at T
    (velocity, acceleration and jerk zero) and ends where the integral of its snap squared is
    least (the end is linear in the septic's free coefficients, so the best end solves a
    quadratic)."""
    head = np.array([p0, v0, a0 / 2.0, j0 / 6.0])
    end_rows = np.array([[T**4, T**5, T**6, T**7], [4 * T**3, 5 * T**4, 6 * T**5, 7 * T**6],
                         [12 * T**2, 20 * T**3, 30 * T**4, 42 * T**5],
                         [24 * T, 60 * T**2, 120 * T**3, 210 * T**4]])  # fmt: skip
    at_T = _poly_derivatives(head.tolist(), T, 3)

    def coeffs(d: float) -> np.ndarray:
        rhs = np.array([p0 + d - at_T[0], -at_T[1], -at_T[2], -at_T[3]])
        return np.concatenate([head, np.linalg.solve(end_rows, rhs)])

    c0 = coeffs(0.0)
    c1 = coeffs(1.0) - c0  # per metre of end
    s0, s1 = P.polyder(c0, 4), P.polyder(c1, 4)
    d = -P.polyval(T, P.polyint(P.polymul(s0, s1))) / P.polyval(T, P.polyint(P.polymul(s1, s1)))
    return [float(c) for c in coeffs(d)]


def stop(r0: Ref, a_max: float = BRAKE_ACC) -> Trajectory:
    """From r0 to rest, t >= 0: per axis a septic matching r0's position, velocity,
    acceleration and jerk at t = 0 and at rest at T = max(1 s, 1.5 |v0| / a_max) (_stop_axis).
    Jerk continuity keeps the attitude reference's rate continuous (the feedforward uses jerk
    and snap, paper-notes 7): stops continuous only to acceleration could flip the vehicle out
    of the paper's spiral at 64 deg of tilt. psi holds r0's. From the spiral at 10 m/s it stops
    within 15 m in 3 s."""
    speed = hypot(r0.x[1], r0.y[1], r0.z[1])
    T = max(1.0, 1.5 * speed / a_max)
    coeffs = [_stop_axis(a[0], a[1], a[2], a[3], T) for a in (r0.x, r0.y, r0.z)]
    rest = Ref(*(hold(_poly_derivatives(c, T, 0)[0]) for c in coeffs), (r0.psi[0], 0.0, 0.0))
    psi = (r0.psi[0], 0.0, 0.0)

    def r(t: float) -> Ref:
        if t >= T:
            return rest
        return Ref(*(tuple(_poly_derivatives(c, max(t, 0.0), 4)) for c in coeffs), psi)  # type: ignore[arg-type]

    return Trajectory("stop", r, (), T)


def braked(traj: Trajectory, duration: float, a_max: float = BRAKE_ACC) -> Trajectory:
    """`traj` until `duration` [s], then stop(traj's reference at `duration`): a mission that
    flies a paper scenario goes on from rest, not from the scenario's last speed."""
    brake = stop(traj.r(duration), a_max)

    def r(t: float) -> Ref:
        return traj.r(t) if t <= duration else brake.r(t - duration)

    return Trajectory(traj.name, r, traj.jumps, duration + brake.end)
