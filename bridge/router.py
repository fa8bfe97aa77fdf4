"""`quadlink bridge`'s MAVLink router: the controller's vehicle link on one side, any number of
ground stations on the other (DESIGN.md, ground stations; mavlink-router is the reference).
I/O shell around bridge.routing.

Endpoints: "vehicle" (UDP, listening on 14590 + instance: the controller writes first), "gcs"
(UDP to 127.0.0.1:14550), "offboard" (UDP to 127.0.0.1:14540 + instance) and any from
[bridge] endpoints. A UDP endpoint's links are its configured address and every address that
writes to it (forgotten after peer_timeout_s of silence); a TCP endpoint's links are its
connections. Each datagram is parsed on its own (a frame cut short is counted, not carried into
the next datagram); frames are checked (CRC) and decoded with pymavlink, then forwarded as the
bytes that arrived. Faults are counted per link and logged once per kind, then every 5 s; the
loop never stops for them. An optional `tap` (the Zenoh gateway) sees every frame without ever
being waited for: it must not block.
"""

from __future__ import annotations

import contextlib
import logging
import select
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from quadlink.bridge.params import BridgeConfig, parse_endpoint, parse_host_port
from quadlink.bridge.routing import (
    LinkStats,
    TokenBucket,
    destinations,
    setup_signing_destinations,
)
from quadlink.common import keyfile
from quadlink.common import signing as sg
from quadlink.common.faults import FaultLog
from quadlink.common.schema import ConfigError
from quadlink.common.shell import resolved
from quadlink.common.wire import dialect, header, is_bad, receiver

log = logging.getLogger("quadlink.bridge")

FLOOD_BURST = 500  # frames a client may send at once before max_rx_rate applies
# A TCP client that reads slower than it is sent to: whole frames wait up to this many bytes for
# it (a few seconds of telemetry), then whole frames are dropped and counted. Never a frame cut
# short: the stream stays parseable (mavlink-router keeps a bounded queue the same way).
TCP_QUEUE_BYTES = 1 << 18


@dataclass(eq=False)
class Link:
    """One peer of an endpoint: an address on its UDP socket, or a TCP connection."""

    name: str
    endpoint: Endpoint
    addr: tuple[str, int] | None = None
    sock: socket.socket | None = None  # TCP
    permanent: bool = False  # the configured address: never forgotten
    is_vehicle: bool = False
    stats: LinkStats = field(default_factory=LinkStats)
    seen: set[tuple[int, int]] = field(default_factory=set)
    mav: dialect.MAVLink = field(default_factory=receiver)
    bucket: TokenBucket | None = None
    last_rx: float = field(default_factory=time.monotonic)
    queued: bytearray = field(default_factory=bytearray)  # TCP: what the kernel did not take

    def send(self, data: bytes) -> bool:
        """Send one frame; False when it could not go (counted by the caller)."""
        try:
            if self.sock is None:
                self.endpoint.sock.sendto(data, self.addr)
            elif self.queued:
                if len(self.queued) + len(data) > TCP_QUEUE_BYTES:
                    return False
                self.queued += data
                self.flush()
            else:
                sent = self.sock.send(data)
                self.queued += data[sent:]
        except (BlockingIOError, InterruptedError):
            if self.sock is None:
                return False
            self.queued += data  # nothing of it went
        except OSError:
            return False
        self.stats.tx_frames += 1
        self.stats.tx_bytes += len(data)
        return True

    def flush(self) -> None:
        """Hand the kernel what it will take of the queue (TCP)."""
        with contextlib.suppress(BlockingIOError, InterruptedError):
            del self.queued[: self.sock.send(self.queued)]


@dataclass(eq=False)
class Endpoint:
    """A socket and its links."""

    name: str
    kind: str  # udp, udp-listen, tcp-listen
    sock: socket.socket
    links: dict[object, Link] = field(default_factory=dict)

    def fileno(self) -> int:
        return self.sock.fileno()


def _udp(host: str, port: int) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)  # bursts while we are busy
    s.bind((host, port))
    s.setblocking(False)
    return s


class Router:
    """The endpoints and the loop that routes between them."""

    def __init__(self, cfg: BridgeConfig, instance: int = 0,
                 tap: Callable[[Link, object, bytes], None] | None = None,
                 security: sg.SecurityConfig | None = None) -> None:  # fmt: skip
        self.cfg, self.tap = cfg, tap
        self.tap_tx: Callable[[str, bytes], None] | None = None  # (endpoint name, frame)
        self.faults = FaultLog(log=log)
        self.endpoints: list[Endpoint] = []
        port = cfg.vehicle_port_base + instance if cfg.vehicle_port_base else 0
        self.vehicle = self._add("vehicle", "udp-listen", cfg.vehicle_bind, port)
        if cfg.gcs:
            self._add("gcs", "udp", *parse_host_port(cfg.gcs, "bridge.gcs"))
        if cfg.offboard:
            host, p = parse_host_port(cfg.offboard, "bridge.offboard")
            self._add("offboard", "udp", host, p + instance)
        for i, text in enumerate(cfg.endpoints):
            self._add(f"ep{i}", *parse_endpoint(text))
        self.internal: list[Link] = []  # links inside this process (the Zenoh gateway)
        self.started = time.monotonic()
        sec = security or sg.SecurityConfig()
        self.key_file = Path(sec.signing_key_file) if sec.signing_key_file else None
        self.require_signed = frozenset(sec.bridge_require_signed)
        names = {e.name for e in self.endpoints}
        if not self.require_signed <= names:
            raise ConfigError(
                f"security.bridge_require_signed: no endpoint "
                f"{sorted(self.require_signed - names)}; have {sorted(names)}"
            )
        if self.require_signed and self.key_file is None:
            raise ConfigError("security.bridge_require_signed needs security.signing_key_file")
        # The vehicle's key (its file: SETUP_SIGNING may change it): what the bridge checks
        # its required endpoints with and signs its own commands with.
        self.signing = sg.Signing()
        self.key_stamp: tuple[int, int] | None = None
        self.next_key_check = 0.0
        self.reload_key()

    def _add(self, name: str, kind: str, host: str, port: int) -> Endpoint:
        cfg = self.cfg
        if kind == "udp":
            ep = Endpoint(name, kind, _udp("0.0.0.0", 0))
            addr = resolved(host, port)  # the key its replies arrive under
            ep.links[addr] = Link(
                name,
                ep,
                addr=addr,
                permanent=True,
                bucket=TokenBucket(cfg.max_rx_rate, FLOOD_BURST),
            )
        elif kind == "udp-listen":
            ep = Endpoint(name, kind, _udp(host, port))
        else:
            srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            srv.bind((host, port))
            srv.listen(8)
            srv.setblocking(False)
            ep = Endpoint(name, kind, srv)
        self.endpoints.append(ep)
        where = ep.sock.getsockname()
        log.info("endpoint %s: %s %s:%d%s", name, kind, *where,
                 f" -> {host}:{port}" if kind == "udp" else "")  # fmt: skip
        return ep

    def address(self, name: str) -> tuple[str, int]:
        """Where endpoint `name` is bound (tests and logs)."""
        return next(e for e in self.endpoints if e.name == name).sock.getsockname()

    def links(self) -> list[Link]:
        return [k for e in self.endpoints for k in e.links.values()] + self.internal

    def add_internal(self, name: str, deliver: Callable[[bytes], None]) -> Link:
        """A link inside this process: frames routed to it are handed to deliver(frame)."""
        ep = Endpoint(name, "internal", socket.socket(socket.AF_INET, socket.SOCK_DGRAM))
        link = Link(name, ep, permanent=True)
        link.send = lambda data: (deliver(data), True)[1]  # type: ignore[method-assign]
        self.internal.append(link)
        return link

    # ------------------------------------------------------------ receiving
    def poll(self, timeout_s: float, wake: socket.socket | None = None) -> bool:
        """Serve whatever is ready within timeout_s; True when `wake` became readable."""
        tcp = [k for e in self.endpoints for k in e.links.values() if k.sock is not None]
        socks: list = [*self.endpoints, *(k.sock for k in tcp)]
        if wake is not None:
            socks.append(wake)
        waiting = [k.sock for k in tcp if k.queued]
        try:
            ready, writable, _ = select.select(socks, waiting, [], timeout_s)
        except (OSError, ValueError):  # a socket closed under us: the next pass rebuilds
            return False
        for k in tcp:
            if k.sock in writable:
                with contextlib.suppress(OSError):  # a reset: its read says gone
                    k.flush()
        woken = False
        for r in ready:
            if r is wake:
                woken = True
            elif isinstance(r, Endpoint):
                self._read_endpoint(r)
            else:
                self._read_tcp(r)
        self._expire()
        if time.monotonic() >= self.next_key_check:
            self.reload_key()
        return woken

    def reload_key(self) -> None:
        """The key file read again when it changed (checked once a second); a bad file is a
        fault, the key kept."""
        self.next_key_check = time.monotonic() + 1.0
        if self.key_file is None:
            return
        try:
            st = self.key_file.stat()
            stamp = (st.st_mtime_ns, st.st_size)
            if stamp == self.key_stamp:
                return
            self.key_stamp = stamp
            new = keyfile.read_key_file(self.key_file)
        except FileNotFoundError:
            new, self.key_stamp = sg.Signing(), None
        except (OSError, ValueError) as e:
            self.faults("signing key", str(e))
            return
        if new.key != self.signing.key:
            self.signing.key = new.key
            self.signing.streams.clear()
            log.info("signing key %s: signing %s", self.key_file,
                     "on" if self.signing.on else "off")  # fmt: skip
        self.signing.timestamp = max(self.signing.timestamp, new.timestamp)

    def _read_endpoint(self, ep: Endpoint) -> None:
        if ep.kind == "tcp-listen":
            with contextlib.suppress(BlockingIOError, OSError):
                conn, addr = ep.sock.accept()
                conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                conn.setblocking(False)
                ep.links[conn] = self._new_link(ep, addr, conn)
                log.info("%s: client %s:%d connected", ep.name, *addr)
            return
        for _ in range(256):  # a bounded batch: the other sockets get their turn
            try:
                data, addr = ep.sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as e:  # ICMP port unreachable from a peer that went
                self.faults("udp error", f"{ep.name}: {e}")
                return
            link = ep.links.get(addr)
            if link is None:
                link = ep.links[addr] = self._new_link(ep, addr, None)
                log.info("%s: client %s:%d", ep.name, *addr)
            self._frames(link, data, datagram=True)

    def _new_link(self, ep: Endpoint, addr, sock) -> Link:
        link = Link(f"{ep.name}:{addr[0]}:{addr[1]}", ep, addr=addr, sock=sock,
                    is_vehicle=ep is self.vehicle)  # fmt: skip
        if ep is not self.vehicle:
            link.bucket = TokenBucket(self.cfg.max_rx_rate, FLOOD_BURST)
        return link

    def _read_tcp(self, sock: socket.socket) -> None:
        ep = next(e for e in self.endpoints if sock in e.links)
        link = ep.links[sock]
        try:
            data = sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            log.info("%s: %s gone", ep.name, link.name)
            sock.close()
            del ep.links[sock]
            return
        self._frames(link, data, datagram=False)

    def _expire(self) -> None:
        now = time.monotonic()
        for ep in self.endpoints:
            if ep.kind == "tcp-listen":
                continue
            for addr, link in list(ep.links.items()):
                if not link.permanent and now - link.last_rx > self.cfg.peer_timeout_s:
                    log.info("%s: %s silent for %.0f s: forgotten", ep.name, link.name,
                             now - link.last_rx)  # fmt: skip
                    del ep.links[addr]

    def _frames(self, link: Link, data: bytes, datagram: bool) -> None:
        link.last_rx = now = time.monotonic()
        try:
            msgs = link.mav.parse_buffer(data) or []
        except Exception as e:  # pymavlink raises on some malformed input despite robust parsing
            msgs = []
            self.faults("malformed", f"{link.name}: {e}")
        if datagram and link.mav.buf_len() > 0:
            link.stats.truncated += 1
            self.faults("truncated frame", f"{link.name}: {link.mav.buf_len()} bytes left over")
            link.mav = receiver()  # a datagram's leftover never joins the next one
        checked = link.endpoint.name in self.require_signed
        for m in msgs:
            if is_bad(m):
                link.stats.crc_errors += 1
                self.faults("bad frame", f"{link.name}: {m.reason}")
                continue
            if checked:
                _, sysid, compid = header(m)
                why = self.signing.check(bytes(m.get_msgbuf()), m.get_msgId(), sysid, compid)
                if why is not None:
                    link.stats.signing_refused += 1
                    self.faults("signing", f"{link.name}: {m.get_type()} refused: {why}")
                    continue
            self.route(link, m, now)

    # ------------------------------------------------------------ routing
    def route(self, source: Link, m, now: float | None = None) -> list[Link]:
        """Forward the frame of message m from `source`; the links it went to."""
        frame = bytes(m.get_msgbuf())
        seq, sysid, compid = header(m)
        if source.bucket is not None and not source.bucket.take(now or time.monotonic()):
            source.stats.flood_dropped += 1
            self.faults("flood", f"{source.name} beyond {self.cfg.max_rx_rate:g} frames/s")
            return []
        source.stats.received(sysid, compid, seq, len(frame))
        source.seen.add((sysid, compid))
        setup = m.get_msgId() == sg.SETUP_SIGNING
        if self.tap is not None and not setup:
            self.tap(source, m, frame)
        links = self.links()
        seen = {k: k.seen for k in links}
        target_sys = getattr(m, "target_system", 0) or 0
        target_comp = getattr(m, "target_component", 0) or 0
        out = destinations(source, links, seen, target_sys, target_comp)
        if setup:
            out = setup_signing_destinations(out, {k: k.is_vehicle for k in out}, target_sys)
        if target_sys and not out:
            source.stats.unroutable += 1
            self.faults("unroutable", f"{m.get_type()} for {target_sys}/{target_comp} from "
                                      f"{source.name}: no link has seen it")  # fmt: skip
        for k in out:
            if not k.send(frame):
                k.stats.tx_dropped += 1
                self.faults("send failed", f"to {k.name}")
            elif self.tap_tx is not None:
                self.tap_tx(k.endpoint.name, frame)
        return out

    def stats(self) -> dict[str, dict[str, int]]:
        """Every link's counters, by link name."""
        return {k.name: k.stats.as_dict() for k in self.links()}

    def close(self) -> None:
        for ep in self.endpoints:
            for k in ep.links.values():
                if k.sock is not None:
                    k.sock.close()
            ep.sock.close()
        for k in self.internal:
            k.endpoint.sock.close()
