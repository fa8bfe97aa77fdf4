"""`quadlink up`: the whole stack on one machine, the README's main command. I/O shell.

It starts `quadlink sitl`, `quadlink bridge` and `quadlink controller --vehicle` as separate
processes (the commands docker compose runs), waits until each is ready (the simulator listening,
the bridge's sockets open, the vehicle's HEARTBEAT through the bridge: health, not sleeps),
records the flight from Zenoh, flies a mission (the paper's spiral by default, or a .plan / WPL
110 file) with the mission runner over its own bridge endpoint while printing its progress, then
prints the flight's metrics and writes the figures and the record. Ground stations can connect
the whole time (UDP 14550 and 14540 + instance, as PX4 SITL). Ctrl-C or a child that dies stops
everything, with the reason; no process or port is left behind. `--no-mission` keeps the vehicle
waiting for a ground station until Ctrl-C.
"""

from __future__ import annotations

import argparse
import re
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from quadlink.common import keyfile
from quadlink.common.schema import ConfigError
from quadlink.common.shell import stop_on_signals
from quadlink.config import Config
from quadlink.controller import mission as ms
from quadlink.controller.flight import VEHICLE_LAWS
from quadlink.controller.plugins import CONTROLLER_HELP, load_laws

MISSIONS = Path(__file__).resolve().parents[1] / "missions"
READY_TIMEOUT_S = 30.0
STREAMS_HZ = 50.0  # attitude, position, reference and the laws, for the record's figures


def default_mission() -> list[ms.Item]:
    """The paper's spiral as configured, then a landing where it ends (missions/spiral.plan)."""
    return [ms.Item(ms.FRAME_MISSION, ms.QL_SCENARIO, param1=2.0),
            ms.Item(ms.FRAME_GLOBAL_RELATIVE_ALT, ms.NAV_LAND, param4=float("nan"))]  # fmt: skip


class Child:
    """One process of the stack, its log in `log`; `ready`: the log line that says it serves."""

    def __init__(self, name: str, argv: list[str], log: Path, ready: str) -> None:
        self.name, self.argv, self.log, self.ready = name, argv, log, ready
        self.starts, self.log_from = 0, 0
        log.write_text("")
        self.start()

    def start(self) -> None:
        """Start (again: the log goes on, and wait_for reads what this run wrote)."""
        self.log_from = self.log.stat().st_size
        self.starts += 1
        with self.log.open("a") as f:
            self.proc = subprocess.Popen([sys.executable, "-m", "quadlink", *self.argv],
                                         stdout=subprocess.DEVNULL, stderr=f)  # fmt: skip

    def wait_for(self, pattern: str, timeout_s: float) -> re.Match:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            m = re.search(pattern, self.log.read_bytes()[self.log_from :].decode(errors="replace"))
            if m:
                return m
            if self.proc.poll() is not None:
                raise ChildDied(self)
            time.sleep(0.05)
        raise ConfigError(f"{self.name} not ready within {timeout_s:g} s; see {self.log}")

    def last_line(self) -> str:
        lines = self.log.read_text().strip().splitlines()
        return lines[-1] if lines else "(no output)"

    def stop(self) -> None:
        stop(self.proc)


class ChildDied(RuntimeError):
    def __init__(self, child: Child) -> None:
        super().__init__(f"{child.name} exited with status {child.proc.returncode}: "
                         f"{child.last_line()}")  # fmt: skip


def restart(c: Child, recorder, limit: int) -> None:
    """A child that died, started again as compose's restart policy would; said, and marked in
    the record with how long it took to serve again."""
    t0 = time.monotonic()
    died = f"{c.name} exited with status {c.proc.returncode}: restarting ({c.starts} of " \
        f"{limit})"  # fmt: skip
    say(died)
    if recorder is not None:
        recorder.note(died)
    c.start()
    c.wait_for(c.ready, READY_TIMEOUT_S)
    back = f"{c.name} serves again (pid {c.proc.pid}) {time.monotonic() - t0:.1f} s after"
    say(back)
    if recorder is not None:
        recorder.note(back)


def stop(proc: subprocess.Popen, timeout_s: float = 5.0) -> None:
    """SIGTERM, then SIGKILL after timeout_s; always reaped."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def port_free(kind: int, port: int) -> bool:
    """Nothing is bound to `port` (socket.SOCK_STREAM or SOCK_DGRAM) on 127.0.0.1. TCP binds as
    the simulator does, with SO_REUSEADDR: a connection left in TIME_WAIT by a simulator that
    was killed does not hold the port (without it, up refused to start for a minute after)."""
    with socket.socket(socket.AF_INET, kind) as s:
        if kind == socket.SOCK_STREAM:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def say(text: str) -> None:
    print(f"quadlink up: {text}", flush=True)


def cmd_up(args: argparse.Namespace, cfg: Config) -> int:
    """Run the stack; fly the mission unless --no-mission. 0 when the mission passed."""
    from quadlink.mission_runner import MissionRun
    from quadlink.missions import MissionFileError, Plan, read_lists

    i = cfg.sitl.instance if args.instance is None else args.instance
    load_laws(args.controller, cfg)  # it resolves and builds, before any process starts
    try:
        plan = read_lists(Path(args.mission)) if args.mission else Plan(default_mission(), [], [])
        items = plan.mission
    except MissionFileError as e:
        raise ConfigError(str(e)) from None
    for kind, port, what in ((socket.SOCK_STREAM, cfg.sitl.port_base + i, "the simulator"),
                             (socket.SOCK_DGRAM, cfg.bridge.vehicle_port_base + i,
                              "the bridge's vehicle link")):  # fmt: skip
        if not port_free(kind, port):
            raise ConfigError(f"port {port} ({what}) is in use: another quadlink or PX4 SITL? "
                              "Stop it, or use --instance N")  # fmt: skip
    key = keyfile.ground_station_key(args.signing_key or cfg.security.signing_key_file)
    out = Path(args.out)
    (out / "logs").mkdir(parents=True, exist_ok=True)
    common = [*(["--config", args.config] if args.config else []), "--instance", str(i)]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        runner_port = s.getsockname()[1]  # the mission runner's own bridge endpoint
    stopped = stop_on_signals()
    children: list[Child] = []
    recorder = None
    outcome = None
    try:
        sitl = Child("sitl", ["sitl", *common, *([] if args.fast else ["--realtime"])],
                     out / "logs" / "sitl.log", r"listening on tcp://")  # fmt: skip
        children.append(sitl)
        sitl.wait_for(sitl.ready, READY_TIMEOUT_S)
        bridge = Child("bridge", ["bridge", *common, "--endpoint",
                                  f"udp-listen:127.0.0.1:{runner_port}"],
                       out / "logs" / "bridge.log", r"bridge ready")  # fmt: skip
        children.append(bridge)
        bridge.wait_for(bridge.ready, READY_TIMEOUT_S)
        if cfg.bridge.zenoh:
            from quadlink.bridge.record import Recorder

            recorder = Recorder(out / "flight.mcap", cfg.zenoh, cfg.bridge.vehicle_key(i))
        signing = ["--signing-key", args.signing_key] if args.signing_key else []
        # Ready when it serves ground stations (connected to the simulator first): "running"
        # is then true for a ground station that connects at once.
        controller = Child("controller", ["controller", "--vehicle", *common,
                                          "--controller", args.controller, *signing],
                           out / "logs" / "controller.log",
                           r"vehicle sysid \d+: telemetry to")  # fmt: skip
        children.append(controller)
        controller.wait_for(controller.ready, READY_TIMEOUT_S)
        pids = ", ".join(f"{c.name} {c.proc.pid}" for c in children)
        say(f"running ({pids}; logs in {out / 'logs'}); ground stations: UDP 14550, MAVSDK "
            f"udpin://0.0.0.0:{14540 + i}")  # fmt: skip
        result: list = []
        if not args.no_mission:
            run = MissionRun(f"udpout:127.0.0.1:{runner_port}", say=say, signing_key=key)

            def fly() -> None:
                try:
                    if run.connect(READY_TIMEOUT_S):
                        for mid in (30, 32, 85, 350):
                            run.command(511, float(mid), 1e6 / STREAMS_HZ)
                    result.append(run.fly(items, args.timeout, args.tolerance,
                                          fence=plan.fence, rally=plan.rally))  # fmt: skip
                except Exception as e:  # the reason goes to the user, not a traceback
                    result.append(e)

            flyer = threading.Thread(target=fly, daemon=True)
            flyer.start()
        else:
            say("--no-mission: the vehicle waits for a ground station; Ctrl-C to stop")
        while not stopped and not (result and not args.no_mission):
            for c in children:
                if c.proc.poll() is not None:
                    if c.starts > args.restart:
                        raise ChildDied(c)
                    restart(c, recorder, args.restart)
            time.sleep(0.1)
        if stopped:
            say(f"stopped by {stopped[0]}")
            return 0 if args.no_mission else 130
        outcome = result[0]
        run.close()
        if isinstance(outcome, Exception):
            say(f"the mission runner failed: {outcome!r}")
            outcome = None
    except ChildDied as e:
        say(f"stopping: {e}")
        return 1
    finally:
        for c in reversed(children):
            c.stop()
        summary = recorder.close() if recorder is not None else None
        if summary is not None:
            from quadlink.bridge.record import summary_line

            say(f"record {out / 'flight.mcap'}: {summary_line(summary)}")
        if children and not args.fast:
            _timing(children[0].log)
    if summary is not None:
        _report(out, cfg, items)
    return 0 if outcome is not None and outcome.ok else 1


def _timing(sitl_log: Path) -> None:
    """How well the machine kept real time, from the sitl's end-of-session line: late steps fly
    on a command computed for older sensors, and tracking suffers when they come in runs."""
    m = re.search(r"(\d+) steps commanded.*real time: (\d+) late steps \(at most (\d+) in a "
                  r"row\), slipped ([\d.]+) s", sitl_log.read_text())  # fmt: skip
    if m:
        steps, late, run, slip = m.groups()
        say(f"real time: {late} of {steps} steps flew on the command for older sensors (at "
            f"most {run} in a row); the simulator slipped {slip} s behind the clock")  # fmt: skip


def _report(out: Path, cfg: Config, items: list[ms.Item]) -> None:
    """The flight's figures, from the record; its metrics (over the paper scenario when the
    mission starts with one: its configured duration from the first armed sample)."""
    from dataclasses import replace

    from quadlink.output import metrics_of, metrics_table, run_from_record, write_figures

    try:
        run = run_from_record(out / "flight.mcap")
    except ValueError as e:
        say(f"no figures: {e}")
        return
    paths = write_figures(run, out, cfg.rotor.omega_max)
    if items[0].command == ms.QL_SCENARIO:
        name = ms.SCENARIOS[int(items[0].param1)]
        duration = cfg.scenario(name)[2]
        run = replace(run, log=run.log[run.log[:, 0] <= duration], scenario=name)
        say(f"metrics of the {name}, its {duration:g} s, from {len(run.log)} samples:")
    print(metrics_table(metrics_of(run)), flush=True)
    say("figures: " + ", ".join(p.name for p in paths) + f" in {out}")


def add_parser(sub: argparse._SubParsersAction) -> None:
    """The `up` subcommand of `quadlink`."""
    up = sub.add_parser("up", help="the whole stack: sitl, bridge, controller; fly a mission")
    up.add_argument(
        "mission",
        nargs="?",
        default=None,
        help="a .plan or WPL 110 file (default: the paper's spiral, then land)",
    )
    up.add_argument(
        "--no-mission",
        action="store_true",
        help="fly nothing: wait for ground stations until Ctrl-C",
    )
    up.add_argument(
        "--fast",
        action="store_true",
        help="lockstep as fast as it goes (default: real time, for people)",
    )
    up.add_argument("--controller", default=VEHICLE_LAWS, metavar="LAW",
                    help=f"{CONTROLLER_HELP}; default {VEHICLE_LAWS}: the paper's laws with the "
                    "boundary layer (with sign() the spiral saturates the rotors 38 %% of the "
                    "time)")  # fmt: skip
    up.add_argument("--config", default=None, help="TOML file for every process")
    up.add_argument("--instance", type=int, default=None)
    up.add_argument("--out", default="out/up", help="record, figures and logs go here")
    up.add_argument("--signing-key", default=None, metavar="FILE",
                    help="the vehicle signs with this key file (PX4's mavlink-signing-key.bin), "
                    "the mission runner with its key ([security] signing_key_file)")  # fmt: skip
    up.add_argument("--restart", type=int, default=0, metavar="N",
                    help="start a child that dies again, up to N times each (as compose's "
                    "restart policy; default 0: a child that dies stops the stack)")  # fmt: skip
    up.add_argument("--timeout", type=float, default=300.0, help="s for the mission")
    up.add_argument(
        "--tolerance", type=float, default=None, help="m: fail if an item was reached further off"
    )
    up.set_defaults(func=cmd_up)
