"""Frames: a climb reads as negative NED z; a positive roll rolls right; round trips."""

from __future__ import annotations

from math import degrees, pi

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from quadlink.common.frames import (
    Home,
    body_rates,
    euler_from_quaternion,
    euler_rates,
    euler_to_frd_ned,
    from_wire,
    geodetic_to_ned,
    ned_to_geodetic,
    quaternion_from_euler,
    rotate_to_body,
    to_wire,
)
from quadlink.sitl.dynamics import State

G = 9.8
angle = st.floats(-1.4, 1.4)
rate = st.floats(-5.0, 5.0)


def rotation(phi, theta, psi):
    cx, sx, cy, sy, cz, sz = (np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta),
                              np.cos(psi), np.sin(psi))  # fmt: skip
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def test_a_climb_reads_as_negative_ned_z_and_positive_altitude():
    w = to_wire(State(z=10.0, z_dot=2.0), (0.0, 0.0, 0.0), G)
    assert w.p_ned[2] == -10.0 and w.v_ned[2] == -2.0
    lat, lon, alt = ned_to_geodetic(w.p_ned, Home())
    assert alt == pytest.approx(Home().alt_m + 10.0)


def test_at_rest_the_accelerometer_reads_minus_g_on_body_z():
    w = to_wire(State(), (0.0, 0.0, 0.0), G)
    assert w.specific_force_frd == pytest.approx((0.0, 0.0, -G), abs=1e-12)


def test_a_positive_roll_rolls_right():
    """phi > 0 lifts the left (+y) side, so the right side goes down: FRD roll positive. Rolled
    right, the accelerometer sees "up" toward the body's left: f_y (FRD, +y right) = -g sin(phi).
    """
    phi = 0.3
    w = to_wire(State(phi=phi), (0.0, 0.0, 0.0), G)
    roll, pitch, _ = w.euler_frd_ned
    assert roll == pytest.approx(phi) and pitch == pytest.approx(0.0, abs=1e-15)
    assert w.specific_force_frd[1] == pytest.approx(-G * np.sin(phi))
    # A roll rate about +x is the same in FLU and FRD.
    assert to_wire(State(phi_dot=0.5), (0, 0, 0), G).omega_frd[0] == pytest.approx(0.5)


def test_psi_zero_faces_east_and_the_nose_down_pitch_is_negative():
    roll, pitch, yaw = euler_to_frd_ned(0.0, 0.2, 0.0)
    assert degrees(yaw) == pytest.approx(90.0) and pitch == pytest.approx(-0.2)


@given(angle, st.floats(-1.2, 1.2), st.floats(-3.0, 3.0))
def test_ned_attitude_is_the_enu_attitude_seen_from_ned(phi, theta, psi):
    """R_ned_frd = T R_enu_flu B with T: ENU -> NED and B: FRD -> FLU."""
    T = np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1]])
    B = np.diag([1, -1, -1])
    roll, pitch, yaw = euler_to_frd_ned(phi, theta, psi)
    assert rotation(roll, pitch, yaw) == pytest.approx(T @ rotation(phi, theta, psi) @ B,
                                                       abs=1e-12)  # fmt: skip


@given(angle, st.floats(-1.2, 1.2), st.floats(-3.0, 3.0))
def test_quaternion_round_trip(roll, pitch, yaw):
    q = quaternion_from_euler(roll, pitch, yaw)
    assert sum(c * c for c in q) == pytest.approx(1.0)
    assert euler_from_quaternion(q) == pytest.approx((roll, pitch, yaw), abs=1e-9)


@given(angle, st.floats(-1.2, 1.2), rate, rate, rate)
def test_body_rate_round_trip(phi, theta, a, b, c):
    p, q, r = body_rates(phi, theta, a, b, c)
    assert euler_rates(phi, theta, p, q, r) == pytest.approx((a, b, c), abs=1e-9)


@given(angle, st.floats(-1.2, 1.2), st.floats(-3.0, 3.0))
def test_rotate_to_body_is_the_transpose(roll, pitch, yaw):
    v = (1.0, -2.0, 0.5)
    assert rotate_to_body(v, roll, pitch, yaw) == pytest.approx(
        rotation(roll, pitch, yaw).T @ v, abs=1e-12
    )


@given(
    st.tuples(*[st.floats(-50, 50)] * 3),
    angle,
    st.floats(-1.2, 1.2),
    st.floats(-3, 3),
    st.tuples(*[rate] * 6),
)
def test_wire_round_trip(pos, phi, theta, psi, rates):
    s = (*pos, phi, theta, psi, *rates)
    w = to_wire(s, (0.0, 0.0, 0.0), G)
    back = from_wire(w.p_ned, w.v_ned, w.q_frd_to_ned, w.omega_frd)
    wrapped = back[5] - psi
    assert np.arctan2(np.sin(wrapped), np.cos(wrapped)) == pytest.approx(0.0, abs=1e-9)
    assert back[:5] + back[6:] == pytest.approx(s[:5] + s[6:], abs=1e-8)


def test_one_metre_north_is_90_degE7_of_latitude():
    lat, lon, alt = ned_to_geodetic((1.0, 0.0, 0.0), Home())
    assert round((lat - Home().lat_deg) * 1e7) == round(degrees(1 / 6378137) * 1e7) == 90


def test_geodetic_round_trip():
    h = Home()
    p = (1234.5, -987.25, -42.0)
    assert geodetic_to_ned(*ned_to_geodetic(p, h), h) == pytest.approx(p, abs=1e-6)


def test_yaw_wraps_into_minus_pi_pi():
    _, _, yaw = euler_to_frd_ned(0.0, 0.0, -3.0)  # pi/2 + 3 > pi
    assert -pi < yaw <= pi
