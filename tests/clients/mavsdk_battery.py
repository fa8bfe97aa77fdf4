"""A MAVSDK-Python 4 script that watches the battery as its examples do and lets PX4's low
battery failsafe bring the vehicle home, run as its own process by tests/test_clients.py: a
small pack (BAT1_CAPACITY) and COM_LOW_BAT_ACT 3 (return at critical) set through MAVSDK's
Param plugin, take off, fly 12 m north, hold until the charge falls below BAT_CRIT_THR. Prints
one JSON line per step with what MAVSDK saw; exits 0 when every step passed, 1 otherwise."""

from __future__ import annotations

import math
import sys
import time

from mavsdk.plugins.action import Action
from mavsdk.plugins.param import Param
from mavsdk.plugins.telemetry import FlightMode, Telemetry
from steps import at_rest, autopilot, home_position, say, wait  # tests/clients/steps.py

R_EARTH = 6378137.0  # m, as the vehicle's flat-earth frame


def main(port: int) -> None:
    _sdk, system = autopilot(port)
    tel, action, param = Telemetry(system), Action(system), Param(system)
    home = home_position(tel)
    texts: list[str] = []
    tel.subscribe_status_text(lambda st, _: texts.append(st.text))
    full = wait("battery", lambda: (b := tel.battery()) and b.voltage_v > 0 and b, 10.0)
    say("full", percent=full.remaining_percent, voltage=full.voltage_v)

    param.set_param_float("BAT1_CAPACITY", 500.0)  # about a minute of hover
    param.set_param_float("BAT_LOW_THR", 0.6)  # the thresholds in PX4's order, low first
    param.set_param_float("BAT_CRIT_THR", 0.45)
    param.set_param_float("BAT_EMERGEN_THR", 0.02)
    param.set_param_int("COM_LOW_BAT_ACT", 3)  # return at critical, land at emergency
    action.set_takeoff_altitude(3.0)
    action.arm()
    action.takeoff()
    wait("hold after take-off", lambda: tel.flight_mode() == FlightMode.HOLD
         and tel.position().relative_altitude_m > 2.9, 40.0)  # fmt: skip
    lat = home.latitude_deg + math.degrees(12.0 / R_EARTH)
    action.goto_location(lat, home.longitude_deg, home.absolute_altitude_m + 3.0, float("nan"))

    def north() -> float:
        return math.radians(tel.position().latitude_deg - home.latitude_deg) * R_EARTH

    wait("12 m north", lambda: north() > 11.7, 60.0)
    say("there", percent=tel.battery().remaining_percent, mode=tel.flight_mode().name)
    modes = []
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline and tel.armed():
        m = tel.flight_mode().name
        if not modes or modes[-1] != m:
            modes.append(m)
        time.sleep(0.02)
    rest = at_rest(tel) if not tel.armed() else tel.position()
    bat = tel.battery()
    say("returned", modes=modes, north_m=north(), texts=texts,
        rel_alt=rest.relative_altitude_m, armed=tel.armed(), percent=bat.remaining_percent,
        voltage=bat.voltage_v)  # fmt: skip


if __name__ == "__main__":
    main(int(sys.argv[1]))
