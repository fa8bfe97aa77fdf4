"""The flight modes, one row each: how ground stations name, select and see them. Pure.

PX4's encoding (px4_custom_mode.h): custom_mode = main << 16 | sub << 24, with
CUSTOM_MODE_ENABLED in base_mode; DO_SET_MODE carries (main, sub) in param2 and param3. Each row
also gives the standard mode PX4's mode_util maps it to (MAVLink's standard-modes protocol,
development.xml: QGroundControl names the standard ones itself), the input that steers it and
whether entering it needs that input, whether the geofence acts in it, and the HEARTBEAT flags
PX4 sets in it (mavlink_main.cpp, get_mavlink_navigation_mode). Everything that lists or
recognises modes derives from MODES: the vehicle's SET_MODE and DO_SET_MODE, its HEARTBEAT,
CURRENT_MODE and AVAILABLE_MODES (in this order: QGroundControl's mode list), the bridge's
cmd/mode and the monitor. A mode is added with register() (controller.vehicle_commands.
register_mode gives it its entry function).
"""

from __future__ import annotations

from typing import NamedTuple

from quadlink.common import mavlink_enums as mav

# PX4's main modes and AUTO's sub modes (px4_custom_mode.h). POSCTL.ORBIT is how PX4 reports
# an orbit (DO_ORBIT); the sub modes EXTERNAL1..8 (11-18) are PX4's for modes added from
# outside it, the place for a researcher's own.
MAIN_ALTCTL, MAIN_POSCTL, MAIN_AUTO, MAIN_OFFBOARD = 2, 3, 4, 6
SUB_ORBIT = 1
SUB_TAKEOFF, SUB_LOITER, SUB_MISSION, SUB_RTL, SUB_LAND = 2, 3, 4, 5, 6
SUB_FOLLOW_TARGET = 8
SUB_EXTERNAL1 = 11


class FlightMode(NamedTuple):
    """One flight mode as ground stations see it."""

    name: str  # STATUSTEXT's "mode: <name>", the bridge's cmd/mode, the monitor
    label: str  # AVAILABLE_MODES's name (QGroundControl shows the non-standard ones by it)
    main: int
    sub: int  # 0 where PX4 reports none (POSCTL, ALTCTL, OFFBOARD)
    standard: int = mav.MAV_STANDARD_MODE_NON_STANDARD
    input: str | None = None  # what steers it: "sticks", "setpoints", "target" (None: itself)
    needs: bool = False  # entered only while that input arrives (PX4: RC, offboard setpoints)
    selectable: bool = True  # SET_MODE / DO_SET_MODE enter it (Orbit: DO_ORBIT only)
    manual: bool = False  # HEARTBEAT: MANUAL_INPUT_ENABLED, else AUTO_ENABLED
    guided: bool = True  # HEARTBEAT: GUIDED_ENABLED (PX4: not in altitude mode)
    fence_acts: bool = True  # a geofence breach acts (not while already returning or landing)

    @property
    def steered(self) -> bool:
        """Its input moves the reference (the vehicle's offboard_ref), not a trajectory."""
        return self.input is not None

    @property
    def pair(self) -> tuple[int, int]:
        return (self.main, self.sub)

    @property
    def custom_mode(self) -> int:
        return self.main << 16 | self.sub << 24


MODES: list[FlightMode] = [
    FlightMode("position", "Position", MAIN_POSCTL, 0, mav.MAV_STANDARD_MODE_POSITION_HOLD,
               input="sticks", needs=True, manual=True),
    FlightMode("altitude", "Altitude", MAIN_ALTCTL, 0, mav.MAV_STANDARD_MODE_ALTITUDE_HOLD,
               input="sticks", needs=True, manual=True, guided=False),
    FlightMode("hold", "Hold", MAIN_AUTO, SUB_LOITER),
    FlightMode("mission", "Mission", MAIN_AUTO, SUB_MISSION, mav.MAV_STANDARD_MODE_MISSION),
    FlightMode("return", "Return", MAIN_AUTO, SUB_RTL, mav.MAV_STANDARD_MODE_SAFE_RECOVERY,
               fence_acts=False),
    FlightMode("land", "Land", MAIN_AUTO, SUB_LAND, mav.MAV_STANDARD_MODE_LAND, fence_acts=False),
    FlightMode("takeoff", "Takeoff", MAIN_AUTO, SUB_TAKEOFF, mav.MAV_STANDARD_MODE_TAKEOFF),
    FlightMode("follow", "Follow Me", MAIN_AUTO, SUB_FOLLOW_TARGET, input="target"),
    FlightMode("offboard", "Offboard", MAIN_OFFBOARD, 0, input="setpoints", needs=True),
    FlightMode("orbit", "Orbit", MAIN_POSCTL, SUB_ORBIT, mav.MAV_STANDARD_MODE_ORBIT,
               selectable=False),
]  # fmt: skip
BY_PAIR: dict[tuple[int, int], FlightMode] = {m.pair: m for m in MODES}
BY_NAME: dict[str, FlightMode] = {m.name: m for m in MODES}


def register(mode: FlightMode) -> None:
    """Add a mode (last in AVAILABLE_MODES); ValueError if its name or (main, sub) is taken."""
    if mode.name in BY_NAME or mode.pair in BY_PAIR:
        raise ValueError(f"mode {mode.name!r} {mode.pair}: that name or (main, sub) is taken")
    MODES.append(mode)
    BY_PAIR[mode.pair] = mode
    BY_NAME[mode.name] = mode


def unregister(name: str) -> None:
    """Remove a mode added by register()."""
    mode = BY_NAME.pop(name)
    del BY_PAIR[mode.pair]
    MODES.remove(mode)
