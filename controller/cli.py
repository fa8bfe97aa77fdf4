"""`quadlink controller`: the controller process. I/O shell (registered by quadlink.cli)."""

from __future__ import annotations

import argparse
import csv
import logging
import time
from pathlib import Path

from quadlink.common.schema import ConfigError, with_overrides
from quadlink.common.shell import log_to_stderr, positive_seconds, stop_on_signals
from quadlink.controller.config import SCENARIOS, ControllerSettings
from quadlink.controller.flight import STATE_SOURCES, VEHICLE_LAWS
from quadlink.controller.plugins import CONTROLLER_HELP, load_laws


def cmd_controller(args: argparse.Namespace, cfg: ControllerSettings) -> int:
    """Fly a scenario through the HIL link to a running simulator, or with --vehicle serve
    ground stations."""
    from quadlink.controller.hil import Flight, HilLink, fly
    from quadlink.sitl.dynamics import State

    log_to_stderr()
    traj, _, t_end = cfg.scenario(args.scenario)
    changes = {k: v for k, v in (("instance", args.instance), ("port_base", args.port_base))
               if v is not None}  # fmt: skip
    sc = with_overrides(cfg, sitl=changes).sitl  # validated like the file
    if args.controller is None:
        args.controller = VEHICLE_LAWS if args.vehicle else "hybrid"
    laws = load_laws(args.controller, cfg)  # one line and exit 2 if it does not resolve
    warm = getattr(laws, "warm", None)
    if warm is not None:  # compiled (or loaded from the cache) before the first sensors
        t0 = time.perf_counter()
        logging.getLogger("quadlink.controller").info(
            "%s laws: %s (%.2f s)", laws.kind, warm(), time.perf_counter() - t0)  # fmt: skip
    stopped = stop_on_signals()
    try:
        link = HilLink(args.host, sc.port, sysid=sc.sysid, connect_timeout_s=args.connect_timeout,
                       spin_s=sc.spin_us * 1e-6)  # fmt: skip
    except ConnectionError as e:
        raise ConfigError(str(e)) from None
    if args.vehicle:
        return serve_vehicle(args, cfg, sc, laws, traj, link, stopped)
    flight = Flight(traj, args.duration or t_end)
    try:
        fly(
            link,
            laws,
            flight,
            cfg.sim.control_dt_us,
            sc.home,
            args.state_source,
            lambda: bool(stopped),
        )
    except ConnectionError as e:
        logging.getLogger("quadlink.controller").error("%s", e)
        return 1
    finally:
        link.close()
        if args.log:
            with open(args.log, "w", newline="") as f:
                w = csv.writer(f)
                w.writerow(["t", *State._fields, "x_d", "y_d", "z_d", "psi_d", "u1", "u2",
                            "u3", "u4", *(f"{n}_true" for n in State._fields[:6])])  # fmt: skip
                w.writerows(flight.rows)
    print(
        f"{args.scenario} / {args.controller}: flew {len(flight.rows)} control periods "
        "through the simulator"
    )
    return 0


def serve_vehicle(args: argparse.Namespace, cfg: ControllerSettings, sc, laws, traj, link,
                  stopped: list) -> int:  # fmt: skip
    """`--vehicle`: serve ground stations until SIGINT or SIGTERM (controller.vehicle)."""
    from quadlink.common import keyfile
    from quadlink.common import signing as sg
    from quadlink.controller.hil import GroundTruth, HilLink, SensorEstimate
    from quadlink.controller.vehicle import VehicleLink, VehicleProcess

    host, _, port = (args.gcs or f"127.0.0.1:{14590 + sc.instance}").rpartition(":")
    key_file = args.signing_key or cfg.security.signing_key_file
    if args.signing_key:
        cfg = with_overrides(cfg, security={"signing_key_file": key_file})
    try:
        signing = keyfile.read_key_file(Path(key_file)) if key_file else sg.Signing()
    except (OSError, ValueError) as e:
        raise ConfigError(f"signing key: {e}") from None
    vlink = VehicleLink((host or "127.0.0.1", int(port)), sc.sysid, signing)
    dt = cfg.sim.control_dt_us
    source = (
        SensorEstimate(sc.home, sc.mag_field_ned_gauss, cfg.nominal.g, dt * 1e-6)
        if args.state_source == "estimator"
        else GroundTruth(args.state_source, sc.home)
    )
    proc = VehicleProcess(link, vlink, laws, args.scenario, cfg, dt, sc.home, source)
    logging.getLogger("quadlink.vehicle").info(
        "vehicle sysid %d: telemetry to udp://%s:%s; mission = %s", sc.sysid, host, port,
        traj.name)  # fmt: skip
    try:
        proc.run(lambda: bool(stopped),
                 lambda: HilLink.try_connect(args.host, sc.port, sc.sysid,
                                             sc.spin_us * 1e-6))  # fmt: skip
    finally:
        if signing.on:
            proc.persist_signing()
        if proc.hil is not None:
            proc.hil.close()
        vlink.close()
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """The `controller` subcommand of `quadlink`."""
    ctl = sub.add_parser("controller", help="fly a scenario through the HIL link to `sitl`")
    ctl.add_argument("--config", default=None, help="TOML file (default: the paper's values)")
    ctl.add_argument("--instance", type=int, default=None, help="simulator at port base + i")
    ctl.add_argument("--host", default="127.0.0.1", help="the simulator's address")
    ctl.add_argument("--port-base", type=int, default=None, help="default 4560")
    ctl.add_argument("--scenario", choices=SCENARIOS, default="spiral")
    ctl.add_argument("--controller", default=None, metavar="LAW",
                     help=f"{CONTROLLER_HELP}; default: hybrid for a scenario, {VEHICLE_LAWS} "
                     "with --vehicle")  # fmt: skip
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
    ctl.add_argument("--signing-key", default=None, metavar="FILE",
                     help="MAVLink signing key file ([security] signing_key_file)")  # fmt: skip
    ctl.set_defaults(func=cmd_controller)
