"""Cascaded PID baseline for the paper's comparison, in PX4's multicopter structure. Pure.

The paper compares with a PID (Bayisa and Li, 2019) whose gains it does not give. This baseline
follows PX4's mc_pos_control / mc_att_control cascade, with PX4's default gains where the
structure matches (parameter names in brackets):
    v_sp = r_dot + kp_pos (r - p), |v_sp,xy| <= vel_max_xy, -vel_max_down <= v_sp,z <= vel_max_up
    a = r_ddot + kp_vel (v_sp - v) + ki_vel integral(v_sp - v)     (MPC_XY_VEL_P_ACC, _I_ACC)
    a_z gains g; (a_x, a_y, a_z) -> (phi_d, theta_d) by the same inversion as the hybrid
    controller (paper-notes 7); U1 = m a_z / (cos phi cos theta)
    U2 = Ix/l k_rate (k_att (phi_d - phi) - phi_dot), U3 likewise     (MC_ROLL_P, rate loop)
    U4 = Iz/C k_rate_yaw (k_yaw wrap(psi_d - psi) - psi_dot)          (MC_YAW_P)
No model cancellation (no drag, gyroscopic or coupling terms): that is the difference from the
hybrid laws. Each velocity integral is clamped to +-integral_limit / ki_vel (anti-windup).
"""

from __future__ import annotations

from math import radians, sqrt
from typing import NamedTuple

from quadlink.controller.laws import attitude_from_acceleration, limit_tilt, thrust, wrap_pi
from quadlink.controller.params import PidGains
from quadlink.controller.references import Ref
from quadlink.sitl.params import Table1


class PidState(NamedTuple):
    """Velocity-error integrals [m/s * s = m]."""

    ix: float = 0.0
    iy: float = 0.0
    iz: float = 0.0


class PidOutput(NamedTuple):
    """One control period's inputs and the attitude references."""

    U1: float
    U2: float
    U3: float
    U4: float
    a_x: float
    a_y: float
    a_z: float
    phi_d: float
    theta_d: float
    psi_d: float


def _clamp(v: float, limit: float) -> float:
    return min(limit, max(-limit, v))


def pid_attitude(s: tuple[float, ...], phi_d: tuple[float, float], theta_d: tuple[float, float],
                 psi_d: tuple[float, float], p: Table1, k: PidGains
                 ) -> tuple[float, float, float]:  # fmt: skip
    """The attitude loops: attitude P -> rate setpoint (plus the rate asked), rate P ->
    angular acceleration -> U2, U3 [N], U4 [N m]. Each reference is (angle, rate)."""
    phi, theta, psi, phi_dot, theta_dot, psi_dot = s[3], s[4], s[5], s[9], s[10], s[11]
    U2 = p.Ix / p.l * k.k_rate * (k.k_att * (phi_d[0] - phi) + phi_d[1] - phi_dot)
    U3 = p.Iy / p.l * k.k_rate * (k.k_att * (theta_d[0] - theta) + theta_d[1] - theta_dot)
    U4 = p.Iz / p.C * k.k_rate_yaw * (k.k_yaw * wrap_pi(psi_d[0] - psi) + psi_d[1] - psi_dot)
    return U2, U3, U4


def pid_step(
    s: tuple[float, ...], ref: Ref, c: PidState, dt: float, p: Table1, k: PidGains
) -> tuple[PidOutput, PidState]:
    """One control period of the cascaded PID. Pure."""
    x, y, z, phi, theta, psi, x_dot, y_dot, z_dot, phi_dot, theta_dot, psi_dot = s
    rx, ry, rz, rpsi = ref
    # Position P -> velocity setpoint, limited as PX4 limits it.
    vx = rx[1] + k.kp_pos_xy * (rx[0] - x)
    vy = ry[1] + k.kp_pos_xy * (ry[0] - y)
    vz = rz[1] + k.kp_pos_z * (rz[0] - z)
    v_xy = sqrt(vx * vx + vy * vy)  # not hypot: CPython's and the C library's differ (laws)
    if v_xy > k.vel_max_xy:
        vx, vy = vx * k.vel_max_xy / v_xy, vy * k.vel_max_xy / v_xy
    vz = min(k.vel_max_up, max(-k.vel_max_down, vz))
    # Velocity PI -> acceleration.
    ex, ey, ez = vx - x_dot, vy - y_dot, vz - z_dot
    a_x = rx[2] + k.kp_vel_xy * ex + k.ki_vel_xy * c.ix
    a_y = ry[2] + k.kp_vel_xy * ey + k.ki_vel_xy * c.iy
    a_z = p.g + rz[2] + k.kp_vel_z * ez + k.ki_vel_z * c.iz
    a_z = max(a_z, k.a_z_min)
    tilt_max = radians(k.tilt_max_deg)
    a_x, a_y = limit_tilt(a_x, a_y, a_z, tilt_max)
    phi_d, theta_d = attitude_from_acceleration(a_x, a_y, a_z, psi)
    U1 = thrust(a_z, phi, theta, p.m, tilt_max)
    U2, U3, U4 = pid_attitude(s, (phi_d, 0.0), (theta_d, 0.0), (rpsi[0], 0.0), p, k)
    lim_xy = k.integral_limit / k.ki_vel_xy if k.ki_vel_xy > 0.0 else 0.0
    lim_z = k.integral_limit / k.ki_vel_z if k.ki_vel_z > 0.0 else 0.0
    c_next = PidState(
        _clamp(c.ix + ex * dt, lim_xy),
        _clamp(c.iy + ey * dt, lim_xy),
        _clamp(c.iz + ez * dt, lim_z),
    )
    return PidOutput(U1, U2, U3, U4, a_x, a_y, a_z, phi_d, theta_d, rpsi[0]), c_next
