"""The research bench's core: flights of many vehicles scored by the report's metrics, the
issue 23 targets, and the tuning cost. Pure (the flights are quadlink.batch's, or
quadlink.simulate's for a plug-in law).

A Case is one flight condition (scenario, disturbance kind, seed of its random part). score()
flies one vehicle per gain row (or per configuration, for a plug-in) and measures each as the
report does (controller.metrics), plus the tracking error's mean magnitude. cost() folds a
Score into one number: the mean tracking error, chattering and saturation, weighted, plus a
hinge penalty for each target missed and a large one for a crash (a NaN state, or the vehicle
20 m from its reference).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from math import inf, isfinite, isnan
from typing import NamedTuple

import numpy as np

from quadlink import batch
from quadlink.controller.config import ControllerSettings
from quadlink.controller.metrics import AXES, Metrics, run_metrics
from quadlink.simulate import Run, simulate

CHUNK = 128  # vehicles per batch: a (128, 5000, 19) float64 log is 97 MB
CRASH_M = 20.0  # m from the reference: the flight is lost


class Case(NamedTuple):
    """One flight condition. disturbance SWEEP flies quadlink sweep's vehicle `seed` of the
    SeedSequence SWEEP_ROOT (its plant, motor lag, wind, window and sensor noise)."""

    scenario: str
    disturbance: str = "none"
    seed: int = 0  # the random disturbance's seed ([disturbance] seed), or the sweep's


SWEEP = "sweep"
# Not the report's root (2026): the vehicles a law is tuned on are not those it is judged on.
SWEEP_ROOT = 23


class Score(NamedTuple):
    """One flight, measured."""

    metrics: Metrics
    mean_error: float  # m, the mean of |e_x| + |e_y| + |e_z| over the flight
    crashed: bool


@dataclass(frozen=True)
class Targets:
    """Issue 23's numbers, on this plant with Table 3's disturbances."""

    settling_s: float = 3.5  # fixed point, 2 % on x, y, z: the paper's claim
    psi_settling_s: float = 2.0
    overshoot_pct: float = 0.5
    deviation_m: float = 0.10  # max deviation while disturbed
    chattering: float = 5.0  # N/s, TV(U1) per second
    spiral_rmse_m: float = 0.03  # after 5 s, undisturbed
    spiral_rmse_disturbed_m: float = 0.10  # after 5 s, Table 3
    held_m: float = 0.5  # a sweep vehicle's mean error over the last second (quadlink sweep)


@dataclass(frozen=True)
class Weights:
    """The cost's weights: each term's in cost()."""

    mean_error: float = 1.0  # per m
    chattering: float = 0.02  # per N/s
    saturation: float = 10.0  # per unit fraction of the flight
    miss: float = 100.0  # per unit relative miss of a target: a 1 % miss outweighs 1 m of error
    crash: float = 1000.0


def _case_cfg(cfg: ControllerSettings, case: Case) -> ControllerSettings:
    return replace(cfg, disturbance=replace(cfg.disturbance, seed=case.seed))  # type: ignore[type-var]


def measured(log: np.ndarray, refs: np.ndarray, dt_us: int, jumps: tuple[float, ...],
             window: tuple[float, float] | None) -> Score:  # fmt: skip
    """A batch vehicle's log (batch.LOG_COLUMNS) against the reference table, measured as
    output.metrics_of measures a Run (its times as simulate forms them, k dt_us [us] 1e-6)."""
    c = batch.LOG_COLUMNS
    t = np.arange(log.shape[0]) * dt_us * 1e-6
    dt = dt_us * 1e-6
    ref = {"x": refs[:, 0], "y": refs[:, 5], "z": refs[:, 10], "psi": refs[:, 15]}
    pos = {a: log[:, c.index(a)] for a in AXES}
    sat = (log[:, c.index("thrust_scale")] < 1.0) | (log[:, c.index("rp_scale")] < 1.0) | (
        log[:, c.index("yaw_scale")] < 1.0)  # fmt: skip
    U = log[:, c.index("U1") : c.index("U4") + 1]
    m = run_metrics(t, pos, ref, log[:, c.index("phi")], log[:, c.index("theta")], U, sat, dt,
                    jumps, window)  # fmt: skip
    return _score(m, np.stack([pos[a] - ref[a] for a in ("x", "y", "z")], axis=1))


def _score(m: Metrics, e: np.ndarray) -> Score:
    a = np.abs(e)
    crashed = not np.all(np.isfinite(a)) or float(np.max(a)) > CRASH_M
    return Score(m, float(np.mean(np.sum(a, axis=1))) if not crashed else inf, crashed)


def score_run(run: Run) -> Score:
    """A simulate Run, measured."""
    from quadlink.output import metrics_of

    e = np.stack([run[a] - run[f"{a}_d"] for a in ("x", "y", "z")], axis=1)
    return _score(metrics_of(run), e)


def score(cfg: ControllerSettings, law: str, case: Case, G: np.ndarray) -> list[Score]:
    """One Score per row of G (the law's gains, batch.gains_row), each vehicle flying case
    with cfg."""
    c = _case_cfg(cfg, case)
    traj, _, t_end = c.scenario(case.scenario)
    window = _window(c, case.disturbance, t_end)
    out: list[Score] = []
    dt_us = c.sim.control_dt_us
    for i0 in range(0, G.shape[0], CHUNK):
        rows = G[i0 : i0 + CHUNK]
        if case.disturbance == SWEEP:
            from quadlink.sweep import fleet_of

            one, refs = fleet_of(c, law, case.scenario, c.sweep, SWEEP_ROOT,  # type: ignore[attr-defined]
                                 [case.seed])  # fmt: skip
            fleet = batch.repeated(one, rows.shape[0])  # its gusts drawn once
        else:
            fleet, refs = batch.configured(c, case.scenario, law, case.disturbance,
                                           n=rows.shape[0])  # fmt: skip
        fleet = fleet._replace(G=rows)
        _, log = batch.run(fleet, refs, c.rotor, dt_us, c.sim.physics_dt_us, c.sim.substeps,
                           logged=True)  # fmt: skip
        assert log is not None
        out += [measured(log[i], refs, dt_us, traj.jumps, window)
                for i in range(rows.shape[0])]  # fmt: skip
    return out


def _window(cfg: ControllerSettings, kind: str, t_end: float) -> tuple[float, float] | None:
    """Run.t_disturbance as simulate sets it."""
    if kind in ("table3", SWEEP):
        return (cfg.disturbance.t_on, cfg.disturbance.t_off)
    return None if kind == "none" else (0.0, t_end)


def score_configs(cfgs: Sequence[ControllerSettings], law: str, case: Case,
                  plugin: object = None) -> list[Score]:  # fmt: skip
    """One Score per configuration, each flown by quadlink.simulate (a plug-in law's path)."""
    return [score_run(fly(c, case, law, plugin)) for c in cfgs]


def fly(cfg: ControllerSettings, case: Case, law: str, plugin: object = None) -> Run:
    """case flown by quadlink.simulate."""
    if case.disturbance == SWEEP:
        from quadlink.sweep import replay

        c, d, noise = replay(cfg, cfg.sweep, SWEEP_ROOT, case.seed)  # type: ignore[attr-defined]
        return simulate(c, case.scenario, law, "table3", d=d, noise=noise, plugin=plugin)
    return simulate(_case_cfg(cfg, case), case.scenario, law, case.disturbance,  # type: ignore[arg-type]
                    plugin=plugin)  # fmt: skip


def _miss(value: float, target: float) -> float:
    """The relative miss of value over target (0 when met); NaN (not measured) is met, inf
    (not settled) is a miss of 10."""
    if isnan(value):
        return 0.0
    if not isfinite(value):
        return 10.0
    return max(0.0, value / target - 1.0)


def misses(s: Score, case: Case, t: Targets = Targets()) -> dict[str, float]:
    """The relative miss of each target that applies to case (0: met). A sweep vehicle's one
    target is to hold its point or path, as quadlink sweep counts success: its sensor noise
    and weaker rotors are not the conditions the paper's numbers are claimed under."""
    m, ax = s.metrics, s.metrics.axes
    if case.disturbance == SWEEP:
        return {"held": _miss(max(ax[a].steady_state_error for a in "xyz"), t.held_m)}
    out = {"chattering": _miss(m.chattering[0], t.chattering),
           "saturated": m.saturated_fraction * 100.0}  # fmt: skip
    if case.scenario == "fixed-point" and case.disturbance in ("none", "table3"):
        for a in ("x", "y", "z"):
            out[f"settling {a}"] = _miss(ax[a].settling_2, t.settling_s)
            out[f"overshoot {a}"] = _miss(ax[a].overshoot_pct, t.overshoot_pct)
        out["settling psi"] = _miss(ax["psi"].settling_2, t.psi_settling_s)
    if case.disturbance == "table3" and case.scenario == "fixed-point":
        worst = max(ax[a].max_disturbed_deviation for a in ("x", "y", "z"))
        out["deviation"] = _miss(worst, t.deviation_m)
    if case.scenario == "spiral" and case.disturbance in ("none", "table3"):
        target = t.spiral_rmse_m if case.disturbance == "none" else t.spiral_rmse_disturbed_m
        worst = max(ax[a].rmse_after_transient for a in ("x", "y", "z"))
        out["spiral rmse"] = _miss(worst, target)
    return out


def cost(s: Score, case: Case, t: Targets = Targets(), w: Weights = Weights()) -> float:
    """One flight's cost (module docstring)."""
    if s.crashed:
        return w.crash
    m = s.metrics
    missed = sum(misses(s, case, t).values())
    return (w.mean_error * s.mean_error + w.chattering * m.chattering[0]
            + w.saturation * m.saturated_fraction + w.miss * missed)  # fmt: skip
