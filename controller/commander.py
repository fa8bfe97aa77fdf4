"""The commander: when the vehicle may arm, and what each failsafe does. Pure.

As PX4 splits it (src/modules/commander: the arming checks, and the failsafe state machine of
commander/failsafe, unit-tested in failsafe_test.cpp), the decisions are functions of plain
values: the flight state (controller.modes.Vehicle), what the vehicle's health is now (Health:
the shell measures link ages on the wall clock, the charge, the GPS, the fence), the failsafe
settings, and what each failsafe has already acted on (Latched: PX4 acts once per event, and a
hold or warning acts again only after the condition cleared). The shell applies the action
(act) and says the texts.

Failsafes, checked in this order while armed (disarmed, nothing acts):
  battery    below BAT_LOW_THR a warning; below BAT_CRIT_THR COM_LOW_BAT_ACT (warning, land,
             return); below BAT_EMERGEN_THR a landing unless warning only; once per level
  GPS        no fix while in the air: land, once (PX4 without a global position)
  link       no ground-station HEARTBEAT for COM_DL_LOSS_T: NAV_DLL_ACT, once per outage
  fence      outside the geofence, not already returning or landing: GF_ACTION, once a breach
  sticks     POSCTL or ALTCTL without MANUAL_CONTROL for MANUAL_TIMEOUT_S: hold
  offboard   OFFBOARD without a setpoint for SETPOINT_TIMEOUT_S: hold (PX4's COM_OBL_RC_ACT
             falls back to Hold without RC)
  follow     AUTO.FOLLOW_TARGET without FOLLOW_TARGET for follow.LOST_S: brake and wait in the
             mode (PX4's FlightTaskAutoFollowTarget), no mode change
Where several act in one period, the most severe action wins, as in PX4's failsafe framework
(ActionOptions: hold < return < land < terminate/disarm); every text is said.
"""

from __future__ import annotations

from math import inf, isfinite
from typing import NamedTuple

from quadlink.common import mavlink_enums as mav
from quadlink.common.flight_modes import FlightMode
from quadlink.controller import battery, follow
from quadlink.controller.modes import (
    Vehicle,
    disarm,
    hold,
    land,
    return_to_launch,
)
from quadlink.controller.params import BatteryConfig, Failsafe, VehicleConfig

SETPOINT_TIMEOUT_S = 0.5  # offboard without a fresh setpoint for this long holds
MANUAL_TIMEOUT_S = 0.5  # position mode without MANUAL_CONTROL this long holds (PX4's COM_RC_LOSS_T)
SIM_ALIVE_S = 0.5  # the simulator link counts as alive this long after a HIL_SENSOR
# Actions by severity (PX4's failsafe ActionOptions order); "warning", "none" and "continue"
# leave the flight as it is.
SEVERITY = {"hold": 1, "return": 2, "land": 3, "terminate": 4, "disarm": 4}

Text = tuple[int, str]  # (MAV_SEVERITY, text)


class Health(NamedTuple):
    """What the vehicle knows of itself this period; ages [s] on the wall clock (inf: never)."""

    charge: float = 1.0  # state of charge, 0..1
    gps_ok: bool = True
    fence_breached: bool = False  # geofence.breached: beyond the fence and its margin
    gcs_silent_s: float | None = None  # since the last ground-station HEARTBEAT; None: none yet
    setpoint_age_s: float = inf
    manual_age_s: float = inf
    target_age_s: float = inf


class Latched(NamedTuple):
    """What each failsafe has acted on, so that it acts once."""

    battery_level: int = battery.CHARGE_OK  # the worst level reached and acted on
    gps: bool = False
    gcs: bool = False
    fence: bool = False
    target_lost: bool = False


def arming_refusal(sim_alive: bool, s: tuple[float, ...] | None, gps_ok: bool,
                   outside_fence: bool, missing: tuple[str, ...] = ()) -> str | None:  # fmt: skip
    """Why the vehicle may not arm now (None: it may): the pre-arm checks, as the ARM command
    and SYS_STATUS's PREARM_CHECK bit both read them; `missing`: the sensors that deliver
    nothing (an injected failure), as PX4 says "Preflight Fail: ... missing"."""
    if missing:
        return f"pre-arm: {missing[0]} missing"
    if not gps_ok:
        return "pre-arm: no GPS fix"
    if outside_fence:
        return "pre-arm: outside the geofence"
    if not sim_alive:
        return "pre-arm: no simulator link"
    if s is None or not all(isfinite(c) for c in s):
        return "pre-arm: no valid state"
    return None


def outside_fence(allowed: bool, fence_action: str) -> bool:
    """The fence pre-arm check, as PX4's: outside (not `allowed`) with a GF_ACTION but none."""
    return fence_action != "none" and not allowed


def _battery(level: int, charge: float, cfg: BatteryConfig) -> tuple[str | None, list[Text]]:
    left = f"{100.0 * charge:.0f}% left"
    if level == battery.CHARGE_LOW:
        return None, [(mav.MAV_SEVERITY_WARNING, f"battery low: {left}")]
    action = cfg.low_action
    if level == battery.CHARGE_EMERGENCY and action != "warning":
        action = "land"
    name = "critical" if level == battery.CHARGE_CRITICAL else "emergency"
    return action, [(mav.MAV_SEVERITY_CRITICAL, f"battery {name}: {left}, {action}")]


# The inputs a mode can lose (flight_modes' input column): how old is too old [s], and what is
# said when it is; the action is PX4's without RC, hold.
INPUTS = {"sticks": ("manual_age_s", MANUAL_TIMEOUT_S, "manual control lost: holding"),
          "setpoints": ("setpoint_age_s", SETPOINT_TIMEOUT_S,
                        "offboard setpoints stopped: holding")}  # fmt: skip


def _input_lost(mode: FlightMode | None, h: Health) -> tuple[str | None, list[Text]]:
    """A steered mode whose input has stopped: hold (follow-me brakes in its mode instead)."""
    lost = INPUTS.get(mode.input) if mode is not None and mode.input else None  # type: ignore[arg-type]
    if lost is None or getattr(h, lost[0]) <= lost[1]:
        return None, []
    return "hold", [(mav.MAV_SEVERITY_WARNING, lost[2])]


def _follow(mode: FlightMode | None, h: Health, lost: bool) -> tuple[bool, list[Text]]:
    """Follow-me without its target for follow.LOST_S: said once, and again when it is back."""
    if mode is None or mode.input != "target":
        return lost, []
    now_lost = h.target_age_s > follow.LOST_S
    if now_lost and not lost:
        return True, [(mav.MAV_SEVERITY_WARNING, "follow-me: no target, holding")]
    if lost and not now_lost:
        return False, [(mav.MAV_SEVERITY_INFO, "follow-me: target seen")]
    return now_lost, []


def commander_step(v: Vehicle, latched: Latched, h: Health, fs: Failsafe, bat: BatteryConfig
                   ) -> tuple[Latched, list[Text], str | None]:  # fmt: skip
    """One control period's failsafes: what is now latched, what to say, and the action to
    take (None: none; else hold, return, land, terminate or disarm)."""
    if not v.armed:
        return latched, [], None
    texts: list[Text] = []
    actions: list[str] = []
    level = battery.charge_state(h.charge, bat.low_thr, bat.crit_thr, bat.emergen_thr)
    if level > latched.battery_level:
        action, said = _battery(level, h.charge, bat)
        latched, texts = latched._replace(battery_level=level), texts + said
        actions += [action] if action else []
    if not h.gps_ok and not latched.gps and not v.landed:
        latched = latched._replace(gps=True)
        texts.append((mav.MAV_SEVERITY_CRITICAL, "GPS lost: land"))
        actions.append("land")
    if h.gcs_silent_s is not None and not latched.gcs and h.gcs_silent_s > fs.gcs_loss_timeout_s:
        latched = latched._replace(gcs=True)
        texts.append((mav.MAV_SEVERITY_CRITICAL, f"ground station lost: {fs.gcs_loss_action}"))
        actions.append(fs.gcs_loss_action)
    # The fence leaves a vehicle alone that is already coming down (or made to).
    mode = v.mode
    going_down = (mode is not None and not mode.fence_acts) or any(
        SEVERITY.get(a, 0) >= SEVERITY["return"] for a in actions)  # fmt: skip
    if not h.fence_breached:
        if latched.fence:  # back inside: the next breach acts again
            latched = latched._replace(fence=False)
    elif not latched.fence and not going_down:
        latched = latched._replace(fence=True)
        texts.append((mav.MAV_SEVERITY_CRITICAL, f"geofence breach: {fs.fence_action}"))
        actions.append(fs.fence_action)
    acting = [a for a in actions if a in SEVERITY]
    if acting:  # the vehicle leaves its mode: its own input no longer matters
        return latched, texts, max(acting, key=SEVERITY.__getitem__)
    lost_action, said = _input_lost(mode, h)
    target_lost, said_too = _follow(mode, h, latched.target_lost)
    if target_lost != latched.target_lost:
        latched = latched._replace(target_lost=target_lost)
    return latched, texts + said + said_too, lost_action


def gcs_heard(latched: Latched) -> tuple[Latched, list[Text]]:
    """A ground-station HEARTBEAT: a lost link is back (the next outage acts again)."""
    if not latched.gcs:
        return latched, []
    return latched._replace(gcs=False), [(mav.MAV_SEVERITY_INFO, "ground station back")]


def act(action: str, v: Vehicle, s: tuple[float, ...], t: float, vc: VehicleConfig,
        dest: tuple[float, float]) -> Vehicle:  # fmt: skip
    """A failsafe's action at state s, time t [s]: hold, return (to dest, the closest of home
    and the rally points), land, or terminate and disarm (motors off: the vehicle falls, as
    PX4's flight termination); anything else (warning, none, continue) changes nothing."""
    if action == "hold":
        return hold(v, s, t)
    if action == "return":
        return return_to_launch(v, s, t, vc, dest)[0]
    if action == "land":
        return land(v, s, t, vc)[0]
    if action in ("terminate", "disarm"):
        return disarm(v, force=True)[0]
    return v
