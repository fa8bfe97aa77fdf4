"""Controller parameters: Table 2 and what the paper leaves open (attitude gains, switching
function, tilt limit, attitude-reference filter), and the PID baseline's gains. Pure.

Symbol     Code         Meaning                                              Unit
lambda1..3 lambda1..3   sliding-surface slopes (sigma = lambda e + e_dot)    1/s
M1..M3     M1..M3       switching gains; M > D suffices (Theorems 1-3)       m/s^2
gamma      gamma        adaptive-estimate decay, xi_dot = sigma - gamma xi   1/s (paper-notes 6)
"""

from __future__ import annotations

from dataclasses import dataclass

from quadlink.common.schema import ConfigError, param


@dataclass(frozen=True, slots=True)
class Table2:
    """Hybrid controller gains: Table 2, plus the choices the paper leaves open."""

    lambda1: float = param(1.0, "1/s", lo=0.0, lo_open=True)
    lambda2: float = param(1.0, "1/s", lo=0.0, lo_open=True)
    lambda3: float = param(1.0, "1/s", lo=0.0, lo_open=True)
    M1: float = param(3.0, "m/s^2", lo=0.0)
    M2: float = param(1.0, "m/s^2", lo=0.0)
    M3: float = param(4.0, "m/s^2", lo=0.0)
    gamma: float = param(1.0, "1/s", lo=0.0)  # used for x and y (paper-notes 6)
    # paper-notes 9: "sign" is the paper's form; "sat" is sat(sigma / boundary_layer).
    switching: str = param("sign", choices=("sign", "sat"))
    boundary_layer: float = param(0.1, "m/s", lo=0.0, lo_open=True)
    # paper-notes 8: Eqs. 27, 30, 31 leave e_ddot + kd e_dot + kp e = 0; the paper's gains are 1.
    kp_phi: float = param(1.0, "1/s^2", lo=0.0, lo_open=True)
    kd_phi: float = param(1.0, "1/s", lo=0.0, lo_open=True)
    kp_theta: float = param(1.0, "1/s^2", lo=0.0, lo_open=True)
    kd_theta: float = param(1.0, "1/s", lo=0.0, lo_open=True)
    kp_psi: float = param(1.0, "1/s^2", lo=0.0, lo_open=True)
    kd_psi: float = param(1.0, "1/s", lo=0.0, lo_open=True)
    # paper-notes 7: tilt limit (horizontal demand scaled, direction kept) and a floor on a_z.
    tilt_max_deg: float = param(70.0, "deg", lo=0.0, lo_open=True, hi=89.0)
    a_z_min: float = param(1.0, "m/s^2", lo=0.0, lo_open=True)
    # paper-notes 7: phi_d, theta_d = flatness feedforward from the reference (jerk, snap) plus
    # the feedback remainder through a critically damped third-order filter of bandwidth wn.
    attitude_filter_wn: float = param(20.0, "rad/s", lo=0.0, lo_open=True)
    attitude_feedforward: bool = param(True)
    # paper-notes 7: the most thrust the position laws ask; the horizontal demand gives way to
    # the vertical, as PX4's position controller gives it what the vertical leaves. 0: none.
    thrust_max: float = param(0.0, "N", lo=0.0, doc="0: no limit (the paper's)")


@dataclass(frozen=True, slots=True)
class PidGains:
    """Cascaded PID baseline (controller/pid.py): PX4's multicopter defaults where they apply."""

    kp_pos_xy: float = param(0.95, "1/s", lo=0.0)  # MPC_XY_P
    kp_pos_z: float = param(1.0, "1/s", lo=0.0)  # MPC_Z_P
    kp_vel_xy: float = param(1.8, "1/s", lo=0.0)  # MPC_XY_VEL_P_ACC
    ki_vel_xy: float = param(0.4, "1/s^2", lo=0.0)  # MPC_XY_VEL_I_ACC
    kp_vel_z: float = param(4.0, "1/s", lo=0.0)  # MPC_Z_VEL_P_ACC
    ki_vel_z: float = param(2.0, "1/s^2", lo=0.0)  # MPC_Z_VEL_I_ACC
    vel_max_xy: float = param(12.0, "m/s", lo=0.0, lo_open=True)  # MPC_XY_VEL_MAX
    vel_max_up: float = param(3.0, "m/s", lo=0.0, lo_open=True)  # MPC_Z_VEL_MAX_UP
    vel_max_down: float = param(1.5, "m/s", lo=0.0, lo_open=True)  # MPC_Z_VEL_MAX_DN
    k_att: float = param(6.5, "1/s", lo=0.0)  # MC_ROLL_P = MC_PITCH_P
    k_rate: float = param(20.0, "1/s", lo=0.0)  # rate loop bandwidth (PX4's rate PID, as P)
    k_yaw: float = param(2.8, "1/s", lo=0.0)  # MC_YAW_P
    k_rate_yaw: float = param(10.0, "1/s", lo=0.0)
    integral_limit: float = param(2.0, "m/s^2", lo=0.0)
    tilt_max_deg: float = param(70.0, "deg", lo=0.0, lo_open=True, hi=89.0)
    a_z_min: float = param(1.0, "m/s^2", lo=0.0, lo_open=True)


@dataclass(frozen=True, slots=True)
class GeometricGains:
    """The geometric law on SE(3) (controller/geometric.py): gains as bandwidths (K = wn^2,
    2 zeta wn) and the limits Lee's model leaves out; the module says how they were chosen."""

    pos_wn_xy: float = param(2.5, "rad/s", lo=0.0, lo_open=True)
    pos_zeta_xy: float = param(1.0, "1", lo=0.0, lo_open=True)
    pos_wn_z: float = param(3.0, "rad/s", lo=0.0, lo_open=True)
    pos_zeta_z: float = param(1.0, "1", lo=0.0, lo_open=True)
    att_wn: float = param(15.0, "rad/s", lo=0.0, lo_open=True)  # roll and pitch
    att_zeta: float = param(1.0, "1", lo=0.0, lo_open=True)
    yaw_wn: float = param(4.0, "rad/s", lo=0.0, lo_open=True)
    yaw_zeta: float = param(1.0, "1", lo=0.0, lo_open=True)
    a_max: float = param(15.0, "m/s^2", lo=0.0, lo_open=True,
                         doc="the position feedback's acceleration, in norm")  # fmt: skip
    tilt_max_deg: float = param(70.0, "deg", lo=0.0, lo_open=True, hi=89.0)
    a_z_min: float = param(1.0, "m/s^2", lo=0.0, lo_open=True)


@dataclass(frozen=True, slots=True)
class Failsafe:
    """[failsafe]: what the vehicle does when its ground station goes silent while armed."""

    gcs_loss_action: str = param(
        "return", choices=("continue", "hold", "return", "land", "terminate", "disarm"),
        doc="NAV_DLL_ACT: continue (PX4's disabled), hold, return, land, terminate (motors "
        "off), disarm (motors off)",
    )  # fmt: skip
    gcs_loss_timeout_s: float = param(10.0, "s", lo=0.0, lo_open=True,
                                      doc="COM_DL_LOSS_T (whole seconds on the wire)")  # fmt: skip
    # Geofence around home, 0 = off: setpoints are clamped into it and a breach triggers
    # fence_action.
    fence_radius_m: float = param(0.0, "m", lo=0.0, doc="GF_MAX_HOR_DIST")
    fence_alt_m: float = param(0.0, "m", lo=0.0, doc="GF_MAX_VER_DIST")
    failure_injection: bool = param(
        False, doc="SYS_FAILURE_EN: MAV_CMD_INJECT_FAILURE is obeyed (controller.failures: "
        "motors off or slow; GPS off; gyro, accelerometer, magnetometer, barometer off, stuck "
        "or garbage; battery empty)",
    )  # fmt: skip
    failure_seed: int = param(0, lo=0, doc="the seed of injected sensor garbage: each sample "
                              "is a function of it, the sensor and the sample's time")  # fmt: skip
    motor_slow_thrust: float = param(0.5, lo=0.0, hi=1.0, doc="the fraction of the thrust "
                                     "asked that a motor injected slow gives")  # fmt: skip
    fence_action: str = param(
        "return", choices=("none", "warning", "hold", "return", "terminate", "land"),
        doc="GF_ACTION on a breach: none, warning (STATUSTEXT only), hold, return, terminate "
        "(motors off), land",
    )  # fmt: skip
    # A plug-in law that fails (raises, gives NaN or the wrong shape, overruns) hands over to
    # the built-in law (controller.flight.guarded_step); then this, as PX4 falls back when its
    # controller's output is unusable.
    law_failure_action: str = param(
        "land", choices=("continue", "hold", "return", "land", "terminate"),
        doc="a plug-in law failed in flight: the built-in law takes over and continues the "
        "flight, holds, returns or lands; terminate: motors off",
    )  # fmt: skip
    law_overrun_periods: int = param(
        10, lo=1, doc="a plug-in law whose step takes longer than the control period this many "
        "periods running has failed"
    )  # fmt: skip


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    """[vehicle]: how the vehicle presents itself to ground stations, and the PX4 behaviour it
    emulates where that has a meaning here (each field names the PX4 parameter it is)."""

    autopilot: str = param(
        "px4",
        choices=("px4", "generic"),
        doc="HEARTBEAT autopilot: px4 (PX4's identity, modes, take-off) or generic",
    )
    takeoff_alt_m: float = param(2.5, "m", lo=0.0, lo_open=True, doc="MIS_TAKEOFF_ALT")
    disarm_preflight_s: float = param(
        10.0, "s", doc="COM_DISARM_PRFLT: armed on the ground this long without a take-off "
        "disarms; <= 0: never"
    )  # fmt: skip
    disarm_land_s: float = param(
        2.0, "s", doc="COM_DISARM_LAND: on the ground this long after a landing disarms; < 0: "
        "never"
    )  # fmt: skip
    # Speeds are the peak speeds of the legs the modes fly (septic segments, rest to rest).
    cruise_speed: float = param(2.0, "m/s", lo=0.0, lo_open=True,
                                doc="MPC_XY_CRUISE: go-to, return and mission legs")  # fmt: skip
    vel_max_xy: float = param(
        12.0, "m/s", lo=0.0, lo_open=True, doc="MPC_XY_VEL_MAX: caps offboard and any speed asked"
    )
    vel_max_up: float = param(3.0, "m/s", lo=0.0, lo_open=True, doc="MPC_Z_VEL_MAX_UP")
    vel_max_down: float = param(1.5, "m/s", lo=0.0, lo_open=True, doc="MPC_Z_VEL_MAX_DN")
    manual_speed: float = param(10.0, "m/s", lo=0.0, lo_open=True,
                                doc="MPC_VEL_MANUAL: position mode's full stick")  # fmt: skip
    takeoff_speed: float = param(1.0, "m/s", lo=0.0, lo_open=True,
                                 doc="MPC_TKO_SPEED: take-off climb")  # fmt: skip
    land_speed: float = param(0.7, "m/s", lo=0.0, lo_open=True,
                              doc="MPC_LAND_SPEED: descent below rtl_descend_alt_m")  # fmt: skip
    acceptance_radius_m: float = param(
        0.5, "m", lo=0.0, lo_open=True, doc="NAV_ACC_RAD: a mission waypoint without its own "
        "acceptance radius is reached this close"
    )  # fmt: skip
    rtl_return_alt_m: float = param(
        0.0, "m", lo=0.0, doc="RTL_RETURN_ALT: a return climbs to at least this high above home "
        "first (PX4's 60 m is for real airspace; 0 returns at the current altitude)"
    )  # fmt: skip
    rtl_descend_alt_m: float = param(
        30.0, "m", lo=2.0, doc="RTL_DESCEND_ALT: above home a return comes down at "
        "vel_max_down to this height, then at land_speed"
    )  # fmt: skip
    # Follow-me (AUTO.FOLLOW_TARGET, controller.follow), PX4's FLW_TGT_* and their defaults.
    follow_height_m: float = param(8.0, "m", lo=1.0, doc="FLW_TGT_HT: above home (or above the "
                                   "target, follow_altitude target)")  # fmt: skip
    follow_distance_m: float = param(8.0, "m", lo=1.0, doc="FLW_TGT_DST: from the target")
    follow_angle_deg: float = param(180.0, "deg", lo=-180.0, hi=180.0, doc="FLW_TGT_FA: where "
                                    "round the target, clockwise from its course: 0 in front, "
                                    "90 right, 180 behind")  # fmt: skip
    follow_altitude: str = param(
        "constant", choices=("constant", "terrain", "target"),
        doc="FLW_TGT_ALT_M: constant (follow_height_m above home), terrain (the same here: the "
        "ground is flat), target (follow_height_m above the target's altitude)",
    )  # fmt: skip
    follow_max_vel: float = param(5.0, "m/s", lo=0.0, lo_open=True, hi=20.0,
                                  doc="FLW_TGT_MAX_VEL: how fast the vehicle circles the target "
                                  "to a new angle")  # fmt: skip
    follow_responsiveness: float = param(0.1, lo=0.0, hi=1.0, doc="FLW_TGT_RS: how much of its "
                                         "old velocity estimate the target keeps at each "
                                         "message (0: the newest only)")  # fmt: skip


@dataclass(frozen=True, slots=True)
class BatteryConfig:
    """[battery]: the simulated pack (controller.battery) and PX4's low-battery failsafe (each
    field names the PX4 parameter it is)."""

    cells: int = param(4, lo=1, hi=10, doc="BAT1_N_CELLS: LiPo cells in series")
    capacity_mah: float = param(5000.0, "mAh", lo=0.0, lo_open=True, doc="BAT1_CAPACITY")
    v_charged: float = param(4.05, "V", lo=0.0, lo_open=True, doc="BAT1_V_CHARGED: a full "
                             "cell, open circuit")  # fmt: skip
    v_empty: float = param(3.6, "V", lo=0.0, lo_open=True, doc="BAT1_V_EMPTY: an empty cell")
    r_internal: float = param(0.03, "ohm", lo=0.0, doc="BAT1_R_INTERNAL: the pack's")
    efficiency: float = param(0.7, lo=0.0, lo_open=True, hi=1.0,
                              doc="motors and ESCs, shaft power over electrical")  # fmt: skip
    idle_w: float = param(5.0, "W", lo=0.0, doc="drawn while armed besides the motors")
    low_thr: float = param(0.15, lo=0.0, hi=1.0, doc="BAT_LOW_THR: a warning below this charge")
    crit_thr: float = param(0.07, lo=0.0, hi=1.0, doc="BAT_CRIT_THR: low_action's first step")
    emergen_thr: float = param(0.05, lo=0.0, hi=1.0, doc="BAT_EMERGEN_THR: land (unless warning)")
    low_action: str = param(
        "warning", choices=("warning", "land", "return"),
        doc="COM_LOW_BAT_ACT: warning (STATUSTEXT only), land at critical, or return at "
        "critical and land at emergency",
    )  # fmt: skip

    def check(self, where: str) -> None:
        """The thresholds in PX4's order and the cells' voltages the right way round."""
        if not self.emergen_thr <= self.crit_thr <= self.low_thr:
            raise ConfigError(f"[{where}] emergen_thr <= crit_thr <= low_thr must hold, got "
                              f"{self.emergen_thr}, {self.crit_thr}, {self.low_thr}")  # fmt: skip
        if not self.v_empty < self.v_charged:
            raise ConfigError(f"[{where}] v_empty must be below v_charged")
