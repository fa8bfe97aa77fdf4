"""What the MAVSDK client scripts share: connecting as a ground station, one JSON line per
step, and waiting on a condition with a bound (a timeout prints the step it waited for and
exits 1)."""

from __future__ import annotations

import json
import sys
import time

from mavsdk import ComponentType, Configuration, Mavsdk


def say(step: str, **data) -> None:
    print(json.dumps({"step": step, **data}), flush=True)


def wait(what: str, ok, timeout_s: float):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        v = ok()
        if v:
            return v
        time.sleep(0.05)
    say("timeout", waiting_for=what)
    sys.exit(1)


def autopilot(port: int):
    """(the Mavsdk instance, the first autopilot) on udpin://0.0.0.0:PORT, as MAVSDK's examples
    connect; keep the instance alive while the system is used."""
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    sdk.add_any_connection(f"udpin://0.0.0.0:{port}")
    system = sdk.first_autopilot(15.0)
    if system is None:
        say("timeout", waiting_for="autopilot")
        sys.exit(1)
    return sdk, system


def at_rest(tel, timeout_s: float = 10.0):
    """MAVSDK's position once the vehicle rests (two samples 0.3 s apart, three of the
    vehicle's 10 Hz GLOBAL_POSITION_INT, agree to a centimetre). The vehicle's telemetry runs
    on wall time and the stack in lockstep faster than real time, so the sample MAVSDK holds
    when it hears the disarm (a HEARTBEAT sent at once) can be a second of simulated time old,
    taken on the way down."""
    deadline = time.monotonic() + timeout_s
    last = tel.position()
    while time.monotonic() < deadline:
        time.sleep(0.3)
        p = tel.position()
        moved_m = 111_320.0 * max(abs(p.latitude_deg - last.latitude_deg),
                                  abs(p.longitude_deg - last.longitude_deg))  # fmt: skip
        if moved_m < 0.01 and abs(p.relative_altitude_m - last.relative_altitude_m) < 0.01:
            return p
        last = p
    say("timeout", waiting_for="at rest")
    sys.exit(1)


def home_position(tel):
    """MAVSDK's position once global position and home are good and the position is real (as
    MAVSDK's takeoff_and_land example waits), taken as home: the vehicle is on the ground."""
    import math

    wait("global position and home", lambda: (h := tel.health()) and h.is_global_position_ok
         and h.is_home_position_ok, 15.0)  # fmt: skip
    return wait("position", lambda: (p := tel.position()) and math.isfinite(p.latitude_deg)
                and p.latitude_deg != 0.0 and p, 15.0)  # fmt: skip
