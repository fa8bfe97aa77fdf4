"""The telemetry table and its encoders, from state snapshots (no socket): each row's message,
what each encoder says of a known state, and the schedule's rates."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink2
from pymavlink.dialects.v20 import development as mavlink_dev

from quadlink.common import flight_modes
from quadlink.common.frames import Home
from quadlink.controller import battery, failures, modes, streams
from quadlink.controller.params import BatteryConfig
from quadlink.controller.references import fixed_point

HOME = Home(47.397742, 8.545594, 488.0)
# 10 m up, 3 m east, 4 m north, climbing at 1 m/s, heading north (psi pi/2), yawing left 0.2.
S = (3.0, 4.0, 10.0, 0.0, 0.0, math.pi / 2, 0.5, 0.0, 1.0, 0.0, 0.0, 0.2)
MAVLINK = mavlink_dev.MAVLink(None, srcSystem=1, srcComponent=1)
DISARMED = modes.Vehicle()


def snap(v=DISARMED, s=S, **changes) -> streams.Snapshot:
    x = streams.Snapshot(v, s, 12.5, 1234, HOME, mavlink2.MAV_AUTOPILOT_PX4, True,
                         battery.Battery(voltage=16.0), BatteryConfig(), battery.CHARGE_OK,
                         failures.NONE, None, None, 0, None, (), None, (0.5,) * 4,
                         9.81)  # fmt: skip
    return x._replace(**changes)


def wire(msg):
    """msg packed and parsed by pymavlink, as a ground station reads it."""
    return mavlink_dev.MAVLink(None).decode(bytearray(msg.pack(MAVLINK)))


def test_each_row_is_the_message_it_names_and_encodes_it():
    for mid, st in streams.STREAMS.items():
        assert getattr(mavlink_dev, f"MAVLINK_MSG_ID_{st.name}") == mid
    full = snap(ref=fixed_point(1.0, 2.0, 3.0, 0.0).r(0.0), debug=(0.0,) * 21,
                v=modes.Vehicle(armed=True))  # fmt: skip
    for st in streams.STREAMS.values():
        if st.name in ("GPS_RAW_INT", "HIGHRES_IMU", "SCALED_IMU"):
            continue  # relays of the simulator's messages: below
        msg = st.encode(full)
        msg = msg[-1] if isinstance(msg, list) else msg  # QL_LAWS after its named values
        assert msg is not None and wire(msg).get_type() == st.name


def test_the_laws_internals_go_by_name_beside_ql_laws_of_the_same_instant():
    internals = (("ex", 0.5), ("ey", -0.25), ("ez", 1.0), ("a", 2.0), ("b", 3.0), ("c", 4.0))
    debug = tuple(float(i) for i in range(21))
    msgs = [wire(m) for m in streams.laws(snap(internals=internals, debug=debug,
                                                v=modes.Vehicle(armed=True)))]  # fmt: skip
    named, ql = msgs[:-1], msgs[-1]
    assert [(m.get_type(), m.name, m.value) for m in named] == [
        ("NAMED_VALUE_FLOAT", n, pytest.approx(v)) for n, v in internals
    ]
    assert {m.time_boot_ms for m in named} == {ql.time_usec // 1000} == {12500}
    assert (ql.name, ql.array_id) == ("QL_LAWS", 1)
    # Slots 0-4: the first five internals; then codec.DEBUG_FIELDS[5:]; the rest zero.
    assert list(ql.data[:26]) == pytest.approx([0.5, -0.25, 1.0, 2.0, 3.0, *debug])
    assert not any(ql.data[26:])
    pid = [wire(m) for m in streams.laws(snap(debug=debug, v=modes.Vehicle(armed=True)))]
    assert len(pid) == 1 and list(pid[0].data[:5]) == [0.0] * 5  # a law without internals
    hybrid = tuple(zip(("sigma1", "sigma2", "sigma3", "xi1", "xi2"), (0.1,) * 5, strict=True))
    alone = streams.laws(snap(internals=hybrid, debug=debug, v=modes.Vehicle(armed=True)))
    assert [wire(m).get_type() for m in alone] == ["DEBUG_FLOAT_ARRAY"]  # its slots name them


def test_nothing_is_sent_of_what_is_not_there_yet():
    empty = snap(s=None, battery=battery.Battery())
    for name in ("ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "VFR_HUD", "ODOMETRY",
                 "BATTERY_STATUS", "GPS_RAW_INT", "HIGHRES_IMU", "POSITION_TARGET_LOCAL_NED",
                 "DEBUG_FLOAT_ARRAY"):  # fmt: skip
        mid = getattr(mavlink_dev, f"MAVLINK_MSG_ID_{name}")
        assert streams.STREAMS[mid].encode(empty) is None, name


def test_a_climb_north_reads_as_px4_reports_it():
    lp = wire(streams.local_position(snap()))
    assert (lp.x, lp.y, lp.z) == pytest.approx((4.0, 3.0, -10.0))  # NED: north, east, down
    assert (lp.vx, lp.vy, lp.vz) == pytest.approx((0.0, 0.5, -1.0))
    gp = wire(streams.global_position(snap()))
    assert gp.relative_alt == 10000 and gp.alt == 498000 and gp.vz == -100
    assert gp.hdg == 0  # north
    att = wire(streams.attitude(snap()))
    assert att.yaw == pytest.approx(0.0, abs=1e-6)  # NED yaw 0: north
    assert att.yawspeed == pytest.approx(-0.2)  # FRD: clockwise from above is positive
    hud = wire(streams.vfr_hud(snap()))
    assert hud.alt == pytest.approx(498.0) and hud.climb == pytest.approx(1.0)
    assert hud.throttle == 50 and hud.groundspeed == pytest.approx(0.5)


@pytest.mark.parametrize(("main", "sub", "manual", "guided"), [
    (modes.MAIN_AUTO, modes.SUB_MISSION, False, True),
    (modes.MAIN_OFFBOARD, modes.SUB_LOITER, False, True),
    (modes.MAIN_POSCTL, modes.SUB_LOITER, True, True),
    (modes.MAIN_ALTCTL, modes.SUB_LOITER, True, False),
])  # fmt: skip
def test_heartbeat_flags_as_px4_sets_them(main, sub, manual, guided):
    for armed in (False, True):
        v = modes.Vehicle(armed=armed, main_mode=main, sub_mode=sub)
        hb = wire(streams.heartbeat(snap(v=v)))
        f = hb.base_mode
        assert bool(f & mavlink2.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED) == manual
        assert bool(f & mavlink2.MAV_MODE_FLAG_AUTO_ENABLED) == (not manual)
        assert bool(f & mavlink2.MAV_MODE_FLAG_GUIDED_ENABLED) == guided
        assert bool(f & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED) == armed
        assert f & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and hb.custom_mode == v.custom_mode
        assert hb.system_status == (mavlink2.MAV_STATE_ACTIVE if armed
                                    else mavlink2.MAV_STATE_STANDBY)  # fmt: skip


def test_sys_status_says_when_the_vehicle_may_arm_and_what_is_unhealthy():
    prearm, gps = mavlink2.MAV_SYS_STATUS_PREARM_CHECK, mavlink2.MAV_SYS_STATUS_SENSOR_GPS
    bat = mavlink2.MAV_SYS_STATUS_SENSOR_BATTERY
    ok = wire(streams.sys_status(snap()))
    assert ok.onboard_control_sensors_health & (prearm | gps | bat) == prearm | gps | bat
    refused = wire(streams.sys_status(snap(armable=False, failures=failures.Failures(gps_off=True),
                                           battery_level=battery.CHARGE_CRITICAL)))  # fmt: skip
    assert refused.onboard_control_sensors_health & (prearm | gps | bat) == 0
    assert refused.onboard_control_sensors_present & (prearm | gps | bat) == prearm | gps | bat
    # A sensor that delivers nothing is unhealthy; stuck or garbage, the vehicle cannot tell.
    gyro = mavlink2.MAV_SYS_STATUS_SENSOR_3D_GYRO
    baro = mavlink2.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    failed = failures.Failures(sensors=((failures.GYRO, failures.OFF),
                                        (failures.BARO, failures.STUCK)))  # fmt: skip
    health = wire(streams.sys_status(snap(failures=failed))).onboard_control_sensors_health
    assert (health & gyro, health & baro) == (0, baro)


def test_the_failed_gps_reports_no_fix():
    hil_gps = mavlink2.MAVLink_hil_gps_message(1, 3, 473977420, 85455940, 488000, 30, 40, 0, 0,
                                               0, 0, 0, 12)  # fmt: skip
    assert wire(streams.gps_raw_int(snap(gps=hil_gps))).fix_type == 3
    off = wire(streams.gps_raw_int(snap(gps=hil_gps, failures=failures.Failures(gps_off=True))))
    assert off.fix_type == mavlink2.GPS_FIX_TYPE_NO_FIX and off.satellites_visible == 0


def test_modes_offered_and_the_current_one():
    offered = streams.available_modes(0)
    assert len(offered) == len(flight_modes.MODES)
    assert [m.mode_index for m in offered] == list(range(1, len(offered) + 1))
    mission = modes.Vehicle(main_mode=modes.MAIN_AUTO, sub_mode=modes.SUB_MISSION)
    cm = streams.current_mode(snap(v=mission))
    assert cm.standard_mode == mavlink_dev.MAV_STANDARD_MODE_MISSION
    assert cm.custom_mode == mission.custom_mode


def test_the_schedule_keeps_each_rate_and_obeys_set_message_interval():
    sch = streams.Schedule()
    att = mavlink2.MAVLINK_MSG_ID_ATTITUDE
    odo = mavlink2.MAVLINK_MSG_ID_ODOMETRY
    sch.set(odo, 100_000)  # on request only by default: 10 Hz now
    sch.set(mavlink2.MAVLINK_MSG_ID_HEARTBEAT, -1)  # stopped
    counts: dict[int, int] = {}
    for k in range(10_000):  # 10 s in 1 ms steps
        for mid in sch.due(k * 1e-3)[0]:
            counts[mid] = counts.get(mid, 0) + 1
    assert counts[att] == 200 and counts[odo] == 100  # 20 Hz, 10 Hz
    assert mavlink2.MAVLINK_MSG_ID_HEARTBEAT not in counts
    sch.set(odo, 0)  # the default again: on request only
    assert odo not in sch.due(20.0)[0]
