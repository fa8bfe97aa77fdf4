"""The paper's hybrid laws, corrected per shared/paper-notes.md items 5-9. Pure.

Position: Theorem 1 (altitude SMC, U1), Theorems 2-3 (adaptive SMC for x and y, v1 and v2).
Attitude references: paper-notes 7 (inverting the translational model). Attitude: the
Lyapunov-based laws of Eqs. 27, 30, 31 (U2, U3, U4). Each law sits beside its Lyapunov function.
Frame and units as sitl.dynamics: z up, ZYX Euler angles, SI.

Symbol        Code              Meaning                                            Unit
e1, e2        e1, e2            x error and its rate (Eq. 11)                      m, m/s
e3, e4        e3, e4            y error and its rate (Eq. 17)                      m, m/s
e5, e6        e5, e6            z error and its rate (Eq. 5)                       m, m/s
e7..e12       e7..e12           phi, theta, psi errors and rates (Eqs. 23, 28, 29) rad, rad/s
sigma1..3     sigma1..3         sliding surfaces (Eqs. 12, 18, 6)                  m/s
xi1, xi2      xi1, xi2          adaptive estimates (paper-notes 6)                 m/s^2
v1, v2        v1, v2            commanded thrust acceleration along x, y           m/s^2
a_z           a_z               Theorem 1's bracket: commanded vertical thrust acc m/s^2

The attitude references (paper-notes 7) need phi_d, theta_d and two derivatives. Choice made
here: phi_d = phi_ff + delta_f. phi_ff is the attitude that the reference itself asks for (its
acceleration plus the drag and gravity the model knows), differentiated exactly with its jerk and
snap (differential flatness, no lag); delta_f is the remainder phi_c - phi_ff (the feedback of the
sliding-mode laws, with its switching) through a critically damped third-order filter of
bandwidth wn, exactly discretised, which also supplies its two derivatives. With
attitude_feedforward off, phi_ff = 0 and the filter carries all of phi_c.
"""

from __future__ import annotations

from functools import lru_cache
from math import atan2, cos, exp, radians, sin, sqrt, tan
from typing import NamedTuple

import numpy as np
from scipy.linalg import expm

from quadlink.controller.params import Table2
from quadlink.controller.references import Ref
from quadlink.sitl.dynamics import GYRO_SIGN
from quadlink.sitl.params import Table1

Jet = tuple[float, float, float]  # (f, f_dot, f_ddot)


# ---------------------------------------------------------------- switching (paper-notes 9)
def switch(sigma: float, k: Table2) -> float:
    """sign(sigma) (the paper's form) or sat(sigma / boundary_layer) (paper-notes 9)."""
    if k.switching == "sign":
        return (sigma > 0.0) - (sigma < 0.0)
    u = sigma / k.boundary_layer
    return 1.0 if u > 1.0 else -1.0 if u < -1.0 else u


# ---------------------------------------------------------------- Theorem 1: altitude
def altitude_law(
    z1: float, z2: float, rz: tuple[float, ...], phi: float, theta: float, p: Table1, k: Table2
) -> tuple[float, float, float]:
    """Theorem 1, corrected per paper-notes 5: returns (U1 [N], sigma3 [m/s], a_z [m/s^2]).

    e5 = z1 - z1d, e6 = z2 - z1d_dot                                      (Eq. 5)
    sigma3 = lambda3 e5 + e6                                              (Eq. 6)
    a_z = g + k3/m z2 - lambda3 e6 + z1d_ddot - M3 sign(sigma3)          (note 5: z1d_ddot)
    U1 = m a_z / (cos phi cos theta), the cosine product floored at cos(tilt_max)
    Closed loop: sigma3_dot = -M3 sign(sigma3) + d3, while neither floor (a_z >= a_z_min,
    note 7; the cosine product) nor the rotor limits act.
    """
    e5 = z1 - rz[0]
    e6 = z2 - rz[1]
    sigma3 = k.lambda3 * e5 + e6
    a_z = p.g + p.k3 / p.m * z2 - k.lambda3 * e6 + rz[2] - k.M3 * switch(sigma3, k)
    a_z = max(a_z, k.a_z_min)
    return thrust(a_z, phi, theta, p.m, radians(k.tilt_max_deg)), sigma3, a_z


def thrust(a_z: float, phi: float, theta: float, m: float, tilt_max: float) -> float:
    """U1 [N] = m a_z / (cos phi cos theta), the cosine product floored at cos(tilt_max) so a
    vehicle tilted past its limit is not asked for ever more thrust (paper-notes 5, 7)."""
    return m * a_z / max(cos(phi) * cos(theta), cos(tilt_max))


def V3(sigma3: float) -> float:
    """Eq. 7: V3 = sigma3^2 / 2. Along the loop V3_dot <= -(M3 - D3) |sigma3| (Eq. 8)."""
    return 0.5 * sigma3 * sigma3


def reaching_time_bound(sigma_0: float, M: float, D: float) -> float:
    """After Eq. 8: t_r <= |sigma(0)| / (M - D)  [s], for M > D."""
    return abs(sigma_0) / (M - D)


# ---------------------------------------------------------------- Theorems 2 and 3: x and y
def position_law(
    q1: float,
    q2: float,
    rq: tuple[float, ...],
    xi: float,
    k_over_m: float,
    lam: float,
    M: float,
    gamma: float,
    dt: float,
    k: Table2,
) -> tuple[float, float, float]:
    """Theorem 2 (x: e1, e2, sigma1, xi1) or 3 (y: e3, e4, sigma2, xi2), as read in paper-notes 6.

    Returns (v [m/s^2], sigma [m/s], xi at t + dt [m/s^2]).
        e = q1 - q1d, e_dot = q2 - q1d_dot, sigma = lam e + e_dot           (Eqs. 11, 12)
        v = q1d_ddot - lam e_dot + k/m q2 - xi - M sign(sigma)            (note 6)
        xi_dot = sigma - gamma xi           (note 6; the paper's form: sigma carries 1/s^2 implied)
    If the thrust delivers v (no tilt limit, no rotor limit), sigma_dot = -M sign(sigma) + d - xi
    and V = (sigma^2 + xi^2)/2 has V_dot = -M|sigma| + d sigma - gamma xi^2. xi is integrated
    exactly for sigma held over dt.
    """
    e = q1 - rq[0]
    e_dot = q2 - rq[1]
    sigma = lam * e + e_dot
    v = rq[2] - lam * e_dot + k_over_m * q2 - xi - M * switch(sigma, k)
    if gamma > 0.0:
        a = exp(-gamma * dt)
        xi_next = xi * a + sigma * (1.0 - a) / gamma
    else:
        xi_next = xi + sigma * dt
    return v, sigma, xi_next


def V1(sigma: float, xi: float) -> float:
    """Proof 2: V1 = (sigma1^2 + xi1^2) / 2 (V2 likewise for y)."""
    return 0.5 * (sigma * sigma + xi * xi)


def V1_dot(sigma: float, xi: float, d: float, M: float, gamma: float, k: Table2) -> float:
    """Proof 2 closed form: V1_dot = sigma (-M sign(sigma) + d - xi) + xi (sigma - gamma xi)."""
    return sigma * (-M * switch(sigma, k) + d - xi) + xi * (sigma - gamma * xi)


# ---------------------------------------------------------------- paper-notes 7: attitude refs
def limit_tilt(a_x: float, a_y: float, a_z: float, tilt_max: float) -> tuple[float, float]:
    """Scale the horizontal demand so atan(|a_h| / a_z) <= tilt_max, keeping its direction."""
    # Not math.hypot: CPython's and the C library's (controller.kernel's) differ in the last bit.
    a_h = sqrt(a_x * a_x + a_y * a_y)
    a_h_max = a_z * tan(tilt_max)
    if a_h > a_h_max:
        s = a_h_max / a_h
        return a_x * s, a_y * s
    return a_x, a_y


def limit_thrust(a_x: float, a_y: float, a_z: float, a_max: float) -> tuple[float, float]:
    """Scale the horizontal demand so |(a_x, a_y, a_z)| <= a_max, keeping its direction; the
    vertical keeps what it asks (none is left for the horizontal when a_z >= a_max)."""
    a_h = sqrt(a_x * a_x + a_y * a_y)
    room = a_max * a_max - a_z * a_z
    a_h_max = sqrt(room) if room > 0.0 else 0.0
    if a_h > a_h_max:
        s = a_h_max / a_h
        return a_x * s, a_y * s
    return a_x, a_y


def attitude_from_acceleration(
    a_x: float, a_y: float, a_z: float, psi: float
) -> tuple[float, float]:
    """paper-notes 7: (phi_d, theta_d) [rad] at which thrust m a_z / (cos phi cos theta) gives
    the accelerations (a_x, a_y, a_z) through Eq. 1's x, y, z rows at yaw psi.

        theta_d = atan2(a_x cos psi + a_y sin psi, a_z)
        phi_d   = atan2((a_x sin psi - a_y cos psi) cos theta_d, a_z)
    """
    theta_d = atan2(a_x * cos(psi) + a_y * sin(psi), a_z)
    phi_d = atan2((a_x * sin(psi) - a_y * cos(psi)) * cos(theta_d), a_z)
    return phi_d, theta_d


def _add(a: Jet, b: Jet) -> Jet:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _atan2(n: Jet, d: Jet) -> Jet:
    """atan2 of two jets (f, f_dot, f_ddot): (atan2)' = (d n' - n d') / (n^2 + d^2)."""
    r2 = n[0] * n[0] + d[0] * d[0]
    num = d[0] * n[1] - n[0] * d[1]
    num_dot = d[0] * n[2] - n[0] * d[2]
    r2_dot = 2.0 * (n[0] * n[1] + d[0] * d[1])
    return (atan2(n[0], d[0]), num / r2, (num_dot * r2 - num * r2_dot) / (r2 * r2))


def attitude_feedforward(ref: Ref, p: Table1) -> tuple[Jet, Jet]:
    """(phi_ff, theta_ff) with two exact derivatives: paper-notes 7 applied to the reference.

    a = (x1d_ddot + k1/m x1d_dot, y1d_ddot + k2/m y1d_dot, z1d_ddot + g + k3/m z1d_dot) is the
    thrust acceleration the model needs to fly the reference; its derivatives use jerk and snap.
    theta_ff = atan2(a_x cos psi + a_y sin psi, a_z) and phi_ff = atan2((a_x sin psi -
    a_y cos psi) cos theta_ff, a_z), differentiated twice by the product rule, written out
    (this runs every control period).
    """
    rx, ry, rz, (p0, p1, p2) = ref
    k1, k2, k3 = p.k1 / p.m, p.k2 / p.m, p.k3 / p.m
    a0, a1, a2 = rx[2] + k1 * rx[1], rx[3] + k1 * rx[2], rx[4] + k1 * rx[3]
    b0, b1, b2 = ry[2] + k2 * ry[1], ry[3] + k2 * ry[2], ry[4] + k2 * ry[3]
    az = (rz[2] + p.g + k3 * rz[1], rz[3] + k3 * rz[2], rz[4] + k3 * rz[3])
    cp, sp = cos(p0), sin(p0)
    C0, C1, C2 = cp, -sp * p1, -cp * p1 * p1 - sp * p2  # cos(psi) and its derivatives
    S0, S1, S2 = sp, cp * p1, -sp * p1 * p1 + cp * p2  # sin(psi)
    n = (  # a_x cos psi + a_y sin psi
        a0 * C0 + b0 * S0,
        a1 * C0 + a0 * C1 + b1 * S0 + b0 * S1,
        a2 * C0 + 2.0 * a1 * C1 + a0 * C2 + b2 * S0 + 2.0 * b1 * S1 + b0 * S2,
    )
    theta = _atan2(n, az)
    h0 = a0 * S0 - b0 * C0  # a_x sin psi - a_y cos psi
    h1 = a1 * S0 + a0 * S1 - b1 * C0 - b0 * C1
    h2 = a2 * S0 + 2.0 * a1 * S1 + a0 * S2 - b2 * C0 - 2.0 * b1 * C1 - b0 * C2
    ct, st, t1 = cos(theta[0]), sin(theta[0]), theta[1]
    T0, T1, T2 = ct, -st * t1, -ct * t1 * t1 - st * theta[2]  # cos(theta_ff)
    m = (h0 * T0, h1 * T0 + h0 * T1, h2 * T0 + 2.0 * h1 * T1 + h0 * T2)
    return _atan2(m, az), theta


@lru_cache(maxsize=16)
def command_filter(wn: float, dt: float) -> tuple[tuple[tuple[float, ...], ...], tuple[float, ...]]:
    """Exact ZOH discretisation (Ad, Bd) of y''' = wn^3 (u - y) - 3 wn^2 y' - 3 wn y''.

    The critically damped third-order filter wn^3 / (s + wn)^3; state (y, y_dot, y_ddot).
    """
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-(wn**3), -3.0 * wn**2, -3.0 * wn]])
    B = np.array([0.0, 0.0, wn**3])
    M = np.zeros((4, 4))
    M[:3, :3], M[:3, 3] = A, B
    E = expm(M * dt)
    return tuple(map(tuple, E[:3, :3].tolist())), tuple(E[:3, 3].tolist())


Filter = tuple[tuple[tuple[float, ...], ...], tuple[float, ...]]  # command_filter's (Ad, Bd)


def filter_step(x: Jet, u: float, wn: float, dt: float) -> Jet:
    """The command filter's state after dt with input u held."""
    return filter_apply(x, u, command_filter(wn, dt))


def filter_apply(x: Jet, u: float, F: Filter) -> Jet:
    """x' = Ad x + Bd u with F = (Ad, Bd) of command_filter."""
    (a, b, c), B = F
    return (
        a[0] * x[0] + a[1] * x[1] + a[2] * x[2] + B[0] * u,
        b[0] * x[0] + b[1] * x[1] + b[2] * x[2] + B[1] * u,
        c[0] * x[0] + c[1] * x[1] + c[2] * x[2] + B[2] * u,
    )


# ---------------------------------------------------------------- Eqs. 27, 30, 31: attitude
def wrap_pi(a: float) -> float:
    """a wrapped to (-pi, pi]: the yaw error turns the short way (a choice the paper leaves)."""
    return atan2(sin(a), cos(a))


def attitude_laws(
    s: tuple[float, ...], phi_d: Jet, theta_d: Jet, psi_d: Jet, w_r: float, p: Table1, k: Table2
) -> tuple[float, float, float, float, float, float]:
    """Eqs. 27, 30, 31, corrected per paper-notes 2-4 and 8: returns (U2 [N], U3 [N], U4 [N m],
    e7, e9, e11 [rad]).

    e7 = phi - phi_d, e8 = phi_dot - phi_d_dot (Eq. 23); e9, e10 and e11, e12 likewise (Eqs. 28,
    29). Each law cancels its row of Eq. 1 and leaves e_ddot + kd e_dot + kp e = 0, so with
    V4 = (kp e7^2 + e8^2) / 2, V4_dot = -kd e8^2 (paper-notes 8: the paper prints +e8^2).
    """
    _, _, _, phi, theta, psi, _, _, _, phi2, theta2, psi2 = s
    Ix, Iy, Iz, Jr, l = p.Ix, p.Iy, p.Iz, p.Jr, p.l
    e7, e8 = phi - phi_d[0], phi2 - phi_d[1]
    e9, e10 = theta - theta_d[0], theta2 - theta_d[1]
    e11, e12 = wrap_pi(psi - psi_d[0]), psi2 - psi_d[1]
    U2 = (
        Ix
        / l
        * (
            -k.kp_phi * e7
            - theta2 * psi2 * (Iy - Iz) / Ix
            - GYRO_SIGN * Jr / Ix * theta2 * w_r  # paper-notes 2, the plant's own form
            + l * p.k4 / Ix * phi2
            - k.kd_phi * e8
            + phi_d[2]
        )
    )
    U3 = (
        Iy
        / l
        * (  # paper-notes 8: Iy / l, not l_y / l
            -k.kp_theta * e9
            - phi2 * psi2 * (Iz - Ix) / Iy  # paper-notes 3
            + GYRO_SIGN * Jr / Iy * phi2 * w_r  # paper-notes 2
            + l * p.k5 / Iy * theta2  # paper-notes 4
            - k.kd_theta * e10
            + theta_d[2]
        )
    )
    U4 = (
        Iz
        / p.C
        * (  # paper-notes 8: Iz / C, not l_z / c
            -k.kp_psi * e11
            - phi2 * theta2 * (Ix - Iy) / Iz
            + l * p.k6 / Iz * psi2  # paper-notes 8: + cancels the drag (printed -)
            - k.kd_psi * e12
            + psi_d[2]
        )
    )
    return U2, U3, U4, e7, e9, e11


def V4(e: float, e_dot: float, kp: float) -> float:
    """Eq. 25 with the attitude gains: V4 = (kp e^2 + e_dot^2) / 2; V4_dot = -kd e_dot^2."""
    return 0.5 * (kp * e * e + e_dot * e_dot)


# ---------------------------------------------------------------- the whole hybrid step
class HybridState(NamedTuple):
    """Controller state carried from one control period to the next."""

    xi1: float = 0.0  # m/s^2, Theorem 2's adaptive estimate
    xi2: float = 0.0  # m/s^2, Theorem 3's
    f_phi: Jet = (0.0, 0.0, 0.0)  # command filter of the roll feedback remainder
    f_theta: Jet = (0.0, 0.0, 0.0)  # and of pitch
    # rad/s, Eq. 3 of the last commanded rotor speeds: the controller cannot know the speeds of the
    # period it is computing (they depend on U2..U4), so the gyroscopic cancellation is one
    # control period stale.
    w_r: float = 0.0


class HybridOutput(NamedTuple):
    """One control period's inputs and internals (the paper's Figs. 10-11 plot these)."""

    U1: float
    U2: float
    U3: float
    U4: float
    sigma1: float
    sigma2: float
    sigma3: float
    xi1: float
    xi2: float
    v1: float
    v2: float
    a_z: float
    phi_d: float
    theta_d: float
    psi_d: float


def _feedforward(ref: Ref, p: Table1, k: Table2) -> tuple[Jet, Jet]:
    """The flatness feedforward, or zero jets when attitude_feedforward is off."""
    if k.attitude_feedforward:
        return attitude_feedforward(ref, p)
    return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)


def hybrid_init(s: tuple[float, ...], ref: Ref, p: Table1, k: Table2) -> HybridState:
    """The controller state for engaging at state s: a bumpless start.

    The command filters start where the vehicle is (phi_d = phi, phi_d_dot = phi_dot,
    phi_d_ddot = 0), so e7 = e8 = 0 at engagement and the attitude reference moves from the
    vehicle's attitude to the commanded one at the filter's pace, instead of stepping to it.
    The adaptive estimates start at zero.
    """
    phi, theta, phi_dot, theta_dot = s[3], s[4], s[9], s[10]
    phi_ff, theta_ff = _feedforward(ref, p, k)
    return HybridState(  # positional: numba (quadlink.batch) compiles no keyword arguments
        0.0,
        0.0,
        (phi - phi_ff[0], phi_dot - phi_ff[1], -phi_ff[2]),
        (theta - theta_ff[0], theta_dot - theta_ff[1], -theta_ff[2]),
        0.0,
    )


def hybrid_step(
    s: tuple[float, ...], ref: Ref, c: HybridState, dt: float, p: Table1, k: Table2
) -> tuple[HybridOutput, HybridState]:
    """One control period of the hybrid controller: state and reference to U1..U4. Pure.

    p is the controller's nominal model (it may differ from the plant's). dt [s] is the control
    period over which the inputs are held (zero-order hold).
    """
    return hybrid_filtered(s, ref, c, dt, p, k, command_filter(k.attitude_filter_wn, dt))


def hybrid_filtered(
    s: tuple[float, ...], ref: Ref, c: HybridState, dt: float, p: Table1, k: Table2, F: Filter
) -> tuple[HybridOutput, HybridState]:
    """hybrid_step with the command filter's discretisation F = command_filter(wn, dt) given
    (controller.kernel compiles this: the discretisation is scipy's, computed once)."""
    x1, y1, z1, phi, theta, psi, x2, y2, z2 = s[:9]
    U1, sigma3, a_z = altitude_law(z1, z2, ref.z, phi, theta, p, k)
    v1, sigma1, xi1 = position_law(
        x1, x2, ref.x, c.xi1, p.k1 / p.m, k.lambda1, k.M1, k.gamma, dt, k
    )
    v2, sigma2, xi2 = position_law(
        y1, y2, ref.y, c.xi2, p.k2 / p.m, k.lambda2, k.M2, k.gamma, dt, k
    )
    tilt_max = radians(k.tilt_max_deg)
    a_x, a_y = limit_tilt(v1, v2, a_z, tilt_max)
    if k.thrust_max > 0.0:
        a_x, a_y = limit_thrust(a_x, a_y, a_z, k.thrust_max / p.m)
    psi_d = ref.psi
    phi_c, theta_c = attitude_from_acceleration(a_x, a_y, a_z, psi)
    phi_ff, theta_ff = _feedforward(ref, p, k)
    f_phi, f_theta = c.f_phi, c.f_theta
    phi_d, theta_d = _add(phi_ff, f_phi), _add(theta_ff, f_theta)
    U2, U3, U4, _, _, _ = attitude_laws(s, phi_d, theta_d, psi_d, c.w_r, p, k)
    c_next = HybridState(
        xi1, xi2,
        filter_apply(f_phi, phi_c - phi_ff[0], F),
        filter_apply(f_theta, theta_c - theta_ff[0], F),
        c.w_r,
    )  # fmt: skip
    out = HybridOutput(
        U1,
        U2,
        U3,
        U4,
        sigma1,
        sigma2,
        sigma3,
        c.xi1,
        c.xi2,
        v1,
        v2,
        a_z,
        phi_d[0],
        theta_d[0],
        psi_d[0],
    )
    return out, c_next
