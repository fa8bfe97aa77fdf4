"""`quadlink` command line: simulate, report, sitl, controller, bridge, record, plot, monitor,
foxglove, mission, up, health. I/O shell only.

Every error a user can cause (an unknown scenario, a bad duration, a bad config file) ends in one
line on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

from bridge import cli as bridge_cli
from bridge import health as health_cli
from bridge import up as up_cli
from controller.flight import STATE_SOURCES
from sitl.config import SCENARIOS, load_config
from sitl.disturbances import KINDS
from sitl.params import ConfigError
from sitl.simulate import CONTROLLERS


class OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (the usage stays in --help)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def positive_seconds(text: str) -> float:
    """A duration in s: finite and > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not (math.isfinite(v) and v > 0.0):
        raise argparse.ArgumentTypeError(f"{text} s: must be a finite number > 0")
    return v


def cmd_simulate(args: argparse.Namespace) -> int:
    """Fly one scenario in process; write the time series, metrics and figures."""
    from sitl.output import metrics_table, write_run
    from sitl.simulate import simulate

    cfg = load_config(args.config)
    _, _, t_end = cfg.scenario(args.scenario)
    t_end = args.duration or t_end
    bar = None
    progress = None
    if t_end >= 5.0 and not args.quiet:
        from tqdm import tqdm

        bar = tqdm(
            total=round(t_end, 3),
            unit="sim s",
            desc=args.scenario,
            leave=False,
            disable=None,  # no bar when stderr is not a terminal (logs, CI)
            bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} sim s "
            "[{elapsed}<{remaining}]",
        )

        def progress(t: float) -> None:
            bar.n = round(t, 3)
            bar.refresh()

    try:
        run = simulate(
            cfg, args.scenario, args.controller, args.disturbance, args.duration, progress
        )
    finally:
        if bar is not None:
            bar.close()
    out = Path(args.out)
    m = write_run(run, out, cfg.rotor.omega_max, figures=not args.no_figures)
    print(
        f"{args.scenario} / {args.controller} / disturbance {run.disturbance}: "
        f"{t_end:g} s simulated, written to {out}/"
    )
    print(metrics_table(m))
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    """Regenerate the reproduction report (Markdown) from fresh runs."""
    from sitl.report import write_report

    cfg = load_config(args.config)
    path = write_report(
        cfg,
        Path(args.out),
        figures_dir=Path(args.figures) if args.figures else None,
        config_name=args.config or "defaults (config/paper.toml)",
    )
    print(f"report written to {path}")
    return 0


def cmd_sitl(args: argparse.Namespace) -> int:
    """Run the MAVLink simulator until SIGINT or SIGTERM."""
    import logging
    import signal

    from sitl.config import with_overrides
    from sitl.server import Simulator, speed_factor_from_env

    logging.basicConfig(level=logging.INFO, stream=sys.stderr,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")  # fmt: skip
    cfg = load_config(args.config)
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
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: sim.stop())
    sim.serve_forever()
    logging.getLogger("quadlink.sitl").info("stopped; faults: %s", sim.faults.counts or "none")
    return 0


def cmd_controller(args: argparse.Namespace) -> int:
    """`quadlink controller` lives in controller.cli; imported only when asked for."""
    from controller.cli import cmd_controller as run

    return run(args)


def build_parser() -> argparse.ArgumentParser:
    """The `quadlink` argument parser."""
    parser = OneLineParser(prog="quadlink", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=OneLineParser)

    sim = sub.add_parser("simulate", help="fly a paper scenario in process (plant + controller)")
    sim.add_argument("--scenario", choices=SCENARIOS, default="spiral")
    sim.add_argument(
        "--controller",
        choices=CONTROLLERS,
        default="hybrid",
        help="hybrid (sign), hybrid-bl (boundary layer), pid (baseline)",
    )
    sim.add_argument(
        "--disturbance",
        choices=KINDS,
        default=None,
        help="default: the config's [disturbance] kind",
    )
    sim.add_argument(
        "--duration",
        type=positive_seconds,
        default=None,
        help="s (default: the scenario's duration_s)",
    )
    sim.add_argument("--config", default=None, help="TOML file (default: the paper's values)")
    sim.add_argument("--out", default="out/simulate", help="output directory")
    sim.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    sim.add_argument("--quiet", action="store_true", help="no progress bar")
    sim.set_defaults(func=cmd_simulate)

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

    ctl = sub.add_parser("controller", help="fly a scenario through the HIL link to `sitl`")
    ctl.add_argument("--config", default=None, help="TOML file (default: the paper's values)")
    ctl.add_argument("--instance", type=int, default=None, help="simulator at port base + i")
    ctl.add_argument("--host", default="127.0.0.1", help="the simulator's address")
    ctl.add_argument("--port-base", type=int, default=None, help="default 4560")
    ctl.add_argument("--scenario", choices=SCENARIOS, default="spiral")
    ctl.add_argument("--controller", choices=CONTROLLERS, default="hybrid")
    ctl.add_argument("--duration", type=positive_seconds, default=None)
    ctl.add_argument(
        "--state-source",
        choices=STATE_SOURCES,
        default="odometry",
        help="ground truth (ODOMETRY, HIL_STATE_QUATERNION) or the sensor-based estimator",
    )
    ctl.add_argument("--log", default=None, help="CSV of state, reference and commands")
    ctl.add_argument(
        "--vehicle",
        action="store_true",
        help="serve ground stations (arm, takeoff, modes, telemetry) until stopped",
    )
    ctl.add_argument(
        "--gcs",
        default=None,
        help="host:port telemetry goes to (default 127.0.0.1:14590 + instance)",
    )
    ctl.add_argument(
        "--connect-timeout",
        type=positive_seconds,
        default=30.0,
        help="s to wait for the simulator to listen",
    )
    ctl.set_defaults(func=cmd_controller)

    bridge_cli.add_parser(sub)
    bridge_cli.add_record_parsers(sub)
    bridge_cli.add_monitor_parsers(sub)
    bridge_cli.add_mission_parser(sub)
    up_cli.add_parser(sub)
    health_cli.add_parser(sub)

    rep = sub.add_parser("report", help="regenerate docs/reproduction.md")
    rep.add_argument("--config", default=None)
    rep.add_argument("--out", default="docs/reproduction.md")
    rep.add_argument("--figures", default=None, help="also write each run's figures here")
    rep.set_defaults(func=cmd_report)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `quadlink` command."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except ConfigError as e:
        print(f"quadlink {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"quadlink {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
