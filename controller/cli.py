"""`quadlink controller`: the controller process. I/O shell (registered by sitl.cli)."""

from __future__ import annotations

import argparse
import csv
import logging
import signal
import sys

from controller.flight import make_laws
from controller.hil import Flight, HilLink, fly
from sitl.config import load_config, with_overrides
from sitl.dynamics import State
from sitl.params import ConfigError


def cmd_controller(args: argparse.Namespace) -> int:
    """Fly a scenario through the HIL link to a running simulator (the vehicle link comes next)."""
    logging.basicConfig(level=logging.INFO, stream=sys.stderr,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")  # fmt: skip
    cfg = load_config(args.config)
    traj, _, t_end = cfg.scenario(args.scenario)
    changes = {k: v for k, v in (("instance", args.instance), ("port_base", args.port_base))
               if v is not None}  # fmt: skip
    sc = with_overrides(cfg, sitl=changes).sitl  # validated like the file
    laws = make_laws(args.controller, cfg.nominal, cfg.gains, cfg.pid, cfg.rotor)
    stopped = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stopped.append(True))
    try:
        link = HilLink(args.host, sc.port, sysid=sc.sysid, connect_timeout_s=args.connect_timeout)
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


def serve_vehicle(args: argparse.Namespace, cfg, sc, laws, traj, link: HilLink,
                  stopped: list) -> int:  # fmt: skip
    """`--vehicle`: serve ground stations until SIGINT or SIGTERM (controller.vehicle)."""
    from controller.hil import GroundTruth, SensorEstimate
    from controller.vehicle import VehicleLink, VehicleProcess

    host, _, port = (args.gcs or f"127.0.0.1:{14590 + sc.instance}").rpartition(":")
    vlink = VehicleLink((host or "127.0.0.1", int(port)), sc.sysid)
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
                 lambda: HilLink.try_connect(args.host, sc.port, sc.sysid))  # fmt: skip
    finally:
        if proc.hil is not None:
            proc.hil.close()
        vlink.close()
    return 0
