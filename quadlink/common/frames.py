"""Frames: the paper's frame (inside the plant) and MAVLink's NED / FRD and geodetic (on the wire).
Pure; the only place where frames are converted.

Paper frame (sitl.dynamics): inertial x, y, z with z up, read as ENU (x east, y north, z up, the
ROS REP 103 convention); body axes x forward, y left, z up (FLU); Z-Y-X Euler angles (phi,
theta, psi), so R = Rz(psi) Ry(theta) Rx(phi) maps body to inertial and its third column is the
thrust direction of Eq. 1. MAVLink: local NED (north, east, down), body FRD (forward, right, down).

    NED from ENU: (n, e, d) = (y, x, -z)          FRD from FLU: (x, -y, -z)
    Euler angles: roll_frd = phi, pitch_frd = -theta, yaw_ned = pi/2 - psi
So a positive roll (phi > 0: the left side up) rolls right in FRD, a positive pitch (theta > 0:
the nose down in the paper's frame, it accelerates +x) is a negative FRD pitch, and psi = 0 faces
east (yaw 90 deg in NED). Body rates (Euler-angle rates to p, q, r) follow the ZYX kinematics.
Geodetic position from a home point with the small-area (equirectangular) projection on a
sphere of radius R_EARTH: exact at home, about 6 cm off at 1.4 km, 0.5 m at 4 km, and 0.1 %
from WGS-84's local scale; simulator and controller use the same map, so they agree exactly.
"""

from __future__ import annotations

from math import asin, atan2, cos, degrees, pi, radians, sin, sqrt
from typing import NamedTuple

R_EARTH = 6378137.0  # m, WGS-84 equatorial radius

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]  # (w, x, y, z)


def enu_to_ned(v: Vec3) -> Vec3:
    """A vector in ENU to NED."""
    return (v[1], v[0], -v[2])


def ned_to_enu(v: Vec3) -> Vec3:
    """A vector in NED to ENU (the map is its own inverse)."""
    return (v[1], v[0], -v[2])


def flu_to_frd(v: Vec3) -> Vec3:
    """A body vector in FLU to FRD (its own inverse)."""
    return (v[0], -v[1], -v[2])


def euler_to_frd_ned(phi: float, theta: float, psi: float) -> Vec3:
    """(roll, pitch, yaw) of body FRD in NED from the paper's (phi, theta, psi) [rad]."""
    yaw = pi / 2 - psi
    return (phi, -theta, atan2(sin(yaw), cos(yaw)))


def euler_from_frd_ned(roll: float, pitch: float, yaw: float) -> Vec3:
    """The paper's (phi, theta, psi) from (roll, pitch, yaw) of body FRD in NED [rad]."""
    psi = pi / 2 - yaw
    return (roll, -pitch, atan2(sin(psi), cos(psi)))


def quaternion_from_euler(roll: float, pitch: float, yaw: float) -> Quat:
    """(w, x, y, z) of the Z-Y-X rotation R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = cos(roll / 2), sin(roll / 2)
    cp, sp = cos(pitch / 2), sin(pitch / 2)
    cy, sy = cos(yaw / 2), sin(yaw / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def euler_from_quaternion(q: Quat) -> Vec3:
    """(roll, pitch, yaw) [rad] of a unit quaternion (w, x, y, z), Z-Y-X."""
    w, x, y, z = q
    roll = atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def rotate_to_body(v: Vec3, roll: float, pitch: float, yaw: float) -> Vec3:
    """R^T v: a world vector in the body axes of the Z-Y-X attitude (roll, pitch, yaw)."""
    cr, sr, cp, sp, cy, sy = cos(roll), sin(roll), cos(pitch), sin(pitch), cos(yaw), sin(yaw)
    x, y, z = v
    # Rows of R^T are the columns of R = Rz Ry Rx.
    return (
        cp * cy * x + cp * sy * y - sp * z,
        (sr * sp * cy - cr * sy) * x + (sr * sp * sy + cr * cy) * y + sr * cp * z,
        (cr * sp * cy + sr * sy) * x + (cr * sp * sy - sr * cy) * y + cr * cp * z,
    )


def rotate_to_world(v: Vec3, roll: float, pitch: float, yaw: float) -> Vec3:
    """R v: a body vector in world axes for the Z-Y-X attitude (roll, pitch, yaw)."""
    cr, sr, cp, sp, cy, sy = cos(roll), sin(roll), cos(pitch), sin(pitch), cos(yaw), sin(yaw)
    x, y, z = v
    return (
        cp * cy * x + (sr * sp * cy - cr * sy) * y + (cr * sp * cy + sr * sy) * z,
        cp * sy * x + (sr * sp * sy + cr * cy) * y + (cr * sp * sy - sr * cy) * z,
        -sp * x + sr * cp * y + cr * cp * z,
    )


def body_rates(phi: float, theta: float, phi_dot: float, theta_dot: float, psi_dot: float) -> Vec3:
    """Body rates (p, q, r) in FLU [rad/s] from Z-Y-X Euler-angle rates."""
    return (
        phi_dot - psi_dot * sin(theta),
        theta_dot * cos(phi) + psi_dot * sin(phi) * cos(theta),
        -theta_dot * sin(phi) + psi_dot * cos(phi) * cos(theta),
    )


def euler_rates(phi: float, theta: float, p: float, q: float, r: float) -> Vec3:
    """Z-Y-X Euler-angle rates from body rates (p, q, r) in FLU [rad/s] (cos theta != 0)."""
    s = q * sin(phi) + r * cos(phi)
    return (p + s * sin(theta) / cos(theta), q * cos(phi) - r * sin(phi), s / cos(theta))


class Home(NamedTuple):
    """Geodetic origin of the local frame: latitude, longitude [deg], altitude AMSL [m]."""

    lat_deg: float = 47.397742  # PX4 SITL's default home (Zurich)
    lon_deg: float = 8.545594
    alt_m: float = 488.0


def ned_to_geodetic(p_ned: Vec3, home: Home) -> Vec3:
    """(lat [deg], lon [deg], alt AMSL [m]) of a local NED position, small-area projection."""
    n, e, d = p_ned
    lat = home.lat_deg + degrees(n / R_EARTH)
    lon = home.lon_deg + degrees(e / (R_EARTH * cos(radians(home.lat_deg))))
    return lat, lon, home.alt_m - d


def geodetic_to_ned(lat: float, lon: float, alt: float, home: Home) -> Vec3:
    """Inverse of ned_to_geodetic."""
    n = radians(lat - home.lat_deg) * R_EARTH
    e = radians(lon - home.lon_deg) * R_EARTH * cos(radians(home.lat_deg))
    return n, e, home.alt_m - alt


class WireState(NamedTuple):
    """The plant state in MAVLink's frames (SI units): what the codec encodes."""

    p_ned: Vec3  # m
    v_ned: Vec3  # m/s
    a_ned: Vec3  # m/s^2, kinematic acceleration
    q_frd_to_ned: Quat  # (w, x, y, z)
    euler_frd_ned: Vec3  # roll, pitch, yaw [rad]
    omega_frd: Vec3  # rad/s
    specific_force_frd: Vec3  # m/s^2, what an accelerometer reads: R^T (a - g)


class Readings(NamedTuple):
    """What the IMU, magnetometer and barometer read at one instant (HIL_SENSOR's content)."""

    specific_force_frd: Vec3  # m/s^2
    omega_frd: Vec3  # rad/s
    mag_frd_gauss: Vec3  # gauss
    abs_pressure_hpa: float
    pressure_alt_m: float  # m AMSL
    temperature_c: float


def to_wire(s: tuple[float, ...], accel_enu: Vec3, g: float) -> WireState:
    """Paper-frame state s (sitl.dynamics.State order) and its acceleration to the wire frames."""
    x, y, z, phi, theta, psi, x_dot, y_dot, z_dot, phi_dot, theta_dot, psi_dot = s
    roll, pitch, yaw = euler_to_frd_ned(phi, theta, psi)
    a_ned = enu_to_ned(accel_enu)
    # Specific force: a - g_vec, with g_vec = (0, 0, +g) in NED.
    f_ned = (a_ned[0], a_ned[1], a_ned[2] - g)
    return WireState(
        p_ned=enu_to_ned((x, y, z)),
        v_ned=enu_to_ned((x_dot, y_dot, z_dot)),
        a_ned=a_ned,
        q_frd_to_ned=quaternion_from_euler(roll, pitch, yaw),
        euler_frd_ned=(roll, pitch, yaw),
        omega_frd=flu_to_frd(body_rates(phi, theta, phi_dot, theta_dot, psi_dot)),
        specific_force_frd=rotate_to_body(f_ned, roll, pitch, yaw),
    )


def from_wire(p_ned: Vec3, v_ned: Vec3, q_frd_to_ned: Quat, omega_frd: Vec3) -> tuple[float, ...]:
    """The paper-frame state (sitl.dynamics.State order) from wire-frame position, velocity,
    attitude and body rates: what a controller reconstructs from HIL_STATE_QUATERNION or
    ODOMETRY."""
    x, y, z = ned_to_enu(p_ned)
    x_dot, y_dot, z_dot = ned_to_enu(v_ned)
    qw, qx, qy, qz = q_frd_to_ned
    n = sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    roll, pitch, yaw = euler_from_quaternion((qw / n, qx / n, qy / n, qz / n))
    phi, theta, psi = euler_from_frd_ned(roll, pitch, yaw)
    p, q, r = flu_to_frd(omega_frd)  # FRD -> FLU is the same map
    phi_dot, theta_dot, psi_dot = euler_rates(phi, theta, p, q, r)
    return (x, y, z, phi, theta, psi, x_dot, y_dot, z_dot, phi_dot, theta_dot, psi_dot)
