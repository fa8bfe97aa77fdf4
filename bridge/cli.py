"""`quadlink bridge` (the MAVLink router and, unless [bridge] zenoh = false, the Zenoh gateway),
`quadlink record` (Zenoh to MCAP), `quadlink monitor` and `quadlink foxglove` (live views).
I/O shell (registered by quadlink.cli)."""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

from quadlink.bridge.params import BridgeSettings
from quadlink.common.schema import ConfigError, with_overrides
from quadlink.common.shell import log_to_stderr, stop_on_signals

log = logging.getLogger("quadlink.bridge")


def cmd_bridge(args: argparse.Namespace, cfg: BridgeSettings) -> int:
    """Route MAVLink between the vehicle and ground stations; publish it on Zenoh."""
    from quadlink.bridge.router import Router

    log_to_stderr()
    changes = {k: v for k, v in (("vehicle_port_base", args.port_base), ("gcs", args.gcs),
                                 ("offboard", args.offboard)) if v is not None}  # fmt: skip
    if args.no_zenoh:
        changes["zenoh"] = False
    if args.endpoint:
        changes["endpoints"] = (*cfg.bridge.endpoints, *args.endpoint)
    cfg = with_overrides(cfg, bridge=changes)
    instance = cfg.sitl.instance if args.instance is None else args.instance
    try:
        router = Router(cfg.bridge, instance, security=cfg.security)
    except OSError as e:
        raise ConfigError(f"cannot open the bridge's sockets: {e}") from None
    stopped = stop_on_signals()
    gateway = None
    try:
        if cfg.bridge.zenoh:
            from quadlink.bridge.gateway import Gateway
            from quadlink.bridge.zsession import log_refusals

            if log_refusals(cfg.zenoh):
                log.info("zenoh's refusals go to this log (its access_control trace)")
            gateway = Gateway(cfg, instance, router)
        host, port = router.address("vehicle")
        log.info("bridge ready: vehicle link udp://%s:%d%s", host, port,
                 "; zenoh gateway on" if gateway else "")  # fmt: skip
        while not stopped:
            woken = router.poll(0.2, gateway.wake_r if gateway else None)
            if gateway is not None:
                gateway.service(woken)
    finally:
        if gateway is not None:
            gateway.close()
        router.close()
        for name, st in router.stats().items():
            log.info("link %s: %s", name, st)
    return 0


def add_bridge_parser(sub: argparse._SubParsersAction) -> None:
    """The `bridge` subcommand of `quadlink`."""
    br = sub.add_parser("bridge", help="route MAVLink to ground stations; publish it on Zenoh")
    br.add_argument("--config", default=None, help="TOML file (default: the paper's values)")
    br.add_argument("--instance", type=int, default=None, help="ports 14590 + i, 14540 + i")
    br.add_argument(
        "--port-base",
        type=int,
        default=None,
        help="the vehicle link's port base (default 14590; 0: any free)",
    )
    br.add_argument("--gcs", default=None, help="host:port ground stations listen on "
                    "(default 127.0.0.1:14550; empty: none)")  # fmt: skip
    br.add_argument("--offboard", default=None, help="host:port + instance MAVSDK listens on "
                    "(default 127.0.0.1:14540)")  # fmt: skip
    br.add_argument(
        "--endpoint",
        action="append",
        default=[],
        help="another endpoint: udp:H:P, udp-listen:H:P or tcp-listen:H:P",
    )
    br.add_argument("--no-zenoh", action="store_true", help="routing only, no Zenoh gateway")
    br.set_defaults(func=cmd_bridge)


def _vehicle(cfg: BridgeSettings, instance: int | None) -> str:
    return cfg.bridge.vehicle_key(cfg.sitl.instance if instance is None else instance)


def cmd_record(args: argparse.Namespace, cfg: BridgeSettings) -> int:
    """Record one vehicle's raw frames and telemetry from Zenoh into an MCAP file."""
    from quadlink.bridge.record import Recorder, summary_line

    log_to_stderr()
    vehicle = args.vehicle or _vehicle(cfg, args.instance)
    stopped = stop_on_signals()
    rec = Recorder(Path(args.out), cfg.zenoh, vehicle)
    log.info("recording quadlink/%s to %s", vehicle, args.out)
    t_end = time.monotonic() + args.duration if args.duration else float("inf")
    try:
        while not stopped and time.monotonic() < t_end:
            time.sleep(0.05)
    finally:
        summary = rec.close()
    print(json.dumps(summary))
    print(f"recorded {summary_line(summary)}", file=sys.stderr)
    return 0


def add_record_parser(sub: argparse._SubParsersAction) -> None:
    """The `record` subcommand of `quadlink`."""
    rec = sub.add_parser("record", help="record a vehicle's MAVLink and telemetry (Zenoh -> MCAP)")
    rec.add_argument("out", help="the .mcap file to write")
    rec.add_argument("--config", default=None, help="TOML file ([zenoh], [bridge])")
    rec.add_argument("--instance", type=int, default=None)
    rec.add_argument("--vehicle", default=None, help="<vehicle> of the key expressions")
    rec.add_argument("--duration", type=float, default=None, help="s; default until Ctrl-C")
    rec.set_defaults(func=cmd_record)


def cmd_monitor(args: argparse.Namespace, cfg: BridgeSettings) -> int:
    """The live terminal view of one vehicle, from Zenoh."""
    from quadlink.bridge.monitor import run_monitor

    plain = args.plain or not sys.stdout.isatty()
    run_monitor(cfg.zenoh, args.vehicle or _vehicle(cfg, args.instance), args.duration, plain,
                stop_on_signals())  # fmt: skip
    return 0


def cmd_foxglove(args: argparse.Namespace, cfg: BridgeSettings) -> int:
    """Serve one vehicle's telemetry to Foxglove over WebSocket, from Zenoh."""
    from quadlink.bridge.monitor import run_foxglove

    run_foxglove(cfg.zenoh, args.vehicle or _vehicle(cfg, args.instance), args.host, args.port,
                 stop_on_signals())  # fmt: skip
    return 0


def add_monitor_parsers(sub: argparse._SubParsersAction) -> None:
    """The `monitor` and `foxglove` subcommands of `quadlink`."""
    mon = sub.add_parser("monitor", help="live terminal view of a vehicle (from Zenoh)")
    fox = sub.add_parser("foxglove", help="Foxglove WebSocket server of a vehicle (from Zenoh)")
    for p in (mon, fox):
        p.add_argument("--config", default=None, help="TOML file ([zenoh], [bridge])")
        p.add_argument("--instance", type=int, default=None)
        p.add_argument("--vehicle", default=None, help="<vehicle> of the key expressions")
    mon.add_argument("--duration", type=float, default=None, help="s; default until Ctrl-C")
    mon.add_argument("--plain", action="store_true", help="print once a second, no redraw")
    mon.set_defaults(func=cmd_monitor)
    fox.add_argument("--host", default="127.0.0.1")
    fox.add_argument("--port", type=int, default=8765, help="0: any free port")
    fox.set_defaults(func=cmd_foxglove)


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """The bridge's subcommands of `quadlink`: bridge, record, monitor, foxglove, relay."""
    from quadlink.bridge import relay

    add_bridge_parser(sub)
    relay.add_parser(sub)
    add_record_parser(sub)
    add_monitor_parsers(sub)
