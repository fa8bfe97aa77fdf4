"""The control-law protocol: what the vehicle, the simulator loop and the in-process runner fly
each control period, whichever law it is. Pure.

A law is an object with a name, its nominal model (Table 1's parameters as the controller
knows them) and rotors, the names of its internals (what a monitor should plot), and three
functions of plain values:

    engage(s, ref) -> state                       engaging at state s, tracking ref (bumpless)
    step(s, ref, state, dt) -> (LawOutput, state)  one control period of dt [s]
    attitude(s, phi_d, theta_d, psi_d, w_r) -> (U2, U3, U4)
                                                  its attitude loop alone, for an attitude
                                                  setpoint (offboard SET_ATTITUDE_TARGET)

and, optionally, warm() -> str, to compile or load what it runs before the first period (the
controller process calls it and logs what it says).

s is the paper's state (x, y, z, phi, theta, psi and their rates: z up, Z-Y-X Euler angles, SI
units), ref a controller.references.Ref (each axis's jet: position, velocity, acceleration,
jerk, snap). controller.flight allocates U1..U4 to rotor speeds (the inverse of Eq. 2) unless
the law did so itself. The paper's hybrid laws (with sign() or the boundary layer) and the PID
baseline implement it in controller.flight.

A plug-in (a user's law, found by controller.plugins) is built by factory(p, rotors, params)
and needs only `name`, `internals`, `engage` and `step`; it may add `params` (a dict of the
floats it takes: [law] keys and MAVLink parameters, upper-cased), `attitude` (else the hybrid
laws' attitude loop), `attitude_wn` and `warm`. Its step may return a plain tuple (U,
attitude_d[, internals[, rotor speeds]]); each period's output is checked (finite, of the right
lengths; rotor speeds held to Table 1's range) and a law that fails hands over to the built-in
law (controller.flight.guarded_step). examples/pd-law is a complete one.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol

from quadlink.controller.allocation import Allocation
from quadlink.controller.references import Ref
from quadlink.sitl.params import Rotors, Table1

Jet = tuple[float, ...]  # an angle's reference: angle, rate, acceleration [rad, rad/s, rad/s^2]


class LawOutput(NamedTuple):
    """What a law asks for in one control period."""

    U: tuple[float, float, float, float]  # U1..U4 (Eq. 1's inputs) [N, N m, N m, N m]
    attitude_d: tuple[float, float, float]  # the attitude it asked for: phi_d, theta_d, psi_d
    internals: tuple[float, ...] = ()  # in the order of the law's `internals` names
    allocation: Allocation | None = None  # rotor speeds it allocated itself (None: allocate U)


class Law(Protocol):
    """A control law (see the module docstring)."""

    name: str
    p: Table1  # the nominal model
    rotors: Rotors
    internals: tuple[str, ...]  # what LawOutput.internals holds, by name
    attitude_wn: float  # rad/s: an attitude setpoint's shaping bandwidth (controller.shaping)

    def engage(self, s: tuple[float, ...], ref: Ref) -> Any: ...

    def step(self, s: tuple[float, ...], ref: Ref, state: Any, dt: float
             ) -> tuple[LawOutput, Any]: ...  # fmt: skip

    def attitude(self, s: tuple[float, ...], phi_d: Jet, theta_d: Jet, psi_d: Jet, w_r: float
                 ) -> tuple[float, float, float]: ...  # fmt: skip
