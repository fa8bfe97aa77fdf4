"""The offboard setpoint decoders, frame by frame and mask bit by mask bit, on pymavlink's own
messages (no socket): what each frame of common.xml means, in the paper's frame (ENU)."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from quadlink.common.frames import Home
from quadlink.controller import setpoints
from quadlink.controller.shaping import AttitudeSetpoint, Setpoint

HOME = Home(47.397742, 8.545594, 488.0)
# The vehicle at x 10 (east), y 20 (north), z 5 (up), heading east (psi 0: NED yaw pi/2).
S = (10.0, 20.0, 5.0, 0.0, 0.0, 0.0) + (0.0,) * 6
NAN = float("nan")


def local(frame, mask=0, p=(0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0), a=(0.0, 0.0, 0.0), yaw=0.0,
          yaw_rate=0.0):  # fmt: skip
    return mavlink2.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, frame, mask, *p, *v, *a, yaw, yaw_rate)  # fmt: skip


def close(a, b):
    return a is not None and all(
        math.isclose(x, y, abs_tol=1e-9) for x, y in zip(a, b, strict=True)
    )


def test_local_ned_is_the_paper_frame_turned():
    sp = setpoints.local_ned(local(mavlink2.MAV_FRAME_LOCAL_NED, p=(1.0, 2.0, -3.0),
                                   v=(0.5, 0.0, -1.0), a=(0.0, 0.2, 0.0)), S)  # fmt: skip
    assert isinstance(sp, Setpoint)
    assert close(sp.p, (2.0, 1.0, 3.0)) and close(sp.v, (0.0, 0.5, 1.0))
    assert close(sp.a, (0.2, 0.0, 0.0))
    assert math.isclose(sp.psi, math.pi / 2) and sp.psi_rate == 0.0  # NED yaw 0: north


def test_local_offset_ned_is_from_where_the_vehicle_is():
    sp = setpoints.local_ned(local(mavlink2.MAV_FRAME_LOCAL_OFFSET_NED, p=(1.0, 0.0, -2.0),
                                   v=(1.0, 0.0, 0.0)), S)  # fmt: skip
    assert close(sp.p, (10.0, 21.0, 7.0))
    assert close(sp.v, (0.0, 1.0, 0.0))  # velocity stays in the NED axes


def test_body_ned_keeps_the_position_and_turns_velocity_by_the_heading():
    sp = setpoints.local_ned(local(mavlink2.MAV_FRAME_BODY_NED, p=(1.0, 0.0, 0.0),
                                   v=(1.0, 0.0, 0.0), a=(0.0, 1.0, 0.0)), S)  # fmt: skip
    assert close(sp.p, (0.0, 1.0, 0.0))  # absolute, as LOCAL_NED
    assert close(sp.v, (1.0, 0.0, 0.0))  # forward: east, where the nose points
    assert close(sp.a, (0.0, -1.0, 0.0))  # right of east: south


@pytest.mark.parametrize("frame", [mavlink2.MAV_FRAME_BODY_OFFSET_NED, mavlink2.MAV_FRAME_BODY_FRD])
def test_body_offset_frames_are_all_from_the_vehicle_in_its_heading_frame(frame):
    sp = setpoints.local_ned(local(frame, p=(2.0, 1.0, -1.0), v=(1.0, 0.0, 0.0)), S)
    assert close(sp.p, (12.0, 19.0, 6.0))  # 2 m forward (east), 1 m right (south), 1 m up
    assert close(sp.v, (1.0, 0.0, 0.0))


@pytest.mark.parametrize("frame", [mavlink2.MAV_FRAME_GLOBAL, mavlink2.MAV_FRAME_LOCAL_ENU,
                                   mavlink2.MAV_FRAME_GLOBAL_INT, 99])  # fmt: skip
def test_other_frames_are_refused_with_a_reason(frame):
    assert setpoints.local_ned(local(frame), S) == f"setpoint frame {frame} refused"


GROUPS = {"p": (1, 2, 4), "v": (8, 16, 32), "a": (64, 128, 256)}


@pytest.mark.parametrize("part", GROUPS)
def test_a_part_is_ignored_only_with_all_three_bits(part):
    bits = GROUPS[part]
    for bit in bits:  # any one bit alone: the part still counts
        sp = setpoints.local_ned(local(mavlink2.MAV_FRAME_LOCAL_NED, mask=bit), S)
        assert getattr(sp, part) is not None
    sp = setpoints.local_ned(local(mavlink2.MAV_FRAME_LOCAL_NED, mask=sum(bits)), S)
    assert getattr(sp, part) is None
    assert all(getattr(sp, other) is not None for other in GROUPS if other != part)


def test_yaw_and_yaw_rate_bits_and_non_finite_values():
    sp = setpoints.local_ned(local(mavlink2.MAV_FRAME_LOCAL_NED, mask=1024, yaw_rate=0.5), S)
    assert sp.psi is None and sp.psi_rate == -0.5  # NED's z is down
    sp = setpoints.local_ned(local(mavlink2.MAV_FRAME_LOCAL_NED, mask=2048, yaw=math.pi / 2), S)
    assert math.isclose(sp.psi, 0.0, abs_tol=1e-12) and sp.psi_rate is None
    sp = setpoints.local_ned(local(mavlink2.MAV_FRAME_LOCAL_NED, p=(NAN, 0.0, 0.0), yaw=NAN,
                                   yaw_rate=NAN), S)  # fmt: skip
    assert sp.p is None and sp.psi is None and sp.psi_rate is None and sp.v is not None


def global_sp(frame, lat, lon, alt, mask=0, v=(0.0, 0.0, 0.0)):
    return mavlink2.MAVLink_set_position_target_global_int_message(
        0, 1, 1, frame, mask, lat, lon, alt, *v, 0.0, 0.0, 0.0, 0.0, 0.0)  # fmt: skip


HOME_E7 = (round(HOME.lat_deg * 1e7), round(HOME.lon_deg * 1e7))


@pytest.mark.parametrize(("frame", "alt"), [
    (mavlink2.MAV_FRAME_GLOBAL_INT, HOME.alt_m + 10.0),
    (mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 10.0),
    (mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, 10.0),  # the ground is flat at home's altitude
])  # fmt: skip
def test_global_setpoints_at_home_are_straight_above_it(frame, alt):
    sp = setpoints.global_int(global_sp(frame, *HOME_E7, alt, v=(1.0, 0.0, 0.0)), S, HOME)
    assert close(sp.p, (0.0, 0.0, 10.0)) and close(sp.v, (0.0, 1.0, 0.0))


def test_a_global_setpoint_without_a_position_leaves_it_out():
    rel = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    for lat, lon in ((0, 0), (2**31 - 1, 2**31 - 1)):
        assert setpoints.global_int(global_sp(rel, lat, lon, 10.0), S, HOME).p is None
    assert setpoints.global_int(global_sp(rel, *HOME_E7, NAN), S, HOME).p is None
    assert setpoints.global_int(global_sp(rel, *HOME_E7, 10.0, mask=7), S, HOME).p is None
    assert setpoints.global_int(global_sp(mavlink2.MAV_FRAME_LOCAL_NED, *HOME_E7, 1.0), S,
                                HOME) == "setpoint frame 1 refused"  # fmt: skip


def attitude(mask=0, q=(1.0, 0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0), thrust=0.5):
    return mavlink2.MAVLink_set_attitude_target_message(0, 1, 1, mask, q, *rates, thrust)


def test_an_attitude_target_in_the_paper_frame():
    c = math.cos(math.pi / 8)
    q = (c, 0.0, 0.0, math.sin(math.pi / 8))  # NED yaw 45 deg: north-east
    sp = setpoints.attitude_target(attitude(q=q, rates=(0.0, 0.0, 0.3), thrust=0.6), S)
    assert isinstance(sp, AttitudeSetpoint)
    assert close(sp.angles, (0.0, 0.0, math.pi / 4)) and sp.thrust == 0.6
    assert close(sp.rates, (0.0, 0.0, -0.3))  # FRD's yaw rate is clockwise from above


def test_attitude_target_mask_bits():
    rates = (0.1, 0.2, 0.3)
    assert setpoints.attitude_target(attitude(mask=128, q=(NAN,) * 4), S).angles is None
    for bit, i in ((1, 0), (2, 1), (4, 2)):
        sp = setpoints.attitude_target(attitude(mask=bit, rates=rates), S)
        full = setpoints.attitude_target(attitude(rates=rates), S)
        assert sp.rates[i] == 0.0 and full.rates[i] != 0.0
    assert setpoints.attitude_target(attitude(mask=64), S).thrust is None
    assert setpoints.attitude_target(attitude(thrust=NAN), S).thrust is None


def test_a_quaternion_that_is_not_a_rotation_is_refused():
    for q in ((2.0, 0.0, 0.0, 0.0), (NAN, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0)):
        assert setpoints.attitude_target(attitude(q=q), S) == (
            "attitude setpoint refused: not a unit quaternion")  # fmt: skip
