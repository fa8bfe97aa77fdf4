"""Offboard setpoints from their MAVLink messages, one pure function per message. Pure.

Each takes the decoded message (any object with its common.xml field names) and the vehicle's
state s in the paper's frame (x east, y north, z up [m]; psi from east, counter-clockwise
[rad]), and returns the setpoint in the paper's frame (controller.modes.Setpoint,
AttitudeSetpoint) or, refused, the text that says why; None before the vehicle has a state
(a frame is refused first, as PX4 checks it). A part the type mask ignores, or one that is not
finite, is None. NED's yaw is psi's complement (pi/2 - psi) and its z is down.
"""

from __future__ import annotations

from math import cos, fsum, isfinite, pi, sin
from typing import Any

from quadlink.common import mavlink_enums as mav
from quadlink.common.frames import (
    Home,
    enu_to_ned,
    euler_from_frd_ned,
    euler_from_quaternion,
    euler_rates,
    flu_to_frd,
    ned_to_enu,
)
from quadlink.controller import mission as ms
from quadlink.controller.commands import INT32_MAX, finite
from quadlink.controller.shaping import AttitudeSetpoint, Setpoint

Vec = tuple[float, float, float]

# Type-mask groups: a part is ignored only when all its bits are set.
POSITION = (mav.POSITION_TARGET_TYPEMASK_X_IGNORE | mav.POSITION_TARGET_TYPEMASK_Y_IGNORE
            | mav.POSITION_TARGET_TYPEMASK_Z_IGNORE)  # fmt: skip
VELOCITY = (mav.POSITION_TARGET_TYPEMASK_VX_IGNORE | mav.POSITION_TARGET_TYPEMASK_VY_IGNORE
            | mav.POSITION_TARGET_TYPEMASK_VZ_IGNORE)  # fmt: skip
ACCELERATION = (mav.POSITION_TARGET_TYPEMASK_AX_IGNORE | mav.POSITION_TARGET_TYPEMASK_AY_IGNORE
                | mav.POSITION_TARGET_TYPEMASK_AZ_IGNORE)  # fmt: skip
# The frames common.xml defines for SET_POSITION_TARGET_LOCAL_NED, by what they change.
OFFSET_FRAMES = (mav.MAV_FRAME_LOCAL_OFFSET_NED, mav.MAV_FRAME_BODY_OFFSET_NED,
                 mav.MAV_FRAME_BODY_FRD)  # fmt: skip
BODY_FRAMES = (mav.MAV_FRAME_BODY_NED, mav.MAV_FRAME_BODY_OFFSET_NED, mav.MAV_FRAME_BODY_FRD)
LOCAL_FRAMES = (mav.MAV_FRAME_LOCAL_NED, *OFFSET_FRAMES, mav.MAV_FRAME_BODY_NED)
GLOBAL_FRAMES = (mav.MAV_FRAME_GLOBAL_INT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                 mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)  # fmt: skip


def _heading(m: Any, mask: int) -> tuple[float | None, float | None]:
    """m's yaw as psi and its yaw rate as psi's rate (None where ignored or not finite)."""
    yaw = None
    if not mask & mav.POSITION_TARGET_TYPEMASK_YAW_IGNORE and isfinite(m.yaw):
        yaw = pi / 2 - m.yaw
    rate = None
    if not mask & mav.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE and isfinite(m.yaw_rate):
        rate = -m.yaw_rate  # NED's z is down
    return yaw, rate


def local_ned(m: Any, s: tuple[float, ...] | None) -> Setpoint | str | None:
    """SET_POSITION_TARGET_LOCAL_NED in the frames common.xml defines: LOCAL_NED;
    LOCAL_OFFSET_NED (position from where the vehicle is); BODY_NED (position as LOCAL_NED,
    velocity and acceleration in the body's heading frame: forward, right, down, rotated by yaw
    only, as PX4 does); BODY_OFFSET_NED and BODY_FRD (all of it from the vehicle, in its heading
    frame)."""
    frame, mask = m.coordinate_frame, m.type_mask
    if frame not in LOCAL_FRAMES:
        return f"setpoint frame {frame} refused"
    if s is None:  # no state yet to take offsets or a heading from
        return None
    yaw_ned = pi / 2 - s[5]  # the vehicle's heading, NED [rad]
    here_ned = enu_to_ned((s[0], s[1], s[2]))

    def part(bits: int, xyz: Vec, is_position: bool) -> Vec | None:
        if mask & bits == bits or not finite(*xyz):
            return None
        if frame in BODY_FRAMES and not (is_position and frame == mav.MAV_FRAME_BODY_NED):
            c, n = cos(yaw_ned), sin(yaw_ned)
            xyz = (c * xyz[0] - n * xyz[1], n * xyz[0] + c * xyz[1], xyz[2])
        if is_position and frame in OFFSET_FRAMES:
            xyz = (here_ned[0] + xyz[0], here_ned[1] + xyz[1], here_ned[2] + xyz[2])
        return ned_to_enu(xyz)

    p = part(POSITION, (m.x, m.y, m.z), True)
    v = part(VELOCITY, (m.vx, m.vy, m.vz), False)
    return Setpoint(p, v, part(ACCELERATION, (m.afx, m.afy, m.afz), False), *_heading(m, mask))


def global_int(m: Any, s: tuple[float, ...] | None, home: Home) -> Setpoint | str | None:
    """SET_POSITION_TARGET_GLOBAL_INT (MAVSDK's set_position_global): latitude and longitude
    [degE7], the altitude AMSL (GLOBAL_INT) or above home (GLOBAL_RELATIVE_ALT_INT, and
    GLOBAL_TERRAIN_ALT_INT: the ground here is flat at home's altitude); velocity and
    acceleration NED; yaw and yaw rate as local_ned's."""
    frame, mask = m.coordinate_frame, m.type_mask
    if frame not in GLOBAL_FRAMES:
        return f"setpoint frame {frame} refused"
    if s is None:
        return None
    if frame == mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT:
        frame = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    p = None
    unset = {m.lat_int, m.lon_int} <= {0, INT32_MAX}
    if mask & POSITION != POSITION and isfinite(m.alt) and not unset:
        p = ms.global_to_local(frame, m.lat_int, m.lon_int, m.alt, home)

    def ned(bits: int, xyz: Vec) -> Vec | None:
        return None if mask & bits == bits or not finite(*xyz) else ned_to_enu(xyz)

    return Setpoint(p, ned(VELOCITY, (m.vx, m.vy, m.vz)), ned(ACCELERATION, (m.afx, m.afy, m.afz)),
                    *_heading(m, mask))  # fmt: skip


def attitude_target(m: Any, s: tuple[float, ...] | None) -> AttitudeSetpoint | str | None:
    """SET_ATTITUDE_TARGET (MAVSDK's set_attitude and set_attitude_rate): the quaternion (FRD
    to NED) unless ignored, body rates FRD (each ignorable; made Euler-angle rates at the
    present attitude), thrust 0..1 (ignorable: hold the weight)."""
    if s is None:
        return None
    mask = m.type_mask
    angles = None
    if not mask & mav.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE:
        q = tuple(m.q)
        if not finite(*q) or abs(fsum(c * c for c in q) - 1.0) > 0.1:
            return "attitude setpoint refused: not a unit quaternion"
        angles = euler_from_frd_ned(*euler_from_quaternion(q))  # type: ignore[arg-type]
    body = [0.0 if mask & bit or not isfinite(r) else r for bit, r in (
        (mav.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE, m.body_roll_rate),
        (mav.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE, m.body_pitch_rate),
        (mav.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE, m.body_yaw_rate))]  # fmt: skip
    rates = euler_rates(s[3], s[4], *flu_to_frd(tuple(body)))  # the flip is its own inverse
    ignored = mask & mav.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE
    thrust = m.thrust if not ignored and isfinite(m.thrust) else None
    return AttitudeSetpoint(angles, rates, thrust)
