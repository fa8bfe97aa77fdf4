"""The geofence and the rally points: what the mission protocol's FENCE and RALLY lists carry,
checked as uploaded, and the vehicle's position tested against them. Pure.

A point is inside the fence as PX4 decides it (src/modules/navigator/geofence.cpp,
isInsidePolygonOrCircle): inside at least one inclusion zone when there is any, outside every
exclusion zone; the GF_MAX_HOR_DIST circle around home and the GF_MAX_VER_DIST ceiling above it
apply on top (0 = off). Items, as MISSION_ITEM_INT carries them (x, y degE7):

- NAV_FENCE_POLYGON_VERTEX_INCLUSION (5001) / _EXCLUSION (5002): p1 the polygon's vertex count
  (>= 3, the same on each of its consecutive vertices), x/y a vertex; p2 (an inclusion group)
  is kept, not used: PX4's test above has no groups either.
- NAV_FENCE_CIRCLE_INCLUSION (5003) / _EXCLUSION (5004): p1 radius [m], x/y the centre.
- NAV_FENCE_RETURN_POINT (5000): kept and downloaded as uploaded; a multicopter does not fly it.
- NAV_RALLY_POINT (5100): x/y/z. A return goes to the closest of home and the rally points
  (PX4's RTL_TYPE 0, RTL_TYPE_HOME_OR_RALLY in navigator/rtl.cpp) and lands there; the ground
  is flat, so a rally point's altitude is kept, not flown.

Fence and rally items use the global frames (GLOBAL, GLOBAL_INT, their relative-altitude
forms); zones live in the paper's frame around home (x east, y north) [m].
"""

from __future__ import annotations

from collections.abc import Sequence
from math import hypot, isfinite
from typing import NamedTuple

from quadlink.common import mavlink_enums as mav
from quadlink.common.frames import Home
from quadlink.controller import mission as ms

FENCE_RETURN_POINT = mav.MAV_CMD_NAV_FENCE_RETURN_POINT
POLYGON_INCLUSION = mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
POLYGON_EXCLUSION = mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
CIRCLE_INCLUSION = mav.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
CIRCLE_EXCLUSION = mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
RALLY_POINT = mav.MAV_CMD_NAV_RALLY_POINT
POLYGONS = (POLYGON_INCLUSION, POLYGON_EXCLUSION)
CIRCLES = (CIRCLE_INCLUSION, CIRCLE_EXCLUSION)
FENCE_COMMANDS = (FENCE_RETURN_POINT, *POLYGONS, *CIRCLES)
MAX_RADIUS_M = ms.MAX_RANGE_M
BREACH_MARGIN_M = 0.5  # a breach is this far beyond the fence: the vehicle may graze it


class Zone(NamedTuple):
    """One inclusion or exclusion zone: a polygon's vertices, or a circle's centre and radius
    (vertices empty) [m]."""

    inclusion: bool
    vertices: tuple[tuple[float, float], ...] = ()
    centre: tuple[float, float] = (0.0, 0.0)
    radius: float = 0.0


class Fence(NamedTuple):
    """Every limit on where the vehicle may be: the zones uploaded, and the GF_MAX_* circle and
    ceiling around home (0 = off)."""

    zones: tuple[Zone, ...] = ()
    max_hor_m: float = 0.0
    max_ver_m: float = 0.0


def _global_position(seq: int, it: ms.Item, what: str) -> ms.Refusal | None:
    if it.frame not in ms.GLOBAL_FRAMES:
        return ms.Refusal(ms.UNSUPPORTED_FRAME, f"{what} {seq}: frame {it.frame} not supported")
    if not -90e7 <= it.x <= 90e7 or (it.x == 0 and it.y == 0):
        return ms.Refusal(ms.INVALID_PARAM5_X, f"{what} {seq}: latitude {it.x * 1e-7}")
    if not -180e7 <= it.y <= 180e7:
        return ms.Refusal(ms.INVALID_PARAM6_Y, f"{what} {seq}: longitude {it.y * 1e-7}")
    return None


def check_fence(items: Sequence[ms.Item]) -> ms.Refusal | None:
    """A fence list the vehicle cannot enforce, with the MAV_MISSION_RESULT naming its fault."""
    if len(items) > ms.MAX_ITEMS:
        return ms.Refusal(ms.NO_SPACE, f"fence of {len(items)} items: at most {ms.MAX_ITEMS}")
    seq = 0
    while seq < len(items):
        it = items[seq]
        if it.command not in FENCE_COMMANDS:
            return ms.Refusal(ms.UNSUPPORTED, f"fence item {seq}: command {it.command}")
        why = _global_position(seq, it, "fence item")
        if why is not None:
            return why
        if it.command in CIRCLES and not (isfinite(it.param1) and 0.0 < it.param1 <= MAX_RADIUS_M):
            return ms.Refusal(ms.INVALID_PARAM1, f"fence item {seq}: radius {it.param1} m")
        if it.command not in POLYGONS:
            seq += 1
            continue
        n = it.param1
        if not (isfinite(n) and n == int(n) and n >= 3):
            return ms.Refusal(ms.INVALID_PARAM1, f"fence item {seq}: polygon of {n} vertices")
        for k in range(seq, seq + int(n)):
            if k >= len(items) or items[k].command != it.command or items[k].param1 != n:
                why = f"fence item {k}: the polygon from item {seq} has {n:g} vertices"
                return ms.Refusal(ms.INVALID_PARAM1, why)
            why = _global_position(k, items[k], "fence item")
            if why is not None:
                return why
        seq += int(n)
    return None


def check_rally(items: Sequence[ms.Item]) -> ms.Refusal | None:
    """A rally list the vehicle cannot fly to, with the MAV_MISSION_RESULT naming its fault."""
    if len(items) > ms.MAX_ITEMS:
        return ms.Refusal(ms.NO_SPACE, f"{len(items)} rally points: at most {ms.MAX_ITEMS}")
    for seq, it in enumerate(items):
        if it.command != RALLY_POINT:
            return ms.Refusal(ms.UNSUPPORTED, f"rally item {seq}: command {it.command}")
        why = _global_position(seq, it, "rally point")
        if why is not None:
            return why
        if not isfinite(it.z):
            return ms.Refusal(ms.INVALID_PARAM7, f"rally point {seq}: altitude {it.z}")
    return None


def _xy(it: ms.Item, home: Home) -> tuple[float, float]:
    x, y, _ = ms.global_to_local(it.frame, it.x, it.y, it.z, home)
    return x, y


def zones(items: Sequence[ms.Item], home: Home) -> tuple[Zone, ...]:
    """The zones of a fence list that check_fence accepted."""
    out, seq = [], 0
    while seq < len(items):
        it = items[seq]
        if it.command in CIRCLES:
            out.append(Zone(it.command == CIRCLE_INCLUSION, centre=_xy(it, home),
                            radius=it.param1))  # fmt: skip
        if it.command in POLYGONS:
            n = int(it.param1)
            out.append(Zone(it.command == POLYGON_INCLUSION,
                            tuple(_xy(v, home) for v in items[seq:seq + n])))  # fmt: skip
            seq += n
            continue
        seq += 1
    return tuple(out)


def rally_points(items: Sequence[ms.Item], home: Home) -> tuple[tuple[float, float], ...]:
    """The rally points of a list that check_rally accepted, in the paper's frame [m]."""
    return tuple(_xy(it, home) for it in items)


# ------------------------------------------------------------------ geometry
def _in_polygon(vs: Sequence[tuple[float, float]], x: float, y: float) -> bool:
    """Crossing-number test, as PX4's insidePolygon."""
    inside = False
    for (x1, y1), (x2, y2) in zip(vs, (*vs[1:], vs[0]), strict=True):
        if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
            inside = not inside
    return inside


def _segment_distance(p: tuple[float, float], a: tuple[float, float], b: tuple[float, float]
                      ) -> float:  # fmt: skip
    ax, ay = b[0] - a[0], b[1] - a[1]
    L2 = ax * ax + ay * ay
    u = 0.0 if L2 == 0.0 else max(0.0, min(1.0, ((p[0] - a[0]) * ax + (p[1] - a[1]) * ay) / L2))
    return hypot(p[0] - a[0] - u * ax, p[1] - a[1] - u * ay)


def _inside(z: Zone, x: float, y: float) -> bool:
    if z.vertices:
        return _in_polygon(z.vertices, x, y)
    return hypot(x - z.centre[0], y - z.centre[1]) <= z.radius


def _edge_distance(z: Zone, x: float, y: float) -> float:
    """How far (x, y) is from the zone's boundary [m]."""
    if z.vertices:
        vs = z.vertices
        return min(_segment_distance((x, y), a, b) for a, b in zip(vs, (*vs[1:], vs[0]),
                                                                      strict=True))  # fmt: skip
    return abs(hypot(x - z.centre[0], y - z.centre[1]) - z.radius)


def zones_allow(zs: Sequence[Zone], x: float, y: float) -> bool:
    """PX4's horizontal rule: inside an inclusion zone (if any), outside every exclusion zone."""
    inclusions = [z for z in zs if z.inclusion]
    if inclusions and not any(_inside(z, x, y) for z in inclusions):
        return False
    return not any(_inside(z, x, y) for z in zs if not z.inclusion)


def allows(f: Fence, p: Sequence[float]) -> bool:
    """The point p = (x, y, z, ...) [m] is inside the fence."""
    x, y, z = p[0], p[1], p[2]
    if f.max_hor_m > 0.0 and hypot(x, y) > f.max_hor_m:
        return False
    if f.max_ver_m > 0.0 and z > f.max_ver_m:
        return False
    return zones_allow(f.zones, x, y)


def breached(f: Fence, p: Sequence[float], margin: float = BREACH_MARGIN_M) -> bool:
    """p is outside the fence, and more than margin [m] from the boundary it crossed (a
    setpoint clamped to the GF_MAX_* limits may be overshot by a little)."""
    x, y, z = p[0], p[1], p[2]
    if f.max_hor_m > 0.0 and hypot(x, y) > f.max_hor_m + margin:
        return True
    if f.max_ver_m > 0.0 and z > f.max_ver_m + margin:
        return True
    if zones_allow(f.zones, x, y):
        return False
    return all(_edge_distance(zn, x, y) > margin for zn in f.zones)


def clamp(f: Fence, p: tuple[float, float, float]) -> tuple[float, float, float]:
    """p moved inside the GF_MAX_* circle (along the direction from home) and under the
    ceiling; the zones move nothing (a point outside them is refused or breaches)."""
    x, y, z = p
    r = hypot(x, y)
    if f.max_hor_m > 0.0 and r > f.max_hor_m:
        x, y = x * f.max_hor_m / r, y * f.max_hor_m / r
    if f.max_ver_m > 0.0:
        z = min(z, f.max_ver_m)
    return (x, y, z)


def nearest_safe_point(p: Sequence[float], rally: Sequence[tuple[float, float]]
                       ) -> tuple[float, float]:  # fmt: skip
    """Where a return from p goes: the closest of home (the origin) and the rally points."""
    return min(((0.0, 0.0), *rally), key=lambda q: hypot(p[0] - q[0], p[1] - q[1]))
