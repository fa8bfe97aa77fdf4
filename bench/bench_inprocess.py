"""In-process speed: simulated seconds per wall second, one vehicle, 1 kHz RK4, 250 Hz control.

Prints, from one run (these machines are shared and noisy, so every figure is the best of
`--repeat` timings and the ratios compare timings taken side by side):
- the plant alone (Eq. 1 + RK4 at 1 kHz, rotor speeds held) and the whole loop (plant, hybrid
  or PID controller, allocation, logging), as multiples of real time;
- the controller's compute per control period, p50 / p99 in microseconds;
- the plant's speed against a numpy-array RK4 of the same Eq. 1 (the usual first attempt), a
  ratio that does not depend on how busy the machine is.
DESIGN.md's target: >= 50x real time required, 100x the aim.

    python bench/bench_inprocess.py [--seconds 10] [--repeat 3]
"""

from __future__ import annotations

import argparse
import time
from math import cos, sin

import numpy as np

from quadlink.config import Config
from quadlink.controller.flight import control_init, control_step, make_laws
from quadlink.simulate import simulate
from quadlink.sitl.disturbances import no_disturbance
from quadlink.sitl.dynamics import State
from quadlink.sitl.mixing import inputs_from_rotor_speeds
from quadlink.sitl.plant import plant_advance


def best_of(repeat: int, fn) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def plant_only(cfg: Config, seconds: float) -> None:
    w = (640.0, 610.0, 600.0, 650.0)
    s = State(z=100.0)
    for k in range(round(seconds * 250)):
        s, w = plant_advance(s, w, w, k * 4000, 1000, 4, cfg.plant, cfg.rotor, no_disturbance)


def numpy_plant(cfg: Config, seconds: float) -> None:
    """The same Eq. 1 and RK4 on numpy arrays: the baseline the ratio is taken against."""
    p = cfg.plant
    U1, U2, U3, U4 = inputs_from_rotor_speeds((640.0, 610.0, 600.0, 650.0), p)
    w_r = -640.0 + 610.0 - 600.0 + 650.0

    def f(y: np.ndarray) -> np.ndarray:
        phi, theta, psi = y[3:6]
        xd, yd, zd, phid, thetad, psid = y[6:]
        a = np.array([
            U1 / p.m * (cos(phi) * sin(theta) * cos(psi) + sin(phi) * sin(psi)) - p.k1 / p.m * xd,
            U1 / p.m * (cos(phi) * sin(theta) * sin(psi) - sin(phi) * cos(psi)) - p.k2 / p.m * yd,
            U1 / p.m * cos(phi) * cos(theta) - p.g - p.k3 / p.m * zd,
            (thetad * psid * (p.Iy - p.Iz) + p.Jr * thetad * w_r + p.l * U2 - p.l * p.k4 * phid)
            / p.Ix,
            (phid * psid * (p.Iz - p.Ix) - p.Jr * phid * w_r + p.l * U3 - p.l * p.k5 * thetad)
            / p.Iy,
            (phid * thetad * (p.Ix - p.Iy) + p.C * U4 - p.l * p.k6 * psid) / p.Iz,
        ])  # fmt: skip
        return np.concatenate((y[6:], a))

    y, h = np.array(State(z=100.0), float), 1e-3
    for _ in range(round(seconds * 1000)):
        k1 = f(y)
        k2 = f(y + h / 2 * k1)
        k3 = f(y + h / 2 * k2)
        k4 = f(y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def controller_percentiles(cfg: Config, n: int = 5000) -> tuple[float, float]:
    """One control period of the hybrid laws and allocation (control_step, compiled where
    controller.kernel can), p50 / p99 [us]."""
    traj, _, _ = cfg.scenario("spiral")
    s = State(z=1.0, phi=0.1, theta=-0.05, phi_dot=0.2)
    laws = make_laws("hybrid", cfg.plant, cfg.gains, cfg.pid, cfg.rotor)
    c = control_init(laws, s, traj.r(0.0))
    control_step(laws, s, traj.r(0.0), c, 0.004)  # compiled (or loaded) before the timing
    dts = np.empty(n)
    for i in range(n):
        ref = traj.r(i * 0.004)
        t0 = time.perf_counter_ns()
        _, c = control_step(laws, s, ref, c, 0.004)
        dts[i] = time.perf_counter_ns() - t0
    return float(np.percentile(dts, 50) / 1e3), float(np.percentile(dts, 99) / 1e3)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per timing")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    cfg, T, n = Config(), args.seconds, args.repeat

    t_plant = best_of(n, lambda: plant_only(cfg, T))
    t_numpy = best_of(n, lambda: numpy_plant(cfg, min(T, 2.0))) * T / min(T, 2.0)
    print(
        f"plant alone (Eq. 1 + RK4, 1 kHz):      {T / t_plant:7.1f}x real time "
        f"({t_plant / T * 1e3:.2f} us per simulated ms)"
    )
    print(
        f"  numpy-array RK4 of the same Eq. 1:    {T / t_numpy:7.1f}x real time; "
        f"quadlink's plant is {t_numpy / t_plant:.1f}x faster"
    )
    for controller in ("hybrid", "pid"):
        t = best_of(n, lambda c=controller: simulate(cfg, "spiral", c, "none", duration_s=T))
        print(
            f"whole loop, spiral, {controller:6}:           {T / t:7.1f}x real time "
            f"(target >= 50x, aim 100x)"
        )
    p50, p99 = controller_percentiles(cfg)
    print(
        f"hybrid laws + allocation per period:   p50 {p50:.1f} us, p99 {p99:.1f} us "
        f"(target p99 <= 50 us)"
    )


if __name__ == "__main__":
    main()
