"""The commander's failsafes, as PX4 acts on them, without sockets: every failsafe in every
mode, disarmed, armed on the ground and flying (PX4's commander/failsafe/failsafe_test.cpp
tests its state machine the same way), then the latching and the pre-arm checks."""

from __future__ import annotations

import itertools
from dataclasses import replace

import pytest

from quadlink.controller import battery, commander, follow
from quadlink.controller.commander import Health, Latched, arming_refusal, commander_step
from quadlink.controller.modes import (
    MAIN_ALTCTL,
    MAIN_AUTO,
    MAIN_OFFBOARD,
    MAIN_POSCTL,
    SUB_FOLLOW_TARGET,
    SUB_LAND,
    SUB_LOITER,
    SUB_MISSION,
    SUB_ORBIT,
    SUB_RTL,
    SUB_TAKEOFF,
    Vehicle,
)
from quadlink.controller.params import BatteryConfig, Failsafe, VehicleConfig

MODES = {
    "Hold": (MAIN_AUTO, SUB_LOITER), "Mission": (MAIN_AUTO, SUB_MISSION),
    "Return": (MAIN_AUTO, SUB_RTL), "Land": (MAIN_AUTO, SUB_LAND),
    "Takeoff": (MAIN_AUTO, SUB_TAKEOFF), "Follow Me": (MAIN_AUTO, SUB_FOLLOW_TARGET),
    "Offboard": (MAIN_OFFBOARD, SUB_LOITER), "Position": (MAIN_POSCTL, SUB_LOITER),
    "Altitude": (MAIN_ALTCTL, SUB_LOITER), "Orbit": (MAIN_POSCTL, SUB_ORBIT),
}  # fmt: skip
STATES = {"disarmed": (False, True), "on the ground": (True, True), "flying": (True, False)}
FRESH = Health(setpoint_age_s=0.0, manual_age_s=0.0, target_age_s=0.0, gcs_silent_s=0.0)
NAV_DLL_ACT = ("continue", "hold", "return", "land", "terminate", "disarm")
GF_ACTION = ("none", "warning", "hold", "return", "terminate", "land")
COM_LOW_BAT_ACT = ("warning", "land", "return")
BAT = BatteryConfig()


def failsafes():
    """(name, health, failsafe settings, battery settings, PX4's action in mode on the ground
    or flying): each failsafe with each setting of its parameter."""
    fs = Failsafe()
    for act in COM_LOW_BAT_ACT:
        b = replace(BAT, low_action=act)
        yield (f"battery low, {act}", FRESH._replace(charge=0.10), fs, b,
               lambda mode, flying: None)  # fmt: skip
        yield (f"battery critical, {act}", FRESH._replace(charge=0.06), fs, b,
               lambda mode, flying, act=act: None if act == "warning" else act)  # fmt: skip
        yield (f"battery emergency, {act}", FRESH._replace(charge=0.01), fs, b,
               lambda mode, flying, act=act: None if act == "warning" else "land")  # fmt: skip
    yield ("GPS lost", FRESH._replace(gps_ok=False), fs, BAT,
           lambda mode, flying: "land" if flying else None)  # fmt: skip
    for act in NAV_DLL_ACT:
        yield (f"link lost, {act}", FRESH._replace(gcs_silent_s=11.0),
               replace(fs, gcs_loss_action=act), BAT,
               lambda mode, flying, act=act: None if act == "continue" else act)  # fmt: skip
    for act in GF_ACTION:
        yield (f"fence breach, {act}", FRESH._replace(fence_breached=True),
               replace(fs, fence_action=act), BAT,
               lambda mode, flying, act=act: None if mode in ("Return", "Land")
               or act in ("none", "warning") else act)  # fmt: skip
    yield (
        "sticks lost",
        FRESH._replace(manual_age_s=0.6),
        fs,
        BAT,
        lambda mode, flying: "hold" if mode in ("Position", "Altitude") else None,
    )
    yield (
        "offboard lost",
        FRESH._replace(setpoint_age_s=0.6),
        fs,
        BAT,
        lambda mode, flying: "hold" if mode == "Offboard" else None,
    )
    # Follow-me without its target brakes and waits in its mode (no mode change).
    yield (
        "follow target lost",
        FRESH._replace(target_age_s=follow.LOST_S + 0.1),
        fs,
        BAT,
        lambda mode, flying: None,
    )


CASES = [(f[0], mode, state, f) for f, mode, state in
         itertools.product(failsafes(), MODES, STATES)]  # fmt: skip


def vehicle(mode: str, state: str) -> Vehicle:
    main, sub = MODES[mode]
    armed, landed = STATES[state]
    return Vehicle(armed=armed, main_mode=main, sub_mode=sub, landed=landed)


@pytest.mark.parametrize(("failsafe", "mode", "state", "case"), CASES,
                         ids=[f"{c[0]}-{c[1]}-{c[2]}" for c in CASES])  # fmt: skip
def test_each_failsafe_in_each_mode_takes_px4s_action(failsafe, mode, state, case):
    _, health, fs, bat, expected = case
    latched, texts, action = commander_step(vehicle(mode, state), Latched(), health, fs, bat)
    if state == "disarmed":
        assert (latched, texts, action) == (Latched(), [], None)
        return
    assert action == expected(mode, state == "flying")
    if action is not None:
        assert texts, "an action is always said"


@pytest.mark.parametrize("mode", MODES)
def test_nothing_acts_while_all_is_well(mode):
    for state in STATES:
        assert commander_step(vehicle(mode, state), Latched(), FRESH, Failsafe(), BAT) == (
            Latched(), [], None)  # fmt: skip


def test_follow_me_says_once_that_its_target_is_lost_and_again_when_it_is_back():
    v = vehicle("Follow Me", "flying")
    lost = FRESH._replace(target_age_s=10.0)
    latched, texts, _ = commander_step(v, Latched(), lost, Failsafe(), BAT)
    assert latched.target_lost and [t for _, t in texts] == ["follow-me: no target, holding"]
    latched, texts, _ = commander_step(v, latched, lost, Failsafe(), BAT)
    assert latched.target_lost and texts == []
    latched, texts, _ = commander_step(v, latched, FRESH, Failsafe(), BAT)
    assert not latched.target_lost and [t for _, t in texts] == ["follow-me: target seen"]


def test_each_failsafe_acts_once_until_its_condition_clears():
    v, fs = vehicle("Mission", "flying"), replace(Failsafe(), fence_action="hold")
    breach = FRESH._replace(fence_breached=True)
    latched, _, action = commander_step(v, Latched(), breach, fs, BAT)
    assert action == "hold"
    assert commander_step(v, latched, breach, fs, BAT)[2] is None  # still out: once a breach
    latched, _, _ = commander_step(v, latched, FRESH, fs, BAT)  # back inside
    assert commander_step(v, latched, breach, fs, BAT)[2] == "hold"  # a new breach acts

    silent = FRESH._replace(gcs_silent_s=20.0)
    latched, _, action = commander_step(v, Latched(), silent, fs, BAT)
    assert action == "return" and commander_step(v, latched, silent, fs, BAT)[2] is None
    latched, said = commander.gcs_heard(latched)
    assert [t for _, t in said] == ["ground station back"]
    assert commander_step(v, latched, silent, fs, BAT)[2] == "return"


def test_the_battery_acts_once_per_level_and_never_for_a_level_it_passed():
    v, bat = vehicle("Hold", "flying"), replace(BAT, low_action="return")
    latched, _, action = commander_step(v, Latched(), FRESH._replace(charge=0.06), Failsafe(), bat)
    assert action == "return" and latched.battery_level == battery.CHARGE_CRITICAL
    assert commander_step(v, latched, FRESH._replace(charge=0.06), Failsafe(), bat)[2] is None
    assert commander_step(v, latched, FRESH._replace(charge=0.10), Failsafe(), bat)[2] is None
    assert commander_step(v, latched, FRESH._replace(charge=0.01), Failsafe(), bat)[2] == "land"


def test_the_most_severe_of_simultaneous_actions_wins():
    """Critical battery (return) and a lost GPS (land) in one period: land, both said."""
    bat = replace(BAT, low_action="return")
    both = FRESH._replace(charge=0.06, gps_ok=False)
    _, texts, action = commander_step(vehicle("Mission", "flying"), Latched(), both,
                                      Failsafe(), bat)  # fmt: skip
    assert action == "land" and len(texts) == 2
    # A return made in this period spares the fence: it is already on its way home.
    fenced = FRESH._replace(charge=0.06, fence_breached=True)
    fs = replace(Failsafe(), fence_action="hold")
    latched, texts, action = commander_step(vehicle("Mission", "flying"), Latched(), fenced, fs,
                                            bat)  # fmt: skip
    assert action == "return" and not latched.fence and len(texts) == 1


S = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize(("sim_alive", "s", "gps_ok", "outside", "why"), [
    (True, S, True, False, None),
    (True, S, False, False, "pre-arm: no GPS fix"),
    (True, S, True, True, "pre-arm: outside the geofence"),
    (False, S, True, False, "pre-arm: no simulator link"),
    (True, None, True, False, "pre-arm: no valid state"),
    (True, (float("nan"), *S[1:]), True, False, "pre-arm: no valid state"),
    (False, None, False, True, "pre-arm: no GPS fix"),  # the first refusal is the one said
])  # fmt: skip
def test_the_pre_arm_checks(sim_alive, s, gps_ok, outside, why):
    assert arming_refusal(sim_alive, s, gps_ok, outside) == why


def test_the_fence_pre_arm_check_is_off_with_gf_action_none():
    assert commander.outside_fence(False, "return") and not commander.outside_fence(False, "none")
    assert not commander.outside_fence(True, "return")


@pytest.mark.parametrize(("action", "mode", "armed"), [
    ("hold", "Hold", True), ("return", "Return", True), ("land", "Land", True),
    ("terminate", "Hold", False), ("disarm", "Hold", False), ("warning", "Offboard", True),
    ("continue", "Offboard", True), ("none", "Offboard", True),
])  # fmt: skip
def test_each_action_puts_the_vehicle_in_px4s_mode(action, mode, armed):
    """From offboard flight 10 m up: the mode each action leads to, armed or not."""
    s = (0.0, 0.0, 10.0) + (0.0,) * 9
    v = commander.act(action, vehicle("Offboard", "flying"), s, 1.0, VehicleConfig(), (0.0, 0.0))
    assert ((v.main_mode, v.sub_mode), v.armed) == (MODES[mode], armed)
