"""quadlink tune and the research bench's cost: the batch scores a flight as the report measures
it; the search lowers the cost from where it starts, resumes from its checkpoint, and writes a
profile a configuration file loads; the hybrid laws' space keeps Theorems 1-3's M > D."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from quadlink import batch, research, tune
from quadlink.config import Config, load_config
from quadlink.simulate import simulate

CASES = (research.Case("fixed-point"), research.Case("fixed-point", "table3"))


def short() -> Config:
    cfg = Config()
    return replace(cfg, fixed_point=replace(cfg.fixed_point, duration_s=8.0))


@pytest.mark.parametrize("law", ["hybrid", "hybrid-bl", "pid", "geometric"])
def test_the_batch_scores_a_flight_as_the_report_measures_it(law):
    cfg = short()
    case = research.Case("fixed-point", "random", 3)
    g = batch.gains_row(law, cfg.gains, cfg.pid, cfg.geometric, 0.004)
    got = research.score(cfg, law, case, np.tile(g, (2, 1)))
    c = replace(cfg, disturbance=replace(cfg.disturbance, seed=3))
    want = research.score_run(simulate(c, "fixed-point", law, "random"))
    assert repr(got[0]) == repr(want) and repr(got[1]) == repr(want)
    assert research.cost(got[0], case) == research.cost(want, case)


@pytest.mark.parametrize("law", ["hybrid-bl", "geometric"])
def test_a_sweep_case_is_the_sweep_vehicle_simulate_flies(law):
    """research.SWEEP: the batch flies quadlink sweep's vehicle (perturbed plant, lag, wind,
    noise), and simulate the same one, measured alike; its one target is to hold."""
    cfg = short()
    case = research.Case("fixed-point", research.SWEEP, 1)
    g = batch.gains_row(law, cfg.gains, cfg.pid, cfg.geometric, 0.004)
    got = research.score(cfg, law, case, g[None, :])[0]
    want = research.score_run(research.fly(cfg, case, law))
    assert repr(got) == repr(want)
    assert set(research.misses(got, case)) == {"held"}
    nominal = research.score(cfg, law, research.Case("fixed-point", "table3"), g[None, :])[0]
    assert got.metrics != nominal.metrics  # another vehicle


def test_the_search_never_flies_an_attitude_loop_below_the_damping_floor(tmp_path):
    """tune.ZETA_MIN is a constraint of the search: every candidate flown has
    kd / (2 sqrt(kp)) >= ZETA_MIN on roll, pitch and yaw (the space alone allows 0.02)."""
    cfg = replace(short(), fixed_point=replace(short().fixed_point, duration_s=2.0))
    pb = replace(tune.problem("hybrid-bl"), cases=(research.Case("fixed-point"),))
    lo = {names[0]: a for names, a, _ in pb.space}
    hi = {names[0]: b for names, _, b in pb.space}
    assert lo["kd_phi"] / (2 * hi["kp_phi"] ** 0.5) < tune.ZETA_MIN  # the floor binds
    tune.tune(pb, cfg, 2, 2, 2, tmp_path / "z.json", quiet=True)
    flown = np.hstack([np.array(c["x"]) for c in json.loads((tmp_path / "z.json").read_text())
                       ["calls"]])  # fmt: skip
    assert flown.shape[1] > 10
    at = {names[0]: i for i, (names, _, _) in enumerate(pb.space)}
    for kp, kd in (("kp_phi", "kd_phi"), ("kp_psi", "kd_psi")):
        assert np.all(flown[at[kd]] / (2 * np.sqrt(flown[at[kp]])) >= tune.ZETA_MIN)


def test_a_met_target_costs_nothing_and_a_missed_one_its_relative_miss():
    cfg = Config()
    s = research.score_run(simulate(cfg, "fixed-point", "geometric", "table3"))
    m = research.misses(s, research.Case("fixed-point", "table3"))
    dev = max(s.metrics.axes[a].max_disturbed_deviation for a in "xyz")
    assert m["deviation"] == pytest.approx(dev / 0.10 - 1.0)  # 0.33 m: missed
    assert m["overshoot x"] == 0.0  # met
    assert all(v >= 0.0 for v in m.values())


def test_the_hybrid_space_keeps_the_switching_gains_above_table_3():
    bounds = {names[0]: (lo, hi) for names, lo, hi in tune.SPACES["hybrid-bl"]}
    for name, d in zip(("M1", "M2", "M3"), Config().disturbance.table3_d, strict=True):
        assert bounds[name][0] > d  # Theorems 1-3: M > D
    assert all(lo > 0.0 for names, lo, _ in tune.SPACES["hybrid-bl"])


def test_the_search_lowers_the_cost_resumes_and_writes_a_loadable_profile(tmp_path):
    cfg = short()
    pb = replace(tune.problem("geometric"), cases=CASES)
    start = tune.objective(pb, cfg)(np.array(pb.start(cfg))[:, None])[0]
    straight = tune.tune(pb, cfg, 3, 8, 4, tmp_path / "a.json", quiet=True)
    assert straight["generation"] == 8 and straight["fun"] < 0.9 * start
    tune.tune(pb, cfg, 3, 3, 4, tmp_path / "b.json", quiet=True)
    resumed = tune.tune(pb, cfg, 3, 8, 4, tmp_path / "b.json", resume=True, quiet=True)
    assert resumed["generation"] == 8
    assert resumed["x"] == pytest.approx(straight["x"], rel=1e-9)
    assert resumed["fun"] == pytest.approx(straight["fun"], rel=1e-9)
    assert json.loads((tmp_path / "b.json").read_text())["generation"] == 8
    text = tune.profile_text(pb, cfg, straight["x"], "a test")
    (tmp_path / "p.toml").write_text(text)
    got = load_config(tmp_path / "p.toml").geometric
    want = pb.config(cfg, straight["x"]).geometric
    assert got == want and got != cfg.geometric


def test_a_plug_in_law_is_tuned_through_its_parameters(tmp_path):
    """The example plug-in (examples/pd-law): its space is its parameters, flown through
    quadlink.simulate, and the profile is a [law] table the configuration loads."""
    from quadlink.controller.plugins import load_plugin

    cfg = replace(Config(), fixed_point=replace(Config().fixed_point, duration_s=4.0))
    plugin = load_plugin("pd", cfg.law)
    pb = replace(tune.problem("pd", plugin), cases=(research.Case("fixed-point"),))
    assert {names[0] for names, _, _ in pb.space} == set(plugin.factory(cfg.plant, cfg.rotor,
                                                                        {}).params)  # fmt: skip
    state = tune.tune(pb, cfg, 1, 1, 2, tmp_path / "pd.json", plugin=plugin, quiet=True)
    (tmp_path / "pd.toml").write_text(tune.profile_text(pb, cfg, state["x"], "pd"))
    got = load_config(tmp_path / "pd.toml").law
    assert set(got) == set(plugin.factory(cfg.plant, cfg.rotor, {}).params)
    assert list(got.values()) == pytest.approx(state["x"])


def test_the_command_writes_the_profile_it_says(tmp_path):
    import subprocess
    import sys

    short_cfg = tmp_path / "short.toml"
    short_cfg.write_text("[scenario.fixed_point]\nduration_s = 5.0\n"
                         "[scenario.spiral]\nduration_s = 5.0\n")  # fmt: skip
    out = tmp_path / "geo.toml"
    cmd = [sys.executable, "-m", "quadlink.cli", "tune", "--law", "geometric", "--maxiter", "2",
           "--popsize", "1", "--config", str(short_cfg), "--out", str(out)]  # fmt: skip
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert f"wrote {out}" in r.stdout and "tune geometric" in r.stderr  # its progress bar
    text = out.read_text()
    assert text.startswith("# quadlink tune --law geometric") and "[geometric]" in text
    state = json.loads(out.with_suffix(".checkpoint.json").read_text())
    assert state["generation"] == 2
    assert (
        load_config(out).geometric
        == tune.problem("geometric").config(Config(), state["x"]).geometric
    )
