"""The vehicle as PX4 presents itself (issue 11): sitl and controller processes, a pymavlink
ground station on 127.0.0.1 sending what QGroundControl's PX4 plugin sends (read from its
source: SET_MODE messages, NAV_TAKEOFF before arming, DO_REPOSITION for pause and altitude),
each checked by what the vehicle then did."""

from __future__ import annotations

import contextlib
import math
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from quadlink.common.version import VERSION
from tests.vehicle_stack import Gcs, vehicle_stack

HOME_ALT_M = 488.0
AUTO, LOITER, LAND, RTL = 4, 3, 6, 5


def custom(main: int, sub: int = 0) -> int:
    return main << 16 | sub << 24


def set_mode(gcs: Gcs, main: int, sub: int = 0) -> None:
    """QGroundControl's mode change: the SET_MODE message, no ACK; it checks the HEARTBEAT."""
    gcs.send(mavlink2.MAVLink_set_mode_message(1, 1, custom(main, sub)))


def rel_alt(gcs: Gcs, where=lambda m: True, timeout_s: float = 10.0) -> float:
    return gcs.next("GLOBAL_POSITION_INT", timeout_s, where).relative_alt * 1e-3


def test_the_vehicle_says_it_is_a_px4_of_a_stated_version_and_quadlink(stack):
    gcs = stack
    boot = gcs.next("STATUSTEXT", where=lambda m: m.text.startswith("quadlink"))
    assert VERSION in boot.text and "PX4 1.15.0 interface" in boot.text
    hb = gcs.next("HEARTBEAT")
    assert (hb.type, hb.autopilot) == (mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_PX4)
    assert hb.base_mode & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert gcs.command(512, 148.0).result == 0  # REQUEST_MESSAGE AUTOPILOT_VERSION
    v = gcs.next("AUTOPILOT_VERSION")
    sw = v.flight_sw_version
    assert (sw >> 24, sw >> 16 & 0xFF, sw >> 8 & 0xFF) >= (1, 4, 1)  # QGC warns below 1.4.1
    assert sw & 0xFF == mavlink2.FIRMWARE_VERSION_TYPE_DEV  # not "older than latest stable"
    vendor = ".".join(str(b) for b in reversed(v.flight_custom_version[:3]))
    assert VERSION.startswith(vendor)  # quadlink's own version, where PX4 puts its vendor's
    # What QGC asks of every vehicle and does without: refused at once, not left to time out.
    assert gcs.command(512, 397.0).result == mavlink2.MAV_RESULT_UNSUPPORTED  # COMPONENT_METADATA


def test_qgc_walks_the_available_modes_and_current_mode_follows_the_heartbeat(stack):
    """The standard-modes protocol as QGroundControl's StandardModes uses it: REQUEST_MESSAGE
    AVAILABLE_MODES for index 1, 2, ... until mode_index reaches number_modes; for PX4 the list
    replaces QGC's own table, so it must hold every mode the vehicle flies and no other, with
    PX4's custom_mode values. CURRENT_MODE says the HEARTBEAT's mode."""
    # PX4's (main, sub) of every mode the vehicle flies (px4_custom_mode.h): position,
    # altitude, hold, mission, return, land, takeoff, follow me, offboard, orbit.
    flown = {(3, 0), (2, 0), (4, 3), (4, 4), (4, 5), (4, 6), (4, 2), (4, 8), (6, 0), (3, 1)}
    gcs = stack
    gcs.next("HEARTBEAT")
    modes, index = {}, 1
    while True:
        assert gcs.command(512, 435.0, float(index)).result == 0
        m = gcs.next("AVAILABLE_MODES", 2.0, lambda m, i=index: m.mode_index == i)
        modes[(m.custom_mode >> 16 & 0xFF, m.custom_mode >> 24 & 0xFF)] = (
            m.mode_name, m.standard_mode, m.properties)  # fmt: skip
        if m.mode_index >= m.number_modes:
            break
        index += 1
    assert set(modes) == flown  # every mode the vehicle flies, and only those
    assert modes[(3, 0)][1] == 1 and modes[(4, 5)][1] == 5 and modes[(4, 4)][1] == 6  # standard
    assert modes[(3, 1)][2] == 2  # Orbit: not user selectable (QGC has its own button)
    assert all(props == 0 for pair, (_, _, props) in modes.items() if pair != (3, 1))
    assert gcs.command(512, 435.0, 99.0).result == mavlink2.MAV_RESULT_DENIED
    assert gcs.command(512, 436.0).result == 0
    current = gcs.next("CURRENT_MODE", 2.0)
    assert current.custom_mode == gcs.next("HEARTBEAT").custom_mode == custom(AUTO, LOITER)
    assert current.standard_mode == 0  # Hold has no standard mode
    gcs.next("AVAILABLE_MODES_MONITOR", 10.0)


def test_qgc_takes_off_before_arming_changes_altitude_pauses_and_lands_by_set_mode(stack):
    gcs = stack
    gcs.next("LOCAL_POSITION_NED")
    # QGC's take-off: NAV_TAKEOFF p1 -1, p7 AMSL = current + 3 m, then ARM on ACCEPTED.
    ack = gcs.command(22, -1.0, 0.0, 0.0, math.nan, math.nan, math.nan, HOME_ALT_M + 3.0)
    assert ack.result == 0
    gcs.next("HEARTBEAT", 2.0, lambda m: m.custom_mode == custom(AUTO, 2))  # TAKEOFF, disarmed
    assert gcs.command(400, 1.0).result == 0
    assert rel_alt(gcs, lambda m: m.relative_alt > 2900, 30.0) < 3.2
    gcs.next("HEARTBEAT", 15.0, lambda m: m.custom_mode == custom(AUTO, LOITER))  # then holds
    # Change altitude: pause (DO_REPOSITION p1 -1, p2 CHANGE_MODE, the rest NaN), then the new
    # altitude AMSL with NaN latitude and longitude.
    nan = math.nan
    assert gcs.command(192, -1.0, 1.0, 0.0, nan, nan, nan, nan).result == 0
    assert gcs.command(192, -1.0, 1.0, 0.0, nan, nan, nan, HOME_ALT_M + 5.0).result == 0
    assert rel_alt(gcs, lambda m: m.relative_alt > 4900, 30.0) < 5.2
    pos = gcs.next("LOCAL_POSITION_NED")
    assert math.hypot(pos.x, pos.y) < 0.3  # straight up: no latitude or longitude taken as 0
    # Land by SET_MODE (QGC's Land button): the HEARTBEAT shows it within QGC's 1.3 s.
    set_mode(gcs, AUTO, LAND)
    gcs.next("HEARTBEAT", 1.3, lambda m: m.custom_mode == custom(AUTO, LAND))
    gcs.next("HEARTBEAT", 60.0, lambda m: not m.base_mode & 128)  # landed and disarmed
    assert abs(rel_alt(gcs)) < 0.1


def test_set_mode_hold_and_return_are_flown(stack):
    gcs = stack
    gcs.next("LOCAL_POSITION_NED")
    assert gcs.command(400, 1.0).result == 0
    assert gcs.command(22).result == 0  # every parameter NaN: MIS_TAKEOFF_ALT (2.5 m)
    gcs.next("LOCAL_POSITION_NED", 30.0, lambda m: m.z < -2.3)
    nan = math.nan  # go to 4 m north, 3 m east (QGC: COMMAND_LONG when asked so, degrees)
    lat, lon = 47.397742 + math.degrees(4.0 / 6378137.0), 8.545594 + math.degrees(
        3.0 / (6378137.0 * math.cos(math.radians(47.397742))))  # fmt: skip
    assert gcs.command(192, -1.0, 1.0, 0.0, nan, lat, lon, HOME_ALT_M + 2.5).result == 0
    gcs.next("LOCAL_POSITION_NED", 30.0, lambda m: math.hypot(m.x - 4.0, m.y - 3.0) < 0.3)
    set_mode(gcs, AUTO, RTL)
    gcs.next("HEARTBEAT", 1.3, lambda m: m.custom_mode == custom(AUTO, RTL))
    gcs.next("HEARTBEAT", 60.0, lambda m: not m.base_mode & 128)
    pos = gcs.next("LOCAL_POSITION_NED")
    assert math.hypot(pos.x, pos.y) < 0.3 and abs(pos.z) < 0.1  # home


def test_an_unknown_parameter_gets_param_error_and_the_take_off_altitude_is_a_parameter(stack):
    gcs = stack
    gcs.next("HEARTBEAT")
    gcs.send(mavlink2.MAVLink_param_request_read_message(1, 1, b"NO_SUCH_PARAM", -1))
    err = gcs.next("PARAM_ERROR", 2.0)
    assert err.param_id == "NO_SUCH_PARAM" and err.error == mavlink2.MAV_PARAM_ERROR_DOES_NOT_EXIST
    assert (err.target_system, err.target_component) == (255, 190)
    assert gcs.param_set("MIS_TAKEOFF_ALT", 4.0).param_value == 4.0
    gcs.next("LOCAL_POSITION_NED")
    assert gcs.command(400, 1.0).result == 0
    assert gcs.command(22).result == 0
    assert rel_alt(gcs, lambda m: m.relative_alt > 3900, 30.0) < 4.2


def test_armed_on_the_ground_without_a_take_off_disarms(stack):
    """COM_DISARM_PRFLT counts simulated seconds, as PX4's does in lockstep SITL (this stack
    runs faster than real time, so the armed HEARTBEAT may never be seen: the ACK says it)."""
    gcs = stack
    gcs.next("HEARTBEAT")
    assert gcs.param_set("COM_DISARM_PRFLT", 3.0).param_value == 3.0
    gcs.next("LOCAL_POSITION_NED")
    assert gcs.command(400, 1.0).result == 0
    text = gcs.next("STATUSTEXT", 10.0, lambda m: "no take-off" in m.text)
    assert "within 3 s" in text.text
    gcs.next("HEARTBEAT", 2.0, lambda m: not m.base_mode & 128)


def test_land_and_every_mode_change_during_offboard_are_flown(stack):
    """The safety defect: NAV_LAND in OFFBOARD was ACKed while the setpoints, still streaming,
    kept flying the vehicle. Each mode change out of OFFBOARD must be flown, while the ground
    station goes on streaming setpoints 3 m higher (as MAVSDK's Offboard does at 20 Hz)."""
    gcs = stack
    gcs.next("LOCAL_POSITION_NED")

    def setpoint(up_m: float) -> None:
        gcs.send(mavlink2.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, 1, 0xDF8, 0.0, 0.0, -up_m, 0, 0, 0, 0, 0, 0, 0.0, 0.0))  # fmt: skip

    def streaming(what: str, ok, up_m: float, timeout_s: float = 40.0):
        """The first `what` for which ok() holds, sending a setpoint up_m up every 50 ms."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            setpoint(up_m)
            with contextlib.suppress(TimeoutError):
                m = gcs.next(what, 0.05)
                if ok(m):
                    return m
        raise TimeoutError(what)

    hold_until = []
    cases = [
        ("hold", lambda: set_mode(gcs, AUTO, LOITER),
         lambda m: hold_until and time.monotonic() > hold_until[0]),
        ("land", lambda: gcs.command(21), lambda m: m.relative_alt < 100),
        ("return", lambda: set_mode(gcs, AUTO, RTL), lambda m: m.relative_alt < 100),
    ]  # fmt: skip
    for name, command, done in cases:
        if gcs.next("HEARTBEAT").base_mode & 128 == 0:  # on the ground: up again
            assert gcs.command(400, 1.0).result == 0
            assert gcs.command(22).result == 0
            gcs.next("LOCAL_POSITION_NED", 30.0, lambda m: m.z < -2.3)
        setpoint(3.0)
        assert gcs.command(176, 1.0, 6.0, 0.0).result == 0  # OFFBOARD
        streaming("HEARTBEAT", lambda m: m.custom_mode == custom(6), 3.0)
        command()  # from now on the setpoints say 6 m up
        streaming("HEARTBEAT", lambda m: m.custom_mode != custom(6), 6.0)
        hold_until[:] = [time.monotonic() + 3.0]
        highest = 0.0

        def flown(m, done=done):
            nonlocal highest
            highest = max(highest, m.relative_alt * 1e-3)
            return done(m)

        streaming("GLOBAL_POSITION_INT", flown, 6.0)
        assert highest < 3.6, (name, highest)  # never followed the setpoints up to 6 m
        if name != "hold":
            gcs.next("HEARTBEAT", 20.0, lambda m: not m.base_mode & 128)  # landed, disarmed


def test_the_generic_identity_is_a_switch_away(tmp_path):
    with vehicle_stack(tmp_path, config='[vehicle]\nautopilot = "generic"\n') as gcs:
        boot = gcs.next("STATUSTEXT", where=lambda m: m.text.startswith("quadlink"))
        assert "generic autopilot" in boot.text
        hb = gcs.next("HEARTBEAT")
        assert hb.autopilot == mavlink2.MAV_AUTOPILOT_GENERIC


def test_qgc_orbit_is_flown_and_reported_as_px4_reports_it(stack):
    """QGroundControl's orbit: DO_ORBIT as COMMAND_INT, frame GLOBAL, radius, NaN speed, yaw
    UNCHANGED, the centre and its AMSL altitude; a hold ends it."""
    gcs = stack
    gcs.next("LOCAL_POSITION_NED")
    assert gcs.command(400, 1.0).result == 0
    assert gcs.command(22).result == 0
    start = gcs.next("LOCAL_POSITION_NED", 30.0, lambda m: m.z < -2.3)
    yaw0 = gcs.next("ATTITUDE").yaw
    lat, lon = 47.397742, 8.545594  # home: the centre, 4 m away once the vehicle is on it
    gcs.send(mavlink2.MAVLink_command_int_message(
        1, 1, mavlink2.MAV_FRAME_GLOBAL, mavlink2.MAV_CMD_DO_ORBIT, 0, 0, 4.0, math.nan, 5.0,
        math.nan, round(lat * 1e7), round(lon * 1e7), HOME_ALT_M + 3.0))  # fmt: skip
    assert gcs.next("COMMAND_ACK", 2.0, lambda m: m.command == 34).result == 0
    gcs.next("HEARTBEAT", 1.3, lambda m: m.custom_mode == custom(3, 1))  # POSCTL.ORBIT
    on = gcs.next(
        "LOCAL_POSITION_NED",
        40.0,
        lambda m: math.hypot(m.vx, m.vy) > 0.9 and abs(math.hypot(m.x, m.y) - 4) < 0.1,
    )
    # 1 m/s, the default speed, within the hybrid-bl laws' ripple (+-0.26 m/s measured about a
    # moving reference; 1.1003 m/s seen once on CI)
    assert abs(on.z + 3.0) < 0.1 and math.hypot(on.vx, on.vy) < 1.3
    assert abs(math.remainder(gcs.next("ATTITUDE").yaw - yaw0, 2 * math.pi)) < 0.05  # unchanged
    assert (start.x, start.y) != (on.x, on.y)
    set_mode(gcs, AUTO, LOITER)
    gcs.next("HEARTBEAT", 1.3, lambda m: m.custom_mode == custom(AUTO, LOITER))
    gcs.next("LOCAL_POSITION_NED", 20.0, lambda m: math.hypot(m.vx, m.vy) < 0.05)


def int32(m) -> int:
    """An INT32 PARAM_VALUE's number: its bytes are the float field's (PX4's byte-wise form)."""
    import struct

    assert m.param_type == mavlink2.MAV_PARAM_TYPE_INT32, (m.param_id, m.param_type)
    return struct.unpack("<i", struct.pack("<f", m.param_value))[0]


def test_qgc_reads_px4_parameters_byte_wise_and_its_setup_checks_pass(stack):
    """What QGroundControl's PX4 plugin reads at connection (gcs-behaviour.md): the setup
    checks that would send a new user to Vehicle Setup, and the failsafe parameters its Fly
    view warns about when missing; each with PX4's type. A PARAM_SET of an INT32 in QGC's form
    (byte-wise, typed INT32) changes what the vehicle does."""
    gcs = stack
    gcs.next("LOCAL_POSITION_NED")  # the simulator is up: its take-off can pass
    assert gcs.command(512, 148.0).result == 0
    caps = gcs.next("AUTOPILOT_VERSION").capabilities
    assert caps & mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    gcs.send(mavlink2.MAVLink_param_request_list_message(1, 1))
    first = gcs.next("PARAM_VALUE", 5.0)
    got = {first.param_id: first}
    while len(got) < first.param_count:
        m = gcs.next("PARAM_VALUE", 5.0)
        got[m.param_id] = m
    assert int32(got["SYS_AUTOSTART"]) != 0  # QGC: airframe set
    assert all(int32(got[n]) != 0 for n in ("CAL_GYRO0_ID", "CAL_ACC0_ID", "CAL_MAG0_ID"))
    assert int32(got["COM_RC_IN_MODE"]) == 1  # no RC: no RC_MAP_* checks
    for name in ("NAV_DLL_ACT", "GF_ACTION", "COM_DL_LOSS_T"):
        int32(got[name])
    for name in ("RTL_RETURN_ALT", "GF_MAX_HOR_DIST", "GF_MAX_VER_DIST", "MPC_XY_VEL_MAX",
                 "COM_DISARM_LAND", "MPC_LAND_SPEED", "MIS_TAKEOFF_ALT"):  # fmt: skip
        assert got[name].param_type == mavlink2.MAV_PARAM_TYPE_REAL32, name
    # GF_ACTION 2 (hold) in QGC's form: a fence lowered under the flying vehicle holds it
    # where it is (the default, 3, would return it home).
    import struct

    hold = struct.unpack("<f", struct.pack("<i", 2))[0]
    gcs.send(mavlink2.MAVLink_param_set_message(1, 1, b"GF_ACTION", hold, 6))
    assert int32(gcs.next("PARAM_VALUE", 5.0, lambda m: m.param_id == "GF_ACTION")) == 2
    refused = gcs.param_set("SYS_AUTOSTART", 4002.0)
    assert int32(refused) == 4001  # read-only: the old value echoed
    assert "read-only" in gcs.next("STATUSTEXT", 2.0, lambda m: "SYS_AUTOSTART" in m.text).text
    assert gcs.command(22, -1.0, 0, 0, math.nan, math.nan, math.nan, HOME_ALT_M + 5.0).result == 0
    assert gcs.command(400, 1.0).result == 0
    gcs.next("HEARTBEAT", 30.0, lambda m: m.custom_mode == custom(AUTO, LOITER))
    assert gcs.param_set("GF_MAX_VER_DIST", 3.0).param_value == 3.0
    assert gcs.next("STATUSTEXT", 5.0, lambda m: "geofence" in m.text).text == (
        "geofence breach: hold")  # fmt: skip
    time.sleep(2.0)
    assert gcs.next("HEARTBEAT").custom_mode == custom(AUTO, LOITER)
    assert rel_alt(gcs) == pytest.approx(5.0, abs=0.3)


def test_failure_injection_is_refused_until_sys_failure_en_is_set(stack):
    """PX4's rule: MAV_CMD_INJECT_FAILURE is DENIED while SYS_FAILURE_EN is 0, with a
    STATUSTEXT saying which parameter; set to 1, a motor off is ACCEPTED and cleared again."""
    gcs = stack
    gcs.next("HEARTBEAT")
    assert gcs.command(420, 101.0, 1.0, 1.0).result == mavlink2.MAV_RESULT_DENIED
    texts = [m.text for m in gcs.seen if m.get_type() == "STATUSTEXT"]  # it came before the ACK
    assert any("SYS_FAILURE_EN" in t for t in texts), texts
    import struct

    one = struct.unpack("<f", struct.pack("<i", 1))[0]
    gcs.send(mavlink2.MAVLink_param_set_message(1, 1, b"SYS_FAILURE_EN", one, 6))
    assert int32(gcs.next("PARAM_VALUE", 5.0, lambda m: m.param_id == "SYS_FAILURE_EN")) == 1
    assert gcs.command(420, 101.0, 1.0, 1.0).result == mavlink2.MAV_RESULT_ACCEPTED
    assert gcs.command(420, 101.0, 0.0, 1.0).result == mavlink2.MAV_RESULT_ACCEPTED
    assert gcs.command(420, 8.0, 1.0, 0.0).result == mavlink2.MAV_RESULT_UNSUPPORTED  # airspeed


def plan_item(command: int, east: float, north: float, frame: int = 0, z: float = 0.0,
              param1: float = 0.0):  # fmt: skip
    """A Plan-view item at (east, north) [m] from home, as QGroundControl sends it."""
    from quadlink.common.frames import Home, enu_to_ned, ned_to_geodetic
    from quadlink.controller.mission import Item

    lat, lon, _ = ned_to_geodetic(enu_to_ned((east, north, 0.0)), Home())
    return Item(frame, command, 0, param1, x=round(lat * 1e7), y=round(lon * 1e7), z=z)


def test_qgc_fence_and_rally_a_go_to_outside_is_refused_and_a_breach_lands_at_the_rally_point(
    stack,
):
    """QGroundControl's Plan view (GeoFenceManager, RallyPointManager): polygon vertices and
    circles in MAV_FRAME_GLOBAL with the vertex count or the radius in param1, rally points in
    GLOBAL_RELATIVE_ALT, over the mission protocol's FENCE and RALLY types, which it offers when
    AUTOPILOT_VERSION claims them. A go-to beyond the fence is refused and not flown; a fence
    uploaded in flight that leaves the vehicle outside (an exclusion circle around it) is a
    breach, and GF_ACTION's default, return, lands at the closest safe point: the rally point,
    not home."""
    gcs = stack
    gcs.next("LOCAL_POSITION_NED")  # the simulator is up: arming can pass
    assert gcs.command(512, 148.0).result == 0
    caps = gcs.next("AUTOPILOT_VERSION").capabilities
    assert caps & mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    assert caps & mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
    square = [plan_item(5001, e, n, param1=4) for e, n in ((-25, -25), (25, -25), (25, 25),
                                                            (-25, 25))]  # fmt: skip
    assert gcs.upload(square, mission_type=1).type == 0
    assert gcs.upload([plan_item(5100, 12.0, 0.0, frame=3, z=10.0)], mission_type=2).type == 0
    assert gcs.command(400, 1.0).result == 0
    assert gcs.command(22).result == 0  # MIS_TAKEOFF_ALT
    gcs.next("HEARTBEAT", 30.0, lambda m: m.custom_mode == custom(AUTO, LOITER))
    nan = math.nan
    far = plan_item(16, 40.0, 0.0)  # 15 m past the square's east side
    assert gcs.command(192, -1.0, 1.0, 0.0, nan, far.x * 1e-7, far.y * 1e-7,
                       HOME_ALT_M + 2.5).result == mavlink2.MAV_RESULT_DENIED  # fmt: skip
    texts = [m.text for m in gcs.seen if m.get_type() == "STATUSTEXT"]
    assert any("outside the geofence" in t for t in texts), texts
    near = plan_item(16, 8.0, 0.0)
    assert gcs.command(192, -1.0, 1.0, 0.0, nan, near.x * 1e-7, near.y * 1e-7,
                       HOME_ALT_M + 2.5).result == 0  # fmt: skip
    gcs.next("LOCAL_POSITION_NED", 30.0, lambda m: math.hypot(m.x, m.y - 8.0) < 0.3)
    # The fence again, with a 3 m exclusion circle where the vehicle holds.
    mark = len(gcs.seen)
    assert gcs.upload([*square, plan_item(5004, 8.0, 0.0, param1=3.0)], mission_type=1).type == 0
    assert gcs.text(lambda t: "geofence" in t, mark) == "geofence breach: return"
    gcs.next("HEARTBEAT", 2.0, lambda m: m.custom_mode == custom(AUTO, RTL))
    gcs.next("HEARTBEAT", 60.0, lambda m: not m.base_mode & 128)  # landed and disarmed
    pos = gcs.next("LOCAL_POSITION_NED")
    assert math.hypot(pos.x, pos.y - 12.0) < 0.3 and abs(pos.z) < 0.1  # the rally point


def test_qgc_roi_turns_the_nose_to_the_point_and_roi_none_turns_it_back(stack):
    """QGroundControl's ROI (Vehicle::guidedModeROI: DO_SET_ROI_LOCATION as COMMAND_INT, frame
    GLOBAL, params 1-4 NaN, the point and its AMSL altitude) and its cancel (DO_SET_ROI_NONE):
    holding, the nose turns to a point 10 m north and back to its heading when cleared."""
    gcs = stack
    gcs.next("LOCAL_POSITION_NED")
    assert gcs.command(400, 1.0).result == 0
    assert gcs.command(22).result == 0
    gcs.next("HEARTBEAT", 30.0, lambda m: m.custom_mode == custom(AUTO, LOITER))
    yaw0 = gcs.next("ATTITUDE").yaw  # NED, east: psi 0 on the ground
    north = plan_item(16, 0.0, 10.0)
    nan = math.nan
    gcs.send(mavlink2.MAVLink_command_int_message(
        1, 1, mavlink2.MAV_FRAME_GLOBAL, mavlink2.MAV_CMD_DO_SET_ROI_LOCATION, 0, 0, nan, nan,
        nan, nan, north.x, north.y, HOME_ALT_M))  # fmt: skip
    assert gcs.next("COMMAND_ACK", 2.0, lambda m: m.command == 195).result == 0
    gcs.next("ATTITUDE", 20.0, lambda m: abs(m.yaw) < math.radians(2.0))  # facing north
    assert gcs.next("HEARTBEAT").custom_mode == custom(AUTO, LOITER)  # still holding
    assert gcs.command(mavlink2.MAV_CMD_DO_SET_ROI_NONE).result == 0
    gcs.next("ATTITUDE", 20.0, lambda m: abs(math.remainder(m.yaw - yaw0, 2 * math.pi)) < 0.03)
    pos = gcs.next("LOCAL_POSITION_NED")
    assert math.hypot(pos.x, pos.y) < 0.3 and abs(pos.z + 2.5) < 0.2  # it only turned
    # DO_CHANGE_SPEED outside what the vehicle flies: refused, and says why.
    assert gcs.command(178, 1.0, 50.0, -1.0).result == mavlink2.MAV_RESULT_DENIED


def test_follow_me_without_a_target_holds_and_a_bad_target_is_reported(stack):
    """AUTO.FOLLOW_TARGET by SET_MODE (4, 8), as PX4 accepts it before any target: the vehicle
    says so and holds; a FOLLOW_TARGET without a position is reported and changes nothing; the
    first real one is followed (8 m behind its course-less bearing, 8 m up)."""
    gcs = stack
    gcs.next("LOCAL_POSITION_NED")
    assert gcs.command(400, 1.0).result == 0
    assert gcs.command(22).result == 0
    gcs.next("HEARTBEAT", 30.0, lambda m: m.custom_mode == custom(AUTO, LOITER))
    set_mode(gcs, AUTO, 8)
    assert gcs.next("STATUSTEXT", 5.0, lambda m: "no target" in m.text).text == (
        "follow-me: no target, holding")  # fmt: skip
    gcs.next("HEARTBEAT", 1.3, lambda m: m.custom_mode == custom(AUTO, 8))
    nan3 = [math.nan] * 3

    def target(lat: int, lon: int):
        gcs.send(mavlink2.MAVLink_follow_target_message(
            0, 1, lat, lon, HOME_ALT_M, [0.0] * 3, nan3, [1.0, *nan3], nan3, nan3, 0))  # fmt: skip

    target(0, 0)
    gcs.next("STATUSTEXT", 3.0, lambda m: "FOLLOW_TARGET without a position" in m.text)
    pos = gcs.next("LOCAL_POSITION_NED")
    assert math.hypot(pos.x, pos.y) < 0.3 and abs(pos.z + 2.5) < 0.2  # held
    east = plan_item(16, 12.0, 0.0)  # 12 m east: the vehicle keeps its bearing from it (west)
    for _ in range(8):
        target(east.x, east.y)
        time.sleep(0.25)
    gcs.next("STATUSTEXT", 3.0, lambda m: "target seen" in m.text)
    pos = gcs.next("LOCAL_POSITION_NED", 30.0, lambda m: abs(m.y - 4.0) < 0.3 and m.z < -7.7)
    assert abs(pos.x) < 0.3  # on the line from the target, 8 m short of it


def test_a_calibration_is_refused_while_armed_and_can_be_cancelled(stack):
    """PREFLIGHT_CALIBRATION as QGroundControl sends it (COMMAND_LONG, the unused parameters
    0): refused armed; disarmed, started with PX4's text, and cancelled by all zeros."""
    gcs = stack
    gcs.next("LOCAL_POSITION_NED")
    assert gcs.command(400, 1.0).result == 0
    assert gcs.command(241, 1.0, 0, 0, 0, 0, 0, 0).result == mavlink2.MAV_RESULT_DENIED
    assert gcs.command(400, 0.0).result == 0
    assert gcs.command(241, 1.0, 0, 0, 0, 0, 0, 0).result == 0
    assert gcs.command(241, 0, 0, 0, 0, 0, 0, 0).result == 0
    texts = [m.text for m in gcs.seen if m.get_type() == "STATUSTEXT"]  # each before its ACK
    started = texts.index("[cal] calibration started: 2 gyro")
    assert "[cal] calibration cancelled" in texts[started:]
    assert not any(t.startswith("[cal] calibration done") for t in texts)
    assert gcs.command(241, 0, 0, 1.0, 0, 0, 0, 0).result == mavlink2.MAV_RESULT_UNSUPPORTED
