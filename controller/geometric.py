"""The geometric tracking controller on SE(3) of Lee, Leok and McClamroch (CDC 2010, "Geometric
tracking control of a quadrotor UAV on SE(3)", pp. 5420-5425; arXiv:1003.2005), flown on Eq. 1.
Pure.

The law, in the paper's symbols with e3 up (the paper's e3 points down; RotorPy's SE3Control,
rotorpy/controllers/quadrotor_control.py, makes the same flip) and the gains normalised by m and
J, so that each gain is a bandwidth (K_p = wn^2, K_v = 2 zeta wn):
    e_x = x - x_d, e_v = v - v_d                                        (CDC Eqs. 6, 7)
    A = m (-K_p e_x - K_v e_v + x_d_ddot + k/m v + g e3)                (CDC Eq. 12's -A)
    b3d = A / |A|,  f = A . R e3                                        (CDC Eqs. 12, 15)
    b2d = (b3d x b1d) / |b3d x b1d|,  R_d = [b2d x b3d, b2d, b3d]        (CDC p. 3; b1d: frame_of)
    Psi = tr(I - R_d^T R) / 2                                           (CDC Eq. 8)
    e_R = (R_d^T R - R^T R_d)^vee / 2,  e_W = W - R^T R_d W_d           (CDC Eqs. 10, 11)
    M = J alpha + W x J W,  alpha = -K_R e_R - K_W e_W - (W^ R^T R_d W_d - R^T R_d W_d_dot)
                                                                        (CDC Eq. 16, / J)
Three things Lee's model does not have and Eq. 1 does, each handled as the hybrid laws handle
it, so that both laws know the same model:
- Translational drag -k_i/m v (Eq. 1's x, y, z rows): cancelled, the k/m v in A.
- Large steps (the fixed point is 17 m away) and finite rotors: the feedback acceleration
  -K_p e_x - K_v e_v is limited to a_max (in norm, direction kept), A's vertical part floored
  at m a_z_min (so |A| > 0, CDC Eq. 13's condition) and its tilt limited to tilt_max
  (controller.laws.limit_tilt, paper-notes 7's). The paper assumes neither limit.
- Eq. 1's attitude is Z-Y-X Euler angles eta = (phi, theta, psi) whose rows are
  I_i eta_i_ddot = l U + coupling - drag: the body rates are W = T(eta) eta_dot (the kinematics
  of R = Rz(psi) Ry(theta) Rx(phi)), and the body angular acceleration alpha is realised by
  eta_ddot = T^-1 (alpha - T_dot eta_dot) and Eq. 1's rotational rows solved for U2..U4, which
  cancels their coupling and drag (what W x J W cancels on a rigid body; at hover, U = J alpha /
  l exactly). The rotors' gyroscopic term (Jr w_r, Eq. 3) is left to the feedback: Lee's model
  has none, and it is below 1e-3 of the moments here.

Feed-forward form: W_d and W_d_dot are those of the reference's own attitude R_ff, built as R_d
is but from A_ff = m (x_d_ddot + k/m x_d_dot + g e3) and differentiated exactly with the
reference's jerk and snap (differential flatness; fdcl-gwu/uav_geometric_control's
deriv_unit_vector gives the unit vector's derivatives): W_d^ = R_ff^T R_ff_dot and
W_d_dot = (R_ff^T R_ff_ddot - W_d^2)^vee. Lee differentiates the feedback's R_d instead (the
measured acceleration in its derivative); the two agree when the position error is zero, and
the reference's form needs no differentiated measurement. This is the feed-forward RotorPy
drops (it sets W_d = (0, 0, psi_d_dot)).

Gains (GeometricGains): bandwidths for this 0.47 kg airframe, chosen inside the range the
published implementations give for 0.5-4 kg vehicles (shared/notes/research-bench-facts.md,
section 1: position wn 2.2-4 rad/s, attitude 8.7-23 rad/s, zeta 0.7-1.2), with the attitude
loop 6x faster than the position loop (at least 4x keeps the cascade's time-scale separation).
Yaw is slower than roll and pitch because its authority is the weakest (controller.allocation).

Frames and units as sitl.dynamics (z up, SI). Vectors are 3-tuples, matrices their columns.
"""

from __future__ import annotations

from math import asin, atan2, cos, radians, sin, sqrt
from typing import NamedTuple

from quadlink.controller.laws import limit_tilt
from quadlink.controller.params import GeometricGains
from quadlink.controller.references import Ref
from quadlink.sitl.params import Table1

Vec = tuple[float, float, float]


def _add(a: Vec, b: Vec) -> Vec:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _sub(a: Vec, b: Vec) -> Vec:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _mul(s: float, a: Vec) -> Vec:
    return (s * a[0], s * a[1], s * a[2])


def _dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def unit_jet(q: Vec, q1: Vec, q2: Vec) -> tuple[Vec, Vec, Vec]:
    """u = q / |q| and its first two derivatives, given q's (fdcl's deriv_unit_vector):
    u' = q'/n - q (q.q')/n^3,
    u'' = q''/n - 2 q' (q.q')/n^3 - q (q'.q' + q.q'')/n^3 + 3 q (q.q')^2/n^5."""
    n = sqrt(_dot(q, q))
    qq1 = _dot(q, q1)
    n3 = n * n * n
    u = _mul(1.0 / n, q)
    u1 = _sub(_mul(1.0 / n, q1), _mul(qq1 / n3, q))
    u2 = _add(
        _sub(_mul(1.0 / n, q2), _mul(2.0 * qq1 / n3, q1)),
        _mul(-(_dot(q1, q1) + _dot(q, q2)) / n3 + 3.0 * qq1 * qq1 / (n3 * n * n), q),
    )
    return u, u1, u2


def _cross_jet(a: tuple[Vec, Vec, Vec], b: tuple[Vec, Vec, Vec]) -> tuple[Vec, Vec, Vec]:
    """a x b and its two derivatives (the product rule)."""
    return (
        _cross(a[0], b[0]),
        _add(_cross(a[1], b[0]), _cross(a[0], b[1])),
        _add(_add(_cross(a[2], b[0]), _mul(2.0, _cross(a[1], b[1]))), _cross(a[0], b[2])),
    )


def frame_of(b3: Vec, psi: float) -> tuple[Vec, Vec, Vec]:
    """R_d's columns (b1d, b2d, b3d) for thrust direction b3 and heading psi: CDC's
    b2d = b3d x b1d / |b3d x b1d|, R_d = [b2d x b3d, b2d, b3d], with b1d chosen as
    c2 x b3d / |c2 x b3d|, c2 = (-sin psi, cos psi, 0), which is perpendicular to b3d and in
    the vertical plane of heading psi, so that R_d's Z-Y-X yaw is psi (Eq. 1's angle, the
    reference's; (cos psi, sin psi, 0) itself, RotorPy's choice, gives another yaw when tilted
    sideways)."""
    b1 = _cross((-sin(psi), cos(psi), 0.0), b3)
    b1 = _mul(1.0 / sqrt(_dot(b1, b1)), b1)
    return b1, _cross(b3, b1), b3


def _vee_of(R: tuple[Vec, Vec, Vec], D: tuple[Vec, Vec, Vec]) -> Vec:
    """(R^T D - D^T R)^vee / 2 for matrices given by their columns (R^T D)_ij = r_i . d_j."""
    return (
        0.5 * (_dot(R[2], D[1]) - _dot(R[1], D[2])),
        0.5 * (_dot(R[0], D[2]) - _dot(R[2], D[0])),
        0.5 * (_dot(R[1], D[0]) - _dot(R[0], D[1])),
    )


def reference_rates(ref: Ref, p: Table1) -> tuple[tuple[Vec, Vec, Vec], Vec, Vec]:
    """The reference's own attitude R_ff (columns), W_d and W_d_dot [rad/s, rad/s^2] in R_ff's
    body frame, by differential flatness (module docstring, feed-forward form)."""
    rx, ry, rz, (psi, psi1, psi2) = ref
    kx, ky, kz = p.k1 / p.m, p.k2 / p.m, p.k3 / p.m
    a = (rx[2] + kx * rx[1], ry[2] + ky * ry[1], rz[2] + kz * rz[1] + p.g)
    a1 = (rx[3] + kx * rx[2], ry[3] + ky * ry[2], rz[3] + kz * rz[2])
    a2 = (rx[4] + kx * rx[3], ry[4] + ky * ry[3], rz[4] + kz * rz[3])
    b3 = unit_jet(a, a1, a2)
    c, s = cos(psi), sin(psi)
    c2 = ((-s, c, 0.0), (-c * psi1, -s * psi1, 0.0),
          (s * psi1 * psi1 - c * psi2, -c * psi1 * psi1 - s * psi2, 0.0))  # fmt: skip
    q = _cross_jet(c2, b3)
    b1 = unit_jet(q[0], q[1], q[2])
    b2 = _cross_jet(b3, b1)
    R, R1, R2 = (b1[0], b2[0], b3[0]), (b1[1], b2[1], b3[1]), (b1[2], b2[2], b3[2])
    # W^ = R^T R', so W = (r3.r2', r1.r3', r2.r1'); W_dot = (R^T R'' - W^2)^vee, and R^T R'' =
    # W_dot^ + W^2 with W^2 symmetric: its antisymmetric part's vee is W_dot.
    W = (_dot(R[2], R1[1]), _dot(R[0], R1[2]), _dot(R[1], R1[0]))
    W1 = (
        0.5 * (_dot(R[2], R2[1]) - _dot(R[1], R2[2])),
        0.5 * (_dot(R[0], R2[2]) - _dot(R[2], R2[0])),
        0.5 * (_dot(R[1], R2[0]) - _dot(R[0], R2[1])),
    )
    return R, W, W1


def rotation(phi: float, theta: float, psi: float) -> tuple[Vec, Vec, Vec]:
    """R = Rz(psi) Ry(theta) Rx(phi) by its columns (body x, y, z in the world frame)."""
    cf, sf, ct, st, cp, sp = cos(phi), sin(phi), cos(theta), sin(theta), cos(psi), sin(psi)
    return ((ct * cp, ct * sp, -st),
            (sf * st * cp - cf * sp, sf * st * sp + cf * cp, sf * ct),
            (cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct))  # fmt: skip


def body_rates(phi: float, theta: float, rates: Vec) -> Vec:
    """W = T(eta) eta_dot: the body rates of Z-Y-X Euler-angle rates."""
    cf, sf, ct, st = cos(phi), sin(phi), cos(theta), sin(theta)
    p1, t1, s1 = rates
    return (p1 - st * s1, cf * t1 + sf * ct * s1, -sf * t1 + cf * ct * s1)


def euler_accelerations(phi: float, theta: float, rates: Vec, alpha: Vec) -> Vec:
    """eta_ddot = T^-1 (alpha - T_dot eta_dot): the Euler-angle accelerations that give body
    angular acceleration alpha (cos theta floored at 0.05: T is singular at theta = +-90 deg)."""
    cf, sf, ct, st = cos(phi), sin(phi), cos(theta), sin(theta)
    p1, t1, s1 = rates
    b1 = alpha[0] + s1 * t1 * ct
    b2 = alpha[1] - (-t1 * p1 * sf - s1 * t1 * st * sf + s1 * p1 * ct * cf)
    b3 = alpha[2] - (-t1 * p1 * cf - s1 * t1 * st * cf - s1 * p1 * ct * sf)
    s2 = (sf * b2 + cf * b3) / max(ct, 0.05)
    return (b1 + st * s2, cf * b2 - sf * b3, s2)


def moments_of(s: tuple[float, ...], eta2: Vec, p: Table1) -> Vec:
    """(U2 [N], U3 [N], U4 [N m]) for Euler-angle accelerations eta2: Eq. 1's rotational rows
    solved for the inputs, their coupling and drag cancelled (the gyroscopic term left)."""
    phi1, theta1, psi1 = s[9], s[10], s[11]
    l = p.l
    U2 = (p.Ix * eta2[0] - theta1 * psi1 * (p.Iy - p.Iz) + l * p.k4 * phi1) / l
    U3 = (p.Iy * eta2[1] - phi1 * psi1 * (p.Iz - p.Ix) + l * p.k5 * theta1) / l
    U4 = (p.Iz * eta2[2] - phi1 * theta1 * (p.Ix - p.Iy) + l * p.k6 * psi1) / p.C
    return U2, U3, U4


def attitude_law(s: tuple[float, ...], Rd: tuple[Vec, Vec, Vec], Wd: Vec, Wd1: Vec,
                 p: Table1, k: GeometricGains) -> tuple[float, float, float, float]:  # fmt: skip
    """CDC Eqs. 8, 10, 11, 16 realised on Eq. 1: (U2 [N], U3 [N], U4 [N m], Psi) for the
    attitude R_d with rates W_d and W_d_dot given in R_d's frame."""
    phi, theta, psi = s[3], s[4], s[5]
    rates = (s[9], s[10], s[11])
    R = rotation(phi, theta, psi)
    W = body_rates(phi, theta, rates)
    e_R = _vee_of(Rd, R)  # (R_d^T R - R^T R_d)^vee / 2
    # R^T R_d v for v in R_d's frame: R_d v in the world, then its body components.
    Rd_Wd = _add(_add(_mul(Wd[0], Rd[0]), _mul(Wd[1], Rd[1])), _mul(Wd[2], Rd[2]))
    Rd_Wd1 = _add(_add(_mul(Wd1[0], Rd[0]), _mul(Wd1[1], Rd[1])), _mul(Wd1[2], Rd[2]))
    wd = (_dot(R[0], Rd_Wd), _dot(R[1], Rd_Wd), _dot(R[2], Rd_Wd))
    wd1 = (_dot(R[0], Rd_Wd1), _dot(R[1], Rd_Wd1), _dot(R[2], Rd_Wd1))
    e_W = _sub(W, wd)
    kR = (k.att_wn**2, k.att_wn**2, k.yaw_wn**2)
    kW = (2.0 * k.att_zeta * k.att_wn, 2.0 * k.att_zeta * k.att_wn, 2.0 * k.yaw_zeta * k.yaw_wn)
    ff = _sub(_cross(W, wd), wd1)
    alpha = (-kR[0] * e_R[0] - kW[0] * e_W[0] - ff[0], -kR[1] * e_R[1] - kW[1] * e_W[1] - ff[1],
             -kR[2] * e_R[2] - kW[2] * e_W[2] - ff[2])  # fmt: skip
    U2, U3, U4 = moments_of(s, euler_accelerations(phi, theta, rates, alpha), p)
    Psi = 0.5 * (3.0 - _dot(Rd[0], R[0]) - _dot(Rd[1], R[1]) - _dot(Rd[2], R[2]))
    return U2, U3, U4, Psi


class GeometricOutput(NamedTuple):
    """One control period: the inputs, the attitude asked (Z-Y-X angles of R_d) and the
    errors a monitor plots: Psi (CDC Eq. 8) and |e_x| [m]."""

    U1: float
    U2: float
    U3: float
    U4: float
    phi_d: float
    theta_d: float
    psi_d: float
    Psi: float
    ex: float


def geometric_step(s: tuple[float, ...], ref: Ref, p: Table1, k: GeometricGains
                   ) -> GeometricOutput:  # fmt: skip
    """One control period of the geometric law (module docstring). Stateless; p is the
    controller's nominal model."""
    x, y, z, phi, theta, psi, vx, vy, vz = s[:9]
    rx, ry, rz = ref.x, ref.y, ref.z
    ex, ey, ez = x - rx[0], y - ry[0], z - rz[0]
    kp_xy, kp_z = k.pos_wn_xy**2, k.pos_wn_z**2
    kv_xy, kv_z = 2.0 * k.pos_zeta_xy * k.pos_wn_xy, 2.0 * k.pos_zeta_z * k.pos_wn_z
    fb = (-kp_xy * ex - kv_xy * (vx - rx[1]), -kp_xy * ey - kv_xy * (vy - ry[1]),
          -kp_z * ez - kv_z * (vz - rz[1]))  # fmt: skip
    n = sqrt(_dot(fb, fb))
    if n > k.a_max:
        fb = _mul(k.a_max / n, fb)
    a_x = fb[0] + rx[2] + p.k1 / p.m * vx
    a_y = fb[1] + ry[2] + p.k2 / p.m * vy
    a_z = max(fb[2] + rz[2] + p.k3 / p.m * vz + p.g, k.a_z_min)
    a_x, a_y = limit_tilt(a_x, a_y, a_z, radians(k.tilt_max_deg))
    A = (p.m * a_x, p.m * a_y, p.m * a_z)
    b3 = _mul(1.0 / sqrt(_dot(A, A)), A)
    Rd = frame_of(b3, ref.psi[0])
    R_ff, Wd, Wd1 = reference_rates(ref, p)
    # W_d is the reference's body rate; expressed in R_d's frame it is R_d^T R_ff W_d.
    Wd_w = _add(_add(_mul(Wd[0], R_ff[0]), _mul(Wd[1], R_ff[1])), _mul(Wd[2], R_ff[2]))
    Wd1_w = _add(_add(_mul(Wd1[0], R_ff[0]), _mul(Wd1[1], R_ff[1])), _mul(Wd1[2], R_ff[2]))
    Wd = (_dot(Rd[0], Wd_w), _dot(Rd[1], Wd_w), _dot(Rd[2], Wd_w))
    Wd1 = (_dot(Rd[0], Wd1_w), _dot(Rd[1], Wd1_w), _dot(Rd[2], Wd1_w))
    R = rotation(phi, theta, psi)
    f = _dot(A, R[2])  # CDC Eq. 15: A projected on the present thrust axis
    U2, U3, U4, Psi = attitude_law(s, Rd, Wd, Wd1, p, k)
    b1, b2, b3 = Rd  # R_d's Z-Y-X angles
    phi_d = atan2(b2[2], b3[2])
    theta_d = -asin(max(-1.0, min(1.0, b1[2])))
    psi_d = atan2(b1[1], b1[0])
    return GeometricOutput(f, U2, U3, U4, phi_d, theta_d, psi_d, Psi,
                           sqrt(ex * ex + ey * ey + ez * ez))  # fmt: skip


def euler_attitude(phi_d: tuple[float, ...], theta_d: tuple[float, ...], psi_d: tuple[float, ...]
                   ) -> tuple[tuple[Vec, Vec, Vec], Vec, Vec]:  # fmt: skip
    """R_d, W_d and W_d_dot (in R_d's frame) of Euler-angle references (angle, rate,
    acceleration): an attitude setpoint for attitude_law."""
    rates = (phi_d[1], theta_d[1], psi_d[1])
    acc = (phi_d[2], theta_d[2], psi_d[2])
    Rd = rotation(phi_d[0], theta_d[0], psi_d[0])
    Wd = body_rates(phi_d[0], theta_d[0], rates)
    # W_dot = T eta_ddot + T_dot eta_dot: euler_accelerations inverted, by its linearity in
    # alpha (eta_ddot(alpha) = T^-1 alpha + eta_ddot(0)).
    zero = euler_accelerations(phi_d[0], theta_d[0], rates, (0.0, 0.0, 0.0))
    Wd1 = body_rates(phi_d[0], theta_d[0], _sub(acc, zero))
    return Rd, Wd, Wd1
