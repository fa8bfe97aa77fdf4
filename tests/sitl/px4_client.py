"""Test helpers: a `quadlink sitl` process and a client that behaves on the wire as PX4 does
(TCP client, one HEARTBEAT, one SET_MESSAGE_INTERVAL, one HIL_ACTUATOR_CONTROLS per HIL_SENSOR
with that sensor's time_usec, mode 129, flags 1)."""

from __future__ import annotations

import re
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

from quadlink.common.wire import pack
from quadlink.up import stop

MAV_AUTOPILOT_PX4 = 12
MAV_AUTOPILOT_GENERIC = 0


class SitlProcess:
    """`quadlink sitl` in its own process on a free port; stopped and reaped on close()."""

    def __init__(self, tmp: Path, config: str = "", args: tuple[str, ...] = (),
                 timeout_s: float = 20.0, env: dict | None = None,
                 cwd: Path | None = None) -> None:  # fmt: skip
        cfg = tmp / f"sitl_{time.monotonic_ns()}.toml"
        cfg.write_text(config)
        self.log = tmp / f"sitl_{time.monotonic_ns()}.log"
        self._log_f = self.log.open("w")
        base = ("--port-base", "0") if "--port-base" not in args else ()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "quadlink", "sitl", "--config", str(cfg), *base, *args],
            stdout=subprocess.DEVNULL, stderr=self._log_f, env=env, cwd=cwd,
        )  # fmt: skip
        deadline = time.monotonic() + timeout_s
        self.port = None
        while time.monotonic() < deadline and self.port is None:
            m = re.search(r"listening on (?:tcp|udp)://[\d.]+:(\d+)", self.log.read_text())
            if m:
                self.port = int(m.group(1))
            elif self.proc.poll() is not None:
                raise RuntimeError(f"sitl exited: {self.log.read_text()}")
            else:
                time.sleep(0.05)
        if self.port is None:
            self.close()
            raise RuntimeError("sitl did not start listening")

    def alive(self) -> bool:
        """The process is still running."""
        return self.proc.poll() is None

    def text(self) -> str:
        """What it logged so far."""
        return self.log.read_text()

    def close(self) -> None:
        """SIGTERM, then SIGKILL after 5 s; always reaped."""
        stop(self.proc)
        self._log_f.close()


class Px4LikeClient:
    """The autopilot side of the HIL link, as PX4's simulator_mavlink drives it."""

    def __init__(
        self,
        port: int,
        autopilot: int = MAV_AUTOPILOT_PX4,
        state_interval_us: int | None = 5000,
        timeout_s: float = 10.0,
        udp: bool = False,
    ) -> None:
        deadline = time.monotonic() + timeout_s
        if udp:
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.sock.connect(("127.0.0.1", port))
        while not udp:
            try:
                self.sock = socket.create_connection(("127.0.0.1", port), timeout=1.0)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.05)
        if not udp:
            self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sock.settimeout(timeout_s)
        self.mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        self.mav.robust_parsing = True
        self.pending: list = []
        self.received: dict[str, list] = {}
        self.send(mavlink2.MAVLink_heartbeat_message(2, autopilot, 0, 0, 3, 3))
        if state_interval_us is not None:
            self.set_interval(115, state_interval_us)

    def send(self, msg) -> None:
        self.sock.sendall(pack(msg, self.mav))

    def send_raw(self, data: bytes) -> None:
        self.sock.sendall(data)

    def set_interval(self, msg_id: int, interval_us: int) -> None:
        self.send(
            mavlink2.MAVLink_command_long_message(
                0, 0, 511, 0, float(msg_id), float(interval_us), 0, 0, 0, 0, 0
            )
        )

    def actuators(self, t_us: int, u: tuple[float, ...], armed: bool = True) -> None:
        controls = [*u, *([0.0] * (16 - len(u)))]
        self.send(
            mavlink2.MAVLink_hil_actuator_controls_message(t_us, controls, 129 if armed else 1, 1)
        )

    def next(self, name: str | None = None, timeout_s: float = 10.0):
        """The next message (of type `name`), recording every message by type on the way."""
        deadline = time.monotonic() + timeout_s
        while True:
            while self.pending:
                m = self.pending.pop(0)
                self.received.setdefault(m.get_type(), []).append(m)
                if name is None or m.get_type() == name:
                    return m
            if time.monotonic() > deadline:
                raise TimeoutError(f"no {name or 'message'} within {timeout_s} s")
            data = self.sock.recv(65536)
            if not data:
                raise ConnectionError("sitl closed the connection")
            self.pending.extend(self.mav.parse_buffer(data) or [])

    def fly(
        self,
        steps: int,
        policy: Callable[[object, dict], tuple[float, ...]],
        sleep: Callable[[], float] | None = None,
        trigger: str = "HIL_SENSOR",
    ) -> list:
        """Answer `steps` HIL_SENSOR messages with policy(sensor, latest messages by type);
        returns the HIL_SENSOR messages answered. PX4 answers on HIL_SENSOR; a controller that
        needs the step's ground truth (sent after HIL_SENSOR) answers on `trigger` instead,
        once it carries the sensor's time."""
        sensors = []
        # What came before (while waiting for an ACK, say) counts: the sensors of the current
        # time may have arrived then, their state message only now.
        latest: dict = {k: v[-1] for k, v in self.received.items()}
        while len(sensors) < steps:
            m = self.next()
            latest[m.get_type()] = m
            if m.get_type() != trigger:
                continue
            sensor = latest.get("HIL_SENSOR")
            if sensor is None or sensor.time_usec != m.time_usec:
                continue
            sensors.append(sensor)
            if sleep is not None:
                time.sleep(sleep())
            self.actuators(sensor.time_usec, policy(sensor, latest))
        return sensors

    def close(self) -> None:
        self.sock.close()
