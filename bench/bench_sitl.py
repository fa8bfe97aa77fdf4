"""Lockstep over TCP loopback: `quadlink sitl` in its own process and a client that behaves as
PX4 does (one HIL_ACTUATOR_CONTROLS per HIL_SENSOR, answered at once with a hover command).

Prints simulated seconds per wall second at 250 Hz, the client's full cycle (its command out to
the next HIL_SENSOR in: the simulator's step, encoding and two loopback hops), and the
simulator's own round trip (its HIL_SENSOR out to the answer in), p50 / p99 in microseconds.
Then the full loop with the real controller process (`quadlink controller`, hybrid laws with
the boundary layer, the spiral, ODOMETRY state) against the same simulator: simulated seconds
per wall second from the difference of a long and a 1 s flight (so start-up does not count),
and the simulator's round trip with the controller's compute in it; and the same full loop
flying the example plug-in law (pd, examples/pd-law: pure Python, through controller.plugins)
beside it.
DESIGN.md's targets: >= 20x real time required, 30x the aim; round trip <= 150 / 400 us.

--baseline REV measures the tree of git revision REV too, alternated with this one in the same
run (the machines are shared and noisy: only ratios of one run compare), and prints both.

    python bench/bench_sitl.py [--seconds 20] [--baseline ae0be8f] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from math import sqrt
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from quadlink.config import Config
from tests.sitl.px4_client import Px4LikeClient, SitlProcess

ROOT = Path(__file__).resolve().parents[1]
PLUGIN = "pd"  # the example plug-in law, examples/pd-law (scripts/_venv.sh installs it)


def tree_of(rev: str, into: Path) -> Path:
    """The importable tree of git revision rev: quadlink/ with sitl, controller and bridge
    linked in, as pyproject.toml maps them."""
    src, stage = into / "src", into / "stage"
    src.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], check=True,
                             capture_output=True).stdout  # fmt: skip
    subprocess.run(["tar", "-x", "-C", str(src)], input=archive, check=True)
    stage.mkdir(parents=True)
    subprocess.run(["cp", "-r", str(src / "quadlink"), str(stage / "quadlink")], check=True)
    for package in ("sitl", "controller", "bridge"):
        (stage / "quadlink" / package).symlink_to(src / package)
    return stage


def measure(seconds: float, tree: Path, tmp: Path) -> dict[str, float]:
    """One measurement of every figure, with the processes run from tree."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    p = Config().plant
    u = sqrt(p.m * p.g / (4 * p.kt)) / Config().rotor.omega_max
    steps = round(seconds * 250)
    proc = SitlProcess(tmp, env=env, cwd=tmp, timeout_s=180.0)  # a cold numba cache
    try:
        c = Px4LikeClient(proc.port)
        c.fly(50, lambda s, latest: (u,) * 4)  # warm up
        cycle = np.empty(steps)
        t_start = time.perf_counter()
        t_cmd = None
        n = 0
        while n < steps:
            m = c.next()
            if m.get_type() != "HIL_SENSOR":
                continue
            now = time.perf_counter()
            if t_cmd is not None:
                cycle[n] = (now - t_cmd) * 1e6
                n += 1
            c.actuators(m.time_usec, (u,) * 4)
            t_cmd = time.perf_counter()
        wall = time.perf_counter() - t_start
        c.close()
        rt = last_round_trip(proc, 0)
        loop, loop_rt = full_loop(proc, "hybrid-bl", seconds, 1, env, tmp)
        plugin, plugin_rt = full_loop(proc, PLUGIN, seconds, 4, env, tmp)
    finally:
        proc.close()
    return {
        "lockstep": seconds / wall,
        "cycle p50": float(np.percentile(cycle, 50)),
        "cycle p99": float(np.percentile(cycle, 99)),
        "rt p50": rt[0], "rt p99": rt[1],
        "loop": loop, "loop rt p50": loop_rt[0], "loop rt p99": loop_rt[1],
        "plugin": plugin, "plugin rt p50": plugin_rt[0], "plugin rt p99": plugin_rt[1],
    }  # fmt: skip


def full_loop(proc: SitlProcess, law: str, seconds: float, peers_before: int, env: dict,
              tmp: Path) -> tuple[float, tuple[float, float]]:  # fmt: skip
    """The controller process flying the spiral with `law` against proc: simulated seconds per
    wall second (a 1 s flight's wall subtracted from a 1 + seconds one: start-up does not
    count; a first 1 s flight fills numba's cache) and the simulator's round trip of the long
    flight; NaN where the tree has no such law (a baseline from before plug-ins)."""
    walls = []
    for flight_s in (1.0, 1.0, 1.0 + seconds):
        t0 = time.perf_counter()
        run = subprocess.run([sys.executable, "-m", "quadlink", "controller", "--port-base",
                              str(proc.port), "--scenario", "spiral", "--controller", law,
                              "--duration", str(flight_s)], capture_output=True, timeout=300,
                             env=env, cwd=tmp)  # fmt: skip
        if run.returncode == 2:  # the law does not resolve in this tree: nothing flew
            return float("nan"), (float("nan"), float("nan"))
        run.check_returncode()
        walls.append(time.perf_counter() - t0)
    return seconds / (walls[2] - walls[1]), last_round_trip(proc, peers_before + 2)


ROWS = (
    ("lockstep over TCP loopback, 250 Hz [x real time] (target >= 20x, aim 30x)", "lockstep"),
    ("client cycle, command out -> next HIL_SENSOR in, p50 [us]", "cycle p50"),
    ("client cycle p99 [us]", "cycle p99"),
    ("simulator round trip, HIL_SENSOR out -> command in, p50 [us] (target <= 100)", "rt p50"),
    ("simulator round trip p99 [us] (target <= 300)", "rt p99"),
    ("full loop, sitl + controller, spiral, hybrid-bl [x real time] (>= 20x, aim 30x)", "loop"),
    ("round trip with the controller's compute, p50 [us]", "loop rt p50"),
    ("round trip with the controller's compute, p99 [us]", "loop rt p99"),
    (
        f"full loop, the same with the plug-in law {PLUGIN} (examples/pd-law) [x real time]",
        "plugin",
    ),
    ("round trip with the plug-in's compute, p50 [us]", "plugin rt p50"),
    ("round trip with the plug-in's compute, p99 [us]", "plugin rt p99"),
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds")
    ap.add_argument("--baseline", default=None, help="git revision to measure alongside")
    ap.add_argument("--repeat", type=int, default=1, help="alternated measurements of each")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        trees = {"this tree": ROOT}
        if args.baseline:
            trees[args.baseline] = tree_of(args.baseline, t / "baseline")
        runs: dict[str, list[dict[str, float]]] = {name: [] for name in trees}
        for _ in range(args.repeat):
            for name, tree in trees.items():  # alternated: a slow spell hits both
                runs[name].append(measure(args.seconds, tree, t))
    names = list(trees)
    print(f"{args.seconds:g} simulated seconds; median of {args.repeat} alternated runs each")
    print(f"{'':84s}" + "".join(f"{n:>14s}" for n in names))
    for label, key in ROWS:
        values = [statistics.median(r[key] for r in runs[n]) for n in names]
        fmt = "{:14.1f}" if key in ("lockstep", "loop", "plugin") else "{:14.0f}"
        print(f"{label:84s}" + "".join(fmt.format(v) for v in values))


def last_round_trip(proc: SitlProcess, after: int) -> tuple[float, float]:
    """The round-trip statistics the simulator logs when a peer leaves: the one after the
    `after`-th (0 = the first); waits up to 5 s for it."""
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        found = re.findall(r"p50 (\d+) us, p99 (\d+) us", proc.text())
        if len(found) > after:
            return float(found[-1][0]), float(found[-1][1])
        time.sleep(0.05)
    return float("nan"), float("nan")


if __name__ == "__main__":
    main()
