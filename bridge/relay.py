"""`quadlink relay`: a link-fault relay between any two MAVLink endpoints (or any UDP or TCP
peers): it listens where a peer sends or connects, forwards to the target, and applies
bridge.impair's faults to both directions, seeded. I/O shell.

UDP: datagrams to LISTEN go to TARGET from the relay's own socket; what TARGET answers goes
back to the last address that sent to LISTEN. TCP: each connection to LISTEN opens one to
TARGET; bytes go both ways with the delay, jitter and cap, stalls and resets. The counts per
direction are logged every 10 s and at the end (and written as JSON with --stats).
"""

from __future__ import annotations

import argparse
import contextlib
import heapq
import itertools
import json
import logging
import select
import socket
import struct
import time
from pathlib import Path

import numpy as np

from quadlink.bridge.impair import (
    RTO_S,
    Faults,
    Lane,
    Recovery,
    schedule,
    segment_lost,
    stalled,
)
from quadlink.bridge.params import parse_host_port
from quadlink.common.schema import ConfigError
from quadlink.common.shell import log_to_stderr, resolved, stop_on_signals

log = logging.getLogger("quadlink.relay")
REPORT_S = 10.0


class Relay:
    """The relay's sockets, its queue of what is due when, and its lanes (up: to TARGET)."""

    def __init__(self, kind: str, listen: tuple[str, int], target: tuple[str, int],
                 faults: Faults, seed: int) -> None:  # fmt: skip
        self.kind, self.target, self.f = kind, resolved(*target), faults
        # What a byte stream takes of the faults; its bytes never wait out (TCP holds them).
        self.stream = Faults(delay_s=faults.delay_s, jitter_s=faults.jitter_s,
                             rate_bps=faults.rate_bps, queue_s=1e9)  # fmt: skip
        self.rng = np.random.default_rng(seed)
        self.up, self.down = Lane(), Lane()
        self.due: list[tuple[float, int, socket.socket, tuple[str, int] | None, bytes]] = []
        self.n = itertools.count()
        self.client: tuple[str, int] | None = None
        if kind == "udp":
            self.a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.a.bind(listen)
            self.b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.b.bind(("127.0.0.1" if self.target[0].startswith("127.") else "0.0.0.0", 0))
            self.b.setblocking(False)
            for s in (self.a, self.b):  # a burst waits in the kernel, not lost there
                s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        else:
            self.a = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            self.a.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.a.bind(listen)
            self.a.listen(4)
        self.a.setblocking(False)
        # TCP: peer socket -> (its other side, lane, opened at [s, monotonic])
        self.pairs: dict[socket.socket, tuple[socket.socket, Lane, float]] = {}
        self.recovering: dict[socket.socket, Recovery] = {}  # TCP: by the socket it goes to

    def address(self) -> tuple[str, int]:
        return self.a.getsockname()

    def sockets(self) -> list[socket.socket]:
        return [self.a, self.b] if self.kind == "udp" else [self.a, *self.pairs]

    def poll(self, timeout_s: float) -> None:
        """Serve what is ready within timeout_s, then send what is due."""
        now = time.monotonic()
        if self.due:
            timeout_s = max(0.0, min(timeout_s, self.due[0][0] - now))
        for r in self.recovering.values():
            timeout_s = max(0.0, min(timeout_s, r.lost_at + self.f.rto_s - now))
        try:
            ready, _, _ = select.select(self.sockets(), [], [], timeout_s)
        except (OSError, ValueError):
            ready = []
        now = time.monotonic()
        for s in ready:
            if self.kind == "udp":
                self._read_udp(s, now)
            elif s is self.a:
                self._accept(now)
            else:
                self._read_tcp(s, now)
        if self.kind == "tcp":
            for sock, r in list(self.recovering.items()):
                if (at := r.due(self.f, time.monotonic())) is not None:  # the timeout's
                    self._release(sock, at)
            self._resets(time.monotonic())
        self._send_due(time.monotonic())

    def _queue(self, lane: Lane, sock: socket.socket, to: tuple[str, int] | None, data: bytes,
               now: float, opened: float | None = None) -> None:  # fmt: skip
        if sock.fileno() < 0:
            return
        if opened is None:
            copies = schedule(self.f, lane, self.rng, data, now)
        else:  # a byte stream: delay, jitter (the order kept), cap, stalls, retransmissions
            r = self.recovering.get(sock)
            if r is not None:  # behind a lost segment: it waits
                r.held.append(data)
                r.later += 1
                if (at := r.due(self.f, now)) is not None:
                    self._release(sock, at)
                return
            if segment_lost(self.f, lane, self.rng):
                self.recovering[sock] = Recovery(now, [data])
                return
            copies = schedule(self.stream, lane, self.rng, data, now)
            hold = stalled(self.f, now - opened)
            copies = [(max(t, self._last_due(sock), now + hold), d) for t, d in copies]
        for t, d in copies:
            heapq.heappush(self.due, (t, next(self.n), sock, to, d))

    def _last_due(self, sock: socket.socket) -> float:
        return max((t for t, _, s, _, _ in self.due if s is sock), default=-np.inf)

    def _release(self, sock: socket.socket, at: float) -> None:
        """A lost segment sent again, and what waited behind it, all reaching sock at `at`."""
        r = self.recovering.pop(sock)
        at = max(at, self._last_due(sock))
        for d in r.held:
            heapq.heappush(self.due, (at, next(self.n), sock, None, d))

    def _send_due(self, now: float) -> None:
        while self.due and self.due[0][0] <= now:
            _, _, sock, to, data = heapq.heappop(self.due)
            with contextlib.suppress(OSError):
                if to is None:
                    sock.sendall(data)
                else:
                    sock.sendto(data, to)

    # ------------------------------------------------------------ UDP
    def _read_udp(self, s: socket.socket, now: float) -> None:
        while True:
            try:
                data, addr = s.recvfrom(65536)
            except OSError:
                return
            if s is self.a:
                self.client = addr
                self._queue(self.up, self.b, self.target, data, now)
            elif self.client is not None:
                self._queue(self.down, self.a, self.client, data, now)

    # ------------------------------------------------------------ TCP
    def _accept(self, now: float) -> None:
        with contextlib.suppress(BlockingIOError, OSError):
            c, addr = self.a.accept()
            try:
                t = socket.create_connection(self.target, timeout=5.0)
            except OSError as e:
                log.warning("target %s:%d: %s; %s:%d closed", *self.target, e, *addr)
                c.close()
                return
            for s in (c, t):
                s.setblocking(False)
                s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.pairs[c] = (t, self.up, now)
            self.pairs[t] = (c, self.down, now)
            log.info("tcp %s:%d <-> %s:%d", *addr, *self.target)

    def _read_tcp(self, s: socket.socket, now: float) -> None:
        if s not in self.pairs:
            return
        other, lane, opened = self.pairs[s]
        try:
            data = s.recv(65536)
        except BlockingIOError:
            return
        except OSError:
            data = b""
        if not data:
            self._close(s, reset=False)
            return
        self._queue(lane, other, None, data, now, opened)

    def _resets(self, now: float) -> None:
        if not self.f.reset_after_s:
            return
        for s, (_, lane, opened) in list(self.pairs.items()):
            if s in self.pairs and now - opened >= self.f.reset_after_s:
                lane.counts["reset"] += 1
                self._close(s, reset=True)

    def _close(self, s: socket.socket, reset: bool) -> None:
        other = self.pairs.pop(s, (None,))[0]
        self.pairs.pop(other, None)
        for x in (s, other):
            if x is None:
                continue
            if reset:  # SO_LINGER 0: close() sends RST, as a reset link does
                with contextlib.suppress(OSError):
                    x.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
            x.close()

    def stats(self) -> dict[str, dict[str, int]]:
        return {"up": dict(self.up.counts), "down": dict(self.down.counts)}

    def close(self) -> None:
        for s in [self.a, *([self.b] if self.kind == "udp" else []), *self.pairs]:
            s.close()


def cmd_relay(args: argparse.Namespace, _cfg: object) -> int:
    """Relay until SIGINT or SIGTERM; the counts at the end."""
    log_to_stderr()
    faults = Faults(loss=args.loss, delay_s=args.delay, jitter_s=args.jitter,
                    duplicate=args.duplicate, reorder=args.reorder, corrupt=args.corrupt,
                    rate_bps=args.rate, stall_every_s=args.stall_every, stall_s=args.stall,
                    reset_after_s=args.reset_after, rto_s=args.rto)  # fmt: skip
    listen = parse_host_port(args.listen, "--listen")
    target = parse_host_port(args.target, "--target")
    try:
        relay = Relay(args.kind, listen, target, faults, args.seed)
    except OSError as e:
        raise ConfigError(f"relay: cannot listen on {args.listen}: {e}") from None
    stopped = stop_on_signals()
    log.info("relay ready: %s %s:%d -> %s:%d (%s; seed %d)", args.kind, *relay.address(),
             *relay.target, faults, args.seed)  # fmt: skip
    next_report = time.monotonic() + REPORT_S
    try:
        while not stopped:
            relay.poll(0.2)
            if time.monotonic() >= next_report:
                next_report += REPORT_S
                log.info("relay: %s", relay.stats())
    finally:
        relay.close()
        log.info("relay: %s", relay.stats())
        if args.stats:
            Path(args.stats).write_text(json.dumps(relay.stats()))
    return 0


# Each fault's flag and what it means (all 0 by default: none).
FLAGS = (
    ("--loss", "probability a datagram is lost"),
    ("--delay", "s, added to each datagram"),
    ("--jitter", "s, the delay +- U(0, this)"),
    ("--duplicate", "probability sent twice"),
    ("--reorder", "probability sent at once, ahead of the delayed (netem's)"),
    ("--corrupt", "probability one bit flips"),
    ("--rate", "bit/s cap (0: none)"),
    ("--stall-every", "TCP: s between stalls"),
    ("--stall", "TCP: s each stall lasts"),
    ("--reset-after", "TCP: s after which each connection is reset (0: never)"),
    ("--rto", "TCP: s after which a lost segment is sent again (default 0.2)"),
)


def add_parser(sub: argparse._SubParsersAction) -> None:
    """The `relay` subcommand of `quadlink`."""
    p = sub.add_parser("relay", help="a link-fault relay: loss, delay, jitter, duplication, "
                       "reordering, corruption, a cap, TCP stalls and resets")  # fmt: skip
    p.add_argument("kind", choices=("udp", "tcp"))
    p.add_argument("--listen", required=True, help="HOST:PORT peers send or connect to")
    p.add_argument("--target", required=True, help="HOST:PORT it forwards to")
    for flag, text in FLAGS:
        p.add_argument(flag, type=float, default=0.0, help=text)
    p.set_defaults(rto=RTO_S)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--stats", default=None, help="write the counts here (JSON) at the end")
    p.set_defaults(func=cmd_relay)
