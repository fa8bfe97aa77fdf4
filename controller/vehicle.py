"""The controller as a MAVLink vehicle: HIL link to the simulator, vehicle link to ground
stations, one event loop. I/O shell around controller.modes and controller.flight.

Vehicle link: UDP, MAVLink 2, system id 1 + instance, component 1, HEARTBEAT from
MAV_TYPE_QUADROTOR / MAV_AUTOPILOT_PX4 ([vehicle] autopilot = "generic": GENERIC) with PX4's
mode encoding; AUTOPILOT_VERSION states the PX4 interface emulated (PX4_VERSION, a DEV type) and
quadlink's own version, and a STATUSTEXT at start says both. It sends to a configured address
(the bridge at 127.0.0.1:14590 + instance by default) and answers every sender at the address
its packets come from. Telemetry runs on wall time, so ground stations see the vehicle whatever
the simulator's pace: HEARTBEAT and SYS_STATUS 1 Hz (HEARTBEAT also at once when the vehicle
arms, disarms or changes mode: in lockstep at 25x PX4's 10 s of COM_DISARM_PRFLT pass in 0.4 s
of wall time, between two scheduled HEARTBEATs), ATTITUDE and ATTITUDE_QUATERNION 20 Hz,
LOCAL_POSITION_NED and GLOBAL_POSITION_INT 10 Hz, VFR_HUD 4 Hz, EXTENDED_SYS_STATE and
MISSION_CURRENT 1 Hz (MISSION_CURRENT also at every change), HOME_POSITION 0.5 Hz, and while armed
POSITION_TARGET_LOCAL_NED (the laws' reference) and DEBUG_FLOAT_ARRAY "QL_LAWS" 10 Hz (the laws'
internals, DEBUG_FIELDS); MAV_CMD_SET_MESSAGE_INTERVAL changes them (-1 stops, 0 restores),
MAV_CMD_GET_MESSAGE_INTERVAL reads them.
Commands (COMMAND_LONG and COMMAND_INT), answered with COMMAND_ACK to the sender within the same
loop pass: COMPONENT_ARM_DISARM (pre-arm: simulator link alive, state valid), NAV_TAKEOFF
(param7 AMSL; NaN: MIS_TAKEOFF_ALT above the vehicle; accepted disarmed, climbing once armed, as
PX4), NAV_LAND, NAV_RETURN_TO_LAUNCH, DO_SET_MODE and the SET_MODE message (AUTO: TAKEOFF,
LOITER, MISSION, RTL, LAND; OFFBOARD), MISSION_START (param1 the first item),
DO_SET_MISSION_CURRENT, DO_REPOSITION (fly there and hold; all unset: pause), DO_ORBIT
(POSCTL.ORBIT as PX4 reports it), REQUEST_MESSAGE
(AUTOPILOT_VERSION, HOME_POSITION), GET_HOME_POSITION, SET_MESSAGE_INTERVAL,
GET_MESSAGE_INTERVAL; anything else MAV_RESULT_UNSUPPORTED. Unused parameters arrive as NaN and
are never converted without a finiteness check. Missions: controller.mission_link (protocol) and
controller.mission (flying).
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import logging
import math
import socket
import time
from collections.abc import Callable
from functools import partial

from pymavlink.dialects.v20 import common as mavlink2
from pymavlink.dialects.v20 import development as mavlink_dev  # the standard-modes protocol

from quadlink.common import mavlink_codec as codec
from quadlink.common.frames import (
    Home,
    body_rates,
    enu_to_ned,
    euler_from_frd_ned,
    euler_from_quaternion,
    euler_rates,
    euler_to_frd_ned,
    flu_to_frd,
    ned_to_enu,
    ned_to_geodetic,
    quaternion_from_euler,
    rotate_to_body,
    to_wire,
)
from quadlink.common.poll import Poller
from quadlink.common.schema import ConfigError
from quadlink.common.version import VERSION
from quadlink.common.wire import pack
from quadlink.controller import battery, calibration, follow, geofence, modes, params_mav
from quadlink.controller import mission as ms
from quadlink.controller.config import ControllerSettings
from quadlink.controller.flight import (
    Laws,
    attitude_step,
    climb_thrust,
    control_init,
    control_step,
    make_laws,
)
from quadlink.controller.hil import (
    STATE_WAIT_S,
    GroundTruth,
    HilLink,
    SensorEstimate,
    state_requests,
)
from quadlink.controller.mission_link import (
    MISSION_TYPE_FENCE,
    MISSION_TYPE_MISSION,
    MISSION_TYPE_RALLY,
    MissionProtocol,
)
from quadlink.controller.params import VehicleConfig
from quadlink.controller.references import Ref, Trajectory

log = logging.getLogger("quadlink.vehicle")

SETPOINT_TIMEOUT_S = 0.5  # offboard without a fresh setpoint for this long holds
MANUAL_TIMEOUT_S = 0.5  # position mode without MANUAL_CONTROL this long holds (PX4's COM_RC_LOSS_T)
FTP_NAK, FTP_ERR_FILE_NOT_FOUND = 129, 10
# The PX4 interface emulated (AUTOPILOT_VERSION.flight_sw_version: major, minor, patch, type).
# DEV type: QGroundControl warns about an OFFICIAL release older than the latest stable.
PX4_VERSION = (1, 15, 0, mavlink2.FIRMWARE_VERSION_TYPE_DEV)
INT32_MAX, UINT16_MAX = 2**31 - 1, 65535
OFFSET_FRAMES = (mavlink2.MAV_FRAME_LOCAL_OFFSET_NED, mavlink2.MAV_FRAME_BODY_OFFSET_NED,
                 mavlink2.MAV_FRAME_BODY_FRD)  # fmt: skip
BODY_FRAMES = (mavlink2.MAV_FRAME_BODY_NED, mavlink2.MAV_FRAME_BODY_OFFSET_NED,
               mavlink2.MAV_FRAME_BODY_FRD)  # fmt: skip
OFFBOARD_FRAMES = (mavlink2.MAV_FRAME_LOCAL_NED, *OFFSET_FRAMES, mavlink2.MAV_FRAME_BODY_NED)
GLOBAL_SETPOINT_FRAMES = (mavlink2.MAV_FRAME_GLOBAL_INT, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                          mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)  # fmt: skip
ORBIT_RADIUS_M = 5.0  # DO_ORBIT with a NaN radius
# Where each table PX4's parameters live in is held ([failsafe], [vehicle], [battery]).
TABLE_ATTRS = {"failsafe": "failsafe", "vehicle": "vehicle_cfg", "battery": "battery_cfg"}
SIM_ALIVE_S = 0.5  # the simulator link counts as alive this long after a HIL_SENSOR
# A connected simulator that sends nothing for this long is gone: a network cut or a frozen host
# closes no socket, and a simulator, lockstep or not, never waits on a vehicle that has answered.
SIM_SILENT_S = 3.0
# Only what is served is claimed (QGroundControl shows its Plan view's fence and rally tabs
# by the MISSION_FENCE and MISSION_RALLY bits).
CAPABILITIES = (
    mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
    | mavlink2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mavlink2.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
# The modes offered, as AVAILABLE_MODES lists them (MAVLink's standard-modes protocol, in
# development.xml; QGroundControl's StandardModes walks the list by index and, for PX4, lets it
# replace its own table): (name, PX4's (main, sub), standard mode, properties). Each standard
# mode is the one PX4's mode_util gives that PX4 mode; QGroundControl names the standard ones
# itself and offers Orbit as its own button.
_STD = mavlink_dev
OFFERED_MODES = (
    ("Position", (codec.MAIN_POSCTL, 0), _STD.MAV_STANDARD_MODE_POSITION_HOLD, 0),
    ("Altitude", (codec.MAIN_ALTCTL, 0), _STD.MAV_STANDARD_MODE_ALTITUDE_HOLD, 0),
    ("Hold", (codec.MAIN_AUTO, codec.SUB_LOITER), _STD.MAV_STANDARD_MODE_NON_STANDARD, 0),
    ("Mission", (codec.MAIN_AUTO, codec.SUB_MISSION), _STD.MAV_STANDARD_MODE_MISSION, 0),
    ("Return", (codec.MAIN_AUTO, codec.SUB_RTL), _STD.MAV_STANDARD_MODE_SAFE_RECOVERY, 0),
    ("Land", (codec.MAIN_AUTO, codec.SUB_LAND), _STD.MAV_STANDARD_MODE_LAND, 0),
    ("Takeoff", (codec.MAIN_AUTO, codec.SUB_TAKEOFF), _STD.MAV_STANDARD_MODE_TAKEOFF, 0),
    ("Follow Me", (codec.MAIN_AUTO, codec.SUB_FOLLOW_TARGET),
     _STD.MAV_STANDARD_MODE_NON_STANDARD, 0),
    ("Offboard", (codec.MAIN_OFFBOARD, 0), _STD.MAV_STANDARD_MODE_NON_STANDARD, 0),
    ("Orbit", (codec.MAIN_POSCTL, codec.SUB_ORBIT), _STD.MAV_STANDARD_MODE_ORBIT,
     _STD.MAV_MODE_PROPERTY_NOT_USER_SELECTABLE),
)  # fmt: skip
STREAMS = {  # message id: (name, default interval [s])
    getattr(mavlink2, f"MAVLINK_MSG_ID_{name}"): (name, interval_s)
    for name, interval_s in (
        ("HEARTBEAT", 1.0),
        ("SYS_STATUS", 1.0),
        ("ATTITUDE", 0.05),
        ("ATTITUDE_QUATERNION", 0.05),
        ("VFR_HUD", 0.25),
        ("POSITION_TARGET_LOCAL_NED", 0.1),
        ("LOCAL_POSITION_NED", 0.1),
        ("GLOBAL_POSITION_INT", 0.1),
        ("EXTENDED_SYS_STATE", 1.0),
        ("HOME_POSITION", 2.0),
        ("MISSION_CURRENT", 1.0),
        ("DEBUG_FLOAT_ARRAY", 0.1),
        ("GPS_RAW_INT", 1.0),
        ("BATTERY_STATUS", 1.0),
        ("HIGHRES_IMU", -1.0),
        ("SCALED_IMU", -1.0),
        ("ODOMETRY", -1.0),  # -1: on request
    )
} | {  # development.xml's: the standard-modes protocol
    mavlink_dev.MAVLINK_MSG_ID_CURRENT_MODE: ("CURRENT_MODE", 1.0),
    mavlink_dev.MAVLINK_MSG_ID_AVAILABLE_MODES_MONITOR: ("AVAILABLE_MODES_MONITOR", 5.0),
}


def _finite(*vals: float) -> bool:
    return all(math.isfinite(v) for v in vals)


def _command_position(m) -> tuple[int, tuple[int, int] | None, float]:
    """A command's position as (frame, (lat, lon) degE7 or None where unset, z): COMMAND_INT's
    x, y (0 or INT32_MAX: unset) and z in its frame; COMMAND_LONG's param5, param6 degrees (NaN
    or both 0: unset) and param7 AMSL, as PX4 reads them."""
    if m.get_type() == "COMMAND_INT":
        latlon = None if {m.x, m.y} <= {0, INT32_MAX} else (m.x, m.y)
        return m.frame, latlon, float(m.z)
    ok = _finite(m.param5, m.param6) and (m.param5, m.param6) != (0.0, 0.0)
    latlon = (round(m.param5 * 1e7), round(m.param6 * 1e7)) if ok else None
    return ms.FRAME_GLOBAL, latlon, m.param7


def _fields(m) -> dict:
    """A pymavlink message's fields by name."""
    return {k: getattr(m, k) for k in m.fieldnames}


def _version_numbers(text: str) -> tuple[int, int, int]:
    """(major, minor, patch) of a version string such as 0.1.0 or 0.1.0.dev3 (0 where absent)."""
    nums = []
    for part in text.split(".")[:3]:
        digits = "".join(itertools.takewhile(str.isdigit, part))
        nums.append(min(255, int(digits)) if digits else 0)
    return (*nums, 0, 0, 0)[:3]  # type: ignore[return-value]


class VehicleLink:
    """UDP to ground stations: sends to `target` and to every address that has sent to it."""

    def __init__(self, target: tuple[str, int], sysid: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("0.0.0.0", 0))
        self.sock.setblocking(False)
        self.peers: list[tuple[str, int]] = [target]
        self.mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.mav.robust_parsing = True

    def fileno(self) -> int:
        return self.sock.fileno()

    def send(self, msg) -> None:
        data = pack(msg, self.mav)
        for peer in self.peers:
            with contextlib.suppress(OSError):  # a ground station not there yet
                self.sock.sendto(data, peer)

    def recv(self) -> list:
        """Every message waiting, from whoever sent it (its address becomes a peer)."""
        out = []
        while True:
            try:
                data, addr = self.sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:
                return out
            if addr not in self.peers:
                self.peers.append(addr)
                log.info("ground station at %s:%d", *addr)
            out.extend(self.mav.parse_buffer(data) or [])

    def close(self) -> None:
        self.sock.close()


class VehicleProcess:
    """The event loop: HIL steps as they come, ground-station traffic, wall-time telemetry."""

    def __init__(self, hil: HilLink | None, vlink: VehicleLink, laws: Laws, scenario: str,
                 cfg: ControllerSettings, dt_us: int, home: Home,
                 source: GroundTruth | SensorEstimate) -> None:  # fmt: skip
        self.hil, self.vlink, self.laws, self.cfg = hil, vlink, laws, cfg
        self.scenario_name = scenario
        self.scenario: Trajectory = cfg.scenario(scenario)[0]
        self.dt_us, self.home, self.source = dt_us, home, source
        self.v = modes.Vehicle()
        self.s: tuple[float, ...] | None = None  # the latest state
        self.t = 0.0  # sim time of the latest state [s]
        self.c = None  # control state
        self.sensor_t: int | None = None
        # The simulator's last HIL_SENSOR and HIL_GPS: HIGHRES_IMU, SCALED_IMU and GPS_RAW_INT
        # relay them (what PX4's sensors would report), read only when those are sent.
        self.imu = None
        self.gps = None
        self.offsets = calibration.NONE  # what PREFLIGHT_CALIBRATION found; applied to
        self.cal: calibration.Run | None = None  # HIL_SENSOR as it comes; a calibration under way
        self.last_sensor_wall = -math.inf
        self.heard_sim_wall = time.monotonic()  # the simulator's last bytes
        # Whether this link has carried sensors, and whether an earlier one was lost: a
        # connection is not the simulator back (a frozen host's kernel still accepts it).
        self.sim_heard = self.sim_lost = False
        self.poller = Poller(cfg.sitl.spin_us * 1e-6)  # a lockstep simulator's sensors
        self.intervals = {mid: iv for mid, (_, iv) in STREAMS.items()}
        self.next_due = {mid: 0.0 for mid in STREAMS}
        self.boot = time.monotonic()
        self.after_ack: list[Callable[[], None]] = []
        # The last step's laws' internals, in codec.DEBUG_FIELDS order.
        self.internals: tuple[float, ...] | None = None
        self.ref: Ref | None = None  # the last step's reference
        self.setpoint: modes.Setpoint | modes.AttitudeSetpoint | None = None
        self.setpoint_wall = -math.inf
        self.manual: tuple[float, float, float, float] | None = None  # the sticks: x, y, z, r
        self.manual_wall = -math.inf
        self.target: follow.Target | None = None  # FOLLOW_TARGET's, for AUTO.FOLLOW_TARGET
        self.target_wall = -math.inf
        self.follow_bearing: float | None = None
        self.target_lost = False
        self.last_u: tuple[float, ...] = (0.0,) * 4  # the last motor command sent
        self.failsafe = cfg.failsafe
        self.battery_cfg = cfg.battery
        self.battery = battery.Battery()
        self.battery_level = battery.CHARGE_OK  # the worst level reached and acted on
        self.vehicle_cfg = cfg.vehicle  # MIS_TAKEOFF_ALT and COM_DISARM_PRFLT change it
        # DO_CHANGE_SPEED's speeds until disarmed (ephemeral, as PX4's): cruise, climb, descent
        self.speed_override: dict[str, float] = {}
        self.autopilot = (mavlink2.MAV_AUTOPILOT_PX4 if cfg.vehicle.autopilot == "px4"
                          else mavlink2.MAV_AUTOPILOT_GENERIC)  # fmt: skip
        self.gcs_heartbeat_wall: float | None = None  # None: no ground station seen yet
        self.shown: tuple[bool, int] | None = None  # (armed, custom_mode) of the last HEARTBEAT
        self.gcs_lost = False
        self.fence_breached = False  # outside the geofence, its action taken
        self.zones: tuple[geofence.Zone, ...] = ()  # the uploaded fence, in the paper's frame
        self.rally: tuple[tuple[float, float], ...] = ()
        self.motors_off: set[int] = set()  # injected failures: motors 1-4 off, the GPS off
        self.gps_off = self.gps_lost_acted = False
        checks = {MISSION_TYPE_MISSION: self.check_mission,
                  MISSION_TYPE_FENCE: geofence.check_fence,
                  MISSION_TYPE_RALLY: geofence.check_rally}  # fmt: skip
        self.mission = MissionProtocol(vlink.mav.srcSystem, vlink.send, self.statustext, checks,
                                       self.mission_busy, self.set_mission_current,
                                       self.on_list_changed)  # fmt: skip

    # ------------------------------------------------------------ HIL side
    def on_hil(self, msgs: list) -> None:
        """Message by message, not read by read: a controller behind the simulator (real time
        on a busy machine) gets several steps in one read, and each is controlled in turn."""
        for m in msgs:
            if m.get_type() == "HIL_SENSOR":  # corrected before anything reads it
                self.calibrate(m)
            self.source.on_message(m)
            if m.get_type() == "HIL_GPS":
                self.gps = m
            if m.get_type() == "HIL_SENSOR":
                self.imu = m
                if self.sensor_t is not None:  # no state came for the previous one:
                    self.answer(self.sensor_t, self.last_u, self.v.armed)  # hold the command
                self.sensor_t = m.time_usec
                self.last_sensor_wall = time.monotonic()
                if not self.sim_heard:  # sensors: the simulator itself (not a busy one's words)
                    self.sim_heard = True
                    if self.sim_lost:
                        self.sim_lost = False
                        self.statustext(mavlink2.MAV_SEVERITY_INFO, "simulator link back")
            if self.sensor_t is not None:
                self.control()

    def control(self) -> None:
        """The laws for the waiting sensors, once their state is in; answered."""
        assert self.sensor_t is not None
        s = self.source.state_for(self.sensor_t)
        if s is None:
            if isinstance(self.source, SensorEstimate) and self.source.e is None:
                self.answer(self.sensor_t, (0.0,) * 4, False)
                self.sensor_t = None
            return
        t_us, self.sensor_t = self.sensor_t, None
        self.s, self.t = s, t_us * 1e-6
        self.v, text, events = modes.update(self.v, s, self.t, self.flight_cfg)
        self.on_mission_events(events)
        if text:
            self.statustext(mavlink2.MAV_SEVERITY_INFO, text)
        if not self.v.armed:
            self.speed_override.clear()
            self.c, self.last_u = None, (0.0,) * 4
            self.answer(t_us, self.last_u, False)
            self.battery = battery.step(self.battery, (0.0,) * 4, self.laws.p.kb,
                                        self.dt_us * 1e-6, self.battery_cfg, False)  # fmt: skip
            return
        self.check_battery(s)
        self.check_gps(s)
        self.check_gcs_link(s)
        self.check_fence(s)
        sticks = (modes.MAIN_POSCTL, modes.MAIN_ALTCTL)
        if self.v.steered and self.v.main_mode in sticks:
            if time.monotonic() - self.manual_wall > MANUAL_TIMEOUT_S or self.manual is None:
                self.v = modes.hold(self.v, s, self.t)
                self.statustext(mavlink2.MAV_SEVERITY_WARNING, "manual control lost: holding")
            elif self.v.main_mode == modes.MAIN_ALTCTL:
                sp, vz = modes.altitude_sticks(*self.manual, self.vehicle_cfg)
                self.fly_attitude(t_us, s, sp._replace(thrust=climb_thrust(self.laws, s, vz)))
                return
            else:
                sp = modes.manual_setpoint(*self.manual, s[5], self.flight_cfg)
                self.v = modes.follow(self.v, sp, self.dt_us * 1e-6, self.flight_cfg)
                self.clamp_offboard_ref()
        elif self.v.steered and self.v.main_mode == modes.MAIN_AUTO:
            self.follow_step(s)
        elif self.v.main_mode == modes.MAIN_OFFBOARD:
            if time.monotonic() - self.setpoint_wall > SETPOINT_TIMEOUT_S or self.setpoint is None:
                self.v = modes.hold(self.v, s, self.t)
                self.statustext(
                    mavlink2.MAV_SEVERITY_WARNING, "offboard setpoints stopped: holding"
                )
            elif isinstance(self.setpoint, modes.AttitudeSetpoint):
                self.fly_attitude(t_us, s, self.setpoint)
                return
            else:
                self.v = modes.follow(self.v, self.setpoint, self.dt_us * 1e-6, self.flight_cfg)
                self.clamp_offboard_ref()
        self.v = modes.face_roi(self.v, s, self.t, self.dt_us * 1e-6)
        ref = modes.reference(self.v, s, self.t)
        if self.c is None:
            self.c = control_init(self.laws, s, ref)
        out, self.c = control_step(self.laws, s, ref, self.c, self.dt_us * 1e-6)
        self.command_rotors(t_us, s, ref, out)

    def calibrate(self, m) -> None:
        """A HIL_SENSOR: its raw readings to the calibration under way, then corrected in place
        by the offsets found (the estimator and HIGHRES_IMU read it so, as PX4's do)."""
        gyro, accel = (m.xgyro, m.ygyro, m.zgyro), (m.xacc, m.yacc, m.zacc)
        mag = (m.xmag, m.ymag, m.zmag)
        if self.cal is not None:
            self.calibration_step(gyro, accel, mag)
        if self.offsets is not calibration.NONE:
            (m.xgyro, m.ygyro, m.zgyro), (m.xacc, m.yacc, m.zacc), (m.xmag, m.ymag, m.zmag) = (
                calibration.correct(self.offsets, gyro, accel, mag))  # fmt: skip

    def calibration_step(self, gyro, accel, mag) -> None:
        run, s = self.cal, self.s
        assert run is not None
        if s is None or self.v.armed or not calibration.at_rest(s):
            self.cal = None
            self.statustext(mavlink2.MAV_SEVERITY_CRITICAL, calibration.failed("vehicle moved"))
            return
        field = rotate_to_body(self.cfg.sitl.mag_field_ned_gauss, *euler_to_frd_ned(*s[3:6]))
        run = calibration.add(run, gyro, accel, mag, field)
        pct = calibration.progress(run)
        if pct >= run.reported + 10 and pct < 100:
            self.statustext(mavlink2.MAV_SEVERITY_INFO, calibration.progress_text(pct))
            run = run._replace(reported=pct)
        self.cal = run
        if run.n < calibration.SAMPLES:
            return
        self.offsets = calibration.result(run, self.offsets, self.laws.p.g)
        self.cal = None
        self.statustext(mavlink2.MAV_SEVERITY_INFO, calibration.progress_text(100))
        self.statustext(mavlink2.MAV_SEVERITY_INFO, calibration.done(run.kind))
        o = self.offsets
        found = {"gyro": o.gyro, "accel": o.accel, "mag": o.mag,
                 "level": tuple(math.degrees(a) for a in o.level)}[run.kind]  # fmt: skip
        unit = {"gyro": "rad/s", "accel": "m/s^2", "mag": "gauss", "level": "deg"}[run.kind]
        self.statustext(mavlink2.MAV_SEVERITY_INFO, f"{run.kind} offsets " + " ".join(
            f"{c:.4f}" for c in found) + f" {unit}")  # fmt: skip

    def preflight_calibration(self, m) -> int:
        """MAV_CMD_PREFLIGHT_CALIBRATION as PX4 reads it: param1 1 gyro, param2 1 mag, param5 1
        accel or 2 level (board level); every parameter 0 cancels the one under way. Refused
        while armed or moving; one at a time. ACCEPTED at once; the progress, the end and any
        failure follow as PX4's "[cal]" STATUSTEXTs."""
        p = [m.param1, m.param2, m.param3, m.param4, *(
            (m.param5, m.param6, m.param7) if m.get_type() == "COMMAND_LONG"
            else (float(m.x), float(m.y), m.z))]  # fmt: skip
        p = [x if _finite(x) else 0.0 for x in p]  # NaN: unset (MAVSDK leaves 6 and 7 so)
        if not any(p):
            if self.cal is not None:
                self.cal = None
                self.statustext(mavlink2.MAV_SEVERITY_INFO, calibration.CANCELLED)
            return mavlink2.MAV_RESULT_ACCEPTED
        kind = ("gyro" if p[0] == 1 else "mag" if p[1] == 1 else "accel" if p[4] == 1
                else "level" if p[4] == 2 else None)  # fmt: skip
        if kind is None:
            self.statustext(mavlink2.MAV_SEVERITY_WARNING, "calibration: not supported")
            return mavlink2.MAV_RESULT_UNSUPPORTED
        if self.cal is not None:
            return self._report("calibration refused: one under way", "")
        if self.v.armed or self.s is None or not calibration.at_rest(self.s):
            return self._report("calibration refused: armed or moving", "")
        self.cal = calibration.Run(kind)
        self.statustext(mavlink2.MAV_SEVERITY_INFO, calibration.started(kind))
        return mavlink2.MAV_RESULT_ACCEPTED

    def on_follow_target(self, m) -> None:
        """FOLLOW_TARGET (MAVSDK's FollowMe): the target's position (altitude AMSL) and, where
        est_capabilities has VEL (bit 1), its velocity (NED), in the frame of home."""
        if not _finite(m.alt) or {m.lat, m.lon} <= {0}:
            self.statustext(mavlink2.MAV_SEVERITY_WARNING, "FOLLOW_TARGET without a position")
            return
        p = ms.global_to_local(ms.FRAME_GLOBAL, m.lat, m.lon, m.alt, self.home)
        v = (m.vel[1], m.vel[0], -m.vel[2]) if m.est_capabilities & 2 else None  # NED to ENU
        self.target = follow.observe(self.target, self.t, p, v,
                                     self.vehicle_cfg.follow_responsiveness)  # fmt: skip
        self.target_wall = time.monotonic()

    def follow_step(self, s: tuple[float, ...]) -> None:
        """AUTO.FOLLOW_TARGET for one period: towards the place controller.follow gives, or,
        with no target heard for follow.LOST_S of wall time (the ground station's clock), to a
        stop where the vehicle is, until one comes."""
        dt = self.dt_us * 1e-6
        if self.target is None or time.monotonic() - self.target_wall > follow.LOST_S:
            if not self.target_lost:
                self.statustext(mavlink2.MAV_SEVERITY_WARNING, "follow-me: no target, holding")
            self.target_lost = True
            sp = modes.Setpoint(None, (0.0, 0.0, 0.0), None, None, 0.0)
        else:
            if self.target_lost:
                self.statustext(mavlink2.MAV_SEVERITY_INFO, "follow-me: target seen")
            self.target_lost = False
            self.follow_bearing, sp = follow.step(self.target, self.follow_bearing, s, self.t,
                                                  dt, self.vehicle_cfg)  # fmt: skip
        self.v = modes.follow(self.v, sp, dt, self.flight_cfg)
        self.clamp_offboard_ref()

    def clamp_offboard_ref(self) -> None:
        """Setpoints and sticks move the reference only within the geofence."""
        if self.v.offboard_ref is None:
            return
        p, vel, acc, psi, jerk, slewed = self.v.offboard_ref
        clamped = geofence.clamp(self.fence, p)
        if clamped != tuple(p):
            vel = acc = (0.0, 0.0, 0.0)
        self.v = self.v._replace(offboard_ref=(clamped, vel, acc, psi, jerk, slewed))

    def fly_attitude(self, t_us: int, s: tuple[float, ...], sp: modes.AttitudeSetpoint) -> None:
        """OFFBOARD with an attitude setpoint, shaped (modes.follow_attitude): the law's
        attitude loop flies it (flight.attitude_step), OFFBOARD's reference follows the
        vehicle, and the position laws start afresh (bumpless) when a position setpoint or a
        mode takes over."""
        self.v = modes.follow_attitude(self.v, sp, s, self.dt_us * 1e-6,
                                       self.laws.gains.attitude_filter_wn)  # fmt: skip
        w_prev = tuple(u * self.laws.rotors.omega_max for u in self.last_u)
        out = attitude_step(self.laws, s, *self.v.attitude_ref, sp.thrust, w_prev)  # type: ignore[misc]
        self.c = None
        self.command_rotors(t_us, s, modes.reference(self.v, s, self.t), out)

    def command_rotors(self, t_us: int, s: tuple[float, ...], ref: Ref, out) -> None:
        """Answer the sensors with this period's rotor commands; log the laws' internals; drain
        the battery by them."""
        self.ref = ref
        self.internals = (*out.internals, *out.U_asked, *out.attitude_d, *out.w, *s[:6],
                          ref.x[0], ref.y[0], ref.z[0], ref.psi[0])  # fmt: skip
        w = tuple(0.0 if i + 1 in self.motors_off else wi for i, wi in enumerate(out.w))
        self.last_u = tuple(wi / self.laws.rotors.omega_max for wi in w)
        self.answer(t_us, self.last_u, True)
        # The autopilot's model of its rotors (the nominal kb), as PX4's SITL battery.
        self.battery = battery.step(self.battery, w, self.laws.p.kb, self.dt_us * 1e-6,
                                    self.battery_cfg, True)  # fmt: skip

    def check_battery(self, s: tuple[float, ...]) -> None:
        """PX4's low-battery failsafe, once per level: below BAT_LOW_THR a warning; below
        BAT_CRIT_THR, COM_LOW_BAT_ACT (warning, land, or return); below BAT_EMERGEN_THR a
        landing (unless warning only)."""
        b = self.battery_cfg
        level = battery.charge_state(self.battery.soc, b.low_thr, b.crit_thr, b.emergen_thr)
        if level <= self.battery_level:
            return
        self.battery_level = level
        left = f"{100.0 * self.battery.soc:.0f}% left"
        if level == battery.CHARGE_LOW:
            self.statustext(mavlink2.MAV_SEVERITY_WARNING, f"battery low: {left}")
            return
        action = b.low_action
        if level == battery.CHARGE_EMERGENCY and action != "warning":
            action = "land"
        self.failsafe_action(action, s)
        name = "critical" if level == battery.CHARGE_CRITICAL else "emergency"
        self.statustext(mavlink2.MAV_SEVERITY_CRITICAL, f"battery {name}: {left}, {action}")

    @property
    def flight_cfg(self) -> VehicleConfig:
        """[vehicle] as flown: its speeds replaced by DO_CHANGE_SPEED's while armed."""
        if not self.speed_override:
            return self.vehicle_cfg
        return dataclasses.replace(self.vehicle_cfg, **self.speed_override)

    @property
    def fence(self) -> geofence.Fence:
        """The uploaded zones and the GF_MAX_* limits."""
        fs = self.failsafe
        return geofence.Fence(self.zones, fs.fence_radius_m, fs.fence_alt_m)

    def on_list_changed(self, mission_type: int) -> None:
        """A fence or rally list replaced: the zones and rally points it holds, in the frame
        of home."""
        items = self.mission.lists[mission_type]
        if mission_type == MISSION_TYPE_FENCE:
            self.zones = geofence.zones(items, self.home)
        elif mission_type == MISSION_TYPE_RALLY:
            self.rally = geofence.rally_points(items, self.home)

    def safe_point(self, s: tuple[float, ...]) -> tuple[float, float]:
        """Where a return from s lands: the closest of home and the rally points."""
        return geofence.nearest_safe_point(s, self.rally)

    def check_fence(self, s: tuple[float, ...]) -> None:
        """A geofence breach (armed, not already going home or down): GF_ACTION, once per
        breach (a hold or warning acts again only after the vehicle is back inside)."""
        fs = self.failsafe
        if not geofence.breached(self.fence, s):
            self.fence_breached = False
            return
        if (not self.v.armed or self.fence_breached
                or self.v.sub_mode in (modes.SUB_RTL, modes.SUB_LAND)):  # fmt: skip
            return
        self.fence_breached = True
        self.failsafe_action(fs.fence_action, s)
        self.statustext(mavlink2.MAV_SEVERITY_CRITICAL, f"geofence breach: {fs.fence_action}")

    def check_gps(self, s: tuple[float, ...]) -> None:
        """No GPS (an injected failure) while flying: land where it is, once, as PX4 does
        without a global position."""
        if not self.gps_off or self.gps_lost_acted or self.v.landed:
            return
        self.gps_lost_acted = True
        self.failsafe_action("land", s)
        self.statustext(mavlink2.MAV_SEVERITY_CRITICAL, "GPS lost: land")

    def check_gcs_link(self, s: tuple[float, ...]) -> None:
        """Ground station silent for COM_DL_LOSS_T while armed: NAV_DLL_ACT."""
        if self.gcs_heartbeat_wall is None or self.gcs_lost or not self.v.armed:
            return
        if time.monotonic() - self.gcs_heartbeat_wall <= self.failsafe.gcs_loss_timeout_s:
            return
        self.gcs_lost = True
        action = self.failsafe.gcs_loss_action
        self.failsafe_action(action, s)
        self.statustext(mavlink2.MAV_SEVERITY_CRITICAL, f"ground station lost: {action}")

    def failsafe_action(self, action: str, s: tuple[float, ...]) -> None:
        """What NAV_DLL_ACT and GF_ACTION name: hold, return, land, or terminate and disarm
        (motors off: the vehicle falls, as PX4's flight termination); anything else (continue,
        none, warning) leaves the flight as it is."""
        if action == "hold":
            self.v = modes.hold(self.v, s, self.t)
        elif action == "return":
            self.v, _ = self.return_to_launch(s)
        elif action == "land":
            self.v, _ = modes.land(self.v, s, self.t, self.flight_cfg)
        elif action in ("terminate", "disarm"):
            self.v, _ = modes.disarm(self.v, force=True)

    def answer(self, t_us: int, u: tuple[float, ...], armed: bool) -> None:
        if self.hil is None:
            return
        self.hil.send_actuators(t_us, u, armed)

    # ------------------------------------------------------------ ground stations
    def statustext(self, severity: int, text: str) -> None:
        log.info("%s", text)
        self.vlink.send(mavlink2.MAVLink_statustext_message(severity, text[:50].encode(), 0, 0))

    def ack(self, m, result: int) -> None:
        self.vlink.send(mavlink2.MAVLink_command_ack_message(
            m.command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent()))  # fmt: skip

    def on_gcs(self, msgs: list) -> None:
        """Each ground-station message in turn; a handler's failure on one (a bug) is logged
        and reported, and neither the flight nor the next message is lost."""
        for m in msgs:
            try:
                self.on_gcs_message(m)
            except Exception:
                log.exception("handling %s failed; message ignored", m.get_type())
                self.statustext(mavlink2.MAV_SEVERITY_ERROR,
                                f"internal error on {m.get_type()}: ignored")  # fmt: skip

    def on_gcs_message(self, m) -> None:
        """One message from a ground station, by type."""
        name = m.get_type()
        if name == "HEARTBEAT" and m.get_srcSystem() != self.vlink.mav.srcSystem:
            self.gcs_heartbeat_wall = time.monotonic()
            if self.gcs_lost:
                self.gcs_lost = False
                self.statustext(mavlink2.MAV_SEVERITY_INFO, "ground station back")
        elif name in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
            if m.target_system in (0, self.vlink.mav.srcSystem):
                self.on_param(m)
        elif name == "SET_MODE":
            # QGroundControl's mode changes: no ACK, the HEARTBEAT shows the new mode.
            if m.target_system == self.vlink.mav.srcSystem:
                main, sub = (m.custom_mode >> 16) & 0xFF, (m.custom_mode >> 24) & 0xFF
                self.set_mode(float(m.base_mode), float(main), float(sub))
        elif name == "SET_POSITION_TARGET_LOCAL_NED":
            if m.target_system in (0, self.vlink.mav.srcSystem):
                self.on_setpoint(m)
        elif name == "SET_POSITION_TARGET_GLOBAL_INT":
            if m.target_system in (0, self.vlink.mav.srcSystem):
                self.on_global_setpoint(m)
        elif name == "SET_ATTITUDE_TARGET":
            if m.target_system in (0, self.vlink.mav.srcSystem):
                self.on_attitude_target(m)
        elif name == "FOLLOW_TARGET":
            self.on_follow_target(m)
        elif name == "MANUAL_CONTROL":
            # QGroundControl's virtual joystick, MAVSDK's ManualControl: position mode's sticks.
            if m.target == self.vlink.mav.srcSystem and _finite(m.x, m.y, m.z, m.r):
                self.manual = (float(m.x), float(m.y), float(m.z), float(m.r))
                self.manual_wall = time.monotonic()
        elif name.startswith("MISSION_"):
            self.mission.on_message(m)
        elif name == "FILE_TRANSFER_PROTOCOL":
            self.ftp_nak(m)
        elif name in ("COMMAND_LONG", "COMMAND_INT"):
            if m.target_system not in (0, self.vlink.mav.srcSystem):
                return
            try:
                result = self.command(m)
            except Exception:  # a handler's bug must not take the vehicle down
                log.exception("command %d failed", m.command)
                result = mavlink2.MAV_RESULT_FAILED
            self.ack(m, result)
            for send in self.after_ack:  # a requested message follows its ACK
                send()
            self.after_ack.clear()

    # ------------------------------------------------------------ parameters
    def param_values(self) -> dict[str, float]:
        """Every parameter's current value."""
        kind = "pid" if self.laws.kind == "pid" else "hybrid"
        return params_mav.values(self.laws.gains, self.laws.pid, kind, self.scenario_name,
                                 self.failsafe, self.vehicle_cfg, self.battery_cfg)  # fmt: skip

    def send_param(self, name: str, values: dict[str, float]) -> None:
        """One PARAM_VALUE: its type (INT32 byte-wise), the same param_count always, its own
        index."""
        names = params_mav.parameter_names()
        kind = params_mav.param_type(name)
        self.vlink.send(mavlink2.MAVLink_param_value_message(
            name.encode(), params_mav.to_wire(values[name], kind), kind, len(names),
            names.index(name)))  # fmt: skip

    def on_param(self, m) -> None:
        """PARAM_REQUEST_LIST, PARAM_REQUEST_READ, PARAM_SET; an unknown name gets
        PARAM_ERROR DOES_NOT_EXIST, as PX4 answers it."""
        names = params_mav.parameter_names()
        values = self.param_values()
        kind = m.get_type()
        if kind == "PARAM_REQUEST_LIST":
            for n in names:
                self.send_param(n, values)
            return
        name = m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else ""
        if kind == "PARAM_REQUEST_READ" and 0 <= m.param_index < len(names):
            name = names[m.param_index]
        index = m.param_index if kind == "PARAM_REQUEST_READ" else -1
        if name not in values:  # as PX4 answers an unknown name (MAVSDK stops retrying)
            self.param_error(m, name, index, mavlink2.MAV_PARAM_ERROR_DOES_NOT_EXIST)
            return
        if kind == "PARAM_REQUEST_READ":
            self.send_param(name, values)
            return
        try:
            self.set_param(
                name,
                params_mav.from_wire(
                    float(m.param_value), m.param_type, params_mav.param_type(name)
                ),
            )
        except ConfigError as e:
            # Refused: PARAM_ERROR ends MAVSDK's wait at once; the old value echoed is how
            # QGroundControl and MAVProxy learn it.
            px4 = params_mav.PX4.get(name)
            read_only = px4 is not None and not px4.table
            self.param_error(m, name, -1, mavlink2.MAV_PARAM_ERROR_READ_ONLY if read_only
                             else mavlink2.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE)  # fmt: skip
            self.send_param(name, values)
            self.statustext(mavlink2.MAV_SEVERITY_WARNING, str(e))
            return
        self.send_param(name, self.param_values())

    def param_error(self, m, name: str, index: int, error: int) -> None:
        """PARAM_ERROR to the sender of request or set m."""
        self.vlink.send(mavlink2.MAVLink_param_error_message(
            m.get_srcSystem(), m.get_srcComponent(), name.encode()[:16], index, error))  # fmt: skip

    def set_param(self, name: str, value: float) -> None:
        """Set one parameter, effective at the next control period; ConfigError (naming it)
        when the configuration would refuse the value, and then nothing changes."""
        px4 = params_mav.PX4.get(name)
        if px4 is not None:
            attr = TABLE_ATTRS.get(px4.table, "vehicle_cfg")  # a constant: refused there
            setattr(self, attr, params_mav.apply_px4(name, value, getattr(self, attr)))
            return
        gains, pid_gains, ctrl, scen = params_mav.apply(
            name, value, self.laws.gains, self.laws.pid,
            "pid" if self.laws.kind == "pid" else "hybrid", self.scenario_name)  # fmt: skip
        old_kind = self.laws.kind
        self.laws = make_laws(ctrl, self.laws.p, gains, pid_gains, self.laws.rotors)
        if self.laws.kind != old_kind:
            self.c = None  # the other law starts afresh (the hybrid one bumpless)
        if scen != self.scenario_name:
            self.scenario_name, self.scenario = scen, self.cfg.scenario(scen)[0]

    def on_setpoint(self, m) -> None:
        """SET_POSITION_TARGET_LOCAL_NED, its type mask honoured, in the frames common.xml
        defines: LOCAL_NED; LOCAL_OFFSET_NED (position from where the vehicle is); BODY_NED
        (position as LOCAL_NED, velocity and acceleration in the body's heading frame: forward,
        right, down, as PX4 rotates them, by yaw only); BODY_OFFSET_NED and BODY_FRD (all of
        it from the vehicle, in its heading frame). The yaw is NED [rad]; the yaw rate [rad/s]
        counts when the yaw is ignored. Held for SETPOINT_TIMEOUT_S of wall time."""
        frame = m.coordinate_frame
        if frame not in OFFBOARD_FRAMES:
            self.statustext(mavlink2.MAV_SEVERITY_WARNING, f"setpoint frame {frame} refused")
            return
        if self.s is None:  # no state yet to take offsets or a heading from
            return
        mask, s = m.type_mask, self.s
        yaw_ned = math.pi / 2 - s[5]  # the vehicle's heading, NED [rad]
        here_ned = enu_to_ned((s[0], s[1], s[2]))

        def body_to_ned(xyz: tuple[float, float, float]) -> tuple[float, float, float]:
            c, n = math.cos(yaw_ned), math.sin(yaw_ned)
            return (c * xyz[0] - n * xyz[1], n * xyz[0] + c * xyz[1], xyz[2])

        def part(bits: int, xyz: tuple[float, float, float], is_position: bool):
            if mask & bits == bits or not _finite(*xyz):
                return None
            absolute = is_position and frame == mavlink2.MAV_FRAME_BODY_NED
            if frame in BODY_FRAMES and not absolute:
                xyz = body_to_ned(xyz)
            if is_position and frame in OFFSET_FRAMES:
                xyz = (here_ned[0] + xyz[0], here_ned[1] + xyz[1], here_ned[2] + xyz[2])
            return ned_to_enu(xyz)  # the paper's frame

        self.take_setpoint(m, part(7, (m.x, m.y, m.z), True), part(56, (m.vx, m.vy, m.vz), False),
                           part(448, (m.afx, m.afy, m.afz), False))  # fmt: skip

    def on_global_setpoint(self, m) -> None:
        """SET_POSITION_TARGET_GLOBAL_INT (MAVSDK's set_position_global): latitude and
        longitude [degE7], altitude AMSL (GLOBAL_INT) or above home (GLOBAL_RELATIVE_ALT_INT,
        and GLOBAL_TERRAIN_ALT_INT: the ground here is flat at home's altitude); velocity and
        acceleration NED; yaw and yaw rate as SET_POSITION_TARGET_LOCAL_NED."""
        frame, mask = m.coordinate_frame, m.type_mask
        if frame not in GLOBAL_SETPOINT_FRAMES:
            self.statustext(mavlink2.MAV_SEVERITY_WARNING, f"setpoint frame {frame} refused")
            return
        if self.s is None:
            return
        if frame == mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT:
            frame = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        p = None
        if mask & 7 != 7 and _finite(m.alt) and not {m.lat_int, m.lon_int} <= {0, INT32_MAX}:
            p = ms.global_to_local(frame, m.lat_int, m.lon_int, m.alt, self.home)

        def ned(bits: int, xyz: tuple[float, float, float]):
            return None if mask & bits == bits or not _finite(*xyz) else ned_to_enu(xyz)

        self.take_setpoint(m, p, ned(56, (m.vx, m.vy, m.vz)), ned(448, (m.afx, m.afy, m.afz)))

    def on_attitude_target(self, m) -> None:
        """SET_ATTITUDE_TARGET (MAVSDK's set_attitude and set_attitude_rate): the quaternion
        (FRD to NED) unless ignored (bit 128), body rates FRD (bits 1, 2, 4 ignore each; turned
        into Euler-angle rates at the present attitude), thrust 0..1 (bit 64 ignores it). Held
        for SETPOINT_TIMEOUT_S, as position setpoints."""
        if self.s is None:
            return
        mask, s = m.type_mask, self.s
        angles = None
        if not mask & 128:
            q = tuple(m.q)
            if not _finite(*q) or abs(math.fsum(c * c for c in q) - 1.0) > 0.1:
                self.statustext(mavlink2.MAV_SEVERITY_WARNING, "attitude setpoint refused: "
                                "not a unit quaternion")  # fmt: skip
                return
            angles = euler_from_frd_ned(*euler_from_quaternion(q))  # type: ignore[arg-type]
        body = [0.0 if mask & bit or not _finite(r) else r for bit, r in
                ((1, m.body_roll_rate), (2, m.body_pitch_rate), (4, m.body_yaw_rate))]  # fmt: skip
        rates = euler_rates(s[3], s[4], *flu_to_frd(tuple(body)))  # the flip is its own inverse
        thrust = m.thrust if not mask & 64 and _finite(m.thrust) else None
        self.setpoint = modes.AttitudeSetpoint(angles, rates, thrust)
        self.setpoint_wall = time.monotonic()

    def take_setpoint(self, m, p, v, a) -> None:
        """The offboard setpoint of m (position, velocity, acceleration already in the paper's
        frame, None where ignored) with m's yaw and yaw rate; held for SETPOINT_TIMEOUT_S."""
        mask = m.type_mask
        yaw = None if mask & 1024 or not _finite(m.yaw) else math.pi / 2 - m.yaw
        rate = None if mask & 2048 or not _finite(m.yaw_rate) else -m.yaw_rate  # NED z is down
        self.setpoint = modes.Setpoint(p, v, a, yaw, rate)
        self.setpoint_wall = time.monotonic()

    def ftp_nak(self, m) -> None:
        """MAVLink FTP is not served: NAK, FileNotFound, so MAVProxy does not wait 10 s for it."""
        req = bytes(m.payload)
        seq = int.from_bytes(req[0:2], "little") if len(req) >= 2 else 0
        payload = bytearray(251)
        payload[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
        payload[2] = req[2] if len(req) > 2 else 0  # session
        payload[3] = FTP_NAK
        payload[4] = 1  # size of the data: one error code
        payload[5] = req[3] if len(req) > 3 else 0  # the request this answers
        payload[12] = FTP_ERR_FILE_NOT_FOUND
        self.vlink.send(mavlink2.MAVLink_file_transfer_protocol_message(
            0, m.get_srcSystem(), m.get_srcComponent(), list(payload)))  # fmt: skip

    def command(self, m) -> int:
        """Carry out one command; the MAV_RESULT to acknowledge it with."""
        c = m.command
        p1, p2, p3 = m.param1, m.param2, m.param3
        p7 = m.param7 if m.get_type() == "COMMAND_LONG" else float(m.z)
        sim_alive = time.monotonic() - self.last_sensor_wall < SIM_ALIVE_S
        if c == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
            if not _finite(p1):
                return mavlink2.MAV_RESULT_DENIED
            if p1 == 1.0 and (self.gps_off or self.outside_fence()):
                why = "pre-arm: no GPS fix" if self.gps_off else "pre-arm: outside the geofence"
            elif p1 == 1.0:
                self.v, why = modes.arm(self.v, sim_alive, self.s, self.t, self.flight_cfg)
            else:
                self.v, why = modes.disarm(self.v, _finite(p2) and int(p2) == 21196)
            return self._report(why, "armed" if self.v.armed else "disarmed")
        if c == mavlink2.MAV_CMD_NAV_TAKEOFF:
            if self.s is None:
                return mavlink2.MAV_RESULT_DENIED
            relative = m.get_type() == "COMMAND_INT" and m.frame in ms.RELATIVE_FRAMES
            alt = p7 if relative else p7 - self.home.alt_m  # COMMAND_LONG: AMSL, as PX4
            if not _finite(p7):  # PX4: MIS_TAKEOFF_ALT above where the vehicle is
                alt = self.s[2] + self.vehicle_cfg.takeoff_alt_m
            elif self.autopilot == mavlink2.MAV_AUTOPILOT_PX4:
                alt = max(alt, self.s[2])  # PX4 never takes off downwards
            return self.takeoff(alt)
        if c == mavlink2.MAV_CMD_NAV_LAND:
            if self.s is None:
                return mavlink2.MAV_RESULT_DENIED
            self.v, why = modes.land(self.v, self.s, self.t, self.flight_cfg)
            return self._report(why, "landing")
        if c == mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            if self.s is None:
                return mavlink2.MAV_RESULT_DENIED
            self.v, why = self.return_to_launch(self.s)
            return self._report(why, "mode: return")
        if c == mavlink2.MAV_CMD_INJECT_FAILURE:
            return self.inject_failure(p1, p2, p3)
        if c == mavlink2.MAV_CMD_MISSION_START:
            return self.start_mission(int(p1) if _finite(p1) and p1 >= 0 else 0)
        if c == mavlink2.MAV_CMD_DO_SET_MISSION_CURRENT:
            if not _finite(p1) or not self.set_mission_current(int(p1)):
                self.statustext(mavlink2.MAV_SEVERITY_WARNING, f"mission: no item {p1}")
                return mavlink2.MAV_RESULT_DENIED
            return mavlink2.MAV_RESULT_ACCEPTED
        if c == mavlink2.MAV_CMD_DO_REPOSITION:
            return self.reposition(m)
        if c == mavlink2.MAV_CMD_DO_ORBIT:
            return self.orbit(m)
        if c == mavlink2.MAV_CMD_PREFLIGHT_CALIBRATION:
            return self.preflight_calibration(m)
        if c == mavlink2.MAV_CMD_DO_CHANGE_SPEED:
            return self.change_speed(p1, p2)
        if c in (mavlink2.MAV_CMD_DO_SET_ROI_LOCATION, mavlink2.MAV_CMD_DO_SET_ROI_NONE,
                 mavlink2.MAV_CMD_DO_SET_ROI):  # fmt: skip
            return self.set_roi(m)
        if c == mavlink2.MAV_CMD_DO_SET_MODE:
            return self.set_mode(p1, p2, p3)
        if c == mavlink2.MAV_CMD_REQUEST_MESSAGE:
            if _finite(p1) and int(p1) == mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
                self.after_ack.append(self.send_autopilot_version)
                return mavlink2.MAV_RESULT_ACCEPTED
            if _finite(p1) and int(p1) in (mavlink2.MAVLINK_MSG_ID_HOME_POSITION,
                                           mavlink_dev.MAVLINK_MSG_ID_CURRENT_MODE):  # fmt: skip
                self.after_ack.append(partial(self.send_stream, int(p1)))
                return mavlink2.MAV_RESULT_ACCEPTED
            if _finite(p1) and int(p1) == mavlink_dev.MAVLINK_MSG_ID_AVAILABLE_MODES:
                index = int(p2) if _finite(p2) else 0
                if not 0 <= index <= len(OFFERED_MODES):
                    return mavlink2.MAV_RESULT_DENIED
                self.after_ack.append(partial(self.send_available_modes, index))
                return mavlink2.MAV_RESULT_ACCEPTED
            return mavlink2.MAV_RESULT_UNSUPPORTED
        if c == mavlink2.MAV_CMD_GET_HOME_POSITION:
            self.after_ack.append(lambda: self.send_stream(mavlink2.MAVLINK_MSG_ID_HOME_POSITION))
            return mavlink2.MAV_RESULT_ACCEPTED
        if c == mavlink2.MAV_CMD_GET_MESSAGE_INTERVAL:
            if not _finite(p1):
                return mavlink2.MAV_RESULT_DENIED
            mid = int(p1)
            iv = self.intervals.get(mid, 0.0)  # 0: not available
            us = -1 if iv < 0 else round(iv * 1e6)
            self.after_ack.append(lambda: self.vlink.send(
                mavlink2.MAVLink_message_interval_message(mid, us)))  # fmt: skip
            return mavlink2.MAV_RESULT_ACCEPTED
        if c == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL:
            if not _finite(p1, p2) or int(p1) not in STREAMS:
                return mavlink2.MAV_RESULT_UNSUPPORTED
            mid, us = int(p1), p2
            self.intervals[mid] = STREAMS[mid][1] if us == 0 else (-1.0 if us < 0 else us * 1e-6)
            self.next_due[mid] = 0.0
            return mavlink2.MAV_RESULT_ACCEPTED
        return mavlink2.MAV_RESULT_UNSUPPORTED

    def inject_failure(self, unit: float, kind: float, instance: float) -> int:
        """MAV_CMD_INJECT_FAILURE as PX4's SITL obeys it, when SYS_FAILURE_EN is 1: a motor
        (instance 1-4, 0 all) or the GPS off, or back (FAILURE_TYPE_OK). A motor off gets no
        command (the simulated rotor spins down and the vehicle falls, as with PX4); without
        GPS the vehicle reports no fix, refuses to arm and, flying, lands where it is, as PX4
        does without a position (the laws still see the simulator's state)."""
        if not self.failsafe.failure_injection:
            self.statustext(mavlink2.MAV_SEVERITY_WARNING,
                            "failure injection disabled: set SYS_FAILURE_EN 1")  # fmt: skip
            return mavlink2.MAV_RESULT_DENIED
        if not _finite(unit, kind, instance) or int(kind) not in (
                mavlink2.FAILURE_TYPE_OK, mavlink2.FAILURE_TYPE_OFF):  # fmt: skip
            return mavlink2.MAV_RESULT_UNSUPPORTED
        off = int(kind) == mavlink2.FAILURE_TYPE_OFF
        if int(unit) == mavlink2.FAILURE_UNIT_SYSTEM_MOTOR and 0 <= int(instance) <= 4:
            motors = {int(instance)} if int(instance) else {1, 2, 3, 4}
            self.motors_off = self.motors_off | motors if off else self.motors_off - motors
            what = f"motor {int(instance) or 'all'}"
        elif int(unit) == mavlink2.FAILURE_UNIT_SENSOR_GPS and int(instance) in (0, 1):
            self.gps_off, self.gps_lost_acted = off, False
            what = "GPS"
        else:
            return mavlink2.MAV_RESULT_UNSUPPORTED
        state = "injected" if off else "cleared"
        self.statustext(mavlink2.MAV_SEVERITY_WARNING,
                        f"failure {state}: {what} {'off' if off else 'ok'}")  # fmt: skip
        return mavlink2.MAV_RESULT_ACCEPTED

    def takeoff(self, alt: float) -> int:
        """AUTO.TAKEOFF to alt [m above home], capped by the geofence; disarmed, the climb
        starts when armed (QGroundControl arms after the take-off's ACK)."""
        assert self.s is not None
        if self.failsafe.fence_alt_m > 0.0:
            alt = min(alt, self.failsafe.fence_alt_m)
        armed = self.v.armed
        self.v, why = modes.takeoff(self.v, self.s, self.t, alt, self.flight_cfg)
        return self._report(why, f"takeoff to {alt:.1f} m" + ("" if armed else " once armed"))

    def set_mode(self, base: float, main: float, sub: float) -> int:
        """DO_SET_MODE and SET_MODE in PX4's encoding: AUTO with TAKEOFF, LOITER, MISSION, RTL or
        LAND; OFFBOARD while setpoints arrive; POSCTL while MANUAL_CONTROL does."""
        custom = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if not _finite(base, main, sub) or not int(base) & custom:
            return mavlink2.MAV_RESULT_DENIED
        if int(main) == modes.MAIN_OFFBOARD and self.s is not None:
            if time.monotonic() - self.setpoint_wall > SETPOINT_TIMEOUT_S:
                self.statustext(mavlink2.MAV_SEVERITY_WARNING, "offboard refused: no setpoints")
                return mavlink2.MAV_RESULT_DENIED
            self.v, why = modes.offboard(self.v, self.s, self.t)
            return self._report(why, "mode: offboard")
        manual = {modes.MAIN_POSCTL: ("position", modes.position_control),
                  modes.MAIN_ALTCTL: ("altitude", modes.altitude_control)}  # fmt: skip
        if int(main) in manual and int(sub) == 0 and self.s is not None:
            name, enter = manual[int(main)]
            if time.monotonic() - self.manual_wall > MANUAL_TIMEOUT_S:
                self.statustext(mavlink2.MAV_SEVERITY_WARNING,
                                f"{name} mode refused: no MANUAL_CONTROL")  # fmt: skip
                return mavlink2.MAV_RESULT_DENIED
            self.v, why = enter(self.v, self.s, self.t)
            return self._report(why, f"mode: {name}")
        if int(main) == modes.MAIN_AUTO and int(sub) == modes.SUB_FOLLOW_TARGET and self.s:
            self.v, why = modes.follow_target(self.v, self.s, self.t)
            self.follow_bearing, self.target_lost = None, False
            return self._report(why, "mode: follow-me")
        if int(main) != modes.MAIN_AUTO or int(sub) not in codec.MODES:
            self.statustext(
                mavlink2.MAV_SEVERITY_WARNING, f"mode {int(main)}/{int(sub)} not offered"
            )
            return mavlink2.MAV_RESULT_UNSUPPORTED
        if self.s is None:
            return mavlink2.MAV_RESULT_DENIED
        sub_mode = int(sub)
        if sub_mode == modes.SUB_TAKEOFF:
            return self.takeoff(self.s[2] + self.vehicle_cfg.takeoff_alt_m)
        elif sub_mode == modes.SUB_LAND:
            self.v, why = modes.land(self.v, self.s, self.t, self.flight_cfg)
        elif sub_mode == modes.SUB_MISSION:
            return self.start_mission(None)
        elif sub_mode == modes.SUB_RTL:
            self.v, why = self.return_to_launch(self.s)
        else:
            self.v, why = modes.hold(self.v, self.s, self.t), None
        return self._report(why, f"mode: {self.v.mode_name}")

    def reposition(self, m) -> int:
        """DO_REPOSITION as PX4 reads it: fly to latitude/longitude/altitude (unset latitude and
        longitude: stay over here; NaN altitude: keep it) at param1 m/s (else MPC_XY_CRUISE; at
        most MPC_XY_VEL_MAX),
        heading param4 [rad] (NaN: keep), clamped into the geofence, then hold there. With all
        three unset it is a pause: brake and hold (QGroundControl's Pause)."""
        if self.s is None:
            return mavlink2.MAV_RESULT_DENIED
        s = self.s
        vc = self.flight_cfg
        speed = min(m.param1 if _finite(m.param1) and m.param1 > 0.0 else vc.cruise_speed,
                    vc.vel_max_xy)  # fmt: skip
        frame, latlon, z = _command_position(m)
        if frame not in ms.GLOBAL_FRAMES:
            self.statustext(mavlink2.MAV_SEVERITY_WARNING, f"reposition frame {frame} refused")
            return mavlink2.MAV_RESULT_DENIED
        if latlon is None and not _finite(z):
            if not self.v.armed or self.v.landed:
                return self._report("pause refused: not flying", "")
            self.v = modes.hold(self.v, s, self.t)
            return self._report(None, "pause: holding")
        home_e7 = (round(self.home.lat_deg * 1e7), round(self.home.lon_deg * 1e7))
        x, y, alt = ms.global_to_local(frame, *(latlon or home_e7), z if _finite(z) else 0.0,
                                       self.home)  # fmt: skip
        if latlon is None:
            x, y = s[0], s[1]
        if not _finite(z):
            alt = s[2]
        yaw = s[5] if not _finite(m.param4) else math.pi / 2 - m.param4  # NED yaw [rad] to psi
        p = geofence.clamp(self.fence, (x, y, alt))
        if not geofence.allows(self.fence, p):  # PX4: "Reposition is outside geofence"
            return self._report("reposition refused: outside the geofence", "")
        self.v, why = modes.reposition(self.v, s, self.t, (*p, yaw), speed)
        return self._report(why, f"reposition: {p[0]:.1f}, {p[1]:.1f}, {p[2]:.1f} m")

    def change_speed(self, kind: float, speed: float) -> int:
        """DO_CHANGE_SPEED as a command (MAVSDK's set_current_speed): param1 the speed type (0
        air, 1 ground: the cruise speed; 2 climb, 3 descent), param2 the speed [m/s] (-1: no
        change), at most MPC_XY_VEL_MAX. It holds until disarmed, as PX4's, for go-tos, returns
        and the mission's legs; a leg under way keeps its timing (legs are planned rest to rest
        and a new speed would step the reference), the next one flies the new speed."""
        if not (_finite(kind) and int(kind) == kind and 0 <= kind <= 3 and _finite(speed)):
            return self._report(f"change speed refused: type {kind}, speed {speed}", "")
        if speed == -1.0:
            return mavlink2.MAV_RESULT_ACCEPTED
        vc = self.vehicle_cfg
        if not 0.1 <= speed <= vc.vel_max_xy:
            return self._report(f"change speed refused: {speed:g} m/s (0.1 to "
                                f"{vc.vel_max_xy:g})", "")  # fmt: skip
        field = ("cruise_speed", "cruise_speed", "takeoff_speed", "land_speed")[int(kind)]
        self.speed_override[field] = speed
        run = self.v.run
        if run is not None:  # the mission's next legs
            i = ("cruise_speed", "takeoff_speed", "land_speed").index(field)
            self.v = self.v._replace(run=run._replace(speeds=tuple(
                speed if k == i else x for k, x in enumerate(run.speeds))))  # fmt: skip
        return self._report(None, f"speed: {speed:g} m/s")

    def set_roi(self, m) -> int:
        """DO_SET_ROI_LOCATION (QGroundControl's ROI: COMMAND_INT, the altitude AMSL), and the
        deprecated DO_SET_ROI with param1 MAV_ROI_LOCATION (3): the nose faces that point in
        AUTO.MISSION and LOITER (modes.face_roi); DO_SET_ROI_NONE, and DO_SET_ROI with
        MAV_ROI_NONE (0), clear it: the nose turns back to the mode's heading."""
        legacy = m.command == mavlink2.MAV_CMD_DO_SET_ROI
        if m.command == mavlink2.MAV_CMD_DO_SET_ROI_NONE or (legacy and m.param1 == 0.0):
            self.v = self.v._replace(roi=None)
            return self._report(None, "ROI cleared")
        if legacy and m.param1 != mavlink2.MAV_ROI_LOCATION:
            return self._report(f"ROI mode {m.param1} not supported", "")
        frame, latlon, z = _command_position(m)
        if latlon is None or frame not in ms.GLOBAL_FRAMES:
            return self._report("ROI refused: no latitude and longitude", "")
        x, y, _ = ms.global_to_local(ms.FRAME_GLOBAL, *latlon, self.home.alt_m, self.home)
        self.v = self.v._replace(roi=(x, y))
        return self._report(None, f"ROI: {x:.1f}, {y:.1f} m")

    def orbit(self, m) -> int:
        """DO_ORBIT as PX4 reads it: param1 radius [m] (> 0 clockwise seen from above, < 0
        counter-clockwise; NaN: ORBIT_RADIUS_M), param2 tangential speed [m/s] (NaN: 1 m/s),
        param3 ORBIT_YAW_BEHAVIOUR (0 or NaN front to the centre, 3 along the circle, else keep
        the heading), the centre's latitude and longitude (unset: where the vehicle is) and
        altitude AMSL whatever the frame (PX4 reads it so, and QGroundControl and MAVSDK send
        it so; NaN: the current altitude), capped by the geofence's altitude."""
        if self.s is None:
            return mavlink2.MAV_RESULT_DENIED
        s = self.s
        radius = m.param1 if _finite(m.param1) and m.param1 != 0.0 else ORBIT_RADIUS_M
        speed = abs(m.param2) if _finite(m.param2) and m.param2 != 0.0 else 1.0
        yaw = {0: "centre", 3: "tangent"}.get(int(m.param3), "hold") if _finite(m.param3) \
            else "centre"  # fmt: skip
        _, latlon, z = _command_position(m)
        cx, cy = s[0], s[1]
        if latlon is not None:
            cx, cy, _ = ms.global_to_local(ms.FRAME_GLOBAL, *latlon, self.home.alt_m, self.home)
        alt = z - self.home.alt_m if _finite(z) else s[2]
        if self.failsafe.fence_alt_m > 0.0:
            alt = min(alt, self.failsafe.fence_alt_m)
        # Clockwise seen from above is a negative rate about the paper's z (up).
        rate_sign = -1.0 if radius > 0 else 1.0
        self.v, why = modes.orbit_circle(self.v, s, self.t, (cx, cy), abs(radius),
                                         rate_sign * speed, alt, yaw)  # fmt: skip
        return self._report(why, f"orbit: {abs(radius):.1f} m at {speed:.1f} m/s")

    # ------------------------------------------------------------ missions
    def scenario_of(self, code: int) -> tuple[Trajectory, float]:
        """The paper scenario with QL_SCENARIO code `code`, as configured, and its duration."""
        traj, _, duration = self.cfg.scenario(ms.SCENARIOS[code])
        return traj, duration

    def start_mission(self, first: int | None) -> int:
        """AUTO.MISSION: the uploaded mission from `first` (None: resume), else the scenario."""
        if self.s is None:
            return mavlink2.MAV_RESULT_DENIED
        code = params_mav.SCENARIO_CODES.index(self.scenario_name)
        self.v, events, why = modes.mission(self.v, self.mission.items, self.home, self.s,
                                            self.t, self.scenario_of, code, first,
                                            self.flight_cfg, self.safe_point)  # fmt: skip
        what = f"{len(self.mission.items)} items" if self.mission.items else self.scenario_name
        result = self._report(why, f"mode: mission ({what})")
        self.on_mission_events(events)
        return result

    def check_mission(self, items) -> ms.Refusal | None:
        fence = self.fence
        return ms.check_mission(items, self.home, lambda p: geofence.allows(fence, p),
                                self.scenario_of)  # fmt: skip

    def return_to_launch(self, s: tuple[float, ...]) -> tuple[modes.Vehicle, str | None]:
        """RTL (a command, a mode, a failsafe) to the closest of home and the rally points."""
        return modes.return_to_launch(self.v, s, self.t, self.flight_cfg, self.safe_point(s))

    def outside_fence(self) -> bool:
        """A pre-arm check, as PX4's: outside the geofence with a GF_ACTION other than none."""
        return (self.s is not None and self.failsafe.fence_action != "none"
                and not geofence.allows(self.fence, self.s))  # fmt: skip

    def mission_busy(self) -> str | None:
        """Why the mission may not change now (None: it may)."""
        v = self.v
        if v.armed and v.sub_mode == modes.SUB_MISSION and v.run is not None and v.run.reports:
            return "flying it (hold first)"
        return None

    def set_mission_current(self, seq: int) -> bool:
        """Make item `seq` the current one: flown now in AUTO.MISSION, else when it resumes."""
        items = self.mission.items
        if not 0 <= seq < len(items):
            return False
        v = self.v
        if v.armed and v.sub_mode == modes.SUB_MISSION and self.s is not None:
            self.start_mission(seq)
        else:
            run = v.run if v.run is not None and v.run.items == items else ms.Run(items, self.home)
            self.v = v._replace(run=run._replace(current=seq, phase="fly"))
        self.send_stream(mavlink2.MAVLINK_MSG_ID_MISSION_CURRENT)
        return True

    def on_mission_events(self, events: list[ms.Event]) -> None:
        """MISSION_CURRENT at every change, MISSION_ITEM_REACHED and a STATUSTEXT per item. A paper
        scenario item starts the laws afresh (bumpless on its reference), as `quadlink simulate`
        starts them, so the scenario flies as it does in process."""
        run = self.v.run
        if run is not None and any(e.kind == "current" and run.items[e.seq].command ==
                                   ms.QL_SCENARIO for e in events):  # fmt: skip
            self.c = None
        if run is None or not run.reports:
            return
        for e in events:
            if e.kind == "current":
                self.send_stream(mavlink2.MAVLINK_MSG_ID_MISSION_CURRENT)
            elif e.kind == "reached":
                self.vlink.send(mavlink2.MAVLink_mission_item_reached_message(e.seq))
                off = f", {e.error_m:.2f} m off" if math.isfinite(e.error_m) else ""
                self.statustext(mavlink2.MAV_SEVERITY_INFO, f"mission: item {e.seq} reached{off}")

    def _report(self, refusal: str | None, done: str) -> int:
        if refusal is not None:
            self.statustext(mavlink2.MAV_SEVERITY_WARNING, refusal)
            return mavlink2.MAV_RESULT_DENIED
        self.statustext(mavlink2.MAV_SEVERITY_INFO, done)
        return mavlink2.MAV_RESULT_ACCEPTED

    # ------------------------------------------------------------ telemetry
    def send_autopilot_version(self) -> None:
        """AUTOPILOT_VERSION: the PX4 interface emulated as flight_sw_version, quadlink's own
        version where PX4 puts its vendor version (flight_custom_version bytes 0-2: patch, minor,
        major; QGroundControl shows it), only the capabilities served, uid by instance."""
        major, minor, patch, kind = PX4_VERSION
        sw = major << 24 | minor << 16 | patch << 8 | kind
        q = _version_numbers(VERSION)
        custom = [q[2], q[1], q[0], 0, 0, 0, 0, 0]
        uid = 0x514C_0000_0000_0000 | self.vlink.mav.srcSystem  # "QL", then the system id
        self.vlink.send(mavlink2.MAVLink_autopilot_version_message(
            CAPABILITIES, sw, sw, 0, 0, custom, [0] * 8, [0] * 8, 0, 0, uid, [0] * 18))  # fmt: skip

    def send_available_modes(self, index: int) -> None:
        """AVAILABLE_MODES for mode `index` (1-based), or for every mode (0)."""
        n = len(OFFERED_MODES)
        for i in range(1, n + 1) if index == 0 else (index,):
            name, (main, sub), standard, props = OFFERED_MODES[i - 1]
            self.vlink.send(mavlink_dev.MAVLink_available_modes_message(
                n, i, standard, main << 16 | sub << 24, props, name.encode()))  # fmt: skip

    def send_stream(self, mid: int) -> None:
        v, s, home = self.v, self.s, self.home
        ms_boot = int((time.monotonic() - self.boot) * 1000) & 0xFFFFFFFF
        if mid == 0:
            # As PX4's mavlink_main.cpp (get_mavlink_navigation_mode): the stick modes take
            # manual input (altitude mode without guidance); the others, offboard included, are
            # auto modes.
            manual = v.main_mode in (modes.MAIN_POSCTL, modes.MAIN_ALTCTL)
            base = (
                mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                | mavlink2.MAV_MODE_FLAG_STABILIZE_ENABLED
                | (mavlink2.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED if manual
                   else mavlink2.MAV_MODE_FLAG_AUTO_ENABLED)
                | (0 if v.main_mode == modes.MAIN_ALTCTL else mavlink2.MAV_MODE_FLAG_GUIDED_ENABLED)
                | (mavlink2.MAV_MODE_FLAG_SAFETY_ARMED if v.armed else 0)
            )  # fmt: skip
            self.shown = (v.armed, v.custom_mode)
            self.vlink.send(mavlink2.MAVLink_heartbeat_message(
                mavlink2.MAV_TYPE_QUADROTOR, self.autopilot, base, v.custom_mode,
                mavlink2.MAV_STATE_ACTIVE if v.armed else mavlink2.MAV_STATE_STANDBY,
                3))  # fmt: skip
            return
        if mid == 1:
            sensors = 0x1 | 0x2 | 0x4 | 0x8 | 0x20  # gyro, accel, mag, baro, GPS
            sensors |= mavlink2.MAV_SYS_STATUS_SENSOR_BATTERY
            prearm = mavlink2.MAV_SYS_STATUS_PREARM_CHECK  # MAVSDK's is_armable reads it
            sim_alive = time.monotonic() - self.last_sensor_wall < SIM_ALIVE_S
            armable = (modes.arm(modes.Vehicle(), sim_alive, s)[1] is None and not self.gps_off
                       and not self.outside_fence())  # fmt: skip
            bat = battery.battery_status(self.battery, self.battery_cfg, self.battery_level)
            healthy = sensors & ~(
                mavlink2.MAV_SYS_STATUS_SENSOR_BATTERY
                if self.battery_level >= battery.CHARGE_CRITICAL
                else 0
            )
            if self.gps_off:
                healthy &= ~mavlink2.MAV_SYS_STATUS_SENSOR_GPS
            self.vlink.send(mavlink2.MAVLink_sys_status_message(
                sensors | prearm, sensors | prearm, healthy | (prearm if armable else 0), 0,
                round(self.battery.voltage * 1000.0), bat["current_battery"],
                bat["battery_remaining"], 0, 0, 0, 0, 0, 0))  # fmt: skip
            return
        if mid == mavlink2.MAVLINK_MSG_ID_ODOMETRY:
            if s is not None:  # pose and rates of one instant (MAVSDK's odometry)
                w = to_wire(s, (0.0, 0.0, 0.0), self.laws.p.g)
                self.vlink.send(mavlink2.MAVLink_odometry_message(
                    **codec.odometry(ms_boot * 1000, w)))  # fmt: skip
            return
        if mid == mavlink_dev.MAVLINK_MSG_ID_CURRENT_MODE:
            pair = (v.custom_mode >> 16 & 0xFF, v.custom_mode >> 24 & 0xFF)
            standard = next((m[2] for m in OFFERED_MODES if m[1] == pair), 0)
            self.vlink.send(mavlink_dev.MAVLink_current_mode_message(
                standard, v.custom_mode, v.custom_mode))  # fmt: skip
            return
        if mid == mavlink_dev.MAVLINK_MSG_ID_AVAILABLE_MODES_MONITOR:
            self.vlink.send(mavlink_dev.MAVLink_available_modes_monitor_message(0))  # fixed set
            return
        if mid == mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS:
            if self.battery.voltage > 0.0:  # after the first step
                self.vlink.send(mavlink2.MAVLink_battery_status_message(**battery.battery_status(
                    self.battery, self.battery_cfg, self.battery_level)))  # fmt: skip
            return
        relays = {  # the simulator's receivers, as PX4's sensors would report them
            mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT: (
                self.gps, codec.gps_raw_int, mavlink2.MAVLink_gps_raw_int_message),
            mavlink2.MAVLINK_MSG_ID_HIGHRES_IMU: (
                self.imu, codec.highres_imu, mavlink2.MAVLink_highres_imu_message),
            mavlink2.MAVLINK_MSG_ID_SCALED_IMU: (
                self.imu, partial(codec.scaled_imu, ms_boot), mavlink2.MAVLink_scaled_imu_message),
        }  # fmt: skip
        if mid in relays:
            source, encode, message = relays[mid]
            if source is not None:
                fields = encode(_fields(source))
                if mid == mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT and self.gps_off:
                    fields.update(fix_type=mavlink2.GPS_FIX_TYPE_NO_FIX, satellites_visible=0,
                                  eph=UINT16_MAX, epv=UINT16_MAX)  # fmt: skip
                self.vlink.send(message(**fields))
            return
        if mid == mavlink2.MAVLINK_MSG_ID_MISSION_CURRENT:
            n = len(self.mission.items)
            seq, state, mode = modes.mission_state(v, n)
            self.vlink.send(mavlink2.MAVLink_mission_current_message(seq, n, state, mode))
            return
        if mid == 245:
            self.vlink.send(mavlink2.MAVLink_extended_sys_state_message(
                0, modes.landed_state(v)))  # fmt: skip
            return
        if mid == 242:
            lat, lon = round(home.lat_deg * 1e7), round(home.lon_deg * 1e7)
            self.vlink.send(mavlink2.MAVLink_home_position_message(
                lat, lon, round(home.alt_m * 1000), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                0.0, 0.0, 0.0))  # fmt: skip
            return
        if mid == 85:
            if self.ref is not None and v.armed:
                r = self.ref
                pva = [enu_to_ned((r.x[i], r.y[i], r.z[i])) for i in range(3)]
                self.vlink.send(mavlink2.MAVLink_position_target_local_ned_message(
                    ms_boot, mavlink2.MAV_FRAME_LOCAL_NED, 0x800,  # all but the yaw rate
                    *pva[0], *pva[1], *pva[2], math.pi / 2 - r.psi[0], 0.0))  # fmt: skip
            return
        if mid == 350:
            if self.internals is not None and v.armed:
                data = [*self.internals, *([0.0] * (58 - len(self.internals)))]
                self.vlink.send(mavlink2.MAVLink_debug_float_array_message(
                    round(self.t * 1e6), b"QL_LAWS", 1, data))  # fmt: skip
            return
        if s is None:
            return
        roll, pitch, yaw = euler_to_frd_ned(s[3], s[4], s[5])
        p_ned, v_ned = enu_to_ned((s[0], s[1], s[2])), enu_to_ned((s[6], s[7], s[8]))
        if mid == 30:
            o = flu_to_frd(body_rates(s[3], s[4], s[9], s[10], s[11]))
            self.vlink.send(mavlink2.MAVLink_attitude_message(ms_boot, roll, pitch, yaw, *o))
        elif mid == 31:
            o = flu_to_frd(body_rates(s[3], s[4], s[9], s[10], s[11]))
            q = quaternion_from_euler(roll, pitch, yaw)
            self.vlink.send(mavlink2.MAVLink_attitude_quaternion_message(
                ms_boot, *q, *o, [0.0] * 4))  # fmt: skip
        elif mid == 74:
            alt = self.home.alt_m + s[2]
            hdg = round(math.degrees(yaw)) % 360
            speed = math.hypot(s[6], s[7])
            throttle = round(100.0 * sum(self.last_u) / 4.0)
            self.vlink.send(mavlink2.MAVLink_vfr_hud_message(
                speed, speed, hdg, throttle, alt, s[8]))  # fmt: skip
        elif mid == 32:
            self.vlink.send(mavlink2.MAVLink_local_position_ned_message(ms_boot, *p_ned, *v_ned))
        elif mid == 33:
            lat, lon, alt = ned_to_geodetic(p_ned, home)
            hdg = round(math.degrees(yaw) % 360.0 * 100) % 36000
            cm = [max(-32768, min(32767, round(c * 100))) for c in v_ned]
            self.vlink.send(mavlink2.MAVLink_global_position_int_message(
                ms_boot, round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
                round(-p_ned[2] * 1000), *cm, hdg))  # fmt: skip

    def telemetry(self) -> float:
        """Send what is due; seconds until the next is due."""
        now = time.monotonic()
        wait = 0.05
        if (self.v.armed, self.v.custom_mode) != self.shown and self.intervals.get(0, -1) >= 0:
            self.send_stream(0)  # a change of state is shown at once, as well as every second
        for mid, interval in self.intervals.items():
            if interval < 0:
                continue
            if now >= self.next_due[mid]:
                self.send_stream(mid)
                # On schedule, so a late wake-up does not lower the rate; a stall is not
                # made up for with a burst.
                due = self.next_due[mid] + interval
                self.next_due[mid] = due if due > now else now + interval
            wait = min(wait, self.next_due[mid] - now)
        return max(0.0, wait)

    # ------------------------------------------------------------ loop
    def run(self, stop: Callable[[], bool],
            reconnect: Callable[[], HilLink | None] | None = None) -> None:  # fmt: skip
        """Until stop(): serve both links. When the simulator goes, say so loudly, keep serving
        ground stations, and reconnect (reconnect() tries once) when it is back."""
        self.greet_simulator()
        major, minor, patch, _ = PX4_VERSION
        identity = f"PX4 {major}.{minor}.{patch} interface" if self.autopilot == \
            mavlink2.MAV_AUTOPILOT_PX4 else "generic autopilot"  # fmt: skip
        self.statustext(mavlink2.MAV_SEVERITY_INFO, f"quadlink {VERSION}: {identity}, simulated")
        next_try = 0.0
        while not stop():
            wait = self.telemetry()
            self.mission.poll()
            if self.sensor_t is not None:  # sensors waiting for their state
                wait = min(wait, STATE_WAIT_S)
            watch = [self.vlink] + ([self.hil.sock] if self.hil is not None else [])
            ready = self.poller.wait(watch, wait)
            if (self.hil is not None and self.sensor_t is not None and self.hil.sock not in ready
                    and time.monotonic() - self.last_sensor_wall >= STATE_WAIT_S):  # fmt: skip
                try:
                    self.answer(self.sensor_t, self.last_u, self.v.armed)  # no state came: hold
                except (ConnectionError, OSError) as e:
                    self.simulator_lost(str(e))
                self.sensor_t = None
            if self.vlink in ready:
                self.on_gcs(self.vlink.recv())
            if self.hil is not None and self.hil.sock in ready:
                try:
                    msgs = self.hil.read()
                    self.heard_sim_wall = time.monotonic()
                    if msgs:
                        self.on_hil(msgs)
                except (ConnectionError, OSError) as e:
                    self.simulator_lost(str(e))
            elif self.hil is not None and time.monotonic() - self.heard_sim_wall > SIM_SILENT_S:
                self.simulator_lost(f"nothing from the simulator for {SIM_SILENT_S:g} s")
            if self.hil is None and reconnect is not None and time.monotonic() >= next_try:
                next_try = time.monotonic() + 1.0
                link = reconnect()
                if link is not None:
                    self.hil = link
                    self.greet_simulator()

    def greet_simulator(self) -> None:
        """What PX4 sends a simulator on connecting: one HEARTBEAT, the state it wants. A
        simulator that resets the connection as it is made (one shutting down still accepts)
        is dropped, and the loop tries again."""
        if self.hil is None:
            return
        self.heard_sim_wall, self.sim_heard = time.monotonic(), False
        try:
            self.hil.send(mavlink2.MAVLink_heartbeat_message(
                mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_GENERIC, 0, 0,
                mavlink2.MAV_STATE_STANDBY, 3))  # fmt: skip
            for msg in state_requests(self.source.msg_id, self.dt_us):
                self.hil.send(msg)
        except (ConnectionError, OSError) as e:
            self.simulator_lost(str(e))

    def simulator_lost(self, why: str) -> None:
        """The motors can do nothing useful without the simulator: disarm, tell everyone (once
        an outage: a new connection that never carried sensors is dropped quietly)."""
        if self.hil is not None:
            self.hil.close()
        self.hil = None
        if not self.sim_heard:
            log.info("simulator connection dropped before it carried sensors: %s", why)
            return
        self.sim_heard, self.sim_lost = False, True
        log.error("simulator link lost: %s", why)
        self.sensor_t, self.s, self.c = None, None, None
        self.v = modes.Vehicle()  # the simulator starts a fresh flight when it returns
        self.statustext(mavlink2.MAV_SEVERITY_CRITICAL, "simulator link lost: disarmed, waiting")
