"""The commands the vehicle serves, one handler each, in one table. I/O shell.

Each handler takes the vehicle process and the Command (controller.commands: COMMAND_LONG and
COMMAND_INT as one value) and returns the MAV_RESULT its COMMAND_ACK carries; a refusal or an
action is also said as a STATUSTEXT. What a guided command asks for is read by the pure
functions of controller.commands, whether the vehicle may arm by controller.commander; the
flight-mode changes are controller.modes'. A command not in COMMANDS is UNSUPPORTED, as is a
REQUEST_MESSAGE for a message that would not be sent (QGroundControl stalls on an ACCEPTED
request that never delivers).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from functools import partial
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink2
from pymavlink.dialects.v20 import development as mavlink_dev

from quadlink.common import flight_modes
from quadlink.controller import calibration, commander, failures, modes, navigator, streams
from quadlink.controller import commands as cmds
from quadlink.controller.commands import Command, finite

if TYPE_CHECKING:
    from quadlink.controller.vehicle import VehicleProcess

log = logging.getLogger("quadlink.vehicle")

ACCEPTED, DENIED = mavlink2.MAV_RESULT_ACCEPTED, mavlink2.MAV_RESULT_DENIED
UNSUPPORTED = mavlink2.MAV_RESULT_UNSUPPORTED
FORCE = 21196  # COMPONENT_ARM_DISARM's param2: disarm in the air


def arm_disarm(vp: VehicleProcess, c: Command) -> int:
    """COMPONENT_ARM_DISARM: param1 1 arms (the pre-arm checks passed), 0 disarms (on the
    ground, or anywhere with param2 21196)."""
    p1, p2 = c.params[:2]
    if not finite(p1):
        return DENIED
    if p1 == 1.0:
        why = vp.arming_refusal()
        if why is None:
            vp.v, why = modes.arm(vp.v, vp.s, vp.t, vp.flight_cfg)  # type: ignore[arg-type]
    else:
        vp.v, why = modes.disarm(vp.v, finite(p2) and int(p2) == FORCE)
    return vp.report(why, "armed" if vp.v.armed else "disarmed")


def takeoff(vp: VehicleProcess, c: Command | None) -> int:
    """NAV_TAKEOFF (and the TAKEOFF mode, c None): AUTO.TAKEOFF to commands.takeoff_target;
    disarmed, the climb starts when armed (QGroundControl arms after the take-off's ACK)."""
    if vp.s is None:
        return DENIED
    px4 = vp.autopilot == mavlink2.MAV_AUTOPILOT_PX4
    alt = cmds.takeoff_target(c, vp.s, vp.home, vp.vehicle_cfg, px4, vp.failsafe.fence_alt_m)
    armed = vp.v.armed
    vp.v, why = modes.takeoff(vp.v, vp.s, vp.t, alt, vp.flight_cfg)
    return vp.report(why, f"takeoff to {alt:.1f} m" + ("" if armed else " once armed"))


def land(vp: VehicleProcess, c: Command | None) -> int:
    if vp.s is None:
        return DENIED
    vp.v, why = modes.land(vp.v, vp.s, vp.t, vp.flight_cfg)
    return vp.report(why, "landing")


def return_to_launch(vp: VehicleProcess, c: Command | None) -> int:
    if vp.s is None:
        return DENIED
    vp.v, why = vp.return_to_launch(vp.s)
    return vp.report(why, "mode: return")


def inject_failure(vp: VehicleProcess, c: Command) -> int:
    """MAV_CMD_INJECT_FAILURE as PX4's SITL obeys it, when SYS_FAILURE_EN is 1; each failure
    is applied where PX4 applies it (controller.failures): a motor off gets no command (the
    rotor spins down and the vehicle falls, as with PX4); without GPS the vehicle reports no
    fix, refuses to arm and, flying, lands where it is, as PX4 does without a position; a
    sensor's samples are withheld, stuck or garbage before the estimator, the calibration and
    the telemetry read them; an empty battery sets the battery failsafe off. The laws fly on
    the state source the vehicle was started with (ground truth by default: then a sensor
    failure shows in the telemetry and the pre-arm checks, not in the flight)."""
    if not vp.failsafe.failure_injection:
        vp.statustext(mavlink2.MAV_SEVERITY_WARNING,
                      "failure injection disabled: set SYS_FAILURE_EN 1")  # fmt: skip
        return DENIED
    f = failures.failure(c.params)
    if f is None:
        return UNSUPPORTED
    vp.failures = failures.inject(vp.failures, f)
    if f.unit == failures.GPS:
        vp.latched = vp.latched._replace(gps=False)  # a new loss acts again
    log.warning("failure injected: %s", f)
    vp.statustext(mavlink2.MAV_SEVERITY_WARNING,
                  f"failure {'cleared' if f.kind == failures.OK else 'injected'}: {f}")  # fmt: skip
    return ACCEPTED


def mission_start(vp: VehicleProcess, c: Command) -> int:
    p1 = c.params[0]
    return navigator.start_mission(vp, int(p1) if finite(p1) and p1 >= 0 else 0)


def set_mission_current(vp: VehicleProcess, c: Command) -> int:
    p1 = c.params[0]
    if not finite(p1) or not navigator.set_mission_current(vp, int(p1)):
        vp.statustext(mavlink2.MAV_SEVERITY_WARNING, f"mission: no item {p1}")
        return DENIED
    return ACCEPTED


def reposition(vp: VehicleProcess, c: Command) -> int:
    """DO_REPOSITION (commands.reposition_target): fly there and hold; with nothing set, a
    pause: brake and hold (QGroundControl's Pause)."""
    if vp.s is None:
        return DENIED
    r = cmds.reposition_target(c, vp.s, vp.home, vp.flight_cfg, vp.fence)
    if r == cmds.PAUSE:
        if not vp.v.armed or vp.v.landed:
            return vp.report("pause refused: not flying", "")
        vp.v = modes.hold(vp.v, vp.s, vp.t)
        return vp.report(None, "pause: holding")
    if isinstance(r, str):
        return vp.report(r, "")
    vp.v, why = modes.reposition(vp.v, vp.s, vp.t, r.point, r.speed)
    x, y, z, _ = r.point
    return vp.report(why, f"reposition: {x:.1f}, {y:.1f}, {z:.1f} m")


def orbit(vp: VehicleProcess, c: Command) -> int:
    """DO_ORBIT (commands.orbit_target), reported as PX4 reports it: POSCTL.ORBIT."""
    if vp.s is None:
        return DENIED
    o = cmds.orbit_target(c, vp.s, vp.home, vp.failsafe.fence_alt_m)
    vp.v, why = modes.orbit_circle(vp.v, vp.s, vp.t, o.centre, o.radius, o.rate, o.alt, o.yaw)
    return vp.report(why, f"orbit: {o.radius:.1f} m at {abs(o.rate):.1f} m/s")


def set_roi(vp: VehicleProcess, c: Command) -> int:
    """The nose faces the region of interest in AUTO.MISSION and LOITER (modes.face_roi);
    cleared, it turns back to the mode's heading."""
    roi = cmds.roi_target(c, vp.home)
    if isinstance(roi, str):
        return vp.report(roi, "")
    vp.v = vp.v._replace(roi=roi)
    return vp.report(None, "ROI cleared" if roi is None else f"ROI: {roi[0]:.1f}, {roi[1]:.1f} m")


def change_speed(vp: VehicleProcess, c: Command) -> int:
    """DO_CHANGE_SPEED: until disarmed, as PX4's, for go-tos, returns and the mission's legs; a
    leg under way keeps its timing (legs are planned rest to rest and a new speed would step
    the reference), the next one flies the new speed."""
    target = cmds.speed_target(c.params[0], c.params[1], vp.vehicle_cfg.vel_max_xy)
    if target is None:
        return ACCEPTED
    if isinstance(target, str):
        return vp.report(target, "")
    field, speed = target
    vp.speed_override[field] = speed
    run = vp.v.run
    if run is not None:  # the mission's next legs
        i = ("cruise_speed", "takeoff_speed", "land_speed").index(field)
        vp.v = vp.v._replace(run=run._replace(speeds=tuple(
            speed if k == i else x for k, x in enumerate(run.speeds))))  # fmt: skip
    return vp.report(None, f"speed: {speed:g} m/s")


def preflight_calibration(vp: VehicleProcess, c: Command) -> int:
    """MAV_CMD_PREFLIGHT_CALIBRATION (commands.calibration_kind): refused while armed or
    moving; one at a time. ACCEPTED at once; the progress, the end and any failure follow as
    PX4's "[cal]" STATUSTEXTs."""
    kind = cmds.calibration_kind(c)
    if kind == "cancel":
        if vp.cal is not None:
            vp.cal = None
            vp.statustext(mavlink2.MAV_SEVERITY_INFO, calibration.CANCELLED)
        return ACCEPTED
    if kind is None:
        vp.statustext(mavlink2.MAV_SEVERITY_WARNING, "calibration: not supported")
        return UNSUPPORTED
    if vp.cal is not None:
        return vp.report("calibration refused: one under way", "")
    if vp.v.armed or vp.s is None or not calibration.at_rest(vp.s):
        return vp.report("calibration refused: armed or moving", "")
    vp.cal = calibration.Run(kind)
    vp.statustext(mavlink2.MAV_SEVERITY_INFO, calibration.started(kind))
    return ACCEPTED


def do_set_mode(vp: VehicleProcess, c: Command) -> int:
    return set_mode(vp, *c.params[:3])


def set_mode(vp: VehicleProcess, base: float, main: float, sub: float) -> int:
    """DO_SET_MODE and SET_MODE in PX4's encoding: any selectable mode of the table
    (quadlink.common.flight_modes), the ones that need their input (offboard's setpoints, the
    stick modes' MANUAL_CONTROL) only while it arrives."""
    custom = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if not finite(base, main, sub) or not int(base) & custom:
        return DENIED
    mode = flight_modes.BY_PAIR.get((int(main), int(sub)))
    if mode is None or not mode.selectable or mode.name not in ENTER:
        vp.statustext(mavlink2.MAV_SEVERITY_WARNING, f"mode {int(main)}/{int(sub)} not offered")
        return UNSUPPORTED
    if vp.s is None:
        return DENIED
    if mode.needs:
        wall, refusal = NEEDS[mode.input]  # type: ignore[index]
        timeout_s = commander.INPUTS[mode.input][1]  # type: ignore[index]
        if time.monotonic() - getattr(vp.inputs, wall) > timeout_s:
            return vp.report(refusal.format(mode=mode.name), "")
    return ENTER[mode.name](vp)


# What entering a mode that needs its input reads (when that input last came, as the commander
# counts it lost) and says without it.
NEEDS = {"setpoints": ("setpoint_wall", "{mode} refused: no setpoints"),
         "sticks": ("manual_wall", "{mode} mode refused: no MANUAL_CONTROL")}  # fmt: skip


def _entered(vp: VehicleProcess, enter: Callable, what: str) -> int:
    """A pure entry function's outcome (modes: (vehicle, refusal or None)) said."""
    vp.v, why = enter(vp.v, vp.s, vp.t)
    return vp.report(why, f"mode: {what}")


def follow_me(vp: VehicleProcess) -> int:
    vp.inputs.follow_bearing = None
    vp.latched = vp.latched._replace(target_lost=False)
    return _entered(vp, modes.follow_target, "follow-me")


def hold(vp: VehicleProcess) -> int:
    vp.v = modes.hold(vp.v, vp.s, vp.t)  # type: ignore[arg-type]
    return vp.report(None, f"mode: {vp.v.mode_name}")


# How each mode is entered from SET_MODE or DO_SET_MODE: its handler, the MAV_RESULT.
ENTER: dict[str, Callable[[VehicleProcess], int]] = {
    "position": lambda vp: _entered(vp, modes.position_control, "position"),
    "altitude": lambda vp: _entered(vp, modes.altitude_control, "altitude"),
    "offboard": lambda vp: _entered(vp, modes.offboard, "offboard"),
    "hold": hold,
    "mission": lambda vp: navigator.start_mission(vp, None),
    "return": lambda vp: return_to_launch(vp, None),
    "land": lambda vp: land(vp, None),
    "takeoff": lambda vp: takeoff(vp, None),
    "follow": follow_me,
}


def register_mode(mode: flight_modes.FlightMode, enter: Callable[..., tuple]) -> None:
    """A mode of one's own: its row (quadlink.common.flight_modes.register) and its pure entry
    function, enter(vehicle, s, t) -> (vehicle, refusal or None), as controller.modes' are.
    It is then offered in AVAILABLE_MODES, entered by SET_MODE and DO_SET_MODE, and shown in
    the HEARTBEAT (docs/architecture.md: adding a mode)."""
    flight_modes.register(mode)
    ENTER[mode.name] = lambda vp: _entered(vp, enter, mode.name)


def unregister_mode(name: str) -> None:
    flight_modes.unregister(name)
    del ENTER[name]


def request_message(vp: VehicleProcess, c: Command) -> int:
    """REQUEST_MESSAGE: AUTOPILOT_VERSION, HOME_POSITION, CURRENT_MODE and AVAILABLE_MODES
    (param2 its index, 0 all), each sent after the ACK."""
    p1, p2 = c.params[:2]
    mid = int(p1) if finite(p1) else -1
    if mid == mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
        vp.after_ack.append(lambda: vp.vlink.send(streams.autopilot_version(vp.sysid)))
    elif mid in streams.ON_REQUEST:
        vp.after_ack.append(partial(vp.send_stream, mid))
    elif mid == mavlink_dev.MAVLINK_MSG_ID_AVAILABLE_MODES:
        index = int(p2) if finite(p2) else 0
        if not 0 <= index <= len(flight_modes.MODES):
            return DENIED
        vp.after_ack.append(lambda: [vp.vlink.send(m) for m in streams.available_modes(index)])
    else:
        return UNSUPPORTED
    return ACCEPTED


def get_home_position(vp: VehicleProcess, c: Command) -> int:
    vp.after_ack.append(partial(vp.send_stream, mavlink2.MAVLINK_MSG_ID_HOME_POSITION))
    return ACCEPTED


def get_message_interval(vp: VehicleProcess, c: Command) -> int:
    """MESSAGE_INTERVAL after the ACK: the interval [us], -1 stopped, 0 not available."""
    if not finite(c.params[0]):
        return DENIED
    mid = int(c.params[0])
    iv = vp.schedule.intervals.get(mid, 0.0)
    us = -1 if iv < 0 else round(iv * 1e6)
    vp.after_ack.append(lambda: vp.vlink.send(mavlink2.MAVLink_message_interval_message(mid, us)))
    return ACCEPTED


def set_message_interval(vp: VehicleProcess, c: Command) -> int:
    """param2 the interval [us]: -1 stops the stream, 0 restores its default."""
    p1, p2 = c.params[:2]
    if not finite(p1, p2) or int(p1) not in streams.STREAMS:
        return UNSUPPORTED
    vp.schedule.set(int(p1), p2)
    return ACCEPTED


COMMANDS: dict[int, Callable[[VehicleProcess, Command], int]] = {
    mavlink2.MAV_CMD_COMPONENT_ARM_DISARM: arm_disarm,
    mavlink2.MAV_CMD_NAV_TAKEOFF: takeoff,
    mavlink2.MAV_CMD_NAV_LAND: land,
    mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH: return_to_launch,
    mavlink2.MAV_CMD_INJECT_FAILURE: inject_failure,
    mavlink2.MAV_CMD_MISSION_START: mission_start,
    mavlink2.MAV_CMD_DO_SET_MISSION_CURRENT: set_mission_current,
    mavlink2.MAV_CMD_DO_REPOSITION: reposition,
    mavlink2.MAV_CMD_DO_ORBIT: orbit,
    mavlink2.MAV_CMD_PREFLIGHT_CALIBRATION: preflight_calibration,
    mavlink2.MAV_CMD_DO_CHANGE_SPEED: change_speed,
    mavlink2.MAV_CMD_DO_SET_ROI_LOCATION: set_roi,
    mavlink2.MAV_CMD_DO_SET_ROI_NONE: set_roi,
    mavlink2.MAV_CMD_DO_SET_ROI: set_roi,
    mavlink2.MAV_CMD_DO_SET_MODE: do_set_mode,
    mavlink2.MAV_CMD_REQUEST_MESSAGE: request_message,
    mavlink2.MAV_CMD_GET_HOME_POSITION: get_home_position,
    mavlink2.MAV_CMD_GET_MESSAGE_INTERVAL: get_message_interval,
    mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL: set_message_interval,
}
