"""crazyflow's throughput as its own benchmark measures it (utiasDSL/crazyflow
benchmark/main.py: fps = worlds x steps / time): Sim(n_worlds=N, one drone, attitude control,
first-principles physics, RK4, 500 Hz), a constant attitude command, JAX on this CPU; compile
excluded (a first step of 10). Run by bench/bench_batch.py under the interpreter that has
crazyflow (`--crazyflow-python`); prints one line per N: "N steps_per_second".

    .venv-crazyflow/bin/python bench/crazyflow_rate.py 1024 65536
"""

from __future__ import annotations

import sys
import time

import numpy as np
from crazyflow.sim import Sim


def rate(n: int, steps: int = 500) -> float:
    sim = Sim(n_worlds=n, n_drones=1, control="attitude", freq=500, integrator="rk4")
    sim.reset()
    cmd = np.zeros((n, 1, 4))
    cmd[..., 3] = 0.3  # collective thrust [N], about hover for its 33 g Crazyflie
    sim.attitude_control(cmd)
    sim.step(10)
    sim.data.states.pos.block_until_ready()
    t0 = time.perf_counter()
    sim.step(steps)
    sim.data.states.pos.block_until_ready()
    return n * steps / (time.perf_counter() - t0)


if __name__ == "__main__":
    for arg in sys.argv[1:]:
        print(arg, rate(int(arg)), flush=True)
