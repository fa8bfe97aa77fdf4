"""`quadlink` command line: simulate, report, plot, sitl, controller, bridge, record, monitor,
foxglove, mission, up, health. One parser; the process subcommands are each package's own
(quadlink.sitl.cli, quadlink.controller.cli, quadlink.bridge.cli). I/O shell.

Every error a user can cause (an unknown scenario, a bad duration, a bad config file) ends in one
line on stderr and exit status 2, never a traceback.

`quadlink health` is parsed alone, without importing the roles: it is every container's health
check (docker-compose.yml, every 5 s), and importing the roles (numpy, scipy) costs 0.7 s of
CPU, which the real-time simulator and controller beside it felt as late steps.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from quadlink import health
from quadlink.common.schema import ConfigError
from quadlink.common.shell import OneLineParser, positive_seconds

if TYPE_CHECKING:
    from quadlink.config import Config


def cmd_simulate(args: argparse.Namespace, cfg: Config) -> int:
    """Fly one scenario in process; write the time series, metrics and figures."""
    from quadlink.controller.flight import VEHICLE_LAWS
    from quadlink.controller.plugins import load_plugin
    from quadlink.output import metrics_table, write_run
    from quadlink.simulate import simulate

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

    plugin = load_plugin(args.controller, cfg.law)
    kind, d, noise = args.disturbance, None, None
    if args.sweep_seed is not None:  # quadlink sweep's vehicle of that seed, alone
        from quadlink.sweep import replay

        cfg, d, noise = replay(cfg, cfg.sweep, args.sweep_root, args.sweep_seed)
        kind = "table3"
    try:
        run = simulate(cfg, args.scenario, args.controller, kind, args.duration, progress,
                       plugin=plugin, d=d, noise=noise)  # fmt: skip
    finally:
        if bar is not None:
            bar.close()
    out = Path(args.out)
    m = write_run(run, out, cfg.rotor.omega_max, figures=not args.no_figures)
    print(
        f"{args.scenario} / {args.controller} / disturbance {run.disturbance}: "
        f"{t_end:g} s simulated, written to {out}/"
    )
    if run.failure is not None:
        print(f"the law failed at t = {run.failure[0]:.3f} s ({run.failure[1]}); "
              f"{VEHICLE_LAWS} flew the rest")  # fmt: skip
    print(metrics_table(m))
    return 0


def cmd_report(args: argparse.Namespace, cfg: Config) -> int:
    """Regenerate the reproduction report (Markdown) from fresh runs."""
    from quadlink.controller.flight import CONTROLLERS
    from quadlink.controller.plugins import load_laws, load_plugin
    from quadlink.report import write_report

    plugin = None
    if args.controller is not None:
        if args.controller in CONTROLLERS:
            raise ConfigError(f"--controller {args.controller}: the report flies the built-in "
                              "laws anyway; name a plug-in")  # fmt: skip
        load_laws(args.controller, cfg)  # it resolves and builds, or one line and exit 2
        plugin = load_plugin(args.controller, cfg.law)
    path = write_report(
        cfg,
        Path(args.out),
        figures_dir=Path(args.figures) if args.figures else None,
        config_name=args.config or "defaults (config/paper.toml)",
        plugin=plugin,
        tuned=Path(args.tuned) if args.tuned else None,
        sweep_seeds=args.seeds,
    )
    print(f"report written to {path}")
    return 0


def cmd_plot(args: argparse.Namespace, cfg: Config) -> int:
    """The in-process runner's figures from a flight record."""
    from quadlink.output import run_from_record, write_figures

    try:
        run = run_from_record(Path(args.record))
    except (OSError, ValueError) as e:
        raise ConfigError(str(e)) from None
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    paths = write_figures(run, out, cfg.rotor.omega_max)
    print(f"{len(run.log)} samples over {run.log[-1, 0]:.1f} s: " + ", ".join(map(str, paths)))
    return 0


def cmd_mission(args: argparse.Namespace, _cfg: object) -> int:
    """Fly a mission file against a MAVLink vehicle; exit 0 when it passed, 1 when it failed."""
    from quadlink.mission_runner import MissionRun
    from quadlink.missions import MissionFileError, read_lists

    try:
        plan = read_lists(Path(args.file))
    except MissionFileError as e:
        raise ConfigError(str(e)) from None
    if not plan.mission:
        raise ConfigError(f"{args.file}: no mission items")
    run = MissionRun(args.connect, say=lambda text: print(text, flush=True))
    try:
        outcome = run.fly(plan.mission, args.timeout, args.tolerance, fence=plan.fence,
                          rally=plan.rally)  # fmt: skip
    finally:
        run.close()
    return 0 if outcome.ok else 1


def cmd_failure(args: argparse.Namespace, _cfg: object) -> int:
    """MAV_CMD_INJECT_FAILURE, as PX4's `failure` shell command and MAVSDK's Failure plugin
    send it; exit 0 when the vehicle accepted it. The vehicle obeys it only while
    SYS_FAILURE_EN is 1 ([failsafe] failure_injection); it says so when it refuses."""
    from quadlink.common import keyfile
    from quadlink.common import mavlink_enums as mav
    from quadlink.common.gcs_client import command_result
    from quadlink.mission_runner import MissionRun

    what = f"{args.unit} {args.type} (instance {args.instance})"
    run = MissionRun(args.connect, signing_key=keyfile.ground_station_key(args.signing_key))
    try:
        if not run.connect(args.timeout):
            print(f"failure {what}: no vehicle on {args.connect} within {args.timeout:g} s")
            return 1
        result = run.command(420, float(mav.FAILURE_UNITS[args.unit]),  # MAV_CMD_INJECT_FAILURE
                             float(mav.FAILURE_TYPES[args.type]), float(args.instance))  # fmt: skip
        run.recv(["STATUSTEXT"], 0.3)  # the reason comes right after the ACK
    finally:
        run.close()
    said = f" ({'; '.join(run.warnings)})" if run.warnings else ""
    print(f"failure {what}: {command_result(result) if result is not None else 'no answer'}"
          f"{said}")  # fmt: skip
    return 0 if result == 0 else 1


def add_failure_parser(sub: argparse._SubParsersAction) -> None:
    """The `failure` subcommand of `quadlink` (controller.failures says what each does)."""
    from quadlink.common import mavlink_enums as mav

    f = sub.add_parser("failure", help="inject a failure into a vehicle (MAV_CMD_INJECT_FAILURE)")
    f.add_argument("unit", choices=sorted(mav.FAILURE_UNITS))
    f.add_argument("type", choices=sorted(mav.FAILURE_TYPES, key=mav.FAILURE_TYPES.get))
    f.add_argument("-i", "--instance", type=int, default=0, help="1-based; 0: all (default)")
    f.add_argument("--connect", default="udpin:0.0.0.0:14540",
                   help="pymavlink URL of the vehicle (default: where the bridge sends offboard "
                   "traffic, udpin:0.0.0.0:14540)")  # fmt: skip
    f.add_argument("--signing-key", default=None, metavar="FILE",
                   help="sign with the vehicle's key file")  # fmt: skip
    f.add_argument("--timeout", type=positive_seconds, default=10.0,
                   help="s to wait for the vehicle")  # fmt: skip
    f.set_defaults(func=cmd_failure)


def add_mission_parser(sub: argparse._SubParsersAction) -> None:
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


def _lazy(module: str, name: str) -> Callable[[argparse.Namespace, Config | None], int]:
    """module.name, imported when the command runs: tune and sweep import scipy.optimize and
    the batch kernel (numba), 0.5 s that every other command would pay to build the parser."""

    def run(args: argparse.Namespace, cfg: Config | None) -> int:
        return int(getattr(importlib.import_module(module), name)(args, cfg))

    return run


def add_tune_parser(sub: argparse._SubParsersAction) -> None:
    """The `tune` subcommand (quadlink.tune)."""
    p = sub.add_parser("tune", help="search a law's gains (differential evolution, batched)")
    p.add_argument("--law", default="hybrid-bl", help="a built-in law or a plug-in")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--maxiter", type=int, default=40, help="generations")
    p.add_argument("--popsize", type=int, default=8, help="members per dimension (scipy's)")
    p.add_argument("--out", default="config/tuned.toml", help="the profile to write")
    p.add_argument("--checkpoint", help="default: OUT with .checkpoint.json")
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint")
    p.add_argument("--config", default=None, help="TOML file the search starts from")
    p.set_defaults(func=_lazy("quadlink.tune", "cmd_tune"))


def add_sweep_parser(sub: argparse._SubParsersAction) -> None:
    """The `sweep` subcommand (quadlink.sweep)."""
    p = sub.add_parser("sweep", help="Monte Carlo robustness of laws over seeded uncertainty")
    p.add_argument("--laws", default="hybrid-bl,geometric,pid", help="comma-separated laws")
    p.add_argument("--scenarios", default="fixed-point,spiral")
    p.add_argument("--seeds", type=int, default=1000)
    p.add_argument("--root", type=int, default=2026, help="the SeedSequence's entropy")
    p.add_argument("--chunk", type=int, default=64, help="seeds per task")
    p.add_argument("--scheduler", help="a Dask scheduler, tcp://HOST:8786 (default: here)")
    p.add_argument("--workers", type=int, default=0, help="a local Dask cluster of N workers")
    p.add_argument("--config", default=None)
    p.add_argument("--out", default="out/sweep")
    p.set_defaults(func=_lazy("quadlink.sweep", "cmd_sweep"))


def build_parser() -> argparse.ArgumentParser:
    """The `quadlink` argument parser."""
    from quadlink import up
    from quadlink.bridge import cli as bridge_cli
    from quadlink.controller import cli as controller_cli
    from quadlink.controller.config import SCENARIOS
    from quadlink.controller.plugins import CONTROLLER_HELP
    from quadlink.sitl import cli as sitl_cli
    from quadlink.sitl.disturbances import KINDS

    parser, sub = _parser()

    sim = sub.add_parser("simulate", help="fly a paper scenario in process (plant + controller)")
    sim.add_argument("--scenario", choices=SCENARIOS, default="spiral")
    sim.add_argument("--controller", default="hybrid", metavar="LAW", help=CONTROLLER_HELP)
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
    sim.add_argument(
        "--sweep-seed",
        type=int,
        default=None,
        metavar="N",
        help="fly quadlink sweep's seed N: its plant, wind, window and noise",
    )
    sim.add_argument("--sweep-root", type=int, default=2026, help="that sweep's --root")
    sim.set_defaults(func=cmd_simulate)

    sitl_cli.add_parsers(sub)
    controller_cli.add_parsers(sub)
    bridge_cli.add_parsers(sub)
    plot = sub.add_parser("plot", help="the paper's figures from a flight record (.mcap)")
    plot.add_argument("record")
    plot.add_argument("--out", default="out/record", help="directory for the PNG files")
    plot.add_argument("--config", default=None)
    plot.set_defaults(func=cmd_plot)
    add_mission_parser(sub)
    add_failure_parser(sub)
    up.add_parser(sub)
    health.add_parser(sub)
    rep = sub.add_parser("report", help="regenerate docs/reproduction.md")
    rep.add_argument("--config", default=None)
    rep.add_argument("--out", default="docs/reproduction.md")
    rep.add_argument("--figures", default=None, help="also write each run's figures here")
    rep.add_argument("--controller", default=None, metavar="LAW",
                     help="a plug-in law to fly beside the built-in ones")  # fmt: skip
    rep.add_argument(
        "--tuned",
        default="config/tuned.toml",
        help="the tuned profile's section from this file ('' for none)",
    )
    rep.add_argument(
        "--seeds",
        type=int,
        default=1000,
        help="the robustness section's seeds per law (0 for none)",
    )
    rep.set_defaults(func=cmd_report)
    add_tune_parser(sub)
    add_sweep_parser(sub)
    return parser


def _parser() -> tuple[argparse.ArgumentParser, argparse._SubParsersAction]:
    parser = OneLineParser(prog="quadlink", description=__doc__.splitlines()[0])
    return parser, parser.add_subparsers(dest="command", required=True,
                                         parser_class=OneLineParser)  # fmt: skip


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `quadlink` command."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["health"]:  # the health check alone (module docstring)
        parser, sub = _parser()
        health.add_parser(sub)
    else:
        parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if "config" in vars(args):
            from quadlink.config import load_config

            cfg = load_config(args.config)
        else:
            cfg = None
        return int(args.func(args, cfg))
    except ConfigError as e:
        print(f"quadlink {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"quadlink {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
