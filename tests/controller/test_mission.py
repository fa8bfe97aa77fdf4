"""Missions in the pure core: every refusal names its fault with the right MAV_MISSION_RESULT,
and a mission flown by the hybrid laws on the Eq. 1 plant reaches every item in order, within its
acceptance radius, on a reference without steps, and lands."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from quadlink.common.frames import Home, enu_to_ned, ned_to_geodetic
from quadlink.config import Config
from quadlink.controller import mission as ms
from quadlink.controller import modes
from quadlink.controller.flight import control_init, control_step, make_laws
from quadlink.controller.geofence import Fence, Zone, allows
from quadlink.sitl.disturbances import make_disturbance
from quadlink.sitl.dynamics import State
from quadlink.sitl.plant import plant_advance

HOME = Home()
CFG = Config()


def at(x: float, y: float, z: float, command: int = ms.NAV_WAYPOINT, **params) -> ms.Item:
    """An item at (x east, y north, z up) [m] from home, altitude relative to home."""
    lat, lon, _ = ned_to_geodetic(enu_to_ned((x, y, z)), HOME)
    return ms.Item(ms.FRAME_GLOBAL_RELATIVE_ALT_INT, command, x=round(lat * 1e7),
                   y=round(lon * 1e7), z=z, **params)  # fmt: skip


def scenario(code: int):
    traj, _, duration = CFG.scenario(ms.SCENARIOS[code])
    return traj, duration


def takeoff(z: float) -> ms.Item:
    return ms.Item(ms.FRAME_GLOBAL_RELATIVE_ALT_INT, ms.NAV_TAKEOFF, z=z)


@pytest.mark.parametrize("item, result", [
    (ms.Item(ms.FRAME_MISSION, 183), ms.UNSUPPORTED),  # DO_SET_SERVO
    (ms.Item(1, ms.NAV_WAYPOINT), ms.UNSUPPORTED_FRAME),  # LOCAL_NED
    (ms.Item(ms.FRAME_MISSION, ms.NAV_WAYPOINT), ms.UNSUPPORTED_FRAME),
    (at(1, 1, 2, param1=-1.0), ms.INVALID_PARAM1),
    (at(1, 1, 2, param1=math.nan), ms.INVALID_PARAM1),
    (at(1, 1, 2, param2=-3.0), ms.INVALID_PARAM2),
    (at(1, 1, 2, param4=720.0), ms.INVALID_PARAM4),
    (at(1, 1, 2)._replace(x=int(91e7)), ms.INVALID_PARAM5_X),
    (at(1, 1, 2)._replace(y=int(-181e7)), ms.INVALID_PARAM6_Y),
    (at(1, 1, math.inf), ms.INVALID_PARAM7),
    (takeoff(-2.0), ms.INVALID_PARAM7),
    (ms.Item(ms.FRAME_MISSION, ms.DO_CHANGE_SPEED, param1=7, param2=2), ms.INVALID_PARAM1),
    (ms.Item(ms.FRAME_MISSION, ms.DO_CHANGE_SPEED, param1=1, param2=0), ms.INVALID_PARAM2),
    (ms.Item(ms.FRAME_MISSION, ms.QL_SCENARIO, param1=3), ms.INVALID_PARAM1),
    (ms.Item(ms.FRAME_MISSION, ms.NAV_DELAY, param1=-1, param2=14), ms.INVALID_PARAM1),
])  # fmt: skip
def test_an_item_the_vehicle_cannot_fly_is_refused_with_the_code_of_its_fault(item, result):
    why = ms.check_item(4, item)
    assert why is not None and why.result == result and why.reason.startswith("item 4")


def fence(radius: float, alt: float, *zones: Zone):
    """The geofence test check_mission takes: zones and the GF_MAX_* limits (0 = off)."""
    f = Fence(zones, radius, alt)
    return lambda p: allows(f, p)


def test_a_mission_outside_the_geofence_underground_or_too_long_is_refused():
    inside = [takeoff(3.0), at(5, 0, 3), at(0, 5, 3, ms.NAV_LAND)]
    assert ms.check_mission(inside, HOME, fence(10.0, 5.0), scenario) is None
    assert ms.check_mission(inside, HOME, fence(4.0, 5.0), scenario).result == ms.DENIED
    assert ms.check_mission([takeoff(6.0)], HOME, fence(0.0, 5.0), scenario).result == ms.DENIED
    assert ms.check_mission([at(1, 1, -3)], HOME, None, scenario).result == ms.INVALID_PARAM7
    far = [at(20_000, 0, 3)]
    assert ms.check_mission(far, HOME, None, scenario).result == ms.DENIED
    spiral = [ms.Item(ms.FRAME_MISSION, ms.QL_SCENARIO, param1=2)]  # a = 5 m, b = 3 m
    assert ms.check_mission(spiral, HOME, fence(6.0, 0.0), scenario) is None
    assert ms.check_mission(spiral, HOME, fence(4.0, 0.0), scenario).result == ms.DENIED
    many = [at(1, 1, 2)] * (ms.MAX_ITEMS + 1)
    assert ms.check_mission(many, HOME, None, scenario).result == ms.NO_SPACE
    # An uploaded zone: the landing at (0, 5) lies in a 2 m exclusion circle there.
    no_go = fence(0.0, 0.0, Zone(False, centre=(0.0, 5.0), radius=2.0))
    why = ms.check_mission(inside, HOME, no_go, scenario)
    assert why.result == ms.DENIED and why.reason == "item 2 outside the geofence"


def fly(items, t_end: float, pause: tuple[float, float] | None = None, vc=modes.VC,
        safe_point=lambda p: (0.0, 0.0)):  # fmt: skip
    """The vehicle core flying `items` from the ground on the Eq. 1 plant with the hybrid laws
    (pause: hold from t0 to t1, then resume; vc the [vehicle] table; safe_point where a return
    goes). Returns the log, every event with its time and state, and the final vehicle."""
    p, rotors = CFG.plant, CFG.rotor
    laws = make_laws("hybrid", CFG.nominal, CFG.gains, CFG.pid, rotors)
    d = make_disturbance(CFG.disturbance, p, "none")
    dt_us, h_us, n = CFG.sim.control_dt_us, CFG.sim.physics_dt_us, CFG.sim.substeps
    s, w = State(), (0.0,) * 4
    v, _ = modes.arm(modes.Vehicle(), s)
    v, events, why = modes.mission(v, items, HOME, s, 0.0, scenario, 0, None, vc, safe_point)
    assert why is None
    log, seen, c = [], [(0.0, e, s) for e in events], None
    for k in range(round(t_end * 1e6 / dt_us)):
        t = k * dt_us * 1e-6
        if pause and k == round(pause[0] * 1e6 / dt_us):
            v = modes.hold(v, s, t)
        if pause and k == round(pause[1] * 1e6 / dt_us):
            v, events, _ = modes.mission(v, items, HOME, s, t, scenario, 0)
            seen += [(t, e, s) for e in events]
        v, _, events = modes.update(v, s, t, vc)
        seen += [(t, e, s) for e in events]
        if not v.armed:
            break
        ref = modes.reference(v, s, t)
        c = control_init(laws, s, ref) if c is None else c
        out, c = control_step(laws, s, ref, c, dt_us * 1e-6)
        log.append((t, *s[:3], ref.x[0], ref.y[0], ref.z[0], ref.x[1], ref.y[1], ref.z[1]))
        s, w = plant_advance(s, w, out.w, k * dt_us, h_us, n, p, rotors, d)
    return np.array(log), seen, v


FOUR = [takeoff(3.0), at(4, 0, 3, param1=1.0), ms.Item(ms.FRAME_MISSION, ms.DO_CHANGE_SPEED,
        param1=1, param2=3.0), at(4, 4, 4, param2=0.3), at(0, 4, 3, ms.NAV_LOITER_TIME,
        param1=2.0), ms.Item(ms.FRAME_MISSION, ms.NAV_DELAY, param1=1.5, param2=-1, param3=-1,
        param4=-1), at(0, 0, 0, ms.NAV_LAND)]  # fmt: skip


def assert_smooth(log: np.ndarray, dt: float) -> None:
    """The reference has no step: its speed stays under 4 m/s and its acceleration under
    5 m/s^2 from one control period to the next (a step would be metres in one period)."""
    dv = np.abs(np.diff(log[:, 7:10], axis=0)).max(axis=1)
    dp = np.abs(np.diff(log[:, 4:7], axis=0)).max()
    assert dp < 4.0 * dt and dv.max() < 5.0 * dt, (dp, dv.max())


def test_a_mission_reaches_every_item_in_order_within_its_radius_and_lands():
    log, seen, v = fly(FOUR, 80.0)
    reached = [(t, e.seq, s) for t, e, s in seen if e.kind == "reached"]
    assert [seq for _, seq, _ in reached] == list(range(len(FOUR)))
    for _, seq, s in reached:
        it = FOUR[seq]
        p = ms.position(it, HOME)
        if it.command == ms.NAV_WAYPOINT:
            radius = it.param2 or ms.ACCEPTANCE_M
            assert math.dist(s[:3], p) < radius
        if it.command == ms.NAV_LAND:
            assert s[2] <= ms.LANDED_Z and math.hypot(s[0] - p[0], s[1] - p[1]) < 0.2
    t_reached = {seq: t for t, seq, _ in reached}
    assert t_reached[2] - t_reached[1] == pytest.approx(1.0, abs=0.01)  # the hold at item 1
    assert t_reached[5] - t_reached[4] == pytest.approx(2.0, abs=0.01)  # loitering at item 4
    assert [e.kind for _, e, _ in seen][-2:] == ["done", "landed"]
    assert not v.armed and v.landed
    assert_smooth(log, CFG.sim.control_dt_us * 1e-6)


def test_a_paused_mission_resumes_its_item_without_a_step_in_the_reference():
    log, seen, v = fly(FOUR, 80.0, pause=(9.0, 12.0))  # mid-way to item 1
    assert [e.seq for _, e, _ in seen if e.kind == "reached"] == list(range(len(FOUR)))
    assert [e.seq for t, e, _ in seen if e.kind == "current" and t == 12.0] == [1]
    assert not v.armed
    assert_smooth(log, CFG.sim.control_dt_us * 1e-6)  # the hold stops smoothly too


def test_a_mission_ending_in_return_to_launch_lands_at_home():
    items = [takeoff(2.0), at(3, -2, 2), ms.Item(ms.FRAME_MISSION, ms.NAV_RETURN_TO_LAUNCH)]
    log, seen, v = fly(items, 60.0)
    assert not v.armed
    assert math.hypot(log[-1, 1], log[-1, 2]) < 0.1 and log[-1, 3] <= ms.LANDED_Z


def test_a_return_item_flies_the_vehicles_return_to_its_safe_point():
    """As PX4 switches to its RTL at a return item: RTL_RETURN_ALT (5 m here) climbed first,
    then across to the safe point the vehicle picked (a rally point at (6, 6)), landed there."""
    vc = dataclasses.replace(modes.VC, rtl_return_alt_m=5.0)
    items = [takeoff(2.0), at(3, -2, 2), ms.Item(ms.FRAME_MISSION, ms.NAV_RETURN_TO_LAUNCH)]
    log, seen, v = fly(items, 80.0, vc=vc, safe_point=lambda p: (6.0, 6.0))
    assert not v.armed
    assert math.hypot(log[-1, 1] - 6.0, log[-1, 2] - 6.0) < 0.1 and log[-1, 3] <= ms.LANDED_Z
    t_at = next(t for t, e, _ in seen if e.kind == "reached" and e.seq == 1)
    after = log[log[:, 0] > t_at]
    leaving = after[np.hypot(after[:, 1] - 3.0, after[:, 2] + 2.0) > 0.5]
    assert leaving[0, 3] > 4.8  # climbed to RTL_RETURN_ALT before it went across


def test_a_scenario_item_flies_the_papers_reference_from_home():
    traj, duration = scenario(0)  # fixed point; the item ends 1 s after it (its stop)
    log, seen, v = fly([ms.Item(ms.FRAME_MISSION, ms.QL_SCENARIO, param1=0)], duration + 2.0)
    assert [e.kind for _, e, _ in seen if e.kind in ("reached", "done")] == ["reached", "done"]
    r = traj.r(0.0)
    assert log[-1, 1:4] == pytest.approx((r.x[0], r.y[0], r.z[0]), abs=0.05)


@pytest.mark.parametrize("then", ["mission", "land", "return", "reposition", "takeoff"])
def test_a_mode_entered_while_the_reference_moves_continues_it_without_a_step(then):
    """Out of the spiral at speed into hold, and while the hold's stop still moves, into another
    mode: the reference's position, velocity, acceleration and jerk carry on unchanged."""
    s = State(x=5.0, z=4.0)
    v, _ = modes.arm(modes.Vehicle(), s)
    v, _, why = modes.mission(v, [], HOME, s, 0.0, scenario, 2)  # the spiral, no mission
    assert why is None
    v = modes.hold(v, s, 10.0)
    t = 10.5
    before = modes.reference(v, s, t)
    assert math.hypot(before.x[1], before.y[1]) > 3.0  # still braking
    if then == "mission":
        v, _, why = modes.mission(v, [at(0, 0, 3)], HOME, s, t, scenario, 2)
    elif then == "land":
        v, why = modes.land(v, s, t)
    elif then == "return":
        v, why = modes.return_to_launch(v, s, t)
    elif then == "reposition":
        v, why = modes.reposition(v._replace(landed=False), s, t, (0.0, 0.0, 3.0, 0.0), 2.0)
    else:
        v, why = modes.takeoff(v, s, t, 6.0)
    assert why is None
    after = modes.reference(v, s, t)
    for k in range(3):
        assert after[k][:4] == pytest.approx(before[k][:4], abs=1e-9), (k, before[k], after[k])
