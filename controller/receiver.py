"""What the vehicle does with each message a ground station sends, one handler each, in one
table (PX4's mavlink_receiver: one handle_message_<NAME> per message). I/O shell.

A handler takes the vehicle process and the decoded message. Each row also says whom the
message must be addressed to: anyone (None), this system or a broadcast ("system", by
target_system 0), or this system only ("only"). Messages of the mission protocol (MISSION_*)
go to controller.mission_link; the rest are dropped. What the handlers keep of the steering
messages (setpoints, sticks, a target, a ground station's heartbeat) is Inputs. A handler's
failure on one message (a bug) is logged and reported, and neither the flight nor the next
message is lost.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import common as mavlink2

from quadlink.controller import commander, follow, setpoints
from quadlink.controller import mission as ms
from quadlink.controller.commands import command_of, finite
from quadlink.controller.param_service import ftp_nak
from quadlink.controller.vehicle_commands import COMMANDS, set_mode

if TYPE_CHECKING:
    from quadlink.controller.modes import AttitudeSetpoint, Setpoint
    from quadlink.controller.vehicle import VehicleProcess

log = logging.getLogger("quadlink.vehicle")


@dataclasses.dataclass
class Inputs:
    """What ground stations steer with, each with when it came [s, time.monotonic]."""

    setpoint: Setpoint | AttitudeSetpoint | None = None  # offboard
    setpoint_wall: float = -math.inf
    manual: tuple[float, float, float, float] | None = None  # MANUAL_CONTROL's x, y, z, r
    manual_wall: float = -math.inf
    target: follow.Target | None = None  # FOLLOW_TARGET's, for AUTO.FOLLOW_TARGET
    target_wall: float = -math.inf
    follow_bearing: float | None = None
    gcs_heartbeat_wall: float | None = None  # None: no ground station seen yet


def heartbeat(vp: VehicleProcess, m: Any) -> None:
    """A ground station's HEARTBEAT: the link to it is alive (COM_DL_LOSS_T counts from here)."""
    if m.get_srcSystem() == vp.sysid:
        return
    vp.inputs.gcs_heartbeat_wall = time.monotonic()
    vp.latched, texts = commander.gcs_heard(vp.latched)
    for severity, text in texts:
        vp.statustext(severity, text)


def take_setpoint(vp: VehicleProcess, sp: Setpoint | AttitudeSetpoint | str | None) -> None:
    """An offboard setpoint (controller.setpoints), held for SETPOINT_TIMEOUT_S of wall time; a
    refused one is said (None: no state yet to read it by)."""
    if isinstance(sp, str):
        vp.statustext(mavlink2.MAV_SEVERITY_WARNING, sp)
    elif sp is not None:
        vp.inputs.setpoint, vp.inputs.setpoint_wall = sp, time.monotonic()


def manual_control(vp: VehicleProcess, m: Any) -> None:
    """QGroundControl's virtual joystick, MAVSDK's ManualControl: the stick modes' input."""
    if m.target == vp.sysid and finite(m.x, m.y, m.z, m.r):
        vp.inputs.manual = (float(m.x), float(m.y), float(m.z), float(m.r))
        vp.inputs.manual_wall = time.monotonic()


def follow_target(vp: VehicleProcess, m: Any) -> None:
    """FOLLOW_TARGET (MAVSDK's FollowMe): the target's position (altitude AMSL) and, where
    est_capabilities has VEL (bit 1), its velocity (NED), in the frame of home."""
    if not math.isfinite(m.alt) or {m.lat, m.lon} <= {0}:
        vp.statustext(mavlink2.MAV_SEVERITY_WARNING, "FOLLOW_TARGET without a position")
        return
    p = ms.global_to_local(ms.FRAME_GLOBAL, m.lat, m.lon, m.alt, vp.home)
    v = (m.vel[1], m.vel[0], -m.vel[2]) if m.est_capabilities & 2 else None  # NED to ENU
    i = vp.inputs
    i.target = follow.observe(i.target, vp.t, p, v, vp.vehicle_cfg.follow_responsiveness)
    i.target_wall = time.monotonic()


def command(vp: VehicleProcess, m: Any) -> None:
    """COMMAND_LONG or COMMAND_INT: its handler's result (controller.vehicle_commands) ACKed to
    the sender within this loop pass, then what the handler asked to follow the ACK."""
    c = command_of(m)
    handler = COMMANDS.get(c.command)
    try:
        result = mavlink2.MAV_RESULT_UNSUPPORTED if handler is None else handler(vp, c)
    except Exception:  # a handler's bug must not take the vehicle down
        log.exception("command %d failed", c.command)
        result = mavlink2.MAV_RESULT_FAILED
    vp.vlink.send(mavlink2.MAVLink_command_ack_message(c.command, result, 0, 0, *c.source))
    for send in vp.after_ack:
        send()
    vp.after_ack.clear()


def _params(vp: VehicleProcess, m: Any) -> None:
    vp.params.on_message(m)


def _mission(vp: VehicleProcess, m: Any) -> None:
    vp.mission.on_message(m)


# What a ground station sends in the mission protocol (each has a target): the vehicle's own
# MISSION_CURRENT, MISSION_ITEM_REACHED and MISSION_CHANGED have none and are not for it (one
# echoed back made the handler fail: tests/test_fuzz.py found it).
MISSION_PROTOCOL = frozenset({
    "MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_REQUEST", "MISSION_REQUEST_INT",
    "MISSION_REQUEST_LIST", "MISSION_REQUEST_PARTIAL_LIST", "MISSION_WRITE_PARTIAL_LIST",
    "MISSION_ACK", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT"})  # fmt: skip


Handler = Callable[["VehicleProcess", Any], object]


def setup_signing(vp: VehicleProcess, m: Any) -> None:
    """SETUP_SIGNING as PX4 takes it (quadlink.common.signing.Signing.setup), then the key file
    written; the outcome said (a refusal unsigned when it is refused for want of the key)."""
    s = vp.vlink.signing
    why = s.setup(bytes(m.secret_key), int(m.initial_timestamp),
                  getattr(m, "_quadlink_signed", False), vp.v.armed)  # fmt: skip
    if why is not None:
        vp.statustext(mavlink2.MAV_SEVERITY_WARNING, f"MAVLink signing: {why}")
        return
    vp.persist_signing()
    vp.statustext(mavlink2.MAV_SEVERITY_NOTICE, "MAVLink signing " + ("on" if s.on else "off"))


HANDLERS: dict[str, tuple[Handler, str | None]] = {
    "HEARTBEAT": (heartbeat, None),
    "PARAM_REQUEST_LIST": (_params, "system"),
    "PARAM_REQUEST_READ": (_params, "system"),
    "PARAM_SET": (_params, "system"),
    # QGroundControl's mode changes: no ACK, the HEARTBEAT shows the new mode.
    "SET_MODE": (lambda vp, m: set_mode(vp, float(m.base_mode), float(m.custom_mode >> 16 & 0xFF),
                                        float(m.custom_mode >> 24 & 0xFF)), "only"),
    "SET_POSITION_TARGET_LOCAL_NED": (
        lambda vp, m: take_setpoint(vp, setpoints.local_ned(m, vp.s)), "system"),
    "SET_POSITION_TARGET_GLOBAL_INT": (
        lambda vp, m: take_setpoint(vp, setpoints.global_int(m, vp.s, vp.home)), "system"),
    "SET_ATTITUDE_TARGET": (
        lambda vp, m: take_setpoint(vp, setpoints.attitude_target(m, vp.s)), "system"),
    "FOLLOW_TARGET": (follow_target, None),
    "MANUAL_CONTROL": (manual_control, None),
    # MAVProxy asks for the parameter file over FTP first: a NAK spares it a 10 s wait.
    "FILE_TRANSFER_PROTOCOL": (lambda vp, m: vp.vlink.send(ftp_nak(m)), None),
    "SETUP_SIGNING": (setup_signing, "system"),
    "COMMAND_LONG": (command, "system"),
    "COMMAND_INT": (command, "system"),
}  # fmt: skip


def for_us(m: Any, to: str | None, sysid: int) -> bool:
    """m is addressed as its row asks (anyone, this system or broadcast, this system only)."""
    if to == "system":
        return m.target_system in (0, sysid)
    return to is None or m.target_system == sysid


def on_gcs(vp: VehicleProcess, msgs: list) -> None:
    """Each ground-station message in turn, by its handler."""
    for m in msgs:
        name = m.get_type()
        handler, to = HANDLERS.get(name, (None, None))
        if handler is None and name in MISSION_PROTOCOL:
            handler = _mission
        if handler is None or not for_us(m, to, vp.sysid):
            continue
        try:
            handler(vp, m)
        except Exception:
            log.exception("handling %s failed; message ignored", name)
            vp.statustext(mavlink2.MAV_SEVERITY_ERROR, f"internal error on {name}: ignored")
