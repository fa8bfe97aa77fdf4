"""The simulated battery: the rotors' power from Eq. 1's drag torque, the pack's voltage and
current from its internal resistance, its charge from the current; PX4's thresholds."""

from __future__ import annotations

import math

import pytest

from quadlink.common.schema import ConfigError, from_table
from quadlink.config import Config
from quadlink.controller import battery
from quadlink.controller.params import BatteryConfig

P = Config().plant
B = BatteryConfig()
W_HOVER = math.sqrt(P.m * P.g / (4.0 * P.kt))  # each rotor's thrust kt w^2 carries m g / 4


def test_hover_power_is_the_drag_torque_times_the_rotor_speed():
    p = battery.p_shaft((W_HOVER,) * 4, P.kb)
    assert p == pytest.approx(4.0 * P.kb * W_HOVER**3)
    assert p == pytest.approx(320.5, abs=0.5)  # the paper's Table 1: kb w^2 = 0.129 N m
    # The sign of a rotor's spin does not change the power it takes.
    assert battery.p_shaft((W_HOVER, -W_HOVER, W_HOVER, -W_HOVER), P.kb) == pytest.approx(p)


def test_the_pack_delivers_the_electrical_power_through_its_internal_resistance():
    bat = battery.step(battery.Battery(), (W_HOVER,) * 4, P.kb, 0.004, B, True)
    p_e = battery.p_shaft((W_HOVER,) * 4, P.kb) / B.efficiency + B.idle_w
    v_oc = battery.v_open(1.0, B)
    assert v_oc == pytest.approx(4 * 4.05)
    assert bat.voltage * bat.current == pytest.approx(p_e, rel=1e-9)  # P = V I at the terminals
    assert bat.voltage == pytest.approx(v_oc - bat.current * B.r_internal, rel=1e-12)
    assert 25.0 < bat.current < 35.0


def test_charge_and_energy_drawn_add_up_over_a_hover():
    """60 s of hover at 250 Hz: the charge drawn is the integral of the current, the energy
    the integral of V I, and the state of charge falls by the charge over the capacity."""
    bat, dt, currents = battery.Battery(), 0.004, []
    for _ in range(15_000):
        bat = battery.step(bat, (W_HOVER,) * 4, P.kb, dt, B, True)
        currents.append(bat.current)
    mah = sum(currents) * dt / 3.6
    assert bat.consumed_mah == pytest.approx(mah, rel=1e-9)
    assert 1.0 - bat.soc == pytest.approx(mah / B.capacity_mah, rel=1e-9)
    p_e = battery.p_shaft((W_HOVER,) * 4, P.kb) / B.efficiency + B.idle_w
    assert bat.energy_j == pytest.approx(p_e * 60.0, rel=1e-6)
    # As the voltage sags the same power needs more current.
    assert currents[-1] > currents[0]
    # Hover time from here: about ten minutes for the default 4S 5000 mAh.
    assert 400.0 < battery.time_remaining_s(bat, B) < 800.0


def test_disarmed_nothing_is_drawn():
    bat = battery.step(battery.Battery(soc=0.5), (W_HOVER,) * 4, P.kb, 1.0, B, False)
    assert (bat.soc, bat.current, bat.voltage) == (0.5, 0.0, battery.v_open(0.5, B))


def test_charge_states_follow_px4s_thresholds_and_must_be_ordered():
    levels = [battery.charge_state(s, 0.15, 0.07, 0.05) for s in (0.5, 0.15, 0.07, 0.05, 0.0)]
    assert levels == [battery.CHARGE_OK, battery.CHARGE_LOW, battery.CHARGE_CRITICAL,
                      battery.CHARGE_EMERGENCY, battery.CHARGE_EMERGENCY]  # fmt: skip
    with pytest.raises(ConfigError, match="emergen_thr <= crit_thr <= low_thr"):
        from_table(BatteryConfig, {"crit_thr": 0.2}, "battery")


def test_battery_status_reports_the_pack_as_mavsdk_adds_it_up():
    bat = battery.step(battery.Battery(), (W_HOVER,) * 4, P.kb, 10.0, B, True)
    f = battery.battery_status(bat, B, battery.CHARGE_OK)
    cells = [c for c in f["voltages"] if c != 65535]
    assert len(cells) == B.cells and sum(cells) / 1000.0 == pytest.approx(bat.voltage, abs=0.01)
    assert f["current_battery"] == round(100 * bat.current)
    assert f["battery_remaining"] == round(100 * bat.soc)
