"""The vehicle's battery: a LiPo pack drained by the rotors' electrical power. Pure.

Symbol   Code        Meaning                                                  Unit
P_m      p_shaft     shaft power, sum_i kb w_i^2 |w_i| (Eq. 1's rotor drag     W
                     torque kb w^2, its reaction on the frame, times w)
eta      efficiency  motors and ESCs: P_e = P_m / eta + P_idle                 -
V_oc     v_open      open-circuit voltage, n (V_e + (V_f - V_e) soc)           V
R        r_internal  the pack's internal resistance                            ohm
I        current     from P_e = (V_oc - I R) I, the smaller root               A
soc      soc         state of charge, d soc/dt = -I / (3600 C)                 -

The autopilot simulates its battery from what it commands, as PX4's SITL battery simulator does
from its throttle; the simulated motors do not weaken as the voltage sags. With the paper's
Table 1 (kb = 3.357e-7 N m s^2) hovering takes 320 W of shaft power, several times what a real
0.5 kg quadcopter draws, so a pack of [battery]'s default size lasts about ten minutes.
"""

from __future__ import annotations

from math import sqrt
from typing import NamedTuple

from quadlink.controller.params import BatteryConfig

# MAV_BATTERY_CHARGE_STATE: the level reached, from the remaining charge and PX4's thresholds.
CHARGE_OK, CHARGE_LOW, CHARGE_CRITICAL, CHARGE_EMERGENCY = 1, 2, 3, 4


class Battery(NamedTuple):
    """What the pack holds and last gave."""

    soc: float = 1.0  # state of charge, 1 full
    voltage: float = 0.0  # terminal voltage [V]; 0 before the first step
    current: float = 0.0  # [A]
    consumed_mah: float = 0.0
    energy_j: float = 0.0  # electrical energy drawn [J]


def p_shaft(w: tuple[float, ...], kb: float) -> float:
    """The rotors' shaft power [W] at speeds w [rad/s]."""
    return sum(kb * wi * wi * abs(wi) for wi in w)


def v_open(soc: float, b: BatteryConfig) -> float:
    """Open-circuit voltage of the pack [V] (linear in the charge between empty and full)."""
    return b.cells * (b.v_empty + (b.v_charged - b.v_empty) * max(0.0, min(1.0, soc)))


def step(bat: Battery, w: tuple[float, ...], kb: float, dt: float, b: BatteryConfig,
         armed: bool) -> Battery:  # fmt: skip
    """The pack after dt [s] at rotor speeds w; disarmed, nothing is drawn."""
    v_oc = v_open(bat.soc, b)
    p_e = p_shaft(w, kb) / b.efficiency + b.idle_w if armed else 0.0
    r = b.r_internal
    # P_e = (V_oc - I R) I; beyond V_oc^2 / 4R the pack cannot deliver it: its maximum power.
    disc = max(0.0, v_oc * v_oc - 4.0 * r * p_e)
    current = (v_oc - sqrt(disc)) / (2.0 * r) if r > 0.0 else p_e / v_oc
    soc = max(0.0, bat.soc - current * dt / (3600.0 * b.capacity_mah * 1e-3))
    v = v_oc - current * r
    return Battery(soc, v, current, bat.consumed_mah + current * dt / 3.6,
                   bat.energy_j + v * current * dt)  # fmt: skip


def emptied(bat: Battery, b: BatteryConfig) -> Battery:
    """The pack read as empty (an injected battery failure): every cell at v_empty, nothing
    left, as PX4's battery simulator forces its voltage."""
    return bat._replace(soc=0.0, voltage=b.cells * b.v_empty)


def charge_state(soc: float, low: float, critical: float, emergency: float) -> int:
    """MAV_BATTERY_CHARGE_STATE for a remaining charge and PX4's BAT_*_THR."""
    if soc <= emergency:
        return CHARGE_EMERGENCY
    if soc <= critical:
        return CHARGE_CRITICAL
    if soc <= low:
        return CHARGE_LOW
    return CHARGE_OK


def time_remaining_s(bat: Battery, b: BatteryConfig) -> float:
    """At the present current, how long until empty [s] (0 when nothing is drawn)."""
    if bat.current <= 0.0:
        return 0.0
    return bat.soc * 3600.0 * b.capacity_mah * 1e-3 / bat.current


def battery_status(bat: Battery, b: BatteryConfig, level: int) -> dict:
    """BATTERY_STATUS's fields: one LiPo pack for everything, its cells' voltages [mV] (their
    sum is the pack's, as MAVSDK adds them), current [cA], consumed charge [mAh] and energy
    [hJ], remaining [%] and time [s], and the charge state."""
    cell_mv = min(65534, round(bat.voltage / b.cells * 1000.0))
    cells = [cell_mv] * b.cells + [65535] * (10 - b.cells)  # UINT16_MAX: no such cell
    return dict(id=0, battery_function=1, type=1, temperature=32767, voltages=cells,
                current_battery=round(bat.current * 100.0),
                current_consumed=round(bat.consumed_mah), energy_consumed=round(bat.energy_j / 100),
                battery_remaining=round(100.0 * bat.soc), time_remaining=round(
                    time_remaining_s(bat, b)), charge_state=level)  # fmt: skip
