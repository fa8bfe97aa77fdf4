"""Each derivative a reference returns is the derivative (central differences), and the
attitude feedforward's derivatives are those of the attitude it gives."""

from __future__ import annotations

import math
from math import hypot

import numpy as np
import pytest

from quadlink.controller.laws import attitude_feedforward, hybrid_init
from quadlink.controller.params import Table2
from quadlink.controller.references import (
    ORBIT_RAMP_S,
    Ref,
    fixed_point,
    orbit,
    septic,
    spiral,
    takeoff,
    waypoints,
)
from quadlink.sitl.dynamics import State
from quadlink.sitl.params import Table1

H = 1e-4


def check_derivatives(r, t: float, tol: float = 1e-5) -> None:
    a, b, c = r(t - H), r(t), r(t + H)
    for axis in range(3):
        for n in range(4):
            fd = (c[axis][n] - a[axis][n]) / (2 * H)
            assert fd == pytest.approx(b[axis][n + 1], rel=tol, abs=tol * 100)
    for n in range(2):
        assert (c.psi[n] - a.psi[n]) / (2 * H) == pytest.approx(b.psi[n + 1], abs=1e-4)


@pytest.mark.parametrize("t", [0.3, 1.7, 4.2])
def test_spiral_derivatives(t):
    check_derivatives(spiral(5.0, 3.0, 2.0, 0.4, 0.2).r, t)


def test_spiral_is_the_papers():
    r = spiral(5.0, 3.0, 2.0, 0.4, 0.2).r(1.0)
    assert r.x[0] == pytest.approx(5 * np.cos(2.0)) and r.y[0] == pytest.approx(3 * np.sin(2.0))
    assert r.z[0] == pytest.approx(0.4) and r.psi[0] == 0.2


@pytest.mark.parametrize("t", [0.4, 2.5, 3.9, 6.1, 9.3])
def test_waypoint_derivatives(t):
    traj = waypoints([(0, 0, 0, 0), (3, 4, 2, 1.0), (3, -1, 5, -2.5)], speed=2.0, hold_s=1.0)
    check_derivatives(traj.r, t, tol=1e-4)


def test_waypoints_rest_at_each_point_and_keep_their_peak_speed():
    traj = waypoints([(0, 0, 0, 0), (10, 0, 0, 0)], speed=2.0)
    ts = np.linspace(0, 12, 2401)
    speed = np.array([traj.r(t).x[1] for t in ts])
    assert np.max(speed) == pytest.approx(2.0, rel=1e-3)
    assert traj.r(0.0).x[:4] == (0.0, 0.0, 0.0, 0.0) and traj.r(20.0).x[0] == 10.0


def test_waypoint_yaw_turns_the_short_way():
    traj = waypoints([(0, 0, 0, 3.0), (0, 0, 1, -3.0)], speed=1.0)
    assert traj.r(100.0).psi[0] == pytest.approx(3.0 + (2 * np.pi - 6.0))


def test_septic_is_rest_to_rest_through_jerk():
    assert septic(0.0) == [0.0] * 5 and septic(1.0) == [1.0, 0, 0, 0, 0]
    assert septic(1e-9)[1:4] == pytest.approx([0, 0, 0], abs=1e-6)
    assert septic(1 - 1e-9)[1:4] == pytest.approx([0, 0, 0], abs=1e-6)


def test_takeoff_staircase():
    traj = takeoff(1.0, 5.0, 4)
    assert [traj.r(t).z[0] for t in (0.0, 4.99, 5.0, 12.0, 30.0)] == [0, 0, 1, 2, 4]
    assert traj.jumps == (0.0, 5.0, 10.0, 15.0, 20.0)


def test_fixed_point_is_the_papers():
    r = fixed_point(15, 8, 5, 1).r(3.0)
    assert (r.x[0], r.y[0], r.z[0], r.psi[0]) == (15, 8, 5, 1)


@pytest.mark.parametrize("t", [0.2, 1.1, 2.9])
def test_attitude_feedforward_derivatives_are_exact(t):
    p = Table1()
    r = spiral(5.0, 3.0, 2.0, 0.4, 0.2).r
    a, b, c = (attitude_feedforward(r(t + dt), p) for dt in (-H, 0.0, H))
    for i in range(2):  # phi, theta
        assert (c[i][0] - a[i][0]) / (2 * H) == pytest.approx(b[i][1], rel=1e-5, abs=1e-7)
        assert (c[i][1] - a[i][1]) / (2 * H) == pytest.approx(b[i][2], rel=1e-5, abs=1e-5)


def test_bumpless_start_puts_the_attitude_reference_on_the_vehicle():
    p, k = Table1(), Table2()
    ref: Ref = spiral(5.0, 3.0, 2.0, 0.4, 0.2).r(0.0)
    s = State(phi=0.1, theta=-0.2, phi_dot=0.3)
    c = hybrid_init(s, ref, p, k)
    phi_ff, theta_ff = attitude_feedforward(ref, p)
    assert phi_ff[0] + c.f_phi[0] == pytest.approx(0.1)
    assert theta_ff[0] + c.f_theta[0] == pytest.approx(-0.2)
    assert phi_ff[1] + c.f_phi[1] == pytest.approx(0.3)


@pytest.mark.parametrize("t_stop", [10.0, 10.4, 20.0])
def test_a_braked_trajectory_stops_continuously_through_jerk(t_stop):
    """From the paper's spiral at any phase: position, velocity, acceleration and jerk are
    continuous where the stop begins, it ends at rest and stays, within 15 m, asking for no more
    acceleration than the spiral itself (a omega^2 = 20 m/s^2)."""
    from quadlink.controller.references import braked, spiral

    traj = spiral(5.0, 3.0, 2.0, 0.4, 0.2)
    b = braked(traj, t_stop)
    eps = 1e-6
    for k in range(3):
        before, after = b.r(t_stop - eps)[k], b.r(t_stop + eps)[k]
        assert all(abs(before[i] - after[i]) < 1e-3 for i in range(4)), (k, before, after)
    end = b.r(b.end)
    assert all(abs(end[k][i]) < 1e-9 for k in range(3) for i in range(1, 5))  # at rest
    assert b.r(b.end + 5.0) == end  # and stays
    start = traj.r(t_stop)
    assert hypot(*(end[k][0] - start[k][0] for k in range(3))) < 15.0
    assert b.end - t_stop == pytest.approx(1.5 * hypot(start.x[1], start.y[1], start.z[1]) / 5.0)
    ts = np.linspace(t_stop, b.end, 400)
    assert max(hypot(*(b.r(t)[k][2] for k in range(3))) for t in ts) <= 20.0


@pytest.mark.parametrize("controller", ["hybrid", "hybrid-bl"])
def test_a_stop_out_of_the_spiral_is_flown_at_every_phase(controller):
    """The laws fly the stop from the spiral at 10 m/s and 64 deg of tilt, begun at eight phases
    of a turn, and come to rest on it. (A stop continuous only to acceleration flipped the
    vehicle at 10.4 s: its attitude reference's rate jumped.)"""
    from quadlink.config import Config
    from quadlink.controller.references import braked
    from quadlink.simulate import simulate

    cfg = Config()
    spiral_traj = cfg.scenario("spiral")[0]
    for t_stop in np.linspace(10.0, 10.0 + np.pi, 8, endpoint=False):  # omega = 2 rad/s
        b = braked(spiral_traj, float(t_stop))
        run = simulate(cfg, "spiral", controller, "none", duration_s=b.end + 3.0, trajectory=b)
        after = run["t"] > t_stop
        tilt = np.hypot(run["phi"][after], run["theta"][after])
        assert np.degrees(tilt.max()) < 75.0, t_stop
        e = [run[a][-1] - run[f"{a}_d"][-1] for a in ("x", "y", "z")]
        assert np.hypot(*e[:2]) < 0.1 and abs(e[2]) < 0.05, (t_stop, e)


@pytest.mark.parametrize("speed", [2.0, -3.0])
def test_an_orbit_is_a_circle_entered_from_rest_without_a_step(speed):
    """The orbit's reference: at rest where it starts, on the circle throughout, at `speed`
    once the ramp is over, turning the way its sign says, continuous through snap at the end of
    the ramp; the yaw faces the centre and turns with the angle."""
    centre, radius, z, theta0 = (2.0, -1.0), 4.0, 6.0, 0.7
    traj = orbit(centre, radius, speed, z, theta0, theta0 + math.pi, turn_yaw=True)
    r0 = traj.r(0.0)
    assert all(abs(a[i]) < 1e-12 for a in (r0.x, r0.y) for i in (1, 2, 3))
    for t in np.linspace(0.0, 20.0, 401):
        r = traj.r(float(t))
        assert math.hypot(r.x[0] - centre[0], r.y[0] - centre[1]) == pytest.approx(radius)
        assert r.z == (z, 0.0, 0.0, 0.0, 0.0)
        # front to the centre: the heading is the direction from the vehicle to the centre
        to_centre = math.atan2(centre[1] - r.y[0], centre[0] - r.x[0])
        assert math.remainder(r.psi[0] - to_centre, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    late = traj.r(10.0)
    assert math.hypot(late.x[1], late.y[1]) == pytest.approx(abs(speed))
    cross = (late.x[0] - centre[0]) * late.y[1] - (late.y[0] - centre[1]) * late.x[1]
    assert math.copysign(1.0, cross) == math.copysign(1.0, speed)  # > 0: counter-clockwise
    eps = 1e-7
    before, after = traj.r(ORBIT_RAMP_S - eps), traj.r(ORBIT_RAMP_S + eps)
    for k in range(2):
        axis_b, axis_a = before[k], after[k]
        for i in range(5):
            assert axis_a[i] == pytest.approx(axis_b[i], abs=1e-4 * (1 + abs(speed) ** i)), (k, i)
    # numerical derivatives agree with the analytic ones (chain rule to the fourth)
    for t in (0.5, 1.7, 2.9, 5.0):
        for k in range(2):
            h = 1e-4
            lo, hi = traj.r(t - h)[k], traj.r(t + h)[k]
            for i in range(4):
                assert (hi[i] - lo[i]) / (2 * h) == pytest.approx(traj.r(t)[k][i + 1], rel=1e-4,
                                                                  abs=1e-4)  # fmt: skip
