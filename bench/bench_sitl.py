"""Lockstep over TCP loopback: `quadlink sitl` in its own process and a client that behaves as
PX4 does (one HIL_ACTUATOR_CONTROLS per HIL_SENSOR, answered at once with a hover command).

Prints simulated seconds per wall second at 250 Hz, the client's full cycle (its command out to
the next HIL_SENSOR in: the simulator's step, encoding and two loopback hops), and the
simulator's own round trip (its HIL_SENSOR out to the answer in), p50 / p99 in microseconds.
Then the full loop with the real controller process (`quadlink controller`, hybrid laws with
the boundary layer, the spiral, ODOMETRY state) against the same simulator: simulated seconds
per wall second from the difference of a long and a 1 s flight (so start-up does not count),
and the simulator's round trip with the controller's compute in it.
DESIGN.md's targets: >= 20x real time required, 30x the aim; round trip <= 150 / 400 us.

    python bench/bench_sitl.py [--seconds 20]
"""

from __future__ import annotations

import argparse
import re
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds")
    args = ap.parse_args()
    p = Config().plant
    u = sqrt(p.m * p.g / (4 * p.kt)) / Config().rotor.omega_max
    steps = round(args.seconds * 250)
    with tempfile.TemporaryDirectory() as tmp:
        proc = SitlProcess(Path(tmp))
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
            stats = last_round_trip(proc, 0)
            walls = []
            for seconds in (1.0, 1.0 + args.seconds):
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-m", "quadlink", "controller", "--port-base",
                                str(proc.port), "--scenario", "spiral", "--controller",
                                "hybrid-bl", "--duration", str(seconds)], check=True,
                               capture_output=True, timeout=300)  # fmt: skip
                walls.append(time.perf_counter() - t0)
            loop_stats = last_round_trip(proc, 1)
        finally:
            proc.close()
    print(
        f"lockstep over TCP loopback, 250 Hz: {args.seconds / wall:6.1f}x real time "
        f"(target >= 20x, aim 30x)"
    )
    print(
        f"client cycle (command out -> next HIL_SENSOR in): p50 {np.percentile(cycle, 50):.0f}"
        f" us, p99 {np.percentile(cycle, 99):.0f} us"
    )
    if stats:
        print(
            f"simulator round trip (HIL_SENSOR out -> command in): p50 {stats[0]} us, "
            f"p99 {stats[1]} us (target <= 150 / 400 us)"
        )
    print(
        f"full loop, sitl + controller processes, spiral, hybrid: "
        f"{args.seconds / (walls[1] - walls[0]):6.1f}x real time (target >= 20x, aim 30x)"
    )
    if loop_stats:
        print(
            f"simulator round trip with the controller's compute: p50 {loop_stats[0]} us, "
            f"p99 {loop_stats[1]} us"
        )


def last_round_trip(proc: SitlProcess, after: int) -> tuple[str, str] | None:
    """The round-trip statistics the simulator logs when a peer leaves: the one after the
    `after`-th (0 = the first); waits up to 5 s for it."""
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        found = re.findall(r"p50 (\d+) us, p99 (\d+) us", proc.text())
        if len(found) > after:
            return found[-1]
        time.sleep(0.05)
    return None


if __name__ == "__main__":
    main()
