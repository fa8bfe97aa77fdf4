"""Commands as one value, and what the guided ones ask for. Pure.

COMMAND_LONG and COMMAND_INT become one Command at the boundary, as PX4's mavlink_receiver
fills `vehicle_command` from either. The guided commands (take-off, reposition, orbit, region of
interest, change of speed) are read into targets in the paper's frame (x east, y north, z up
[m], psi [rad]) by the functions below, as PX4 reads their parameters; a refusal is the text
that says why. Unused parameters arrive as NaN and are never converted without a finiteness
check.
"""

from __future__ import annotations

from math import isfinite, pi
from typing import Any, NamedTuple

from quadlink.common import mavlink_enums as mav
from quadlink.common.frames import Home
from quadlink.controller import geofence
from quadlink.controller import mission as ms
from quadlink.controller.params import VehicleConfig

INT32_MAX = 2**31 - 1  # COMMAND_INT's x, y, SET_POSITION_TARGET_GLOBAL_INT's lat, lon: unset
ORBIT_RADIUS_M = 5.0  # DO_ORBIT with a NaN radius
ORBIT_SPEED = 1.0  # m/s, DO_ORBIT with a NaN speed
PAUSE = "pause"  # DO_REPOSITION with nothing set: QGroundControl's Pause


class Command(NamedTuple):
    """One command, whichever message carried it."""

    command: int  # MAV_CMD
    params: tuple[float, float, float, float, float, float, float]  # COMMAND_INT's x, y, z last
    frame: int  # COMMAND_INT's; COMMAND_LONG's positions are MAV_FRAME_GLOBAL (degrees, AMSL)
    is_int: bool  # COMMAND_INT: x, y are degE7 integers
    source: tuple[int, int]  # the sender's (system, component): the ACK goes there


def command_of(m: Any) -> Command:
    """The Command of a decoded COMMAND_LONG or COMMAND_INT."""
    is_int = m.get_type() == "COMMAND_INT"
    last = (float(m.x), float(m.y), float(m.z)) if is_int else (m.param5, m.param6, m.param7)
    return Command(m.command, (m.param1, m.param2, m.param3, m.param4, *last),
                   m.frame if is_int else mav.MAV_FRAME_GLOBAL, is_int,
                   (m.get_srcSystem(), m.get_srcComponent()))  # fmt: skip


def finite(*vals: float) -> bool:
    return all(isfinite(v) for v in vals)


def position(c: Command) -> tuple[int, tuple[int, int] | None, float]:
    """The command's position as (frame, (lat, lon) degE7 or None where unset, z): COMMAND_INT's
    x, y (0 or INT32_MAX: unset); COMMAND_LONG's param5, param6 in degrees (NaN or both 0:
    unset) and param7 AMSL, as PX4 reads them."""
    x, y, z = c.params[4:]
    if c.is_int:
        latlon = None if {x, y} <= {0.0, float(INT32_MAX)} else (int(x), int(y))
        return c.frame, latlon, z
    ok = finite(x, y) and (x, y) != (0.0, 0.0)
    return c.frame, (round(x * 1e7), round(y * 1e7)) if ok else None, z


def takeoff_target(c: Command | None, s: tuple[float, ...], home: Home, vc: VehicleConfig,
                   px4: bool, fence_alt_m: float) -> float:  # fmt: skip
    """NAV_TAKEOFF's altitude [m above home]: param7 AMSL (COMMAND_INT in a relative frame:
    above home); NaN, or no command (the TAKEOFF mode): MIS_TAKEOFF_ALT above the vehicle. A
    PX4 vehicle never takes off downwards; the geofence's altitude caps it."""
    z = c.params[6] if c is not None else float("nan")
    if not isfinite(z):
        alt = s[2] + vc.takeoff_alt_m
    else:
        relative = c is not None and c.is_int and c.frame in ms.RELATIVE_FRAMES
        alt = z if relative else z - home.alt_m
        alt = max(alt, s[2]) if px4 else alt
    return min(alt, fence_alt_m) if fence_alt_m > 0.0 else alt


class Reposition(NamedTuple):
    point: tuple[float, float, float, float]  # x, y, z [m], psi [rad]
    speed: float  # m/s


def reposition_target(c: Command, s: tuple[float, ...], home: Home, vc: VehicleConfig,
                      fence: geofence.Fence) -> Reposition | str:  # fmt: skip
    """DO_REPOSITION as PX4 reads it: to latitude/longitude/altitude (unset latitude and
    longitude: over here; NaN altitude: this one) at param1 m/s (else MPC_XY_CRUISE; at most
    MPC_XY_VEL_MAX), heading param4 [rad, NED] (NaN: this one), clamped into the geofence.
    With all three unset it is a pause (PAUSE)."""
    p1, _, _, p4 = c.params[:4]
    speed = min(p1 if finite(p1) and p1 > 0.0 else vc.cruise_speed, vc.vel_max_xy)
    frame, latlon, z = position(c)
    if frame not in ms.GLOBAL_FRAMES:
        return f"reposition frame {frame} refused"
    if latlon is None and not isfinite(z):
        return PAUSE
    home_e7 = (round(home.lat_deg * 1e7), round(home.lon_deg * 1e7))
    x, y, alt = ms.global_to_local(frame, *(latlon or home_e7), z if isfinite(z) else 0.0, home)
    if latlon is None:
        x, y = s[0], s[1]
    if not isfinite(z):
        alt = s[2]
    p = geofence.clamp(fence, (x, y, alt))
    if not geofence.allows(fence, p):  # PX4: "Reposition is outside geofence"
        return "reposition refused: outside the geofence"
    return Reposition((*p, s[5] if not isfinite(p4) else pi / 2 - p4), speed)


class Orbit(NamedTuple):
    centre: tuple[float, float]  # x, y [m]
    radius: float  # m
    rate: float  # tangential speed about the paper's z (up) [m/s]: > 0 counter-clockwise
    alt: float  # m above home
    yaw: str  # "centre", "tangent" or "hold"


def orbit_target(c: Command, s: tuple[float, ...], home: Home, fence_alt_m: float) -> Orbit:
    """DO_ORBIT as PX4 reads it: param1 radius [m] (> 0 clockwise seen from above, < 0
    counter-clockwise; NaN: ORBIT_RADIUS_M), param2 tangential speed [m/s] (NaN: ORBIT_SPEED),
    param3 ORBIT_YAW_BEHAVIOUR (0 or NaN front to the centre, 3 along the circle, else keep
    the heading), the centre's latitude and longitude (unset: where the vehicle is) and
    altitude AMSL whatever the frame (PX4 reads it so, and QGroundControl and MAVSDK send it
    so; NaN: the current altitude), capped by the geofence's altitude."""
    p1, p2, p3 = c.params[:3]
    radius = p1 if finite(p1) and p1 != 0.0 else ORBIT_RADIUS_M
    speed = abs(p2) if finite(p2) and p2 != 0.0 else ORBIT_SPEED
    yaw = {0: "centre", 3: "tangent"}.get(int(p3), "hold") if finite(p3) else "centre"
    _, latlon, z = position(c)
    cx, cy = s[0], s[1]
    if latlon is not None:
        cx, cy, _ = ms.global_to_local(ms.FRAME_GLOBAL, *latlon, home.alt_m, home)
    alt = z - home.alt_m if isfinite(z) else s[2]
    if fence_alt_m > 0.0:
        alt = min(alt, fence_alt_m)
    rate_sign = -1.0 if radius > 0 else 1.0  # clockwise from above: negative about z up
    return Orbit((cx, cy), abs(radius), rate_sign * speed, alt, yaw)


def roi_target(c: Command, home: Home) -> tuple[float, float] | str | None:
    """DO_SET_ROI_LOCATION (QGroundControl's: COMMAND_INT, altitude AMSL) and the deprecated
    DO_SET_ROI with param1 MAV_ROI_LOCATION (3): the point (x, y) the nose faces;
    DO_SET_ROI_NONE, and DO_SET_ROI with MAV_ROI_NONE (0): None, cleared."""
    legacy = c.command == mav.MAV_CMD_DO_SET_ROI
    if c.command == mav.MAV_CMD_DO_SET_ROI_NONE or (legacy and c.params[0] == 0.0):
        return None
    if legacy and c.params[0] != mav.MAV_ROI_LOCATION:
        return f"ROI mode {c.params[0]} not supported"
    frame, latlon, _ = position(c)
    if latlon is None or frame not in ms.GLOBAL_FRAMES:
        return "ROI refused: no latitude and longitude"
    x, y, _ = ms.global_to_local(ms.FRAME_GLOBAL, *latlon, home.alt_m, home)
    return (x, y)


SPEED_FIELDS = ("cruise_speed", "cruise_speed", "takeoff_speed", "land_speed")


def speed_target(kind: float, speed: float, vel_max_xy: float) -> tuple[str, float] | str | None:
    """DO_CHANGE_SPEED (MAVSDK's set_current_speed): param1 the speed type (0 air, 1 ground:
    the cruise speed; 2 climb, 3 descent), param2 the speed [m/s] (-1: no change, None), at most
    MPC_XY_VEL_MAX: the [vehicle] field it replaces and its value."""
    if not (finite(kind) and int(kind) == kind and 0 <= kind <= 3 and finite(speed)):
        return f"change speed refused: type {kind}, speed {speed}"
    if speed == -1.0:
        return None
    if not 0.1 <= speed <= vel_max_xy:
        return f"change speed refused: {speed:g} m/s (0.1 to {vel_max_xy:g})"
    return SPEED_FIELDS[int(kind)], speed


def calibration_kind(c: Command) -> str | None:
    """MAV_CMD_PREFLIGHT_CALIBRATION as PX4 reads it: param1 1 gyro, param2 1 mag, param5 1
    accel or 2 level (board level); every parameter 0 (NaN counts as 0: MAVSDK leaves 6 and 7
    so) cancels the one under way ("cancel"); anything else None, not supported."""
    p = [x if isfinite(x) else 0.0 for x in c.params]
    if not any(p):
        return "cancel"
    return ("gyro" if p[0] == 1 else "mag" if p[1] == 1 else "accel" if p[4] == 1
            else "level" if p[4] == 2 else None)  # fmt: skip
