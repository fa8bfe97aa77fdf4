"""The vehicle's navigator: missions, returns, the fence and rally lists, as PX4's navigator
module holds them. I/O shell around controller.mission and controller.modes.

The mission protocol (controller.mission_link) keeps the lists a ground station uploaded; the
functions here are what the vehicle does with them: start or resume AUTO.MISSION (the uploaded
mission, else the paper scenario QL_SCENARIO names), move the current item, report progress
(MISSION_CURRENT at every change, MISSION_ITEM_REACHED and a STATUSTEXT per item), check an
upload against the fence, and return to the closest of home and the rally points.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink2

from quadlink.controller import geofence, modes, params_mav
from quadlink.controller import mission as ms
from quadlink.controller.mission_link import MISSION_TYPE_FENCE, MISSION_TYPE_RALLY
from quadlink.controller.references import Trajectory

if TYPE_CHECKING:
    from quadlink.controller.vehicle import VehicleProcess


def scenario_of(vp: VehicleProcess, code: int) -> tuple[Trajectory, float]:
    """The paper scenario with QL_SCENARIO code `code`, as configured, and its duration."""
    traj, _, duration = vp.cfg.scenario(ms.SCENARIOS[code])
    return traj, duration


def start_mission(vp: VehicleProcess, first: int | None) -> int:
    """AUTO.MISSION: the uploaded mission from `first` (None: resume), else the scenario."""
    if vp.s is None:
        return mavlink2.MAV_RESULT_DENIED
    code = params_mav.SCENARIO_CODES.index(vp.scenario_name)
    vp.v, events, why = modes.mission(vp.v, vp.mission.items, vp.home, vp.s, vp.t,
                                      lambda c: scenario_of(vp, c), code, first,
                                      vp.flight_cfg, vp.safe_point)  # fmt: skip
    what = f"{len(vp.mission.items)} items" if vp.mission.items else vp.scenario_name
    result = vp.report(why, f"mode: mission ({what})")
    on_mission_events(vp, events)
    return result


def check_mission(vp: VehicleProcess, items: list[ms.Item]) -> ms.Refusal | None:
    """Why an uploaded mission is refused (None: accepted): items the fence does not allow."""
    fence = vp.fence
    return ms.check_mission(items, vp.home, lambda p: geofence.allows(fence, p),
                            lambda c: scenario_of(vp, c))  # fmt: skip


def on_list_changed(vp: VehicleProcess, mission_type: int) -> None:
    """A fence or rally list replaced: its zones or points, in the frame of home."""
    items = vp.mission.lists[mission_type]
    if mission_type == MISSION_TYPE_FENCE:
        vp.zones = geofence.zones(items, vp.home)
    elif mission_type == MISSION_TYPE_RALLY:
        vp.rally = geofence.rally_points(items, vp.home)


def mission_busy(vp: VehicleProcess) -> str | None:
    """Why the mission may not change now (None: it may)."""
    v = vp.v
    if v.armed and v.sub_mode == modes.SUB_MISSION and v.run is not None and v.run.reports:
        return "flying it (hold first)"
    return None


def set_mission_current(vp: VehicleProcess, seq: int) -> bool:
    """Make item `seq` the current one: flown now in AUTO.MISSION, else when it resumes."""
    items = vp.mission.items
    if not 0 <= seq < len(items):
        return False
    v = vp.v
    if v.armed and v.sub_mode == modes.SUB_MISSION and vp.s is not None:
        start_mission(vp, seq)
    else:
        run = v.run if v.run is not None and v.run.items == items else ms.Run(items, vp.home)
        vp.v = v._replace(run=run._replace(current=seq, phase="fly"))
    vp.send_stream(mavlink2.MAVLINK_MSG_ID_MISSION_CURRENT)
    return True


def on_mission_events(vp: VehicleProcess, events: list[ms.Event]) -> None:
    """MISSION_CURRENT at every change, MISSION_ITEM_REACHED and a STATUSTEXT per item. A paper
    scenario item starts the laws afresh (bumpless on its reference), as `quadlink simulate`
    starts them, so the scenario flies as it does in process."""
    run = vp.v.run
    if run is not None and any(e.kind == "current" and run.items[e.seq].command ==
                               ms.QL_SCENARIO for e in events):  # fmt: skip
        vp.c = None
    if run is None or not run.reports:
        return
    for e in events:
        if e.kind == "current":
            vp.send_stream(mavlink2.MAVLINK_MSG_ID_MISSION_CURRENT)
        elif e.kind == "reached":
            vp.vlink.send(mavlink2.MAVLink_mission_item_reached_message(e.seq))
            off = f", {e.error_m:.2f} m off" if math.isfinite(e.error_m) else ""
            vp.statustext(mavlink2.MAV_SEVERITY_INFO, f"mission: item {e.seq} reached{off}")
