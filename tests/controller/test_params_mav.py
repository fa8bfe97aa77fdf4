"""The gains as MAVLink parameters: names, values, refusals, and a set that does not jump."""

from __future__ import annotations

import pytest

from quadlink.common.schema import ConfigError
from quadlink.config import Config
from quadlink.controller.flight import control_init, control_step, make_laws
from quadlink.controller.params import PidGains, Table2
from quadlink.controller.params_mav import Tables, apply, parameter_names, values
from quadlink.controller.references import fixed_point
from quadlink.sitl.dynamics import State


def test_every_gain_is_a_distinct_short_parameter():
    names = parameter_names()
    assert len(names) == len(set(names)) and max(map(len, names)) <= 16
    v = values(Table2(), PidGains(), "hybrid", "spiral")
    assert set(v) == set(names) and v["QL_SCENARIO"] == 2.0 and v["QL_SWITCHING"] == 0.0


@pytest.mark.parametrize(
    ("name", "value", "needle"),
    [("QL_M3", -1.0, "gains.M3 = -1.0"), ("QL_LAMBDA1", float("nan"), "finite"),
     ("QL_CTRL", 4.0, "0..3"), ("QL_SWITCHING", 0.5, "0..1"), ("PID_K_ATT", -2.0, "pid.k_att"),
     ("GEO_ATT_WN", 0.0, "geometric.att_wn")],
)  # fmt: skip
def test_values_the_configuration_refuses_are_refused(name, value, needle):
    with pytest.raises(ConfigError, match=needle.replace(".", r"\.").replace("(", r"\(")):
        apply(name, value, Tables(Table2(), PidGains(), "hybrid", "spiral"))


def test_a_gain_change_in_hover_moves_the_commands_only_a_little():
    """PARAM_SET in the running loop keeps the controller state: in a settled hover (small
    errors) a 20 % change of lambda3 or M3 changes the rotor commands by far less than the
    hover speed (the laws' state is not reset, so nothing jumps but the gain's own term).
    And the change does act: 1 mm above the point and rising, a larger lambda3 or M3 pulls
    harder down, by the thrust m (delta lambda3 e6 + delta [M3 sat(sigma3 / w)]) of Theorem 1's
    law (Eqs. 5, 6; paper-notes 5, 9), the same on every rotor (roll, pitch, yaw untouched)."""
    cfg = Config()
    laws = make_laws("hybrid-bl", cfg.plant, cfg.gains, cfg.pid, cfg.rotor)
    s = State(x=1.0, y=2.0, z=5.001, z_dot=0.0005)
    ref = fixed_point(1.0, 2.0, 5.0, 0.0).r(0.0)
    e5, e6 = s.z - ref.z[0], s.z_dot - ref.z[1]
    c = control_init(laws, s, ref)
    before, c1 = control_step(laws, s, ref, c, 0.004)

    def pull(k: Table2) -> float:  # the gain-dependent part of the vertical acceleration asked
        sigma3 = k.lambda3 * e5 + e6
        return k.lambda3 * e6 + k.M3 * max(-1.0, min(1.0, sigma3 / k.boundary_layer))

    for name, value in (("QL_LAMBDA3", 1.2), ("QL_M3", 4.8)):
        t = apply(name, value, Tables(laws.gains, laws.pid, "hybrid", "spiral"))
        gains, pid, kind = t.gains, t.pid, t.controller
        changed = make_laws(kind, cfg.plant, gains, pid, cfg.rotor)
        after, _ = control_step(changed, s, ref, c, 0.004)
        dw = [a - b for a, b in zip(after.w, before.w, strict=True)]
        assert max(abs(d) for d in dw) < 5.0  # rad/s
        dU1 = after.U_asked[0] - before.U_asked[0]
        assert dU1 == pytest.approx(-laws.p.m * (pull(gains) - pull(laws.gains)), rel=1e-6), name
        assert dU1 < -1e-3 and after.U_asked[1:] == before.U_asked[1:], name  # N: it acted
        assert all(d < -0.05 for d in dw) and max(dw) - min(dw) < 1e-9, (name, dw)  # rad/s


def test_px4_parameters_have_px4_types_and_enum_values():
    """PX4's enums by PX4's numbers; INT32 ones travel byte-wise; constants are read-only."""
    from quadlink.controller.params import Failsafe, VehicleConfig
    from quadlink.controller.params_mav import (
        INT32,
        REAL32,
        apply_px4,
        from_wire,
        param_type,
        to_wire,
    )

    v = values(Table2(), PidGains(), "hybrid", "spiral", Failsafe(), VehicleConfig())
    assert (v["NAV_DLL_ACT"], v["COM_DL_LOSS_T"], v["GF_ACTION"]) == (2.0, 10.0, 3.0)  # returns
    assert v["SYS_AUTOSTART"] == 4001.0 and v["COM_RC_IN_MODE"] == 1.0
    assert v["CAL_ACC0_ID"] and v["CAL_GYRO0_ID"] and v["CAL_MAG0_ID"]
    assert (param_type("NAV_DLL_ACT"), param_type("MPC_XY_CRUISE")) == (INT32, REAL32)
    assert param_type("QL_M3") == REAL32
    wire = to_wire(4001, INT32)
    assert wire != 4001.0 and from_wire(wire, INT32, INT32) == 4001.0  # the int's bytes
    assert from_wire(3.0, REAL32, INT32) == 3.0  # a client that casts
    assert apply_px4("NAV_DLL_ACT", 3.0, Failsafe()).gcs_loss_action == "land"
    assert apply_px4("GF_ACTION", 2.0, Failsafe()).fence_action == "hold"
    assert apply_px4("MPC_XY_CRUISE", 5.0, VehicleConfig()).cruise_speed == 5.0
    with pytest.raises(ConfigError, match=r"one of 0 continue, 1 hold.*6 disarm"):
        apply_px4("NAV_DLL_ACT", 4.0, Failsafe())  # PX4's 4 is not offered here
    with pytest.raises(ConfigError, match="whole number"):
        apply_px4("COM_DL_LOSS_T", 2.5, Failsafe())
    with pytest.raises(ConfigError, match=r"failsafe\.gcs_loss_timeout_s"):
        apply_px4("COM_DL_LOSS_T", 0.0, Failsafe())
    with pytest.raises(ConfigError, match="read-only"):
        apply_px4("SYS_AUTOSTART", 4002.0, VehicleConfig())
    with pytest.raises(ConfigError, match=r"vehicle\.rtl_descend_alt_m"):
        apply_px4("RTL_DESCEND_ALT", 1.0, VehicleConfig())  # PX4's minimum is 2 m
    assert v["SYS_FAILURE_EN"] == 0.0
    assert apply_px4("SYS_FAILURE_EN", 1.0, Failsafe()).failure_injection is True
    with pytest.raises(ConfigError, match="0 or 1"):
        apply_px4("SYS_FAILURE_EN", 2.0, Failsafe())
    from quadlink.controller.params import BatteryConfig

    assert (v["COM_LOW_BAT_ACT"], v["BAT1_N_CELLS"], v["BAT_CRIT_THR"]) == (0.0, 4.0, 0.07)
    assert apply_px4("COM_LOW_BAT_ACT", 3.0, BatteryConfig()).low_action == "return"
    assert apply_px4("BAT1_N_CELLS", 6.0, BatteryConfig()).cells == 6
    with pytest.raises(ConfigError, match=r"BAT_CRIT_THR.*crit_thr <= low_thr"):
        apply_px4("BAT_CRIT_THR", 0.2, BatteryConfig())  # above BAT_LOW_THR
