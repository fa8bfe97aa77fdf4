"""Mode changes in the pure core: every mode a ground station can command, entered from every
other, flies its own reference (issue 11's safety defect: a landing commanded in OFFBOARD was
acknowledged while the offboard setpoints kept flying the vehicle)."""

from __future__ import annotations

import math

import pytest

from quadlink.common.frames import Home, enu_to_ned, ned_to_geodetic
from quadlink.config import Config
from quadlink.controller import mission as ms
from quadlink.controller import modes
from quadlink.sitl.dynamics import State

HOME = Home()
CFG = Config()
FAR = (100.0, -80.0, 40.0)  # where the stale offboard setpoint would take the vehicle [m]
S = State(x=2.0, y=1.0, z=5.0)  # flying, at rest
LAT, LON, _ = ned_to_geodetic(enu_to_ned((3.0, 3.0, 5.0)), HOME)
WAYPOINT = ms.Item(ms.FRAME_GLOBAL_RELATIVE_ALT_INT, ms.NAV_WAYPOINT, x=round(LAT * 1e7),
                   y=round(LON * 1e7), z=5.0)  # fmt: skip


def scenario(code: int):
    traj, _, duration = CFG.scenario(ms.SCENARIOS[code])
    return traj, duration


def enter(v: modes.Vehicle, mode: str, t: float) -> modes.Vehicle:
    """v after a ground station's change to `mode` at t; asserts it was accepted."""
    if mode == "offboard":
        v, why = modes.offboard(v, S)
        v = modes.follow(v, modes.Setpoint((S[0], S[1], S[2]), None, None, 0.0), 0.004)
    elif mode == "hold":
        v, why = modes.hold(v, S, t), None
    elif mode == "takeoff":
        v, why = modes.takeoff(v, S, t, 8.0)
    elif mode == "land":
        v, why = modes.land(v, S, t)
    elif mode == "return":
        v, why = modes.return_to_launch(v, S, t)
    elif mode == "mission":
        v, _, why = modes.mission(v, [WAYPOINT], HOME, S, t, scenario, 0)
    else:
        v, why = modes.reposition(v, S, t, (3.0, 3.0, 5.0, 0.0), 2.0)
    assert why is None, why
    return v


MODES = ("offboard", "hold", "takeoff", "land", "return", "mission", "reposition")


@pytest.mark.parametrize("first", MODES)
@pytest.mark.parametrize("then", [m for m in MODES if m != "offboard"])
def test_every_mode_change_flies_the_new_modes_reference(first, then):
    v, _ = modes.arm(modes.Vehicle(), True, S)
    v = v._replace(landed=False)
    v = enter(v, first, 1.0)
    v = enter(v, then, 2.0)
    assert v.main_mode == modes.MAIN_AUTO and v.offboard_ref is None
    assert v.mode_name == {"reposition": "hold"}.get(then, then)
    # The ground station keeps streaming a setpoint far away (MAVSDK's Offboard sends at 20 Hz
    # until stopped); the vehicle's loop feeds it to the modes while OFFBOARD is the mode. Over
    # the next 20 s the reference never heads for it: it stays within the new mode's own reach
    # of where the vehicle was (home for a return, 8 m up for a take-off).
    far = modes.Setpoint(FAR, None, None, 1.0)
    for k in range(0, 200):
        if v.main_mode == modes.MAIN_OFFBOARD:  # as controller.vehicle's loop does
            v = modes.follow(v, far, 0.1)
        r = modes.reference(v, S, 2.0 + 0.1 * k)
        p = (r.x[0], r.y[0], r.z[0])
        assert math.dist(p, FAR) > math.dist((S[0], S[1], S[2]), FAR) - 5.0, (k, p)
        assert -1.0 <= p[2] <= 10.0 and math.hypot(p[0], p[1]) < 6.0, (k, p)


@pytest.mark.parametrize("first", [m for m in MODES if m != "offboard"])
def test_offboard_entered_from_any_mode_follows_the_setpoint(first):
    v, _ = modes.arm(modes.Vehicle(), True, S)
    v = enter(v._replace(landed=False), first, 1.0)
    v = enter(v, "offboard", 2.0)
    assert v.main_mode == modes.MAIN_OFFBOARD and v.mode_name == "offboard"
    v = modes.follow(v, modes.Setpoint(FAR, None, None, 1.0), 0.004)
    r = modes.reference(v, S, 2.0)
    assert (r.x[0], r.y[0], r.z[0]) == FAR
