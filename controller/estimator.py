"""A sensor-based state estimate from HIL_SENSOR and HIL_GPS: a complementary filter. Pure.

The second state source of the controller (the first is ground truth). Frames as on the wire:
NED, body FRD, attitude the unit quaternion q (w, x, y, z) of body FRD to NED.

Attitude: the gyro integrated exactly for a rate held over the step (q <- q exp(omega dt / 2)),
corrected toward the accelerometer's specific force and the magnetometer's field as in Mahony's
explicit complementary filter (Mahony, Hamel and Pflimlin, IEEE TAC 53(5), 2008, without the
bias integrator): omega_c = omega + k_acc (f_m x f_p) + k_mag (m_m x m_p), unit vectors
measured (m) and predicted (p) in the body. The accelerometer measures gravity only when the
vehicle does not accelerate; the prediction therefore uses the kinematic acceleration the GPS
velocity shows (differences between fixes), f_p = R^T (a_gps - g), as DCM filters do.
Position and velocity: the specific force rotated to NED plus gravity, integrated each step;
pulled toward the barometer's altitude each step and toward the GPS fix at each fix, with
first-order blends 1 - exp(-k dt).
Units: SI; gains in 1/s.
"""

from __future__ import annotations

from math import cos, exp, sin, sqrt
from typing import NamedTuple

from quadlink.common.frames import (
    Quat,
    Vec3,
    euler_from_quaternion,
    from_wire,
    quaternion_from_euler,
    rotate_to_body,
    rotate_to_world,
)


class EstimatorGains(NamedTuple):
    """Blend rates of the complementary filter [1/s]."""

    k_acc: float = 0.3
    k_mag: float = 0.5
    k_baro: float = 2.0
    k_gps_pos: float = 2.0
    k_gps_vel: float = 4.0


class Estimate(NamedTuple):
    """The filter's state."""

    q: Quat  # body FRD -> NED
    p_ned: Vec3  # m
    v_ned: Vec3  # m/s
    omega_frd: Vec3  # rad/s, the last gyro reading (the laws need body rates)
    a_gps: Vec3 = (0.0, 0.0, 0.0)  # m/s^2, NED acceleration from the GPS velocity
    v_gps: Vec3 | None = None  # the last fix's velocity


def _cross(a: Vec3, b: Vec3) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _unit(v: Vec3) -> tuple[Vec3, float]:
    n = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return ((v[0] / n, v[1] / n, v[2] / n) if n > 0.0 else (0.0, 0.0, 0.0)), n


def _integrate(q: Quat, w: Vec3, dt: float) -> Quat:
    """q exp(w dt / 2): the attitude after a body rate w held for dt (exact for w constant)."""
    a, b, c = w[0] * dt, w[1] * dt, w[2] * dt
    angle = sqrt(a * a + b * b + c * c)
    if angle < 1e-12:
        dq = (1.0, 0.5 * a, 0.5 * b, 0.5 * c)
    else:
        s = sin(angle / 2) / angle
        dq = (cos(angle / 2), a * s, b * s, c * s)
    w0, x0, y0, z0 = q
    w1, x1, y1, z1 = dq
    r = (
        w0 * w1 - x0 * x1 - y0 * y1 - z0 * z1,
        w0 * x1 + x0 * w1 + y0 * z1 - z0 * y1,
        w0 * y1 - x0 * z1 + y0 * w1 + z0 * x1,
        w0 * z1 + x0 * y1 - y0 * x1 + z0 * w1,
    )
    n = sqrt(sum(c * c for c in r))
    return (r[0] / n, r[1] / n, r[2] / n, r[3] / n)


def estimator_init(f_frd: Vec3, m_frd: Vec3, p_ned: Vec3, v_ned: Vec3, field_ned: Vec3
                   ) -> Estimate:  # fmt: skip
    """Level from the accelerometer (at rest it reads -g along body "down"), heading from the
    magnetometer's horizontal part against the known field, position and velocity from GPS."""
    from math import atan2

    fx, fy, fz = f_frd
    roll = atan2(-fy, -fz)
    pitch = atan2(fx, sqrt(fy * fy + fz * fz))
    # The field levelled (rotated by roll and pitch only) gives the heading against the reference.
    mx, my, mz = rotate_to_world(m_frd, roll, pitch, 0.0)
    yaw = atan2(-my, mx) + atan2(field_ned[1], field_ned[0])
    return Estimate(quaternion_from_euler(roll, pitch, yaw), p_ned, v_ned, (0.0, 0.0, 0.0))


def estimator_predict(e: Estimate, f_frd: Vec3, omega_frd: Vec3, m_frd: Vec3, baro_alt_m: float,
                      home_alt_m: float, field_ned: Vec3, g: float, dt: float,
                      k: EstimatorGains) -> Estimate:  # fmt: skip
    """One HIL_SENSOR step of dt [s]: attitude, then velocity and position, then baro."""
    roll, pitch, yaw = euler_from_quaternion(e.q)
    f_unit, _ = _unit(f_frd)
    a = e.a_gps
    f_pred, _ = _unit(rotate_to_body((a[0], a[1], a[2] - g), roll, pitch, yaw))
    e_acc = _cross(f_unit, f_pred)
    m_unit, _ = _unit(m_frd)
    m_pred, _ = _unit(rotate_to_body(field_ned, roll, pitch, yaw))
    e_mag = _cross(m_unit, m_pred)
    ka, km = k.k_acc, k.k_mag
    w = (omega_frd[0] + ka * e_acc[0] + km * e_mag[0],
         omega_frd[1] + ka * e_acc[1] + km * e_mag[1],
         omega_frd[2] + ka * e_acc[2] + km * e_mag[2])  # fmt: skip
    q = _integrate(e.q, w, dt)
    # Specific force to NED, plus gravity (NED down is +z): the kinematic acceleration.
    f_ned = rotate_to_world(f_frd, *euler_from_quaternion(q))
    a = (f_ned[0], f_ned[1], f_ned[2] + g)
    v = (e.v_ned[0] + a[0] * dt, e.v_ned[1] + a[1] * dt, e.v_ned[2] + a[2] * dt)
    p = [e.p_ned[i] + e.v_ned[i] * dt + 0.5 * a[i] * dt * dt for i in range(3)]
    z_baro = home_alt_m - baro_alt_m  # NED down
    p[2] += (1.0 - exp(-k.k_baro * dt)) * (z_baro - p[2])
    return e._replace(q=q, p_ned=(p[0], p[1], p[2]), v_ned=v, omega_frd=omega_frd)


def estimator_gps(e: Estimate, p_gps: Vec3, v_gps: Vec3, dt_gps: float, k: EstimatorGains
                  ) -> Estimate:  # fmt: skip
    """A GPS fix (NED position and velocity), dt_gps [s] after the previous one."""
    ap = 1.0 - exp(-k.k_gps_pos * dt_gps)
    av = 1.0 - exp(-k.k_gps_vel * dt_gps)
    p = tuple(pi + ap * (gi - pi) for pi, gi in zip(e.p_ned, p_gps, strict=True))
    v = tuple(vi + av * (gi - vi) for vi, gi in zip(e.v_ned, v_gps, strict=True))
    a_gps = e.a_gps
    if e.v_gps is not None:
        a_gps = tuple((g1 - g0) / dt_gps for g0, g1 in zip(e.v_gps, v_gps, strict=True))
    return e._replace(p_ned=p, v_ned=v, a_gps=a_gps, v_gps=v_gps)


def estimated_state(e: Estimate) -> tuple[float, ...]:
    """The paper-frame state (sitl.dynamics.State order) of the estimate."""
    return from_wire(e.p_ned, e.v_ned, e.q, e.omega_frd)
