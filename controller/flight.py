"""One control period of the vehicle: the chosen law, then allocation to rotor speeds. Pure.

The in-process runner (quadlink.simulate) and the controller process (controller.hil) both call
control_step, so the two fly the same code and their trajectories can be compared.
"""

from __future__ import annotations

from dataclasses import replace
from math import cos
from typing import NamedTuple

from quadlink.controller import kernel
from quadlink.controller.allocation import Allocation, allocate
from quadlink.controller.laws import HybridState, Jet, attitude_laws, hybrid_init, hybrid_step
from quadlink.controller.params import PidGains, Table2
from quadlink.controller.pid import PidState, pid_attitude, pid_step
from quadlink.controller.references import Ref
from quadlink.sitl.mixing import AIRFRAMES, w_r_of
from quadlink.sitl.params import Rotors, Table1

CONTROLLERS = ("hybrid", "hybrid-bl", "pid")
# What a vehicle flies unless told otherwise (`quadlink controller --vehicle`, `quadlink up`): it
# hovers and lands, and with sign() a hover 3 cm off its point is flown bang-bang (theta_d
# +-0.32 rad) and touches down tilted. The boundary layer does neither.
VEHICLE_LAWS = "hybrid-bl"
# Where the controller process takes its state from (controller.hil): ground truth or estimate.
STATE_SOURCES = ("odometry", "hil_state_quaternion", "estimator")


class Laws(NamedTuple):
    """What a control step needs besides the state: the law, its gains, the nominal model."""

    kind: str  # one of CONTROLLERS
    p: Table1  # the controller's nominal model
    gains: Table2  # hybrid gains (switching = "sat" for hybrid-bl)
    pid: PidGains
    rotors: Rotors


class ControlOutput(NamedTuple):
    """One period's command and what a log or a monitor shows of it."""

    w: tuple[float, float, float, float]  # rotor speed commands [rad/s]
    allocation: Allocation
    U_asked: tuple[float, float, float, float]  # U1..U4 the law asked for
    attitude_d: tuple[float, float, float]  # phi_d, theta_d, psi_d [rad]
    internals: tuple[float, float, float, float, float]  # sigma1..3, xi1, xi2 (0 for PID)


def make_laws(kind: str, p: Table1, gains: Table2, pid: PidGains, rotors: Rotors) -> Laws:
    """Laws for `kind`; "hybrid-bl" is the hybrid laws with the boundary layer (paper-notes 9)."""
    if kind not in CONTROLLERS:
        raise ValueError(f"unknown controller {kind!r}; expected one of {list(CONTROLLERS)}")
    if kind == "hybrid-bl":
        gains = replace(gains, switching="sat")
    return Laws(kind, p, gains, pid, rotors)


def control_init(laws: Laws, s: tuple[float, ...], ref: Ref) -> HybridState | PidState:
    """The controller state for engaging at state s (the hybrid laws start bumpless)."""
    if laws.kind == "pid":
        return PidState()
    return hybrid_init(s, ref, laws.p, laws.gains)


def control_step(laws: Laws, s: tuple[float, ...], ref: Ref, c: HybridState | PidState,
                 dt: float) -> tuple[ControlOutput, HybridState | PidState]:  # fmt: skip
    """One control period of dt [s]: law, allocation, and the next controller state."""
    if laws.kind == "pid":
        out, c_next = pid_step(s, ref, c, dt, laws.p, laws.pid)  # type: ignore[arg-type]
        internals = (0.0, 0.0, 0.0, 0.0, 0.0)
        a = allocate(out.U1, out.U2, out.U3, out.U4, laws.p, laws.rotors)
    elif kernel.KERNEL is not None:  # the same laws compiled (controller.kernel)
        out, c_next, a = kernel.hybrid(s, ref, c, dt, laws.p, laws.gains, laws.rotors)  # type: ignore[arg-type]
        internals = (out.sigma1, out.sigma2, out.sigma3, out.xi1, out.xi2)
    else:
        out, c_next = hybrid_step(s, ref, c, dt, laws.p, laws.gains)  # type: ignore[arg-type]
        internals = (out.sigma1, out.sigma2, out.sigma3, out.xi1, out.xi2)
        a = allocate(out.U1, out.U2, out.U3, out.U4, laws.p, laws.rotors)
        # The gyroscopic cancellation of the next period uses these speeds (laws.HybridState).
        c_next = c_next._replace(w_r=w_r_of(a.w, AIRFRAMES[laws.rotors.airframe]))
    return ControlOutput(a.w, a, (out.U1, out.U2, out.U3, out.U4),
                         (out.phi_d, out.theta_d, out.psi_d), internals), c_next  # fmt: skip


def attitude_step(laws: Laws, s: tuple[float, ...], phi_d: Jet, theta_d: Jet, psi_d: Jet,
                  thrust: float | None, w_prev: tuple[float, ...] = (0.0,) * 4
                  ) -> ControlOutput:  # fmt: skip
    """An attitude setpoint flown by the law's own attitude loop, the position laws standing
    aside (offboard SET_ATTITUDE_TARGET): the hybrid laws' Eqs. 27, 30, 31 or the PID's
    attitude and rate loops, each reference (angle, rate, acceleration) [rad, rad/s, rad/s^2].
    thrust is the collective thrust over its maximum, 4 kt omega_max^2, as PX4 normalises it;
    None holds the weight (m g / (cos phi cos theta)). w_prev [rad/s]: the last rotor command,
    for the gyroscopic speed (Eq. 3) the hybrid laws cancel."""
    p = laws.p
    w_r = w_r_of(w_prev, AIRFRAMES[laws.rotors.airframe])
    if laws.kind == "pid":
        U2, U3, U4 = pid_attitude(s, phi_d[:2], theta_d[:2], psi_d[:2], p, laws.pid)  # type: ignore[arg-type]
    else:
        U2, U3, U4, _, _, _ = attitude_laws(s, phi_d, theta_d, psi_d, w_r, p, laws.gains)
    u1_max = 4.0 * p.kt * laws.rotors.omega_max**2
    if thrust is None:
        U1 = p.m * p.g / max(0.1, cos(s[3]) * cos(s[4]))
    else:
        U1 = max(0.0, min(1.0, thrust)) * u1_max
    a = allocate(U1, U2, U3, U4, p, laws.rotors)
    return ControlOutput(a.w, a, (U1, U2, U3, U4), (phi_d[0], theta_d[0], psi_d[0]),
                         (0.0, 0.0, 0.0, 0.0, 0.0))  # fmt: skip


# PX4's MPC_Z_VEL_P_ACC: altitude mode's climb-rate error to a vertical acceleration.
K_VZ = 4.0  # 1/s


def climb_thrust(laws: Laws, s: tuple[float, ...], vz_cmd: float) -> float:
    """The collective thrust over its maximum (as attitude_step takes it) for the climb rate
    vz_cmd [m/s, up] at the present tilt: m (g + K_VZ (vz_cmd - z')) / (cos phi cos theta), the
    vertical row of Eq. 1 solved for U1, its drag left to the loop (altitude mode's thrust)."""
    p = laws.p
    a_z = p.g + K_VZ * (vz_cmd - s[8])
    U1 = p.m * a_z / max(0.1, cos(s[3]) * cos(s[4]))
    return U1 / (4.0 * p.kt * laws.rotors.omega_max**2)
