"""`quadlink up`: the whole stack flies the default mission (the paper's spiral, then a landing)
to completion and reports the in-process runner's metrics from the record; a child that dies
stops the others with its reason; Ctrl-C stops everything; no process or port is left."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from quadlink.up import port_free
from tests.vehicle_stack import free_tcp_port

MISSIONS = Path(__file__).resolve().parents[1] / "missions"
# `quadlink up` sends to the host's 127.0.0.1:14550, where the compose tests' ground stations
# listen: one at a time with them (tests/conftest.py's groups).
pytestmark = pytest.mark.wall


def config(tmp_path) -> str:
    path = tmp_path / "up.toml"
    path.write_text(f'[zenoh]\nlisten = ["tcp/127.0.0.1:{free_tcp_port()}"]\n')
    return str(path)


def ports_free(instance: int) -> bool:
    return port_free(socket.SOCK_STREAM, 4560 + instance) and port_free(
        socket.SOCK_DGRAM, 14590 + instance)  # fmt: skip


def up(tmp_path, instance: int, *args: str, fast: bool = True) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "quadlink", "up", *(["--fast"] if fast else []),
                             "--instance", str(instance), "--config", config(tmp_path), "--out",
                             str(tmp_path / "up"), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)  # fmt: skip


def pids(line: str) -> dict[str, int]:
    return {name: int(pid) for name, pid in re.findall(r"(sitl|bridge|controller) (\d+)", line)}


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_up_flies_the_default_mission_and_reports_the_in_process_metrics(tmp_path):
    proc = up(tmp_path, 40)
    out, _ = proc.communicate(timeout=240)
    assert proc.returncode == 0, out
    assert "PASS: 2 items" in out and re.search(r"\b0 missing by their MAVLink sequence", out)
    x = re.search(r"^x\s+\S+\s+\S+\s+\S+ %\s+\S+\s+\S+\s+(\S+)", out, re.M)
    assert x and float(x.group(1)) < 0.1, out  # RMSE after 5 s; in process 0.045 m
    for name in ("flight.mcap", "positions.png", "path_3d.png", "logs/controller.log"):
        assert (tmp_path / "up" / name).stat().st_size > 0
    children = pids(next(ln for ln in out.splitlines() if "running (" in ln))
    assert set(children) == {"sitl", "bridge", "controller"}
    assert not any(alive(p) for p in children.values()) and ports_free(40)


def test_a_child_that_dies_stops_the_stack_with_its_reason(tmp_path):
    proc = up(tmp_path, 41, "--no-mission")
    try:
        line = ""
        deadline = time.monotonic() + 60
        while "running (" not in line and time.monotonic() < deadline:
            line = proc.stdout.readline()
        children = pids(line)
        os.kill(children["controller"], signal.SIGKILL)
        out, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1
    assert "stopping: controller exited with status -9" in out
    assert not any(alive(p) for p in children.values()) and ports_free(41)


def test_ctrl_c_stops_a_stack_waiting_for_ground_stations(tmp_path):
    """In real time, as a ground station's user runs it; at the end it says how well the
    machine kept up (the sitl's late steps)."""
    proc = up(tmp_path, 42, "--no-mission", fast=False)
    line = ""
    while "running (" not in line:
        line = proc.stdout.readline()
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0 and "stopped by SIGINT" in out
    late = re.search(r"real time: (\d+) of (\d+) steps flew on the command for older", out)
    assert late and int(late.group(2)) > 0, out
    assert not any(alive(p) for p in pids(line).values()) and ports_free(42)


@pytest.mark.parametrize("name, scenario", [("fixed_point.plan", "fixed-point"),
                                            ("takeoff.plan", "takeoff")])  # fmt: skip
def test_up_flies_each_paper_scenario_file_with_the_in_process_metrics(tmp_path, name, scenario):
    """The scenario's tracking after its first 5 s, from the record of the whole stack, against
    `quadlink simulate`'s: within 0.05 m + 10 %."""
    from quadlink.config import Config
    from quadlink.output import metrics_of
    from quadlink.simulate import simulate

    proc = up(tmp_path, 43, str(MISSIONS / name))
    out, _ = proc.communicate(timeout=240)
    assert proc.returncode == 0, out
    want = metrics_of(simulate(Config(), scenario, "hybrid-bl", "none")).axes
    for axis in ("x", "y", "z"):
        row = re.search(rf"^{axis}\s+(\S+)\s+(\S+)\s+(\S+) %\s+(\S+)\s+(\S+)\s+(\S+)", out, re.M)
        assert row, out
        # After the first 5 s: the record's first sample may come a few sim tenths after the
        # step (in --fast the laws are sampled on wall time), which a whole-run RMSE of a step
        # response feels and this one does not.
        rmse = float(row.group(6))
        w = want[axis].rmse_after_transient
        assert abs(rmse - w) < 0.05 + 0.1 * w, (axis, rmse, w, out)


@pytest.mark.slow
def test_a_mavsdk_script_flies_against_quadlink_up_no_mission_unchanged(tmp_path):
    """Issue 11's test of done: `quadlink up --no-mission` in real time, as a user runs it, and
    MAVSDK-Python's script (tests/clients/mavsdk_actions.py: take-off altitude, arm, take off,
    go to, orbit, land) on the port the bridge sends offboard traffic to, 14540 + instance."""
    instance = 44
    proc = up(tmp_path, instance, "--no-mission", fast=False)
    try:
        line = ""
        while "running (" not in line:
            line = proc.stdout.readline()
            assert line or proc.poll() is None, "quadlink up ended before it ran"
        client = Path(__file__).parent / "clients" / "mavsdk_actions.py"
        run = subprocess.run([sys.executable, str(client), str(14540 + instance)],
                             capture_output=True, text=True, timeout=240)  # fmt: skip
        steps = [line for line in run.stdout.splitlines() if line.startswith("{")]
        assert run.returncode == 0, (steps, run.stderr[-2000:])
        for step in ("took off", "went", "orbited", "landed"):
            assert any(f'"step": "{step}"' in s for s in steps), steps
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=60)
    assert ports_free(instance)
