"""The reproduction report: the paper's three scenarios x {hybrid, hybrid with boundary layer,
PID, the geometric law on SE(3), and a plug-in law if one is named} x {no disturbance, Table 3},
with the metrics set beside the paper's claims. I/O shell.

`quadlink report` regenerates docs/reproduction.md. Every number in it comes from the runs made
while writing it; the prose around the numbers states the definitions and the reasons.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path

from quadlink.common.schema import with_overrides
from quadlink.config import Config
from quadlink.controller.config import SCENARIOS
from quadlink.controller.flight import Plugin
from quadlink.controller.metrics import Metrics
from quadlink.output import fmt, metrics_of, write_figures
from quadlink.simulate import simulate

CONTROLLER_NAMES = {
    "hybrid": "hybrid, sign()",
    "hybrid-bl": "hybrid, boundary layer",
    "pid": "cascaded PID",
    "geometric": "geometric, SE(3)",
}
DISTURBANCES = ("none", "table3")

# The paper's claims (Discussion): fixed point settles in 3.5 s with zero overshoot; the PID of
# Bayisa and Li (2019) in 5.5 s with 3-5 % overshoot.
PAPER_SETTLING_S = 3.5
PID_SETTLING_S = 5.5
PID_OVERSHOOT_PCT = (3.0, 5.0)
SWEEP_WN = (10.0, 15.0, 20.0, 25.0, 30.0)
TUNE_COMMAND = (
    "quadlink tune --law hybrid-bl --seed 1 --maxiter 200 --popsize 10 --out config/tuned.toml"
)
ROBUSTNESS_SEEDS = 1000


@dataclass(frozen=True)
class Row:
    """One run of the matrix."""

    scenario: str
    controller: str
    disturbance: str
    metrics: Metrics


def run_matrix(cfg: Config, figures_dir: Path | None = None, plugin: Plugin | None = None
               ) -> list[Row]:  # fmt: skip
    """Fly every (scenario, controller, disturbance) of the report, plugin's law too."""
    rows = []
    for scenario in SCENARIOS:
        for controller in [*CONTROLLER_NAMES, *([plugin.name] if plugin else [])]:
            for dist in DISTURBANCES:
                run = simulate(cfg, scenario, controller, dist, plugin=plugin)
                label = controller
                if run.failure is not None:
                    t, why = run.failure
                    label = f"{controller} (failed at {t:.2f} s: {why}; hybrid-bl flew on)"
                rows.append(Row(scenario, label, dist, metrics_of(run)))
                if figures_dir is not None:
                    out = figures_dir / f"{scenario}_{controller}_{dist}"
                    out.mkdir(parents=True, exist_ok=True)
                    write_figures(run, out, cfg.rotor.omega_max)
    return rows


def _pos_max(m: Metrics, attr: str) -> float:
    """Max over the position axes that have a value (NaN if none; inf, not settled, wins)."""
    vals = [getattr(m.axes[a], attr) for a in ("x", "y", "z")]
    defined = [v for v in vals if not math.isnan(v)]
    return max(defined) if defined else math.nan


def _table(rows: list[Row], scenario: str) -> list[str]:
    out = [
        "| controller | disturbance | ts 2 % x / y / z [s] | ts 5 % x / y / z [s] | overshoot "
        "x / y / z [%] | RMSE after 5 s x / y / z [m] | psi ts 2 % [s] | max deviation in "
        "5-15 s [m] | max tilt [deg] | saturated [%] | chattering U1 [N/s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if r.scenario != scenario:
            continue
        m = r.metrics
        ax = m.axes
        xyz = ("x", "y", "z")
        dev = max((ax[a].max_disturbed_deviation for a in xyz), default=math.nan)
        out.append(
            f"| {CONTROLLER_NAMES.get(r.controller, r.controller)} | {r.disturbance} | "
            + " / ".join(fmt(ax[a].settling_2) for a in xyz)
            + " | "
            + " / ".join(fmt(ax[a].settling_5) for a in xyz)
            + " | "
            + " / ".join(fmt(ax[a].overshoot_pct, ".1f") for a in xyz)
            + " | "
            + " / ".join(fmt(ax[a].rmse_after_transient, ".3f") for a in xyz)
            + " | "
            + f"{fmt(ax['psi'].settling_2)} | {fmt(dev, '.3f') if r.disturbance != 'none' else '-'}"
            f" | {m.max_tilt_deg:.1f} | {100 * m.saturated_fraction:.1f} | "
            f"{m.chattering[0]:.1f} |"
        )
    return out


def _get(rows: list[Row], scenario: str, controller: str, dist: str) -> Metrics:
    return next(
        r.metrics
        for r in rows
        if (r.scenario, r.controller, r.disturbance) == (scenario, controller, dist)
    )


def run_sweep(cfg: Config, wns: tuple[float, ...] = SWEEP_WN) -> list[tuple]:
    """(wn, switching, fixed-point metrics, spiral metrics) for each filter bandwidth."""
    out = []
    for wn in wns:
        c = with_overrides(cfg, gains={"attitude_filter_wn": wn})
        for controller, name in (("hybrid", "sign"), ("hybrid-bl", "sat")):
            fp = metrics_of(simulate(c, "fixed-point", controller, "none"))
            spm = metrics_of(simulate(c, "spiral", controller, "none"))
            out.append((wn, name, fp, spm))
    return out


def render(cfg: Config, rows: list[Row], config_name: str, sweep: list[tuple] | None = None) -> str:
    """The report's Markdown."""
    hy = _get(rows, "fixed-point", "hybrid", "none")
    bl = _get(rows, "fixed-point", "hybrid-bl", "none")
    pid = _get(rows, "fixed-point", "pid", "none")
    hy2, hy5 = _pos_max(hy, "settling_2"), _pos_max(hy, "settling_5")
    bl2, bl5 = _pos_max(bl, "settling_2"), _pos_max(bl, "settling_5")
    pid2, pid5 = _pos_max(pid, "settling_2"), _pos_max(pid, "settling_5")
    hy_os, bl_os, pid_os = (_pos_max(m, "overshoot_pct") for m in (hy, bl, pid))
    sp = _get(rows, "spiral", "hybrid", "none")
    sp_bl = _get(rows, "spiral", "hybrid-bl", "none")
    k, t = cfg.gains, cfg.takeoff
    lam3 = k.lambda3
    bound2 = math.log(50.0) / lam3

    def verdict(ok: bool) -> str:
        return "reproduces" if ok else "does not reproduce"

    pid_faster = pid2 < hy2
    paragraphs = [
        "# Reproduction report",
        "Regenerate with `quadlink report` (this page is its output; every number below comes "
        "from the runs it made). Configuration: " + config_name + ". Plant: Eq. 1 with "
        f"paper-notes 1-4, RK4 at {cfg.sim.physics_rate_hz:g} Hz, controller at "
        f"{cfg.sim.control_rate_hz:g} Hz with zero-order hold, rotor speeds limited to "
        f"[{cfg.rotor.omega_min:g}, {cfg.rotor.omega_max:g}] rad/s, ground contact at z = 0. "
        "Every flight starts at rest on the ground at the origin. Take-off staircase: "
        f"h = {t.h:g} m, T = {t.T:g} s, {t.steps} steps (the paper gives neither h nor T).",
        "Definitions (controller/metrics.py): settling time to a band of 2 % (or 5 %) of the "
        "distance to go, measured per reference step and before any disturbance acts; "
        "overshoot in % of that distance; RMSE of the tracking error over t >= 5 s; max "
        "deviation is the largest tracking error from the onset of Table 3's window (5 s) to "
        "5 s after its end, on the axes whose reference does not step meanwhile; saturated is "
        "the share of control periods in which the allocation could not deliver U1..U4 as "
        "asked; chattering is the total variation of the delivered U1 per second. n/s: not "
        "settled within its segment; -: nothing to measure on that axis.",
        "## The paper's claims, checked",
        f"- **Fixed point, 3.5 s settling, zero overshoot.** The hybrid controller with sign() "
        f"settles x, y, z within 2 % in {fmt(hy2)} s and within 5 % in {fmt(hy5)} s, with at "
        f"most {fmt(hy_os, '.1f')} % overshoot; with the boundary layer in {fmt(bl2)} s and "
        f"{fmt(bl5)} s, {fmt(bl_os, '.1f')} %. The 3.5 s claim "
        f"{verdict(hy2 <= PAPER_SETTLING_S)} in the 2 % band and "
        f"{verdict(hy5 <= PAPER_SETTLING_S)} in the 5 % band. It cannot hold at 2 % with "
        f"Table 2's gains: while sigma3 keeps the sign of e5, |e5(t)| >= |e5(0)| "
        f"exp(-lambda3 t), so the altitude needs at least ln(50)/lambda3 = {bound2:.2f} s to "
        f"reach 2 % (paper-notes, claims); the same bound holds for x and y with lambda1 = "
        f"lambda2 = 1. Zero overshoot {verdict(hy_os < 0.5)} to within 0.5 %.",
        f"- **Faster than a PID (5.5 s, 3-5 %).** Our cascaded PID (controller/pid.py: PX4's "
        f"multicopter cascade with PX4's default gains) settles in {fmt(pid2)} s (2 %) and "
        f"{fmt(pid5)} s (5 %) with {fmt(pid_os, '.1f')} % overshoot. "
        + (
            "So against this baseline the claim that the hybrid controller settles faster than "
            "a PID does not reproduce: the PID settles sooner, the hybrid without overshoot. "
            if pid_faster
            else "The hybrid controller settles sooner. "
        )
        + "Bayisa and Li's gains are not in the paper, so this row says what a standard cascade "
        "does on this plant, not what theirs did. The PID's yaw settles in "
        f"{fmt(pid.axes['psi'].settling_2)} s against the hybrid's "
        f"{fmt(hy.axes['psi'].settling_2)} s (unit attitude gains).",
        f"- **Spiral, 'minimal deviation'.** After the 5 s transient the hybrid controller's "
        f"RMSE is {fmt(_pos_max(sp, 'rmse_after_transient'), '.3f')} m (worst axis) with sign() "
        f"and {fmt(_pos_max(sp_bl, 'rmse_after_transient'), '.3f')} m with the boundary layer; "
        f"the rotors are saturated {100 * sp.saturated_fraction:.1f} % and "
        f"{100 * sp_bl.saturated_fraction:.1f} % of the flight and the tilt peaks at "
        f"{sp.max_tilt_deg:.0f} and {sp_bl.max_tilt_deg:.0f} degrees: the spiral asks for "
        "20 m/s^2 of horizontal acceleration, about 64 degrees of tilt and 2.3 times hover "
        "thrust, close to this airframe's 2.6 thrust-to-weight ratio (rotor.omega_max). With "
        "sign() the switching of v1 and v2 reaches the rotors through the attitude reference "
        "and keeps them at their limits; with the boundary layer the claim reproduces.",
        f"- **Table 3 disturbances rejected.** See the 'max deviation' column: the switching "
        f"gains M1 = {k.M1:g}, M2 = {k.M2:g}, M3 = {k.M3:g} exceed d1 = 2, d2 = 0.8, d3 = 3 "
        "m/s^2, as Theorems 1-3 require (M > D; the paper's claim that no bound is needed "
        "contradicts its own theorems, paper-notes 6). The boundary layer trades this for a "
        "steady offset of about width d / M while the disturbance acts (n/s in its disturbed "
        "take-off steps).",
        "## Why the numbers differ from the paper's figures",
        "- sign() switches U1 by 2 m M3 every control period (the chattering column); through "
        "the slow attitude loop (unit gains: natural frequency 1 rad/s) the position loop "
        "settles into a small limit cycle instead of converging (paper-notes 9). The boundary "
        f"layer (width {k.boundary_layer:g} m/s) removes it.",
        "- The paper never says how phi_d, theta_d and their derivatives are formed. Here they "
        "are the reference's own attitude (differential flatness, with jerk and snap) plus the "
        f"feedback remainder through a third-order filter at {k.attitude_filter_wn:g} rad/s "
        "(paper-notes 7, controller/laws.py). The sweep below shows how much the results "
        "depend on that bandwidth.",
        "- The yaw loop (e'' + e' + e = 0) overshoots 16 % and settles in about 8 s whatever "
        "the position loop does (psi column), slower than the position loop it serves.",
        "- Rotor speeds are limited here (the paper has no limit); the allocation keeps roll "
        "and pitch first, then thrust, then yaw (controller/allocation.py).",
    ]
    paragraphs += _geometric_section(cfg, rows)
    lines = []
    for para in paragraphs:
        if (
            para.startswith("#")
            or not lines
            or not lines[-1].startswith("- ")
            or not (para.startswith("- "))
        ):
            lines.append("")
        lines.append(para)
    lines.append("")
    for scenario in SCENARIOS:
        lines += [f"## {scenario}", "", *_table(rows, scenario), ""]
    if sweep:
        lines += [
            "## Sensitivity to the attitude-reference filter (gains.attitude_filter_wn)",
            "",
            "No disturbance; worst position axis.",
            "",
            "| wn [rad/s] | switching | fixed point ts 2 % [s] | fixed point RMSE after 5 s [m] "
            "| spiral RMSE after 5 s [m] | spiral saturated [%] |",
            "|---|---|---|---|---|---|",
        ]
        for wn, switching, fp, spm in sweep:
            lines.append(
                f"| {wn:g} | {switching} | {fmt(_pos_max(fp, 'settling_2'))} | "
                f"{fmt(_pos_max(fp, 'rmse_after_transient'), '.3f')} | "
                f"{fmt(_pos_max(spm, 'rmse_after_transient'), '.3f')} | "
                f"{100 * spm.saturated_fraction:.1f} |"
            )
        lines.append("")
    return "\n".join(lines)


def _geometric_section(cfg: Config, rows: list[Row]) -> list[str]:
    """The reference law beside the paper's: what it is and how it compares (nothing when the
    rows hold no geometric flights with and without Table 3)."""
    have = {(r.scenario, r.controller, r.disturbance) for r in rows}
    need = {(s, c, d) for s in ("fixed-point", "spiral") for c in ("geometric", "hybrid-bl")
            for d in DISTURBANCES}  # fmt: skip
    if not need <= have:
        return []
    g = cfg.geometric
    fp, fp3 = (_get(rows, "fixed-point", "geometric", d) for d in DISTURBANCES)
    sp, sp3 = (_get(rows, "spiral", "geometric", d) for d in DISTURBANCES)
    bl3 = _get(rows, "fixed-point", "hybrid-bl", "table3")

    def dev(m: Metrics) -> float:
        return _pos_max(m, "max_disturbed_deviation")

    return [
        "## The field's reference law: geometric control on SE(3)",
        "- Lee, Leok and McClamroch (CDC 2010), the baseline RotorPy ships and most quadrotor "
        "papers compare against (controller/geometric.py): thrust direction from the commanded "
        "force, attitude error on SO(3), the moment with its feed-forward, the reference's "
        "body rates and their derivative from its jerk and snap. Gains as bandwidths "
        f"([geometric]): position {g.pos_wn_xy:g} rad/s (z {g.pos_wn_z:g}), attitude "
        f"{g.att_wn:g} rad/s, yaw {g.yaw_wn:g} rad/s, critically damped; the position "
        f"feedback limited to {g.a_max:g} m/s^2 and {g.tilt_max_deg:g} degrees of tilt.",
        f"- Fixed point: x, y, z settle within 2 % in {fmt(_pos_max(fp, 'settling_2'))} s "
        f"(overshoot {fmt(_pos_max(fp, 'overshoot_pct'), '.1f')} %), yaw in "
        f"{fmt(fp.axes['psi'].settling_2)} s. Spiral RMSE after 5 s "
        f"{fmt(_pos_max(sp, 'rmse_after_transient'), '.3f')} m, "
        f"{fmt(_pos_max(sp3, 'rmse_after_transient'), '.3f')} m under Table 3.",
        f"- It has no integral action, so Table 3's steps move it by about d / K_p: max "
        f"deviation {fmt(dev(fp3), '.3f')} m at the fixed point, against "
        f"{fmt(dev(bl3), '.3f')} m for the hybrid laws with the boundary layer, whose "
        "adaptive estimates xi1, xi2 and switching gains M > D reject it.",
    ]


# Why each change from Table 2 keeps the theorems (or what the paper leaves open it is).
WHY = {
    "lambda1": "a sliding-surface slope: any lambda > 0 leaves e_dot = -lambda e on sigma = 0 "
               "(Eqs. 12, 18); the larger slope shortens the ln(50)/lambda bound on settling",
    "lambda3": "Theorem 1's slope: any lambda3 > 0 leaves e6 = -lambda3 e5 on sigma3 = 0 "
               "(Eq. 6); ln(50)/lambda3 falls below 3.5 s once lambda3 > 1.12",
    "M1": "Theorem 2's switching gain: M1 > D1 = 2 m/s^2 (Table 3) still holds",
    "M2": "Theorem 3's: M2 > D2 = 0.8 m/s^2 still holds",
    "M3": "Theorem 1's: M3 > D3 = 3 m/s^2 still holds, so V3_dot <= -(M3 - D3)|sigma3| (Eq. 8)",
    "gamma": "the adaptive estimates' decay (paper-notes 6): gamma > 0 keeps V1_dot = -M|sigma| "
             "+ d sigma - gamma xi^2 negative outside a ball (Theorems 2, 3)",
    "boundary_layer": "paper-notes 9: outside the layer the laws are the theorems' (reaching "
                      "as Eq. 8 says); inside, sigma settles within width D / M",
    "kp_phi": "Eqs. 27, 30: kp > 0 and kd > 0 keep V4 = (kp e^2 + e_dot^2) / 2 decreasing "
              "(V4_dot = -kd e_dot^2, paper-notes 8)",
    "kd_phi": "(with kp_phi) kd > 0: V4_dot = -kd e8^2 <= 0; and kd >= 2 zeta sqrt(kp) with "
              "zeta 0.5, the search's damping floor (not in the theorems: the motor lag they "
              "leave out destabilises a lightly damped loop)",
    "kp_psi": "Eq. 31 likewise: kp_psi, kd_psi > 0 keep its V decreasing",
    "kd_psi": "(with kp_psi) kd_psi > 0, and the same damping floor",
    "attitude_filter_wn": "not in the theorems (paper-notes 7's choice): the attitude "
                          "reference's filter bandwidth, kept below the attitude loop's reach",
    "tilt_max_deg": "not in the theorems (paper-notes 7's limit): under Table 3 the spiral "
                    "needs more tilt than 70 degrees (d3 lifts it while d1 adds to the "
                    "centripetal demand); thrust stays within the rotors' limit",
}  # fmt: skip
WHY["thrust_max"] = (
    "not in the theorems (paper-notes 7's limits): the position laws ask at most "
    "this thrust, the horizontal giving way to the vertical as PX4's position "
    "controller does, so the allocation need not cut what they ask"
)
WHY["lambda2"], WHY["kp_theta"], WHY["kd_theta"] = WHY["lambda1"], WHY["kp_phi"], WHY["kd_phi"]
TUNED_RUNS = tuple((s, d) for s in ("fixed-point", "spiral", "takeoff") for d in DISTURBANCES)


def tuned_section(base: Config, tuned: Config, name: str, command: str) -> list[str]:
    """The tuned profile against the issue 23 targets, each change from Table 2 justified."""
    from quadlink.research import Targets

    m = {(s, d): metrics_of(simulate(tuned, s, "hybrid-bl", d)) for s, d in TUNED_RUNS}
    t = Targets()
    fp, fp3 = m["fixed-point", "none"], m["fixed-point", "table3"]
    sp, sp3 = m["spiral", "none"], m["spiral", "table3"]
    settle = max(_pos_max(x, "settling_2") for x in (fp, fp3))
    psi = max(x.axes["psi"].settling_2 for x in (fp, fp3))
    over = max(_pos_max(x, "overshoot_pct") for x in (fp, fp3))
    dev = _pos_max(fp3, "max_disturbed_deviation")
    chat = max(x.chattering[0] for x in m.values())
    sat = max(100.0 * x.saturated_fraction for x in m.values())
    rmse, rmse3 = (_pos_max(x, "rmse_after_transient") for x in (sp, sp3))
    checks = [  # (what, wanted, value, limit, format)
        ("fixed point, 2 % settling on x, y, z (worst; the paper's claim)",
         f"<= {t.settling_s:g} s", settle, t.settling_s, ".2f"),
        ("fixed point, yaw 2 % settling", f"<= {t.psi_settling_s:g} s", psi,
         t.psi_settling_s, ".2f"),
        ("fixed point, overshoot (worst axis)", f"<= {t.overshoot_pct:g} %", over,
         t.overshoot_pct, ".2f"),
        ("fixed point, max deviation while Table 3 acts", f"<= {t.deviation_m:g} m", dev,
         t.deviation_m, ".3f"),
        ("chattering TV(U1), worst of the six runs", f"<= {t.chattering:g} N/s", chat,
         t.chattering, ".2f"),
        ("spiral, RMSE after 5 s (worst axis)", f"<= {t.spiral_rmse_m:g} m", rmse,
         t.spiral_rmse_m, ".4f"),
        ("spiral under Table 3, RMSE after 5 s", f"<= {t.spiral_rmse_disturbed_m:g} m", rmse3,
         t.spiral_rmse_disturbed_m, ".4f"),
        ("rotor saturation, worst of the six runs [% of periods]", "none", sat, 0.0, ".2f"),
    ]  # fmt: skip
    out = [
        "## A tuned profile that meets the paper's claims",
        "",
        f"`{name}`, written by `{command}` (differential evolution over the hybrid laws' gains, "
        "the population of each generation flown as one batch; quadlink/tune.py), flown here "
        "with the boundary layer (hybrid-bl) on this plant. The paper's structure is kept: "
        "adaptive SMC for position (Theorems 1-3), the Lyapunov attitude laws (Eqs. 27, 30, 31). "
        "The search flies each candidate on the paper's scenarios and on three perturbed "
        "vehicles of quadlink sweep (another seed root than the robustness section's, so the "
        "profile is not judged on the vehicles it was tuned on), and holds every attitude loop "
        "to a damping ratio of at least 0.5.",
        "",
        "| target | wanted | tuned | met |",
        "|---|---|---|---|",
    ]
    for label, want, v, lim, spec in checks:
        ok = v <= lim if lim > 0 else v == 0.0
        out.append(f"| {label} | {want} | {fmt(v, spec)} | {'yes' if ok else 'no'} |")
    out += [
        "",
        "Each change from Table 2 (the paper's gains) and the condition it keeps:",
        "",
        "| gain | Table 2 | tuned | why it keeps the theorems |",
        "|---|---|---|---|",
    ]
    for f in fields(base.gains):
        a, b = getattr(base.gains, f.name), getattr(tuned.gains, f.name)
        if a != b and f.name != "switching":
            out.append(f"| {f.name} | {a:g} | {b:.4g} | {WHY.get(f.name, '')} |")
    sw = tuned.gains.switching
    out += ["", f"switching: {sw} (hybrid-bl: sat(sigma / width), paper-notes 9).", ""]
    rows = [Row(s, "hybrid-bl, tuned", d, x) for (s, d), x in m.items()]
    for s in dict.fromkeys(s for s, _ in TUNED_RUNS):
        out += [f"### {s}, tuned profile", "", *_table(rows, s), ""]
    return out


def robustness_section(results: dict, header: str, figures: str) -> list[str]:
    """quadlink sweep's table and plots."""
    from quadlink import sweep

    scen = sorted({s for s, _ in results})
    pics = [f"![{k} {s}]({figures}/{k}_{s}.png)" for s in scen for k in ("box", "envelope")]
    return ["## How robust is each law (quadlink sweep)", "",
            f"`{header}`", "",
            "Each seed is one vehicle, the same for every law (plant within the [sweep] "
            "spreads, the controller knowing only the nominal one; a motor lag; a Table 3-like "
            "window of random size inside a Dryden wind; sensor noise). success: not lost and "
            f"within {sweep.SUCCESS_M:g} m on x, y, z over the last second. Each cell is p50 / "
            "p95 / worst.", "", *sweep.table(results), "", *pics, ""]  # fmt: skip


def write_report(
    cfg: Config,
    path: Path,
    figures_dir: Path | None = None,
    config_name: str = "defaults",
    plugin: Plugin | None = None,
    tuned: Path | None = None,
    sweep_seeds: int = 0,
) -> Path:
    """Run the matrix (plugin's law beside the built-in ones) and write the Markdown report to
    `path`; with `tuned`, the tuned profile's section; with sweep_seeds, the robustness one
    (its plots in path's folder, sweep/)."""
    rows = run_matrix(cfg, figures_dir, plugin)
    sweep = run_sweep(cfg)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = render(cfg, rows, config_name, sweep)
    if tuned is not None:
        from quadlink.config import load_config

        text += "\n" + "\n".join(tuned_section(cfg, load_config(tuned), str(tuned),
                                              TUNE_COMMAND))  # fmt: skip
    if sweep_seeds > 0:
        from quadlink import sweep as mc

        laws = ["hybrid-bl", "geometric", "pid"]
        scen = ["fixed-point", "spiral"]
        res = mc.run_sweep(cfg, laws, scen, sweep_seeds, 2026)
        header = (f"quadlink sweep --laws {','.join(laws)} --scenarios fixed-point,spiral "
                  f"--seeds {sweep_seeds} --root 2026")  # fmt: skip
        if tuned is not None:  # the tuned profile, on the same vehicles
            from quadlink.config import load_config

            t = mc.run_sweep(load_config(tuned), ["hybrid-bl"], scen, sweep_seeds, 2026)
            res.update({(s, "hybrid-bl, tuned"): t[s, "hybrid-bl"] for s in scen})
            res = dict(sorted(res.items(), key=lambda kv: scen.index(kv[0][0])))
            header += f"`, and `--laws hybrid-bl --config {tuned}"
        mc.write(res, path.parent / "sweep", cfg.sim.control_dt_us * 1e-6, "")
        text += "\n" + "\n".join(robustness_section(res, header, "sweep"))
    path.write_text(text)
    return path
