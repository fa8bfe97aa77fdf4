"""MAVSDK on udpin://0.0.0.0:PORT sees the vehicle: the first autopilot, its health and a
position (as MAVSDK's examples wait for them). Prints one JSON line per step."""

from __future__ import annotations

import sys

from mavsdk.plugins.telemetry import Telemetry
from steps import autopilot, home_position, say  # tests/clients/steps.py, beside it


def main(port: int) -> None:
    _sdk, system = autopilot(port)
    p = home_position(Telemetry(system))
    say("seen", latitude_deg=p.latitude_deg, longitude_deg=p.longitude_deg)


if __name__ == "__main__":
    main(int(sys.argv[1]))
