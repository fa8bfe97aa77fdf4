"""Allocation: exact inverse of Eq. 2 when feasible; roll/pitch, then thrust, then yaw kept."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from quadlink.controller.allocation import allocate
from quadlink.sitl.mixing import inputs_from_rotor_speeds
from quadlink.sitl.params import Rotors, Table1

P, R = Table1(), Rotors()
HOVER = P.m * P.g


def test_feasible_inputs_are_delivered_exactly():
    U = (HOVER, 0.05, -0.03, 0.002)
    a = allocate(*U, P, R)
    assert not a.saturated
    assert inputs_from_rotor_speeds(a.w, P) == pytest.approx(U, rel=1e-12, abs=1e-15)


def test_too_much_thrust_is_cut_but_roll_and_pitch_are_kept():
    U = (15.0, 0.3, -0.2, 0.0)  # max thrust is 4 kt omega_max^2 = 11.92 N
    a = allocate(*U, P, R)
    U_out = inputs_from_rotor_speeds(a.w, P)
    assert U_out[1:3] == pytest.approx(U[1:3], rel=1e-9)
    assert U_out[0] < 11.92 and a.thrust_scale < 1.0 and a.rp_scale == 1.0


def test_yaw_is_given_up_first():
    U = (11.0, 0.0, 0.0, 0.2)  # thrust near the limit, a large yaw demand
    a = allocate(*U, P, R)
    U_out = inputs_from_rotor_speeds(a.w, P)
    assert U_out[0] == pytest.approx(11.0, rel=1e-9)
    assert a.yaw_scale < 1.0 and U_out[3] == pytest.approx(a.yaw_scale * 0.2, rel=1e-9)


def test_roll_pitch_beyond_the_rotors_spread_is_scaled_in_its_direction():
    U = (HOVER, 5.0, 2.5, 0.0)
    a = allocate(*U, P, R)
    U_out = inputs_from_rotor_speeds(a.w, P)
    assert a.rp_scale < 1.0
    assert U_out[2] / U_out[1] == pytest.approx(0.5, rel=1e-9)


@given(st.floats(-5, 30), st.floats(-5, 5), st.floats(-5, 5), st.floats(-1, 1))
def test_rotor_speeds_always_lie_within_their_limits(U1, U2, U3, U4):
    a = allocate(U1, U2, U3, U4, P, R)
    assert all(R.omega_min <= w <= R.omega_max + 1e-9 for w in a.w)
    assert 0.0 <= a.rp_scale <= 1.0 and 0.0 <= a.yaw_scale <= 1.0
