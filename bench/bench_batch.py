"""Batch simulation throughput: vehicle-steps per second (one vehicle-step is one 1 kHz physics
step of one vehicle, its law run every fourth, at 250 Hz) of quadlink.batch for N = 1 to 65 536
vehicles flying the spiral, each built-in law, against the scalar path (quadlink.simulate, one
vehicle, the compiled kernels) in the same run; the batch on one thread too (numba's threads
are the parallelism). Given --crazyflow-python (an interpreter with crazyflow installed, as
`python -m venv .venv-crazyflow && .venv-crazyflow/bin/pip install crazyflow==0.4.0`: its JAX
and MuJoCo pins are not the project's), crazyflow's Sim is timed in the same run on its own
terms (bench/crazyflow_rate.py: first-principles physics, attitude control, RK4, 500 Hz).

DESIGN.md's target (issue 23): >= 1 000 000 vehicle-steps/s on the 2-core machine, aim 5 000 000.

    python bench/bench_batch.py [--seconds 1.0] [--max-n 65536] [--crazyflow-python PATH]
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from quadlink import batch
from quadlink.common import compiled
from quadlink.config import Config
from quadlink.simulate import simulate

LAWS = ("hybrid-bl", "pid", "geometric")


def batch_rate(cfg: Config, law: str, n: int, seconds: float) -> float:
    """Vehicle-steps per second of n vehicles over `seconds` of the spiral (compile excluded:
    a first flight of two periods)."""
    cfg = replace(cfg, spiral=replace(cfg.spiral, duration_s=seconds))
    fleet, refs = batch.configured(cfg, "spiral", law, "table3", n=n)
    args = (cfg.rotor, cfg.sim.control_dt_us, cfg.sim.physics_dt_us, cfg.sim.substeps)
    batch.run(fleet, refs[:2], *args)
    t0 = time.perf_counter()
    batch.run(fleet, refs, *args)
    return n * refs.shape[0] * cfg.sim.substeps / (time.perf_counter() - t0)


def scalar_rate(cfg: Config, law: str, seconds: float) -> float:
    """Physics steps per second of quadlink.simulate (one vehicle, logging as it logs)."""
    simulate(cfg, "spiral", law, "table3", duration_s=0.1)
    t0 = time.perf_counter()
    simulate(cfg, "spiral", law, "table3", duration_s=seconds)
    return seconds * cfg.sim.physics_rate_hz / (time.perf_counter() - t0)


def crazyflow_rates(python: str, ns: list[int]) -> dict[int, float]:
    """crazyflow's steps per second for each N, by bench/crazyflow_rate.py under `python`."""
    out = subprocess.run([python, str(Path(__file__).with_name("crazyflow_rate.py")),
                          *map(str, ns)], capture_output=True, text=True, timeout=1800)  # fmt: skip
    rates = dict(m.groups() for m in re.finditer(r"^(\d+) (\S+)$", out.stdout, re.M))
    if out.returncode != 0 or not rates:
        raise SystemExit(f"crazyflow under {python} failed:\n{out.stderr[-2000:]}")
    return {int(n): float(r) for n, r in rates.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=1.0, help="simulated seconds per batch")
    ap.add_argument("--max-n", type=int, default=65536)
    ap.add_argument("--crazyflow-python", help="an interpreter with crazyflow installed")
    args = ap.parse_args()
    cfg = Config()
    print(f"batch kernel: {batch.warm()}")
    ns = [n for n in (1, 16, 256, 4096, 65536) if n <= args.max_n]
    print(f"{'law':<10} {'N':>6} {'vehicle-steps/s':>16} {'x scalar':>9}")
    for law in LAWS:
        scalar = scalar_rate(cfg, law, max(args.seconds, 2.0))
        print(f"{law:<10} {'scalar':>6} {scalar:16.3e} {1.0:9.1f}")
        for n in ns:
            s = args.seconds if n < 4096 else args.seconds / 4
            r = batch_rate(cfg, law, n, max(s, 0.02))
            print(f"{law:<10} {n:6d} {r:16.3e} {r / scalar:9.1f}")
    if compiled.JIT:
        import numba

        threads = numba.get_num_threads()
        numba.set_num_threads(1)
        one = batch_rate(cfg, "hybrid-bl", 4096, args.seconds / 4)
        numba.set_num_threads(threads)
        many = batch_rate(cfg, "hybrid-bl", 4096, args.seconds / 4)
        print(f"hybrid-bl N=4096 on 1 thread {one:.3e}, on {threads}: {many:.3e} "
              f"({many / one:.2f}x)")  # fmt: skip
    if args.crazyflow_python:
        cf = crazyflow_rates(args.crazyflow_python, [n for n in (1024, 65536) if n <= args.max_n])
        for n, r in cf.items():
            ours = batch_rate(cfg, "hybrid-bl", n, args.seconds / 4)
            print(f"N={n}: crazyflow {r:.3e} steps/s, quadlink hybrid-bl {ours:.3e} "
                  f"({ours / r:.2f}x crazyflow's)")  # fmt: skip


if __name__ == "__main__":
    main()
