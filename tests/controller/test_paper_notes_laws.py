"""paper-notes items 5-9 (the laws): each identity holds pointwise for the corrected law in
controller.laws, checked through the plant's own Eq. 1, and fails for the printed form."""

from __future__ import annotations

from dataclasses import replace
from math import cos

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadlink.common.schema import with_overrides
from quadlink.config import Config
from quadlink.controller.laws import (
    V1_dot,
    altitude_law,
    attitude_from_acceleration,
    attitude_laws,
    position_law,
    switch,
)
from quadlink.controller.params import Table2
from quadlink.output import metrics_of
from quadlink.simulate import simulate
from quadlink.sitl.dynamics import eq1_rhs
from quadlink.sitl.params import Table1

P, K = Table1(), Table2()
small = st.floats(min_value=-0.6, max_value=0.6)
num = st.floats(min_value=-5.0, max_value=5.0)


def sigma3_dot(law, z1, z2, rz, phi, theta, d3):
    U1, sigma3, _ = law(z1, z2, rz, phi, theta, P, K)
    s = (0.0, 0.0, z1, phi, theta, 0.0, 0.0, 0.0, z2, 0.0, 0.0, 0.0)
    z_ddot = eq1_rhs(s, U1, 0, 0, 0, 0, (0.0, 0.0, d3), P)[8]
    return sigma3, K.lambda3 * (z2 - rz[1]) + z_ddot - rz[2]


def printed_altitude_law(z1, z2, rz, phi, theta, p, k):
    """Theorem 1 as printed: z1d_dot where the proof uses z1d_ddot."""
    e5, e6 = z1 - rz[0], z2 - rz[1]
    sigma3 = k.lambda3 * e5 + e6
    a_z = p.g + p.k3 / p.m * z2 - k.lambda3 * e6 + rz[1] - k.M3 * switch(sigma3, k)
    return p.m * a_z / (cos(phi) * cos(theta)), sigma3, a_z


@given(z1=num, z2=num, r0=num, r1=num, r2=num, phi=small, theta=small, d3=num)
def test_note5_altitude_sliding_dynamics(z1, z2, r0, r1, r2, phi, theta, d3):
    """sigma3_dot = -M3 sign(sigma3) + d3 exactly (Eq. 8), whenever a_z is above its floor."""
    rz = (r0, r1, r2, 0.0, 0.0)
    U1, sigma3, a_z = altitude_law(z1, z2, rz, phi, theta, P, K)
    if a_z <= K.a_z_min:
        return
    sigma3, s_dot = sigma3_dot(altitude_law, z1, z2, rz, phi, theta, d3)
    assert s_dot == pytest.approx(-K.M3 * switch(sigma3, K) + d3, abs=1e-9)


def test_note5_printed_altitude_law_misses_the_acceleration_feedforward():
    rz = (5.0, 0.4, 2.0, 0.0, 0.0)
    sigma3, s_dot = sigma3_dot(printed_altitude_law, 4.0, 0.0, rz, 0.1, 0.1, 0.0)
    assert s_dot != pytest.approx(-K.M3 * switch(sigma3, K), abs=1e-3)


def x_sigma_dot(law, x1, x2, rx, y1, y2, ry, xi1, d1, psi):
    """sigma1_dot when the thrust is U1 = m a_z / (c c) at the attitude paper-notes 7 gives."""
    v1, sigma1, _ = law(x1, x2, rx, xi1, P.k1 / P.m, K.lambda1, K.M1, K.gamma, 0.004, K)
    v2, _, _ = position_law(y1, y2, ry, 0.0, P.k2 / P.m, K.lambda2, K.M2, K.gamma, 0.004, K)
    a_z = 9.0
    phi, theta = attitude_from_acceleration(v1, v2, a_z, psi)
    U1 = P.m * a_z / (cos(phi) * cos(theta))
    s = (x1, y1, 0.0, phi, theta, psi, x2, y2, 0.0, 0.0, 0.0, 0.0)
    acc = eq1_rhs(s, U1, 0, 0, 0, 0, (d1, 0.0, 0.0), P)
    # paper-notes 7: at that attitude the thrust delivers (v1, v2, a_z) exactly.
    assert acc[6] + P.k1 / P.m * x2 - d1 == pytest.approx(v1, abs=1e-9)
    assert acc[7] + P.k2 / P.m * y2 == pytest.approx(v2, abs=1e-9)
    assert acc[8] + P.g == pytest.approx(a_z, abs=1e-9)
    return sigma1, K.lambda1 * (x2 - rx[1]) + acc[6] - rx[2]


@settings(max_examples=200)
@given(
    x1=num,
    x2=num,
    r0=num,
    r1=num,
    r2=st.floats(-3, 3),
    xi1=num,
    d1=num,
    psi=st.floats(-3.0, 3.0),
    y1=num,
    y2=num,
)
def test_note6_7_x_sliding_dynamics_and_lyapunov(x1, x2, r0, r1, r2, xi1, d1, psi, y1, y2):
    """sigma1_dot = -M1 sign(sigma1) + d1 - xi1, and V1_dot has Proof 2's closed form."""
    rx = (r0, r1, r2, 0.0, 0.0)
    ry = (0.0, 0.0, 0.0, 0.0, 0.0)
    v1, _, _ = position_law(x1, x2, rx, xi1, P.k1 / P.m, K.lambda1, K.M1, K.gamma, 0.004, K)
    v2, _, _ = position_law(y1, y2, ry, 0.0, P.k2 / P.m, K.lambda2, K.M2, K.gamma, 0.004, K)
    if np.hypot(v1, v2) > 9.0 * np.tan(np.radians(80)):
        return  # beyond any usable tilt
    sigma1, s_dot = x_sigma_dot(position_law, x1, x2, rx, y1, y2, ry, xi1, d1, psi)
    assert s_dot == pytest.approx(-K.M1 * switch(sigma1, K) + d1 - xi1, abs=1e-8)
    xi_dot = sigma1 - K.gamma * xi1  # paper-notes 6
    assert sigma1 * s_dot + xi1 * xi_dot == pytest.approx(
        V1_dot(sigma1, xi1, d1, K.M1, K.gamma, K), abs=1e-7
    )
    assert (
        V1_dot(sigma1, xi1, d1, K.M1, K.gamma, K)
        <= -(K.M1 - abs(d1)) * abs(sigma1) - K.gamma * xi1**2 + 1e-9
    )


def printed_position_law(q1, q2, rq, xi, k_over_m, lam, M, gamma, dt, k):
    """Theorem 2 as printed: no -lambda e_dot, the reference's first derivative as feedforward,
    and +v_hat."""
    e, e_dot = q1 - rq[0], q2 - rq[1]
    sigma = lam * e + e_dot
    v = rq[1] + k_over_m * q2 + xi - M * switch(sigma, k)
    return v, sigma, xi


def test_note6_printed_x_law_breaks_the_sliding_dynamics():
    rx, ry = (1.0, 0.5, 1.0, 0.0, 0.0), (0.0,) * 5
    sigma1, s_dot = x_sigma_dot(printed_position_law, 0.0, 1.0, rx, 0.0, 0.0, ry, 0.3, 0.0, 0.2)
    assert s_dot != pytest.approx(-K.M1 * switch(sigma1, K) - 0.3, abs=1e-3)


def attitude_errors_ddot(law, s, phi_d, theta_d, psi_d, w_r):
    U2, U3, U4, e7, e9, e11 = law(s, phi_d, theta_d, psi_d, w_r, P, K)
    a = eq1_rhs(s, 5.0, U2, U3, U4, w_r, (0.0, 0.0, 0.0), P)
    e = (e7, e9, e11)
    e_dot = (s[9] - phi_d[1], s[10] - theta_d[1], s[11] - psi_d[1])
    e_ddot = (a[9] - phi_d[2], a[10] - theta_d[2], a[11] - psi_d[2])
    return e, e_dot, e_ddot


jet = st.tuples(small, num, num)


@settings(max_examples=200)
@given(
    angles=st.tuples(small, small, st.floats(-3, 3)),
    rates=st.tuples(num, num, num),
    phi_d=jet,
    theta_d=jet,
    psi_d=st.tuples(st.floats(-3, 3), num, num),
    w_r=st.floats(-2000, 2000),
)
def test_note8_attitude_error_dynamics_and_V4(angles, rates, phi_d, theta_d, psi_d, w_r):
    """Eqs. 27, 30, 31 corrected: e_ddot + kd e_dot + kp e = 0 on every axis, through Eq. 1's
    rotational rows (gyroscopic, coupling and drag terms included); V4_dot = -kd e8^2."""
    s = (0.0, 0.0, 0.0, *angles, 0.0, 0.0, 0.0, *rates)
    e, e_dot, e_ddot = attitude_errors_ddot(attitude_laws, s, phi_d, theta_d, psi_d, w_r)
    gains = ((K.kp_phi, K.kd_phi), (K.kp_theta, K.kd_theta), (K.kp_psi, K.kd_psi))
    for (kp, kd), ei, edi, eddi in zip(gains, e, e_dot, e_ddot, strict=True):
        assert eddi == pytest.approx(-kp * ei - kd * edi, abs=1e-6)
        assert kp * ei * edi + edi * eddi == pytest.approx(-kd * edi * edi, abs=1e-5)


def printed_yaw_sign(s, phi_d, theta_d, psi_d, w_r, p, k):
    """Eq. 31's damping compensation with the printed minus sign."""
    U2, U3, U4, e7, e9, e11 = attitude_laws(s, phi_d, theta_d, psi_d, w_r, p, k)
    return U2, U3, U4 - 2 * p.Iz / p.C * p.l * p.k6 / p.Iz * s[11], e7, e9, e11


def test_note8_printed_yaw_law_doubles_the_drag():
    s = (0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    z = (0.0, 0.0, 0.0)
    e, e_dot, e_ddot = attitude_errors_ddot(printed_yaw_sign, s, z, z, z, 0.0)
    assert e_ddot[2] != pytest.approx(-e[2] - e_dot[2], abs=1e-3)


def test_note9_boundary_layer_trades_chattering_for_an_offset():
    """Under a constant d3 the boundary layer leaves sigma3 = width d3 / M3, so z sits
    width d3 / (M3 lambda3) above the target; sign() chatters instead."""
    cfg = with_overrides(Config(), disturbance=dict(kind="constant", constant_d=[0.0, 0.0, 3.0]))
    sign = simulate(cfg, "fixed-point", "hybrid", duration_s=14.0)
    bl = simulate(cfg, "fixed-point", "hybrid-bl", duration_s=14.0)
    last = sign["t"] > 11.0
    k = cfg.gains
    offset = k.boundary_layer * 3.0 / (k.M3 * k.lambda3)
    assert np.mean(bl["z"][last] - 5.0) == pytest.approx(offset, rel=0.1)
    assert abs(np.mean(sign["z"][last] - 5.0)) < 0.2 * offset
    ch_sign, ch_bl = metrics_of(sign).chattering[0], metrics_of(bl).chattering[0]
    assert ch_sign > 50 * ch_bl


def test_switch_is_sign_or_saturation():
    assert [switch(v, K) for v in (-2.0, 0.0, 1e-9)] == [-1, 0, 1]
    kb = replace(K, switching="sat", boundary_layer=0.5)
    assert [switch(v, kb) for v in (-2.0, -0.25, 0.0, 0.1, 3.0)] == [-1.0, -0.5, 0.0, 0.2, 1.0]


@given(ax=st.floats(-50, 50), ay=st.floats(-50, 50), az=st.floats(0.5, 30), cap=st.floats(5, 30))
def test_the_thrust_limit_keeps_the_vertical_and_the_horizontal_direction(ax, ay, az, cap):
    """paper-notes 7's thrust limit ([gains] thrust_max): |a| <= a_max once the vertical fits,
    the vertical untouched, the horizontal scaled (never turned), and nothing changed within it."""
    from quadlink.controller.laws import limit_thrust

    bx, by = limit_thrust(ax, ay, az, cap)
    if az <= cap:
        assert (bx * bx + by * by + az * az) ** 0.5 <= cap * (1 + 1e-12)
    else:  # no room: nothing horizontal that the law's own norm can see
        assert bx * bx + by * by == 0.0
    assert bx * ay == pytest.approx(by * ax, abs=1e-9)  # the same direction
    assert abs(bx) <= abs(ax) and abs(by) <= abs(ay)
    if (ax * ax + ay * ay) ** 0.5 <= max(0.0, cap * cap - az * az) ** 0.5:  # the room it has
        assert (bx, by) == (ax, ay)
