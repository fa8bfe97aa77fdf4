"""The vehicle's telemetry: one table of streams, each an encoder of one state snapshot. I/O
shell (pymavlink messages; no socket).

As PX4's mavlink module keeps one class per stream (src/modules/mavlink/streams/), each
message the vehicle sends by itself is one row here: its name, its default interval [s] (-1:
only on request) and the function that encodes it from a Snapshot (None: nothing to send yet).
The vehicle answers REQUEST_MESSAGE, SET_MESSAGE_INTERVAL and GET_MESSAGE_INTERVAL from this
table. Telemetry runs on wall time (time_boot_ms from the process's start), so a ground
station sees the vehicle whatever the simulator's pace.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from typing import Any, NamedTuple

from pymavlink.dialects.v20 import common as mavlink2
from pymavlink.dialects.v20 import development as mavlink_dev  # the standard-modes protocol

from quadlink.common import mavlink_codec as codec
from quadlink.common.flight_modes import MODES
from quadlink.common.frames import (
    Home,
    body_rates,
    enu_to_ned,
    euler_to_frd_ned,
    flu_to_frd,
    ned_to_geodetic,
    quaternion_from_euler,
    to_wire,
)
from quadlink.common.version import VERSION
from quadlink.controller import battery, failures, modes
from quadlink.controller.params import BatteryConfig
from quadlink.controller.references import Ref

UINT16_MAX = 65535
# The PX4 interface emulated (AUTOPILOT_VERSION.flight_sw_version: major, minor, patch, type).
# DEV type: QGroundControl warns about an OFFICIAL release older than the latest stable.
PX4_VERSION = (1, 15, 0, mavlink2.FIRMWARE_VERSION_TYPE_DEV)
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


class Snapshot(NamedTuple):
    """What any stream reports, of one instant."""

    v: modes.Vehicle
    s: tuple[float, ...] | None  # the latest state, the paper's frame
    t: float  # its sim time [s]
    ms_boot: int  # wall time since the process started [ms], wrapped to 32 bits
    home: Home
    autopilot: int  # MAV_AUTOPILOT of the HEARTBEAT
    armable: bool  # the pre-arm checks pass (controller.commander.arming_refusal)
    battery: battery.Battery
    battery_cfg: BatteryConfig
    battery_level: int  # the worst charge level reached (battery.CHARGE_*)
    failures: failures.Failures  # what is injected (controller.failures)
    imu: Any  # the simulator's last HIL_SENSOR (None before the first)
    gps: Any  # its last HIL_GPS
    mission_count: int
    ref: Ref | None  # what the laws tracked in the last period
    internals: tuple[tuple[str, float], ...]  # the law's internals by name, last period
    debug: tuple[float, ...] | None  # the rest of QL_LAWS (codec.DEBUG_FIELDS[5:])
    last_u: tuple[float, ...]  # the last motor commands, 0..1
    g: float  # m/s^2


def heartbeat(x: Snapshot) -> Any:
    """The mode's flags as PX4 sets them (quadlink.common.flight_modes: manual or auto input,
    guided), custom mode enabled, armed or not."""
    v, mode = x.v, x.v.mode
    manual = mode is not None and mode.manual
    base = (mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink2.MAV_MODE_FLAG_STABILIZE_ENABLED
            | (mavlink2.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED if manual
               else mavlink2.MAV_MODE_FLAG_AUTO_ENABLED)
            | (mavlink2.MAV_MODE_FLAG_GUIDED_ENABLED if mode is None or mode.guided else 0)
            | (mavlink2.MAV_MODE_FLAG_SAFETY_ARMED if v.armed else 0))  # fmt: skip
    return mavlink2.MAVLink_heartbeat_message(
        mavlink2.MAV_TYPE_QUADROTOR, x.autopilot, base, v.custom_mode,
        mavlink2.MAV_STATE_ACTIVE if v.armed else mavlink2.MAV_STATE_STANDBY, 3)  # fmt: skip


SENSORS = (  # gyro, accelerometer, magnetometer, barometer, GPS, battery
    mavlink2.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink2.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink2.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mavlink2.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink2.MAV_SYS_STATUS_SENSOR_GPS
    | mavlink2.MAV_SYS_STATUS_SENSOR_BATTERY
)


# SYS_STATUS's bit of each sensor controller.failures can fail
SENSOR_BITS = {failures.GYRO: mavlink2.MAV_SYS_STATUS_SENSOR_3D_GYRO,
               failures.ACCEL: mavlink2.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
               failures.MAG: mavlink2.MAV_SYS_STATUS_SENSOR_3D_MAG,
               failures.BARO: mavlink2.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE}  # fmt: skip


def sys_status(x: Snapshot) -> Any:
    """Sensors present, enabled and healthy (the battery unhealthy from critical on, the GPS
    while it is failed, a sensor while it delivers nothing), PREARM_CHECK healthy when the
    vehicle may arm (MAVSDK's is_armable)."""
    prearm = mavlink2.MAV_SYS_STATUS_PREARM_CHECK
    healthy = SENSORS
    if x.battery_level >= battery.CHARGE_CRITICAL or x.failures.battery_empty:
        healthy &= ~mavlink2.MAV_SYS_STATUS_SENSOR_BATTERY
    if x.failures.gps_off:
        healthy &= ~mavlink2.MAV_SYS_STATUS_SENSOR_GPS
    for unit, bit in SENSOR_BITS.items():
        if not failures.healthy(x.failures, unit):
            healthy &= ~bit
    bat = battery.battery_status(x.battery, x.battery_cfg, x.battery_level)
    return mavlink2.MAVLink_sys_status_message(
        SENSORS | prearm, SENSORS | prearm, healthy | (prearm if x.armable else 0), 0,
        round(x.battery.voltage * 1000.0), bat["current_battery"], bat["battery_remaining"],
        0, 0, 0, 0, 0, 0)  # fmt: skip


def odometry(x: Snapshot) -> Any:
    """Pose and rates of one instant (MAVSDK's odometry)."""
    if x.s is None:
        return None
    w = to_wire(x.s, (0.0, 0.0, 0.0), x.g)
    return mavlink2.MAVLink_odometry_message(**codec.odometry(x.ms_boot * 1000, w))


def current_mode(x: Snapshot) -> Any:
    mode = x.v.mode
    standard = mode.standard if mode is not None else 0
    return mavlink_dev.MAVLink_current_mode_message(standard, x.v.custom_mode, x.v.custom_mode)


def battery_status(x: Snapshot) -> Any:
    if x.battery.voltage <= 0.0:  # before the first step
        return None
    return mavlink2.MAVLink_battery_status_message(
        **battery.battery_status(x.battery, x.battery_cfg, x.battery_level))  # fmt: skip


def _fields(m: Any) -> dict:
    return {k: getattr(m, k) for k in m.fieldnames}


def gps_raw_int(x: Snapshot) -> Any:
    """The simulator's receiver as PX4's GPS driver reports it; no fix while it is failed."""
    if x.gps is None:
        return None
    fields = codec.gps_raw_int(_fields(x.gps))
    if x.failures.gps_off:
        fields.update(fix_type=mavlink2.GPS_FIX_TYPE_NO_FIX, satellites_visible=0,
                      eph=UINT16_MAX, epv=UINT16_MAX)  # fmt: skip
    return mavlink2.MAVLink_gps_raw_int_message(**fields)


def highres_imu(x: Snapshot) -> Any:
    return None if x.imu is None else mavlink2.MAVLink_highres_imu_message(
        **codec.highres_imu(_fields(x.imu)))  # fmt: skip


def scaled_imu(x: Snapshot) -> Any:
    return None if x.imu is None else mavlink2.MAVLink_scaled_imu_message(
        **codec.scaled_imu(x.ms_boot, _fields(x.imu)))  # fmt: skip


def mission_current(x: Snapshot) -> Any:
    seq, state, mode = modes.mission_state(x.v, x.mission_count)
    return mavlink2.MAVLink_mission_current_message(seq, x.mission_count, state, mode)


def home_position(x: Snapshot) -> Any:
    h = x.home
    return mavlink2.MAVLink_home_position_message(
        round(h.lat_deg * 1e7), round(h.lon_deg * 1e7), round(h.alt_m * 1000), 0.0, 0.0, 0.0,
        [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0)  # fmt: skip


def position_target(x: Snapshot) -> Any:
    """What the laws track, armed: position, velocity, acceleration and yaw (no yaw rate)."""
    if x.ref is None or not x.v.armed:
        return None
    r = x.ref
    pva = [enu_to_ned((r.x[i], r.y[i], r.z[i])) for i in range(3)]
    return mavlink2.MAVLink_position_target_local_ned_message(
        x.ms_boot, mavlink2.MAV_FRAME_LOCAL_NED,
        mavlink2.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE, *pva[0], *pva[1], *pva[2],
        math.pi / 2 - r.psi[0], 0.0)  # fmt: skip


def laws(x: Snapshot) -> Any:
    """Armed: a NAMED_VALUE_FLOAT per internal of the law (its name, time_boot_ms the sim
    instant), then DEBUG_FLOAT_ARRAY "QL_LAWS" (array 1, codec.DEBUG_FIELDS: its slots 0-4 the
    law's first five internals, zero where it has fewer; the hybrid laws' sigma1..xi2). The
    named values only where QL_LAWS's slots do not already say it: a law whose internals are
    DEBUG_FIELDS' own names (the hybrid laws) or that has none (the PID) sends QL_LAWS alone,
    which a monitor asking it at 250 Hz then gets without five more messages a period."""
    if x.debug is None or not x.v.armed:
        return None
    ms = round(x.t * 1e3) & 0xFFFFFFFF
    names = tuple(name for name, _ in x.internals)
    out = ([] if names == codec.DEBUG_FIELDS[:len(names)] else
           [mavlink2.MAVLink_named_value_float_message(ms, name.encode(), value)
            for name, value in x.internals])  # fmt: skip
    first = [v for _, v in x.internals[:5]]
    data = [*first, *([0.0] * (5 - len(first))), *x.debug]
    data += [0.0] * (58 - len(data))
    out.append(mavlink2.MAVLink_debug_float_array_message(round(x.t * 1e6), b"QL_LAWS", 1, data))
    return out


def _pose(x: Snapshot) -> tuple[tuple[float, float, float], tuple[float, ...], tuple[float, ...]]:
    """(roll, pitch, yaw) FRD to NED, the position and velocity NED, of a state."""
    s = x.s
    assert s is not None
    return (euler_to_frd_ned(s[3], s[4], s[5]), enu_to_ned((s[0], s[1], s[2])),
            enu_to_ned((s[6], s[7], s[8])))  # fmt: skip


def _rates(s: tuple[float, ...]) -> tuple[float, float, float]:
    return flu_to_frd(body_rates(s[3], s[4], s[9], s[10], s[11]))


def _needs_state(encode: Callable[[Snapshot], Any]) -> Callable[[Snapshot], Any]:
    return lambda x: None if x.s is None else encode(x)


@_needs_state
def attitude(x: Snapshot) -> Any:
    return mavlink2.MAVLink_attitude_message(x.ms_boot, *_pose(x)[0], *_rates(x.s))


@_needs_state
def attitude_quaternion(x: Snapshot) -> Any:
    q = quaternion_from_euler(*_pose(x)[0])
    return mavlink2.MAVLink_attitude_quaternion_message(x.ms_boot, *q, *_rates(x.s), [0.0] * 4)


@_needs_state
def vfr_hud(x: Snapshot) -> Any:
    s, yaw = x.s, _pose(x)[0][2]
    speed = math.hypot(s[6], s[7])
    throttle = round(100.0 * sum(x.last_u) / 4.0)
    return mavlink2.MAVLink_vfr_hud_message(speed, speed, round(math.degrees(yaw)) % 360,
                                           throttle, x.home.alt_m + s[2], s[8])  # fmt: skip


@_needs_state
def local_position(x: Snapshot) -> Any:
    _, p_ned, v_ned = _pose(x)
    return mavlink2.MAVLink_local_position_ned_message(x.ms_boot, *p_ned, *v_ned)


@_needs_state
def global_position(x: Snapshot) -> Any:
    (_, _, yaw), p_ned, v_ned = _pose(x)
    lat, lon, alt = ned_to_geodetic(p_ned, x.home)
    hdg = round(math.degrees(yaw) % 360.0 * 100) % 36000
    cm = [max(-32768, min(32767, round(c * 100))) for c in v_ned]
    return mavlink2.MAVLink_global_position_int_message(
        x.ms_boot, round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
        round(-p_ned[2] * 1000), *cm, hdg)  # fmt: skip


class Stream(NamedTuple):
    name: str
    interval_s: float  # the default; -1: only on request
    encode: Callable[[Snapshot], Any]


def _table(*rows: tuple[str, float, Callable[[Snapshot], Any]]) -> dict[int, Stream]:
    # development.xml includes common.xml: every id is there
    return {getattr(mavlink_dev, f"MAVLINK_MSG_ID_{name}"): Stream(name, iv, encode)
            for name, iv, encode in rows}  # fmt: skip


STREAMS = _table(
    ("HEARTBEAT", 1.0, heartbeat),
    ("SYS_STATUS", 1.0, sys_status),
    ("ATTITUDE", 0.05, attitude),
    ("ATTITUDE_QUATERNION", 0.05, attitude_quaternion),
    ("VFR_HUD", 0.25, vfr_hud),
    ("POSITION_TARGET_LOCAL_NED", 0.1, position_target),
    ("LOCAL_POSITION_NED", 0.1, local_position),
    ("GLOBAL_POSITION_INT", 0.1, global_position),
    ("EXTENDED_SYS_STATE", 1.0,
     lambda x: mavlink2.MAVLink_extended_sys_state_message(0, modes.landed_state(x.v))),
    ("HOME_POSITION", 2.0, home_position),
    ("MISSION_CURRENT", 1.0, mission_current),
    ("DEBUG_FLOAT_ARRAY", 0.1, laws),
    ("GPS_RAW_INT", 1.0, gps_raw_int),
    ("BATTERY_STATUS", 1.0, battery_status),
    ("HIGHRES_IMU", -1.0, highres_imu),
    ("SCALED_IMU", -1.0, scaled_imu),
    ("ODOMETRY", -1.0, odometry),
    ("CURRENT_MODE", 1.0, current_mode),  # development.xml's standard-modes protocol
    ("AVAILABLE_MODES_MONITOR", 5.0,  # the set of modes never changes: sequence 0
     lambda x: mavlink_dev.MAVLink_available_modes_monitor_message(0)),
)  # fmt: skip
# Sent on request only, not streams: REQUEST_MESSAGE's other answers.
ON_REQUEST = (mavlink2.MAVLINK_MSG_ID_HOME_POSITION, mavlink_dev.MAVLINK_MSG_ID_CURRENT_MODE)


def version_numbers(text: str) -> tuple[int, int, int]:
    """(major, minor, patch) of a version string such as 0.1.0 or 0.1.0.dev3 (0 where absent)."""
    nums = []
    for part in text.split(".")[:3]:
        digits = "".join(itertools.takewhile(str.isdigit, part))
        nums.append(min(255, int(digits)) if digits else 0)
    return (*nums, 0, 0, 0)[:3]  # type: ignore[return-value]


def autopilot_version(sysid: int) -> Any:
    """AUTOPILOT_VERSION: the PX4 interface emulated as flight_sw_version, quadlink's own
    version where PX4 puts its vendor version (flight_custom_version bytes 0-2: patch, minor,
    major; QGroundControl shows it), only the capabilities served, uid by system id."""
    major, minor, patch, kind = PX4_VERSION
    sw = major << 24 | minor << 16 | patch << 8 | kind
    q = version_numbers(VERSION)
    custom = [q[2], q[1], q[0], 0, 0, 0, 0, 0]
    uid = 0x514C_0000_0000_0000 | sysid  # "QL", then the system id
    return mavlink2.MAVLink_autopilot_version_message(
        CAPABILITIES, sw, sw, 0, 0, custom, [0] * 8, [0] * 8, 0, 0, uid, [0] * 18)  # fmt: skip


def available_modes(index: int) -> list[Any]:
    """AVAILABLE_MODES for mode `index` (1-based, in flight_modes.MODES' order), or for every
    mode (0)."""
    n = len(MODES)
    out = []
    for i in range(1, n + 1) if index == 0 else (index,):
        m = MODES[i - 1]
        props = 0 if m.selectable else mavlink_dev.MAV_MODE_PROPERTY_NOT_USER_SELECTABLE
        out.append(mavlink_dev.MAVLink_available_modes_message(
            n, i, m.standard, m.custom_mode, props, m.label.encode()))  # fmt: skip
    return out


class Schedule:
    """When each stream is next due [s, a monotonic clock], at its interval: its default, or
    what SET_MESSAGE_INTERVAL set (-1 stopped)."""

    def __init__(self) -> None:
        self.intervals = {mid: st.interval_s for mid, st in STREAMS.items()}
        self.next_due = dict.fromkeys(STREAMS, 0.0)

    def set(self, mid: int, interval_us: float) -> None:
        """SET_MESSAGE_INTERVAL's param2: -1 stops, 0 restores the default, else [us]."""
        default = STREAMS[mid].interval_s
        self.intervals[mid] = default if interval_us == 0 else (
            -1.0 if interval_us < 0 else interval_us * 1e-6)  # fmt: skip
        self.next_due[mid] = 0.0

    def due(self, now: float) -> tuple[list[int], float]:
        """The streams due now, in the table's order, and the seconds until the next one (at
        most 0.05). Each moves on by its interval from when it was due, so a late wake-up does
        not lower the rate; a stall is not made up for with a burst."""
        due, wait = [], 0.05
        for mid, interval in self.intervals.items():
            if interval < 0:
                continue
            if now >= self.next_due[mid]:
                due.append(mid)
                after = self.next_due[mid] + interval
                self.next_due[mid] = after if after > now else now + interval
            wait = min(wait, self.next_due[mid] - now)
        return due, max(0.0, wait)
