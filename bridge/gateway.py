"""The bridge's Zenoh gateway (DESIGN.md, key expressions and QoS). I/O shell.

Under quadlink/<vehicle>/:
- mavlink/<sysid>/<compid>/<NAME>: every message the router sees, decoded, as JSON
  {"header": {system_id, component_id, sequence}, "message": {"type": NAME, fields...}} (the
  shape of mavlink2rest); NaN and inf become null. Congestion control DROP: fresh, never waited on.
- mavlink_raw/<endpoint>/rx and /tx: the frames as bytes (rx: what arrived on that endpoint, tx:
  what was sent to it), congestion control BLOCK, for lossless recording.
- telemetry/<stream>: curated JSON for monitors: state (LOCAL_POSITION_NED with the latest
  ATTITUDE), reference (POSITION_TARGET_LOCAL_NED), laws (DEBUG_FLOAT_ARRAY "QL_LAWS" by field
  name, the law's internals by the names of the NAMED_VALUE_FLOATs of its instant), status
  (armed, mode, landed state, mission progress; at each HEARTBEAT), links (the router's
  counters, 1 Hz), security (1 Hz: the frames signing refused, by the vehicle by reason from its
  NAMED_VALUE_INT SGN_* counts, and by the bridge by link). A get on telemetry/<stream>
  answers the latest value, so a monitor that starts late has it at once.
- alive/bridge: a liveliness token. info: a queryable (versions, endpoints, link counters,
  message rates, what the gateway dropped).
- cmd/<name>: commands into the vehicle as MAVLink from the bridge's own id ([bridge] sysid,
  component 191), by get (the reply is the result) or put (the result is published on
  cmd_result/<name>). Names: arm {"arm": bool, "force": bool}, mode {"mode": hold | mission |
  land | takeoff | return | offboard}, takeoff {"altitude": m}, land, command {"command": id,
  "params": [...]}, setpoint {"x", "y", "z" NED m, "yaw" rad; or "vx", "vy", "vz"}, mission
  {"items": [{"command", "frame", "x", "y", "z", "param1".."param4"}]}, failure {"unit": gyro |
  accel | mag | baro | gps | battery | motor | ..., "type": off | stuck | garbage | slow | ok | ...,
  "instance": n} (MAV_CMD_INJECT_FAILURE, controller.failures). A malformed command is
  answered with an error and nothing is sent. A COMMAND_LONG is sent again after 1 s without its
  COMMAND_ACK, three times (quadlink.common.gcs_client, as `quadlink mission run` does).

The router never waits on Zenoh: it hands each frame to a bounded queue (a full queue drops and
counts), and a worker thread does the decoding and publishing.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import queue
import socket
import threading
import time
from collections.abc import Callable, Iterator
from importlib.metadata import version
from types import SimpleNamespace
from typing import Any

import zenoh
from pymavlink.dialects.v20 import common as mavlink2

from quadlink.bridge.params import BridgeSettings
from quadlink.bridge.router import Link, Router
from quadlink.bridge.zsession import access_summary, key_prefix, open_session
from quadlink.common import gcs_client
from quadlink.common import mavlink_enums as mav
from quadlink.common import signing as sg
from quadlink.common.flight_modes import BY_NAME
from quadlink.common.mavlink_codec import ql_laws_fields
from quadlink.common.wire import pack, receiver

log = logging.getLogger("quadlink.gateway")
SIGNING_COUNTERS = {name: why for why, name in sg.COUNTERS.items()}

QUEUE_MAX = 20000  # frames waiting for the worker; beyond, dropped and counted
COMMAND_TIMEOUT_S, COMMAND_TRIES = 1.0, 3  # sent again after 1 s: TIMEOUT after 3 s
MISSION_ITEM_TIMEOUT_S = 3.0  # one MISSION_COUNT: TIMEOUT 3 s after the vehicle's last word
IGNORE_VELOCITY = (mavlink2.POSITION_TARGET_TYPEMASK_VX_IGNORE
                   | mavlink2.POSITION_TARGET_TYPEMASK_VY_IGNORE
                   | mavlink2.POSITION_TARGET_TYPEMASK_VZ_IGNORE)  # fmt: skip
IGNORE_POSITION = (mavlink2.POSITION_TARGET_TYPEMASK_X_IGNORE
                   | mavlink2.POSITION_TARGET_TYPEMASK_Y_IGNORE
                   | mavlink2.POSITION_TARGET_TYPEMASK_Z_IGNORE)  # fmt: skip
IGNORE_ACCELERATION = (mavlink2.POSITION_TARGET_TYPEMASK_AX_IGNORE
                       | mavlink2.POSITION_TARGET_TYPEMASK_AY_IGNORE
                       | mavlink2.POSITION_TARGET_TYPEMASK_AZ_IGNORE)  # fmt: skip
# A mission item's fields as MISSION_ITEM_INT carries them, and their defaults in cmd/mission.
ITEM_DEFAULTS = {"frame": mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                 "command": mavlink2.MAV_CMD_NAV_WAYPOINT, "autocontinue": 1, "param1": 0.0,
                 "param2": 0.0, "param3": 0.0, "param4": 0.0, "x": 0, "y": 0, "z": 0.0}  # fmt: skip


class CommandError(ValueError):
    """A malformed command: nothing is sent."""


def _clean(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, list):
        return [_clean(x) for x in v]
    if isinstance(v, bytes | bytearray):
        return list(v)
    return v


def message_json(m) -> dict[str, Any]:
    """{header, message} of a decoded pymavlink message (mavlink2rest's shape)."""
    d = m.to_dict()
    name = d.pop("mavpackettype")
    return {"header": {"system_id": m.get_srcSystem(), "component_id": m.get_srcComponent(),
                       "sequence": m.get_seq()},
            "message": {"type": name, **{k: _clean(v) for k, v in d.items()}}}  # fmt: skip


class Gateway:
    """Zenoh in and out of the router; see the module docstring."""

    def __init__(self, cfg: BridgeSettings, instance: int, router: Router) -> None:
        self.cfg, self.router = cfg, router
        self.target = 1 + instance  # the vehicle's system id (the controller's, as PX4 SITL)
        self.vehicle = cfg.bridge.vehicle_key(instance)
        self.prefix = key_prefix(self.vehicle)
        self.session = open_session(cfg.zenoh, listens=True)
        self.mav = mavlink2.MAVLink(None, srcSystem=cfg.bridge.sysid,
                                    srcComponent=mavlink2.MAV_COMP_ID_ONBOARD_COMPUTER)  # fmt: skip
        self.rx = receiver()  # parses what the router hands to us
        self.link = router.add_internal("zenoh", self._deliver)
        router.tap = self._tap
        router.tap_tx = self._tap_tx
        self.q: queue.Queue = queue.Queue(QUEUE_MAX)
        self.dropped = 0
        self.inject: queue.Queue = queue.Queue()
        self.wake_r, self.wake_w = socket.socketpair()
        self.wake_r.setblocking(False)
        self.pubs: dict[str, zenoh.Publisher] = {}
        self.latest: dict[str, bytes] = {}  # telemetry/<stream>: its latest JSON
        self.attitude: tuple[float, float, float] | None = None
        self.named: dict[str, tuple[int, float]] = {}  # NAMED_VALUE_FLOAT: (time_boot_ms, value)
        self.vehicle_refused: dict[str, int] = {}  # the vehicle's signing refusals, by reason
        self.status: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        self.rates: dict[str, float] = {}
        self.raw_tx: set[str] = set()  # endpoints someone records the tx of
        self.inboxes: set[gcs_client.Inbox] = set()  # one per command under way
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.next_links = 0.0
        self.token = self.session.liveliness().declare_token(f"{self.prefix}/alive/bridge")
        self.info_q = self.session.declare_queryable(f"{self.prefix}/info", self._info)
        self.telemetry_q = self.session.declare_queryable(f"{self.prefix}/telemetry/*",
                                                          self._latest)  # fmt: skip
        self.cmd_q = self.session.declare_queryable(f"{self.prefix}/cmd/*")
        self.cmd_sub = self.session.declare_subscriber(f"{self.prefix}/cmd/*")
        self.threads = [threading.Thread(target=f, daemon=True, name=n) for f, n in (
            (self._publish_loop, "zenoh-publish"), (self._query_loop, "zenoh-cmd-get"),
            (self._put_loop, "zenoh-cmd-put"))]  # fmt: skip
        for t in self.threads:
            t.start()
        log.info("zenoh gateway: %s/** (mode %s, listen %s, connect %s)", self.prefix,
                 cfg.zenoh.mode, list(cfg.zenoh.listen), list(cfg.zenoh.connect))  # fmt: skip
        if cfg.zenoh.mode != "client":  # a router's clients are the router's to admit
            log.info("zenoh access: %s", access_summary(cfg.zenoh))

    # ------------------------------------------------------------ router thread
    def _tap(self, link: Link, m, frame: bytes) -> None:
        try:
            self.q.put_nowait((link.endpoint.name, m, frame, time.time()))
        except queue.Full:
            self.dropped += 1

    def _tap_tx(self, endpoint: str, frame: bytes) -> None:
        if endpoint in self.raw_tx:
            try:
                self.q.put_nowait((endpoint, None, frame, time.time()))
            except queue.Full:
                self.dropped += 1

    def _deliver(self, frame: bytes) -> None:
        """A frame the router sends to the bridge itself (answers to its commands)."""
        for m in self.rx.parse_buffer(frame) or []:
            if m.get_type() in gcs_client.ANSWERS:
                with self.lock:
                    for box in self.inboxes:
                        box.put(m)

    def service(self, woken: bool) -> None:
        """On the router's thread, after each poll: send what the command threads queued, and
        publish the link counters every second."""
        if woken:
            with contextlib.suppress(BlockingIOError):
                while self.wake_r.recv(4096):
                    pass
        while True:
            try:
                msg = self.inject.get_nowait()
            except queue.Empty:
                break
            sg.prepare(self.mav, self.router.signing, time.time())  # the vehicle's key, if any
            pack(msg, self.mav)
            self.router.route(self.link, msg)
        now = time.monotonic()
        if now >= self.next_links:
            self.next_links = now + 1.0
            stats = self.router.stats()
            self._stream("links", {"links": stats, "zenoh_dropped": self.dropped})
            self._stream("security", self.security(stats))
            self.raw_tx = {
                e.name
                for e in self.router.endpoints
                if self._matching(f"{self.prefix}/mavlink_raw/{e.name}/tx")
            }

    def security(self, stats: dict[str, dict[str, int]]) -> dict[str, Any]:
        """telemetry/security: the frames signing refused, by the vehicle (by reason, as it
        last counted them) and by the bridge (by endpoint, [security] bridge_require_signed)."""
        return {"vehicle_refused": dict(self.vehicle_refused),
                "bridge_refused": {e: s["signing_refused"] for e, s in stats.items()}}  # fmt: skip

    def send(self, msg) -> None:
        """Queue a MAVLink message for the vehicle (from any thread)."""
        self.inject.put(msg)
        with contextlib.suppress(OSError):
            self.wake_w.send(b"x")

    @contextlib.contextmanager
    def _inbox(self) -> Iterator[gcs_client.Inbox]:
        """What the vehicle answers the bridge while the block runs (gcs_client's recv)."""
        box = gcs_client.Inbox()
        with self.lock:
            self.inboxes.add(box)
        try:
            yield box
        finally:
            with self.lock:
                self.inboxes.discard(box)

    # ------------------------------------------------------------ publishing
    def _pub(self, key: str, block: bool = False) -> zenoh.Publisher:
        pub = self.pubs.get(key)
        if pub is None:
            cc = zenoh.CongestionControl.BLOCK if block else zenoh.CongestionControl.DROP
            pub = self.pubs[key] = self.session.declare_publisher(key, congestion_control=cc)
        return pub

    def _matching(self, key: str) -> bool:
        return self._pub(key, block=key.endswith(("/rx", "/tx"))).matching_status.matching

    def _stream(self, stream: str, data: dict[str, Any]) -> None:
        payload = json.dumps(data).encode()
        self.latest[stream] = payload
        self._pub(f"{self.prefix}/telemetry/{stream}").put(payload)

    def _publish_loop(self) -> None:
        window_t, window = time.monotonic(), {}
        while not self.stop.is_set():
            try:
                endpoint, m, frame, t = self.q.get(timeout=0.2)
            except queue.Empty:
                continue
            try:
                if m is None:
                    self._pub(f"{self.prefix}/mavlink_raw/{endpoint}/tx", True).put(frame)
                    continue
                raw = self._pub(f"{self.prefix}/mavlink_raw/{endpoint}/rx", True)
                if raw.matching_status.matching:
                    raw.put(frame)
                name = m.get_type()
                if name == "UNKNOWN" or m.__class__.__name__ == "MAVLink_unknown":
                    continue
                window[name] = window.get(name, 0) + 1
                key = f"{self.prefix}/mavlink/{m.get_srcSystem()}/{m.get_srcComponent()}/{name}"
                pub = self._pub(key)
                if pub.matching_status.matching:
                    pub.put(json.dumps(message_json(m)).encode())
                if endpoint == "vehicle":
                    self._curate(name, m, t)
            except Exception:  # a bad message must not stop the publishing
                log.exception("publishing %s", getattr(m, "get_type", lambda: "?")())
            now = time.monotonic()
            if now - window_t >= 1.0:
                self.rates = {k: v / (now - window_t) for k, v in window.items()}
                window_t, window = now, {}

    def _curate(self, name: str, m, t: float) -> None:
        """The monitor-facing streams, from the vehicle's own messages."""
        if name == "ATTITUDE":
            self.attitude = (m.roll, m.pitch, m.yaw)
        elif name == "LOCAL_POSITION_NED":
            self._stream(
                "state",
                {
                    "t": t,
                    "time_boot_ms": m.time_boot_ms,
                    "position_ned": [m.x, m.y, m.z],
                    "velocity_ned": [m.vx, m.vy, m.vz],
                    "attitude_rpy": list(self.attitude or (0.0, 0.0, 0.0)),
                },
            )
        elif name == "POSITION_TARGET_LOCAL_NED":
            self._stream(
                "reference",
                {
                    "t": t,
                    "position_ned": [m.x, m.y, m.z],
                    "velocity_ned": [m.vx, m.vy, m.vz],
                    "accel_ned": [m.afx, m.afy, m.afz],
                    "yaw": m.yaw,
                },
            )
        elif name == "NAMED_VALUE_FLOAT":
            self.named[m.name] = (m.time_boot_ms, m.value)
        elif name == "NAMED_VALUE_INT" and m.name in SIGNING_COUNTERS:
            self.vehicle_refused[SIGNING_COUNTERS[m.name]] = m.value
        elif name == "DEBUG_FLOAT_ARRAY" and m.name == "QL_LAWS":
            self._stream("laws", {"t": t, "time_usec": m.time_usec,
                                  **ql_laws_fields(m.data, m.time_usec, self.named)})  # fmt: skip
        elif name == "EXTENDED_SYS_STATE":
            self.status["landed_state"] = m.landed_state
        elif name == "MISSION_CURRENT":
            self.status["mission"] = {"seq": m.seq, "total": m.total,
                                      "state": m.mission_state}  # fmt: skip
        elif name == "HEARTBEAT" and m.get_srcComponent() == mavlink2.MAV_COMP_ID_AUTOPILOT1:
            self.status.update(t=t, armed=bool(m.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED),
                               main_mode=m.custom_mode >> 16 & 0xFF,
                               sub_mode=m.custom_mode >> 24 & 0xFF)  # fmt: skip
            self._stream("status", dict(self.status))

    # ------------------------------------------------------------ queries
    def _info(self, query: zenoh.Query) -> None:
        info = {"quadlink": version("quadlink"), "zenoh": version("eclipse-zenoh"),
                "pymavlink": version("pymavlink"), "vehicle": self.vehicle,
                "bridge_sysid": self.cfg.bridge.sysid,
                "uptime_s": time.monotonic() - self.router.started,
                "endpoints": [{"name": e.name, "kind": e.kind,
                               "address": list(e.sock.getsockname())}
                              for e in self.router.endpoints],
                "links": self.router.stats(), "message_rates_hz": self.rates,
                "zenoh_dropped": self.dropped, "faults": self.router.faults.counts}  # fmt: skip
        query.reply(query.key_expr, json.dumps(info).encode())

    def _latest(self, query: zenoh.Query) -> None:
        stream = str(query.key_expr).rsplit("/", 1)[-1]
        if stream in self.latest:
            query.reply(f"{self.prefix}/telemetry/{stream}", self.latest[stream])

    def _query_loop(self) -> None:
        while not self.stop.is_set():
            try:
                query = self.cmd_q.recv()
            except Exception:  # the queryable was undeclared: closing
                return
            name = str(query.key_expr).rsplit("/", 1)[-1]
            payload = query.payload.to_bytes() if query.payload is not None else b"{}"
            try:
                try:
                    result = self.command(name, payload)
                except CommandError as e:
                    query.reply_err(json.dumps({"ok": False, "error": str(e)}).encode())
                    continue
                query.reply(query.key_expr, json.dumps(result).encode())
            finally:
                query.drop()  # finalises the query: the asker has its reply now, not at timeout

    def _put_loop(self) -> None:
        while not self.stop.is_set():
            try:
                sample = self.cmd_sub.recv()
            except Exception:
                return
            name = str(sample.key_expr).rsplit("/", 1)[-1]
            try:
                result = self.command(name, sample.payload.to_bytes())
            except CommandError as e:
                result = {"ok": False, "error": str(e)}
            self.session.put(f"{self.prefix}/cmd_result/{name}", json.dumps(result).encode())

    # ------------------------------------------------------------ commands
    def command(self, name: str, payload: bytes) -> dict[str, Any]:
        """Carry out command `name`; its result. CommandError when it is malformed."""
        try:
            args = json.loads(payload or b"{}")
        except (ValueError, UnicodeDecodeError) as e:
            raise CommandError(f"{name}: the payload is not JSON ({e})") from None
        if not isinstance(args, dict):
            raise CommandError(f"{name}: the payload must be a JSON object")
        target = self.target

        def number(key: str, default: float | None = None) -> float:
            v = args.get(key, default)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise CommandError(f"{name}: {key} = {v!r} must be a finite number")
            return float(v)

        if name == "arm":
            if not isinstance(args.get("arm"), bool):
                raise CommandError('arm: give {"arm": true} or {"arm": false}')
            force = 21196.0 if args.get("force") is True else 0.0  # PX4's magic number
            return self.command_long(target, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM,
                                     1.0 if args["arm"] else 0.0, force)  # fmt: skip
        if name == "mode":
            mode = args.get("mode")
            names = sorted(m.name for m in BY_NAME.values() if m.selectable)
            if mode not in names:
                raise CommandError(f"mode: {mode!r} is not one of {names}")
            main, sub = BY_NAME[mode].pair
            return self.command_long(target, mavlink2.MAV_CMD_DO_SET_MODE,
                                     mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, float(main),
                                     float(sub))  # fmt: skip
        if name == "takeoff":
            alt = number("altitude", 2.5)
            home_alt = self.cfg.sitl.home_alt_m
            return self.command_long(target, mavlink2.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 6),
                                     home_alt + alt)  # fmt: skip
        if name == "land":
            return self.command_long(target, mavlink2.MAV_CMD_NAV_LAND)
        if name == "command":
            params = args.get("params", [])
            if not isinstance(args.get("command"), int) or not isinstance(params, list) or len(
                    params) > 7 or not all(isinstance(p, int | float) for p in params):  # fmt: skip
                raise CommandError('command: give {"command": id, "params": [<= 7 numbers]}')
            return self.command_long(target, args["command"], *map(float, params))
        if name == "setpoint":
            self.send(self._setpoint(target, args, number))
            return {"ok": True, "result": "SENT"}
        if name == "mission":
            return self.upload(target, args.get("items"))
        if name == "failure":
            unit, kind = args.get("unit"), args.get("type", "off")
            instance = args.get("instance", 0)
            if unit not in mav.FAILURE_UNITS or kind not in mav.FAILURE_TYPES or isinstance(
                    instance, bool) or not isinstance(instance, int):  # fmt: skip
                raise CommandError(f"failure: give {{\"unit\": one of {sorted(mav.FAILURE_UNITS)}, "
                                   f"\"type\": one of {sorted(mav.FAILURE_TYPES)}, "
                                   "\"instance\": n}")  # fmt: skip
            return self.command_long(target, mavlink2.MAV_CMD_INJECT_FAILURE,
                                     float(mav.FAILURE_UNITS[unit]),
                                     float(mav.FAILURE_TYPES[kind]), float(instance))  # fmt: skip
        raise CommandError(f"unknown command {name!r}; expected arm, mode, takeoff, land, "
                           "command, setpoint, mission or failure")  # fmt: skip

    @staticmethod
    def _setpoint(target: int, args: dict, number: Callable[..., float]) -> Any:
        """cmd/setpoint's SET_POSITION_TARGET_LOCAL_NED: a position or a velocity (the other
        and the acceleration ignored), the yaw if given, never the yaw rate."""
        zero = (0.0, 0.0, 0.0)
        if "x" in args:
            mask, xyz, vel = IGNORE_VELOCITY, (number("x"), number("y"), number("z")), zero
        elif "vx" in args:
            mask, xyz, vel = IGNORE_POSITION, zero, (number("vx"), number("vy"), number("vz"))
        else:
            raise CommandError("setpoint: give x, y, z (NED m) or vx, vy, vz (m/s)")
        mask |= IGNORE_ACCELERATION | mavlink2.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
        if "yaw" not in args:
            mask |= mavlink2.POSITION_TARGET_TYPEMASK_YAW_IGNORE
        return mavlink2.MAVLink_set_position_target_local_ned_message(
            0, target, 1, 1, mask, *xyz, *vel, 0, 0, 0, number("yaw", 0.0), 0.0)  # fmt: skip

    def command_long(self, target: int, cmd: int, *params: float) -> dict[str, Any]:
        """COMMAND_LONG to the vehicle; its COMMAND_ACK as the result."""
        with self._inbox() as box:
            ack = gcs_client.command(self.send, box.recv, (target, mavlink2.MAV_COMP_ID_AUTOPILOT1),
                                     cmd, *params, timeout_s=COMMAND_TIMEOUT_S,
                                     tries=COMMAND_TRIES)  # fmt: skip
        if ack is None:
            return {"ok": False, "result": "TIMEOUT", "command": cmd}
        return {"ok": ack.result == mavlink2.MAV_RESULT_ACCEPTED,
                "result": gcs_client.command_result(ack.result), "command": cmd}  # fmt: skip

    def upload(self, target: int, items: Any) -> dict[str, Any]:
        """The mission protocol's upload, as a ground station does it; MISSION_ACK's type."""
        if not isinstance(items, list) or not all(isinstance(i, dict) for i in items):
            raise CommandError('mission: give {"items": [{"command": 16, ...}, ...]}')
        wire = []
        for i, it in enumerate(items):
            bad = [k for k in it if k not in ITEM_DEFAULTS]
            if bad or not all(isinstance(v, int | float) for v in it.values()):
                raise CommandError(f"mission: item {i} has bad fields {bad or list(it)}")
            try:  # each field as the wire takes it: x, y int (degE7), the rest as its default
                wire.append(SimpleNamespace(**{k: type(d)(it.get(k, d))
                                               for k, d in ITEM_DEFAULTS.items()}))  # fmt: skip
            except (ValueError, OverflowError):  # NaN or inf (JSON has them) where an int goes
                raise CommandError(f"mission: item {i}: NaN or inf where an integer goes") from None
        with self._inbox() as box:
            ack = gcs_client.upload(self.send, box.recv, (target, mavlink2.MAV_COMP_ID_AUTOPILOT1),
                                    wire, timeout_s=MISSION_ITEM_TIMEOUT_S, tries=1)  # fmt: skip
        if ack is None:
            return {"ok": False, "result": "TIMEOUT"}
        return {"ok": ack.type == mavlink2.MAV_MISSION_ACCEPTED,
                "result": gcs_client.mission_result(ack.type)}  # fmt: skip

    # ------------------------------------------------------------ end
    def close(self) -> None:
        """Undeclare everything and close the session (a declared callback would keep the
        process alive)."""
        self.stop.set()
        for thing in (self.cmd_q, self.cmd_sub, self.info_q, self.telemetry_q, self.token,
                      *self.pubs.values()):  # fmt: skip
            with contextlib.suppress(Exception):
                thing.undeclare()
        with contextlib.suppress(Exception):
            self.session.close()
        for t in self.threads:
            t.join(1.0)
        self.wake_r.close()
        self.wake_w.close()
