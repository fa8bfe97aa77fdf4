"""`quadlink bridge` (the MAVLink router and, unless [bridge] zenoh = false, the Zenoh gateway),
`quadlink record` (Zenoh to MCAP), `quadlink plot` (a record's figures), `quadlink monitor` and
`quadlink foxglove` (live views), `quadlink mission run` (a mission file flown and judged).
I/O shell."""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import time
from pathlib import Path

from sitl.config import load_config, with_overrides
from sitl.params import ConfigError

log = logging.getLogger("quadlink.bridge")


def cmd_bridge(args: argparse.Namespace) -> int:
    """Route MAVLink between the vehicle and ground stations; publish it on Zenoh."""
    from bridge.router import Router

    logging.basicConfig(level=logging.INFO, stream=sys.stderr,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")  # fmt: skip
    cfg = load_config(args.config)
    changes = {k: v for k, v in (("vehicle_port_base", args.port_base), ("gcs", args.gcs),
                                 ("offboard", args.offboard)) if v is not None}  # fmt: skip
    if args.no_zenoh:
        changes["zenoh"] = False
    if args.endpoint:
        changes["endpoints"] = (*cfg.bridge.endpoints, *args.endpoint)
    cfg = with_overrides(cfg, bridge=changes)
    instance = cfg.sitl.instance if args.instance is None else args.instance
    try:
        router = Router(cfg.bridge, instance)
    except OSError as e:
        raise ConfigError(f"cannot open the bridge's sockets: {e}") from None
    stopped = _signals()
    gateway = None
    try:
        if cfg.bridge.zenoh:
            from bridge.gateway import Gateway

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


def add_parser(sub) -> None:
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


def _vehicle(cfg, instance: int | None) -> str:
    return cfg.bridge.vehicle_key(cfg.sitl.instance if instance is None else instance)


def cmd_record(args: argparse.Namespace) -> int:
    """Record one vehicle's raw frames and telemetry from Zenoh into an MCAP file."""
    from bridge.record import Recorder

    logging.basicConfig(level=logging.INFO, stream=sys.stderr,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")  # fmt: skip
    cfg = load_config(args.config)
    vehicle = args.vehicle or _vehicle(cfg, args.instance)
    stopped = _signals()
    rec = Recorder(Path(args.out), cfg.zenoh, vehicle)
    log.info("recording quadlink/%s to %s", vehicle, args.out)
    t_end = time.monotonic() + args.duration if args.duration else float("inf")
    try:
        while not stopped and time.monotonic() < t_end:
            time.sleep(0.05)
    finally:
        summary = rec.close()
    lost = sum(v["lost"] for v in summary["loss"].values())
    frames = sum(v["frames"] for v in summary["loss"].values())
    print(json.dumps(summary))
    print(f"recorded {frames} frames; {lost} missing by their MAVLink sequence numbers",
          file=sys.stderr)  # fmt: skip
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    """The in-process runner's figures from a flight record."""
    from bridge.record import run_from_record
    from sitl.output import write_figures

    try:
        run = run_from_record(Path(args.record))
    except (OSError, ValueError) as e:
        raise ConfigError(str(e)) from None
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    paths = write_figures(run, out, load_config(args.config).rotor.omega_max)
    print(f"{len(run.log)} samples over {run.log[-1, 0]:.1f} s: " + ", ".join(map(str, paths)))
    return 0


def add_record_parsers(sub) -> None:
    """The `record` and `plot` subcommands of `quadlink`."""
    rec = sub.add_parser("record", help="record a vehicle's MAVLink and telemetry (Zenoh -> MCAP)")
    rec.add_argument("out", help="the .mcap file to write")
    rec.add_argument("--config", default=None, help="TOML file ([zenoh], [bridge])")
    rec.add_argument("--instance", type=int, default=None)
    rec.add_argument("--vehicle", default=None, help="<vehicle> of the key expressions")
    rec.add_argument("--duration", type=float, default=None, help="s; default until Ctrl-C")
    rec.set_defaults(func=cmd_record)
    plot = sub.add_parser("plot", help="the paper's figures from a flight record (.mcap)")
    plot.add_argument("record")
    plot.add_argument("--out", default="out/record", help="directory for the PNG files")
    plot.add_argument("--config", default=None)
    plot.set_defaults(func=cmd_plot)


def _signals() -> list[bool]:
    stopped: list[bool] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stopped.append(True))
    return stopped


def cmd_monitor(args: argparse.Namespace) -> int:
    """The live terminal view of one vehicle, from Zenoh."""
    from bridge.monitor import run_monitor

    cfg = load_config(args.config)
    plain = args.plain or not sys.stdout.isatty()
    run_monitor(cfg.zenoh, args.vehicle or _vehicle(cfg, args.instance), args.duration, plain,
                _signals())  # fmt: skip
    return 0


def cmd_foxglove(args: argparse.Namespace) -> int:
    """Serve one vehicle's telemetry to Foxglove over WebSocket, from Zenoh."""
    from bridge.monitor import run_foxglove

    cfg = load_config(args.config)
    run_foxglove(cfg.zenoh, args.vehicle or _vehicle(cfg, args.instance), args.host, args.port,
                 _signals())  # fmt: skip
    return 0


def add_monitor_parsers(sub) -> None:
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


def cmd_mission(args: argparse.Namespace) -> int:
    """Fly a mission file against a MAVLink vehicle; exit 0 when it passed, 1 when it failed."""
    from bridge.mission_runner import MissionRun
    from bridge.missions import MissionFileError, read_mission

    try:
        items = read_mission(Path(args.file))
    except MissionFileError as e:
        raise ConfigError(str(e)) from None
    if not items:
        raise ConfigError(f"{args.file}: no mission items")
    run = MissionRun(args.connect, say=lambda text: print(text, flush=True))
    try:
        outcome = run.fly(items, args.timeout, args.tolerance)
    finally:
        run.close()
    return 0 if outcome.ok else 1


def add_mission_parser(sub) -> None:
    """The `mission` subcommand of `quadlink`."""
    m = sub.add_parser("mission", help="fly a mission file (.plan, WPL 110) and judge it")
    msub = m.add_subparsers(dest="action", required=True)
    run = msub.add_parser("run", help="upload, arm, fly, pass or fail")
    run.add_argument("file", help="a QGroundControl .plan or a WPL 110 file")
    run.add_argument("--connect", default="udpin:0.0.0.0:14540",
                     help="pymavlink URL of the vehicle (default: where the bridge sends "
                     "offboard traffic, udpin:0.0.0.0:14540)")  # fmt: skip
    run.add_argument("--timeout", type=float, default=300.0, help="s for the whole mission")
    run.add_argument(
        "--tolerance",
        type=float,
        default=None,
        help="m: fail if the vehicle reached a position item further off",
    )
    run.set_defaults(func=cmd_mission)
