"""`quadlink health`: a container health check with no side effects (DESIGN.md: health, not
sleeps). It reads the kernel's socket tables (/proc/net/tcp, udp and their IPv6 twins) instead
of connecting: a probe connection would look like an autopilot to the simulator."""

from __future__ import annotations

import argparse
from pathlib import Path

TCP_LISTEN, TCP_ESTABLISHED, UDP_BOUND = "0A", "01", "07"


def sockets(proto: str) -> list[tuple[int, int, str]]:
    """(local port, remote port, state) of every socket in /proc/net/<proto>[6]."""
    out = []
    for name in (proto, proto + "6"):
        path = Path("/proc/net") / name
        if not path.exists():
            continue
        for line in path.read_text().splitlines()[1:]:
            cols = line.split()
            local, remote, state = cols[1], cols[2], cols[3]
            out.append((int(local.rsplit(":", 1)[1], 16), int(remote.rsplit(":", 1)[1], 16), state))
    return out


def healthy(args: argparse.Namespace) -> tuple[bool, str]:
    """Whether every check given holds, and what failed."""
    tcp = sockets("tcp") if args.tcp_listen is not None or args.tcp_connected is not None else []
    udp = sockets("udp") if args.udp_bound is not None else []
    if args.tcp_listen is not None and (args.tcp_listen, TCP_LISTEN) not in {
            (lp, st) for lp, _, st in tcp}:  # fmt: skip
        return False, f"nothing listens on TCP {args.tcp_listen}"
    if args.udp_bound is not None and (args.udp_bound, UDP_BOUND) not in {
            (lp, st) for lp, _, st in udp}:  # fmt: skip
        return False, f"nothing is bound to UDP {args.udp_bound}"
    if args.tcp_connected is not None and (args.tcp_connected, TCP_ESTABLISHED) not in {
            (rp, st) for _, rp, st in tcp}:  # fmt: skip
        return False, f"no connection to TCP port {args.tcp_connected}"
    return True, "healthy"


def cmd_health(args: argparse.Namespace, _cfg: object) -> int:
    """Exit 0 when every check holds, else 1; says which failed."""
    ok, why = healthy(args)
    print(why)
    return 0 if ok else 1


def add_parser(sub: argparse._SubParsersAction) -> None:
    """The `health` subcommand of `quadlink`."""
    h = sub.add_parser("health", help="container health check: sockets listening or connected")
    h.add_argument("--tcp-listen", type=int, default=None, help="a TCP port something listens on")
    h.add_argument("--udp-bound", type=int, default=None, help="a UDP port something has bound")
    h.add_argument(
        "--tcp-connected",
        type=int,
        default=None,
        help="a remote TCP port this container is connected to (the controller: 4560)",
    )
    h.add_argument("--process", action="store_true", help="only that quadlink runs")
    h.set_defaults(func=cmd_health)
