"""The reproduction report regenerates, and says what the runs measured: every number in its
tables and in its claims is what the flight it names did, measured here on that flight's
trajectory by the definitions the report states (settling to a band of the distance to go, per
reference step and before a disturbance acts; overshoot past the reference; RMSE after 5 s;
the largest tracking error from the window's onset to 5 s after its end)."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from quadlink.common.schema import with_overrides
from quadlink.config import Config
from quadlink.output import metrics_of
from quadlink.report import Row, render, write_report
from quadlink.simulate import Run, simulate

XYZ = ("x", "y", "z")
NAMES = {"hybrid, sign()": "hybrid", "hybrid, boundary layer": "hybrid-bl", "cascaded PID": "pid",
         "geometric, SE(3)": "geometric"}  # fmt: skip
ROW = re.compile(r"\| (hybrid, sign\(\)|hybrid, boundary layer|cascaded PID|geometric, SE\(3\)) "
                 r"\| (none|table3) \| (.*) \|")  # fmt: skip
SWEEP_ROW = re.compile(r"\| (\d+) \| (sign|sat) \| (.*) \|")
TRANSIENT_S = 5.0  # "RMSE of the tracking error over t >= 5 s"


def matrix(text: str) -> dict[tuple[str, str, str], list[str]]:
    """The cells after controller and disturbance of every row, by (scenario, law, disturbance)."""
    rows, scenario = {}, ""
    for ln in text.splitlines():
        if ln.startswith("## "):
            scenario = ln[3:]
        elif m := ROW.fullmatch(ln):
            rows[scenario, NAMES[m[1]], m[2]] = m[3].split(" | ")
    return rows


def agrees(cell: str, value: float, decimals: int) -> bool:
    """A reported cell is the value rounded as printed; "-" is NaN, "n/s" is +inf."""
    if math.isnan(value):
        return cell == "-"
    if math.isinf(value):
        return cell == "n/s"
    return cell not in ("-", "n/s") and abs(float(cell) - value) <= 0.5 * 10**-decimals + 1e-9


def worst(values) -> float:
    """The worst of the defined values (inf, not settled, wins); NaN if none is defined."""
    defined = [v for v in values if not math.isnan(v)]
    return max(defined) if defined else math.nan


class Flown:
    """What one flight did, measured on its logged trajectory."""

    def __init__(self, run: Run) -> None:
        self.run = run
        t = self.t = run["t"]
        self.e = {a: run[a] - run[f"{a}_d"] for a in (*XYZ, "psi")}
        self.e["psi"] = np.arctan2(np.sin(self.e["psi"]), np.cos(self.e["psi"]))
        # Segments: from t = 0 and from every reference step to the next, cut where the
        # disturbance starts (a segment starting inside its window is measured whole).
        starts = sorted({0.0, *(j for j in run.trajectory.jumps if 0.0 < j < t[-1])})
        onset = run.t_disturbance[0] if run.t_disturbance else math.inf
        self.segments = []
        for t0, t1 in zip(starts, [*starts[1:], math.inf], strict=True):
            t1 = onset if t0 < onset < t1 else t1
            self.segments.append(np.flatnonzero((t >= t0 - 1e-9) & (t < t1 - 1e-9)))

    def steps(self, axis: str):
        """(indices, distance to go) of the segments in which this axis' reference stepped."""
        r, e = self.run[f"{axis}_d"], self.e[axis]
        for i in self.segments:
            S = abs(e[i[0]])
            if S >= 1e-6 and (i[0] == 0 or r[i[0]] != r[i[0] - 1]):
                yield i, S

    def settling(self, axis: str, band: float) -> float:
        """Worst over the steps: the time after which |e| stays within band * S to the
        segment's end (inf if outside at its end); NaN with no step to measure."""
        out = []
        for i, S in self.steps(axis):
            outside = i[np.abs(self.e[axis][i]) > band * S]
            if outside.size == 0:
                out.append(0.0)
            elif outside[-1] == i[-1]:
                out.append(math.inf)
            else:
                out.append(self.t[outside[-1] + 1] - self.t[i[0]])
        return worst(out)

    def overshoot(self, axis: str) -> float:
        """Worst over the steps: the largest excursion past the reference in the direction
        of travel, in % of S."""
        e = self.e[axis]
        past = (max(0.0, np.max(-e[i] * np.sign(e[i[0]]))) / S for i, S in self.steps(axis))
        return worst(100.0 * p for p in past)

    def rmse(self, axis: str) -> float:
        return float(np.sqrt(np.mean(self.e[axis][self.t >= TRANSIENT_S] ** 2)))

    def deviation(self) -> float:
        """Largest |e| from the window's onset to 5 s after its end, over the position axes
        whose reference does not step meanwhile; NaN without a disturbance."""
        if self.run.t_disturbance is None:
            return math.nan
        t0, t1 = self.run.t_disturbance[0], self.run.t_disturbance[1] + 5.0
        inside = (self.t >= t0) & (self.t <= t1)
        at = np.searchsorted(self.t, [j for j in self.run.trajectory.jumps if t0 < j <= t1])
        devs = []
        for a in XYZ:
            r = self.run[f"{a}_d"]
            stepped = any(r[i] != r[i - 1] for i in at if 0 < i < len(r))
            devs.append(math.nan if stepped else float(np.max(np.abs(self.e[a][inside]))))
        return worst(devs)

    def tilt_deg(self) -> float:
        c = np.cos(self.run["phi"]) * np.cos(self.run["theta"])
        return float(np.degrees(np.max(np.arccos(np.clip(c, -1.0, 1.0)))))

    def saturated_pct(self) -> float:
        """Share of the periods in which a rotor limit cut what was asked (a scale below 1)."""
        cut = np.column_stack([self.run[f"{s}_scale"] for s in ("thrust", "rp", "yaw")]) < 1.0
        return 100.0 * float(np.mean(np.any(cut, axis=1)))

    def chattering(self) -> float:
        """Total variation of the delivered U1 per second of flight [N/s]."""
        return float(np.sum(np.abs(np.diff(self.run["U1"]))) / (len(self.t) * self.run.dt))


def check_row(cells: list[str], f: Flown) -> None:
    """Every cell of a matrix row against the flight it names."""
    assert len(cells) == 9, cells
    ts2, ts5, over, rmse = (c.split(" / ") for c in cells[:4])
    for i, a in enumerate(XYZ):
        assert agrees(ts2[i], f.settling(a, 0.02), 2), (a, ts2[i], f.settling(a, 0.02))
        assert agrees(ts5[i], f.settling(a, 0.05), 2), (a, ts5[i], f.settling(a, 0.05))
        assert agrees(over[i], f.overshoot(a), 1), (a, over[i], f.overshoot(a))
        assert agrees(rmse[i], f.rmse(a), 3), (a, rmse[i], f.rmse(a))
        ts = f.settling(a, 0.02)
        assert math.isnan(ts) or math.isinf(ts) or 0.0 <= ts < f.t[-1]  # within the run
        assert f.settling(a, 0.05) <= f.settling(a, 0.02) or math.isnan(ts)  # wider band first
    assert agrees(cells[4], f.settling("psi", 0.02), 2), (cells[4], f.settling("psi", 0.02))
    assert agrees(cells[5], f.deviation(), 3), (cells[5], f.deviation())
    assert agrees(cells[6], f.tilt_deg(), 1), (cells[6], f.tilt_deg())
    assert agrees(cells[7], f.saturated_pct(), 1), (cells[7], f.saturated_pct())
    assert agrees(cells[8], f.chattering(), 1), (cells[8], f.chattering())


@pytest.fixture(scope="module")
def flown() -> dict[tuple[str, str], Flown]:
    cfg = Config()
    out = {(s, c, "none"): Flown(simulate(cfg, s, c, "none")) for s in ("fixed-point", "spiral")
           for c in ("hybrid", "hybrid-bl", "pid", "geometric")}  # fmt: skip
    for s in ("fixed-point", "spiral"):  # what the geometric law's section compares
        for c in ("hybrid-bl", "geometric"):
            out[s, c, "table3"] = Flown(simulate(cfg, s, c, "table3"))
    return out


@pytest.fixture(scope="module")
def report(flown) -> str:
    rows = [Row(s, c, d, metrics_of(f.run)) for (s, c, d), f in flown.items()]
    return render(Config(), rows, "defaults")


def test_the_tables_say_what_each_flight_did(flown, report):
    rows = matrix(report)
    assert set(rows) == set(flown)
    for key, f in flown.items():
        check_row(rows[key], f)
    # The fixed point's distances to go are all nonzero (to (15, 8, 5, 1) from the origin); the
    # spiral starts on its y and z references (0 at t = 0), so only x has a step to measure.
    assert "-" not in " / ".join(rows["fixed-point", "hybrid", "none"][:4]).split(" / ")
    assert rows["spiral", "hybrid-bl", "none"][0] == "5.16 / - / -"


def test_report_states_the_settling_bound_and_the_verdicts(flown, report):
    cfg = Config()
    k = cfg.gains
    bound = math.log(50.0) / k.lambda3
    assert f"ln(50)/lambda3 = {bound:.2f} s" in report and f"{bound:.2f}" == "3.91"
    fp = {c: flown["fixed-point", c, "none"] for c in ("hybrid", "hybrid-bl", "pid")}
    # The bound holds in the flights: while sigma keeps the sign of e, |e| >= |e(0)| exp(-lambda t),
    # so sign()'s x, y, z and the boundary layer's altitude reach 2 % no sooner than ln(50)/lambda.
    for a, lam in zip(XYZ, (k.lambda1, k.lambda2, k.lambda3), strict=True):
        assert fp["hybrid"].settling(a, 0.02) >= math.log(50.0) / lam
    assert fp["hybrid-bl"].settling("z", 0.02) >= bound
    ts2 = {c: worst(f.settling(a, 0.02) for a in XYZ) for c, f in fp.items()}
    ts5 = {c: worst(f.settling(a, 0.05) for a in XYZ) for c, f in fp.items()}
    over = {c: worst(f.overshoot(a) for a in XYZ) for c, f in fp.items()}

    def verdict(ok: bool) -> str:
        return "reproduces" if ok else "does not reproduce"

    m = re.search(r"sign\(\) settles x, y, z within 2 % in (\S+) s and within 5 % in (\S+) s, "
                  r"with at most (\S+) % overshoot; with the boundary layer in (\S+) s and (\S+) "
                  r"s, (\S+) %\. The 3\.5 s claim (.+) in the 2 % band and (.+) in the 5 % band\.",
                  report)  # fmt: skip
    assert m, "the fixed point's claim"
    assert agrees(m[1], ts2["hybrid"], 2) and agrees(m[2], ts5["hybrid"], 2)
    assert agrees(m[3], over["hybrid"], 1)
    assert agrees(m[4], ts2["hybrid-bl"], 2) and agrees(m[5], ts5["hybrid-bl"], 2)
    assert agrees(m[6], over["hybrid-bl"], 1)
    assert (m[7], m[8]) == (verdict(ts2["hybrid"] <= 3.5), verdict(ts5["hybrid"] <= 3.5))
    assert m[7] == "does not reproduce"  # 3.91 s > 3.5 s: it cannot, with Table 2's gains
    assert f"Zero overshoot {verdict(over['hybrid'] < 0.5)} to within 0.5 %" in report
    m = re.search(r"settles in (\S+) s \(2 %\) and (\S+) s \(5 %\) with (\S+) % overshoot", report)
    assert m and agrees(m[1], ts2["pid"], 2) and agrees(m[2], ts5["pid"], 2)
    assert agrees(m[3], over["pid"], 1)
    pid_faster = "the claim that the hybrid controller settles faster than a PID does not reproduce"
    assert (pid_faster in report) == (ts2["pid"] < ts2["hybrid"])
    m = re.search(r"The PID's yaw settles in (\S+) s against the hybrid's (\S+) s", report)
    assert m and agrees(m[1], fp["pid"].settling("psi", 0.02), 2)
    assert agrees(m[2], fp["hybrid"].settling("psi", 0.02), 2)
    sp, sp_bl = flown["spiral", "hybrid", "none"], flown["spiral", "hybrid-bl", "none"]
    m = re.search(r"RMSE is (\S+) m \(worst axis\) with sign\(\) and (\S+) m with the boundary "
                  r"layer; the rotors are saturated (\S+) % and (\S+) % of the flight and the tilt "
                  r"peaks at (\S+) and (\S+) degrees", report)  # fmt: skip
    assert m, "the spiral's claim"
    assert agrees(m[1], worst(sp.rmse(a) for a in XYZ), 3)
    assert agrees(m[2], worst(sp_bl.rmse(a) for a in XYZ), 3)
    assert agrees(m[3], sp.saturated_pct(), 1) and agrees(m[4], sp_bl.saturated_pct(), 1)
    assert agrees(m[5], sp.tilt_deg(), 0) and agrees(m[6], sp_bl.tilt_deg(), 0)
    # "minimal deviation" with the boundary layer: centimetres, against sign()'s decimetres.
    assert worst(sp_bl.rmse(a) for a in XYZ) < 0.1 < worst(sp.rmse(a) for a in XYZ)


def test_report_says_what_the_geometric_law_did(flown, report):
    """The geometric law's section: its settling, overshoot, yaw and spiral tracking, and its
    deviation under Table 3 beside the hybrid laws', each what the flight it names did."""
    fp, sp = flown["fixed-point", "geometric", "none"], flown["spiral", "geometric", "none"]
    m = re.search(r"Fixed point: x, y, z settle within 2 % in (\S+) s \(overshoot (\S+) %\), yaw "
                  r"in (\S+) s\. Spiral RMSE after 5 s (\S+) m, (\S+) m under Table 3\.",
                  report)  # fmt: skip
    assert m, "the geometric law's numbers"
    assert agrees(m[1], worst(fp.settling(a, 0.02) for a in XYZ), 2)
    assert agrees(m[2], worst(fp.overshoot(a) for a in XYZ), 1)
    assert agrees(m[3], fp.settling("psi", 0.02), 2)
    assert agrees(m[4], worst(sp.rmse(a) for a in XYZ), 3)
    assert agrees(m[5], worst(flown["spiral", "geometric", "table3"].rmse(a) for a in XYZ), 3)
    m = re.search(r"max deviation (\S+) m at the fixed point, against (\S+) m", report)
    assert m and agrees(m[1], flown["fixed-point", "geometric", "table3"].deviation(), 3)
    assert agrees(m[2], flown["fixed-point", "hybrid-bl", "table3"].deviation(), 3)


@pytest.mark.slow
def test_report_regenerates_with_every_run(tmp_path):
    """The whole report, written as `quadlink report` writes it: every row of the matrix (the
    take-off's steps and Table 3's window included) and of the filter sweep is what the same
    flight, flown here, did."""
    cfg = Config()
    text = write_report(cfg, tmp_path / "reproduction.md").read_text()
    for heading in ("## fixed-point", "## takeoff", "## spiral", "## The paper's claims"):
        assert heading in text
    rows = matrix(text)
    assert len(rows) == 3 * 4 * 2
    for (scenario, controller, dist), cells in rows.items():
        f = Flown(simulate(cfg, scenario, controller, dist))
        check_row(cells, f)
        if dist == "table3":  # the window does push the vehicle off its reference
            assert f.deviation() > 0.0
    sweep = [SWEEP_ROW.fullmatch(ln) for ln in text.splitlines()]
    sweep = [m for m in sweep if m]
    assert {(int(m[1]), m[2]) for m in sweep} == {(wn, s) for wn in (10, 15, 20, 25, 30)
                                                  for s in ("sign", "sat")}  # fmt: skip
    for m in sweep:
        c = with_overrides(cfg, gains={"attitude_filter_wn": float(m[1])})
        law = {"sign": "hybrid", "sat": "hybrid-bl"}[m[2]]
        fp, sp = (Flown(simulate(c, s, law, "none")) for s in ("fixed-point", "spiral"))
        cells = m[3].split(" | ")
        assert agrees(cells[0], worst(fp.settling(a, 0.02) for a in XYZ), 2), (m[0], cells[0])
        assert agrees(cells[1], worst(fp.rmse(a) for a in XYZ), 3), (m[0], cells[1])
        assert agrees(cells[2], worst(sp.rmse(a) for a in XYZ), 3), (m[0], cells[2])
        assert agrees(cells[3], sp.saturated_pct(), 1), (m[0], cells[3])


def test_the_tuned_section_says_what_the_profile_did_and_why_each_gain_changed(tmp_path):
    """Every target row is what the tuned flight did, 'yes' exactly where it met the target;
    every gain that differs from Table 2 is listed with its reason."""
    from quadlink.config import load_config
    from quadlink.report import WHY, tuned_section

    prof = tmp_path / "t.toml"
    prof.write_text('[gains]\nswitching = "sat"\nlambda3 = 2.0\nM3 = 6.0\nkp_psi = 9.0\n'
                    "kd_psi = 6.0\n")  # fmt: skip
    tuned = load_config(prof)
    text = "\n".join(tuned_section(Config(), tuned, "t.toml", "quadlink tune ..."))
    fp = Flown(simulate(tuned, "fixed-point", "hybrid-bl", "none"))
    m = re.search(r"\| fixed point, yaw 2 % settling \| <= 2 s \| (\S+) \| (yes|no) \|", text)
    assert m and agrees(m[1], fp.settling("psi", 0.02), 2)
    assert (m[2] == "yes") == (fp.settling("psi", 0.02) <= 2.0)
    for name in ("lambda3", "M3", "kp_psi", "kd_psi"):
        assert re.search(rf"^\| {name} \| \S+ \| \S+ \| {re.escape(WHY[name])} \|$", text, re.M)
    assert "| lambda1 |" not in text  # unchanged: not listed
    rows = {ln.split(" | ")[1] for ln in text.splitlines() if ln.startswith("| hybrid-bl, tuned")}
    assert rows == {"none", "table3"}


def test_the_robustness_section_is_the_sweeps_table(tmp_path):
    from quadlink import sweep
    from quadlink.report import robustness_section

    cfg = Config()
    cfg = cfg.__class__(**{**{f: getattr(cfg, f) for f in cfg.__dataclass_fields__},
                           "fixed_point": cfg.fixed_point.__class__(duration_s=6.0)})  # fmt: skip
    res = sweep.run_sweep(cfg, ["geometric"], ["fixed-point"], 4, 2026, chunk=2, progress=False)
    text = "\n".join(robustness_section(res, "quadlink sweep ...", "sweep"))
    for line in sweep.table(res):
        assert line in text
    assert "![box fixed-point](sweep/box_fixed-point.png)" in text
