"""Closed loop: the Lyapunov functions do what the proofs say along real flights, the attitude
laws converge from every start to every goal, and every scenario converges."""

from __future__ import annotations

from math import pi

import numpy as np
import pytest

from quadlink.common.schema import with_overrides
from quadlink.config import Config
from quadlink.controller.laws import V3, V4, attitude_laws, reaching_time_bound, wrap_pi
from quadlink.controller.params import Table2
from quadlink.output import metrics_of
from quadlink.simulate import simulate
from quadlink.sitl.dynamics import eq1_rhs
from quadlink.sitl.integrate import rk4_step
from quadlink.sitl.params import Table1

DT = 4e-3  # the 250 Hz control period


def test_V3_never_increases_outside_the_switching_band():
    """Eq. 8 with d3 = 3 m/s^2 acting (Table 3's window). With sign() and a held input,
    sigma3 moves by at most (M3 + D3) dt per period, so the loop chatters inside
    |sigma3| < (M3 + D3) dt; outside that band V3 must fall at every period in which the
    rotors delivered U1 as asked (the allocation may raise thrust to keep roll and pitch)."""
    k = Table2()
    run = simulate(Config(), "fixed-point", "hybrid", "table3", duration_s=12.0)
    sigma3 = run["sigma3"]
    band = (k.M3 + 3.0) * DT
    delivered = run["thrust_scale"][:-1] == 1.0
    outside = (np.abs(sigma3[:-1]) > band) & delivered
    assert outside.sum() > 100  # the test sees the reaching phase
    dV = np.diff(V3(sigma3))
    assert np.all(dV[outside] < 0.0)


def test_reaching_time_beats_the_bound():
    """After Eq. 8: t_r <= |sigma3(0)| / (M3 - D3), here D3 = 0 before the window opens. The
    switching band is reached (sigma3 moves by at most M3 dt per period, so it cannot step over
    it), within the bound, and never left again: the loop slides from then on."""
    k = Table2()
    run = simulate(Config(), "fixed-point", "hybrid", "none", duration_s=4.0)
    band = k.M3 * DT
    sigma3 = run["sigma3"]
    bound = reaching_time_bound(sigma3[0], k.M3, 0.0)
    assert bound == pytest.approx(1.25)  # sigma3(0) = lambda3 (0 - 5) = -5 m/s
    reached = np.flatnonzero(np.abs(sigma3) <= band)
    assert reached.size > 0, f"the band is never reached: |sigma3| >= {np.min(np.abs(sigma3))}"
    t_r = run["t"][reached[0]]
    assert 0.0 < t_r <= bound
    assert np.max(np.abs(sigma3[reached[0] :])) < 2.0 * band  # the chattering of sign() only


ATTITUDES = [
    (0.0, 0.0, 0.0),
    (0.5, 0.0, 0.0),
    (0.0, -0.5, 0.0),
    (0.0, 0.0, 2.5),
    (0.4, -0.3, -2.0),
    (-0.6, 0.2, 1.0),
]  # (phi, theta, psi) [rad]


def fly_attitude(start, goal, p: Table1, k: Table2, t_end: float = 20.0, w_r: float = 80.0):
    """Eqs. 27, 30, 31 on Eq. 1's rotational rows, law held over each 4 ms period."""
    s = (0.0, 0.0, 0.0, *start, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    goal_jets = [(g, 0.0, 0.0) for g in goal]
    V, err = [], []
    for n in range(round(t_end / DT)):
        U2, U3, U4, e7, e9, e11 = attitude_laws(s, *goal_jets, w_r, p, k)
        V.append(V4(e7, s[9], k.kp_phi) + V4(e9, s[10], k.kp_theta) + V4(e11, s[11], k.kp_psi))
        err.append((e7, e9, e11))
        U = (p.m * p.g, U2, U3, U4)
        s = rk4_step(lambda t, y, U=U: eq1_rhs(y, *U, w_r, (0, 0, 0), p), n * DT, s, DT)
    return np.array(V), np.array(err)


@pytest.mark.parametrize("start", ATTITUDES)
@pytest.mark.parametrize("goal", ATTITUDES)
def test_attitude_laws_converge_from_every_start_to_every_goal(start, goal):
    """e_ddot + e_dot + e = 0 (paper-notes 8): envelope exp(-t/2); the yaw error is wrapped to
    (-pi, pi], so the 4.5 rad yaw change of this grid turns the short way."""
    p, k = Table1(), Table2()
    V, err = fly_attitude(start, goal, p, k)
    assert np.max(np.abs(err[-1])) < 1e-3
    yaw0 = wrap_pi(start[2] - goal[2])
    assert abs(yaw0) <= pi
    # V4_dot = -kd e8^2 <= 0: along the held-input flight V4 may rise only by the O(dt^2)
    # zero-order-hold error, about 1e-5 of V4 per period here.
    rises = np.diff(V) / np.maximum(V[:-1], 1e-12)
    assert np.max(rises) < 1e-4


SCENARIO_TOLERANCE = {  # RMSE of the worst position axis after the 5 s transient [m]
    ("fixed-point", "hybrid"): 0.1, ("fixed-point", "hybrid-bl"): 0.1,
    ("fixed-point", "pid"): 0.1,
    ("takeoff", "hybrid"): 0.4, ("takeoff", "hybrid-bl"): 0.4, ("takeoff", "pid"): 0.4,
    ("spiral", "hybrid"): 1.0, ("spiral", "hybrid-bl"): 0.1, ("spiral", "pid"): 2.0,
}  # fmt: skip


@pytest.mark.parametrize("controller", ["hybrid", "hybrid-bl", "pid"])
@pytest.mark.parametrize("scenario", ["fixed-point", "takeoff", "spiral"])
def test_every_scenario_is_flown(scenario, controller):
    """No disturbance: tracking within the tolerance, and never a crash (z > 0 once airborne).
    The take-off's RMSE includes its 1 m reference steps; the spiral with sign() is limited by
    rotor saturation (see docs/reproduction.md)."""
    run = simulate(Config(), scenario, controller, "none")
    m = metrics_of(run)
    worst = max(m.axes[a].rmse_after_transient for a in ("x", "y", "z"))
    assert worst < SCENARIO_TOLERANCE[scenario, controller]
    airborne = run["t"] > (5.5 if scenario == "takeoff" else 2.0)
    assert np.all(run["z"][airborne] > 0.1)


@pytest.mark.parametrize("controller", ["hybrid", "hybrid-bl", "pid"])
@pytest.mark.parametrize("scenario", ["fixed-point", "takeoff"])
def test_table3_disturbances_are_rejected(scenario, controller):
    """Within 5 s of the window's end the hybrid laws are back within 5 cm of the reference
    (15 cm for sign(), inside its limit cycle); the PID's velocity integrators, saturated at
    integral_limit = d1 during the window, unwind slowly: within 15 cm 10 s after."""
    run = simulate(Config(), scenario, controller, "table3", duration_s=25.0)
    late = run["t"] > (20.0 if controller == "pid" else 15.0)
    if scenario == "takeoff":
        late &= (run["t"] % 5.0) > 4.0  # the last second of each stair
    for a in ("x", "y", "z"):
        tol = {"hybrid": 0.15, "hybrid-bl": 0.05, "pid": 0.15}[controller]
        assert np.max(np.abs(run[a][late] - run[f"{a}_d"][late])) < tol


def test_model_mismatch_is_flown(cfg):
    """The controller's nominal model 20 % heavier than the plant: still converges."""
    cfg = with_overrides(cfg)  # validated copy
    from dataclasses import replace

    cfg = replace(cfg, controller_model=replace(cfg.plant, m=1.2 * cfg.plant.m))
    m = metrics_of(simulate(cfg, "fixed-point", "hybrid-bl", "none"))
    assert max(m.axes[a].steady_state_error for a in ("x", "y", "z")) < 0.1


def test_V1_never_increases_outside_the_switching_band():
    """Proof 2 (paper-notes 6) along a flight: x_ddot = v1 - k1/m x_dot + d1 with v1 held over
    each control period (the attitude delivering v1 exactly, as the proof assumes), d1 = 2 m/s^2
    as in Table 3. V1 = (sigma1^2 + xi1^2)/2 must fall whenever |sigma1| is outside the band
    (M1 + D1 + |xi1|) dt that one held period can cross."""
    from quadlink.controller.laws import V1, position_law
    from quadlink.controller.references import spiral

    p, k = Table1(), Table2()
    r = spiral(5.0, 3.0, 2.0, 0.4, 0.2).r
    d1, k1m = 2.0, p.k1 / p.m
    x, x_dot, xi = 0.0, 0.0, 0.0
    V, sig, xis = [], [], []
    for n in range(2500):
        v1, sigma1, xi_next = position_law(x, x_dot, r(n * DT).x, xi, k1m, k.lambda1, k.M1,
                                           k.gamma, DT, k)  # fmt: skip
        V.append(V1(sigma1, xi))
        sig.append(sigma1)
        xis.append(xi)
        state = rk4_step(lambda t, y, v1=v1: (y[1], v1 - k1m * y[1] + d1), 0.0, (x, x_dot), DT)
        x, x_dot, xi = state[0], state[1], xi_next
    sig, xis, dV = np.array(sig), np.array(xis), np.diff(V)
    outside = np.abs(sig[:-1]) > (k.M1 + d1 + np.abs(xis[:-1])) * DT
    assert outside.sum() > 50
    assert np.all(dV[outside] < 0.0)
    assert np.max(np.abs(sig[-250:])) < (k.M1 + d1 + 1.0) * DT * 2  # it reached the surface


def test_a_waypoint_mission_is_flown():
    """Septic segments between waypoints: the hybrid laws follow them to within 10 cm."""
    from quadlink.controller.references import waypoints

    traj = waypoints([(0, 0, 0, 0), (0, 0, 3, 0), (6, 4, 3, 0.5), (6, 4, 1, 0.5)], speed=2.0,
                     hold_s=2.0)  # fmt: skip
    run = simulate(Config(), "fixed-point", "hybrid-bl", "none", duration_s=25.0,
                   trajectory=traj)  # fmt: skip
    err = np.sqrt(sum((run[a] - run[f"{a}_d"]) ** 2 for a in ("x", "y", "z")))
    assert np.max(err[run["t"] > 3.0]) < 0.1
    assert np.hypot(run["x"][-1] - 6.0, run["y"][-1] - 4.0) < 0.02


def test_the_quad_x_airframe_is_flown():
    """The same laws through the quad-X allocation (PX4's numbering) fly the fixed point."""
    cfg = with_overrides(Config(), rotor={"airframe": "quad-x"})
    m = metrics_of(simulate(cfg, "fixed-point", "hybrid-bl", "none"))
    assert max(m.axes[a].steady_state_error for a in ("x", "y", "z")) < 0.05
