"""Follow-me in the pure core: the target estimated from FOLLOW_TARGET's positions, and the
vehicle, on the Eq. 1 plant with the hybrid-bl laws, at FLW_TGT_DST and FLW_TGT_FA from a moving
target's course, FLW_TGT_HT up, facing it, circling to a new angle no faster than
FLW_TGT_MAX_VEL."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from quadlink.config import Config
from quadlink.controller import follow, geofence, modes
from quadlink.controller.flight import control_init, control_step, make_laws
from quadlink.controller.params import VehicleConfig
from quadlink.sitl.disturbances import make_disturbance
from quadlink.sitl.dynamics import State
from quadlink.sitl.plant import plant_advance

CFG = Config()


def test_the_target_velocity_comes_from_its_positions_and_its_course_from_its_motion():
    tg = follow.observe(None, 0.0, (0.0, 0.0, 0.0), None, 0.0)
    assert tg.v == (0.0, 0.0, 0.0) and tg.course is None  # not moving: no course yet
    tg = follow.observe(tg, 2.0, (0.0, 2.0, 0.0), None, 0.0)  # 1 m/s north
    assert tg.v == pytest.approx((0.0, 1.0, 0.0)) and tg.course == pytest.approx(math.pi / 2)
    assert follow.predict(tg, 3.0) == pytest.approx((0.0, 3.0, 0.0))
    slow = follow.observe(tg, 4.0, (0.0, 2.2, 0.0), None, 0.0)  # 0.1 m/s: keeps the course
    assert slow.course == pytest.approx(math.pi / 2)
    # FLW_TGT_RS 0.5 keeps half the old estimate; a reported velocity replaces the differences.
    half = follow.observe(tg, 4.0, (2.0, 4.0, 0.0), (3.0, 1.0, 0.0), 0.5)
    assert half.v == pytest.approx((1.5, 1.0, 0.0))


def fly_following(vc: VehicleConfig, target_at, t_end: float):
    """The vehicle hovering at (0, 0, 8) in AUTO.FOLLOW_TARGET, a FOLLOW_TARGET each second from
    target_at(t) -> (x, y, z); the hybrid-bl laws on the Eq. 1 plant. Rows of (t, the 12 states,
    the target's x, y)."""
    p, rotors = CFG.plant, CFG.rotor
    laws = make_laws("hybrid-bl", CFG.nominal, CFG.gains, CFG.pid, rotors)
    d = make_disturbance(CFG.disturbance, p, "none")
    dt_us, h_us, n = CFG.sim.control_dt_us, CFG.sim.physics_dt_us, CFG.sim.substeps
    dt = dt_us * 1e-6
    s, w = State(z=8.0), ((p.m * p.g / (4 * p.kt)) ** 0.5,) * 4
    v, _ = modes.arm(modes.Vehicle(), s)
    v, why = modes.follow_target(v._replace(landed=False), s, 0.0)
    assert why is None and v.custom_mode == 4 << 16 | 8 << 24  # AUTO.FOLLOW_TARGET
    tg, bearing, rows, c = None, None, [], None
    per_message = round(1.0 / dt)
    for k in range(round(t_end / dt)):
        t = k * dt
        if k % per_message == 0:
            tg = follow.observe(tg, t, target_at(t), None, vc.follow_responsiveness)
        v, ref, _, _, bearing = modes.step(v, modes.Inputs(target=tg, bearing=bearing), s, t,
                                           dt, vc, geofence.Fence())  # fmt: skip
        c = control_init(laws, s, ref) if c is None else c
        out, c = control_step(laws, s, ref, c, dt)
        q = follow.predict(tg, t)
        rows.append((t, *s, q[0], q[1]))
        s, w = plant_advance(s, w, out.w, k * dt_us, h_us, n, p, rotors, d)
    return np.array(rows)


def east_at(speed: float):
    """A target walking east from (-10, 0) on the ground at `speed` [m/s]."""
    return lambda t: (-10.0 + speed * t, 0.0, 0.0)


def test_the_vehicle_trails_a_walking_target_behind_it_up_and_facing_it():
    """FLW_TGT_FA 180 (behind), DST 8 m, HT 8 m: the target walks east at 1.5 m/s; after 25 s
    the vehicle is within 0.5 m of 8 m behind it, at 8 m, nose east, at the target's speed."""
    rows = fly_following(VehicleConfig(), east_at(1.5), 40.0)
    t, x, y, z, psi, vx = rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3], rows[:, 6], rows[:, 7]
    tx, ty = rows[:, 13], rows[:, 14]
    late = t >= 25.0
    assert np.all(np.hypot(x - (tx - 8.0), y - ty)[late] < 0.5)
    assert np.all(np.abs(z[late] - 8.0) < 0.2)
    assert np.all(np.abs(psi[late]) < math.radians(3.0))  # facing east, the target ahead
    assert np.all(np.abs(vx[late] - 1.5) < 0.3)


def test_the_follow_angle_is_clockwise_from_the_course_and_reached_at_most_max_vel():
    """FLW_TGT_FA 90: to the target's right (south of an eastward walk). From behind, the
    vehicle circles round to it no faster along the circle than FLW_TGT_MAX_VEL (1 m/s here,
    relative to the target: 90 deg of an 8 m circle take 12.6 s at least)."""
    vc = dataclasses.replace(VehicleConfig(), follow_angle_deg=90.0, follow_max_vel=1.0)
    rows = fly_following(vc, east_at(1.0), 45.0)
    t, x, y, tx, ty = rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 13], rows[:, 14]
    bearing = np.unwrap(np.arctan2(y - ty, x - tx))  # from the target to the vehicle
    late = t >= 35.0
    assert np.all(np.abs(bearing[late] + math.pi / 2) < math.radians(5.0))  # south: its right
    assert np.all(np.abs(np.hypot(x - tx, y - ty)[late] - 8.0) < 0.5)
    turning = np.abs(bearing + math.pi / 2) > math.radians(5.0)
    assert t[turning].max() > 12.0  # no faster than 1 m/s round the 8 m circle
