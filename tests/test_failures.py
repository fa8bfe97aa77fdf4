"""Failure injection on the whole vehicle (sitl + controller processes, a ground station on
real UDP): MAV_CMD_INJECT_FAILURE as PX4's SITL obeys it (controller.failures), each checked by
what the vehicle then did or reported, and with the processes still serving after it."""

from __future__ import annotations

import json
import math
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from tests.vehicle_stack import Gcs, vehicle_stack

INJECT, ARM, TAKEOFF, INTERVAL = 420, 400, 22, 511
GYRO, ACCEL, BARO, BATTERY, MOTOR = 0, 1, 3, 100, 101
OK, OFF, STUCK, GARBAGE, SLOW = 0, 1, 2, 3, 5
ACCEPTED = mavlink2.MAV_RESULT_ACCEPTED
HOME_ALT_M = 488.0
ROOT = Path(__file__).resolve().parents[1]
ON = "[failsafe]\nfailure_injection = true\nfailure_seed = 11\n"


def imu(gcs: Gcs, n: int = 5) -> list:
    """The next n HIGHRES_IMU (streamed at 50 Hz once asked)."""
    return [gcs.next("HIGHRES_IMU") for _ in range(n)]


def take_off(gcs: Gcs, alt_m: float) -> None:
    gcs.next("LOCAL_POSITION_NED", 20.0)  # the simulator is up: arming can pass
    assert gcs.command(ARM, 1.0).result == ACCEPTED
    assert gcs.command(TAKEOFF, math.nan, 0, 0, math.nan, math.nan, math.nan,
                       HOME_ALT_M + alt_m).result == ACCEPTED  # fmt: skip
    gcs.next("STATUSTEXT", 60.0, lambda m: "takeoff complete" in m.text)


def furthest_over(gcs: Gcs, seconds: float, ned: tuple[float, float, float]) -> float:
    """Over the next `seconds` of simulated time (QL_LAWS carries it: the stack runs in
    lockstep, faster than the wall clock), the furthest the vehicle was from ned [m], in its
    QL_LAWS samples (10 Hz of wall time)."""
    t0 = gcs.next("DEBUG_FLOAT_ARRAY", 5.0).time_usec
    worst = 0.0
    while True:
        m = gcs.next("DEBUG_FLOAT_ARRAY", 60.0)
        x, y, z = m.data[16:19]  # the paper's frame: x, y, z up (mavlink_codec.DEBUG_FIELDS)
        worst = max(worst, math.dist((y, x, -z), ned))
        if m.time_usec - t0 >= seconds * 1e6:
            return worst


def test_a_failed_sensor_shows_where_px4_shows_it_and_its_garbage_repeats_by_the_seed(tmp_path):
    """On the ground: the barometer off is no fresh barometer in HIGHRES_IMU's fields_updated,
    unhealthy in SYS_STATUS and a refused arm ("barometer missing") until cleared; the gyro
    stuck repeats one sample (of a noisy gyro); the accelerometer's garbage is the seed's,
    sample by sample."""
    noisy = ON + "[sensor_noise]\ngyro_std = 0.01\n"
    with vehicle_stack(tmp_path, "--controller", "hybrid-bl", config=noisy) as gcs:
        gcs.next("LOCAL_POSITION_NED", 20.0)
        assert gcs.command(INTERVAL, 105.0, 20_000.0).result == ACCEPTED  # HIGHRES_IMU, 50 Hz
        assert all(m.fields_updated & 0x1A00 == 0x1A00 for m in imu(gcs))
        baro_bit = mavlink2.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE

        assert gcs.command(INJECT, BARO, OFF, 0).result == ACCEPTED
        assert all(m.fields_updated & 0x1A00 == 0 and m.fields_updated & 0x3F == 0x3F
                   for m in imu(gcs)[1:])  # fmt: skip
        assert gcs.next("SYS_STATUS").onboard_control_sensors_health & baro_bit == 0
        since = len(gcs.seen)
        assert gcs.command(ARM, 1.0).result != ACCEPTED
        assert gcs.text(lambda t: "barometer missing" in t, since)
        assert gcs.next("HEARTBEAT").base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED == 0
        assert gcs.command(INJECT, BARO, OK, 0).result == ACCEPTED
        assert gcs.next("SYS_STATUS").onboard_control_sensors_health & baro_bit

        assert len({(m.xgyro, m.ygyro, m.zgyro) for m in imu(gcs)}) == 5
        assert gcs.command(INJECT, GYRO, STUCK, 0).result == ACCEPTED
        stuck = {(m.xgyro, m.ygyro, m.zgyro) for m in imu(gcs, 10)[2:]}
        assert len(stuck) == 1
        assert gcs.command(INJECT, GYRO, OK, 0).result == ACCEPTED
        assert len({(m.xgyro, m.ygyro, m.zgyro) for m in imu(gcs, 10)[2:]}) > 1  # noise again

        assert gcs.command(INJECT, ACCEL, GARBAGE, 0).result == ACCEPTED
        for m in imu(gcs, 10)[2:]:
            drawn = np.random.default_rng((11, ACCEL, m.time_usec)).uniform(-156.9, 156.9, 3)
            want = struct.unpack("<3f", struct.pack("<3f", *drawn))  # float32 on the wire
            assert (m.xacc, m.yacc, m.zacc) == want
        assert gcs.command(INJECT, 2.0, 4.0, 0).result == mavlink2.MAV_RESULT_UNSUPPORTED


@pytest.mark.parametrize(("tuned", "holds"), [(True, True), (False, False)])
def test_a_motor_at_85_percent_at_20_m_the_tuned_profile_holds_table_2_falls(
    tmp_path, tuned, holds
):
    """Motor 1 slow (85 % of the thrust asked) in a 20 m hover: the tuned hybrid laws
    (config/tuned.toml) hold within 0.5 m; Table 2's, with no integral action on attitude and
    the position SMC adapting slowly, fall to the ground and disarm there. The processes live
    through either and still answer."""
    profile = (ROOT / "config/tuned.toml").read_text() if tuned else ""
    cfg = profile + "\n" + ON + "motor_slow_thrust = 0.85\n"
    with vehicle_stack(tmp_path, "--controller", "hybrid-bl", config=cfg) as gcs:
        gcs.keep_alive = True
        take_off(gcs, 20.0)
        assert gcs.command(INJECT, MOTOR, SLOW, 1).result == ACCEPTED
        if holds:
            assert furthest_over(gcs, 10.0, (0.0, 0.0, -20.0)) < 0.5
        else:
            assert gcs.text(lambda t: "landed" in t, 0, 60.0)
            assert gcs.next("LOCAL_POSITION_NED").z > -0.5
        assert gcs.command(INJECT, MOTOR, OK, 1).result == ACCEPTED  # still serving


def test_an_empty_battery_in_flight_sets_the_battery_failsafe_off_and_it_lands(tmp_path):
    """Battery off (PX4's BatterySimulator: the pack forced empty): 0 % in BATTERY_STATUS, the
    battery unhealthy, the emergency level reached, and with COM_LOW_BAT_ACT 3 (return at
    critical, land at emergency; PX4's default 0 only warns) the vehicle lands where it was."""
    cfg = ON + '[battery]\nlow_action = "return"\n'
    with vehicle_stack(tmp_path, "--controller", "hybrid-bl", config=cfg) as gcs:
        gcs.keep_alive = True
        take_off(gcs, 5.0)
        since = len(gcs.seen)
        assert gcs.command(INJECT, BATTERY, OFF, 0).result == ACCEPTED
        assert "land" in gcs.text(lambda t: "battery emergency" in t, since, 10.0)
        b = gcs.next("BATTERY_STATUS")
        assert (b.battery_remaining, b.charge_state) == (
            0, mavlink2.MAV_BATTERY_CHARGE_STATE_EMERGENCY)  # fmt: skip
        bit = mavlink2.MAV_SYS_STATUS_SENSOR_BATTERY
        assert gcs.next("SYS_STATUS").onboard_control_sensors_health & bit == 0
        texts = [m.text for m in gcs.seen[since:] if m.get_type() == "STATUSTEXT"]
        assert gcs.text(lambda t: "landed" in t, since, 60.0), texts
        p = gcs.next("LOCAL_POSITION_NED")
        assert math.hypot(p.x, p.y) < 0.5 and p.z > -0.3


def test_failures_from_the_command_line_and_from_zenoh_through_the_bridge(tmp_path):
    """`quadlink failure` on the bridge's offboard port, as a user types it: refused with the
    vehicle's reason while SYS_FAILURE_EN is 0; once set, motor 1 off at 10 m and the vehicle
    falls to the ground; then Zenoh's cmd/failure clears it and turns the GPS off (no fix)."""
    from types import SimpleNamespace

    from tests.test_bridge import get_json, monitor, zenoh_config
    from tests.vehicle_stack import bridged_stack, free_tcp_port, free_udp_port

    gcs, zport, offboard = Gcs(keep_alive=True), free_tcp_port(), free_udp_port()

    def failure(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "quadlink", "failure", *args, "--connect",
                               f"udpin:127.0.0.1:{offboard}"], capture_output=True, text=True,
                              timeout=30)  # fmt: skip

    with bridged_stack(tmp_path, [gcs, SimpleNamespace(port=offboard)], zenoh_config(zport),
                       "--controller", "hybrid-bl"):  # fmt: skip
        gcs.next("LOCAL_POSITION_NED", 20.0)
        refused = failure("motor", "off", "-i", "1")
        assert refused.returncode == 1 and "DENIED" in refused.stdout, refused
        assert "SYS_FAILURE_EN" in refused.stdout
        one = struct.unpack("<f", struct.pack("<i", 1))[0]
        gcs.send(mavlink2.MAVLink_param_set_message(1, 1, b"SYS_FAILURE_EN", one, 6))
        gcs.next("PARAM_VALUE", 5.0, lambda m: m.param_id == "SYS_FAILURE_EN")
        take_off(gcs, 10.0)
        done = failure("motor", "off", "-i", "1")
        assert done.returncode == 0 and "ACCEPTED" in done.stdout, done
        assert gcs.text(lambda t: "landed" in t, 0, 60.0)  # fell, and the land detector saw it
        assert gcs.next("LOCAL_POSITION_NED").z > -0.5
        with monitor(zport) as z:
            for args in ({"unit": "motor", "type": "ok", "instance": 1}, {"unit": "gps"}):
                ok, res = get_json(z, "quadlink/vehicle0/cmd/failure", json.dumps(args).encode())
                assert ok and res["result"] == "ACCEPTED", res
            ok, res = get_json(z, "quadlink/vehicle0/cmd/failure", b'{"unit": "engine"}')
            assert not ok and "failure: give" in res["error"]
        no_fix = gcs.next("GPS_RAW_INT", 5.0, lambda m: m.fix_type == mavlink2.GPS_FIX_TYPE_NO_FIX)
        assert no_fix.satellites_visible == 0
