"""Mode changes in the pure core: every mode a ground station can command, entered from every
other, flies its own reference (issue 11's safety defect: a landing commanded in OFFBOARD was
acknowledged while the offboard setpoints kept flying the vehicle)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadlink.common.frames import Home, enu_to_ned, ned_to_geodetic
from quadlink.config import Config
from quadlink.controller import geofence, modes, shaping
from quadlink.controller import mission as ms
from quadlink.controller.flight import control_init, control_step, make_laws
from quadlink.sitl.disturbances import make_disturbance
from quadlink.sitl.dynamics import State
from quadlink.sitl.plant import plant_advance

HOME = Home()
CFG = Config()
NO_FENCE = geofence.Fence()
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
    v, _ = modes.arm(modes.Vehicle(), S)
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
    v, _ = modes.arm(modes.Vehicle(), S)
    v = enter(v._replace(landed=False), first, 1.0)
    v = enter(v, "offboard", 2.0)
    assert v.main_mode == modes.MAIN_OFFBOARD and v.mode_name == "offboard"
    for _ in range(round(60.0 / 0.004)):  # shaped: it takes its time, without a step
        v = modes.follow(v, modes.Setpoint(FAR, None, None, 1.0), 0.004)
    r = modes.reference(v, S, 2.0)
    assert math.dist((r.x[0], r.y[0], r.z[0]), FAR) < 0.01 and r.psi[0] == pytest.approx(1.0)


HOVER = State(z=3.0)


def fly_offboard(setpoints, t_end: float, start: State = HOVER):
    """Hovering at `start`, OFFBOARD with setpoints(t) -> Setpoint, the hybrid-bl laws on the
    Eq. 1 plant, as the vehicle's loop does it. Returns rows of (t, the 12 states, the
    reference's psi, its velocity x, y, z)."""
    p, rotors = CFG.plant, CFG.rotor
    laws = make_laws("hybrid-bl", CFG.nominal, CFG.gains, CFG.pid, rotors)
    d = make_disturbance(CFG.disturbance, p, "none")
    dt_us, h_us, n = CFG.sim.control_dt_us, CFG.sim.physics_dt_us, CFG.sim.substeps
    w0 = (p.m * p.g / (4 * p.kt)) ** 0.5  # hover
    s, w = start, (w0,) * 4
    v, _ = modes.arm(modes.Vehicle(), s)
    v, _ = modes.offboard(v._replace(landed=False), s, 0.0)
    rows, c = [], None
    for k in range(round(t_end * 1e6 / dt_us)):
        t = k * dt_us * 1e-6
        v, ref, *_ = modes.step(v, modes.Inputs(setpoints(t)), s, t, dt_us * 1e-6, modes.VC,
                                NO_FENCE)  # fmt: skip
        c = control_init(laws, s, ref) if c is None else c
        out, c = control_step(laws, s, ref, c, dt_us * 1e-6)
        rows.append((t, *s, ref.psi[0], ref.x[1], ref.y[1], ref.z[1]))
        s, w = plant_advance(s, w, out.w, k * dt_us, h_us, n, p, rotors, d)
    return np.array(rows)


def test_a_commanded_heading_is_reached_without_overshoot_within_3_s():
    """A 90 deg yaw setpoint (the issue: raw, it overshot to 106-114 deg and was not settled
    after 4 s): rate limited to 45 deg/s and shaped, the vehicle is within 2 deg after 3 s."""
    target = math.pi / 2  # psi, the paper's frame: 90 deg to the left of east
    rows = fly_offboard(lambda t: modes.Setpoint((0.0, 0.0, 3.0), None, None, target), 6.0)
    t, psi = rows[:, 0], rows[:, 6]
    assert np.all(np.abs(psi[t >= 3.0] - target) < math.radians(2.0))
    assert psi.max() - target < math.radians(2.0)  # no overshoot worth the name
    rate = np.diff(rows[:, 13]) / np.diff(t)  # the reference's heading rate
    assert rate.max() <= shaping.YAW_RATE_MAX + 1e-9


def test_a_velocity_reversal_is_shaped_without_overshoot():
    """+2 m/s east for 5 s, then -2 m/s (the issue: as raw steps the vehicle peaked at
    -3.7 m/s). The reference's velocity never goes beyond the setpoint; the vehicle's stays
    within 15 % of it: what is left is the hybrid-bl laws' own ripple about a constant-velocity
    reference (+-0.26 m/s, period about 2.5 s, measured over 30 s at 2 m/s), not the step."""
    rows = fly_offboard(lambda t: modes.Setpoint(None, (2.0 if t < 5.0 else -2.0, 0.0, 0.0),
                                                 None, 0.0), 11.0)  # fmt: skip
    t, vx, ref_vx = rows[:, 0], rows[:, 7], rows[:, 14]
    assert ref_vx.max() <= 2.0 + 1e-9 and ref_vx.min() >= -2.0 - 1e-9
    assert ref_vx[(t > 3.0) & (t < 5.0)] == pytest.approx(2.0, abs=0.01)
    assert ref_vx[t > 9.0] == pytest.approx(-2.0, abs=0.01)
    assert vx.max() <= 2.3 and vx.min() >= -2.3
    assert np.abs(rows[:, 4]).max() < 0.05 and np.abs(rows[:, 3] - 3.0).max() < 0.1  # level


def test_a_far_position_setpoint_is_approached_within_the_speed_limits():
    rows = fly_offboard(lambda t: modes.Setpoint((30.0, -20.0, 8.0), None, None, 0.0), 40.0)
    x, y, z = rows[:, 1], rows[:, 2], rows[:, 3]
    assert math.dist((x[-1], y[-1], z[-1]), (30.0, -20.0, 8.0)) < 0.1
    assert np.hypot(rows[:, 14], rows[:, 15]).max() <= modes.VC.vel_max_xy + 1e-9
    assert rows[:, 16].max() <= modes.VC.vel_max_up + 1e-9
    assert np.hypot(rows[:, 7], rows[:, 8]).max() <= 1.15 * modes.VC.vel_max_xy
    overshoot = max(x.max() - 30.0, -20.0 - y.min(), z.max() - 8.0)
    assert overshoot < 0.3


def path_samples(traj, dt: float = 0.01) -> np.ndarray:
    """(t, x, y, z, vx, vy, vz) of a trajectory's reference, every dt [s] to its end."""
    rows = []
    for t in np.arange(0.0, traj.end + dt, dt):
        r = traj.r(float(t))
        rows.append((t, r.x[0], r.y[0], r.z[0], r.x[1], r.y[1], r.z[1]))
    return np.array(rows)


def test_a_return_climbs_to_rtl_return_alt_flies_home_and_slows_below_rtl_descend_alt():
    """PX4's return profile from (12, -5) at 3 m: up to RTL_RETURN_ALT (8 m) over the vehicle
    before any horizontal move, home at MPC_XY_CRUISE, down at MPC_Z_VEL_MAX_DN to
    RTL_DESCEND_ALT (4 m) and at MPC_LAND_SPEED below it, to the ground over home."""
    from quadlink.controller.params import VehicleConfig

    vc = VehicleConfig(rtl_return_alt_m=8.0, rtl_descend_alt_m=4.0, cruise_speed=3.0)
    rows = path_samples(modes.rtl_path((12.0, -5.0, 3.0, 0.0), vc))
    t, x, y, z, vx, vy, vz = rows.T
    horizontal = np.hypot(vx, vy) > 1e-6
    assert z.max() == pytest.approx(8.0) and np.all(z[horizontal] > 8.0 - 1e-9)
    assert np.hypot(vx, vy).max() == pytest.approx(3.0, rel=0.01)  # the cruise speed's peak
    assert vz.max() == pytest.approx(vc.vel_max_up, rel=0.01)
    above, below = z > 4.0 + 1e-6, (z < 4.0 - 1e-6) & (np.arange(len(z)) > np.argmax(z))
    assert -vz[above].min() == pytest.approx(vc.vel_max_down, rel=0.01)
    assert -vz[below].min() == pytest.approx(vc.land_speed, rel=0.01)
    assert (x[-1], y[-1], z[-1]) == pytest.approx((0.0, 0.0, -0.5))
    # Already above RTL_RETURN_ALT: no climb (the return starts straight home).
    rows = path_samples(modes.rtl_path((12.0, -5.0, 10.0, 0.0), vc))
    assert rows[:, 3].max() == pytest.approx(10.0) and rows[:, 6].max() < 1e-9


def landed_vehicle(vc) -> tuple[modes.Vehicle, float]:
    """A vehicle that flew and touched down in LAND; the time it touched down [s]."""
    v, _ = modes.arm(modes.Vehicle(), S)
    v, _, _ = modes.update(v._replace(sub_mode=modes.SUB_TAKEOFF), S, 1.0, vc)  # in the air
    assert v.flown
    v, _ = modes.land(v, S, 2.0, vc)
    return v, 30.0


@pytest.mark.parametrize("disarm_land_s", [0.0, 2.0, 5.0, -1.0])
def test_com_disarm_land_disarms_that_long_after_touchdown_and_never_when_negative(disarm_land_s):
    from quadlink.controller.params import VehicleConfig

    vc = VehicleConfig(disarm_land_s=disarm_land_s)
    v, t0 = landed_vehicle(vc)
    ground = State(x=2.0, y=1.0, z=0.0)
    disarmed_at = None
    for k in range(0, 2000):  # 8 s of control periods on the ground
        t = t0 + 0.004 * k
        v, text, _ = modes.update(v, ground, t, vc)
        if not v.armed:
            disarmed_at = t - t0
            assert text == "landed: disarmed"
            break
    if disarm_land_s < 0.0:
        assert disarmed_at is None
    else:
        assert disarmed_at == pytest.approx(disarm_land_s, abs=0.005)


def test_offboard_speeds_are_capped_at_the_vehicles_mpc_limits():
    from quadlink.controller.params import VehicleConfig

    vc = VehicleConfig(vel_max_xy=3.0, vel_max_up=1.0)
    v, _ = modes.arm(modes.Vehicle(), S)
    v, _ = modes.offboard(v._replace(landed=False), S)
    far = modes.Setpoint((60.0, 40.0, 30.0), None, None, 0.0)
    vmax_xy = vmax_up = 0.0
    for _ in range(5000):  # 20 s
        v = modes.follow(v, far, 0.004, vc)
        _, vel, *_ = v.offboard_ref
        vmax_xy, vmax_up = max(vmax_xy, math.hypot(vel[0], vel[1])), max(vmax_up, vel[2])
    assert vmax_xy == pytest.approx(3.0, abs=0.01) and vmax_up == pytest.approx(1.0, abs=0.01)


def test_position_mode_sticks_are_velocities_in_the_heading_frame():
    """PX4's position mode: forward stick along the nose, right stick to its right, both up to
    MPC_VEL_MANUAL past a 10 % deadzone; throttle about 500 climbs up to MPC_Z_VEL_MAX_UP or
    descends up to _DN; yaw stick right turns clockwise seen from above (psi falls)."""
    psi = math.radians(30.0)  # the nose 30 deg left of east (the paper's psi)
    sp = shaping.manual_setpoint(550.0, 0.0, 500.0, 0.0, psi)
    assert sp.v == pytest.approx((5.0 * math.cos(psi), 5.0 * math.sin(psi), 0.0))
    sp = shaping.manual_setpoint(0.0, 1000.0, 1000.0, 1000.0, psi)
    right = (math.sin(psi), -math.cos(psi))
    assert sp.v == pytest.approx((10.0 * right[0], 10.0 * right[1], modes.VC.vel_max_up))
    assert sp.psi_rate < 0.0 and sp.p is None and sp.psi is None
    assert shaping.manual_setpoint(0.0, 0.0, 0.0, 0.0, psi).v[2] == -modes.VC.vel_max_down
    centred = shaping.manual_setpoint(90.0, -90.0, 545.0, 60.0, psi)  # within the deadzone
    assert centred.v == (0.0, 0.0, 0.0) and centred.psi_rate == 0.0


def test_position_mode_is_steered_and_reported_as_px4s_posctl():
    v, _ = modes.arm(modes.Vehicle(), S)
    v, why = modes.position_control(v._replace(landed=False), S, 1.0)
    assert why is None and v.steered and v.custom_mode == 3 << 16
    assert v.mode_name == "position"
    v = modes.follow(v, shaping.manual_setpoint(1000.0, 0.0, 500.0, 0.0, S[5]), 0.004)
    assert v.offboard_ref[1][0] > 0.0  # the reference starts moving along the nose (east)
    v = modes.hold(v, S, 2.0)
    assert not v.steered and v.offboard_ref is None


def test_the_nose_faces_a_region_of_interest_while_holding_and_moving_then_turns_back():
    """DO_SET_ROI_LOCATION in the pure core, flown by the hybrid-bl laws on the Eq. 1 plant:
    holding east-facing, an ROI 10 m north turns the nose to it at no more than 45 deg/s (within
    2 deg after 3 s); flying a 6 m go-to east past it, the nose keeps to the bearing; cleared,
    the nose turns back to the go-to's own heading, and the mode's heading takes over again."""
    p, rotors = CFG.plant, CFG.rotor
    laws = make_laws("hybrid-bl", CFG.nominal, CFG.gains, CFG.pid, rotors)
    d = make_disturbance(CFG.disturbance, p, "none")
    dt_us, h_us, n = CFG.sim.control_dt_us, CFG.sim.physics_dt_us, CFG.sim.substeps
    dt = dt_us * 1e-6
    s, w = HOVER, ((p.m * p.g / (4 * p.kt)) ** 0.5,) * 4
    v, _ = modes.arm(modes.Vehicle(), s)
    v = modes.hold(v._replace(landed=False), s, 0.0)._replace(roi=(HOVER[0], HOVER[1] + 10.0))
    rows, c = [], None
    for k in range(round(22.0 / dt)):
        t = k * dt
        if k == round(6.0 / dt):  # a go-to 6 m east at 1 m/s, heading east; the ROI stays
            v, _ = modes.reposition(v, s, t, (s[0] + 6.0, s[1], s[2], 0.0), 1.0)
        if k == round(15.0 / dt):
            v = v._replace(roi=None)
        v, ref, *_ = modes.step(v, modes.Inputs(), s, t, dt, modes.VC, NO_FENCE)
        c = control_init(laws, s, ref) if c is None else c
        out, c = control_step(laws, s, ref, c, dt)
        rows.append((t, s[0], s[1], s[5], ref.psi[0], v.heading_ref is None))
        s, w = plant_advance(s, w, out.w, k * dt_us, h_us, n, p, rotors, d)
    t, x, y, psi, psi_ref, own = np.array(rows).T
    assert np.all(np.abs(np.diff(psi_ref) / dt) <= shaping.YAW_RATE_MAX + 1e-9)
    facing = (t >= 3.0) & (t < 6.0)
    assert np.all(np.abs(psi[facing] - math.pi / 2) < math.radians(2.0))
    # Moving east past the ROI: the nose follows the bearing (lagging a little as it turns).
    bearing = np.arctan2(HOVER[1] + 10.0 - y, HOVER[0] - x)
    moving = (t >= 7.0) & (t < 15.0)
    assert np.all(np.abs(psi[moving] - bearing[moving]) < math.radians(5.0))
    assert x[moving].max() > HOVER[0] + 5.0
    # Cleared: back to the go-to's own heading (east, psi 0), which takes over.
    assert abs(psi[-1]) < math.radians(2.0) and own[-1] and not own[t < 15.0].any()
