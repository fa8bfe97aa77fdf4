"""A feedback-linearising PID for the paper's quadcopter (Eq. 1), as a quadlink plug-in law.

quadlink calls make_law(p, rotors, params) with the controller's model of the plant (Table 1),
the rotor limits and the parameters set ([law] in the configuration file, MAVLink PARAM_SET),
and flies what it returns each control period (quadlink.controller.law: engage, step).

Frame and units as quadlink's: z up, Z-Y-X Euler angles, SI. Per period, from state s and the
reference's jets (position, velocity, acceleration per axis):

  position  a = r'' + kd (r' - v) + kp (r - p) + ki integral(r - p) + (k1, k2, k3) v / m
            + (0, 0, g): the acceleration Eq. 1's translational rows must give, their drag
            cancelled; the integral takes out a constant disturbance (it integrates only
            within I_BAND of the reference, so a long leg does not wind it up, and is clamped
            to +-int_max).
            |a_xy| <= a_z tan(tilt_max) (direction kept), a_z >= A_Z_MIN.
  thrust    U1 = m |a|, along b3 = a / |a|: with Eq. 1's rotation at yaw psi,
            sin phi_d = (a_x sin psi - a_y cos psi) / |a|,
            tan theta_d = (a_x cos psi + a_y sin psi) / a_z.
  attitude  Eq. 1's rotational rows solved for U2, U3, U4 so that each angle error obeys
            e'' + kd_att e' + kp_att e = 0, the rates of phi_d and theta_d taken as their
            change over the last period (yaw: kp_yaw, kd_yaw, with the reference's yaw rate and
            acceleration fed forward): the coupling and rotational drag cancelled, the
            gyroscopic term (unknown to the law: it needs the rotor speeds) left to the loop.

Gains as bandwidths: the attitude loop (omega_n = 12 rad/s) six times faster than the position
loop (omega_n = 2 rad/s), so the position loop sees the attitude as followed.
"""

from __future__ import annotations

from collections.abc import Mapping
from math import asin, atan2, cos, hypot, isfinite, pi, radians, sin, tan
from typing import NamedTuple

from quadlink.controller.law import LawOutput
from quadlink.controller.references import Ref

A_Z_MIN = 1.0  # m/s^2: the least upward thrust acceleration asked (never a free fall)
I_BAND = 1.0  # m: the integrals integrate only this close to the reference

PD_PARAMS = {  # name: default (units in the comment)
    "pd_kp_xy": 4.0,  # 1/s^2   omega_n 2 rad/s, zeta 0.7
    "pd_kd_xy": 2.8,  # 1/s
    "pd_ki_xy": 0.5,  # 1/s^3
    "pd_kp_z": 4.0,  # 1/s^2
    "pd_kd_z": 3.2,  # 1/s     zeta 0.8
    "pd_ki_z": 1.0,  # 1/s^3
    "pd_int_max": 2.0,  # m s   each integral's clamp (anti-windup)
    "pd_kp_att": 144.0,  # 1/s^2  omega_n 12 rad/s
    "pd_kd_att": 20.0,  # 1/s    zeta 0.83
    "pd_kp_yaw": 16.0,  # 1/s^2
    "pd_kd_yaw": 8.0,  # 1/s
    "pd_tilt_max": 70.0,  # deg (the spiral asks 2.3 g: 64 deg)
}


class PdState(NamedTuple):
    """The position integrals [m s] and the last period's phi_d, theta_d [rad]."""

    ix: float
    iy: float
    iz: float
    phi_d: float
    theta_d: float


def _wrap(a: float) -> float:
    return (a + pi) % (2.0 * pi) - pi


class PdLaw:
    """The law (module docstring); its parameters in `params`."""

    name = "pd"
    internals = ("e_x", "e_y", "e_z", "e_psi", "tilt_d")  # m, m, m, rad, rad

    def __init__(self, p, rotors, params: Mapping[str, float]) -> None:
        self.p, self.rotors, self.params = p, rotors, dict(params)
        k = self.params
        self.kp = (k["pd_kp_xy"], k["pd_kp_xy"], k["pd_kp_z"])
        self.kd = (k["pd_kd_xy"], k["pd_kd_xy"], k["pd_kd_z"])
        self.ki = (k["pd_ki_xy"], k["pd_ki_xy"], k["pd_ki_z"])
        self.drag = (p.k1 / p.m, p.k2 / p.m, p.k3 / p.m)
        self.tan_tilt = tan(radians(k["pd_tilt_max"]))

    def engage(self, s: tuple[float, ...], ref: Ref) -> PdState:
        """Bumpless: the attitude asked starts at the vehicle's."""
        return PdState(0.0, 0.0, 0.0, s[3], s[4])

    def step(self, s: tuple[float, ...], ref: Ref, c: PdState, dt: float
             ) -> tuple[LawOutput, PdState]:  # fmt: skip
        p, k = self.p, self.params
        x, y, z, phi, theta, psi, vx, vy, vz, dphi, dtheta, dpsi = s
        e = (ref.x[0] - x, ref.y[0] - y, ref.z[0] - z)
        ev = (ref.x[1] - vx, ref.y[1] - vy, ref.z[1] - vz)
        lim = k["pd_int_max"]
        i = tuple(max(-lim, min(lim, ci + ei * dt)) if abs(ei) < I_BAND else ci
                  for ci, ei in zip(c[:3], e, strict=True))  # fmt: skip
        a = [r[2] + self.kd[j] * ev[j] + self.kp[j] * e[j] + self.ki[j] * i[j]
             + self.drag[j] * v for j, (r, v) in enumerate(((ref.x, vx), (ref.y, vy),
                                                             (ref.z, vz)))]  # fmt: skip
        a[2] = max(A_Z_MIN, a[2] + p.g)
        a_xy, a_xy_max = hypot(a[0], a[1]), a[2] * self.tan_tilt
        if a_xy > a_xy_max:
            a[0], a[1] = a[0] * a_xy_max / a_xy, a[1] * a_xy_max / a_xy
        norm = hypot(*a)
        phi_d = asin(max(-1.0, min(1.0, (a[0] * sin(psi) - a[1] * cos(psi)) / norm)))
        theta_d = atan2(a[0] * cos(psi) + a[1] * sin(psi), a[2])
        psi_d, dpsi_d, ddpsi_d = ref.psi
        e_psi = _wrap(psi_d - psi)

        Ix, Iy, Iz, l = p.Ix, p.Iy, p.Iz, p.l
        dphi_d, dtheta_d = (phi_d - c.phi_d) / dt, (theta_d - c.theta_d) / dt
        v_phi = k["pd_kp_att"] * (phi_d - phi) + k["pd_kd_att"] * (dphi_d - dphi)
        v_theta = k["pd_kp_att"] * (theta_d - theta) + k["pd_kd_att"] * (dtheta_d - dtheta)
        v_psi = ddpsi_d + k["pd_kp_yaw"] * e_psi + k["pd_kd_yaw"] * (dpsi_d - dpsi)
        U1 = p.m * norm
        U2 = (Ix * v_phi - dtheta * dpsi * (Iy - Iz) + l * p.k4 * dphi) / l
        U3 = (Iy * v_theta - dphi * dpsi * (Iz - Ix) + l * p.k5 * dtheta) / l
        U4 = (Iz * v_psi - dphi * dtheta * (Ix - Iy) + l * p.k6 * dpsi) / p.C
        tilt_d = hypot(phi_d, theta_d)
        return LawOutput((U1, U2, U3, U4), (phi_d, theta_d, psi_d),
                         (*e, e_psi, tilt_d)), PdState(*i, phi_d, theta_d)  # fmt: skip


def make_law(p, rotors, params: Mapping[str, float]) -> PdLaw:
    """The law with PD_PARAMS, those in `params` replaced; ValueError for an unknown name or
    a gain that is negative or not finite (quadlink then refuses the configuration or the
    PARAM_SET and says this)."""
    unknown = sorted(set(params) - set(PD_PARAMS))
    if unknown:
        raise ValueError(f"unknown parameter(s) {', '.join(unknown)}")
    merged = {**PD_PARAMS, **{n: float(v) for n, v in params.items()}}
    bad = [n for n, v in merged.items() if not (isfinite(v) and v >= 0.0)]
    if bad:
        raise ValueError(f"{', '.join(bad)} must be finite and >= 0")
    if not 0.0 < merged["pd_tilt_max"] < 90.0:
        raise ValueError("pd_tilt_max must be in (0, 90) deg")
    return PdLaw(p, rotors, merged)
