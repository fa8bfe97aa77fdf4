"""A MAVSDK-Python 4 script that sets PX4's parameters through MAVSDK's Param plugin and flies
what they change, run as its own process by tests/test_clients.py: read every parameter, set
MPC_XY_CRUISE and fly a go-to (its speed), set RTL_RETURN_ALT and COM_DISARM_LAND and return
(climb first, then home, then land and disarm). Prints one JSON line per step with what the
vehicle did (MAVSDK's own telemetry); exits 0 when every step passed, 1 otherwise."""

from __future__ import annotations

import math
import sys
import time

from mavsdk.plugins.action import Action
from mavsdk.plugins.param import Param, ParamError
from mavsdk.plugins.telemetry import FlightMode, Telemetry
from steps import at_rest, autopilot, home_position, say, wait  # tests/clients/steps.py

R_EARTH = 6378137.0  # m, as the vehicle's flat-earth frame


def main(port: int) -> None:
    _sdk, system = autopilot(port)
    tel, action, param = Telemetry(system), Action(system), Param(system)
    # The stack runs in lockstep, often 20-40 times faster than real time: at the default
    # 10 Hz of GLOBAL_POSITION_INT (velocity_ned, position) a 20 m go-to is sampled two or
    # three times and its peak speed missed (2.76 of 4.0 m/s seen once); at 50 Hz it is not.
    tel.set_rate_position(50.0)
    home = home_position(tel)

    every = param.get_all_params()
    ints = {p.name: p.value for p in every.int_params}
    floats = {p.name: p.value for p in every.float_params}
    say("all", ints=ints, float_names=sorted(floats))
    param.set_param_int("NAV_DLL_ACT", 3)  # land when the ground station is lost
    try:
        param.set_param_int("SYS_AUTOSTART", 4002)
        refused = "accepted"
    except ParamError as e:
        refused = e.result.name
    say("set", nav_dll_act=param.get_param_int("NAV_DLL_ACT"), sys_autostart_set=refused,
        sys_autostart=param.get_param_int("SYS_AUTOSTART"))  # fmt: skip

    param.set_param_float("MPC_XY_CRUISE", 4.0)
    action.set_takeoff_altitude(3.0)
    action.arm()
    action.takeoff()
    wait("hold after take-off", lambda: tel.flight_mode() == FlightMode.HOLD
         and tel.position().relative_altitude_m > 2.9, 40.0)  # fmt: skip

    def go_north(north: float) -> float:
        """A go-to without a speed, `north` m north of home; its peak ground speed [m/s]."""
        lat = home.latitude_deg + math.degrees(north / R_EARTH)
        action.goto_location(lat, home.longitude_deg, home.absolute_altitude_m + 3.0,
                             float("nan"))  # fmt: skip
        peak = 0.0
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:
            v = tel.velocity_ned()
            peak = max(peak, math.hypot(v.north_m_s, v.east_m_s))
            p = tel.position()
            if abs(math.radians(p.latitude_deg - lat) * R_EARTH) < 0.3 and peak > 0.5:
                break
            time.sleep(0.02)
        return peak

    say("went", peak_speed=go_north(20.0))  # at MPC_XY_CRUISE
    # Action.set_current_speed (DO_CHANGE_SPEED): the next go-to, and the return, fly slower;
    # the parameter stays (the change is ephemeral, as PX4's).
    action.set_current_speed(1.5)
    north = 10.0
    say("went slower", peak_speed=go_north(north),
        cruise=param.get_param_float("MPC_XY_CRUISE"))  # fmt: skip

    param.set_param_float("RTL_RETURN_ALT", 6.0)
    param.set_param_float("COM_DISARM_LAND", 1.0)
    action.return_to_launch()
    climbed_first, top = None, 0.0
    deadline = time.monotonic() + 90.0
    while time.monotonic() < deadline and tel.armed():
        p = tel.position()
        d = math.radians(p.latitude_deg - home.latitude_deg) * R_EARTH
        top = max(top, p.relative_altitude_m)
        if climbed_first is None and d < north - 1.0:  # on the way home
            climbed_first = p.relative_altitude_m
        time.sleep(0.02)
    p = at_rest(tel) if not tel.armed() else tel.position()
    off = math.radians(p.latitude_deg - home.latitude_deg) * R_EARTH
    say("returned", top=top, alt_leaving=climbed_first, off_home_m=abs(off),
        rel_alt=p.relative_altitude_m, armed=tel.armed())  # fmt: skip


if __name__ == "__main__":
    main(int(sys.argv[1]))
