"""A MAVSDK-Python 4 ground station, run as its own process by tests/test_clients.py: connects
on udpin://0.0.0.0:PORT, reads telemetry, uploads a mission, downloads it, arms, starts it with
start_mission, waits for it to finish, lands. Prints one JSON line per step; exits 0 when every
step passed, 1 with the failing step otherwise."""

from __future__ import annotations

import math
import sys

from mavsdk.plugins.action import Action
from mavsdk.plugins.mission import Mission, MissionItem, MissionPlan
from mavsdk.plugins.telemetry import Telemetry
from steps import at_rest, autopilot, say, wait  # tests/clients/steps.py

R_EARTH = 6371000.0  # the flat-earth step only needs to be consistent to millimetres here


def main(port: int) -> None:
    _sdk, system = autopilot(port)
    say("connected")
    tel, action, mission = Telemetry(system), Action(system), Mission(system)
    home = wait("position", lambda: (p := tel.position()) and math.isfinite(p.latitude_deg)
                and p.latitude_deg != 0.0 and p, 15.0)  # fmt: skip
    say("telemetry", lat=home.latitude_deg, lon=home.longitude_deg,
        rel_alt=home.relative_altitude_m, armed=tel.armed())  # fmt: skip

    def offset(east: float, north: float) -> tuple[float, float]:
        lat = home.latitude_deg + math.degrees(north / R_EARTH)
        lon = home.longitude_deg + math.degrees(east / (R_EARTH * math.cos(math.radians(
            home.latitude_deg))))  # fmt: skip
        return lat, lon

    plan = [(0.0, 0.0, 3.0), (4.0, 0.0, 3.0), (4.0, 4.0, 3.0), (0.0, 4.0, 3.0)]  # east, north, up
    items = []
    for k, (e, n, up) in enumerate(plan):
        lat, lon = offset(e, n)
        items.append(MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=up,
                                 speed_m_s=2.0, is_fly_through=False, acceptance_radius_m=0.5,
                                 vehicle_action=MissionItem.VehicleAction.TAKEOFF if k == 0
                                 else MissionItem.VehicleAction.NONE))  # fmt: skip
    mission.upload_mission(MissionPlan(items))
    say("uploaded", items=len(items))
    got = mission.download_mission().mission_items
    same = len(got) == len(items) and all(
        abs(a.latitude_deg - b.latitude_deg) < 1e-7 and abs(a.longitude_deg - b.longitude_deg)
        < 1e-7 and abs(a.relative_altitude_m - b.relative_altitude_m) < 1e-3
        for a, b in zip(got, items, strict=False))  # fmt: skip
    say("downloaded", items=len(got), same=same)
    if not same:
        sys.exit(1)
    action.arm()
    wait("armed", tel.armed, 5.0)
    say("armed")
    mission.start_mission()
    say("started")
    seen = set()

    def finished() -> bool:
        pr = mission.mission_progress()
        seen.add((pr.current, pr.total))
        return mission.is_mission_finished()

    wait("mission finished", finished, 120.0)
    say("finished", progress=sorted(seen))
    action.land()
    wait("landed and disarmed", lambda: not tel.armed() and not tel.in_air(), 60.0)
    p = at_rest(tel)
    say("landed", rel_alt=p.relative_altitude_m)


if __name__ == "__main__":
    main(int(sys.argv[1]))
