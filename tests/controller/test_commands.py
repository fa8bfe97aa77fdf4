"""Commands as one value and the guided commands' targets, read as PX4 reads their parameters,
from messages framed and parsed by pymavlink (no socket)."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from quadlink.common.frames import Home
from quadlink.controller import commands, geofence
from quadlink.controller.params import VehicleConfig

HOME = Home(47.397742, 8.545594, 488.0)
HOME_E7 = (round(HOME.lat_deg * 1e7), round(HOME.lon_deg * 1e7))
NAN = float("nan")
S = (3.0, 4.0, 5.0, 0.0, 0.0, 0.7) + (0.0,) * 6  # x, y, z [m], heading psi 0.7 rad
VC = VehicleConfig()
GCS = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)


def framed(msg):
    """msg as a vehicle receives it: packed and parsed by pymavlink."""
    return mavlink2.MAVLink(None).decode(bytearray(msg.pack(GCS)))


def long(cmd, *p):
    p = (*p, *([NAN] * (7 - len(p))))
    return commands.command_of(framed(mavlink2.MAVLink_command_long_message(1, 1, cmd, 0, *p)))


def cint(cmd, frame, p1_4, x, y, z):
    return commands.command_of(framed(mavlink2.MAVLink_command_int_message(
        1, 1, frame, cmd, 0, 0, *p1_4, x, y, z)))  # fmt: skip


def test_command_long_and_command_int_are_one_value():
    c = long(mavlink2.MAV_CMD_NAV_TAKEOFF, 1.0, 2.0, 3.0, 4.0, 47.5, 8.5, 500.0)
    assert c.command == mavlink2.MAV_CMD_NAV_TAKEOFF and not c.is_int
    assert c.params[:4] == (1.0, 2.0, 3.0, 4.0) and c.source == (255, 190)
    assert c.frame == mavlink2.MAV_FRAME_GLOBAL
    i = cint(mavlink2.MAV_CMD_DO_REPOSITION, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
             (1.0, 0.0, 0.0, NAN), 475_000_000, 85_000_000, 10.0)  # fmt: skip
    assert i.is_int and i.frame == mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    assert i.params[4:] == (475_000_000.0, 85_000_000.0, 10.0)


def test_positions_and_what_leaves_them_unset():
    rel = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    assert commands.position(cint(0, rel, (0, 0, 0, 0), 475_000_000, 85_000_000, 3.0)) == (
        rel, (475_000_000, 85_000_000), 3.0)  # fmt: skip
    for x, y in ((0, 0), (2**31 - 1, 2**31 - 1)):
        assert commands.position(cint(0, rel, (0, 0, 0, 0), x, y, 3.0))[1] is None
    assert commands.position(long(0, 0, 0, 0, 0, 47.5, 8.5, 9.0)) == (0, (475_000_000, 85_000_000),
                                                                     9.0)  # fmt: skip
    for lat, lon in ((NAN, 8.5), (0.0, 0.0)):
        assert commands.position(long(0, 0, 0, 0, 0, lat, lon, 9.0))[1] is None


def test_takeoff_altitudes_as_px4_reads_them():
    tk = mavlink2.MAV_CMD_NAV_TAKEOFF
    amsl = long(tk, *([NAN] * 6), HOME.alt_m + 12.0)
    assert math.isclose(commands.takeoff_target(amsl, S, HOME, VC, True, 0.0), 12.0)
    rel = cint(tk, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, (NAN,) * 4, 0, 0, 7.0)
    assert commands.takeoff_target(rel, S, HOME, VC, True, 0.0) == 7.0
    unset = long(tk)  # MAVSDK's PX4 take-off: MIS_TAKEOFF_ALT above the vehicle
    assert commands.takeoff_target(unset, S, HOME, VC, True, 0.0) == S[2] + VC.takeoff_alt_m
    assert commands.takeoff_target(None, S, HOME, VC, True, 0.0) == S[2] + VC.takeoff_alt_m
    down = long(tk, *([NAN] * 6), HOME.alt_m + 1.0)  # below the vehicle's 5 m
    assert commands.takeoff_target(down, S, HOME, VC, True, 0.0) == S[2]
    assert math.isclose(commands.takeoff_target(down, S, HOME, VC, False, 0.0), 1.0)
    assert commands.takeoff_target(amsl, S, HOME, VC, True, 10.0) == 10.0  # GF_MAX_VER_DIST


def reposition(p1=NAN, p4=NAN, x=0, y=0, z=NAN, frame=mavlink2.MAV_FRAME_GLOBAL_INT):
    return cint(mavlink2.MAV_CMD_DO_REPOSITION, frame, (p1, 0.0, 0.0, p4), x, y, z)


def test_reposition_with_nothing_set_is_a_pause():
    assert commands.reposition_target(reposition(), S, HOME, VC, geofence.Fence()) == "pause"


def test_reposition_keeps_what_is_unset_and_reads_the_speed_and_heading():
    r = commands.reposition_target(reposition(z=HOME.alt_m + 8.0), S, HOME, VC, geofence.Fence())
    assert r.point[:2] == S[:2] and math.isclose(r.point[2], 8.0) and r.point[3] == S[5]
    assert r.speed == VC.cruise_speed
    r = commands.reposition_target(reposition(p1=3.0, p4=0.0, x=HOME_E7[0], y=HOME_E7[1]), S,
                                   HOME, VC, geofence.Fence())  # fmt: skip
    assert math.hypot(*r.point[:2]) < 1e-6 and r.point[2] == S[2]  # over home, this altitude
    assert r.speed == 3.0 and math.isclose(r.point[3], math.pi / 2)  # NED yaw 0: north
    fast = commands.reposition_target(reposition(p1=50.0, z=500.0), S, HOME, VC, geofence.Fence())
    assert fast.speed == VC.vel_max_xy


def test_reposition_is_clamped_into_the_fence_or_refused_outside_it():
    far_north = HOME_E7[0] + 9000  # about 100 m north of home
    fence = geofence.Fence((), 50.0, 0.0)
    r = commands.reposition_target(reposition(x=far_north, y=HOME_E7[1], z=HOME.alt_m + 5.0), S,
                                   HOME, VC, fence)  # fmt: skip
    assert math.isclose(math.hypot(*r.point[:2]), 50.0) and abs(r.point[0]) < 1e-6
    keep_out = geofence.Zone(False, (), (0.0, 0.0), 200.0)  # an exclusion circle round home
    refused = commands.reposition_target(reposition(x=far_north, y=HOME_E7[1], z=500.0), S,
                                         HOME, VC, geofence.Fence((keep_out,)))  # fmt: skip
    assert refused == "reposition refused: outside the geofence"
    local = commands.reposition_target(reposition(z=1.0, frame=mavlink2.MAV_FRAME_LOCAL_NED), S,
                                       HOME, VC, geofence.Fence())  # fmt: skip
    assert local == "reposition frame 1 refused"


def test_orbit_direction_speed_heading_and_centre():
    orbit = mavlink2.MAV_CMD_DO_ORBIT
    cw = commands.orbit_target(long(orbit, 10.0, 2.0, 3.0), S, HOME, 0.0)
    assert cw.radius == 10.0 and cw.rate == -2.0 and cw.yaw == "tangent"  # clockwise: rate < 0
    assert cw.centre == S[:2] and cw.alt == S[2]  # unset centre: here, at this altitude
    ccw = commands.orbit_target(long(orbit, -4.0, NAN, NAN), S, HOME, 0.0)
    assert ccw.radius == 4.0 and ccw.rate == commands.ORBIT_SPEED and ccw.yaw == "centre"
    assert commands.orbit_target(long(orbit), S, HOME, 0.0).radius == commands.ORBIT_RADIUS_M
    assert commands.orbit_target(long(orbit, 5.0, 1.0, 2.0), S, HOME, 0.0).yaw == "hold"
    at_home = commands.orbit_target(long(orbit, 5.0, 1.0, 0.0, NAN, HOME.lat_deg, HOME.lon_deg,
                                         HOME.alt_m + 30.0), S, HOME, 20.0)  # fmt: skip
    # COMMAND_LONG carries degrees as float32: about 0.5 m at this latitude
    assert math.hypot(*at_home.centre) < 0.5 and at_home.alt == 20.0  # capped by the fence


def test_roi_set_cleared_and_refused():
    loc = cint(mavlink2.MAV_CMD_DO_SET_ROI_LOCATION, mavlink2.MAV_FRAME_GLOBAL_INT,
               (0, 0, 0, 0), *HOME_E7, HOME.alt_m)  # fmt: skip
    x, y = commands.roi_target(loc, HOME)
    assert math.hypot(x, y) < 0.01
    assert commands.roi_target(long(mavlink2.MAV_CMD_DO_SET_ROI_NONE), HOME) is None
    assert commands.roi_target(long(mavlink2.MAV_CMD_DO_SET_ROI, 0.0), HOME) is None
    assert commands.roi_target(long(mavlink2.MAV_CMD_DO_SET_ROI, 2.0), HOME) == (
        "ROI mode 2.0 not supported")  # fmt: skip
    unset = cint(mavlink2.MAV_CMD_DO_SET_ROI_LOCATION, mavlink2.MAV_FRAME_GLOBAL_INT,
                 (0, 0, 0, 0), 0, 0, 0.0)  # fmt: skip
    assert commands.roi_target(unset, HOME) == "ROI refused: no latitude and longitude"


@pytest.mark.parametrize(("kind", "speed", "expected"), [
    (0.0, 5.0, ("cruise_speed", 5.0)), (1.0, 5.0, ("cruise_speed", 5.0)),
    (2.0, 1.5, ("takeoff_speed", 1.5)), (3.0, 0.5, ("land_speed", 0.5)),
    (1.0, -1.0, None),  # no change
    (4.0, 5.0, "change speed refused: type 4.0, speed 5.0"),
    (0.5, 5.0, "change speed refused: type 0.5, speed 5.0"),
    (1.0, NAN, "change speed refused: type 1.0, speed nan"),
    (1.0, 13.0, "change speed refused: 13 m/s (0.1 to 12)"),
    (1.0, 0.05, "change speed refused: 0.05 m/s (0.1 to 12)"),
])  # fmt: skip
def test_change_speed(kind, speed, expected):
    assert commands.speed_target(kind, speed, VC.vel_max_xy) == expected


@pytest.mark.parametrize(("p", "kind"), [
    ((1, 0, 0, 0, 0), "gyro"), ((0, 1, 0, 0, 0), "mag"), ((0, 0, 0, 0, 1), "accel"),
    ((0, 0, 0, 0, 2), "level"), ((0, 0, 0, 0, 0), "cancel"), ((NAN, NAN, NAN, NAN, NAN), "cancel"),
    ((0, 0, 1, 0, 0), None),  # ground pressure: not supported
])  # fmt: skip
def test_calibration_kinds(p, kind):
    c = long(mavlink2.MAV_CMD_PREFLIGHT_CALIBRATION, *p)
    assert commands.calibration_kind(c) == kind


def test_the_speed_fields_are_vehicle_config_fields():
    for field in commands.SPEED_FIELDS:
        assert replace(VC, **{field: 0.123}) != VC
