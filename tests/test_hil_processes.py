"""The sitl and controller as separate processes over real TCP: the paper's controller flown
through the socket matches the in-process simulation within the wire's quantisation."""

from __future__ import annotations

import csv
import subprocess
import sys

import numpy as np
import pytest

from controller.metrics import axis_metrics
from sitl.config import Config
from sitl.simulate import simulate
from tests.sitl.px4_client import SitlProcess


def run_controller(port: int, *args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "sitl.cli", "controller", "--port-base", str(port), *args],
        capture_output=True, text=True, timeout=timeout,
    )  # fmt: skip


def read_log(path) -> np.ndarray:
    with open(path) as f:
        rows = list(csv.reader(f))
    assert rows[0][:4] == ["t", "x", "y", "z"]
    return np.array(rows[1:], float)


@pytest.mark.parametrize(("controller", "bound_m"), [("hybrid-bl", 1e-3), ("pid", 1e-3)])
def test_controller_process_flies_the_fixed_point_as_in_process(tmp_path, controller, bound_m):
    """ODOMETRY (float32 state) and HIL_ACTUATOR_CONTROLS (float32 commands) are the only
    differences from the in-process loop: relative 6e-8, amplified little by a stable loop."""
    sitl = SitlProcess(tmp_path)
    try:
        log = tmp_path / "flight.csv"
        r = run_controller(sitl.port, "--scenario", "fixed-point", "--controller", controller,
                           "--duration", "8", "--log", str(log))  # fmt: skip
        assert r.returncode == 0, r.stderr
        wire = read_log(log)
    finally:
        sitl.close()
    local = simulate(Config(), "fixed-point", controller, "none", duration_s=8.0)
    n = len(local.log)
    assert len(wire) == n
    assert np.array_equal(wire[:, 0], local["t"])
    assert np.max(np.abs(wire[:, 1:4] - local.log[:, 1:4])) < bound_m
    assert np.max(np.abs(wire[-1, 1:4] - (15.0, 8.0, 5.0))) < 1.0  # it is flying to the target


@pytest.mark.parametrize("scenario", ["fixed-point", "takeoff", "spiral"])
def test_each_paper_scenario_through_processes_has_the_in_process_metrics(tmp_path, scenario):
    """The whole scenario, hybrid laws with the boundary layer: every step and tracking metric
    of x, y, z and psi (controller.metrics) equals the in-process runner's within 1 % or 1 mm
    (1 mrad), the wire's float32 being the only difference."""
    cfg = Config()
    traj, _, t_end = cfg.scenario(scenario)
    sitl = SitlProcess(tmp_path)
    try:
        log = tmp_path / "flight.csv"
        r = run_controller(sitl.port, "--scenario", scenario, "--controller", "hybrid-bl",
                           "--log", str(log))  # fmt: skip
        assert r.returncode == 0, r.stderr
        wire = read_log(log)
    finally:
        sitl.close()
    local = simulate(cfg, scenario, "hybrid-bl", "none")
    assert len(wire) == len(local.log) == round(t_end / local.dt)
    for axis, col in (("x", 1), ("y", 2), ("z", 3), ("psi", 6)):
        got = axis_metrics(wire[:, 0], wire[:, col], wire[:, 12 + col if col < 4 else 16],
                           traj.jumps, None, wrap=axis == "psi")  # fmt: skip
        want = axis_metrics(local["t"], local[axis], local[f"{axis}_d"], traj.jumps, None,
                            wrap=axis == "psi")  # fmt: skip
        for name, w in vars(want).items():
            g = getattr(got, name)
            assert (np.isnan(g) and np.isnan(w)) or g == pytest.approx(w, rel=0.01, abs=1e-3), (
                axis, name, g, w)  # fmt: skip


def test_controller_on_hil_state_quaternion_flies_within_its_quantisation(tmp_path):
    """HIL_STATE_QUATERNION quantises position to about 1 cm and velocity to 1 cm/s: the laws
    see that noise, so the flight differs from in process by centimetres, not micrometres."""
    sitl = SitlProcess(tmp_path)
    try:
        log = tmp_path / "flight.csv"
        r = run_controller(sitl.port, "--scenario", "fixed-point", "--controller", "hybrid-bl",
                           "--duration", "8", "--state-source", "hil_state_quaternion",
                           "--log", str(log))  # fmt: skip
        assert r.returncode == 0, r.stderr
        wire = read_log(log)
    finally:
        sitl.close()
    local = simulate(Config(), "fixed-point", "hybrid-bl", "none", duration_s=8.0)
    n = len(local.log)
    err = np.max(np.abs(wire[:n, 1:4] - local.log[:, 1:4]))
    assert err < 0.2


def test_controller_without_a_simulator_is_one_clear_line(tmp_path):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    r = run_controller(port, "--duration", "1", "--connect-timeout", "1")
    assert r.returncode == 2
    assert "no simulator at tcp://127.0.0.1" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize(
    "noise",
    [
        "",
        "[sensor_noise]\naccel_std = 0.1\ngyro_std = 0.005\n"
        "mag_std = 0.005\nbaro_std = 0.05\ngps_pos_std = 0.3\n"
        "gps_vel_std = 0.05\nseed = 1\n",
    ],
)
def test_controller_flies_on_its_own_estimate(tmp_path, noise):
    """State source "estimator": the laws fly on controller.estimator's estimate from
    HIL_SENSOR and HIL_GPS; the log's *_true columns (ODOMETRY) measure its error."""
    cfg = tmp_path / "noise.toml"
    cfg.write_text(noise)
    sitl = SitlProcess(tmp_path, noise)
    try:
        log = tmp_path / "flight.csv"
        r = run_controller(sitl.port, "--config", str(cfg), "--scenario", "fixed-point",
                           "--controller", "hybrid-bl", "--duration", "15",
                           "--state-source", "estimator", "--log", str(log))  # fmt: skip
        assert r.returncode == 0, r.stderr
        rows = read_log(log)
    finally:
        sitl.close()
    est, truth = rows[:, 1:4], rows[:, -6:-3]
    assert np.max(np.abs(truth[-1] - (15.0, 8.0, 5.0))) < 0.3  # flown to the target
    after = rows[:, 0] > 2.0
    rmse = np.sqrt(np.mean((est[after] - truth[after]) ** 2, axis=0))
    assert np.all(rmse < (0.05 if not noise else 0.3))
