"""A MAVSDK-Python 4 script that injects failures with MAVSDK's Failure plugin, as PX4's SITL
is tested, run as its own process by tests/test_clients.py: SYS_FAILURE_EN set to 1 through
the Param plugin first (MAVSDK's Failure plugin reads it once, when it starts, and refuses by
itself while it is 0); then the GPS off in flight (no fix, the vehicle lands where it is,
arming refused) and back; then motor 1 off in flight (the vehicle falls). Prints one JSON line
per step with what MAVSDK saw; exits 0 when every step passed, 1 otherwise."""

from __future__ import annotations

import math
import sys

from mavsdk.plugins.action import Action, ActionError
from mavsdk.plugins.failure import Failure, FailureType, FailureUnit
from mavsdk.plugins.param import Param
from mavsdk.plugins.telemetry import FixType, FlightMode, Telemetry
from steps import at_rest, autopilot, home_position, say, wait  # tests/clients/steps.py

R_EARTH = 6378137.0  # m, as the vehicle's flat-earth frame


def main(port: int) -> None:
    _sdk, system = autopilot(port)
    tel, action, param = Telemetry(system), Action(system), Param(system)
    home = home_position(tel)
    param.set_param_int("SYS_FAILURE_EN", 1)
    failure = Failure(system)

    def take_off() -> None:
        action.arm()
        action.takeoff()
        wait("hold after take-off", lambda: tel.flight_mode() == FlightMode.HOLD
             and tel.position().relative_altitude_m > 2.3, 30.0)  # fmt: skip

    def off_home() -> float:
        p = tel.position()
        return math.hypot(math.radians(p.latitude_deg - home.latitude_deg) * R_EARTH,
                          math.radians(p.longitude_deg - home.longitude_deg) * R_EARTH
                          * math.cos(math.radians(home.latitude_deg)))  # fmt: skip

    take_off()
    failure.inject(FailureUnit.SENSOR_GPS, FailureType.OFF, 0)
    wait("no fix", lambda: tel.gps_info().fix_type == FixType.NO_FIX, 5.0)
    wait("global position lost", lambda: not tel.health().is_global_position_ok, 5.0)
    wait("landed and disarmed", lambda: not tel.armed() and not tel.in_air(), 60.0)
    try:
        action.arm()
        arm = "accepted"
    except ActionError as e:
        arm = e.result.name
    say("gps off", satellites=tel.gps_info().num_satellites, off_home_m=off_home(),
        rel_alt=tel.position().relative_altitude_m, arm=arm)  # fmt: skip
    failure.inject(FailureUnit.SENSOR_GPS, FailureType.OK, 0)
    wait("a 3D fix again", lambda: tel.gps_info().fix_type == FixType.FIX_3D, 5.0)
    wait("armable again", lambda: tel.health().is_global_position_ok, 5.0)

    take_off()
    failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, 1)
    top = tel.position().relative_altitude_m
    wait("the fall", lambda: tel.position().relative_altitude_m < 0.1, 30.0)
    # Disarmed where it fell, the motor still off: restored while still armed (lockstep runs at
    # 25x, so the ground can be reached before this script's next poll), the vehicle holding
    # its position would climb back instead.
    wait("disarmed on the ground", lambda: not tel.armed(), 30.0)
    rest = at_rest(tel)
    # How it lies, not how it fell: the fall spans a few of MAVSDK's 20 Hz ATTITUDE samples at
    # most (lockstep), and once seen at 29 deg of a tilt that reached 71.
    e = tel.attitude_euler()
    say("motor off", fell_from=top, rel_alt=rest.relative_altitude_m,
        lies_deg=math.degrees(math.acos(math.cos(math.radians(e.roll_deg))
                                        * math.cos(math.radians(e.pitch_deg)))))  # fmt: skip
    failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OK, 1)
    say("done")


if __name__ == "__main__":
    main(int(sys.argv[1]))
