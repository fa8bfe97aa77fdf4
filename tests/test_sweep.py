"""quadlink sweep: each seed's vehicle is a function of (root, seed) alone; the batch flies it as
quadlink.simulate flies it alone (its replay); a local Dask cluster of two workers gives the
same table as one process; the command writes its table, seeds, plots and worst seeds."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from quadlink import research, sweep
from quadlink.config import Config
from quadlink.simulate import simulate


def short() -> Config:
    cfg = Config()
    return replace(cfg, fixed_point=replace(cfg.fixed_point, duration_s=7.0),
                   spiral=replace(cfg.spiral, duration_s=7.0))  # fmt: skip


def test_a_seeds_vehicle_depends_on_the_root_and_the_seed_alone():
    u = Config().sweep
    assert sweep.draw(u, 5, 3) == sweep.draw(u, 5, 3)
    assert sweep.draw(u, 5, 3) != sweep.draw(u, 5, 4) != sweep.draw(u, 6, 3)
    d = sweep.draw(u, 5, 3)
    assert abs(d.mass - 1.0) <= u.mass and 0.0 <= d.tau <= u.motor_tau_max_s
    assert 0.5 <= d.mean_wind <= u.mean_wind_max_m_s


@pytest.mark.parametrize("law", ["hybrid-bl", "geometric", "pid"])
def test_the_batch_flies_each_seed_as_simulate_replays_it(law):
    """Perturbed plant, motor lag, window plus Dryden wind and sensor noise: the sweep's row of
    a seed is simulate's row of that seed (quadlink simulate --sweep-seed), number for number."""
    cfg = short()
    seeds = (0, 7, 11)
    got = sweep.task(cfg, (law,), "fixed-point", cfg.sweep, 2026, seeds)[law]["rows"]
    for i, row in zip(seeds, got, strict=True):
        c, d, noise = sweep.replay(cfg, cfg.sweep, 2026, i)
        run = simulate(c, "fixed-point", law, "table3", d=d, noise=noise)
        want = sweep.row_of(research.score_run(run))
        assert repr(row) == repr(want), (law, i)


def test_two_dask_workers_give_the_table_of_one_process():
    cfg = short()
    here = sweep.run_sweep(cfg, ["geometric", "pid"], ["fixed-point", "spiral"], 12, 7,
                           chunk=4, progress=False)  # fmt: skip
    dask = sweep.run_sweep(cfg, ["geometric", "pid"], ["fixed-point", "spiral"], 12, 7,
                           chunk=4, workers=2, progress=False)  # fmt: skip
    assert sweep.table(here) == sweep.table(dask)
    for k in here:
        assert repr(here[k]["rows"]) == repr(dask[k]["rows"])
        assert np.array_equal(here[k]["envelope"], dask[k]["envelope"])
    assert len(here["spiral", "pid"]["rows"]) == 12


def test_the_command_writes_its_table_and_its_worst_seed_replays(tmp_path):
    cfg_file = tmp_path / "short.toml"
    cfg_file.write_text("[scenario.fixed_point]\nduration_s = 6.0\n")
    out = tmp_path / "sweep"
    r = subprocess.run([sys.executable, "-m", "quadlink.cli", "sweep", "--laws", "geometric",
                        "--scenarios", "fixed-point", "--seeds", "6", "--chunk", "3",
                        "--config", str(cfg_file), "--out", str(out)],
                       capture_output=True, text=True, timeout=600)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "| fixed-point | geometric | 6 |" in r.stdout
    for name in ("summary.md", "seeds.csv", "box_fixed-point.png", "envelope_fixed-point.png"):
        assert (out / name).stat().st_size > 200, name
    worst = json.loads((out / "worst.json").read_text())["fixed-point/geometric"]
    rows = [ln.split(",") for ln in (out / "seeds.csv").read_text().splitlines()[1:]]
    mean_error = float(rows[worst][-1])
    assert mean_error == max(float(row[-1]) for row in rows)
    r = subprocess.run([sys.executable, "-m", "quadlink.cli", "simulate", "--scenario",
                        "fixed-point", "--controller", "geometric", "--sweep-seed", str(worst),
                        "--config", str(cfg_file), "--out", str(tmp_path / "replay"),
                        "--no-figures", "--quiet"], capture_output=True, text=True,
                       timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr
    c, d, noise = sweep.replay(Config(), Config().sweep, 2026, worst)
    c = replace(c, fixed_point=replace(c.fixed_point, duration_s=6.0))
    again = research.score_run(simulate(c, "fixed-point", "geometric", "table3", d=d,
                                        noise=noise))  # fmt: skip
    assert again.mean_error == mean_error
