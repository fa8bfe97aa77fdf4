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


def braked(traj: Trajectory, duration: float, a_max: float = 2.0) -> Trajectory:
    """`traj` until `duration` [s], then a stop: a quintic per axis from traj's position,
    velocity and acceleration at `duration` to rest, over T = max(1 s, 1.5 |v| / a_max), ending
    v T / 2 further on. Position, velocity and acceleration stay continuous (a mission that
    flies a paper scenario goes on from rest, not from the scenario's last speed)."""
    r0 = traj.r(duration)
    axes0 = (r0.x, r0.y, r0.z)
    speed = hypot(*(a[1] for a in axes0))
    T = max(1.0, 1.5 * speed / a_max)
    coeffs = []
    for p0, v0, a0, _, _ in axes0:
        d = v0 * T / 2.0  # p1 - p0
        coeffs.append((p0, v0, a0 / 2.0, (20.0 * d - 12.0 * v0 * T - 3.0 * a0 * T**2) / (2 * T**3),
                       (-30.0 * d + 16.0 * v0 * T + 3.0 * a0 * T**2) / (2 * T**4),
                       (12.0 * d - 6.0 * v0 * T - a0 * T**2) / (2 * T**5)))  # fmt: skip
    psi = (r0.psi[0], 0.0, 0.0)

    def r(t: float) -> Ref:
        if t <= duration:
            return traj.r(t)
        u = min(t - duration, T)
        ax = [tuple(_poly_derivatives(c, u, 4)) if t - duration < T else
              (_poly_derivatives(c, T, 0)[0], 0.0, 0.0, 0.0, 0.0) for c in coeffs]  # fmt: skip
        return Ref(ax[0], ax[1], ax[2], psi)  # type: ignore[arg-type]

    return Trajectory(traj.name, r, traj.jumps, duration + T)
