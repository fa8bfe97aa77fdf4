"""A MAVSDK-Python 4 follow-me script as MAVSDK's follow_me example writes it, run as its own
process by tests/test_clients.py: configure FollowMe (6 m behind, 8 m up), take off, start
following, feed a target walking north (set_target_location, as a phone's GPS would, twice a
second of the script's own clock), stop (hold) and land. Prints one JSON line per step with what
MAVSDK's own telemetry saw; exits 0 when every step passed, 1 with the failing step otherwise."""

from __future__ import annotations

import math
import sys
import time

from mavsdk.plugins.action import Action
from mavsdk.plugins.follow_me import Config, FollowMe, TargetLocation
from mavsdk.plugins.param import Param
from mavsdk.plugins.telemetry import FlightMode, Telemetry
from steps import at_rest, autopilot, home_position, say, wait  # tests/clients/steps.py

R_EARTH = 6378137.0  # m, as the vehicle's flat-earth frame
WALK_M_S = 1.0  # the target's pace, north, by the script's clock
START_N = 5.0  # the target starts this far north of home [m]


def main(port: int) -> None:
    _sdk, system = autopilot(port)
    tel, action, follow_me, param = Telemetry(system), Action(system), FollowMe(system), Param(
        system)  # fmt: skip
    home = home_position(tel)
    tel.set_rate_position(10.0)
    follow_me.set_config(Config(8.0, 6.0, 0.1, Config.FollowAltitudeMode.CONSTANT, 5.0, 180.0))
    say("config", distance=param.get_param_float("FLW_TGT_DST"),
        height=param.get_param_float("FLW_TGT_HT"), angle=follow_me.get_config().follow_angle_deg,
        altitude_mode=param.get_param_int("FLW_TGT_ALT_M"))  # fmt: skip

    def local() -> tuple[float, float]:
        p = tel.position()
        return (math.radians(p.longitude_deg - home.longitude_deg) * R_EARTH
                * math.cos(math.radians(home.latitude_deg)),
                math.radians(p.latitude_deg - home.latitude_deg) * R_EARTH)  # fmt: skip

    action.arm()
    action.takeoff()
    wait("in the air, holding", lambda: tel.position().relative_altitude_m > 2.3
         and tel.flight_mode() == FlightMode.HOLD, 30.0)  # fmt: skip
    follow_me.start()
    wait("following", lambda: tel.flight_mode() == FlightMode.FOLLOW_ME
         and follow_me.is_active(), 5.0)  # fmt: skip
    say("following", mode=tel.flight_mode().name)
    t0 = time.monotonic()
    samples = []
    while (elapsed := time.monotonic() - t0) < 25.0:
        north = START_N + WALK_M_S * elapsed
        follow_me.set_target_location(TargetLocation(
            home.latitude_deg + math.degrees(north / R_EARTH), home.longitude_deg,
            home.absolute_altitude_m, math.nan, math.nan, math.nan))  # fmt: skip
        if elapsed > 15.0:  # caught up: where it flies relative to the target
            e, n = local()
            dn, alt = n - north, tel.position().relative_altitude_m
            samples.append((math.hypot(e, dn), math.degrees(math.atan2(dn, e)), alt,
                            tel.heading().heading_deg))  # fmt: skip
        time.sleep(0.5)
    dist, bearing, alt, heading = (list(c) for c in zip(*samples, strict=True))
    say("followed", dist_min=min(dist), dist_max=max(dist), bearing_min=min(bearing),
        bearing_max=max(bearing), alt_min=min(alt), alt_max=max(alt),
        heading_off_max=max(abs((h + 180.0) % 360.0 - 180.0) for h in heading))  # fmt: skip
    follow_me.stop()
    wait("hold after follow-me", lambda: tel.flight_mode() == FlightMode.HOLD, 5.0)
    action.land()
    wait("landed and disarmed", lambda: not tel.armed() and not tel.in_air(), 60.0)
    say("landed", rel_alt=at_rest(tel).relative_altitude_m)


if __name__ == "__main__":
    main(int(sys.argv[1]))
