"""The controller's gains as MAVLink parameters: names, REAL32 values, validation. Pure.

Every field of [gains] (Table 2 and the hybrid controller's open choices) is a parameter named
QL_<FIELD> and every field of [pid] PID_<FIELD>, upper case, at most 16 characters (a few are
abbreviated, see ALIASES); QL_CTRL picks the law (0 hybrid, 1 PID) and QL_SCENARIO what AUTO.MISSION
flies (0 fixed point, 1 take-off, 2 spiral). Values are REAL32 on the wire, as MAVSDK,
QGroundControl and MAVProxy all read floats alike (DESIGN.md); booleans are 0/1 and the
switching function is 0 (sign) or 1 (sat). A value the configuration would refuse is refused.
"""

from __future__ import annotations

from dataclasses import fields, replace
from typing import Any

from quadlink.common.schema import ConfigError, validate
from quadlink.controller.params import Failsafe, PidGains, Table2, VehicleConfig

CONTROLLER_CODES = ("hybrid", "pid")
GCS_LOSS_CODES = ("continue", "return", "land")
SCENARIO_CODES = ("fixed-point", "takeoff", "spiral")
SWITCHING_CODES = ("sign", "sat")
# PX4's parameters, by PX4's name, that are fields of [vehicle] here (REAL32 in PX4 too).
VEHICLE_PARAMS = {"MIS_TAKEOFF_ALT": "takeoff_alt_m", "COM_DISARM_PRFLT": "disarm_preflight_s"}
ALIASES = {"attitude_filter_wn": "ATT_WN", "attitude_feedforward": "ATT_FF",
           "boundary_layer": "BL_WIDTH", "integral_limit": "INT_LIM"}  # fmt: skip


def _name(prefix: str, field: str) -> str:
    name = prefix + ALIASES.get(field, field).upper()
    assert len(name) <= 16, name
    return name


def parameter_names() -> list[str]:
    """Every parameter, in the order of their indices."""
    names = [_name("QL_", f.name) for f in fields(Table2)]
    names += [_name("PID_", f.name) for f in fields(PidGains)]
    return [*names, "QL_CTRL", "QL_SCENARIO", "FS_GCS_ACTION", "FS_GCS_TIMEOUT", "FS_FENCE_RADIUS",
            "FS_FENCE_ALT", *VEHICLE_PARAMS]  # fmt: skip


def _encode(v: Any, field: str) -> float:
    if field == "switching":
        return float(SWITCHING_CODES.index(v))
    return float(v)


def values(gains: Table2, pid: PidGains, controller: str, scenario: str,
           failsafe: Failsafe | None = None, vehicle: VehicleConfig | None = None
           ) -> dict[str, float]:  # fmt: skip
    """Every parameter's value as the wire carries it."""
    out = {_name("QL_", f.name): _encode(getattr(gains, f.name), f.name) for f in fields(gains)}
    out.update({_name("PID_", f.name): float(getattr(pid, f.name)) for f in fields(pid)})
    out["QL_CTRL"] = float(CONTROLLER_CODES.index(controller))
    out["QL_SCENARIO"] = float(SCENARIO_CODES.index(scenario))
    failsafe = failsafe or Failsafe()
    out["FS_GCS_ACTION"] = float(GCS_LOSS_CODES.index(failsafe.gcs_loss_action))
    out["FS_GCS_TIMEOUT"] = failsafe.gcs_loss_timeout_s
    out["FS_FENCE_RADIUS"] = failsafe.fence_radius_m
    out["FS_FENCE_ALT"] = failsafe.fence_alt_m
    vehicle = vehicle or VehicleConfig()
    out.update({name: float(getattr(vehicle, key)) for name, key in VEHICLE_PARAMS.items()})
    return out


def apply_vehicle(name: str, value: float, vehicle: VehicleConfig) -> VehicleConfig:
    """vehicle with one of VEHICLE_PARAMS set; ConfigError (naming it) if refused."""
    changed = replace(vehicle, **{VEHICLE_PARAMS[name]: value})
    try:
        validate(changed, "vehicle")
    except ConfigError as e:
        raise ConfigError(f"{name}: {e}") from None
    return changed


def apply_failsafe(name: str, value: float, failsafe: Failsafe) -> Failsafe:
    """failsafe with FS_GCS_ACTION (0 continue, 1 return, 2 land) or FS_GCS_TIMEOUT [s] set."""
    if value != value or value in (float("inf"), float("-inf")):
        raise ConfigError(f"{name} = {value}: must be a finite number")
    if name == "FS_GCS_ACTION":
        return replace(failsafe, gcs_loss_action=_code(value, GCS_LOSS_CODES, name))
    key = {"FS_GCS_TIMEOUT": "gcs_loss_timeout_s", "FS_FENCE_RADIUS": "fence_radius_m",
           "FS_FENCE_ALT": "fence_alt_m"}[name]  # fmt: skip
    changed = replace(failsafe, **{key: value})
    try:
        validate(changed, "failsafe")
    except ConfigError as e:
        raise ConfigError(f"{name}: {e}") from None
    return changed


def _code(value: float, codes: tuple[str, ...], name: str) -> str:
    if value != int(value) or not 0 <= int(value) < len(codes):
        raise ConfigError(f"{name} = {value:g}: must be one of 0..{len(codes) - 1} "
                          f"({', '.join(codes)})")  # fmt: skip
    return codes[int(value)]


def apply(name: str, value: float, gains: Table2, pid: PidGains, controller: str,
          scenario: str) -> tuple[Table2, PidGains, str, str]:  # fmt: skip
    """The configuration with one parameter set; ConfigError (naming it) if refused."""
    if value != value or value in (float("inf"), float("-inf")):
        raise ConfigError(f"{name} = {value}: must be a finite number")
    if name == "QL_CTRL":
        return gains, pid, _code(value, CONTROLLER_CODES, name), scenario
    if name == "QL_SCENARIO":
        return gains, pid, controller, _code(value, SCENARIO_CODES, name)
    for prefix, obj in (("QL_", gains), ("PID_", pid)):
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
                validate(changed, "gains" if prefix == "QL_" else "pid")
            except ConfigError as e:
                raise ConfigError(f"{name}: {e}") from None
            if prefix == "QL_":
                return changed, pid, controller, scenario  # type: ignore[return-value]
            return gains, changed, controller, scenario  # type: ignore[return-value]
    raise KeyError(name)
