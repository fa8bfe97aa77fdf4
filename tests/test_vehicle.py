"""The controller as a vehicle: sitl and controller processes, a pymavlink ground station over
UDP on 127.0.0.1; heartbeat, arm, take-off, modes, land, unsupported commands."""

from __future__ import annotations

import contextlib
import math
import signal
import socket
import struct
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from tests.sitl.px4_client import SitlProcess
from tests.vehicle_stack import Gcs, start_vehicle, vehicle_stack


def test_a_ground_station_arms_takes_off_lands_and_is_answered(stack):
    gcs = stack
    hb = gcs.next("HEARTBEAT")
    assert gcs.raw_first[0] == 0xFD  # MAVLink 2
    # MAV_AUTOPILOT_PX4 by default ([vehicle] autopilot; issue 11)
    assert (hb.type, hb.autopilot, hb.get_srcSystem(), hb.get_srcComponent()) == (2, 12, 1, 1)
    assert hb.base_mode & 128 == 0  # disarmed
    gcs.next("LOCAL_POSITION_NED")  # the vehicle knows where it is: it can arm
    assert gcs.command(400, 1.0).result == 0  # ARM
    gcs.next("HEARTBEAT", where=lambda m: m.base_mode & 128)
    assert gcs.command(22).result == 0  # NAV_TAKEOFF, every parameter NaN: 2.5 m
    gcs.next("LOCAL_POSITION_NED", 30.0, lambda m: m.z < -2.3)
    gcs.next("EXTENDED_SYS_STATE", 10.0, lambda m: m.landed_state == 2)  # in air
    assert gcs.command(183, 1.0, 1500.0).result == 3  # DO_SET_SERVO: UNSUPPORTED
    assert gcs.command(400, 0.0).result == 2  # disarm in the air: DENIED
    assert gcs.command(21).result == 0  # NAV_LAND
    gcs.next("HEARTBEAT", 60.0, lambda m: not m.base_mode & 128)  # landed and disarmed
    gcs.next("EXTENDED_SYS_STATE", 10.0, lambda m: m.landed_state == 1)
    pos = gcs.next("LOCAL_POSITION_NED")
    assert abs(pos.z) < 0.05


def test_the_paper_scenario_starts_with_do_set_mode_auto_mission(stack):
    gcs = stack
    gcs.next("LOCAL_POSITION_NED")
    assert gcs.command(400, 1.0).result == 0
    assert gcs.command(176, 1.0, 4.0, 4.0).result == 0  # DO_SET_MODE AUTO.MISSION
    hb = gcs.next("HEARTBEAT", where=lambda m: m.custom_mode == (4 << 16 | 4 << 24))
    assert hb.base_mode & 1  # CUSTOM_MODE_ENABLED
    # Flying to the fixed point (15, 8, 5) east/north/up: NED (8, 15, -5).
    gcs.next("LOCAL_POSITION_NED", 60.0, lambda m: m.x > 7.0 and m.y > 14.0 and m.z < -4.5)


def test_autopilot_version_and_home_are_served_and_unknown_requests_refused(stack):
    gcs = stack
    gcs.next("HEARTBEAT")
    assert gcs.command(512, 148.0).result == 0  # REQUEST_MESSAGE AUTOPILOT_VERSION
    v = gcs.next("AUTOPILOT_VERSION")
    assert v.capabilities & 8 and v.capabilities & 8192  # COMMAND_INT, MAVLINK2
    assert gcs.command(410).result == 0  # GET_HOME_POSITION
    home = gcs.next("HOME_POSITION")
    assert home.latitude == round(47.397742 * 1e7)
    assert gcs.command(512, 397.0).result == 3  # COMPONENT_METADATA: not served, UNSUPPORTED
    assert gcs.command(400, math.nan).result == 2  # a NaN arm request is refused, not taken


# PX4's INT32 parameters among the vehicle's (PX4-Autopilot's parameter definitions)
PX4_INT32 = {"NAV_DLL_ACT", "COM_DL_LOSS_T", "GF_ACTION", "SYS_AUTOSTART", "SYS_HITL",
             "SYS_HAS_MAG", "CAL_ACC0_ID", "CAL_GYRO0_ID", "CAL_MAG0_ID",
             "COM_RC_IN_MODE", "BAT1_N_CELLS", "COM_LOW_BAT_ACT", "SYS_FAILURE_EN",
             "FLW_TGT_ALT_M"}  # fmt: skip


def test_parameters_list_set_and_refuse(stack):
    """Every PARAM_VALUE has the same count and its own index, and the type of its parameter
    (quadlink's REAL32; PX4's INT32 ones INT32); a good PARAM_SET is echoed with the new value,
    a bad one refused with the old value echoed and a STATUSTEXT."""
    gcs = stack
    gcs.next("HEARTBEAT")
    gcs.sock.sendto(mavlink2.MAVLink_param_request_list_message(1, 1).pack(gcs.mav), gcs.vehicle)
    first = gcs.next("PARAM_VALUE")
    got = {first.param_index: first}
    while len(got) < first.param_count:
        m = gcs.next("PARAM_VALUE")
        assert m.param_count == first.param_count
        assert m.param_type == (6 if m.param_id in PX4_INT32 else 9), m.param_id
        got[m.param_index] = m
    values = {m.param_id: m.param_value for m in got.values()}
    assert values["QL_M3"] == 4.0 and values["QL_LAMBDA1"] == 1.0 and values["QL_CTRL"] == 0.0
    param_set = gcs.param_set
    assert param_set("QL_M3", 5.0).param_value == 5.0
    assert param_set("QL_M3", -1.0).param_value == 5.0  # refused: the old value
    text = gcs.next("STATUSTEXT", where=lambda m: "QL_M3" in m.text)
    assert "must be >= 0" in text.text
    assert param_set("QL_SWITCHING", 7.0).param_value == 1.0  # hybrid-bl: sat, kept
    assert param_set("QL_SCENARIO", 2.0).param_value == 2.0


def test_mavproxy_ftp_gets_a_nak(stack):
    gcs = stack
    gcs.next("HEARTBEAT")
    payload = [0] * 251
    payload[0], payload[3] = 7, 5  # seq 7, opcode OpenFileRO
    msg = mavlink2.MAVLink_file_transfer_protocol_message(0, 1, 1, payload)
    gcs.sock.sendto(msg.pack(gcs.mav), gcs.vehicle)
    nak = gcs.next("FILE_TRANSFER_PROTOCOL")
    assert (nak.payload[0], nak.payload[3], nak.payload[5], nak.payload[12]) == (8, 129, 5, 10)


def test_simulator_loss_is_reported_and_the_vehicle_reconnects(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    sitl = SitlProcess(tmp_path, "", ("--port-base", str(port)))
    gcs = Gcs()
    ctl = start_vehicle(tmp_path, port, gcs)
    try:
        gcs.next("LOCAL_POSITION_NED")
        sitl.close()
        assert "lost" in gcs.next("STATUSTEXT", where=lambda m: "simulator" in m.text).text
        gcs.next("HEARTBEAT")  # still talking to ground stations
        assert ctl.poll() is None
        sitl = SitlProcess(tmp_path, "", ("--port-base", str(port)))
        gcs.next("STATUSTEXT", 15.0, lambda m: "simulator link back" in m.text)
        gcs.next("LOCAL_POSITION_NED")
    finally:
        ctl.terminate()
        ctl.wait(5.0)
        sitl.close()
        gcs.sock.close()


def test_a_simulator_that_resets_each_connection_does_not_stop_the_vehicle(tmp_path):
    """A simulator shutting down still accepts a connection and then resets it: CI once saw
    the vehicle reconnect in that moment and die of the reset in its greeting. Here every
    connection is reset as it is accepted: the vehicle keeps talking to ground stations and
    keeps trying, once a second."""
    accepted = []
    with socket.socket() as srv:
        srv.bind(("127.0.0.1", 0))
        srv.listen(8)
        srv.settimeout(0.2)
        gcs = Gcs()
        ctl = start_vehicle(tmp_path, srv.getsockname()[1], gcs)
        try:
            deadline = time.monotonic() + 3.5
            while time.monotonic() < deadline:
                with contextlib.suppress(TimeoutError):
                    c, _ = srv.accept()
                    c.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
                    c.close()  # linger 0: a reset, not a FIN
                    accepted.append(time.monotonic())
            assert ctl.poll() is None, (tmp_path / "ctl.log").read_text()
            assert len(accepted) >= 3  # the first connection and a retry a second
            gcs.next("HEARTBEAT", 3.0)
        finally:
            ctl.terminate()
            ctl.wait(5.0)
            gcs.sock.close()


def test_a_simulator_gone_silent_in_flight_is_lost_and_found_again(tmp_path):
    # SIGSTOP freezes the simulator with its socket open, as a network cut or a frozen host
    # does: nothing says it is gone but its silence.
    sitl = SitlProcess(tmp_path, "", ("--realtime",))
    gcs = Gcs()
    ctl = start_vehicle(tmp_path, sitl.port, gcs)
    try:
        gcs.next("LOCAL_POSITION_NED")
        assert gcs.command(400, 1.0).result == 0  # ARM
        assert gcs.command(22).result == 0  # NAV_TAKEOFF
        gcs.next("LOCAL_POSITION_NED", 30.0, lambda m: m.z < -1.5)
        sitl.proc.send_signal(signal.SIGSTOP)
        frozen = time.monotonic()
        gcs.next("STATUSTEXT", 10.0, lambda m: "simulator link lost" in m.text)
        assert 2.5 < time.monotonic() - frozen < 6.0  # SIM_SILENT_S, 3 s
        gcs.next("HEARTBEAT", 3.0, lambda m: not m.base_mode & 128)  # disarmed, still talking
        sitl.proc.send_signal(signal.SIGCONT)  # it finds its peer gone and listens again
        gcs.next("STATUSTEXT", 15.0, lambda m: "simulator link back" in m.text)
        pos = gcs.next("LOCAL_POSITION_NED")  # a fresh flight, on the ground
        assert abs(pos.z) < 0.05
    finally:
        with contextlib.suppress(ProcessLookupError):
            sitl.proc.send_signal(signal.SIGCONT)
        ctl.terminate()
        ctl.wait(5.0)
        sitl.close()
        gcs.sock.close()


def test_the_laws_internals_are_streamed_while_flying(stack):
    from quadlink.common.mavlink_codec import DEBUG_FIELDS

    gcs = stack
    gcs.next("LOCAL_POSITION_NED")
    assert gcs.command(400, 1.0).result == 0
    assert gcs.command(22).result == 0
    d = gcs.next("DEBUG_FLOAT_ARRAY", 10.0, lambda m: m.name == "QL_LAWS")
    row = dict(zip(DEBUG_FIELDS, d.data, strict=False))
    assert 2.0 < row["U1"] < 12.0  # about the weight, 4.6 N, while climbing
    assert all(0.0 <= row[f"w{i}"] <= 1000.0 for i in range(1, 5))


def test_offboard_position_setpoints_are_flown_and_their_loss_holds(stack):
    """SET_POSITION_TARGET_LOCAL_NED (position only: type mask 0xDF8); OFFBOARD needs fresh
    setpoints to enter and holds 0.5 s after they stop."""
    gcs = stack
    gcs.next("LOCAL_POSITION_NED")
    assert gcs.command(400, 1.0).result == 0
    assert gcs.command(22).result == 0
    gcs.next("LOCAL_POSITION_NED", 30.0, lambda m: m.z < -2.3)
    target = (2.0, 3.0, -4.0)  # NED

    def setpoint() -> None:
        sp = mavlink2.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, 1, 0xDF8, *target, 0, 0, 0, 0, 0, 0, 0.0, 0.0)  # fmt: skip
        gcs.sock.sendto(sp.pack(gcs.mav), gcs.vehicle)

    assert gcs.command(176, 1.0, 6.0, 0.0).result == 2  # no setpoints yet: DENIED
    setpoint()
    assert gcs.command(176, 1.0, 6.0, 0.0).result == 0
    deadline = time.monotonic() + 30.0
    reached = in_offboard = False
    while not (reached and in_offboard) and time.monotonic() < deadline:
        setpoint()
        try:
            data, _ = gcs.sock.recvfrom(65536)
        except TimeoutError:
            continue
        for m in gcs.mav.parse_buffer(data) or []:
            if m.get_type() == "HEARTBEAT":
                in_offboard |= m.custom_mode == 6 << 16
            elif m.get_type() == "LOCAL_POSITION_NED":
                reached |= all(abs(a - b) < 0.2 for a, b in zip((m.x, m.y, m.z), target,
                                                                  strict=True))  # fmt: skip
    assert reached and in_offboard
    # Silence: after 0.5 s the vehicle holds (AUTO.LOITER) and says so.
    gcs.next("STATUSTEXT", 10.0, lambda m: "holding" in m.text)
    gcs.next("HEARTBEAT", 5.0, lambda m: m.custom_mode == (4 << 16 | 3 << 24))


def test_ground_station_loss_returns_home_and_lands(tmp_path):
    """[failsafe] gcs_loss_action = "return": heartbeats stop for gcs_loss_timeout_s while armed
    away from home; the vehicle flies back above home, lands there and disarms."""
    with vehicle_stack(tmp_path, config="[failsafe]\ngcs_loss_timeout_s = 1.0\n") as gcs:
        gcs.next("LOCAL_POSITION_NED")
        alive = gcs.heartbeat
        alive()
        assert gcs.command(400, 1.0).result == 0
        assert gcs.command(22).result == 0
        # A ground station's heartbeat goes on while the vehicle climbs (the climb takes more
        # than the 1 s timeout of wall time when lockstep runs below 5x real time).
        deadline = time.monotonic() + 30.0
        while gcs.next("LOCAL_POSITION_NED", 1.0).z > -2.3 and time.monotonic() < deadline:
            alive()
        target = (3.0, 4.0, -2.5)
        sp = mavlink2.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, 1, 0xDF8, *target, 0, 0, 0, 0, 0, 0, 0.0, 0.0)  # fmt: skip
        gcs.sock.sendto(sp.pack(gcs.mav), gcs.vehicle)
        assert gcs.command(176, 1.0, 6.0, 0.0).result == 0
        away = False
        deadline = time.monotonic() + 30.0
        while not away and time.monotonic() < deadline:
            alive()
            gcs.sock.sendto(sp.pack(gcs.mav), gcs.vehicle)
            m = gcs.next("LOCAL_POSITION_NED", 1.0)
            away = abs(m.x - 3.0) < 0.3 and abs(m.y - 4.0) < 0.3
        assert away
        # Silence.
        text = gcs.next("STATUSTEXT", 20.0, lambda m: "ground station lost" in m.text)
        assert "return" in text.text
        alive()  # back: said so; the return goes on
        gcs.next("STATUSTEXT", 5.0, lambda m: "ground station back" in m.text)
        gcs.next("HEARTBEAT", 60.0, lambda m: not m.base_mode & 128)  # landed, disarmed
        home = gcs.next("LOCAL_POSITION_NED")
        assert abs(home.x) < 0.3 and abs(home.y) < 0.3 and abs(home.z) < 0.05


def test_a_geofence_breach_returns_home(tmp_path):
    """[failsafe] fence_radius_m = 5: the paper's fixed point (15, 8, 5) lies outside; the
    vehicle flies the mission until it crosses the fence, then returns, lands and disarms."""
    with vehicle_stack(tmp_path, "--scenario", "fixed-point", "--controller", "hybrid-bl",
                       config="[failsafe]\nfence_radius_m = 5.0\n") as gcs:  # fmt: skip
        gcs.next("LOCAL_POSITION_NED")
        assert gcs.command(400, 1.0).result == 0
        assert gcs.command(300).result == 0  # MISSION_START: the fixed point
        gcs.next("STATUSTEXT", 30.0, lambda m: "geofence breach" in m.text)
        gcs.next("HEARTBEAT", 60.0, lambda m: not m.base_mode & 128)  # landed, disarmed
        home = gcs.next("LOCAL_POSITION_NED")
        assert math.hypot(home.x, home.y) < 0.3 and abs(home.z) < 0.05


def test_streams_and_a_parameter_set_in_flight_changes_the_laws(stack):
    """ATTITUDE_QUATERNION, VFR_HUD, MISSION_CURRENT unasked; POSITION_TARGET_LOCAL_NED is the
    laws' reference. QL_CTRL = 1 in the air switches to the PID (its internals are zero) and
    the vehicle keeps its altitude, QL_CTRL = 3 to the geometric law (its Psi and |e_x| come as
    NAMED_VALUE_FLOAT), which keeps it too; QL_CTRL = 0 brings the hybrid laws back."""
    from quadlink.common.mavlink_codec import DEBUG_FIELDS

    gcs = stack
    q = gcs.next("ATTITUDE_QUATERNION", 3.0)
    assert math.hypot(q.q1, q.q2, q.q3, q.q4) == pytest.approx(1.0, abs=1e-6)
    assert gcs.next("VFR_HUD", 3.0).alt == pytest.approx(488.0, abs=0.05)
    gcs.next("MISSION_CURRENT", 3.0)
    gcs.next("LOCAL_POSITION_NED")
    assert gcs.command(400, 1.0).result == 0
    assert gcs.command(22).result == 0
    gcs.next("STATUSTEXT", 30.0, lambda m: "takeoff complete" in m.text)
    gcs.next("POSITION_TARGET_LOCAL_NED", 3.0, lambda m: abs(m.z + 2.5) < 0.05)

    def internals(m) -> list[float]:
        row = dict(zip(DEBUG_FIELDS, m.data, strict=False))
        return [row[k] for k in ("sigma1", "sigma2", "sigma3", "xi1", "xi2")]

    laws = "DEBUG_FLOAT_ARRAY"
    gcs.next(laws, 3.0, lambda m: any(internals(m)))  # the hybrid laws' sliding surfaces
    assert gcs.param_set("QL_CTRL", 1.0).param_value == 1.0
    gcs.next(laws, 3.0, lambda m: not any(internals(m)))  # the PID: none
    time.sleep(1.0)
    assert abs(gcs.next("LOCAL_POSITION_NED").z + 2.5) < 0.3  # still holding 2.5 m
    assert gcs.param_set("QL_CTRL", 3.0).param_value == 3.0
    gcs.next("NAMED_VALUE_FLOAT", 3.0, lambda m: m.name == "ex")
    time.sleep(1.0)
    assert abs(gcs.next("LOCAL_POSITION_NED").z + 2.5) < 0.1  # the geometric law holds it
    assert gcs.param_set("QL_CTRL", 0.0).param_value == 0.0
    gcs.next(laws, 3.0, lambda m: any(internals(m)))
