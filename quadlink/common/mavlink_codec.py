"""MAVLink message fields from wire-frame state, in each message's own units, and back. Pure.

Field lists and units from MAVLink common.xml; where PX4 reads a field differently from the
spec, PX4 wins (it is the peer the simulator must satisfy) and the docstring says so. This module
never imports pymavlink: the shells (sitl.server, controller.hil, controller.vehicle) hand these
dicts to it.

Units on the wire: degE7 (lat, lon), mm (alt), cm/s (HIL velocities), hPa (pressure), gauss
(magnetic field), cdeg (course), cm (GPS accuracy, as PX4 reads eph/epv).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from math import atan2, degrees, hypot, isfinite
from typing import Any, NamedTuple

from quadlink.common import mavlink_enums as mav
from quadlink.common.frames import (
    Home,
    Readings,
    WireState,
    euler_from_quaternion,
    from_wire,
    geodetic_to_ned,
    ned_to_geodetic,
    rotate_to_body,
    rotate_to_world,
)

INT16_MAX = 32767
G0 = 9.80665  # m/s^2 per g: SCALED_IMU's mG (standard gravity, as MAVLink means it)
UINT16_MAX = 65535

# HIL_SENSOR.fields_updated groups (common.xml HIL_SENSOR_UPDATED_FLAGS). PX4 takes a group only
# if every bit of it is set (SimulatorMavlink::update_sensors).
ACCEL = 0x7
GYRO = 0x38
MAG = 0x1C0
BARO = 0x1A00  # abs_pressure (bit 9), pressure_alt (bit 11), temperature (bit 12)
DIFF_PRESSURE = 0x400
RESET = 1 << 31

HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP = mav.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP
MAV_MODE_FLAG_SAFETY_ARMED = mav.MAV_MODE_FLAG_SAFETY_ARMED

# DEBUG_FLOAT_ARRAY "QL_LAWS" (array_id 1): the laws' internals, for plots (paper Figs. 10-11).
# With them the state and reference they acted on (the paper's frame), all of one sim instant
# (time_usec), so a record rebuilds the paper's figures without pairing wall-time streams.
DEBUG_FIELDS = ("sigma1", "sigma2", "sigma3", "xi1", "xi2", "U1", "U2", "U3", "U4", "phi_d",
                "theta_d", "psi_d", "w1", "w2", "w3", "w4", "x", "y", "z", "phi", "theta", "psi",
                "x_d", "y_d", "z_d", "psi_d")  # fmt: skip


def ql_laws_fields(data: Sequence[float], time_usec: int, named: Mapping[str, tuple[int, float]]
                   ) -> dict[str, float]:  # fmt: skip
    """QL_LAWS's data by DEBUG_FIELDS; when the vehicle names its law's internals
    (NAMED_VALUE_FLOAT; `named`: each name's latest (time_boot_ms, value)), those of its
    instant in place of the first five slots."""
    fields = dict(zip(DEBUG_FIELDS, data, strict=False))
    if not named:  # a vehicle that names nothing: the hybrid laws' slots
        return fields
    ms = (time_usec // 1000) & 0xFFFFFFFF
    own = {k: v for k, (t_ms, v) in named.items() if t_ms == ms}
    return {**own, **{k: v for k, v in fields.items() if k not in DEBUG_FIELDS[:5]}}


def clip_int16(v: int) -> tuple[int, bool]:
    """v clipped to int16, and whether it had to be."""
    c = max(-INT16_MAX - 1, min(INT16_MAX, v))
    return c, c != v


def hil_sensor(t_us: int, r: Readings, reset: bool = False) -> dict[str, Any]:
    """HIL_SENSOR (#107): specific force [m/s^2] and body rates [rad/s] in FRD, magnetic field
    [gauss] in FRD, barometer [hPa, m, degC]; id 0 (the instance PX4's lockstep clock follows)."""
    flags = ACCEL | GYRO | MAG | BARO | (RESET if reset else 0)
    f, o, mag_frd_gauss = r.specific_force_frd, r.omega_frd, r.mag_frd_gauss
    abs_pressure_hpa, pressure_alt_m, temperature_c = (
        r.abs_pressure_hpa, r.pressure_alt_m, r.temperature_c)  # fmt: skip
    return dict(
        time_usec=t_us, xacc=f[0], yacc=f[1], zacc=f[2], xgyro=o[0], ygyro=o[1], zgyro=o[2],
        xmag=mag_frd_gauss[0], ymag=mag_frd_gauss[1], zmag=mag_frd_gauss[2],
        abs_pressure=abs_pressure_hpa, diff_pressure=0.0, pressure_alt=pressure_alt_m,
        temperature=temperature_c, fields_updated=flags, id=0,
    )  # fmt: skip


def hil_gps(
    t_us: int,
    w: WireState,
    home: Home,
    eph_m: float = 0.3,
    epv_m: float = 0.4,
    satellites: int = 10,
    p_ned: tuple[float, float, float] | None = None,
    v_ned: tuple[float, float, float] | None = None,
) -> tuple[dict[str, Any], int]:
    """HIL_GPS (#113) with a 3D fix; returns (fields, number of int16 velocity clips).

    eph/epv carry the accuracy in cm, as PX4 reads them (the spec calls them DOP x 100) and as
    every simulator sends them. p_ned / v_ned default to the true ones (pass noisy ones to
    model a receiver).
    """
    p = w.p_ned if p_ned is None else p_ned
    v = w.v_ned if v_ned is None else v_ned
    lat, lon, alt = ned_to_geodetic(p, home)
    vn, c1 = clip_int16(round(v[0] * 100))
    ve, c2 = clip_int16(round(v[1] * 100))
    vd, c3 = clip_int16(round(v[2] * 100))
    ground_speed = hypot(v[0], v[1])
    cog = round(degrees(atan2(v[1], v[0])) % 360.0 * 100) % 36000 if ground_speed > 0.05 else (
        UINT16_MAX)  # fmt: skip
    fields = dict(
        time_usec=t_us, fix_type=3, lat=round(lat * 1e7), lon=round(lon * 1e7),
        alt=round(alt * 1e3), eph=min(UINT16_MAX - 1, round(eph_m * 100)),
        epv=min(UINT16_MAX - 1, round(epv_m * 100)),
        vel=min(UINT16_MAX - 1, round(ground_speed * 100)), vn=vn, ve=ve, vd=vd, cog=cog,
        satellites_visible=satellites, id=0, yaw=0,
    )  # fmt: skip
    return fields, int(c1) + int(c2) + int(c3)


def hil_state_quaternion(t_us: int, w: WireState, home: Home) -> tuple[dict[str, Any], int]:
    """HIL_STATE_QUATERNION (#115), ground truth; returns (fields, number of int16 clips).

    xacc/yacc/zacc: the spec says mG; PX4 divides by 1000 and stores m/s^2, and Gazebo classic
    and jMAVSim send NED acceleration in mm/s^2. This sends mm/s^2, as PX4 reads it.
    """
    lat, lon, alt = ned_to_geodetic(w.p_ned, home)
    clips = 0
    ints = []
    for v in (*(round(c * 100) for c in w.v_ned), *(round(c * 1000) for c in w.a_ned)):
        c, clipped = clip_int16(v)
        ints.append(c)
        clips += clipped
    return dict(
        time_usec=t_us, attitude_quaternion=list(w.q_frd_to_ned),
        rollspeed=w.omega_frd[0], pitchspeed=w.omega_frd[1], yawspeed=w.omega_frd[2],
        lat=round(lat * 1e7), lon=round(lon * 1e7), alt=round(alt * 1e3),
        vx=ints[0], vy=ints[1], vz=ints[2], ind_airspeed=0, true_airspeed=0,
        xacc=ints[3], yacc=ints[4], zacc=ints[5],
    ), clips  # fmt: skip


UNKNOWN_COVARIANCE = (float("nan"),) + (0.0,) * 20  # common.xml: NaN first, unknown
MAV_FRAME_LOCAL_NED, MAV_FRAME_BODY_FRD = mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_BODY_FRD
MAV_ESTIMATOR_TYPE_NAIVE = mav.MAV_ESTIMATOR_TYPE_NAIVE


def gps_raw_int(hil_gps: Mapping[str, Any]) -> dict[str, Any]:
    """GPS_RAW_INT (#24) of the simulated receiver, from the HIL_GPS the simulator sent: its fix,
    position, velocity and satellites; accuracy in mm (h_acc, v_acc) from HIL_GPS's eph/epv
    (cm of accuracy, as PX4 reads them); the DOPs are unknown (UINT16_MAX), as is the yaw (0)."""
    g = hil_gps
    return dict(
        time_usec=g["time_usec"], fix_type=g["fix_type"], lat=g["lat"], lon=g["lon"],
        alt=g["alt"], eph=UINT16_MAX, epv=UINT16_MAX, vel=g["vel"], cog=g["cog"],
        satellites_visible=g["satellites_visible"], alt_ellipsoid=0, h_acc=g["eph"] * 10,
        v_acc=g["epv"] * 10, vel_acc=0, hdg_acc=0, yaw=0,
    )  # fmt: skip


def highres_imu(hil_sensor: Mapping[str, Any]) -> dict[str, Any]:
    """HIGHRES_IMU (#105): HIL_SENSOR's readings as they are (the same units: m/s^2, rad/s,
    gauss, hPa, m, degC), its fields_updated in HIGHRES_IMU's 16 bits."""
    h = hil_sensor
    return dict(
        time_usec=h["time_usec"], xacc=h["xacc"], yacc=h["yacc"], zacc=h["zacc"],
        xgyro=h["xgyro"], ygyro=h["ygyro"], zgyro=h["zgyro"], xmag=h["xmag"], ymag=h["ymag"],
        zmag=h["zmag"], abs_pressure=h["abs_pressure"], diff_pressure=h["diff_pressure"],
        pressure_alt=h["pressure_alt"], temperature=h["temperature"],
        fields_updated=h["fields_updated"] & 0xFFFF, id=0,
    )  # fmt: skip


def scaled_imu(time_boot_ms: int, hil_sensor: Mapping[str, Any]) -> dict[str, Any]:
    """SCALED_IMU (#26): HIL_SENSOR's accelerations in mG, rates in mrad/s, field in mgauss,
    temperature in cdegC (int16, clipped)."""
    h = hil_sensor

    def i16(v: float) -> int:
        return clip_int16(round(v))[0]

    return dict(
        time_boot_ms=time_boot_ms,
        **{k: i16(h[k] / G0 * 1000.0) for k in ("xacc", "yacc", "zacc")},
        **{k: i16(h[k] * 1000.0) for k in ("xgyro", "ygyro", "zgyro", "xmag", "ymag", "zmag")},
        temperature=i16(h["temperature"] * 100.0),
    )


def odometry(t_us: int, w: WireState) -> dict[str, Any]:
    """ODOMETRY (#331): full-precision local NED pose, body-FRD velocity and rates.

    Only for peers that ask (never to PX4, which would fuse it as vision): velocity in the
    child frame BODY_FRD, as Gazebo classic sends it; covariances unknown (NaN first element).
    """
    v_body = rotate_to_body(w.v_ned, *w.euler_frd_ned)
    nan_cov = UNKNOWN_COVARIANCE
    return dict(
        time_usec=t_us, frame_id=MAV_FRAME_LOCAL_NED, child_frame_id=MAV_FRAME_BODY_FRD,
        x=w.p_ned[0], y=w.p_ned[1], z=w.p_ned[2], q=list(w.q_frd_to_ned),
        vx=v_body[0], vy=v_body[1], vz=v_body[2],
        rollspeed=w.omega_frd[0], pitchspeed=w.omega_frd[1], yawspeed=w.omega_frd[2],
        pose_covariance=nan_cov, velocity_covariance=nan_cov, reset_counter=0,
        estimator_type=MAV_ESTIMATOR_TYPE_NAIVE, quality=100,
    )  # fmt: skip


class MotorCommands(NamedTuple):
    """HIL_ACTUATOR_CONTROLS decoded: motor commands in [0, 1] and what was wrong with them."""

    u: tuple[float, ...] | None  # None: rejected, hold the last good command
    clamped: int  # how many values were outside [0, 1] and clamped
    nonfinite: int  # how many values were NaN or inf (any: the message is rejected)
    armed: bool


def decode_actuator_controls(controls: list[float], mode: int, n_motors: int = 4) -> MotorCommands:
    """controls[0..n-1] as motor commands in [0, 1] (PX4's pwm_out_sim range for motors).

    A NaN or an infinity anywhere in the motor channels rejects the whole message (no safe value
    exists for it); values outside [0, 1] are clamped and counted.
    """
    motors = controls[:n_motors]
    armed = bool(mode & MAV_MODE_FLAG_SAFETY_ARMED)
    if (len(motors) == n_motors and isfinite(sum(motors))
            and min(motors) >= 0.0 and max(motors) <= 1.0):  # fmt: skip
        return MotorCommands(tuple(motors), 0, 0, armed)  # every period's case, at C speed
    nonfinite = sum(1 for c in motors if not isfinite(c))
    if nonfinite or len(motors) < n_motors:
        return MotorCommands(None, 0, nonfinite or n_motors - len(motors), False)
    u = tuple(min(1.0, max(0.0, c)) for c in motors)
    clamped = sum(1 for a, b in zip(u, motors, strict=True) if a != b)
    return MotorCommands(u, clamped, 0, armed)


def actuator_controls(t_us: int, u: tuple[float, ...], armed: bool) -> dict[str, Any]:
    """HIL_ACTUATOR_CONTROLS (#93) as PX4 sends it: mode 1 (| 128 armed), flags 1 (lockstep)."""
    controls = [*u, *([0.0] * (16 - len(u)))]
    return dict(time_usec=t_us, controls=controls,
                mode=1 | (MAV_MODE_FLAG_SAFETY_ARMED if armed else 0),
                flags=HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP)  # fmt: skip


def state_from_odometry(x: float, y: float, z: float, q: tuple[float, float, float, float],
                        v_body_frd: tuple[float, float, float],
                        omega_frd: tuple[float, float, float]) -> tuple[float, ...]:  # fmt: skip
    """The paper-frame state (sitl.dynamics.State order) from ODOMETRY's LOCAL_NED pose,
    BODY_FRD velocity and body rates."""
    roll, pitch, yaw = euler_from_quaternion(q)
    v_ned = rotate_to_world(v_body_frd, roll, pitch, yaw)
    return from_wire((x, y, z), v_ned, q, omega_frd)


def state_from_hil_state_quaternion(lat: int, lon: int, alt: int, vx: int, vy: int, vz: int,
                                    q: tuple[float, float, float, float],
                                    omega_frd: tuple[float, float, float],
                                    home: Home) -> tuple[float, ...]:  # fmt: skip
    """The paper-frame state from HIL_STATE_QUATERNION (degE7, mm, cm/s; quantised: about 1 cm
    of position, 1 cm/s of velocity)."""
    p_ned = geodetic_to_ned(lat * 1e-7, lon * 1e-7, alt * 1e-3, home)
    return from_wire(p_ned, (vx * 0.01, vy * 0.01, vz * 0.01), q, omega_frd)


Vec3 = tuple[float, float, float]


def gps_from_hil_gps(lat: int, lon: int, alt: int, vn: int, ve: int, vd: int, home: Home
                     ) -> tuple[Vec3, Vec3]:  # fmt: skip
    """(position, velocity) in NED [m, m/s] from HIL_GPS's degE7, mm and cm/s."""
    return (geodetic_to_ned(lat * 1e-7, lon * 1e-7, alt * 1e-3, home),
            (vn * 0.01, ve * 0.01, vd * 0.01))  # fmt: skip
