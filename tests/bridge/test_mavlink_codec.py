"""The codec round-trips within the wire's quantisation, holds known values, and clips int16
fields instead of wrapping them."""

from __future__ import annotations

from math import degrees, nan

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from quadlink.common import mavlink_codec as codec
from quadlink.common.frames import Home, Readings, euler_from_quaternion, geodetic_to_ned, to_wire
from quadlink.sitl.dynamics import State

HOME = Home()
MAV = mavlink2.MAVLink(None, 1, 51)


def round_trip(name: str, fields: dict):
    """Pack with pymavlink (MAVLink 2) and parse back."""
    buf = getattr(mavlink2, f"MAVLink_{name}_message")(**fields).pack(MAV)
    assert buf[0] == 0xFD  # MAVLink 2 on the wire
    return mavlink2.MAVLink(None).parse_buffer(buf)[0]


pos = st.floats(-2000.0, 2000.0)
vel = st.floats(-100.0, 100.0)
ang = st.floats(-1.2, 1.2)


@given(
    st.tuples(pos, pos, st.floats(0.0, 500.0)),
    st.tuples(vel, vel, vel),
    ang,
    ang,
    st.floats(-3.1, 3.1),
)
def test_hil_state_quaternion_round_trips_within_quantisation(p, v, phi, theta, psi):
    s = State(*p, phi, theta, psi, *v)
    w = to_wire(s, (0.5, -0.2, 1.0), 9.8)
    fields, clips = codec.hil_state_quaternion(1000, w, HOME)
    m = round_trip("hil_state_quaternion", fields)
    n, e, d = geodetic_to_ned(m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3, HOME)
    # 1e-7 deg of latitude is 1.1 cm; of longitude at 47.4 deg, 0.75 cm; altitude 1 mm.
    assert (n, e, d) == pytest.approx(w.p_ned, abs=0.012)
    assert (m.vx / 100, m.vy / 100, m.vz / 100) == pytest.approx(w.v_ned, abs=0.0051)  # 1 cm/s
    assert euler_from_quaternion(tuple(m.attitude_quaternion)) == pytest.approx(
        w.euler_frd_ned, abs=1e-5
    )  # float32
    assert clips == 0


def test_one_metre_north_is_90_degE7():
    w = to_wire(State(y=1.0), (0.0, 0.0, 0.0), 9.8)  # +y in ENU is north
    fields, _ = codec.hil_state_quaternion(0, w, HOME)
    assert fields["lat"] - round(HOME.lat_deg * 1e7) == round(degrees(1 / 6378137) * 1e7) == 90


def test_speeds_beyond_int16_are_clipped_and_counted_not_wrapped():
    w = to_wire(State(x_dot=400.0), (0.0, 0.0, 0.0), 9.8)  # 400 m/s east = 40000 cm/s
    fields, clips = codec.hil_state_quaternion(0, w, HOME)
    assert fields["vy"] == 32767 and clips == 1
    gps, gps_clips = codec.hil_gps(0, w, HOME)
    assert gps["ve"] == 32767 and gps_clips == 1


def test_hil_sensor_fields_and_flags():
    w = to_wire(State(), (0.0, 0.0, 0.0), 9.8)
    r = Readings(w.specific_force_frd, w.omega_frd, (0.2, 0.0, 0.4), 955.0, 488.0, 11.8)
    f = codec.hil_sensor(4000, r)
    assert f["fields_updated"] == 0x1BFF and f["id"] == 0
    assert (f["xacc"], f["yacc"], f["zacc"]) == pytest.approx((0.0, 0.0, -9.8))
    m = round_trip("hil_sensor", f)
    assert m.fields_updated == 0x1BFF and m.abs_pressure == pytest.approx(955.0)
    assert codec.hil_sensor(0, r, reset=True)["fields_updated"] >> 31 == 1


def test_hil_gps_units_and_course():
    w = to_wire(State(x_dot=3.0, y_dot=4.0, z_dot=-1.0), (0.0, 0.0, 0.0), 9.8)  # 4 N, 3 E
    f, _ = codec.hil_gps(0, w, HOME)
    assert (f["vn"], f["ve"], f["vd"], f["vel"]) == (400, 300, 100, 500)
    assert f["cog"] == round(degrees(0.6435011087932844) * 100)  # atan2(3, 4)
    assert (f["eph"], f["epv"], f["fix_type"]) == (30, 40, 3)
    still, _ = codec.hil_gps(0, to_wire(State(), (0, 0, 0), 9.8), HOME)
    assert still["cog"] == 65535  # unknown when not moving


def test_the_receivers_relayed_as_px4_reports_them():
    """GPS_RAW_INT from HIL_GPS (accuracy in mm, DOPs unknown), HIGHRES_IMU as HIL_SENSOR,
    SCALED_IMU in mG, mrad/s, mgauss: at rest the accelerometer reads -1 g on z (FRD)."""
    w = to_wire(State(x_dot=3.0, y_dot=4.0), (0.0, 0.0, 0.0), 9.80665)
    g, _ = codec.hil_gps(123, w, HOME)
    raw = round_trip("gps_raw_int", codec.gps_raw_int(g))
    assert (raw.lat, raw.lon, raw.alt, raw.vel, raw.cog) == (g["lat"], g["lon"], g["alt"],
                                                             g["vel"], g["cog"])  # fmt: skip
    assert (raw.fix_type, raw.satellites_visible, raw.h_acc, raw.v_acc) == (3, 10, 300, 400)
    assert (raw.eph, raw.epv) == (65535, 65535)
    r = Readings(w.specific_force_frd, (0.01, -0.02, 0.03), (0.2, 0.0, 0.4), 955.0, 488.0, 11.8)
    s = codec.hil_sensor(4000, r)
    hi = round_trip("highres_imu", codec.highres_imu(s))
    assert hi.zacc == pytest.approx(s["zacc"]) and hi.fields_updated == 0x1BFF
    sc = round_trip("scaled_imu", codec.scaled_imu(7, s))
    assert (sc.xacc, sc.yacc, sc.zacc) == (0, 0, -1000)
    assert (sc.xgyro, sc.ygyro, sc.zgyro, sc.xmag, sc.zmag) == (10, -20, 30, 200, 400)
    assert sc.temperature == 1180


@pytest.mark.parametrize(
    ("controls", "u", "clamped", "nonfinite"),
    [
        ([0.5, 0.6, 0.7, 0.8], (0.5, 0.6, 0.7, 0.8), 0, 0),
        ([1.5, -0.2, 0.5, 0.5], (1.0, 0.0, 0.5, 0.5), 2, 0),
        ([nan, 0.5, 0.5, 0.5], None, 0, 1),
        ([0.5, float("inf"), 0.5, float("-inf")], None, 0, 2),
    ],
)
def test_actuator_controls_are_validated(controls, u, clamped, nonfinite):
    cmd = codec.decode_actuator_controls([*controls, *([0.0] * 12)], 129)
    assert (cmd.u, cmd.clamped, cmd.nonfinite, cmd.armed) == (u, clamped, nonfinite,
                                                              u is not None)  # fmt: skip


def test_actuator_controls_as_px4_sends_them():
    f = codec.actuator_controls(4000, (0.1, 0.2, 0.3, 0.4), armed=True)
    m = round_trip("hil_actuator_controls", f)
    assert (m.mode, m.flags, m.time_usec) == (129, 1, 4000)
    assert list(m.controls[:4]) == pytest.approx([0.1, 0.2, 0.3, 0.4])
    assert codec.actuator_controls(0, (0.0,) * 4, armed=False)["mode"] == 1
