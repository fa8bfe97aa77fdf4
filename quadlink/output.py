"""Writing runs: the time series (CSV), the metrics (JSON and a text table) and the figures (PNG).

I/O shell around quadlink.simulate and controller.metrics; also a flight record read back as a
run (`quadlink plot`). The figures follow the paper's: positions
against references (Figs. 4-6, 12-14, 20-22), Euler angles (Figs. 7-9, 15-17, 24-26), sliding
surfaces (Figs. 10, 18, 27), control inputs (Figs. 11, 19, 28) and the 3D path (Fig. 23), plus the
rotor speeds against their limit.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import asdict
from pathlib import Path

import numpy as np

from quadlink.bridge.record import read_frames
from quadlink.common.mavlink_codec import DEBUG_FIELDS, ql_laws_fields
from quadlink.controller.metrics import AXES, Metrics, run_metrics
from quadlink.controller.references import fixed_point
from quadlink.simulate import HEAD, TAIL, Run, columns

UNITS = {"x": "m", "y": "m", "z": "m", "psi": "rad"}


def metrics_of(run: Run) -> Metrics:
    """controller.metrics.run_metrics on the columns of a run."""
    sat = (run["thrust_scale"] < 1.0) | (run["rp_scale"] < 1.0) | (run["yaw_scale"] < 1.0)
    U = np.column_stack([run[f"U{i}"] for i in range(1, 5)])
    return run_metrics(
        run["t"], {a: run[a] for a in AXES}, {a: run[f"{a}_d"] for a in AXES},
        run["phi"], run["theta"], U, sat, run.dt, run.trajectory.jumps, run.t_disturbance,
    )  # fmt: skip


def fmt(v: float, spec: str = ".2f") -> str:
    """A metric for a table: "-" for not applicable (NaN), "n/s" for not settled (inf)."""
    if math.isnan(v):
        return "-"
    return "n/s" if math.isinf(v) else format(v, spec)


def metrics_table(m: Metrics) -> str:
    """The metrics as a fixed-width text table."""
    lines = [
        f"{'axis':5} {'ts 2% [s]':>10} {'ts 5% [s]':>10} {'overshoot':>10} {'ss error':>10} "
        f"{'RMSE':>9} {'RMSE>5s':>9} {'max dist':>9}"
    ]
    for a, am in m.axes.items():
        lines.append(
            f"{a:5} {fmt(am.settling_2):>10} {fmt(am.settling_5):>10} "
            f"{fmt(am.overshoot_pct, '.1f'):>8} % {am.steady_state_error:>10.4f} "
            f"{am.rmse:>9.4f} {fmt(am.rmse_after_transient, '.4f'):>9} "
            f"{fmt(am.max_disturbed_deviation, '.3f'):>9}"
        )
    lines.append(
        f"max tilt {m.max_tilt_deg:.1f} deg; saturated {m.time_saturated_s:.2f} s "
        f"({100 * m.saturated_fraction:.1f} % of the flight)"
    )
    lines.append(
        "chattering (total variation per s): "
        + ", ".join(f"U{i + 1} {v:.2f}" for i, v in enumerate(m.chattering))
    )
    lines.append(
        "effort (integral |U| dt): "
        + ", ".join(f"U{i + 1} {v:.2f}" for i, v in enumerate(m.effort))
    )
    lines.append(
        "(n/s: not settled within its segment; -: nothing to measure; settling and "
        "overshoot are measured before any disturbance acts)"
    )
    return "\n".join(lines)


def write_csv(run: Run, path: Path) -> None:
    """The run's log, one row per control period, with a header of column names."""
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(run.columns)
        w.writerows(run.log.tolist())


def write_metrics_json(m: Metrics, path: Path) -> None:
    """The metrics as JSON (NaN written as null)."""

    def clean(v: object) -> object:
        if isinstance(v, float) and math.isnan(v):
            return None
        if isinstance(v, float) and math.isinf(v):
            return "not settled"
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [clean(x) for x in v]
        return v

    path.write_text(json.dumps(clean(asdict(m)), indent=2) + "\n")


def write_figures(run: Run, out: Path, rotor_max: float | None = None) -> list[Path]:
    """The paper's figures for this run, as PNG files in `out`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = run["t"]
    title = f"{run.scenario}, {run.controller}, disturbance {run.disturbance}"
    paths = []

    def save(fig: plt.Figure, name: str) -> None:
        fig.suptitle(title)
        fig.tight_layout()
        p = out / name
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)

    def shade(ax: plt.Axes) -> None:
        if run.t_disturbance is not None and run.disturbance == "table3":
            ax.axvspan(*run.t_disturbance, color="0.9", label="disturbance")

    def tracking(names: tuple[str, ...], unit: str, name: str) -> None:
        fig, axes = plt.subplots(len(names), 1, figsize=(8, 8), sharex=True)
        for ax, a in zip(axes, names, strict=True):
            shade(ax)
            ax.plot(t, run[f"{a}_d"], "--", label=f"{a}_d")
            ax.plot(t, run[a], label=a)
            ax.set_ylabel(f"{a} [{unit}]")
            ax.legend(loc="best")
            ax.grid(True)
        axes[-1].set_xlabel("t [s]")
        save(fig, name)

    def figure(names: tuple[str, ...], unit: str, name: str) -> None:
        fig, axes = plt.subplots(len(names), 1, figsize=(8, 2.3 * len(names) + 0.5),
                                 sharex=True, squeeze=False)  # fmt: skip
        for ax, a in zip(axes[:, 0], names, strict=True):
            shade(ax)
            ax.plot(t, run[a])
            ax.set_ylabel(a + unit)
            ax.grid(True)
        axes[-1, 0].set_xlabel("t [s]")
        save(fig, name)

    tracking(("x", "y", "z"), "m", "positions.png")
    tracking(("phi", "theta", "psi"), "rad", "euler_angles.png")

    internals = run.columns[len(HEAD) : -len(TAIL)]
    if internals[:3] == ("sigma1", "sigma2", "sigma3"):  # the paper's Figs. 10-11
        figure(("sigma1", "sigma2", "sigma3"), " [m/s]", "sliding_surfaces.png")
    elif internals:
        figure(internals[:6], "", "internals.png")

    fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    units = ("N", "N", "N", "N m")
    for ax, i in zip(axes, (1, 2, 3, 4), strict=True):
        shade(ax)
        ax.plot(t, run[f"U{i}_cmd"], color="0.6", lw=0.8, label="asked")
        ax.plot(t, run[f"U{i}"], label="delivered")
        ax.set_ylabel(f"U{i} [{units[i - 1]}]")
        ax.grid(True)
    axes[0].legend(loc="best")
    axes[-1].set_xlabel("t [s]")
    save(fig, "control_inputs.png")

    fig, ax = plt.subplots(figsize=(8, 4))
    for i in range(1, 5):
        ax.plot(t, run[f"w{i}"], lw=0.8, label=f"w{i}")
    if rotor_max is not None:
        ax.axhline(rotor_max, color="k", ls=":", label="omega_max")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("rotor speed [rad/s]")
    ax.legend(loc="best", ncol=5)
    ax.grid(True)
    save(fig, "rotor_speeds.png")

    fig = plt.figure(figsize=(7, 6))
    ax3 = fig.add_subplot(projection="3d")
    ax3.plot(run["x_d"], run["y_d"], run["z_d"], "--", label="reference")
    ax3.plot(run["x"], run["y"], run["z"], label="flown")
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax3.legend(loc="best")
    save(fig, "path_3d.png")
    return paths


def write_run(run: Run, out: Path, rotor_max: float | None = None, figures: bool = True) -> Metrics:
    """Time series, metrics and figures of `run` into directory `out`; returns the metrics."""
    out.mkdir(parents=True, exist_ok=True)
    m = metrics_of(run)
    write_csv(run, out / "timeseries.csv")
    write_metrics_json(m, out / "metrics.json")
    (out / "metrics.txt").write_text(metrics_table(m) + "\n")
    if figures:
        write_figures(run, out, rotor_max)
    return m


def run_from_record(path: Path) -> Run:
    """The flight in a record (quadlink.bridge.record) as a Run, so the in-process runner's
    figures draw it: one row per DEBUG_FLOAT_ARRAY "QL_LAWS" from the vehicle, which carries
    the rotor speeds, state and reference of one sim instant (its time_usec; t = 0 at the
    first), with the law's internals by the names of the NAMED_VALUE_FLOATs of that instant (a
    record without them: QL_LAWS's first five slots, the hybrid laws'). Columns a record does
    not carry are NaN."""
    found, named, names = [], {}, {}
    for _, _, m in read_frames(path, lambda t: t.endswith("/vehicle/rx")):
        kind = m.get_type()
        if kind == "NAMED_VALUE_FLOAT":
            named[m.name] = (m.time_boot_ms, m.value)
            names.setdefault(m.name, None)
        elif kind == "DEBUG_FLOAT_ARRAY" and m.name == "QL_LAWS":
            found.append((m.time_usec * 1e-6, ql_laws_fields(m.data, m.time_usec, named)))
    if not found:
        raise ValueError(f"{path}: no QL_LAWS frames from the vehicle")
    cols = columns(tuple(names) or DEBUG_FIELDS[:5])
    rows = []
    for t, laws in found:
        row = dict.fromkeys(cols, float("nan"))
        row.update({k: v for k, v in laws.items() if k in row and not k.startswith("U")})
        for i in range(1, 5):
            row[f"U{i}"] = row[f"U{i}_cmd"] = laws[f"U{i}"]
        row["t"] = t
        rows.append([row[c] for c in cols])
    log_ = np.array(rows)
    log_[:, 0] -= log_[0, 0]
    dt = float(np.median(np.diff(log_[:, 0]))) if len(rows) > 1 else 0.0
    return Run("record", "from the vehicle", "unknown", fixed_point(0, 0, 0, 0), dt, log_, None,
               cols)  # fmt: skip
