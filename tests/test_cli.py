"""`quadlink simulate`: real process, real files; bad input is one line and exit status 2."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest


def quadlink(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "quadlink", *args], capture_output=True, text=True, timeout=timeout
    )


def test_simulate_writes_series_metrics_and_figures(tmp_path):
    out = tmp_path / "run"
    r = quadlink(
        "simulate",
        "--scenario",
        "fixed-point",
        "--duration",
        "6",
        "--disturbance",
        "table3",
        "--out",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    assert "ts 2% [s]" in r.stdout and "max tilt" in r.stdout
    header = (out / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert header[:4] == ["t", "x", "y", "z"]
    assert len((out / "timeseries.csv").read_text().splitlines()) == 1 + 6 * 250
    m = json.loads((out / "metrics.json").read_text())
    assert set(m["axes"]) == {"x", "y", "z", "psi"}
    for name in (
        "positions",
        "euler_angles",
        "sliding_surfaces",
        "control_inputs",
        "rotor_speeds",
        "path_3d",
    ):
        assert (out / f"{name}.png").stat().st_size > 10_000


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("simulate", "--scenario", "loop"), "invalid choice: 'loop'"),
        (("simulate", "--duration", "-1"), "-1 s: must be a finite number > 0"),
        (("simulate", "--duration", "nan"), "must be a finite number > 0"),
        (("simulate", "--controller", "lqr"), "controller 'lqr': not a built-in"),
    ],
)
def test_bad_arguments_are_one_line_and_exit_2(args, needle):
    r = quadlink(*args)
    assert r.returncode == 2
    assert needle in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


def test_nan_in_the_config_is_one_line_and_exit_2(tmp_path):
    cfg = tmp_path / "nan.toml"
    cfg.write_text("[gains]\nM3 = nan\n")
    r = quadlink("simulate", "--config", str(cfg), "--out", str(tmp_path / "o"))
    assert r.returncode == 2
    assert "gains.M3 = nan: must be a finite number" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


def test_the_installed_entry_point_finds_every_package(tmp_path):
    """`quadlink` as installed, run away from the source tree (so only the installed packages
    can be imported): each subcommand gets as far as its own work."""
    from pathlib import Path

    exe = Path(sys.executable).parent / "quadlink"
    r = subprocess.run([str(exe), "controller", "--port-base", "1", "--connect-timeout", "0.2"],
                       capture_output=True, text=True, timeout=60, cwd=tmp_path)  # fmt: skip
    assert "No module named" not in r.stderr, r.stderr
    assert r.returncode == 2 and "no simulator at tcp://127.0.0.1:1" in r.stderr
    for sub in ("simulate", "report", "sitl", "controller"):
        h = subprocess.run([str(exe), sub, "--help"], capture_output=True, text=True,
                           timeout=60, cwd=tmp_path)  # fmt: skip
        assert h.returncode == 0 and "usage: quadlink" in h.stdout
