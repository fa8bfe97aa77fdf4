"""One control period of the vehicle: the law (any controller.law.Law), then the allocation
of what it asked to rotor speeds; and the built-in laws, the paper's hybrid laws and the PID
baseline, as Laws. Pure.

The in-process runner (quadlink.simulate) and the controller process (controller.hil,
controller.vehicle) all call control_step, so they fly the same code and their trajectories
can be compared.
"""

from __future__ import annotations

from dataclasses import replace
from math import cos
from typing import Any, NamedTuple

from quadlink.controller import kernel
from quadlink.controller.allocation import Allocation, allocate
from quadlink.controller.law import Law, LawOutput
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


class _Tables(NamedTuple):
    """What a built-in law holds besides its code: its name, the nominal model, both laws'
    gain tables (QL_CTRL switches between them in flight, each keeping its own) and the
    rotors."""

    kind: str  # one of CONTROLLERS
    p: Table1  # the controller's nominal model
    gains: Table2  # hybrid gains (switching = "sat" for hybrid-bl)
    pid: PidGains
    rotors: Rotors


class HybridLaws(_Tables):
    """The paper's hybrid laws (controller.laws) as a controller.law.Law: Theorems 1-3 and Eqs.
    27, 30, 31, compiled by numba where it can (controller.kernel, bit for bit the same)."""

    __slots__ = ()
    internals = ("sigma1", "sigma2", "sigma3", "xi1", "xi2")
    family = "hybrid"  # QL_CTRL's code (params_mav.CONTROLLER_CODES)

    @property
    def name(self) -> str:
        return self.kind

    @property
    def attitude_wn(self) -> float:
        return self.gains.attitude_filter_wn

    def engage(self, s: tuple[float, ...], ref: Ref) -> HybridState:
        """Bumpless: the command filters start at the vehicle's attitude (laws.hybrid_init)."""
        return hybrid_init(s, ref, self.p, self.gains)

    def step(self, s: tuple[float, ...], ref: Ref, c: HybridState, dt: float
             ) -> tuple[LawOutput, HybridState]:  # fmt: skip
        if kernel.KERNEL is not None:  # the same laws compiled (controller.kernel)
            out, c_next, a = kernel.hybrid(s, ref, c, dt, self.p, self.gains, self.rotors)
        else:
            out, c_next = hybrid_step(s, ref, c, dt, self.p, self.gains)
            a = allocate(out.U1, out.U2, out.U3, out.U4, self.p, self.rotors)
            # The gyroscopic cancellation of the next period uses these speeds (HybridState).
            c_next = c_next._replace(w_r=w_r_of(a.w, AIRFRAMES[self.rotors.airframe]))
        # Unpacked once: a NamedTuple's fields by name cost more than the laws' arithmetic.
        U1, U2, U3, U4, sigma1, sigma2, sigma3, xi1, xi2, _, _, _, phi_d, theta_d, psi_d = out
        return LawOutput((U1, U2, U3, U4), (phi_d, theta_d, psi_d),
                         (sigma1, sigma2, sigma3, xi1, xi2), a), c_next  # fmt: skip

    def warm(self) -> str:
        """Compile the laws now (or load them from numba's cache), not at the first period;
        says which run."""
        return kernel.warm()

    def attitude(self, s: tuple[float, ...], phi_d: Jet, theta_d: Jet, psi_d: Jet, w_r: float
                 ) -> tuple[float, float, float]:  # fmt: skip
        U2, U3, U4, _, _, _ = attitude_laws(s, phi_d, theta_d, psi_d, w_r, self.p, self.gains)
        return U2, U3, U4


class PidLaws(_Tables):
    """The cascaded PID baseline (controller.pid) as a controller.law.Law."""

    __slots__ = ()
    internals = ()
    family = "pid"

    @property
    def name(self) -> str:
        return self.kind

    @property
    def attitude_wn(self) -> float:
        return self.gains.attitude_filter_wn  # the shaping is the vehicle's, not the law's

    def engage(self, s: tuple[float, ...], ref: Ref) -> PidState:
        return PidState()

    def step(self, s: tuple[float, ...], ref: Ref, c: PidState, dt: float
             ) -> tuple[LawOutput, PidState]:  # fmt: skip
        out, c_next = pid_step(s, ref, c, dt, self.p, self.pid)
        return LawOutput((out.U1, out.U2, out.U3, out.U4),
                         (out.phi_d, out.theta_d, out.psi_d)), c_next  # fmt: skip

    def attitude(self, s: tuple[float, ...], phi_d: Jet, theta_d: Jet, psi_d: Jet, w_r: float
                 ) -> tuple[float, float, float]:  # fmt: skip
        return pid_attitude(s, phi_d[:2], theta_d[:2], psi_d[:2], self.p, self.pid)  # type: ignore[arg-type]


Laws = HybridLaws | PidLaws  # the built-in laws


class ControlOutput(NamedTuple):
    """One period's command and what a log or a monitor shows of it."""

    w: tuple[float, float, float, float]  # rotor speed commands [rad/s]
    allocation: Allocation
    U_asked: tuple[float, float, float, float]  # U1..U4 the law asked for
    attitude_d: tuple[float, float, float]  # phi_d, theta_d, psi_d [rad]
    # The law's internals in the hybrid laws' five slots (sigma1..3, xi1, xi2; codec.DEBUG_FIELDS),
    # zero where it has none.
    internals: tuple[float, float, float, float, float]


def make_laws(kind: str, p: Table1, gains: Table2, pid: PidGains, rotors: Rotors) -> Laws:
    """The law `kind` names; "hybrid-bl" is the hybrid laws with the boundary layer
    (paper-notes 9)."""
    if kind not in CONTROLLERS:
        raise ValueError(f"unknown controller {kind!r}; expected one of {list(CONTROLLERS)}")
    if kind == "hybrid-bl":
        gains = replace(gains, switching="sat")
    return (PidLaws if kind == "pid" else HybridLaws)(kind, p, gains, pid, rotors)


def control_init(law: Law, s: tuple[float, ...], ref: Ref) -> Any:
    """The law's state for engaging at state s."""
    return law.engage(s, ref)


def control_step(law: Law, s: tuple[float, ...], ref: Ref, c: Any, dt: float
                 ) -> tuple[ControlOutput, Any]:  # fmt: skip
    """One control period of dt [s]: the law, the allocation of what it asked (the inverse of
    Eq. 2, unless the law allocated itself), and the law's next state."""
    (U, attitude_d, internals, a), c_next = law.step(s, ref, c, dt)
    if a is None:
        a = allocate(*U, law.p, law.rotors)
    if len(internals) != 5:  # the slots the hybrid laws fill (the PID's: none)
        internals = (*internals[:5], *(0.0,) * (5 - len(internals)))
    return ControlOutput(a.w, a, U, attitude_d, internals), c_next


def attitude_step(law: Law, s: tuple[float, ...], phi_d: Jet, theta_d: Jet, psi_d: Jet,
                  thrust: float | None, w_prev: tuple[float, ...] = (0.0,) * 4
                  ) -> ControlOutput:  # fmt: skip
    """An attitude setpoint flown by the law's own attitude loop, the position laws standing
    aside (offboard SET_ATTITUDE_TARGET): the hybrid laws' Eqs. 27, 30, 31 or the PID's
    attitude and rate loops, each reference (angle, rate, acceleration) [rad, rad/s, rad/s^2].
    thrust is the collective thrust over its maximum, 4 kt omega_max^2, as PX4 normalises it;
    None holds the weight (m g / (cos phi cos theta)). w_prev [rad/s]: the last rotor command,
    for the gyroscopic speed (Eq. 3) the hybrid laws cancel."""
    p = law.p
    w_r = w_r_of(w_prev, AIRFRAMES[law.rotors.airframe])
    U2, U3, U4 = law.attitude(s, phi_d, theta_d, psi_d, w_r)
    u1_max = 4.0 * p.kt * law.rotors.omega_max**2
    if thrust is None:
        U1 = p.m * p.g / max(0.1, cos(s[3]) * cos(s[4]))
    else:
        U1 = max(0.0, min(1.0, thrust)) * u1_max
    a = allocate(U1, U2, U3, U4, p, law.rotors)
    return ControlOutput(a.w, a, (U1, U2, U3, U4), (phi_d[0], theta_d[0], psi_d[0]),
                         (0.0, 0.0, 0.0, 0.0, 0.0))  # fmt: skip


# PX4's MPC_Z_VEL_P_ACC: altitude mode's climb-rate error to a vertical acceleration.
K_VZ = 4.0  # 1/s


def climb_thrust(laws: Law, s: tuple[float, ...], vz_cmd: float) -> float:
    """The collective thrust over its maximum (as attitude_step takes it) for the climb rate
    vz_cmd [m/s, up] at the present tilt: m (g + K_VZ (vz_cmd - z')) / (cos phi cos theta), the
    vertical row of Eq. 1 solved for U1, its drag left to the loop (altitude mode's thrust)."""
    p = laws.p
    a_z = p.g + K_VZ * (vz_cmd - s[8])
    U1 = p.m * a_z / max(0.1, cos(s[3]) * cos(s[4]))
    return U1 / (4.0 * p.kt * laws.rotors.omega_max**2)
