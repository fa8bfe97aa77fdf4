"""[sweep]: the seeded uncertainty quadlink sweep draws each vehicle from (quadlink.sweep). Pure."""

from __future__ import annotations

from dataclasses import dataclass

from quadlink.common.schema import param


@dataclass(frozen=True, slots=True)
class Uncertainty:
    """[sweep]: what varies from seed to seed, each drawn uniformly (relative spreads: the
    factor is 1 + U(-spread, spread)); the controller keeps the nominal model ([plant])."""

    mass: float = param(0.10, "1", lo=0.0, hi=0.9)
    inertia: float = param(0.15, "1", lo=0.0, hi=0.9, doc="Ix, Iy, Iz each")
    thrust: float = param(0.05, "1", lo=0.0, hi=0.9, doc="kt")
    drag_torque: float = param(0.10, "1", lo=0.0, hi=0.9, doc="kb")
    drag: float = param(0.30, "1", lo=0.0, hi=0.9, doc="k1..k6 each")
    motor_tau_max_s: float = param(0.03, "s", lo=0.0, doc="motor lag from U(0, max)")
    w20_max_m_s: float = param(10.0, "m/s", lo=0.0, doc="Dryden W20 from U(0, max)")
    mean_wind_max_m_s: float = param(5.0, "m/s", lo=0.5, doc="mean wind from U(0.5, max)")
    table3_scale_max: float = param(1.5, "1", lo=0.0, doc="Table 3's d times U(0, max)")
    noise_scale_max: float = param(1.0, "1", lo=0.0, doc="sensor noise times U(0, max)")
    com_m: float = param(
        0.01,
        "m",
        lo=0.0,
        hi=0.1,
        doc="centre of mass off the rotors' centre, U(-max, max) on x and y",
    )
    # Standard deviations at scale 1, white at the control rate: a motion-capture or RTK-grade
    # position and velocity, an attitude estimate and a MEMS gyro's rate noise.
    noise_pos_m: float = param(0.01, "m", lo=0.0)
    noise_angle_rad: float = param(0.002, "rad", lo=0.0)
    noise_vel_m_s: float = param(0.02, "m/s", lo=0.0)
    noise_rate_rad_s: float = param(0.005, "rad/s", lo=0.0)
