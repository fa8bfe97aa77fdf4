"""The parameter protocol, as PX4's mavlink_parameters.cpp serves it, and MAVLink FTP's
refusal. I/O shell (pymavlink messages, sent through the vehicle link's send).

Every PARAM_VALUE carries the same param_count and the parameter's own index; INT32 values go
byte-wise, as PX4 encodes them (controller.params_mav); PARAM_SET is answered with the value
now held. An unknown name is answered PARAM_ERROR DOES_NOT_EXIST, a refused value
PARAM_ERROR (READ_ONLY or VALUE_OUT_OF_RANGE) with the old value echoed after it, as PX4 does:
MAVSDK stops waiting at the error, QGroundControl and MAVProxy learn from the echo.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import common as mavlink2

from quadlink.common.schema import ConfigError
from quadlink.controller import params_mav
from quadlink.controller.flight import make_laws

if TYPE_CHECKING:
    from quadlink.controller.vehicle import VehicleProcess

FTP_NAK, FTP_ERR_FILE_NOT_FOUND = 129, 10  # MAVLink FTP's opcode and error (not enums)
# Where the vehicle holds each table PX4's parameters live in ([failsafe], [vehicle], [battery]).
TABLE_ATTRS = {"failsafe": "failsafe", "vehicle": "vehicle_cfg", "battery": "battery_cfg"}


def values(vp: VehicleProcess) -> dict[str, float]:
    """Every parameter's current value, by name, in the order of their indices."""
    laws = vp.laws
    return params_mav.values(laws.gains, laws.pid, laws.family, vp.scenario_name, vp.failsafe,
                             vp.vehicle_cfg, vp.battery_cfg,
                             laws.plugin.params if laws.plugin else None, laws.geo)  # fmt: skip


def apply(vp: VehicleProcess, name: str, value: float) -> None:
    """Set one parameter, effective at the next control period; ConfigError (naming it)
    when the configuration (or the plug-in law) would refuse the value, and then nothing
    changes."""
    px4 = params_mav.PX4.get(name)
    if px4 is not None:
        attr = TABLE_ATTRS.get(px4.table, "vehicle_cfg")  # a constant: refused there
        setattr(vp, attr, params_mav.apply_px4(name, value, getattr(vp, attr)))
        return
    laws, plugin = vp.laws, vp.laws.plugin
    if plugin is not None and name.lower() in plugin.params:
        if value != value or value in (float("inf"), float("-inf")):
            raise ConfigError(f"{name} = {value}: must be a finite number")
        plugin = plugin._replace(params={**plugin.params, name.lower(): value})
        try:  # the law decides; a refusal in its own words (a STATUSTEXT has 50 characters)
            plugin.factory(laws.p, laws.rotors, dict(plugin.params))
        except Exception as e:
            raise ConfigError(f"{name}: {e}") from None
        tables = params_mav.Tables(laws.gains, laws.pid, laws.family, vp.scenario_name, laws.geo)
        built = _laws(name, plugin.name, laws, tables, plugin)
        if laws.family == "plugin":
            vp.laws, vp.c = built, None  # engaged afresh at the next period
        else:
            vp.laws = _laws(name, laws.kind, laws, tables, plugin)
        return
    t = params_mav.apply(name, value, params_mav.Tables(
        laws.gains, laws.pid, laws.family, vp.scenario_name, laws.geo))  # fmt: skip
    ctrl, scen = t.controller, t.scenario
    if ctrl == "plugin" and plugin is None:
        raise ConfigError(f"{name} = 2: no plug-in law was named at the start (--controller)")
    kind = plugin.name if ctrl == "plugin" else ctrl  # type: ignore[union-attr]
    vp.laws = _laws(name, kind, laws, t, plugin)
    if vp.laws.kind != laws.kind:
        vp.c = None  # the other law starts afresh (the hybrid one bumpless)
    if scen != vp.scenario_name:
        vp.scenario_name, vp.scenario = scen, vp.cfg.scenario(scen)[0]


def _laws(name: str, kind: str, laws: Any, t: params_mav.Tables, plugin: Any) -> Any:
    try:
        return make_laws(kind, laws.p, t.gains, t.pid, laws.rotors, plugin, t.geo)
    except ValueError as e:
        raise ConfigError(f"{name}: {e}") from None


class ParamService:
    """PARAM_REQUEST_LIST, PARAM_REQUEST_READ and PARAM_SET: values() reads every parameter,
    apply(name, value) sets one (ConfigError: refused, nothing changed)."""

    def __init__(self, send: Callable[[Any], None], say: Callable[[int, str], None],
                 values: Callable[[], dict[str, float]],
                 apply: Callable[[str, float], None]) -> None:  # fmt: skip
        self.send, self.say, self.values, self.apply = send, say, values, apply

    def value_message(self, name: str, values: dict[str, float]) -> Any:
        names = list(values)
        kind = params_mav.param_type(name)
        return mavlink2.MAVLink_param_value_message(
            name.encode(), params_mav.to_wire(values[name], kind), kind, len(names),
            names.index(name))  # fmt: skip

    def error(self, m: Any, name: str, index: int, error: int) -> None:
        """PARAM_ERROR to the sender of request or set m."""
        self.send(mavlink2.MAVLink_param_error_message(
            m.get_srcSystem(), m.get_srcComponent(), name.encode()[:16], index, error))  # fmt: skip

    def on_message(self, m: Any) -> None:
        values = self.values()
        names = list(values)
        kind = m.get_type()
        if kind == "PARAM_REQUEST_LIST":
            for n in names:
                self.send(self.value_message(n, values))
            return
        name = m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else ""
        if kind == "PARAM_REQUEST_READ" and 0 <= m.param_index < len(names):
            name = names[m.param_index]
        index = m.param_index if kind == "PARAM_REQUEST_READ" else -1
        if name not in values:  # as PX4 answers an unknown name (MAVSDK stops retrying)
            self.error(m, name, index, mavlink2.MAV_PARAM_ERROR_DOES_NOT_EXIST)
        elif kind == "PARAM_REQUEST_READ":
            self.send(self.value_message(name, values))
        else:
            self.set(m, name, values)

    def set(self, m: Any, name: str, values: dict[str, float]) -> None:
        try:
            kind = params_mav.param_type(name)
            self.apply(name, params_mav.from_wire(float(m.param_value), m.param_type, kind))
        except ConfigError as e:
            px4 = params_mav.PX4.get(name)
            read_only = px4 is not None and not px4.table
            self.error(m, name, -1, mavlink2.MAV_PARAM_ERROR_READ_ONLY if read_only
                       else mavlink2.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE)  # fmt: skip
            self.send(self.value_message(name, values))
            self.say(mavlink2.MAV_SEVERITY_WARNING, str(e))
            return
        self.send(self.value_message(name, self.values()))


def ftp_nak(m: Any) -> Any:
    """MAVLink FTP is not served: NAK, FileNotFound, so MAVProxy does not wait 10 s for its
    parameter file before it asks PARAM_REQUEST_LIST."""
    req = bytes(m.payload)
    seq = int.from_bytes(req[0:2], "little") if len(req) >= 2 else 0
    payload = bytearray(251)
    payload[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
    payload[2] = req[2] if len(req) > 2 else 0  # session
    payload[3] = FTP_NAK
    payload[4] = 1  # size of the data: one error code
    payload[5] = req[3] if len(req) > 3 else 0  # the request this answers
    payload[12] = FTP_ERR_FILE_NOT_FOUND
    return mavlink2.MAVLink_file_transfer_protocol_message(
        0, m.get_srcSystem(), m.get_srcComponent(), list(payload))  # fmt: skip
