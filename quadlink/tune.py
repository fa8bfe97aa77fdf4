"""`quadlink tune`: a gain search for any law over research.cost, averaged over a few cases,
by scipy's differential evolution, seeded; the whole population of a generation flown as one
batch (quadlink.batch; a plug-in's through quadlink.simulate); a progress bar; a checkpoint
after every generation that --resume continues from; a profile file (TOML: the law's table) at
the end. I/O shell around research's pure cost.

The search space of a built-in law is SPACES[law]: the gains it may change, each within bounds
that keep its theorems' conditions (the hybrid laws' M1..M3 above Table 3's D1..D3, Theorems
1-3; every slope and gain positive, so each Lyapunov function keeps decreasing), and the
search holds each attitude loop to a damping floor (ZETA_MIN). Roll and pitch share their gains
(the airframe is symmetric). A plug-in's space is each of its parameters from
a quarter to four times its default.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import NonlinearConstraint, differential_evolution

from quadlink import batch, research
from quadlink.common.schema import ConfigError, as_table, with_overrides
from quadlink.config import Config
from quadlink.controller.flight import CONTROLLERS, Plugin

# (fields sharing one value, low, high) for each built-in law; the table each lives in.
Dim = tuple[tuple[str, ...], float, float]
TABLE = {"hybrid": "gains", "hybrid-bl": "gains", "pid": "pid", "geometric": "geometric"}
_D = (2.0, 0.8, 3.0)  # Table 3's d: M_i must exceed them (Theorems 1-3)
_HYBRID: tuple[Dim, ...] = (
    (("lambda1", "lambda2"), 0.5, 4.0), (("lambda3",), 0.5, 4.0),
    (("M1",), 1.1 * _D[0], 15.0), (("M2",), 1.25 * _D[1], 15.0), (("M3",), 1.1 * _D[2], 15.0),
    (("gamma",), 0.1, 10.0), (("boundary_layer",), 0.02, 2.0),
    (("kp_phi", "kp_theta"), 1.0, 900.0), (("kd_phi", "kd_theta"), 1.0, 60.0),
    (("kp_psi",), 1.0, 100.0), (("kd_psi",), 1.0, 20.0), (("attitude_filter_wn",), 5.0, 80.0),
    (("tilt_max_deg",), 50.0, 85.0),
    (("thrust_max",), 7.2, 11.92),  # N: 0.6 to 1 of Table 1's rotors' 4 kt omega_max^2
)  # fmt: skip
SPACES: dict[str, tuple[Dim, ...]] = {
    "hybrid": _HYBRID,
    "hybrid-bl": _HYBRID,
    "pid": ((("kp_pos_xy",), 0.3, 4.0), (("kp_pos_z",), 0.3, 4.0), (("kp_vel_xy",), 0.5, 8.0),
            (("ki_vel_xy",), 0.0, 4.0), (("kp_vel_z",), 0.5, 10.0), (("ki_vel_z",), 0.0, 6.0),
            (("k_att",), 2.0, 20.0), (("k_rate",), 5.0, 60.0), (("k_yaw",), 0.5, 8.0),
            (("k_rate_yaw",), 2.0, 30.0)),
    "geometric": ((("pos_wn_xy",), 0.5, 5.0), (("pos_zeta_xy",), 0.5, 1.5),
                  (("pos_wn_z",), 0.5, 6.0), (("pos_zeta_z",), 0.5, 1.5), (("att_wn",), 5.0, 30.0),
                  (("att_zeta",), 0.5, 1.5), (("yaw_wn",), 1.0, 10.0), (("yaw_zeta",), 0.5, 1.5),
                  (("a_max",), 3.0, 30.0)),
}  # fmt: skip
# The cases each candidate is averaged over: the paper's two scenarios the targets are about,
# with and without Table 3, two seeded random disturbances (Gauss-Markov, [disturbance]), and
# three of quadlink sweep's perturbed vehicles (plant, motor lag, wind, noise; research.SWEEP):
# a nominal tuning alone found a lightly damped attitude loop that a 20 ms motor lag undoes.
_C = research.Case
CASES = (_C("fixed-point"), _C("fixed-point", "table3"), _C("spiral"), _C("spiral", "table3"),
         _C("fixed-point", "random", 1), _C("fixed-point", "random", 2),
         _C("fixed-point", research.SWEEP, 0), _C("fixed-point", research.SWEEP, 1),
         _C("spiral", research.SWEEP, 0))  # fmt: skip
# The damping floor of each attitude loop e_ddot + kd e_dot + kp e = 0 (Eqs. 27, 30, 31):
# zeta = kd / (2 sqrt(kp)) >= ZETA_MIN, a constraint of the search (scipy's, so a candidate below
# it is never flown). 0.5: at most 16 % overshoot, and about 50 degrees of phase margin.
ZETA_MIN = 0.5
_DAMPED = {"hybrid": (("kp_phi", "kd_phi"), ("kp_psi", "kd_psi")),
           "hybrid-bl": (("kp_phi", "kd_phi"), ("kp_psi", "kd_psi"))}  # fmt: skip


@dataclass(frozen=True)
class Problem:
    """What is tuned: the law, its space and the cases."""

    law: str
    space: tuple[Dim, ...]
    table: str  # the configuration table the fields live in ("law": a plug-in's [law])
    cases: tuple[research.Case, ...] = CASES
    defaults: tuple[tuple[str, float], ...] = ()  # a plug-in's parameters as it builds them
    damped: tuple[tuple[str, str], ...] = ()  # (kp, kd) pairs held to ZETA_MIN

    def zeta(self, x: np.ndarray) -> np.ndarray:
        """Each damped pair's zeta = kd / (2 sqrt(kp)) at the points x (D, S): (pairs, S)."""
        at = {f: i for i, (names, _, _) in enumerate(self.space) for f in names}
        return np.array([x[at[kd]] / (2.0 * np.sqrt(x[at[kp]])) for kp, kd in self.damped])

    def config(self, cfg: Config, x: Sequence[float]) -> Config:
        """cfg with the point x of the space set (validated as a file would be)."""
        values = {f: float(v) for (names, _, _), v in zip(self.space, x, strict=True)
                  for f in names}  # fmt: skip
        if self.table == "law":
            return replace(cfg, law={**cfg.law, **values})
        return with_overrides(cfg, **{self.table: values})

    def start(self, cfg: Config) -> list[float]:
        """The point of the space cfg is at."""
        if self.table == "law":
            tab = {**dict(self.defaults), **cfg.law}
        else:
            tab = as_table(getattr(cfg, self.table))
        return [float(tab[names[0]]) for names, _, _ in self.space]


def problem(law: str, plugin: Plugin | None = None) -> Problem:
    """The Problem of a built-in law, or of a plug-in from its parameters' defaults."""
    if law in SPACES:
        return Problem(law, SPACES[law], TABLE[law], damped=_DAMPED.get(law, ()))
    if plugin is None:
        raise ConfigError(f"--law {law!r}: expected one of {list(CONTROLLERS)} or a plug-in")
    from quadlink.controller.plugins import load_laws

    defaults = load_laws(law, Config()).params  # type: ignore[union-attr]
    space = tuple(((k,), v / 4.0, v * 4.0) if v > 0 else ((k,), v * 4.0 - 1.0, v / 4.0 + 1.0)
                  for k, v in sorted(defaults.items()))  # fmt: skip
    if not space:
        raise ConfigError(f"--law {law}: the plug-in has no parameters to tune")
    return Problem(law, space, "law", defaults=tuple(sorted(defaults.items())))


def objective(
    pb: Problem,
    cfg: Config,
    plugin: Plugin | None = None,
    on_flown: Callable[[int], None] | None = None,
) -> Callable[[np.ndarray], np.ndarray]:
    """The vectorised cost DE calls: x (D, S) to the mean cost of each of the S candidates
    over the cases, every candidate of a case flown in one batch."""

    def f(x: np.ndarray) -> np.ndarray:
        cfgs = [pb.config(cfg, x[:, j]) for j in range(x.shape[1])]
        total = np.zeros(x.shape[1])
        for case in pb.cases:
            if pb.table == "law":
                scores = research.score_configs(cfgs, pb.law, case, plugin)
            else:
                dt = cfg.sim.control_dt_us * 1e-6
                G = np.array([batch.gains_row(pb.law, c.gains, c.pid, c.geometric, dt)
                              for c in cfgs])  # fmt: skip
                scores = research.score(cfg, pb.law, case, G)
            total += [research.cost(s, case) for s in scores]
            if on_flown is not None:
                on_flown(len(scores))
        return total / len(pb.cases)

    return f


def _save(path: Path, state: dict[str, Any]) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(state))
    tmp.replace(path)  # a checkpoint is whole or absent


def tune(pb: Problem, cfg: Config, seed: int, maxiter: int, popsize: int, checkpoint: Path,
         resume: bool = False, plugin: Plugin | None = None, quiet: bool = False
         ) -> dict[str, Any]:  # fmt: skip
    """Differential evolution over pb (module docstring); returns the checkpoint's state at
    the end: the best point, its cost, the generation, the population.

    The checkpoint holds every generation's candidates and costs. Resuming runs the search
    again from its seed and answers the generations already flown from the checkpoint (the
    same candidates, bit for bit, since the search and the flights are deterministic), so a
    resumed search is the uninterrupted one: scipy's solver keeps state besides its
    population (the order it samples members in) that a population alone cannot restore."""
    from tqdm import tqdm

    bounds = [(lo, hi) for _, lo, hi in pb.space]
    key = {"law": pb.law, "bounds": json.loads(json.dumps(bounds)), "seed": seed,
           "popsize": popsize, "cases": [list(c) for c in pb.cases],
           "damped": [list(d) for d in pb.damped], "zeta_min": ZETA_MIN}  # fmt: skip
    calls: list[dict[str, Any]] = []
    if resume and checkpoint.exists():
        saved = json.loads(checkpoint.read_text())
        if {k: saved.get(k) for k in key} != key:
            raise ConfigError(f"{checkpoint}: another search (law, space, seed, popsize, "
                              "cases or constraints); not resumed")  # fmt: skip
        calls = saved["calls"]
    done = max(0, len(calls) - 1)  # the first call is the initial population
    bar = tqdm(total=maxiter, initial=min(done, maxiter), desc=f"tune {pb.law}", unit="gen",
               disable=quiet, file=sys.stderr)  # fmt: skip
    flights = [0]
    fly = objective(pb, cfg, plugin, lambda n: flights.__setitem__(0, flights[0] + n))
    n_call = [0]

    def f(x: np.ndarray) -> np.ndarray:
        i = n_call[0]
        n_call[0] += 1
        if i < len(calls):
            if not np.array_equal(np.array(calls[i]["x"]), x):
                raise ConfigError(f"{checkpoint}: generation {i} is not this search's (the "
                                  "code changed?); start afresh without --resume")  # fmt: skip
            return np.array(calls[i]["f"])
        out = fly(x)
        calls.append({"x": x.tolist(), "f": out.tolist()})
        return out

    state: dict[str, Any] = {}

    def callback(intermediate_result: Any) -> None:
        r = intermediate_result
        state.update(
            key,
            generation=r.nit,
            x=r.x.tolist(),
            fun=float(r.fun),
            population=r.population.tolist(),
            flights=flights[0],
            calls=calls,
        )
        _save(checkpoint, state)
        if r.nit > done:
            bar.update(1)
            bar.set_postfix(cost=f"{r.fun:.4g}", flights=flights[0])

    t0 = time.perf_counter()
    # The start (cfg's gains, inside the bounds) replaces the first member of the initial
    # population, so the search can only improve on it.
    lo, hi = np.array(bounds).T
    margin = 1e-9 * (hi - lo)  # scipy checks x0 after scaling it, where a bound may round out
    x0 = np.clip(pb.start(cfg), lo + margin, hi - margin)
    floor = [NonlinearConstraint(pb.zeta, ZETA_MIN, np.inf)] if pb.damped else []
    differential_evolution(f, bounds, rng=np.random.default_rng(seed), maxiter=maxiter,
                           popsize=popsize, init="latinhypercube", x0=x0, vectorized=True,
                           updating="deferred", polish=False, tol=0.0, constraints=floor,
                           callback=callback)  # fmt: skip
    bar.close()
    state["seconds"] = time.perf_counter() - t0
    return state


def profile_text(pb: Problem, cfg: Config, x: Sequence[float], header: str) -> str:
    """The profile file: the law's table with the point x set, under a comment header."""
    tuned = pb.config(cfg, x)
    table = dict(tuned.law) if pb.table == "law" else as_table(getattr(tuned, pb.table))
    if pb.law == "hybrid-bl":
        table["switching"] = "sat"
    lines = [f"# {ln}" for ln in header.splitlines()]
    lines.append(f"[{pb.table}]")
    for k, v in table.items():
        lines.append(f'{k} = "{v}"' if isinstance(v, str) else
                     f"{k} = {str(v).lower() if isinstance(v, bool) else repr(v)}")  # fmt: skip
    return "\n".join(lines) + "\n"


def cmd_tune(args: argparse.Namespace, cfg: Config) -> int:
    """`quadlink tune`: search, then write the profile."""
    from quadlink.controller.plugins import load_plugin

    plugin = load_plugin(args.law, cfg.law)
    pb = problem(args.law, plugin)
    out = Path(args.out)
    ck = Path(args.checkpoint) if args.checkpoint else out.with_suffix(".checkpoint.json")
    print(f"batch kernel: {batch.warm()}", file=sys.stderr)
    state = tune(pb, cfg, args.seed, args.maxiter, args.popsize, ck, args.resume, plugin)
    base = np.mean([research.cost(research.score_run(s), c) for c, s in _flown(cfg, pb, plugin)])
    header = (
        f"quadlink tune --law {args.law} --seed {args.seed} --maxiter {args.maxiter} "
        f"--popsize {args.popsize}\n"
        f"cost {state['fun']:.4f} (the start, {args.config or 'defaults'}: {base:.4f}), "
        f"{state['generation']} generations, {state['flights']} flights in this run\n"
        f"cases: " + ", ".join(_case_name(c) for c in pb.cases)
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(profile_text(pb, cfg, state["x"], header))
    print(f"wrote {out}: cost {state['fun']:.4f} against {base:.4f} at the start")
    return 0


def _case_name(c: research.Case) -> str:
    seeded = c.disturbance in ("random", research.SWEEP)
    return f"{c.scenario}/{c.disturbance}" + (f"/seed {c.seed}" if seeded else "")


def _flown(cfg: Config, pb: Problem, plugin: Plugin | None) -> list[tuple]:
    return [(c, research.fly(cfg, c, pb.law, plugin)) for c in pb.cases]
