"""`quadlink controller`: the controller process. I/O shell (registered by sitl.cli)."""

from __future__ import annotations

import argparse
import csv
import logging
import signal
import sys

from controller.flight import make_laws
from controller.hil import Flight, HilLink, fly
from sitl.config import load_config
from sitl.frames import Home
from sitl.params import ConfigError


def cmd_controller(args: argparse.Namespace) -> int:
    """Fly a scenario through the HIL link to a running simulator (the vehicle link comes next)."""
    logging.basicConfig(level=logging.INFO, stream=sys.stderr,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")  # fmt: skip
    cfg = load_config(args.config)
    traj, _, t_end = cfg.scenario(args.scenario)
    sc = cfg.sitl
    instance = sc.instance if args.instance is None else args.instance
    port = (sc.port_base if args.port_base is None else args.port_base) + instance
    try:
        laws = make_laws(args.controller, cfg.nominal, cfg.gains, cfg.pid, cfg.rotor)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    stopped = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stopped.append(True))
    try:
        link = HilLink(args.host, port, sysid=1 + instance,
                       connect_timeout_s=args.connect_timeout)  # fmt: skip
    except ConnectionError as e:
        raise ConfigError(str(e)) from None
    flight = Flight(traj, args.duration or t_end)
    try:
        fly(link, laws, flight, cfg.sim.physics_dt_us * cfg.sim.substeps,
            Home(sc.home_lat_deg, sc.home_lon_deg, sc.home_alt_m), args.state_source,
            lambda: bool(stopped))  # fmt: skip
    except ConnectionError as e:
        logging.getLogger("quadlink.controller").error("%s", e)
        return 1
    finally:
        link.close()
        if args.log:
            with open(args.log, "w", newline="") as f:
                w = csv.writer(f)
                w.writerow(["t", *STATE_COLUMNS, "x_d", "y_d", "z_d", "psi_d", "u1", "u2",
                            "u3", "u4"])  # fmt: skip
                w.writerows(flight.rows)
    print(
        f"{args.scenario} / {args.controller}: flew {len(flight.rows)} control periods "
        "through the simulator"
    )
    return 0


STATE_COLUMNS = ("x", "y", "z", "phi", "theta", "psi", "x_dot", "y_dot", "z_dot", "phi_dot",
                 "theta_dot", "psi_dot")  # fmt: skip
