"""`quadlink sitl`: the simulator process, PX4's simulator MAVLink interface. I/O shell
(registered by quadlink.cli)."""

from __future__ import annotations

import argparse
import logging

from quadlink.common.schema import ConfigError, with_overrides
from quadlink.common.shell import log_to_stderr, positive_seconds, stop_on_signals
from quadlink.sitl.config import SimulatorSettings


def cmd_sitl(args: argparse.Namespace, cfg: SimulatorSettings) -> int:
    """Run the MAVLink simulator until SIGINT or SIGTERM."""
    from quadlink.sitl.server import Simulator, speed_factor_from_env

    log_to_stderr()
    changes: dict = {}
    for key in ("instance", "bind", "port_base", "on_reconnect", "transport"):
        if getattr(args, key) is not None:
            changes[key] = getattr(args, key)
    if args.realtime:
        changes["lockstep"] = False
    try:
        speed = speed_factor_from_env(cfg.sitl.speed_factor)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    changes["speed_factor"] = args.speed_factor or speed
    cfg = with_overrides(cfg, sitl=changes)
    sim = Simulator(cfg)
    try:
        sim.bind()
    except OSError as e:
        raise ConfigError(
            f"cannot listen on {cfg.sitl.bind}:{cfg.sitl.port}: {e.strerror}"
        ) from None
    stop_on_signals(sim.stop)
    sim.serve_forever()
    logging.getLogger("quadlink.sitl").info("stopped; faults: %s", sim.faults.counts or "none")
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """The `sitl` subcommand of `quadlink`."""
    sitl = sub.add_parser("sitl", help="the MAVLink simulator (PX4's simulator interface)")
    sitl.add_argument("--config", default=None, help="TOML file (default: the paper's values)")
    sitl.add_argument("--instance", type=int, default=None, help="port 4560 + i, sysid 1 + i")
    sitl.add_argument("--bind", default=None, help="listen address (default 127.0.0.1)")
    sitl.add_argument("--port-base", type=int, default=None, help="default 4560; 0: any free")
    sitl.add_argument("--realtime", action="store_true", help="wall-clock pacing, no lockstep")
    sitl.add_argument(
        "--speed-factor",
        type=positive_seconds,
        default=None,
        help="x real time (default: PX4_SIM_SPEED_FACTOR or the config)",
    )
    sitl.add_argument("--on-reconnect", choices=("fresh", "resume"), default=None)
    sitl.add_argument("--transport", choices=("tcp", "udp"), default=None, help="default tcp")
    sitl.set_defaults(func=cmd_sitl)
