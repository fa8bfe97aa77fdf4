"""Follow-me, PX4's AUTO.FOLLOW_TARGET: where the vehicle flies relative to a target that a
ground station reports in FOLLOW_TARGET messages. Pure.

The target: each message gives its position, and its velocity where est_capabilities says so
(MAVSDK reports positions only); otherwise the velocity is the change of position over the
time between messages. FLW_TGT_RS (`follow_responsiveness`) is the share of the old velocity
estimate kept at each message (0: the newest only), PX4's "lower is more responsive"; between
messages the target is extrapolated at that velocity. Its course is the direction it moves in
while faster than MOVING_M_S, else the last one.

The vehicle: FLW_TGT_DST from the target at FLW_TGT_FA clockwise from the target's course (0
in front, 90 to its right, 180 behind), FLW_TGT_HT above home (FLW_TGT_ALT_M 0 or 1: the
ground is flat here) or above the target (2), nose to the target. When the course turns, the
vehicle circles the target to the new angle at no more than FLW_TGT_MAX_VEL along the circle;
before the target has a course it keeps the bearing it had from the target. The setpoint is
shaped before the laws see it as an offboard one is (controller.modes.follow).
Positions in the paper's frame (x east, y north, z up) [m], headings as its psi, times sim [s].
"""

from __future__ import annotations

from collections.abc import Sequence
from math import atan2, cos, hypot, isfinite, radians, sin
from typing import NamedTuple

from quadlink.controller.params import VehicleConfig
from quadlink.controller.shaping import Setpoint

MOVING_M_S = 0.3  # a slower target keeps its last course
LOST_S = 3.0  # no FOLLOW_TARGET for this long (MAVSDK sends one a second): hold there
Vec = tuple[float, float, float]


class Target(NamedTuple):
    """The target as last observed: at sim time t, position p and velocity v, course psi
    (None until it has moved)."""

    t: float
    p: Vec
    v: Vec
    course: float | None = None


def observe(prev: Target | None, t: float, p: Vec, v: Vec | None, responsiveness: float
            ) -> Target:  # fmt: skip
    """The target after a FOLLOW_TARGET at t with position p and, if it reports one, velocity
    v [m/s]."""
    if v is None or not all(isfinite(c) for c in v):
        dt = t - prev.t if prev is not None else 0.0
        v = tuple((p[i] - prev.p[i]) / dt for i in range(3)) if prev and dt > 0.0 else (
            prev.v if prev is not None else (0.0, 0.0, 0.0))  # type: ignore[assignment]  # fmt: skip
    if prev is not None:
        k = responsiveness
        v = tuple(k * prev.v[i] + (1.0 - k) * v[i] for i in range(3))  # type: ignore[assignment]
    assert v is not None
    course = atan2(v[1], v[0]) if hypot(v[0], v[1]) > MOVING_M_S else (
        prev.course if prev is not None else None)  # fmt: skip
    return Target(t, p, v, course)


def predict(tg: Target, t: float) -> Vec:
    """Where the target is at t, extrapolated from its last observation."""
    u = t - tg.t
    return (tg.p[0] + tg.v[0] * u, tg.p[1] + tg.v[1] * u, tg.p[2] + tg.v[2] * u)


def step(tg: Target, bearing: float | None, s: Sequence[float], t: float, dt: float,
         vc: VehicleConfig) -> tuple[float, Setpoint]:  # fmt: skip
    """One control period dt of following: the bearing from the target to the vehicle's place
    (turned towards the one FLW_TGT_FA asks at most FLW_TGT_MAX_VEL / FLW_TGT_DST rad/s) and the
    setpoint there, with the target's velocity as feedforward, facing the target."""
    q = predict(tg, t)
    here = atan2(s[1] - q[1], s[0] - q[0])
    b = here if bearing is None else bearing
    if tg.course is not None:
        goal = tg.course - radians(vc.follow_angle_deg)  # clockwise from the course
        turn = atan2(sin(goal - b), cos(goal - b))
        most = vc.follow_max_vel / vc.follow_distance_m * dt
        b += max(-most, min(most, turn))
    d = vc.follow_distance_m
    z = vc.follow_height_m + (q[2] if vc.follow_altitude == "target" else 0.0)
    p = (q[0] + d * cos(b), q[1] + d * sin(b), z)
    vz = tg.v[2] if vc.follow_altitude == "target" else 0.0
    face = atan2(q[1] - s[1], q[0] - s[0]) if hypot(q[0] - s[0], q[1] - s[1]) > 1.0 else None
    return b, Setpoint(p, (tg.v[0], tg.v[1], vz), None, face, None if face is not None else 0.0)
