"""`quadlink health`: a container health check with no side effects (DESIGN.md: health, not
sleeps). It reads the kernel's socket tables (/proc/net/tcp, udp and their IPv6 twins) instead
of connecting: a probe connection would look like an autopilot to the simulator.

`quadlink health --signing [CONFIG]` asks the bridge instead (a Zenoh get of
telemetry/security, as a monitor: CONFIG's [zenoh]) what MAVLink signing refused, on the vehicle
by reason and on the bridge by link; exit 1 when nothing answers."""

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


def signing_counts(config: str, instance: int | None) -> tuple[bool, str]:
    """What the bridge says signing refused (telemetry/security), in a line."""
    import json

    from quadlink.bridge.zsession import key_prefix, open_session
    from quadlink.config import load_config

    cfg = load_config(config or None)
    vehicle = cfg.bridge.vehicle_key(cfg.sitl.instance if instance is None else instance)
    key = f"{key_prefix(vehicle)}/telemetry/security"
    with open_session(cfg.zenoh, listens=False) as z:
        for reply in z.get(key, timeout=5.0):
            if reply.ok is not None:
                d = json.loads(reply.ok.payload.to_bytes())
                forms = (("vehicle_refused", "{n} {k}"), ("bridge_refused", "{n} on {k}"))
                said = [", ".join(form.format(n=n, k=k) for k, n in sorted(d[side].items()) if n)
                        or "nothing" for side, form in forms]  # fmt: skip
                return True, f"signing refused: by the vehicle {said[0]}; by the bridge {said[1]}"
    return False, f"no answer to {key} (is the bridge up, and may this session read it?)"


def cmd_health(args: argparse.Namespace, _cfg: object) -> int:
    """Exit 0 when every check holds, else 1; says which failed."""
    if args.signing is not None:
        ok, why = signing_counts(args.signing, args.instance)
    else:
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
    h.add_argument("--signing", nargs="?", const="", default=None, metavar="CONFIG",
                   help="instead: what MAVLink signing refused, from the bridge over Zenoh "
                   "(CONFIG's [zenoh]; default the paper's configuration)")  # fmt: skip
    h.add_argument("--instance", type=int, default=None, help="with --signing: the vehicle")
    h.set_defaults(func=cmd_health)
