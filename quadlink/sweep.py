"""`quadlink sweep`: Monte Carlo robustness of any set of laws over seeded uncertainty (the
plant's mass, inertia, thrust, drag-torque and drag coefficients, centre of mass, the motor
lag), Dryden wind,
Table 3-like disturbance magnitudes and sensor noise ([sweep], Uncertainty). Each seed is one
vehicle: the same vehicle for every law and scenario (common random numbers), flown by
quadlink.batch (a plug-in's by quadlink.simulate), measured as the report measures a flight.

Seeds come from one numpy SeedSequence: seed i's numbers from SeedSequence(root, spawn_key=(i,))
and its gusts from spawn_key (i, 1), so a vehicle depends on (root, i) alone. The work is split
into tasks of `chunk` consecutive seeds of one scenario; they run in this process (quadlink.batch
uses every core) or on a Dask cluster (--scheduler tcp://HOST:8786, or --workers N for a local
one), and the results are put back in seed order: the table is the same whatever ran them.
Seed i replays alone with `quadlink simulate --sweep-seed i` (the same numbers: simulate and
batch fly the same vehicle bit for bit). The pure parts (draw, vehicle, summary) sit above the
I/O shell (tasks, Dask, files, plots).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import fields, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from quadlink import batch, research
from quadlink.common.schema import ConfigError
from quadlink.output import fmt
from quadlink.sitl.disturbances import dryden_gusts, summed, wind_disturbance, window
from quadlink.sitl.kernel import as_array
from quadlink.sitl.params import Table1
from quadlink.uncertainty import Uncertainty


class Draw(NamedTuple):
    """Seed i's numbers, in the order drawn."""

    mass: float
    inertia: tuple[float, float, float]
    thrust: float
    drag_torque: float
    drag: tuple[float, ...]  # k1..k6
    tau: float  # s
    w20: float  # m/s
    mean_wind: float  # m/s
    wind_dir: float  # rad
    table3_scale: float
    noise_scale: float
    com: tuple[float, float]  # m, body x and y


def draw(u: Uncertainty, root: int, i: int) -> Draw:
    """Seed i's numbers (module docstring)."""
    r = np.random.default_rng(np.random.SeedSequence(root, spawn_key=(i,)))

    def f(spread: float, n: int = 1) -> Any:
        v = 1.0 + r.uniform(-spread, spread, n)
        return float(v[0]) if n == 1 else tuple(float(x) for x in v)

    return Draw(f(u.mass), f(u.inertia, 3), f(u.thrust), f(u.drag_torque), f(u.drag, 6),
                float(r.uniform(0.0, u.motor_tau_max_s)), float(r.uniform(0.0, u.w20_max_m_s)),
                float(r.uniform(0.5, u.mean_wind_max_m_s)), float(r.uniform(0.0, 2.0 * math.pi)),
                float(r.uniform(0.0, u.table3_scale_max)),
                float(r.uniform(0.0, u.noise_scale_max)),
                tuple(float(c) for c in r.uniform(-u.com_m, u.com_m, 2)))  # type: ignore[arg-type]  # fmt: skip


def plant_of(p: Table1, d: Draw) -> Table1:
    """The seed's plant: Table 1 with its factors applied."""
    k = d.drag
    return replace(p, m=p.m * d.mass, Ix=p.Ix * d.inertia[0], Iy=p.Iy * d.inertia[1],
                   Iz=p.Iz * d.inertia[2], kt=p.kt * d.thrust, kb=p.kb * d.drag_torque,
                   k1=p.k1 * k[0], k2=p.k2 * k[1], k3=p.k3 * k[2], k4=p.k4 * k[3],
                   k5=p.k5 * k[4], k6=p.k6 * k[5], com_x=d.com[0], com_y=d.com[1])  # fmt: skip


def sigma_of(u: Uncertainty, d: Draw) -> tuple[float, ...]:
    """The seed's sensor noise std per state (x, y, z, angles, velocities, rates)."""
    s = d.noise_scale
    return ((u.noise_pos_m * s,) * 3 + (u.noise_angle_rad * s,) * 3
            + (u.noise_vel_m_s * s,) * 3 + (u.noise_rate_rad_s * s,) * 3)  # fmt: skip


def _gusts(cfg: Any, d: Draw, root: int, i: int) -> Any:
    dist = cfg.disturbance
    rng = np.random.default_rng(np.random.SeedSequence(root, spawn_key=(i, 1)))
    return dryden_gusts(d.w20, dist.dryden_altitude_m, d.mean_wind, 1.0 / dist.sample_rate_hz,
                        rng)  # fmt: skip


def _window_d(cfg: Any, d: Draw) -> tuple[float, float, float]:
    a, b, c = cfg.disturbance.table3_d
    s = d.table3_scale
    return (a * s, b * s, c * s)


def replay(cfg: Any, u: Uncertainty, root: int, i: int) -> tuple[Any, Any, tuple]:
    """(configuration, disturbance, noise) for quadlink.simulate to fly seed i alone: the plant
    perturbed (the controller's model stays [plant]), the window plus the Dryden wind, the
    noise."""
    d = draw(u, root, i)
    p = plant_of(cfg.plant, d)
    c = replace(cfg, plant=p, controller_model=cfg.nominal, rotor=replace(cfg.rotor, tau=d.tau))
    dist = cfg.disturbance
    wind = wind_disturbance(_gusts(cfg, d, root, i), d.mean_wind, d.wind_dir, p)
    dw = summed(window(_window_d(cfg, d), dist.t_on, dist.t_off), wind)
    return c, dw, (sigma_of(u, d), i)


def fleet_of(cfg: Any, law: str, scenario: str, u: Uncertainty, root: int,
             seeds: Sequence[int]) -> tuple[batch.Fleet, np.ndarray]:  # fmt: skip
    """The seeds' vehicles as a batch.Fleet flying `law` on `scenario`, and the reference."""
    fleet, refs = batch.configured(cfg, scenario, law, "none", n=len(seeds))
    t_end = cfg.scenario(scenario)[2]
    dist = cfg.disturbance
    draws = [draw(u, root, i) for i in seeds]
    n_s = math.floor(t_end * dist.sample_rate_hz) + 2
    DS = np.empty((len(seeds), n_s, 3))
    for j, (i, d) in enumerate(zip(seeds, draws, strict=True)):
        gm = _gusts(cfg, d, root, i)
        gm(t_end)
        DS[j] = gm.samples[:n_s]
    plants = [plant_of(cfg.plant, d) for d in draws]
    wind = [[1.0, d.mean_wind, math.cos(d.wind_dir), math.sin(d.wind_dir), p.k1 / p.m,
             p.k2 / p.m, p.k3 / p.m] for d, p in zip(draws, plants, strict=True)]  # fmt: skip
    return fleet._replace(
        P=np.array([as_array(p) for p in plants]), tau=np.array([d.tau for d in draws]),
        DW=np.array([[*_window_d(cfg, d), dist.t_on, dist.t_off] for d in draws]), DS=DS,
        d_dt=1.0 / dist.sample_rate_hz, WIND=np.array(wind),
        sigma=np.array([[*sigma_of(u, d), 1.0] for d in draws]),
        seeds=np.asarray(seeds, dtype=np.int64)), refs  # fmt: skip


# ---------------------------------------------------------------- one seed's numbers
METRICS = ("settling_s", "overshoot_pct", "psi_settling_s", "deviation_m", "rmse_m",
           "chattering", "saturated_pct", "mean_error_m")  # fmt: skip
# The mean error on x, y, z over the last second below which the flight succeeded: holding its
# point in the seed's wind (the flight is lost at research.CRASH_M).
SUCCESS_M = research.Targets.held_m


def row_of(s: research.Score) -> dict[str, float]:
    """A seed's metrics (worst position axis where there are three)."""
    ax = s.metrics.axes

    def worst(attr: str) -> float:
        v = [getattr(ax[a], attr) for a in "xyz"]
        v = [x for x in v if not math.isnan(x)]
        return max(v) if v else math.nan

    ok = not s.crashed and worst("steady_state_error") < SUCCESS_M
    return {"success": float(ok), "settling_s": worst("settling_2"),
            "overshoot_pct": worst("overshoot_pct"), "psi_settling_s": ax["psi"].settling_2,
            "deviation_m": worst("max_disturbed_deviation"),
            "rmse_m": worst("rmse_after_transient"), "chattering": s.metrics.chattering[0],
            "saturated_pct": 100.0 * s.metrics.saturated_fraction,
            "mean_error_m": s.mean_error}  # fmt: skip


def summary(rows: Sequence[dict[str, float]]) -> dict[str, Any]:
    """Success rate and p50, p95 and worst of each metric (NaN and inf kept apart: a metric
    not measured is left out, one not settled counts as worst)."""
    out: dict[str, Any] = {
        "n": len(rows),
        "success_pct": 100.0 * float(np.mean([r["success"] for r in rows])),
    }
    for k in METRICS:
        v = np.array([r[k] for r in rows])
        v = v[~np.isnan(v)]
        # Order statistics, not interpolation: inf (not settled) stays inf, never inf - inf.
        p50, p95 = np.percentile(v, [50, 95], method="inverted_cdf") if v.size else (math.nan,) * 2
        out[k] = (float(p50), float(p95), float(np.max(v)) if v.size else math.nan)
    return out


# ---------------------------------------------------------------- the I/O shell
ENVELOPE_EVERY = 10  # periods: the error envelope's samples (25 Hz at 250 Hz)


def task(cfg: Any, laws: Sequence[str], scenario: str, u: Uncertainty, root: int,
         seeds: Sequence[int], plugin: Any = None) -> dict[str, Any]:  # fmt: skip
    """One task: every law on `scenario` for these seeds. Returns, per law, each seed's row and
    its |e| envelope (every ENVELOPE_EVERY periods)."""
    out: dict[str, Any] = {}
    traj = cfg.scenario(scenario)[0]
    window_t = (cfg.disturbance.t_on, cfg.disturbance.t_off)
    vehicles = None  # the seeds' vehicles, built once (the gusts cost most) for every law
    for law in laws:
        if law in batch.LAW_CODES:
            if vehicles is None:
                vehicles, refs = fleet_of(cfg, law, scenario, u, root, seeds)
            g = batch.gains_row(law, cfg.gains, cfg.pid, cfg.geometric,
                                cfg.sim.control_dt_us * 1e-6)  # fmt: skip
            fleet = vehicles._replace(law=law, G=np.tile(g, (len(seeds), 1)))
            _, log = batch.run(fleet, refs, cfg.rotor, cfg.sim.control_dt_us,
                               cfg.sim.physics_dt_us, cfg.sim.substeps, logged=True)  # fmt: skip
            assert log is not None
            scores = [research.measured(log[j], refs, cfg.sim.control_dt_us, traj.jumps,
                                        window_t) for j in range(len(seeds))]  # fmt: skip
            e = np.sqrt(sum((log[:, ::ENVELOPE_EVERY, k] - refs[None, ::ENVELOPE_EVERY, r]) ** 2
                            for k, r in ((0, 0), (1, 5), (2, 10))))  # fmt: skip
        else:
            from quadlink.simulate import simulate

            scores, envs = [], []
            for i in seeds:
                c, d, noise = replay(cfg, u, root, i)
                run = simulate(c, scenario, law, "table3", d=d, noise=noise, plugin=plugin)
                scores.append(research.score_run(run))
                envs.append(np.sqrt(sum((run[a] - run[f"{a}_d"]) ** 2
                                        for a in "xyz"))[::ENVELOPE_EVERY])  # fmt: skip
            e = np.array(envs)
        out[law] = {"rows": [row_of(s) for s in scores], "envelope": e.astype(np.float32)}
    return out


def chunks(n: int, chunk: int) -> list[list[int]]:
    """Seeds 0..n-1 in consecutive chunks."""
    return [list(range(i, min(n, i + chunk))) for i in range(0, n, chunk)]


def run_sweep(cfg: Any, laws: Sequence[str], scenarios: Sequence[str], n: int, root: int,
              chunk: int = 64, scheduler: str | None = None, workers: int = 0,
              plugin: Any = None, progress: bool = True) -> dict[tuple[str, str], Any]:  # fmt: skip
    """Every (scenario, law)'s rows in seed order and its envelope (N, T), run here or on
    Dask (module docstring)."""
    from tqdm import tqdm

    u = cfg.sweep
    jobs = [(s, seeds) for s in scenarios for seeds in chunks(n, chunk)]
    bar = tqdm(total=len(jobs), desc="sweep", unit="task", disable=not progress,
               file=sys.stderr)  # fmt: skip
    results: list[Any] = [None] * len(jobs)
    if scheduler is None and workers <= 0:
        for k, (s, seeds) in enumerate(jobs):
            results[k] = task(cfg, laws, s, u, root, seeds, plugin)
            bar.update(1)
    else:
        from dask.distributed import Client, LocalCluster, as_completed

        cluster = None
        if scheduler is None:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None)  # fmt: skip
        client = Client(scheduler or cluster)
        try:
            tag = f"quadlink-sweep-{root}-{'-'.join(laws)}"
            futs = [
                client.submit(
                    task,
                    cfg,
                    tuple(laws),
                    s,
                    u,
                    root,
                    tuple(seeds),
                    plugin,
                    key=f"{tag}-{s}-{seeds[0]}-{len(seeds)}",
                )
                for s, seeds in jobs
            ]
            index = {f.key: k for k, f in enumerate(futs)}
            for f, res in as_completed(futs, with_results=True):
                results[index[f.key]] = res  # put back in seed order, not completion order
                bar.update(1)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    bar.close()
    out: dict[tuple[str, str], Any] = {}
    for s in scenarios:
        for law in laws:
            parts = [r[law] for (sc, _), r in zip(jobs, results, strict=True) if sc == s]
            out[s, law] = {"rows": [row for p in parts for row in p["rows"]],
                           "envelope": np.concatenate([p["envelope"] for p in parts])}  # fmt: skip
    return out


def table(results: dict[tuple[str, str], Any]) -> list[str]:
    """The summary as Markdown: success, then p50 / p95 / worst of each metric."""
    names = {"settling_s": ("ts 2 % [s]", ".2f"), "overshoot_pct": ("overshoot [%]", ".1f"),
             "psi_settling_s": ("psi ts 2 % [s]", ".2f"), "deviation_m": ("max dev. [m]", ".3f"),
             "rmse_m": ("RMSE after 5 s [m]", ".3f"), "chattering": ("TV(U1) [N/s]", ".1f"),
             "saturated_pct": ("saturated [%]", ".1f")}  # fmt: skip
    head = "| scenario | law | seeds | success [%] | " + " | ".join(n for n, _ in names.values())
    out = [head + " |", "|" + "---|" * (4 + len(names))]
    for (s, law), r in results.items():
        sm = summary(r["rows"])
        cells = [" / ".join(fmt(v, spec) for v in sm[k]) for k, (_, spec) in names.items()]
        out.append(f"| {s} | {law} | {sm['n']} | {sm['success_pct']:.1f} | "
                   + " | ".join(cells) + " |")  # fmt: skip
    return out


def write(results: dict[tuple[str, str], Any], out: Path, dt: float, header: str) -> list[Path]:
    """summary.md, seeds.csv (every seed's row) and the plots (box plots per law, error
    envelopes) in out."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "summary.md", out / "seeds.csv"]

    def save(fig: Any, name: str) -> None:
        fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        paths.append(out / name)

    paths[0].write_text("\n".join([header, "", *table(results), ""]))
    with paths[1].open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["scenario", "law", "seed", "success", *METRICS])
        for (s, law), r in results.items():
            for i, row in enumerate(r["rows"]):
                w.writerow([s, law, i, int(row["success"]), *(row[k] for k in METRICS)])
    for s in sorted({s for s, _ in results}):
        laws = [law for sc, law in results if sc == s]
        fig, axes = plt.subplots(1, 3, figsize=(12, 4))
        for ax, (k, label) in zip(axes, (("mean_error_m", "mean |e| [m]"),
                                         ("deviation_m", "max deviation [m]"),
                                         ("chattering", "TV(U1) [N/s]")), strict=True):  # fmt: skip
            data = [[r[k] for r in results[s, law]["rows"] if math.isfinite(r[k])]
                    for law in laws]  # fmt: skip
            ax.boxplot(data, tick_labels=laws, whis=(5, 95))
            ax.set_ylabel(label)
            ax.set_yscale("log")
        fig.suptitle(f"{s}: {len(results[s, laws[0]]['rows'])} seeds per law (whiskers 5-95 %)")
        save(fig, f"box_{s}.png")
        fig, ax = plt.subplots(figsize=(8, 4))
        for law in laws:
            e = results[s, law]["envelope"]
            t = np.arange(e.shape[1]) * dt * ENVELOPE_EVERY
            lo, mid, hi = np.nanpercentile(e, [5, 50, 95], axis=0)
            line = ax.plot(t, mid, label=f"{law} p50")[0]
            ax.fill_between(t, lo, hi, color=line.get_color(), alpha=0.25, label=f"{law} 5-95 %")
        ax.set_yscale("log")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("|position error| [m]")
        ax.legend(loc="best", fontsize="small")
        ax.set_title(f"{s}: error envelopes")
        save(fig, f"envelope_{s}.png")
    return paths


def cmd_sweep(args: argparse.Namespace, cfg: Any) -> int:
    """`quadlink sweep`."""
    from quadlink.controller.plugins import load_laws, load_plugin

    laws = [x for x in args.laws.split(",") if x]
    plugins = [load_plugin(law, cfg.law) for law in laws]
    plugin = next((p for p in plugins if p is not None), None)
    for law in laws:
        load_laws(law, cfg)  # one line and exit 2 if it cannot be built
    scenarios = [x for x in args.scenarios.split(",") if x]
    for s in scenarios:
        cfg.scenario(s)
    if args.seeds < 1 or args.chunk < 1:
        raise ConfigError("--seeds and --chunk must be at least 1")
    print(f"batch kernel: {batch.warm()}", file=sys.stderr)
    t0 = time.perf_counter()
    res = run_sweep(cfg, laws, scenarios, args.seeds, args.root, args.chunk, args.scheduler,
                    args.workers, plugin)  # fmt: skip
    header = (f"quadlink sweep --laws {args.laws} --scenarios {args.scenarios} --seeds "
              f"{args.seeds} --root {args.root} ({time.perf_counter() - t0:.0f} s; uncertainty: "
              + ", ".join(f"{f.name} {getattr(cfg.sweep, f.name):g}" for f in fields(cfg.sweep))
              + ")")  # fmt: skip
    paths = write(res, Path(args.out), cfg.sim.control_dt_us * 1e-6, header)
    print("\n".join(table(res)))
    worst = {f"{s}/{law}": int(np.argmax([r["mean_error_m"] for r in v["rows"]]))
             for (s, law), v in res.items()}  # fmt: skip
    (Path(args.out) / "worst.json").write_text(json.dumps(worst, indent=1))
    print(f"worst seeds (replay: quadlink simulate --scenario S --controller LAW --sweep-seed "
          f"N): {worst}; wrote {', '.join(str(p) for p in paths)}")  # fmt: skip
    return 0
