"""The mission protocol against the controller process (sitl + controller, a pymavlink ground
station over UDP on 127.0.0.1): upload, download, refusals with their MISSION_ACK codes, retries
and abandoned uploads, clear and set current, and a mission flown item by item to the ground."""

from __future__ import annotations

import math
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from quadlink.common.frames import Home, enu_to_ned, ned_to_geodetic
from quadlink.controller import geofence as gf
from quadlink.controller import mission as ms
from tests.vehicle_stack import item_message, vehicle_stack

HOME = Home()


def at(x: float, y: float, z: float, command: int = ms.NAV_WAYPOINT, **params) -> ms.Item:
    """An item at (x east, y north, z up) [m] from home, altitude relative to home."""
    lat, lon, _ = ned_to_geodetic(enu_to_ned((x, y, z)), HOME)
    return ms.Item(ms.FRAME_GLOBAL_RELATIVE_ALT_INT, command, x=round(lat * 1e7),
                   y=round(lon * 1e7), z=z, **params)  # fmt: skip


TAKEOFF = ms.Item(ms.FRAME_GLOBAL_RELATIVE_ALT_INT, ms.NAV_TAKEOFF, z=3.0)
SQUARE = [TAKEOFF, at(4, 0, 3, param1=1.0), at(4, 4, 3, param1=1.0, param2=0.25),
          at(0, 4, 4, param1=1.0), at(0, 0, 3, param1=1.0), at(0, 0, 0, ms.NAV_LAND)]  # fmt: skip


def test_a_four_waypoint_mission_is_flown_item_by_item_lands_and_disarms(tmp_path):
    """Upload, download (unchanged), arm, AUTO.MISSION: MISSION_ITEM_REACHED for every item in
    order with the vehicle within the item's acceptance radius, MISSION_CURRENT ending
    COMPLETE, landed on the last item's spot and disarmed."""
    with vehicle_stack(tmp_path) as gcs:
        gcs.next("LOCAL_POSITION_NED")
        assert gcs.upload(SQUARE).type == ms.ACCEPTED
        assert gcs.download() == SQUARE
        cur = gcs.next("MISSION_CURRENT", 3.0)
        assert (cur.total, cur.mission_state) == (len(SQUARE), 2)  # NOT_STARTED
        assert gcs.command(400, 1.0).result == 0
        assert gcs.command(176, 1.0, 4.0, 4.0).result == 0  # DO_SET_MODE AUTO.MISSION
        for seq, it in enumerate(SQUARE):
            gcs.next("MISSION_ITEM_REACHED", 60.0, lambda m, seq=seq: m.seq == seq)
            # The vehicle's own measure at that sim instant (telemetry runs on wall time).
            text = gcs.next("STATUSTEXT", 2.0, lambda m, seq=seq: f"item {seq} reached" in m.text)
            if it.command == ms.NAV_WAYPOINT:
                radius = it.param2 or ms.ACCEPTANCE_M
                assert float(text.text.split(", ")[1].split(" m")[0]) < radius, text.text
        assert [m.seq for m in gcs.seen if m.get_type() == "MISSION_ITEM_REACHED"] == list(
            range(len(SQUARE)))  # fmt: skip
        gcs.next("MISSION_CURRENT", 5.0, lambda m: m.mission_state == 5)  # COMPLETE
        gcs.next("HEARTBEAT", 30.0, lambda m: not m.base_mode & 128)  # landed: disarmed
        pos = gcs.next("LOCAL_POSITION_NED")
        assert math.hypot(pos.x, pos.y) < 0.2 and abs(pos.z) < 0.05
        texts = [m.text for m in gcs.seen if m.get_type() == "STATUSTEXT"]
        assert "mission: 6 items accepted" in texts
        assert "mission complete: landed" in texts and "landed: disarmed" in texts


@pytest.fixture
def vehicle(tmp_path):
    with vehicle_stack(tmp_path) as gcs:
        gcs.next("HEARTBEAT")
        yield gcs


@pytest.mark.parametrize("bad, result", [
    (ms.Item(ms.FRAME_MISSION, 183), ms.UNSUPPORTED),  # DO_SET_SERVO
    (at(2, 2, 3)._replace(frame=1), ms.UNSUPPORTED_FRAME),  # LOCAL_NED
    (at(2, 2, 3, param1=math.nan), ms.INVALID_PARAM1),
    (at(2, 2, math.nan), ms.INVALID_PARAM7),
])  # fmt: skip
def test_an_invalid_item_is_refused_with_its_code_and_the_old_mission_stays(vehicle, bad, result):
    gcs = vehicle
    good = [TAKEOFF, at(1, 1, 3)]
    assert gcs.upload(good).type == ms.ACCEPTED
    ack = gcs.upload([TAKEOFF, bad, at(3, 3, 3)])
    assert ack.type == result
    assert gcs.next("STATUSTEXT", 2.0, lambda m: m.text.startswith("item 1")).severity == 4
    assert gcs.download() == good


def test_the_geofence_refuses_a_mission_that_leaves_it(vehicle):
    gcs = vehicle
    gcs.send(mavlink2.MAVLink_param_set_message(1, 1, b"GF_MAX_HOR_DIST", 4.5, 9))
    gcs.next("PARAM_VALUE", 3.0, lambda m: m.param_id == "GF_MAX_HOR_DIST" and m.param_value > 4)
    assert gcs.upload([TAKEOFF, at(4, 0, 3)]).type == ms.ACCEPTED
    assert gcs.upload([TAKEOFF, at(4, 0, 3), at(8, 0, 3)]).type == ms.DENIED
    assert "geofence" in gcs.next("STATUSTEXT", 2.0, lambda m: "item 2" in m.text).text
    spiral = ms.Item(ms.FRAME_MISSION, ms.QL_SCENARIO, param1=2)  # a = 5 m: outside
    assert gcs.upload([spiral]).type == ms.DENIED
    assert len(gcs.download()) == 2


FENCE, RALLY = 1, 2  # MAV_MISSION_TYPE


def test_fence_and_rally_lists_are_their_own_lists_over_the_mission_protocol(vehicle):
    """Each list uploads and downloads by its mission_type without touching the others; an
    uploaded exclusion zone refuses a mission through it (and the fence can be fixed after);
    a fence that cannot be enforced is refused and the old one stays; MISSION_CLEAR_ALL of type
    ALL clears all three."""
    gcs = vehicle
    square = [at(x, y, 0, gf.POLYGON_INCLUSION, param1=4)
              for x, y in ((-20, -20), (20, -20), (20, 20), (-20, 20))]  # fmt: skip
    hole = at(8, 0, 0, gf.CIRCLE_EXCLUSION, param1=2.0)
    rally = [at(10, 10, 5, gf.RALLY_POINT), at(-10, 0, 5, gf.RALLY_POINT)]
    assert gcs.upload([TAKEOFF, at(8, 0, 3)]).type == ms.ACCEPTED
    assert gcs.upload([*square, hole], mission_type=FENCE).type == ms.ACCEPTED
    assert gcs.upload(rally, mission_type=RALLY).type == ms.ACCEPTED
    assert gcs.download(FENCE) == [*square, hole]
    assert gcs.download(RALLY) == rally
    assert gcs.download() == [TAKEOFF, at(8, 0, 3)]  # checked before the fence came
    assert gcs.upload([TAKEOFF, at(8, 0, 3)]).type == ms.DENIED  # now it is in the hole
    assert gcs.upload([TAKEOFF, at(8, 4, 3)]).type == ms.ACCEPTED
    # A polygon cut short: refused with its code, the fence as it was.
    ack = gcs.upload(square[:3], mission_type=FENCE)
    assert (ack.type, ack.mission_type) == (ms.INVALID_PARAM1, FENCE)
    assert gcs.download(FENCE) == [*square, hole]
    gcs.send(mavlink2.MAVLink_mission_clear_all_message(1, 1, 255))  # MAV_MISSION_TYPE_ALL
    assert gcs.next("MISSION_ACK", 2.0).type == ms.ACCEPTED
    assert gcs.download() == gcs.download(FENCE) == gcs.download(RALLY) == []


def test_a_lost_item_is_asked_again_and_an_abandoned_upload_dropped(vehicle):
    """MISSION_REQUEST_INT again after about 1 s without an answer, five times, then MISSION_ACK
    OPERATION_CANCELLED; the old mission stays. An item sent again after the final ACK is
    answered with the same ACK."""
    gcs = vehicle
    assert gcs.upload([TAKEOFF]).type == ms.ACCEPTED
    gcs.send(item_message(0, TAKEOFF))  # our ACK was "lost": the item again
    assert gcs.next("MISSION_ACK", 2.0).type == ms.ACCEPTED
    gcs.send(mavlink2.MAVLink_mission_count_message(1, 1, 2, 0))
    gcs.next("MISSION_REQUEST_INT", 2.0, lambda m: m.seq == 0)
    t0 = time.monotonic()
    gcs.next("MISSION_REQUEST_INT", 3.0, lambda m: m.seq == 0)  # not answered: asked again
    assert 0.7 < time.monotonic() - t0 < 2.0
    gcs.send(item_message(0, TAKEOFF))
    gcs.next("MISSION_REQUEST_INT", 2.0, lambda m: m.seq == 1)
    ack = gcs.next("MISSION_ACK", 10.0)  # silence from here on
    assert ack.type == ms.OPERATION_CANCELLED
    asked = [m.seq for m in gcs.seen if m.get_type() == "MISSION_REQUEST_INT"]
    assert asked.count(1) == 1 + 5  # the request and five retries
    assert "timed out" in gcs.next("STATUSTEXT", 2.0, lambda m: "upload" in m.text).text
    assert gcs.download() == [TAKEOFF]


def test_set_current_and_clear(vehicle):
    gcs = vehicle
    assert gcs.upload(SQUARE).type == ms.ACCEPTED
    gcs.send(mavlink2.MAVLink_mission_set_current_message(1, 1, 3))
    gcs.next("MISSION_CURRENT", 2.0, lambda m: m.seq == 3)
    assert gcs.command(224, 2.0).result == 0  # DO_SET_MISSION_CURRENT
    gcs.next("MISSION_CURRENT", 2.0, lambda m: m.seq == 2)
    assert gcs.command(224, 9.0).result == 2  # no item 9: DENIED
    gcs.send(mavlink2.MAVLink_mission_clear_all_message(1, 1, 0))
    assert gcs.next("MISSION_ACK", 2.0).type == ms.ACCEPTED
    assert gcs.download() == []
    gcs.next("MISSION_CURRENT", 3.0, lambda m: m.total == 0 and m.mission_state == 1)


def test_reposition_message_intervals_and_return_to_launch(vehicle):
    """NAV_TAKEOFF and DO_REPOSITION as COMMAND_INT with relative altitudes fly there and hold;
    GET_MESSAGE_INTERVAL reads the streams' rates; NAV_RETURN_TO_LAUNCH brings the vehicle home,
    where it lands."""
    gcs = vehicle
    assert gcs.command(510, 33.0).result == 0  # GET_MESSAGE_INTERVAL GLOBAL_POSITION_INT
    assert gcs.next("MESSAGE_INTERVAL", 2.0).interval_us == 100_000
    gcs.next("LOCAL_POSITION_NED")
    assert gcs.command(400, 1.0).result == 0
    gcs.send(mavlink2.MAVLink_command_int_message(
        1, 1, ms.FRAME_GLOBAL_RELATIVE_ALT_INT, 22, 0, 0, *[math.nan] * 4, 0, 0, 3.0))  # fmt: skip
    assert gcs.next("COMMAND_ACK", 2.0, lambda m: m.command == 22).result == 0
    gcs.next("STATUSTEXT", 30.0, lambda m: "takeoff complete" in m.text)
    assert gcs.next("POSITION_TARGET_LOCAL_NED", 2.0).z == pytest.approx(-3.0, abs=1e-3)
    target = at(3, 2, 4)
    gcs.send(mavlink2.MAVLink_command_int_message(
        1, 1, ms.FRAME_GLOBAL_RELATIVE_ALT_INT, 192, 0, 0, -1.0, 0, 0, math.nan, target.x,
        target.y, 4.0))  # fmt: skip
    assert gcs.next("COMMAND_ACK", 2.0, lambda m: m.command == 192).result == 0
    gcs.next("LOCAL_POSITION_NED", 30.0, lambda m: math.dist((m.x, m.y, m.z), (2, 3, -4)) < 0.15)
    assert gcs.command(20).result == 0  # NAV_RETURN_TO_LAUNCH
    gcs.next("HEARTBEAT", 60.0, lambda m: not m.base_mode & 128)  # landed and disarmed
    pos = gcs.next("LOCAL_POSITION_NED")
    assert math.hypot(pos.x, pos.y) < 0.3 and abs(pos.z) < 0.05


@pytest.mark.parametrize("how", ["hold", "land", "return"])
def test_leaving_the_papers_spiral_at_speed_keeps_the_vehicle_upright(tmp_path, how):
    """A ground station's Hold (DO_SET_MODE AUTO.LOITER), LAND or RTL at the spiral's 10 m/s
    (RTL is also the failsafes' way out): the vehicle brakes first, staying upright (tilt under
    75 deg; the spiral itself flies at 64). A hold stops within 15 m and stays still; a landing
    comes down where it stopped, a return at home, and both disarm."""
    with vehicle_stack(tmp_path) as gcs:  # no mission uploaded: AUTO.MISSION flies the spiral
        gcs.next("LOCAL_POSITION_NED")
        # ATTITUDE at 1 kHz of wall time: on an idle machine lockstep runs at 40x, and at
        # 250 Hz a hold's braking (about 2 simulated seconds) gave 12 samples.
        assert gcs.command(511, 30.0, 1000.0).result == 0
        # LOCAL_POSITION_NED too: telemetry runs on wall time and lockstep at 25x, so at its
        # default 10 Hz the seconds at speed on the spiral can pass between two samples.
        assert gcs.command(511, 32.0, 4000.0).result == 0
        assert gcs.command(400, 1.0).result == 0
        assert gcs.command(176, 1.0, 4.0, 4.0).result == 0  # DO_SET_MODE AUTO.MISSION
        # On the spiral (climbing 0.4 m/s; past the step to its start), at speed.
        gcs.next("LOCAL_POSITION_NED", 60.0, lambda m: m.z < -3.0 and math.hypot(m.vx, m.vy) > 8)
        cmd = {"hold": (176, 1.0, 4.0, 3.0), "land": (21,), "return": (20,)}[how]
        assert gcs.command(*cmd).result == 0
        start = len(gcs.seen)
        fast = gcs.next("LOCAL_POSITION_NED")
        if how == "hold":
            still = gcs.next("LOCAL_POSITION_NED", 30.0,
                             lambda m: math.sqrt(m.vx**2 + m.vy**2 + m.vz**2) < 0.05)  # fmt: skip
        else:
            gcs.next("HEARTBEAT", 60.0, lambda m: not m.base_mode & 128)  # landed: disarmed
            still = gcs.next("LOCAL_POSITION_NED")
        tilts = [math.degrees(math.hypot(m.roll, m.pitch)) for m in gcs.seen[start:]
                 if m.get_type() == "ATTITUDE"]  # fmt: skip
        # 1 kHz of wall time against lockstep at 15-40x is 25-65 samples a simulated second:
        # 20 covers the braking's first second, where the tilt peaks (41 seen in CI, 60 deg).
        assert len(tilts) > 20 and max(tilts) < 75.0, max(tilts)
        if how == "return":
            assert math.hypot(still.x, still.y) < 0.3 and abs(still.z) < 0.05
            return
        assert math.dist((still.x, still.y), (fast.x, fast.y)) < 15.0
        if how == "land":
            assert abs(still.z) < 0.05
            return
        assert abs(still.z - fast.z) < 1.0 and -still.z > 2.5  # in the air, at about its height
        time.sleep(1.0)
        later = gcs.next("LOCAL_POSITION_NED")
        assert math.dist((later.x, later.y, later.z), (still.x, still.y, still.z)) < 0.1
        assert gcs.next("HEARTBEAT").custom_mode >> 16 & 0xFF == 4  # main mode AUTO
