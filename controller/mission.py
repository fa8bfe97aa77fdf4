"""Missions: the items a ground station uploads, checked, and flown as smooth references. Pure.

Items are MISSION_ITEM_INT's fields, kept as uploaded so a download returns them unchanged.
Supported (anything else is refused at upload with MAV_MISSION_UNSUPPORTED):

- NAV_TAKEOFF (22): p4 yaw [deg], z altitude; straight up where the vehicle is (lat/lon ignored).
- NAV_WAYPOINT (16): p1 hold [s], p2 acceptance radius [m] (0: NAV_ACC_RAD), p4 yaw [deg],
  x/y/z; a leg there, then the hold.
- NAV_LOITER_TIME (19): p1 time [s], x/y/z (lat = lon = 0: here); a leg there, then hovering.
- NAV_DELAY (93): p1 delay [s] (not the time of day); hovering where the previous item ended
  (MAVSDK's loiter_time_s).
- NAV_LAND (21): p4 yaw, x/y (0: here); across at altitude, then straight down; disarms.
- NAV_RETURN_TO_LAUNCH (20): the vehicle's return (the `rtl` path the vehicle gives: PX4's
  RTL_RETURN_ALT climb, to the closest of home and the rally points, RTL_DESCEND_ALT, land), as
  PX4 switches to its RTL there; without one, home at altitude, then straight down; disarms.
- DO_CHANGE_SPEED (178): p1 type (0/1 ground, 2 climb, 3 descent), p2 speed [m/s] (-1: no
  change); the legs after it.
- QL_SCENARIO = MAV_CMD_USER_1 (31010): p1 scenario (0 fixed point, 1 take-off, 2 spiral); the
  paper's scenario as configured, in the frame of home, for its configured duration, then a
  smooth stop (controller.references.braked) so the next item starts from rest.

Frames: GLOBAL (0) and GLOBAL_INT (5) AMSL, GLOBAL_RELATIVE_ALT (3) and _INT (6) relative to home;
MISSION (2) for items without a position. Yaw is PX4's heading (0 north, clockwise); NaN keeps the
current one. Every leg is a rest-to-rest septic (controller.references.waypoints) from where the
previous one ended, so the reference and its derivatives up to jerk are continuous and the laws'
feedforward sees no step. A position item is reached when its leg has arrived and the vehicle is
within the acceptance radius; a landing when the reference is at the ground and the vehicle rests
on it. Positions are in the paper's frame (x east, y north, z up) [m], times sim time [s].
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from math import atan2, cos, hypot, isfinite, pi, radians, sin
from typing import NamedTuple

from quadlink.common import mavlink_enums as mav
from quadlink.common.frames import Home, geodetic_to_ned, ned_to_enu
from quadlink.controller.references import Ref, Trajectory, braked, fixed_point, waypoints

NAV_WAYPOINT, NAV_LOITER_TIME = mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_LOITER_TIME
NAV_RETURN_TO_LAUNCH, NAV_LAND = mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, mav.MAV_CMD_NAV_LAND
NAV_TAKEOFF, NAV_DELAY, DO_CHANGE_SPEED = (mav.MAV_CMD_NAV_TAKEOFF, mav.MAV_CMD_NAV_DELAY,
                                           mav.MAV_CMD_DO_CHANGE_SPEED)  # fmt: skip
QL_SCENARIO = mav.MAV_CMD_USER_1  # a paper scenario as one item: param1 its SCENARIOS index
FRAME_GLOBAL, FRAME_MISSION = mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_MISSION
FRAME_GLOBAL_RELATIVE_ALT = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT
FRAME_GLOBAL_INT = mav.MAV_FRAME_GLOBAL_INT
FRAME_GLOBAL_RELATIVE_ALT_INT = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
GLOBAL_FRAMES = (FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_INT,
                 FRAME_GLOBAL_RELATIVE_ALT_INT)  # fmt: skip
RELATIVE_FRAMES = (FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT)
POSITION_COMMANDS = (NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LAND, NAV_TAKEOFF)
COMMANDS = (*POSITION_COMMANDS, NAV_RETURN_TO_LAUNCH, NAV_DELAY, DO_CHANGE_SPEED, QL_SCENARIO)
HOLDS = (NAV_WAYPOINT, NAV_LOITER_TIME, NAV_DELAY)  # param1 is a time to hover [s]
SCENARIOS = ("fixed-point", "takeoff", "spiral")  # QL_SCENARIO's param1, as QL_SCENARIO's codes

# MAV_MISSION_RESULT
ACCEPTED, ERROR = mav.MAV_MISSION_ACCEPTED, mav.MAV_MISSION_ERROR
UNSUPPORTED_FRAME, UNSUPPORTED = mav.MAV_MISSION_UNSUPPORTED_FRAME, mav.MAV_MISSION_UNSUPPORTED
NO_SPACE, INVALID = mav.MAV_MISSION_NO_SPACE, mav.MAV_MISSION_INVALID
DENIED = mav.MAV_MISSION_DENIED
INVALID_PARAM1, INVALID_PARAM2 = mav.MAV_MISSION_INVALID_PARAM1, mav.MAV_MISSION_INVALID_PARAM2
INVALID_PARAM4, INVALID_PARAM7 = mav.MAV_MISSION_INVALID_PARAM4, mav.MAV_MISSION_INVALID_PARAM7
INVALID_PARAM5_X, INVALID_PARAM6_Y = (mav.MAV_MISSION_INVALID_PARAM5_X,
                                      mav.MAV_MISSION_INVALID_PARAM6_Y)  # fmt: skip
INVALID_SEQUENCE = mav.MAV_MISSION_INVALID_SEQUENCE
OPERATION_CANCELLED = mav.MAV_MISSION_OPERATION_CANCELLED
MAX_ITEMS = 500  # the upload a vehicle accepts: more is MAV_MISSION_NO_SPACE
MAX_RANGE_M = 10_000.0  # the flat-earth local frame's honest reach around home

# The legs' peak speeds and the acceptance radius of an item without one: the vehicle's
# MPC_XY_CRUISE, MPC_TKO_SPEED, MPC_LAND_SPEED and NAV_ACC_RAD ([vehicle]) give them; these are
# their defaults.
CRUISE_SPEED, CLIMB_SPEED, DESCENT_SPEED = 2.0, 1.0, 0.7  # m/s
ACCEPTANCE_M = 0.5
TAKEOFF_ACCEPTANCE_M = 0.3
LANDED_Z = 0.05  # m: on the ground
GROUND_AIM_Z = -0.5  # a landing aims below the ground so touchdown is firm

Point = tuple[float, float, float, float]  # x, y, z, psi


class Item(NamedTuple):
    """One mission item as MISSION_ITEM_INT carries it (x, y in degE7 in global frames)."""

    frame: int
    command: int
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0


class Refusal(NamedTuple):
    """Why an upload is refused: a MAV_MISSION_RESULT and the reason for the pilot."""

    result: int
    reason: str


def on_ground(s: Sequence[float]) -> bool:
    """The vehicle rests on the ground (low and not moving vertically)."""
    return s[2] <= LANDED_Z and abs(s[8]) < 0.1


def check_item(seq: int, it: Item) -> Refusal | None:
    """An item the vehicle cannot fly, with the MAV_MISSION_RESULT that names its fault."""
    if it.command not in COMMANDS:
        return Refusal(UNSUPPORTED, f"item {seq}: command {it.command} not supported")
    needs_position = it.command in POSITION_COMMANDS
    if it.frame not in (*GLOBAL_FRAMES, FRAME_MISSION) or (
        needs_position and it.frame == FRAME_MISSION
    ):
        return Refusal(UNSUPPORTED_FRAME, f"item {seq}: frame {it.frame} not supported")
    p1, p2 = it.param1, it.param2
    if it.command in HOLDS and not (isfinite(p1) and p1 >= 0.0):
        return Refusal(INVALID_PARAM1, f"item {seq}: hold time {p1} s")
    if it.command == NAV_WAYPOINT and isfinite(p2) and p2 < 0.0:
        return Refusal(INVALID_PARAM2, f"item {seq}: acceptance radius {p2} m")
    if it.command == DO_CHANGE_SPEED:
        if not (isfinite(p1) and int(p1) == p1 and 0 <= p1 <= 3):
            return Refusal(INVALID_PARAM1, f"item {seq}: speed type {p1}")
        if not (isfinite(p2) and (p2 == -1.0 or 0.1 <= p2 <= 20.0)):
            return Refusal(INVALID_PARAM2, f"item {seq}: speed {p2} m/s (0.1-20, or -1)")
    if it.command == QL_SCENARIO and not (isfinite(p1) and p1 in range(len(SCENARIOS))):
        return Refusal(INVALID_PARAM1, f"item {seq}: scenario {p1} (0, 1 or 2)")
    if it.command in (NAV_WAYPOINT, NAV_LAND, NAV_TAKEOFF) and isfinite(it.param4) and not (
            -360.0 <= it.param4 <= 360.0):  # fmt: skip
        return Refusal(INVALID_PARAM4, f"item {seq}: yaw {it.param4} deg")
    if needs_position:
        if not -90e7 <= it.x <= 90e7:
            return Refusal(INVALID_PARAM5_X, f"item {seq}: latitude {it.x * 1e-7}")
        if not -180e7 <= it.y <= 180e7:
            return Refusal(INVALID_PARAM6_Y, f"item {seq}: longitude {it.y * 1e-7}")
        if not isfinite(it.z):
            return Refusal(INVALID_PARAM7, f"item {seq}: altitude {it.z}")
        if it.command == NAV_TAKEOFF and it.frame in RELATIVE_FRAMES and it.z <= 0.0:
            return Refusal(INVALID_PARAM7, f"item {seq}: take-off altitude {it.z} m")
    return None


def global_to_local(frame: int, lat_e7: int, lon_e7: int, z: float, home: Home
                    ) -> tuple[float, float, float]:  # fmt: skip
    """A global position (degE7, altitude AMSL or relative to home by `frame`) in the paper's
    frame [m]."""
    alt = z + home.alt_m if frame in RELATIVE_FRAMES else z
    return ned_to_enu(geodetic_to_ned(lat_e7 * 1e-7, lon_e7 * 1e-7, alt, home))


def position(it: Item, home: Home) -> tuple[float, float, float] | None:
    """An item's position in the paper's frame; None where it means 'here' (lat = lon = 0)."""
    if it.command not in POSITION_COMMANDS or (it.x == 0 and it.y == 0):
        return None
    return global_to_local(it.frame, it.x, it.y, it.z, home)


def altitude(it: Item, home: Home) -> float:
    """An item's altitude above home [m]."""
    return it.z if it.frame in RELATIVE_FRAMES else it.z - home.alt_m


def check_mission(
    items: Sequence[Item], home: Home,
    inside_fence: Callable[[tuple[float, float, float]], bool] | None,
    scenario: Callable[[int], tuple[Trajectory, float]],
) -> Refusal | None:  # fmt: skip
    """A whole mission the vehicle will not fly: an item it cannot, a point beyond MAX_RANGE_M,
    or a point the geofence test `inside_fence` (None: no fence) refuses, as PX4 refuses a
    mission with a waypoint outside its geofence (navigator's MissionFeasibilityChecker)."""
    if len(items) > MAX_ITEMS:
        return Refusal(NO_SPACE, f"mission of {len(items)} items: at most {MAX_ITEMS}")
    for seq, it in enumerate(items):
        why = check_item(seq, it)
        if why is not None:
            return why
        if it.command == QL_SCENARIO:
            traj, duration = scenario(int(it.param1))
            n = max(1, int(duration / 0.1))
            pts = [(r.x[0], r.y[0], r.z[0]) for r in (traj.r(duration * k / n)
                                                      for k in range(n + 1))]  # fmt: skip
        else:
            p = position(it, home)
            if it.command == NAV_TAKEOFF:
                p = (0.0, 0.0, altitude(it, home))
            pts = [] if p is None else [p]
        for x, y, z in pts:
            if hypot(x, y) > MAX_RANGE_M:
                return Refusal(DENIED, f"item {seq}: {hypot(x, y):.0f} m from home")
            if it.command != NAV_LAND and z < -0.01:
                return Refusal(INVALID_PARAM7, f"item {seq}: {z:.1f} m below home")
            if inside_fence is not None and not inside_fence((x, y, max(z, 0.0))):
                return Refusal(DENIED, f"item {seq} outside the geofence")
    return None


# ------------------------------------------------------------------ flying a mission
class Run(NamedTuple):
    """Progress through a mission: the item being flown, its leg, what comes after it."""

    items: tuple[Item, ...]
    home: Home
    current: int = 0  # seq of the item being flown
    leg: Trajectory | None = None  # the current item's reference, from leg_t0
    leg_t0: float = 0.0
    target: Point | None = None  # where the current item ends
    phase: str = "fly"  # fly, hold (after arriving), done
    hold_until: float = 0.0
    end: Point = (0.0, 0.0, 0.0, 0.0)  # where the reference ends so far: the next leg starts here
    speeds: tuple[float, float, float] = (CRUISE_SPEED, CLIMB_SPEED, DESCENT_SPEED)
    acceptance_m: float = ACCEPTANCE_M  # a waypoint without its own radius is reached this close
    scenario: Callable[[int], tuple[Trajectory, float]] | None = None
    reports: bool = True  # False: a paper scenario flown without an uploaded mission
    rtl: Callable[[Point], Trajectory] | None = None  # the return from a point, to the ground


class Event(NamedTuple):
    """What the vehicle tells ground stations: 'current' (seq), 'reached' (seq, and for a
    position item how far the vehicle was from it [m]), 'done', 'landed' (the mission ended on
    the ground: disarm)."""

    kind: str
    seq: int = -1
    error_m: float = float("nan")


def _yaw(it: Item, psi: float) -> float:
    """The item's yaw as the paper's psi (ENU, from east, counter-clockwise); NaN keeps psi."""
    if it.command not in (NAV_WAYPOINT, NAV_LAND, NAV_TAKEOFF) or not isfinite(it.param4):
        return psi
    a = pi / 2 - radians(it.param4)
    return psi + atan2(sin(a - psi), cos(a - psi))  # the short way round from psi


def start(items: Sequence[Item], home: Home, here: Point, t: float, seq: int = 0,
          scenario: Callable[[int], tuple[Trajectory, float]] | None = None,
          reports: bool = True,
          speeds: tuple[float, float, float] = (CRUISE_SPEED, CLIMB_SPEED, DESCENT_SPEED),
          acceptance_m: float = ACCEPTANCE_M,
          rtl: Callable[[Point], Trajectory] | None = None) -> tuple[Run, list[Event]]:  # fmt: skip
    """Begin a mission at item `seq` from the point `here` (where the vehicle holds); speeds
    (cruise, climb, descent) [m/s] until a DO_CHANGE_SPEED item; `rtl` flies its returns."""
    run = Run(
        tuple(items),
        home,
        end=here,
        speeds=speeds,
        acceptance_m=acceptance_m,
        scenario=scenario,
        reports=reports,
        rtl=rtl,
    )
    return _begin(run, seq, t)


def resume(run: Run, here: Point, t: float) -> tuple[Run, list[Event]]:
    """Go on with the current item from `here` (after a pause); a finished mission restarts."""
    seq = 0 if run.phase == "done" else run.current
    return _begin(run._replace(end=here, phase="fly"), seq, t)


def _begin(run: Run, seq: int, t: float) -> tuple[Run, list[Event]]:
    """Start item `seq`: DO items take effect at once and count as reached."""
    events: list[Event] = []
    while seq < len(run.items) and run.items[seq].command == DO_CHANGE_SPEED:
        it = run.items[seq]
        events += [Event("current", seq), Event("reached", seq)]
        if it.param2 > 0.0:
            i = {0: 0, 1: 0, 2: 1, 3: 2}[int(it.param1)]
            speeds = list(run.speeds)
            speeds[i] = it.param2
            run = run._replace(speeds=tuple(speeds))  # type: ignore[arg-type]
        seq += 1
    if seq >= len(run.items):
        return run._replace(current=max(0, len(run.items) - 1), phase="done",
                            leg=None), [*events, Event("done")]  # fmt: skip
    it = run.items[seq]
    cruise, climb, descent = run.speeds
    x0, y0, z0, psi0 = run.end
    psi = _yaw(it, psi0)
    if it.command == QL_SCENARIO:
        assert run.scenario is not None, "a scenario item needs the configured scenarios"
        traj, duration = run.scenario(int(it.param1))
        traj = braked(traj, duration)  # then the mission goes on from rest
        r = traj.r(traj.end)
        target = (r.x[0], r.y[0], r.z[0], r.psi[0])
    elif it.command == NAV_TAKEOFF:
        target = (x0, y0, altitude(it, run.home), psi)
        traj = waypoints([run.end, target], climb if target[2] >= z0 else descent)
    elif it.command == NAV_RETURN_TO_LAUNCH and run.rtl is not None:
        traj = run.rtl(run.end)
        r = traj.r(traj.end)
        target = (r.x[0], r.y[0], GROUND_AIM_Z, r.psi[0])
    elif it.command in (NAV_LAND, NAV_RETURN_TO_LAUNCH):
        p = (0.0, 0.0, 0.0) if it.command == NAV_RETURN_TO_LAUNCH else position(it, run.home)
        x, y = (x0, y0) if p is None else p[:2]
        target = (x, y, GROUND_AIM_Z, psi)
        traj = waypoints([run.end, (x, y, z0, psi), target], (cruise, descent))
    elif it.command == NAV_DELAY:
        target, traj = run.end, waypoints([run.end], cruise)
    else:
        p = position(it, run.home) or (x0, y0, z0)
        target = (*p, psi)
        traj = waypoints([run.end, target], cruise)
    run = run._replace(current=seq, leg=traj, leg_t0=t, target=target, phase="fly")
    return run, [*events, Event("current", seq)]


def reference(run: Run, t: float) -> Ref:
    """What the laws track: the current leg, or holding where the mission's reference ended."""
    if run.phase == "fly" and run.leg is not None:
        return run.leg.r(t - run.leg_t0)
    x, y, z, psi = run.target if run.target is not None else run.end
    return fixed_point(x, y, max(z, GROUND_AIM_Z), psi).r(0.0)


def landing(run: Run) -> bool:
    """The current item ends on the ground."""
    return run.phase != "done" and bool(run.items) and run.items[run.current].command in (
        NAV_LAND, NAV_RETURN_TO_LAUNCH)  # fmt: skip


def _arrived(run: Run, s: Sequence[float], t: float) -> bool:
    it, target, leg = run.items[run.current], run.target, run.leg
    assert target is not None and leg is not None
    if t - run.leg_t0 < leg.end:
        return False
    if it.command in (QL_SCENARIO, NAV_DELAY):
        return True
    if it.command in (NAV_LAND, NAV_RETURN_TO_LAUNCH):
        return on_ground(s)
    radius = TAKEOFF_ACCEPTANCE_M if it.command == NAV_TAKEOFF else run.acceptance_m
    if it.command == NAV_WAYPOINT and isfinite(it.param2) and it.param2 > 0.0:
        radius = it.param2
    return hypot(s[0] - target[0], s[1] - target[1], s[2] - target[2]) < radius


def step(run: Run, s: Sequence[float], t: float) -> tuple[Run, list[Event]]:
    """One control period of a mission: arrive, hold, go on to the next item."""
    events: list[Event] = []
    if run.phase == "fly" and _arrived(run, s, t):
        it = run.items[run.current]
        end = run.target
        assert end is not None
        miss = hypot(s[0] - end[0], s[1] - end[1], s[2] - end[2])
        if it.command in (NAV_LAND, NAV_RETURN_TO_LAUNCH):
            miss = hypot(s[0] - end[0], s[1] - end[1])  # on the ground: the horizontal miss
        events.append(
            Event("reached", run.current, miss if it.command in POSITION_COMMANDS else float("nan"))
        )
        if it.command in (NAV_LAND, NAV_RETURN_TO_LAUNCH):
            run = run._replace(phase="done", end=(s[0], s[1], 0.0, end[3]), target=None)
            return run, [*events, Event("done"), Event("landed")]
        hold_s = it.param1 if it.command in HOLDS else 0.0
        run = run._replace(phase="hold", hold_until=t + hold_s, end=end, target=end)
    if run.phase == "hold" and t >= run.hold_until:
        run, more = _begin(run._replace(target=None), run.current + 1, t)
        events += more
    return run, events
