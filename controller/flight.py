"""One control period of the vehicle: the law (any controller.law.Law), then the allocation
of what it asked to rotor speeds; the built-in laws, the paper's hybrid laws, the PID
baseline and the geometric law on SE(3), as Laws; and a user's law (a plug-in,
controller.plugins finds it) behind the same protocol, its every output checked. Pure.

The in-process runner (quadlink.simulate) and the controller process (controller.hil,
controller.vehicle) all call control_step, so they fly the same code and their trajectories
can be compared.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from dataclasses import replace
from math import cos, isfinite, sqrt
from typing import Any, NamedTuple

from quadlink.controller import kernel
from quadlink.controller.allocation import Allocation, allocate
from quadlink.controller.geometric import attitude_law, euler_attitude, geometric_step
from quadlink.controller.law import Law, LawOutput
from quadlink.controller.laws import HybridState, Jet, attitude_laws, hybrid_init, hybrid_step
from quadlink.controller.params import GeometricGains, PidGains, Table2
from quadlink.controller.pid import PidState, pid_attitude, pid_step
from quadlink.controller.references import Ref
from quadlink.sitl.mixing import AIRFRAMES, inputs_from_rotor_speeds, w_r_of
from quadlink.sitl.params import Rotors, Table1

CONTROLLERS = ("hybrid", "hybrid-bl", "pid", "geometric")
# What a vehicle flies unless told otherwise (`quadlink controller --vehicle`, `quadlink up`): it
# hovers and lands, and with sign() a hover 3 cm off its point is flown bang-bang (theta_d
# +-0.32 rad) and touches down tilted. The boundary layer does neither.
VEHICLE_LAWS = "hybrid-bl"
# Where the controller process takes its state from (controller.hil): ground truth or estimate.
STATE_SOURCES = ("odometry", "hil_state_quaternion", "estimator")


class Plugin(NamedTuple):
    """A user's law: the name it was given, what builds it, and the parameters set."""

    name: str  # an entry point of PLUGIN_GROUP, or package.module:factory
    factory: Callable[[Table1, Rotors, Mapping[str, float]], Any]  # (p, rotors, params) -> law
    params: Mapping[str, float] = {}  # set by [law] and PARAM_SET; the law's defaults otherwise


class _Tables(NamedTuple):
    """What a law holds besides its code: its name, the nominal model, the built-in laws' gain
    tables (QL_CTRL switches between them in flight, each keeping its own), the rotors, and the
    plug-in named at the start, if any (QL_CTRL switches to it too)."""

    kind: str  # one of CONTROLLERS, or the plug-in's name
    p: Table1  # the controller's nominal model
    gains: Table2  # hybrid gains (switching = "sat" for hybrid-bl)
    pid: PidGains
    rotors: Rotors
    plugin: Plugin | None = None
    geo: GeometricGains = GeometricGains()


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


class GeometricLaws(_Tables):
    """The geometric tracking controller on SE(3) (controller.geometric) as a Law: stateless,
    its gains [geometric]."""

    __slots__ = ()
    internals = ("Psi", "ex")
    family = "geometric"

    @property
    def name(self) -> str:
        return self.kind

    @property
    def attitude_wn(self) -> float:
        return self.geo.att_wn

    def engage(self, s: tuple[float, ...], ref: Ref) -> tuple[()]:
        return ()

    def step(self, s: tuple[float, ...], ref: Ref, c: tuple[()], dt: float
             ) -> tuple[LawOutput, tuple[()]]:  # fmt: skip
        U1, U2, U3, U4, phi_d, theta_d, psi_d, Psi, ex = geometric_step(s, ref, self.p, self.geo)
        return LawOutput((U1, U2, U3, U4), (phi_d, theta_d, psi_d), (Psi, ex)), c

    def attitude(self, s: tuple[float, ...], phi_d: Jet, theta_d: Jet, psi_d: Jet, w_r: float
                 ) -> tuple[float, float, float]:  # fmt: skip
        U2, U3, U4, _ = attitude_law(s, *euler_attitude(phi_d, theta_d, psi_d), self.p, self.geo)
        return U2, U3, U4


class LawFailure(Exception):
    """A law's period gave nothing the vehicle can fly (the message says why)."""


# A plug-in's parameter: a lower-case name that, upper-cased, is a MAVLink parameter name
# (at most 16 characters); an internal: a NAMED_VALUE_FLOAT name (at most 10).
PARAM_NAME = re.compile(r"[a-z][a-z0-9_]{0,15}")
INTERNAL_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,9}")


class PluginLaw:
    """A user's law (the protocol of controller.law: `name`, `internals`, `engage` and `step`
    at least) as a Law: each period's output checked (LawFailure), and what the law leaves out
    taken from the built-in tables: `params` (none), `attitude` (the hybrid laws' Eqs. 27, 30,
    31 with the boundary layer), `attitude_wn` ([gains] attitude_filter_wn)."""

    family = "plugin"

    def __init__(self, tables: _Tables, law: Any) -> None:
        self.tables, self.law = tables, law
        self.kind, self.p, self.gains, self.pid, self.rotors, self.plugin, self.geo = tables
        self.name = str(law.name)
        self.internals = tuple(law.internals)
        self.params = dict(getattr(law, "params", {}))
        self.attitude_wn = float(getattr(law, "attitude_wn", self.gains.attitude_filter_wn))
        self._builtin = HybridLaws("hybrid-bl", self.p, replace(self.gains, switching="sat"),
                                   self.pid, self.rotors)  # fmt: skip

    def warm(self) -> str:
        """Compile the built-in laws that take over if this one fails (a failure must not wait
        for numba mid-flight), then whatever the law itself compiles."""
        said = kernel.warm()
        own = getattr(self.law, "warm", None)
        return f"{own()}; fallback {said}" if callable(own) else f"fallback {said}"

    def engage(self, s: tuple[float, ...], ref: Ref) -> Any:
        return self.law.engage(s, ref)

    def step(self, s: tuple[float, ...], ref: Ref, c: Any, dt: float
             ) -> tuple[LawOutput, Any]:  # fmt: skip
        try:
            out, c_next = self.law.step(s, ref, c, dt)
        except (TypeError, ValueError) as e:
            raise LawFailure(f"step() did not return (output, state): {e}") from None
        return checked(out, len(self.internals), self.p, self.rotors), c_next

    def attitude(self, s: tuple[float, ...], phi_d: Jet, theta_d: Jet, psi_d: Jet, w_r: float
                 ) -> tuple[float, float, float]:  # fmt: skip
        own = getattr(self.law, "attitude", None)
        if own is None:
            return self._builtin.attitude(s, phi_d, theta_d, psi_d, w_r)
        U = tuple(own(s, phi_d, theta_d, psi_d, w_r))
        if len(U) != 3 or not all(map(isfinite, U)):
            raise LawFailure(f"attitude() gave {U!r}: expected 3 finite numbers (U2, U3, U4)")
        return U  # type: ignore[return-value]


def _numbers(what: str, v: Any, n: int) -> tuple[float, ...]:
    try:
        out = tuple(map(float, v))
    except (TypeError, ValueError):
        raise LawFailure(f"{what} is {v!r}: expected {n} numbers") from None
    if len(out) != n:
        raise LawFailure(f"{what} has {len(out)} values: expected {n}")
    if not all(map(isfinite, out)):
        raise LawFailure(f"{what} is {out}: not finite")
    return out


def checked(out: Any, n_internals: int, p: Table1, r: Rotors) -> LawOutput:
    """A plug-in's period output as LawOutput, or LawFailure: U1..U4, the attitude asked and
    the internals finite and of their lengths. Rotor speeds a law allocated itself are held to
    [omega_min, omega_max], as the inverse of Eq. 2 holds its own (the scales say how much)."""
    if not isinstance(out, tuple) or not 2 <= len(out) <= 4:
        raise LawFailure(f"step() gave {out!r}: expected a LawOutput")
    U, attitude_d, internals, a = LawOutput(*out)
    if a is None:
        return LawOutput(_numbers("U", U, 4), _numbers("attitude_d", attitude_d, 3),  # type: ignore[arg-type]
                         _numbers("internals", internals, n_internals))  # fmt: skip
    w_asked = _numbers("rotor speeds", getattr(a, "w", a), 4)
    w = tuple(min(r.omega_max, max(r.omega_min, wi)) for wi in w_asked)
    scale = sqrt(sum(x * x for x in w) / max(1e-12, sum(x * x for x in w_asked)))
    U_w = inputs_from_rotor_speeds(w, p, AIRFRAMES[r.airframe])
    return LawOutput(U_w, _numbers("attitude_d", attitude_d, 3),  # type: ignore[arg-type]
                     _numbers("internals", internals, n_internals),
                     Allocation(w, scale, 1.0, 1.0))  # type: ignore[arg-type]  # fmt: skip


Laws = HybridLaws | PidLaws | GeometricLaws | PluginLaw


class ControlOutput(NamedTuple):
    """One period's command and what a log or a monitor shows of it."""

    w: tuple[float, float, float, float]  # rotor speed commands [rad/s]
    allocation: Allocation
    U_asked: tuple[float, float, float, float]  # U1..U4 the law asked for
    attitude_d: tuple[float, float, float]  # phi_d, theta_d, psi_d [rad]
    internals: tuple[float, ...]  # the law's, in the order of its `internals` names


def make_laws(kind: str, p: Table1, gains: Table2, pid: PidGains, rotors: Rotors,
              plugin: Plugin | None = None, geo: GeometricGains | None = None) -> Laws:  # fmt: skip
    """The law `kind` names: a built-in ("hybrid-bl" is the hybrid laws with the boundary layer,
    paper-notes 9) or, when it is plugin's name, the plug-in built by its factory; ValueError
    (one line, naming the law) if it cannot be."""
    tables = _Tables(kind, p, gains, pid, rotors, plugin, geo or GeometricGains())
    if kind == "hybrid-bl":
        return HybridLaws(*tables._replace(gains=replace(gains, switching="sat")))
    if kind in CONTROLLERS:
        return {"pid": PidLaws, "geometric": GeometricLaws}.get(kind, HybridLaws)(*tables)
    if plugin is None or kind != plugin.name:
        raise ValueError(f"unknown controller {kind!r}; expected one of {list(CONTROLLERS)} or "
                         "a plug-in (controller.plugins)")  # fmt: skip
    return _built(tables, plugin)


def _finite_number(v: Any) -> bool:
    return isinstance(v, int | float) and isfinite(v)


def _built(tables: _Tables, plugin: Plugin) -> PluginLaw:
    where = f"controller {plugin.name!r}"
    try:
        law = plugin.factory(tables.p, tables.rotors, dict(plugin.params))
    except Exception as e:  # the user's code: whatever it raises is its refusal
        raise ValueError(f"{where}: its factory failed: {type(e).__name__}: {e}") from None
    missing = [a for a in ("name", "internals", "engage", "step") if not hasattr(law, a)]
    if missing:
        raise ValueError(f"{where}: {type(law).__name__} has no {', '.join(missing)} "
                         "(controller.law.Law)")  # fmt: skip
    built = PluginLaw(tables, law)
    bad = [n for n in built.internals if not INTERNAL_NAME.fullmatch(str(n))]
    bad += [n for n in built.params if not PARAM_NAME.fullmatch(str(n))]
    bad += [f"{n} = {v!r}" for n, v in built.params.items() if not _finite_number(v)]
    unknown = sorted(set(plugin.params) - set(built.params))
    if unknown:
        raise ValueError(f"{where}: no parameter {', '.join(unknown)}; it has "
                         f"{', '.join(built.params) or 'none'}")  # fmt: skip
    if bad:
        raise ValueError(
            f"{where}: bad name or value {', '.join(map(str, bad))} (parameters: "
            "[a-z][a-z0-9_], at most 16, finite numbers; internals: at most 10)"
        )
    built.plugin = plugin._replace(params=dict(built.params))  # every value, defaults too
    return built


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
    return ControlOutput(a.w, a, U, attitude_d, internals), c_next


def fallback_of(law: Laws) -> Laws:
    """What takes over from a plug-in that failed: the built-in VEHICLE_LAWS, on its tables."""
    return make_laws(VEHICLE_LAWS, law.p, law.gains, law.pid, law.rotors, law.plugin, law.geo)


def overran(count: int, elapsed: float, dt: float, limit: int) -> tuple[int, str | None]:
    """A plug-in's periods in a row that took longer than dt [s] to compute, counting this one
    (elapsed [s]), and why it failed once `limit` ran over (None until then)."""
    count = count + 1 if elapsed > dt else 0
    return count, (f"{count} periods running over the {dt * 1e3:g} ms period"
                   if count >= limit else None)  # fmt: skip


def guarded_step(law: Laws, s: tuple[float, ...], ref: Ref, c: Any, dt: float
                 ) -> tuple[ControlOutput, Any, Laws, str | None]:  # fmt: skip
    """control_step (engaging the law first when c is None), a plug-in's failure caught: what
    it raised, or a LawFailure of its output, hands over to fallback_of(law), engaged at s.
    Returns (output, state, the law now flying, why the law failed or None)."""
    try:
        if c is None:
            c = control_init(law, s, ref)
        out, c = control_step(law, s, ref, c, dt)
        return out, c, law, None
    except Exception as e:
        if law.family != "plugin":
            raise  # the built-in laws' are bugs, not a law to fall back from
        why = failure_text(e)
    law = fallback_of(law)
    c = control_init(law, s, ref)
    out, c = control_step(law, s, ref, c, dt)
    return out, c, law, why


def failure_text(e: Exception) -> str:
    """What a plug-in's failure says: a LawFailure's reason, else what it raised."""
    return (str(e) if isinstance(e, LawFailure) else f"{type(e).__name__}: {e}")[:200]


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
    return ControlOutput(a.w, a, (U1, U2, U3, U4), (phi_d[0], theta_d[0], psi_d[0]), ())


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
