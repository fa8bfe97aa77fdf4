"""Setpoint shaping and stick mapping: what the laws see of a ground station's setpoints and
sticks. Pure.

PX4 shapes its setpoints before its controllers see them, and so does quadlink: a position or
velocity setpoint moves the steered modes' reference through a filter that keeps its velocity,
acceleration and jerk continuous (the laws' feedforward uses them all, paper-notes 7), an
attitude setpoint reaches the attitude loop through the laws' own command filter, and
MANUAL_CONTROL's sticks become the setpoints PX4's position and altitude modes make of them.
Positions in the paper's frame (x east, y north, z up) [m], headings psi [rad], times [s].
"""

from __future__ import annotations

from math import atan2, cos, exp, hypot, sin
from typing import NamedTuple

from quadlink.controller.laws import filter_step
from quadlink.controller.params import VehicleConfig

VC = VehicleConfig()  # PX4's speeds the shaping caps at (controller.params_mav names them)
Vec = tuple[float, ...]
# A steered mode's reference: position, velocity, acceleration, (psi, its rate and
# acceleration), jerk, and the slewed velocity the filter follows.
Shaped = tuple[Vec, Vec, Vec, Vec, Vec, Vec]


class Setpoint(NamedTuple):
    """An offboard setpoint in the paper's frame; None where the type mask ignores a part."""

    p: tuple[float, float, float] | None
    v: tuple[float, float, float] | None
    a: tuple[float, float, float] | None
    psi: float | None
    psi_rate: float | None = None


class AttitudeSetpoint(NamedTuple):
    """An attitude setpoint (offboard SET_ATTITUDE_TARGET, altitude mode's sticks) in the
    paper's frame: Euler angles (None: rate control, the angles as they are; a None yaw: the
    yaw rate given) and Euler-angle rates [rad, rad/s] (0 where ignored), and the collective
    thrust over its maximum (None: hold the weight)."""

    angles: tuple[float, float, float | None] | None
    rates: tuple[float, float, float]
    thrust: float | None


# Setpoint shaping, before the laws see a setpoint (PX4 shapes its offboard setpoints too; its
# defaults where it has one). The velocity asked (the one given, or K_P times the distance to a
# position given, plus the velocity given) is capped at MPC_XY_VEL_MAX, MPC_Z_VEL_MAX_UP and
# _DN ([vehicle] vel_max_*), slewed at ACC_MAX (MPC_ACC_HOR) and passed through a critically
# damped third-order filter, a triple pole at -W_V (d3v + 3 W d2v + 3 W^2 dv + W^3 v =
# W^3 v_slewed), so the reference's velocity never overshoots and its acceleration and jerk are
# continuous (the laws' feedforward uses both, paper-notes 7). The heading is approached at
# K_YAW, at most YAW_RATE_MAX (MPC_YAWRAUTO_MAX), through a critically damped lag.
# K_P is half PX4's MPC_XY_P (0.95): with the laws' own lag on top of the filter's, 1.0 let a
# 37 m move overshoot by 0.86 m in process, 0.5 by 0.11 m (tests/controller/test_modes.py).
K_P, W_V, ACC_MAX = 0.5, 4.0, 3.0  # 1/s, rad/s, m/s^2
K_YAW, YAW_RATE_MAX = 3.0, 0.785398  # 1/s, rad/s (45 deg/s)
TAU_YAW = 1.0 / (4.0 * K_YAW)  # s


def _clip(x: float, lim: float) -> float:
    return max(-lim, min(lim, x))


def shape(ref: Shaped, sp: Setpoint, dt: float, vc: VehicleConfig = VC) -> Shaped:
    """One control period dt [s] of a steered reference (position, velocity, acceleration,
    jerk; heading and its rates) moving towards the setpoint, shaped as above. A position given
    is approached (the velocity given as feedforward); without one, the velocity given (else
    zero) is tracked and the position follows from it. The yaw given is approached the short
    way round; else the yaw rate given (else zero) is tracked."""
    p, vel, acc, (psi, r, r_dot), jerk, slewed = ref
    ff = sp.v if sp.v is not None else (0.0, 0.0, 0.0)
    v_cmd = list(ff)
    if sp.p is not None:  # towards it, no faster than a stop at half ACC_MAX allows (no overshoot)
        e = [sp.p[i] - p[i] for i in range(3)]
        d = hypot(*e)
        speed = min(K_P * d, (ACC_MAX * d) ** 0.5)
        v_cmd = [ff[i] + (e[i] / d * speed if d > 0.0 else 0.0) for i in range(3)]
    xy = hypot(v_cmd[0], v_cmd[1])
    if xy > vc.vel_max_xy:
        v_cmd[0], v_cmd[1] = v_cmd[0] * vc.vel_max_xy / xy, v_cmd[1] * vc.vel_max_xy / xy
    v_cmd[2] = max(-vc.vel_max_down, min(vc.vel_max_up, v_cmd[2]))
    w = W_V
    out: tuple[list[float], ...] = ([], [], [], [], [])
    for i in range(3):
        u = slewed[i] + _clip(v_cmd[i] - slewed[i], ACC_MAX * dt)
        snap = w**3 * (u - vel[i]) - 3 * w**2 * acc[i] - 3 * w * jerk[i]
        j_i = jerk[i] + snap * dt
        a_i = acc[i] + j_i * dt
        v_i = vel[i] + a_i * dt
        for k, x in enumerate((p[i] + v_i * dt, v_i, a_i, j_i, u)):
            out[k].append(x)
    p2, v2, a2, j2, u2 = (tuple(x) for x in out)
    yaw = yaw_step((psi, r, r_dot), sp.psi, sp.psi_rate, dt)
    return (p2, v2, a2, yaw, j2, u2)


def yaw_step(yaw: tuple[float, float, float], goal: float | None, rate: float | None,
              dt: float) -> tuple[float, float, float]:  # fmt: skip
    """The heading reference (psi, its rate and acceleration) after dt: towards `goal` the
    short way at K_YAW, else at `rate` (else 0), at most YAW_RATE_MAX, through a critically
    damped lag TAU_YAW."""
    psi, r, _ = yaw
    if goal is not None:
        r_cmd = _clip(K_YAW * atan2(sin(goal - psi), cos(goal - psi)), YAW_RATE_MAX)
    else:
        r_cmd = _clip(rate or 0.0, YAW_RATE_MAX)
    r_dot = (r_cmd - r) / TAU_YAW
    r += r_dot * dt
    return (psi + r * dt, r, r_dot)


def shape_attitude(ref: tuple[tuple[float, float, float], ...] | None, sp: AttitudeSetpoint,
                   s: tuple[float, ...], dt: float, wn: float
                   ) -> tuple[tuple[float, float, float], ...]:  # fmt: skip
    """One control period dt [s] of OFFBOARD with an attitude setpoint, shaped before the laws
    see it (an attitude step would otherwise reach them whole, and with the paper's attitude
    gains, kp = kd = 1, overshoot it and couple into the other axes): from the vehicle's own
    attitude and rates at entry, each Euler angle moves to the one asked through the laws'
    command filter (critically damped, third order, bandwidth wn: QL_ATT_WN); asked rates pass
    a first-order lag at wn and integrate into the angles. The heading turns as offboard
    position setpoints turn it (_yaw_step: at most 45 deg/s; a quadcopter's yaw authority is
    small). ref: the last period's shaped attitude (None: from the vehicle's own)."""
    ref = ref or tuple((s[3 + i], s[9 + i], 0.0) for i in range(3))
    if sp.angles is not None:
        shaped = [filter_step(ref[i], sp.angles[i], wn, dt) for i in range(2)]  # type: ignore[arg-type]
        yaw = yaw_step(ref[2], sp.angles[2], sp.rates[2], dt)
    else:
        k = 1.0 - exp(-wn * dt)
        rates = [ref[i][1] + (sp.rates[i] - ref[i][1]) * k for i in range(2)]
        shaped = [(ref[i][0] + rates[i] * dt, rates[i], wn * (sp.rates[i] - rates[i]))
                  for i in range(2)]  # fmt: skip
        yaw = yaw_step(ref[2], None, sp.rates[2], dt)
    return (*shaped, yaw)


# Position mode's sticks (PX4's MPC_HOLD_DZ deadzone; MPC_MAN_Y_MAX yaw rate, here capped by
# YAW_RATE_MAX as offboard's heading is).
STICK_DEADZONE, MAN_YAW_MAX = 0.1, 2.618  # -, rad/s (150 deg/s)


def _stick(v: float) -> float:
    """A stick in [-1, 1] with the deadzone taken out, still reaching +-1."""
    v = max(-1.0, min(1.0, v))
    if abs(v) <= STICK_DEADZONE:
        return 0.0
    return (abs(v) - STICK_DEADZONE) / (1.0 - STICK_DEADZONE) * (1.0 if v > 0 else -1.0)


def manual_setpoint(x: float, y: float, z: float, r: float, psi: float, vc: VehicleConfig = VC
                    ) -> Setpoint:  # fmt: skip
    """MANUAL_CONTROL's sticks as PX4's position mode reads them: x forward and y right
    [-1000, 1000] to a horizontal velocity up to MPC_VEL_MANUAL in the heading frame (psi, the
    paper's), z [0, 1000] (500 centred) to a climb up to MPC_Z_VEL_MAX_UP or a descent up to
    _DN, r right to a yaw rate up to MPC_MAN_Y_MAX. Centred sticks: hold where it stops."""
    fwd, right = _stick(x / 1000.0) * vc.manual_speed, _stick(y / 1000.0) * vc.manual_speed
    up = _stick((z - 500.0) / 500.0)
    vz = up * (vc.vel_max_up if up > 0.0 else vc.vel_max_down)
    c, sn = cos(psi), sin(psi)
    v_xy = (c * fwd + sn * right, sn * fwd - c * right)  # forward (c, s), right (s, -c)
    return Setpoint(None, (*v_xy, vz), None, None, -_stick(r / 1000.0) * MAN_YAW_MAX)


# PX4's MPC_MAN_TILT_MAX: altitude mode's full stick tilts this far.
MAN_TILT_MAX = 0.610865  # rad (35 deg)


def altitude_sticks(x: float, y: float, z: float, r: float, vc: VehicleConfig = VC
                    ) -> tuple[AttitudeSetpoint, float]:  # fmt: skip
    """MANUAL_CONTROL's sticks as PX4's altitude mode reads them: x forward to a pitch that
    accelerates along the nose and y right to a roll to the right, at most MPC_MAN_TILT_MAX (the
    paper's theta and phi: positive theta tilts the thrust forward, positive phi to the right,
    controller.laws.attitude_from_acceleration); r to a yaw rate as in position mode; z as in
    position mode to a climb rate [m/s], returned beside the attitude for the thrust to hold."""
    sp = manual_setpoint(x, y, z, r, 0.0, vc)
    assert sp.v is not None and sp.psi_rate is not None
    angles = (_stick(y / 1000.0) * MAN_TILT_MAX, _stick(x / 1000.0) * MAN_TILT_MAX, None)
    return AttitudeSetpoint(angles, (0.0, 0.0, sp.psi_rate), None), sp.v[2]
