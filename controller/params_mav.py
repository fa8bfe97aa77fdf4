"""The vehicle's MAVLink parameters: names, types, values, validation. Pure.

Two families:
- quadlink's own, REAL32: every field of [gains] (Table 2 and the hybrid controller's open choices)
  is QL_<FIELD>, every field of [pid] PID_<FIELD> and every field of [geometric] GEO_<FIELD>,
  upper case, at most 16 characters (a few are abbreviated, see ALIASES); QL_CTRL picks the law (0
  hybrid, 1 PID, 2 the plug-in the vehicle was started with, 3 geometric) and QL_SCENARIO what
  AUTO.MISSION flies without a mission (0 fixed point, 1 take-off, 2 spiral). Booleans are 0/1 and
  the switching function is 0 (sign) or 1 (sat).
- a plug-in law's own (controller.flight.Plugin), REAL32, last: each of its parameters by its
  name upper-cased (the law's names are at most 16 characters, controller.flight.PARAM_NAME).
- PX4's, by PX4's name, type and unit (PX4_PARAMS): each is a field of [vehicle] or [failsafe]
  and does what it does in PX4 (the field's doc says how here), or a read-only constant that
  says what this vehicle is (QGroundControl's setup checks read them).
INT32 values travel byte-wise in the float field, as PX4 sends them and says in
AUTOPILOT_VERSION (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE); a PARAM_SET of an INT32
parameter is read byte-wise when typed INT32 and as its number when typed REAL32 (a client that
casts). A value the configuration would refuse is refused.
"""

from __future__ import annotations

import struct
from collections.abc import Mapping
from dataclasses import fields, replace
from typing import Any, NamedTuple

from quadlink.common import mavlink_enums as mav
from quadlink.common.schema import ConfigError, validate
from quadlink.controller.params import (
    BatteryConfig,
    Failsafe,
    GeometricGains,
    PidGains,
    Table2,
    VehicleConfig,
)

REAL32, INT32 = mav.MAV_PARAM_TYPE_REAL32, mav.MAV_PARAM_TYPE_INT32
CONTROLLER_CODES = ("hybrid", "pid", "plugin", "geometric")  # a Law's family
SCENARIO_CODES = ("fixed-point", "takeoff", "spiral")
SWITCHING_CODES = ("sign", "sat")
ALIASES = {"attitude_filter_wn": "ATT_WN", "attitude_feedforward": "ATT_FF",
           "boundary_layer": "BL_WIDTH", "integral_limit": "INT_LIM"}  # fmt: skip


class Px4Param(NamedTuple):
    """One of PX4's parameters: the [table] field it is, or a constant (table "")."""

    name: str
    type: int
    table: str = ""  # "vehicle", "failsafe" or "battery"
    field: str = ""
    codes: tuple[str, ...] = ()  # an enum: PX4's value i is the field's choice codes[i]
    value: int = 0  # a constant's value


# PX4's values of its enums (PX4-Autopilot's parameter definitions); "" is one not offered here.
NAV_DLL_ACT = ("continue", "hold", "return", "land", "", "terminate", "disarm")
GF_ACTION = ("none", "warning", "hold", "return", "terminate", "land")
COM_LOW_BAT_ACT = ("warning", "", "land", "return")
FLW_TGT_ALT_M = ("constant", "terrain", "target")
PX4_PARAMS = (
    Px4Param("MIS_TAKEOFF_ALT", REAL32, "vehicle", "takeoff_alt_m"),
    Px4Param("COM_DISARM_PRFLT", REAL32, "vehicle", "disarm_preflight_s"),
    Px4Param("COM_DISARM_LAND", REAL32, "vehicle", "disarm_land_s"),
    Px4Param("MPC_XY_CRUISE", REAL32, "vehicle", "cruise_speed"),
    Px4Param("MPC_XY_VEL_MAX", REAL32, "vehicle", "vel_max_xy"),
    Px4Param("MPC_Z_VEL_MAX_UP", REAL32, "vehicle", "vel_max_up"),
    Px4Param("MPC_Z_VEL_MAX_DN", REAL32, "vehicle", "vel_max_down"),
    Px4Param("MPC_VEL_MANUAL", REAL32, "vehicle", "manual_speed"),
    Px4Param("MPC_TKO_SPEED", REAL32, "vehicle", "takeoff_speed"),
    Px4Param("MPC_LAND_SPEED", REAL32, "vehicle", "land_speed"),
    Px4Param("NAV_ACC_RAD", REAL32, "vehicle", "acceptance_radius_m"),
    Px4Param("RTL_RETURN_ALT", REAL32, "vehicle", "rtl_return_alt_m"),
    Px4Param("RTL_DESCEND_ALT", REAL32, "vehicle", "rtl_descend_alt_m"),
    Px4Param("FLW_TGT_HT", REAL32, "vehicle", "follow_height_m"),
    Px4Param("FLW_TGT_DST", REAL32, "vehicle", "follow_distance_m"),
    Px4Param("FLW_TGT_FA", REAL32, "vehicle", "follow_angle_deg"),
    Px4Param("FLW_TGT_ALT_M", INT32, "vehicle", "follow_altitude", FLW_TGT_ALT_M),
    Px4Param("FLW_TGT_MAX_VEL", REAL32, "vehicle", "follow_max_vel"),
    Px4Param("FLW_TGT_RS", REAL32, "vehicle", "follow_responsiveness"),
    Px4Param("NAV_DLL_ACT", INT32, "failsafe", "gcs_loss_action", NAV_DLL_ACT),
    Px4Param("COM_DL_LOSS_T", INT32, "failsafe", "gcs_loss_timeout_s"),
    Px4Param("GF_ACTION", INT32, "failsafe", "fence_action", GF_ACTION),
    Px4Param("GF_MAX_HOR_DIST", REAL32, "failsafe", "fence_radius_m"),
    Px4Param("GF_MAX_VER_DIST", REAL32, "failsafe", "fence_alt_m"),
    Px4Param("SYS_FAILURE_EN", INT32, "failsafe", "failure_injection"),
    Px4Param("BAT1_N_CELLS", INT32, "battery", "cells"),
    Px4Param("BAT1_CAPACITY", REAL32, "battery", "capacity_mah"),
    Px4Param("BAT1_V_CHARGED", REAL32, "battery", "v_charged"),
    Px4Param("BAT1_V_EMPTY", REAL32, "battery", "v_empty"),
    Px4Param("BAT1_R_INTERNAL", REAL32, "battery", "r_internal"),
    Px4Param("BAT_LOW_THR", REAL32, "battery", "low_thr"),
    Px4Param("BAT_CRIT_THR", REAL32, "battery", "crit_thr"),
    Px4Param("BAT_EMERGEN_THR", REAL32, "battery", "emergen_thr"),
    Px4Param("COM_LOW_BAT_ACT", INT32, "battery", "low_action", COM_LOW_BAT_ACT),
    # What the vehicle is. SYS_AUTOSTART 4001: PX4's generic quadcopter airframe. The sensor
    # ids (nonzero: calibrated) are the values PX4's SITL gives its simulated IMU and
    # magnetometer. COM_RC_IN_MODE 1: no RC, MAVLink only.
    Px4Param("SYS_AUTOSTART", INT32, value=4001),
    Px4Param("SYS_HITL", INT32, value=0),
    Px4Param("SYS_HAS_MAG", INT32, value=1),
    Px4Param("CAL_ACC0_ID", INT32, value=1310988),
    Px4Param("CAL_GYRO0_ID", INT32, value=1310988),
    Px4Param("CAL_MAG0_ID", INT32, value=197388),
    Px4Param("COM_RC_IN_MODE", INT32, value=1),
)
PX4 = {p.name: p for p in PX4_PARAMS}


def _name(prefix: str, field: str) -> str:
    name = prefix + ALIASES.get(field, field).upper()
    assert len(name) <= 16, name
    return name


def parameter_names(plugin: Mapping[str, float] | None = None) -> list[str]:
    """Every parameter, in the order of their indices (plugin: a plug-in's parameters)."""
    names = [_name("QL_", f.name) for f in fields(Table2)]
    names += [_name("PID_", f.name) for f in fields(PidGains)]
    names += [_name("GEO_", f.name) for f in fields(GeometricGains)]
    return [*names, "QL_CTRL", "QL_SCENARIO", *PX4, *(k.upper() for k in plugin or {})]


def param_type(name: str) -> int:
    """MAV_PARAM_TYPE of a parameter."""
    return PX4[name].type if name in PX4 else REAL32


def to_wire(value: float, type_: int) -> float:
    """The float field of PARAM_VALUE: the value, or an INT32's bytes."""
    if type_ == INT32:
        return struct.unpack("<f", struct.pack("<i", int(value)))[0]
    return float(value)


def from_wire(param_value: float, sent_type: int, type_: int) -> float:
    """The value a PARAM_SET asks for (see the module docstring for INT32)."""
    if type_ == INT32 and sent_type == INT32:
        return float(struct.unpack("<i", struct.pack("<f", param_value))[0])
    return param_value


def _encode(v: Any, field: str) -> float:
    if field == "switching":
        return float(SWITCHING_CODES.index(v))
    return float(v)


def _px4_value(p: Px4Param, tables: dict[str, Any]) -> float:
    if not p.table:
        return float(p.value)
    v = getattr(tables[p.table], p.field)
    if p.codes:
        return float(p.codes.index(v))
    return float(round(v)) if p.type == INT32 else float(v)


def values(gains: Table2, pid: PidGains, controller: str, scenario: str,
           failsafe: Failsafe | None = None, vehicle: VehicleConfig | None = None,
           battery: BatteryConfig | None = None, plugin: Mapping[str, float] | None = None,
           geo: GeometricGains | None = None) -> dict[str, float]:  # fmt: skip
    """Every parameter's value, in the order of their indices (INT32 ones as numbers; to_wire
    encodes them)."""
    out = {_name("QL_", f.name): _encode(getattr(gains, f.name), f.name) for f in fields(gains)}
    out.update({_name("PID_", f.name): float(getattr(pid, f.name)) for f in fields(pid)})
    geo = geo or GeometricGains()
    out.update({_name("GEO_", f.name): float(getattr(geo, f.name)) for f in fields(geo)})
    out["QL_CTRL"] = float(CONTROLLER_CODES.index(controller))
    out["QL_SCENARIO"] = float(SCENARIO_CODES.index(scenario))
    tables = {"failsafe": failsafe or Failsafe(), "vehicle": vehicle or VehicleConfig(),
              "battery": battery or BatteryConfig()}  # fmt: skip
    out.update({p.name: _px4_value(p, tables) for p in PX4_PARAMS})
    out.update({k.upper(): float(v) for k, v in (plugin or {}).items()})
    return out


def apply_px4(name: str, value: float, table: Any) -> Any:
    """`table` (the one PX4[name].table names) with one of PX4's parameters set; ConfigError
    (naming it) if refused, a constant included."""
    p = PX4[name]
    if not p.table:
        raise ConfigError(f"{name} is read-only here: it says what this vehicle is")
    if value != value or value in (float("inf"), float("-inf")):
        raise ConfigError(f"{name} = {value}: must be a finite number")
    if p.type == INT32 and value != int(value):
        raise ConfigError(f"{name} = {value:g}: must be a whole number")
    if p.codes:
        offered = [f"{i} {c}" for i, c in enumerate(p.codes) if c]
        if value != int(value) or not 0 <= int(value) < len(p.codes) or not p.codes[int(value)]:
            raise ConfigError(f"{name} = {value:g}: must be one of {', '.join(offered)}")
        new: Any = p.codes[int(value)]
    else:
        new = value
    if isinstance(getattr(table, p.field), bool):
        if value not in (0.0, 1.0):
            raise ConfigError(f"{name} = {value:g}: must be 0 or 1")
        new = value == 1.0
    elif isinstance(getattr(table, p.field), int) and not p.codes:
        new = int(value)
    changed = replace(table, **{p.field: new})
    try:
        validate(changed, p.table)
        check = getattr(changed, "check", None)
        if check is not None:
            check(p.table)
    except ConfigError as e:
        raise ConfigError(f"{name}: {e}") from None
    return changed


def _code(value: float, codes: tuple[str, ...], name: str) -> str:
    if value != int(value) or not 0 <= int(value) < len(codes):
        raise ConfigError(f"{name} = {value:g}: must be one of 0..{len(codes) - 1} "
                          f"({', '.join(codes)})")  # fmt: skip
    return codes[int(value)]


class Tables(NamedTuple):
    """What quadlink's own parameters set: the gain tables, the law and the scenario."""

    gains: Table2
    pid: PidGains
    controller: str  # one of CONTROLLER_CODES
    scenario: str  # one of SCENARIO_CODES
    geo: GeometricGains = GeometricGains()


_PREFIXES = {"QL_": ("gains", "gains"), "PID_": ("pid", "pid"), "GEO_": ("geo", "geometric")}


def apply(name: str, value: float, t: Tables) -> Tables:
    """The tables with one parameter set; ConfigError (naming it) if refused."""
    if value != value or value in (float("inf"), float("-inf")):
        raise ConfigError(f"{name} = {value}: must be a finite number")
    if name == "QL_CTRL":
        return t._replace(controller=_code(value, CONTROLLER_CODES, name))
    if name == "QL_SCENARIO":
        return t._replace(scenario=_code(value, SCENARIO_CODES, name))
    for prefix, (attr, table) in _PREFIXES.items():
        obj = getattr(t, attr)
        for f in fields(obj):
            if _name(prefix, f.name) != name:
                continue
            default = getattr(obj, f.name)
            if f.name == "switching":
                new: Any = _code(value, SWITCHING_CODES, name)
            elif isinstance(default, bool):
                new = bool(_code(value, ("0", "1"), name) == "1")
            else:
                new = value
            changed = replace(obj, **{f.name: new})
            try:
                validate(changed, table)
            except ConfigError as e:
                raise ConfigError(f"{name}: {e}") from None
            return t._replace(**{attr: changed})
    raise KeyError(name)
