"""Allocation: U1..U4 to rotor speeds through the inverse of Eq. 2, with a saturation policy. Pure.

Policy (stated once, here): rotor speeds must lie in [omega_min, omega_max]. Each rotor's w_i^2 is
the sum of a thrust part (U1), a roll/pitch part (U2, U3) and a yaw part (U4), as
sitl.mixing.split_inverse gives them for the airframe in use ([rotor] airframe).
Priority: roll/pitch first, then thrust, then yaw.
1. Roll/pitch is kept whole if the rotor range can hold its spread at all; otherwise it is scaled
   down (direction kept) until it fits.
2. Thrust is then moved, by as little as possible, so that thrust plus roll/pitch fits.
3. Yaw gets the largest scale in [0, 1] that still fits.
This is the order of PX4's sequential desaturation (ControlAllocationSequentialDesaturation:
roll/pitch, then thrust, then yaw). Thrust before roll/pitch was tried and rejected: when the
thrust demand reaches the limit it leaves no differential thrust, attitude control is lost and
the paper's spiral crashes within 3 s (measured with this project's runner). Yaw goes last: its
authority is the weakest (kb = 3.4e-7 N m against l kt = 6.7e-7 N m per (rad/s)^2 of rotor
speed squared) and losing it does not tip the vehicle.
"""

from __future__ import annotations

from math import sqrt
from typing import NamedTuple

from quadlink.sitl.mixing import AIRFRAMES, Airframe, Rotor4, split_inverse
from quadlink.sitl.params import Rotors, Table1


class Allocation(NamedTuple):
    """Rotor speeds [rad/s] and the fraction kept of each part (1.0 = delivered as asked)."""

    w: tuple[float, float, float, float]
    thrust_scale: float  # U1 delivered / U1 asked
    rp_scale: float  # roll/pitch part kept
    yaw_scale: float  # yaw part kept

    @property
    def saturated(self) -> bool:
        """Any input was not delivered as asked."""
        return self.thrust_scale != 1.0 or self.rp_scale != 1.0 or self.yaw_scale != 1.0


def _max_scale(base: Rotor4, part: Rotor4, lo: float, hi: float) -> float:
    """Largest s in [0, 1] with lo <= base_i + s part_i <= hi for all i (base itself feasible)."""
    s = 1.0
    for i in range(4):
        b, q = base[i], part[i]
        if q > 0.0 and b + q > hi:
            s = min(s, (hi - b) / q)
        elif q < 0.0 and b + q < lo:
            s = min(s, (lo - b) / q)
    return max(0.0, s)


def allocate(U1: float, U2: float, U3: float, U4: float, p: Table1, r: Rotors) -> Allocation:
    """Rotor speeds for (U1 [N], U2 [N], U3 [N], U4 [N m]) under the policy of the module."""
    return allocate_squared(U1, U2, U3, U4, p, AIRFRAMES[r.airframe], r.omega_min**2,
                            r.omega_max**2)  # fmt: skip


def allocate_squared(U1: float, U2: float, U3: float, U4: float, p: Table1, af: Airframe,
                     lo: float, hi: float) -> Allocation:  # fmt: skip
    """allocate for airframe af with each w_i^2 in [lo, hi] [(rad/s)^2] (controller.kernel
    compiles this)."""
    T_asked, rp, yaw = split_inverse(U1, U2, U3, U4, p, af)
    rp_max, rp_min = max(rp), min(rp)
    spread = rp_max - rp_min
    rp_scale = 1.0 if spread <= hi - lo else (hi - lo) / spread
    if rp_scale != 1.0:
        rp = (rp[0] * rp_scale, rp[1] * rp_scale, rp[2] * rp_scale, rp[3] * rp_scale)
        rp_max, rp_min = rp_max * rp_scale, rp_min * rp_scale
    # The thrust range that keeps every rotor in range with the roll/pitch part.
    T = min(hi - rp_max, max(lo - rp_min, T_asked))
    thrust_scale = 1.0 if T_asked == T else (T / T_asked if T_asked > 0.0 else 0.0)
    base = (T + rp[0], T + rp[1], T + rp[2], T + rp[3])
    ys = _max_scale(base, yaw, lo, hi)
    w = (
        sqrt(min(hi, max(lo, base[0] + ys * yaw[0]))),
        sqrt(min(hi, max(lo, base[1] + ys * yaw[1]))),
        sqrt(min(hi, max(lo, base[2] + ys * yaw[2]))),
        sqrt(min(hi, max(lo, base[3] + ys * yaw[3]))),
    )
    return Allocation(w, thrust_scale, rp_scale, ys)
