"""A MAVSDK-Python 4 script of the geofence and rally points, run as its own process by
tests/test_clients.py: upload a fence (an inclusion square, an exclusion circle) with Geofence
and rally points with MissionRaw, download both back, have a mission through the exclusion
refused, take off, fly east in offboard until the fence is breached, and watch the vehicle
return to the rally point nearest to it and land there. Prints one JSON line per step with
what MAVSDK's own telemetry saw; exits 0 when every step passed, 1 with the failing step."""

from __future__ import annotations

import math
import sys

from mavsdk.plugins.action import Action
from mavsdk.plugins.geofence import Circle, FenceType, Geofence, GeofenceData, Point, Polygon
from mavsdk.plugins.mission import Mission, MissionError, MissionItem, MissionPlan
from mavsdk.plugins.mission_raw import MissionItem as RawItem
from mavsdk.plugins.mission_raw import MissionRaw
from mavsdk.plugins.offboard import Offboard, VelocityNedYaw
from mavsdk.plugins.telemetry import FlightMode, Telemetry
from steps import at_rest, autopilot, home_position, say, wait  # tests/clients/steps.py

R_EARTH = 6378137.0  # m, as the vehicle's flat-earth frame
HALF_SIDE_M = 15.0  # the inclusion square: 30 m across, centred on home
RALLY_EN = (12.0, 6.0)  # east, north [m]: closer to the breach than home
HOLE_EN, HOLE_R = (-6.0, 0.0), 2.0  # the exclusion circle


def main(port: int) -> None:
    _sdk, system = autopilot(port)
    tel, action, offboard = Telemetry(system), Action(system), Offboard(system)
    fence, raw, mission = Geofence(system), MissionRaw(system), Mission(system)
    home = home_position(tel)

    def latlon(east: float, north: float) -> tuple[float, float]:
        return (home.latitude_deg + math.degrees(north / R_EARTH),
                home.longitude_deg + math.degrees(east / (R_EARTH * math.cos(math.radians(
                    home.latitude_deg)))))  # fmt: skip

    def east_of(p) -> float:
        return (math.radians(p.longitude_deg - home.longitude_deg) * R_EARTH
                * math.cos(math.radians(home.latitude_deg)))  # fmt: skip

    def local() -> tuple[float, float]:
        p = tel.position()
        return east_of(p), math.radians(p.latitude_deg - home.latitude_deg) * R_EARTH

    h = HALF_SIDE_M
    square = [Point(*latlon(e, n)) for e, n in ((-h, -h), (h, -h), (h, h), (-h, h))]
    fence.upload_geofence(GeofenceData(
        [Polygon(square, FenceType.INCLUSION)],
        [Circle(Point(*latlon(*HOLE_EN)), HOLE_R, FenceType.EXCLUSION)]))  # fmt: skip
    got = fence.download_geofence()
    say("geofence", polygons=len(got.polygons), vertices=len(got.polygons[0].points),
        circles=len(got.circles), radius=got.circles[0].radius,
        same=all(abs(a.latitude_deg - b.latitude_deg) < 1e-7 and abs(a.longitude_deg
                 - b.longitude_deg) < 1e-7 for a, b in zip(got.polygons[0].points, square,
                                                           strict=True)))  # fmt: skip
    lat, lon = latlon(*RALLY_EN)
    rally = RawItem(
        0, 6, 5100, 0, 1, 0.0, 0.0, 0.0, 0.0, round(lat * 1e7), round(lon * 1e7), 10.0, 2
    )  # GLOBAL_RELATIVE_ALT_INT, NAV_RALLY_POINT, MISSION_TYPE_RALLY
    raw.upload_rally_points([rally])
    back = raw.download_rallypoints()
    say("rally points", count=len(back), same=len(back) == 1 and (back[0].x, back[0].y) == (
        rally.x, rally.y))  # fmt: skip

    through = [MissionItem(latitude_deg=a, longitude_deg=b, relative_altitude_m=3.0,
                           speed_m_s=2.0, is_fly_through=False, acceptance_radius_m=0.5)
               for a, b in (latlon(0.0, 0.0), latlon(*HOLE_EN))]  # fmt: skip
    try:
        mission.upload_mission(MissionPlan(through))
        say("mission through the exclusion", refused=False)
        sys.exit(1)
    except MissionError as e:
        say("mission through the exclusion", refused=True, result=str(e.result))

    action.arm()
    action.takeoff()
    wait("in the air, holding", lambda: tel.position().relative_altitude_m > 2.3
         and tel.flight_mode() == FlightMode.HOLD, 30.0)  # fmt: skip
    offboard.set_velocity_ned(VelocityNedYaw(0.0, 2.0, 0.0, 90.0))  # east at 2 m/s
    offboard.start()
    wait("offboard", lambda: tel.flight_mode() == FlightMode.OFFBOARD, 5.0)
    # The stack runs in lockstep up to tens of times faster than real time and the vehicle's
    # streams run on wall time: polled, the default 10 Hz GLOBAL_POSITION_INT is a second of
    # flight apart and the peak is missed (15.27 m seen once in CI). Every sample is kept, at
    # 50 Hz, as MAVSDK delivers it.
    furthest, modes = [-math.inf], set()
    tel.set_rate_position(50.0)
    tel.subscribe_position(lambda p, _: furthest.__setitem__(0, max(furthest[0], east_of(p))))

    def track(done) -> bool:
        modes.add(tel.flight_mode().name)
        return done()

    wait("return on the breach",
         lambda: track(lambda: tel.flight_mode() == FlightMode.RETURN_TO_LAUNCH), 30.0)  # fmt: skip
    wait("landed and disarmed", lambda: track(lambda: not tel.armed() and not tel.in_air()), 60.0)
    rest = at_rest(tel)
    east, north = local()
    say("landed", east=east, north=north, rel_alt=rest.relative_altitude_m,
        furthest_east=furthest[0], modes=sorted(modes),
        off_rally_m=math.dist((east, north), RALLY_EN))  # fmt: skip


if __name__ == "__main__":
    main(int(sys.argv[1]))
