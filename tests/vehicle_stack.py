"""Test helpers: a pymavlink ground station and the sitl + controller processes it talks to."""

from __future__ import annotations

import contextlib
import math
import re
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2
from pymavlink.dialects.v20 import development

from quadlink.common.wire import pack
from quadlink.up import stop
from tests.sitl.px4_client import SitlProcess


class Gcs:
    """A ground station: binds a UDP port, the vehicle sends there; sysid 255, compid 190.
    keep_alive: a HEARTBEAT every second while it waits, as QGroundControl sends them (without
    it the vehicle hears only the heartbeats a test sends, and an armed vehicle returns home
    COM_DL_LOSS_T after the last one)."""

    def __init__(self, sysid: int = 255, bind: tuple[str, int] = ("127.0.0.1", 0),
                 keep_alive: bool = False) -> None:  # fmt: skip
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # Room for a second of 250 Hz streams unread: each datagram costs about 1 kB of buffer.
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.bind(bind)
        self.sock.settimeout(0.5)
        self.port = self.sock.getsockname()[1]
        # development.xml, a superset of common.xml, as QGroundControl's "all" dialect: it
        # parses the standard-modes protocol's messages too.
        self.mav = development.MAVLink(None, srcSystem=sysid, srcComponent=190)
        self.mav.robust_parsing = True
        self.vehicle: tuple[str, int] | None = None
        self.raw_first: bytes | None = None
        self.seen: list = []  # every message received, in order
        self.keep_alive = keep_alive
        self.last_heartbeat = -math.inf

    def next(self, name: str | tuple[str, ...], timeout_s: float = 10.0, where=lambda m: True):
        """The next message of type `name` (or any of several) for which where(m) holds."""
        names = (name,) if isinstance(name, str) else name
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.keep_alive and self.vehicle and time.monotonic() - self.last_heartbeat >= 1.0:
                self.heartbeat()
            try:
                data, addr = self.sock.recvfrom(65536)
            except TimeoutError:
                continue
            self.vehicle = addr
            self.raw_first = self.raw_first or data
            for m in self.mav.parse_buffer(data) or []:
                self.seen.append(m)
                if m.get_type() in names and where(m):
                    return m
        raise TimeoutError(f"no {name} within {timeout_s} s")

    def text(self, where, since: int, timeout_s: float = 5.0) -> str:
        """The first STATUSTEXT from index `since` of `seen` on (one may have come in the
        datagram of a message waited for before) whose text where() accepts."""
        for m in self.seen[since:]:
            if m.get_type() == "STATUSTEXT" and where(m.text):
                return m.text
        return self.next("STATUSTEXT", timeout_s, lambda m: where(m.text)).text

    def send(self, msg) -> None:
        self.sock.sendto(pack(msg, self.mav), self.vehicle)

    def command(self, cmd: int, *params: float, timeout_s: float = 5.0):
        p = [*params, *([math.nan] * (7 - len(params)))]
        self.send(mavlink2.MAVLink_command_long_message(1, 1, cmd, 0, *p))
        return self.next("COMMAND_ACK", timeout_s, lambda m: m.command == cmd)

    def upload(self, items: list, mission_type: int = 0, timeout_s: float = 5.0):
        """The mission protocol's upload of controller.mission.Item's; the final MISSION_ACK."""
        self.send(mavlink2.MAVLink_mission_count_message(1, 1, len(items), mission_type))
        while True:
            m = self.next(("MISSION_REQUEST_INT", "MISSION_ACK"), timeout_s)
            if m.get_type() == "MISSION_ACK":
                return m
            assert (m.target_system, m.target_component) == (self.mav.srcSystem, 190)
            assert m.mission_type == mission_type
            self.send(item_message(m.seq, items[m.seq], mission_type))

    def download(self, mission_type: int = 0, timeout_s: float = 5.0) -> list:
        """The vehicle's list of `mission_type` (0 mission, 1 fence, 2 rally), as
        controller.mission.Item's."""
        from quadlink.controller.mission import Item

        self.send(mavlink2.MAVLink_mission_request_list_message(1, 1, mission_type))
        n = self.next("MISSION_COUNT", timeout_s, lambda m: m.mission_type == mission_type).count
        out = []
        for seq in range(n):
            self.send(mavlink2.MAVLink_mission_request_int_message(1, 1, seq, mission_type))
            m = self.next("MISSION_ITEM_INT", timeout_s, lambda m, seq=seq: m.seq == seq)
            assert m.mission_type == mission_type
            out.append(Item(m.frame, m.command, m.autocontinue, m.param1, m.param2, m.param3,
                            m.param4, m.x, m.y, m.z))  # fmt: skip
        self.send(mavlink2.MAVLink_mission_ack_message(1, 1, 0, mission_type))
        return out

    def param_set(self, name: str, value: float):
        """PARAM_SET (REAL32); the PARAM_VALUE that answers it."""
        self.send(mavlink2.MAVLink_param_set_message(1, 1, name.encode(), value, 9))
        return self.next("PARAM_VALUE", 5.0, lambda m: m.param_id == name)

    def heartbeat(self) -> None:
        self.last_heartbeat = time.monotonic()
        self.send(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))  # MAV_TYPE_GCS


def item_message(seq: int, it, mission_type: int = 0) -> mavlink2.MAVLink_mission_item_int_message:
    """MISSION_ITEM_INT for item `seq` of a controller.mission.Item."""
    return mavlink2.MAVLink_mission_item_int_message(
        1, 1, seq, it.frame, it.command, int(seq == 0), it.autocontinue, it.param1, it.param2,
        it.param3, it.param4, it.x, it.y, it.z, mission_type)  # fmt: skip


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_vehicle(tmp_path: Path, port: int, gcs: Gcs | int, *args: str) -> subprocess.Popen:
    """`quadlink controller --vehicle` against the simulator at `port`, telemetry to `gcs` (a
    Gcs, or the UDP port where another ground station listens)."""
    to = gcs if isinstance(gcs, int) else gcs.port
    return subprocess.Popen(
        [sys.executable, "-m", "quadlink", "controller", "--vehicle", "--port-base", str(port),
         "--gcs", f"127.0.0.1:{to}", *args],
        stdout=subprocess.DEVNULL, stderr=(tmp_path / "ctl.log").open("w"),
    )  # fmt: skip


@contextlib.contextmanager
def vehicle_stack(tmp_path: Path, *args: str, config: str = "", gcs_port: int | None = None
                  ) -> Iterator[Gcs]:  # fmt: skip
    """sitl + controller processes and a ground station; everything stopped and closed after.
    `config` is TOML for both processes; with `gcs_port` the vehicle sends there instead (to
    another ground station), and the Gcs hears only what answers its own packets."""
    cfg = tmp_path / "stack.toml"
    cfg.write_text(config)
    sitl = SitlProcess(tmp_path, config)
    gcs = Gcs()
    to = gcs if gcs_port is None else gcs_port
    ctl = start_vehicle(tmp_path, sitl.port, to, "--config", str(cfg), *args)
    try:
        yield gcs
    finally:
        stop(ctl)
        sitl.close()
        gcs.sock.close()


class BridgeProcess:
    """`quadlink bridge` on a free vehicle-link port; `config` is its TOML. Stopped on close()."""

    def __init__(self, tmp_path: Path, config: str = "", *args: str) -> None:
        cfg = tmp_path / f"bridge_{time.monotonic_ns()}.toml"
        cfg.write_text(config)
        self.log = tmp_path / f"bridge_{time.monotonic_ns()}.log"
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "quadlink", "bridge", "--config", str(cfg), "--port-base", "0",
             *args], stdout=subprocess.DEVNULL, stderr=self.log.open("w"),
        )  # fmt: skip
        deadline = time.monotonic() + 20.0
        self.port = None
        while self.port is None:
            m = re.search(r"bridge ready: vehicle link udp://[\d.]+:(\d+)", self.log.read_text())
            if m:
                self.port = int(m.group(1))
            elif self.proc.poll() is not None or time.monotonic() > deadline:
                self.close()
                raise RuntimeError(f"bridge did not start: {self.log.read_text()}")
            else:
                time.sleep(0.05)

    def text(self) -> str:
        return self.log.read_text()

    def close(self) -> None:
        stop(self.proc, 10.0)


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def bridged_stack(tmp_path: Path, gcs: list[Gcs], config: str = "", *args: str,
                  bridge_table: str = "") -> Iterator[BridgeProcess]:  # fmt: skip
    """sitl + bridge + controller processes: the controller's vehicle link goes to the bridge,
    whose [bridge] gcs is gcs[0] and offboard gcs[1] (if given), plus `bridge_table`'s keys.
    `config` is TOML for all (without a [bridge] table)."""
    table = f'[bridge]\ngcs = "127.0.0.1:{gcs[0].port}"\n' + bridge_table
    table += f'offboard = "127.0.0.1:{gcs[1].port}"\n' if len(gcs) > 1 else 'offboard = ""\n'
    full = table + config
    sitl = SitlProcess(tmp_path, full)
    bridge = None
    ctl = None
    try:
        bridge = BridgeProcess(tmp_path, full)
        cfg = tmp_path / "stack.toml"
        cfg.write_text(full)
        ctl = start_vehicle(tmp_path, sitl.port, bridge.port, "--config", str(cfg), *args)
        yield bridge
    finally:
        if ctl is not None:
            stop(ctl)
        if bridge is not None:
            bridge.close()
        sitl.close()


def foxglove_state(url: str, timeout_s: float = 10.0) -> tuple[set[str], dict]:
    """As a Foxglove client (ws-protocol, subprotocol foxglove.sdk.v1): the topics the server
    advertises, and the first /state message after subscribing to it."""
    import json
    import struct

    from websockets.sync.client import connect

    with connect(url, subprotocols=["foxglove.sdk.v1"], open_timeout=timeout_s) as ws:
        channels: dict[str, int] = {}
        deadline = time.monotonic() + timeout_s
        while not {"/state", "/pose", "/links"} <= set(channels) and time.monotonic() < deadline:
            msg = ws.recv(timeout=timeout_s)
            if isinstance(msg, str) and json.loads(msg)["op"] == "advertise":
                channels.update({c["topic"]: c["id"] for c in json.loads(msg)["channels"]})
        if "/state" not in channels:
            return set(channels), {}
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": 7, "channelId": channels["/state"]}]}))  # fmt: skip
        while True:
            msg = ws.recv(timeout=timeout_s)
            if isinstance(msg, bytes) and msg[0] == 1:  # MessageData: op, subscription, time
                sub_id, _ = struct.unpack_from("<IQ", msg, 1)
                assert sub_id == 7
                return set(channels), json.loads(msg[13:])
