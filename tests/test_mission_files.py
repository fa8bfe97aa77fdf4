"""Mission files and `quadlink mission run`: the files under missions/ (the paper's three
scenarios, a .plan square and a WPL 110 zigzag) flown through the whole stack (sitl + controller
+ bridge processes) pass; a mission the vehicle will not fly fails with its reason; bad files
are refused with the place of the fault."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from quadlink.common.frames import Home
from quadlink.controller import geofence as gf
from quadlink.controller import mission as ms
from quadlink.missions import MissionFileError, read_lists, read_mission, read_plan, read_wpl
from tests.vehicle_stack import Gcs, bridged_stack, free_tcp_port

MISSIONS = Path(__file__).resolve().parents[1] / "missions"


def test_the_mission_files_read_into_items():
    square = read_mission(MISSIONS / "square.plan")
    assert [it.command for it in square] == [22, 16, 16, 16, 16, 21]
    assert square[1].x == pytest.approx(473977420, abs=1) and square[1].param2 == 0.5
    zigzag = read_mission(MISSIONS / "zigzag.waypoints")
    assert [it.command for it in zigzag] == [22, 178, 16, 16, 19, 20]  # home line dropped
    spiral = read_mission(MISSIONS / "spiral.plan")
    assert (spiral[0].command, spiral[0].param1) == (ms.QL_SCENARIO, 2.0)


def test_a_plans_geofence_and_rally_points_read_as_qgroundcontrol_sends_them():
    """square.plan's fence (a 15 m square around the mission, a 1 m exclusion circle inside)
    and rally point: polygon vertices and circles in MAV_FRAME_GLOBAL, the vertex count or the
    radius in param1; the rally point in GLOBAL_RELATIVE_ALT. The vehicle's checks accept them,
    and they land where the plan put them."""
    plan = read_lists(MISSIONS / "square.plan")
    assert [(it.frame, it.command, it.param1) for it in plan.fence] == [
        (0, 5001, 4.0)] * 4 + [(0, 5004, 1.0)]  # fmt: skip
    assert [(it.frame, it.command, it.z) for it in plan.rally] == [(3, 5100, 5.0)]
    assert gf.check_fence(plan.fence) is None and gf.check_rally(plan.rally) is None
    square, hole = gf.zones(plan.fence, Home())
    assert square.vertices[0] == pytest.approx((-5.0, -5.0), abs=0.01)
    assert hole.centre == pytest.approx((2.5, 2.5), abs=0.01) and not hole.inclusion
    assert gf.rally_points(plan.rally, Home())[0] == pytest.approx((8.0, 8.0), abs=0.01)
    assert read_lists(MISSIONS / "zigzag.waypoints").fence == []  # WPL: a mission only
    with pytest.raises(MissionFileError, match="geoFence circle 0"):
        read_plan('{"mission": {"items": []}, "geoFence": {"circles": [{"circle": 1}]}}', "x")
    with pytest.raises(MissionFileError, match="rally point 0"):
        read_plan('{"mission": {"items": []}, "rallyPoints": {"points": [[1, 2]]}}', "bad.plan")


@pytest.mark.parametrize("text, where", [
    ("{}", "not a QGroundControl plan"),
    ('{"mission": {"items": [{"type": "ComplexItem"}]}}', "item 0 is a ComplexItem"),
    ('{"mission": {"items": [{"type": "SimpleItem", "command": 16, "frame": 3, "params": [1]}]}}',
     "item 0"),
])  # fmt: skip
def test_a_bad_plan_is_refused_with_the_place_of_its_fault(text, where):
    with pytest.raises(MissionFileError, match=where):
        read_plan(text, "bad.plan")


def test_a_bad_wpl_file_is_refused_with_its_line():
    with pytest.raises(MissionFileError, match="first line"):
        read_wpl("hello", "x")
    with pytest.raises(MissionFileError, match="line 3: 12 columns"):
        read_wpl("QGC WPL 110\n0 1 0 16 0 0 0 0 0 0 0 1\n1 0 3 16 0 0\n", "x")


def fly(tmp_path, mission: Path, *args: str, config: str = "", bridge_table: str = "",
        transport: str = "udp"):  # fmt: skip
    """`quadlink mission run` through sitl + controller + bridge (to a udp-listen or a
    tcp-listen endpoint of the bridge); the completed process."""
    gcs = Gcs()
    port = free_tcp_port()
    table = f'endpoints = ["{transport}-listen:127.0.0.1:{port}"]\nzenoh = false\n' + bridge_table
    url = f"udpout:127.0.0.1:{port}" if transport == "udp" else f"tcp:127.0.0.1:{port}"
    with bridged_stack(tmp_path, [gcs], config, "--controller", "hybrid-bl",
                       bridge_table=table):  # fmt: skip
        return subprocess.run([sys.executable, "-m", "quadlink", "mission", "run", str(mission),
                               "--connect", url, *args],
                              capture_output=True, text=True, timeout=240)  # fmt: skip


@pytest.mark.parametrize("name", ["fixed_point.plan", "takeoff.plan", "spiral.plan",
                                  "square.plan", "zigzag.waypoints"])  # fmt: skip
def test_every_mission_file_flies_through_the_stack_and_passes(tmp_path, name):
    run = fly(tmp_path, MISSIONS / name, "--tolerance", "0.5", "--timeout", "200")
    assert run.returncode == 0, run.stdout + run.stderr
    assert "PASS" in run.stdout
    if name == "square.plan":  # its fence and rally point went first, and were accepted
        assert "uploading 5 fence items" in run.stdout and "uploading 1 rally items" in run.stdout


def test_a_mission_beyond_the_geofence_fails_with_the_vehicles_reason(tmp_path):
    run = fly(tmp_path, MISSIONS / "square.plan", "--timeout", "30",
              config="[failsafe]\nfence_radius_m = 3.0\n")  # fmt: skip
    assert run.returncode == 1
    assert "upload refused: DENIED" in run.stdout and "outside the geofence" in run.stdout


def test_a_mission_that_cannot_finish_in_time_fails_with_the_item_it_was_on(tmp_path):
    # In real time: in lockstep an idle machine runs the stack 40 times faster than real time
    # and flies the whole square within 3 s of wall time (PASS in 3.1 s seen).
    run = fly(tmp_path, MISSIONS / "square.plan", "--timeout", "3",
              config="[sitl]\nlockstep = false\n")  # fmt: skip
    assert run.returncode == 1 and "not reached within 3 s" in run.stdout


def test_a_mission_flies_over_the_bridges_tcp_endpoint(tmp_path):
    """The README's docker example: a client that connects actively (TCP, as to port 5760)."""
    run = fly(tmp_path, MISSIONS / "square.plan", "--tolerance", "0.5", transport="tcp")
    assert run.returncode == 0, run.stdout + run.stderr
