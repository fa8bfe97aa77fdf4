"""Hover is a fixed point; free fall; resting on and touching the ground."""

from __future__ import annotations

from dataclasses import replace
from math import exp, sqrt

import pytest

from quadlink.sitl.disturbances import no_disturbance
from quadlink.sitl.dynamics import State, eq1_rhs
from quadlink.sitl.mixing import inputs_from_rotor_speeds, rotor_speeds_squared, w_r_of
from quadlink.sitl.params import Rotors
from quadlink.sitl.plant import plant_advance, plant_step


def hover_speeds(p):
    """Inverse of Eq. 2 for U = (m g, 0, 0, 0)."""
    return tuple(sqrt(v) for v in rotor_speeds_squared(p.m * p.g, 0.0, 0.0, 0.0, p))


def test_hover_speed_is_620_rad_s(table1):
    """paper-notes 11: hover is sqrt(m g / (4 kt)), about 620 rad/s with Table 1."""
    w = hover_speeds(table1)
    assert w == pytest.approx((620.3,) * 4, abs=0.1)


def test_hover_is_a_fixed_point(table1):
    w = hover_speeds(table1)
    U1, U2, U3, U4 = inputs_from_rotor_speeds(w, table1)
    assert (U2, U3, U4) == (0.0, 0.0, 0.0)
    assert w_r_of(w) == 0.0
    s_dot = eq1_rhs(State(z=5.0), U1, U2, U3, U4, 0.0, (0.0, 0.0, 0.0), table1)
    assert s_dot == pytest.approx((0.0,) * 12, abs=1e-12)


def test_hover_holds_position_to_1e9_m_for_10_s(table1, rotors):
    """The inverse-mixing rotor speeds, held 10 s at 1 kHz with no disturbance."""
    w = hover_speeds(table1)
    s0 = State(x=1.0, y=-2.0, z=5.0, psi=0.3)
    s, w_act = s0, w
    for k in range(2500):  # 250 Hz periods of 4 physics steps
        s, w_act = plant_advance(s, w_act, w, k * 4000, 1000, 4, table1, rotors, no_disturbance)
    assert max(abs(a - b) for a, b in zip(s, s0, strict=True)) < 1e-9


def test_free_fall_at_g_without_drag(table1_no_drag):
    """Motors off, no drag: z = z0 - g t^2 / 2 exactly (RK4 is exact on a quadratic)."""
    p = table1_no_drag
    s = State(z=100.0)
    for k in range(3000):
        s = plant_step(s, (0.0,) * 4, k * 1e-3, 1e-3, p, no_disturbance)
    t = 3.0
    assert s.z == pytest.approx(100.0 - p.g * t * t / 2, abs=1e-9)
    assert s.z_dot == pytest.approx(-p.g * t, abs=1e-9)


def test_free_fall_with_drag_follows_the_analytic_solution(table1):
    """z_ddot = -g - c z_dot, c = k3 / m: z = z0 - g t / c + g (1 - exp(-c t)) / c^2."""
    p = table1
    c = p.k3 / p.m
    s = State(z=100.0)
    for k in range(3000):
        s = plant_step(s, (0.0,) * 4, k * 1e-3, 1e-3, p, no_disturbance)
    t = 3.0
    assert s.z == pytest.approx(100.0 - p.g * t / c + p.g * (1 - exp(-c * t)) / c**2, abs=1e-9)


def test_a_falling_vehicle_stops_on_the_ground_and_never_passes_through(table1):
    s = State(x=1.0, z=2.0, x_dot=0.5)
    zs = []
    for k in range(2000):
        s = plant_step(s, (0.0,) * 4, k * 1e-3, 1e-3, table1, no_disturbance)
        zs.append(s.z)
    assert min(zs) == 0.0
    assert s.z == 0.0 and s[6:] == (0.0,) * 6  # touched down: every rate zero


def test_a_vehicle_touching_down_tilted_stands_level_and_lifts_off_straight_up(table1, rotors):
    s = State(x=1.0, y=2.0, z=0.05, phi=0.3, theta=-0.2, psi=0.7, z_dot=-1.0)
    w, w_act = (0.0,) * 4, (0.0,) * 4
    for k in range(50):
        s, w_act = plant_advance(s, w_act, w, k * 4000, 1000, 4, table1, rotors, no_disturbance)
    assert s == State(x=s.x, y=s.y, psi=0.7)  # on its legs, heading kept
    landed = s
    w = tuple(v * sqrt(1.05) for v in hover_speeds(table1))
    for k in range(50, 300):
        s, w_act = plant_advance(s, w_act, w, k * 4000, 1000, 4, table1, rotors, no_disturbance)
    assert s.z > 0.2 and (s.x, s.y, s.phi, s.theta) == pytest.approx(
        (landed.x, landed.y, 0.0, 0.0), abs=1e-9)  # fmt: skip


def test_a_vehicle_falling_on_its_side_lies_as_it_fell(table1, rotors):
    from quadlink.sitl.plant import TIP_OVER

    s = State(z=0.05, phi=TIP_OVER + 0.3, theta=0.1, z_dot=-1.0)
    w = (0.0,) * 4
    s, _ = plant_advance(s, w, w, 0, 1000, 100, table1, rotors, no_disturbance)
    assert s == State(x=s.x, y=s.y, phi=TIP_OVER + 0.3, theta=0.1)


@pytest.mark.parametrize("thrust_ratio", [0.0, 0.5, 0.999])
def test_resting_on_the_ground_while_thrust_does_not_exceed_weight(table1, rotors, thrust_ratio):
    w = tuple(v * sqrt(thrust_ratio) for v in hover_speeds(table1))
    s0 = State(x=3.0, y=4.0, psi=0.5)
    s, w_act = s0, w
    for k in range(250):
        s, w_act = plant_advance(s, w_act, w, k * 4000, 1000, 4, table1, rotors, no_disturbance)
    assert s == s0


def test_lifts_off_once_thrust_exceeds_weight(table1, rotors):
    w = tuple(v * sqrt(1.05) for v in hover_speeds(table1))
    s, w_act = State(), w
    for k in range(250):
        s, w_act = plant_advance(s, w_act, w, k * 4000, 1000, 4, table1, rotors, no_disturbance)
    # z_ddot = 0.05 g - drag: about 0.05 * 9.8 / 2 = 0.245 m after 1 s
    assert 0.2 < s.z < 0.25


def test_ground_can_be_switched_off(table1, rotors):
    r = replace(rotors, ground=False)
    s, w = State(), (0.0,) * 4
    s, _ = plant_advance(s, w, w, 0, 1000, 100, table1, r, no_disturbance)
    assert s.z < 0.0


def test_motor_lag_is_first_order_with_time_constant_tau(table1):
    """rotor.tau = 20 ms: after a step of the command, w reaches 1 - 1/e of the step at t = tau."""
    from quadlink.sitl.plant import rotor_step

    r = replace(Rotors(), tau=0.02)
    w = (0.0,) * 4
    for _ in range(20):  # 20 steps of 1 ms
        w = rotor_step(w, (500.0,) * 4, 1e-3, r)
    assert w[0] == pytest.approx(500.0 * (1 - exp(-1.0)), rel=1e-12)


def test_rotor_commands_are_clipped_to_the_limits(table1):
    from quadlink.sitl.plant import rotor_step

    assert rotor_step((0.0,) * 4, (-5.0, 2000.0, 300.0, 1000.0), 1e-3, Rotors()) == (
        0.0, 1000.0, 300.0, 1000.0)  # fmt: skip


def test_a_centre_of_mass_off_the_rotors_centre_tips_a_hover_by_its_lever(table1):
    """At hover, thrust m g acting 1 cm off the centre of mass (body y, then x): the roll (then
    pitch) acceleration is the lever's moment over the inertia, -m g com_y / Ix (m g com_x /
    Iy), and nothing else moves; the offset in the other sense mirrors it."""
    U1 = table1.m * table1.g
    for com_x, com_y in ((0.0, 0.01), (0.01, 0.0), (0.0, -0.01)):
        p = replace(table1, com_x=com_x, com_y=com_y)
        d = eq1_rhs(State(z=5.0), U1, 0.0, 0.0, 0.0, 0.0, (0.0, 0.0, 0.0), p)
        assert d[9] == pytest.approx(-U1 * com_y / p.Ix, rel=1e-12)
        assert d[10] == pytest.approx(U1 * com_x / p.Iy, rel=1e-12)
        assert d[6:9] == pytest.approx((0.0, 0.0, 0.0), abs=1e-12) and d[11] == 0.0
