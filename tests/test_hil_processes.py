"""The sitl and controller as separate processes over real TCP: the paper's controller flown
through the socket matches the in-process simulation within the wire's quantisation."""

from __future__ import annotations

import csv
import socket
import subprocess
import sys

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from quadlink.common import mavlink_codec as codec
from quadlink.common.frames import to_wire
from quadlink.config import Config
from quadlink.controller.metrics import axis_metrics
from quadlink.simulate import simulate
from quadlink.sitl.sensors import SensorNoise, imu_readings
from quadlink.up import stop
from tests.sitl.px4_client import SitlProcess
from tests.vehicle_stack import Gcs, start_vehicle

MAV_MODE_FLAG_SAFETY_ARMED = 128


def run_controller(port: int, *args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "quadlink", "controller", "--port-base", str(port), *args],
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


class BurstSimulator:
    """The simulator's end of the HIL link, driven by the test: it can send several steps'
    messages in one write, as a controller that fell behind in real time reads them. The
    messages are the sitl's own encodings (quadlink.common.mavlink_codec) of a vehicle at rest."""

    def __init__(self) -> None:
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.port = self.listener.getsockname()[1]
        self.listener.settimeout(20.0)
        self.mav = mavlink2.MAVLink(None, 1, 51)
        self.mav.robust_parsing = True
        self.answers: list = []
        self.conn: socket.socket | None = None

    def accept(self) -> None:
        self.conn, _ = self.listener.accept()
        self.conn.settimeout(10.0)

    def send_steps(self, steps: list[tuple[int, float]]) -> None:
        """HIL_SENSOR then ODOMETRY for each (time_usec, climb rate) in one write."""
        out = bytearray()
        for t_us, z_dot in steps:
            s = (*(0.0,) * 8, z_dot, 0.0, 0.0, 0.0)  # sitl.dynamics.State order
            w = to_wire(s, (0.0, 0.0, 0.0), 9.81)
            r = imu_readings(w, (0.2097, 0.0110, 0.4300), 488.0, SensorNoise(), None)
            for msg in (mavlink2.MAVLink_hil_sensor_message(**codec.hil_sensor(t_us, r)),
                        mavlink2.MAVLink_odometry_message(**codec.odometry(t_us, w))):  # fmt: skip
                out += msg.pack(self.mav)
        assert self.conn is not None
        self.conn.sendall(out)

    def answer(self):
        """The next HIL_ACTUATOR_CONTROLS."""
        assert self.conn is not None
        while not self.answers:
            data = self.conn.recv(65536)
            assert data, "the controller closed the link"
            for m in self.mav.parse_buffer(data) or []:
                if m.get_type() == "HIL_ACTUATOR_CONTROLS":
                    self.answers.append(m)
        return self.answers.pop(0)

    def close(self) -> None:
        if self.conn is not None:
            self.conn.close()
        self.listener.close()


@pytest.mark.parametrize("vehicle", [False, True], ids=["scripted", "vehicle"])
def test_steps_read_together_are_each_controlled(tmp_path, vehicle):
    """Behind the simulator (real time on a busy machine) the controller reads two steps in
    one read: the laws run for each, so each answer is computed from its own state. (They used
    to answer the first with the held command: a skipped step of the laws, flown on for a
    period, that tripled the real-time spiral's tracking error.)"""
    sim = BurstSimulator()
    gcs = Gcs()
    args = ["--scenario", "fixed-point", "--controller", "hybrid"]
    if vehicle:
        ctl = start_vehicle(tmp_path, sim.port, gcs, *args)
    else:
        ctl = subprocess.Popen([sys.executable, "-m", "quadlink", "controller", "--port-base",
                                str(sim.port), *args], stdout=subprocess.DEVNULL,
                               stderr=(tmp_path / "ctl.log").open("w"))  # fmt: skip
    try:
        sim.accept()
        t_us, dt_us = 0, 4000

        def step(*climb_rates: float) -> list:
            nonlocal t_us
            steps = [(t_us + (i + 1) * dt_us, v) for i, v in enumerate(climb_rates)]
            t_us = steps[-1][0]
            sim.send_steps(steps)
            return [sim.answer() for _ in steps]

        step(0.0)
        if vehicle:  # the vehicle arms on the ground (its pre-arm checks need live sensors)
            gcs.next("HEARTBEAT")
            gcs.send(mavlink2.MAVLink_command_long_message(1, 1, 400, 0, 1, *(0.0,) * 6))
            for _ in range(250):
                held = step(0.0)[0]
                if held.mode & MAV_MODE_FLAG_SAFETY_ARMED:
                    break
            assert held.mode & MAV_MODE_FLAG_SAFETY_ARMED, (tmp_path / "ctl.log").read_text()
        held = step(0.0)[0]
        first, second = step(0.5, 1.0)  # two steps at once, each climbing faster
        assert [first.time_usec, second.time_usec] == [t_us - dt_us, t_us]
        for a in (first, second):
            assert a.mode & MAV_MODE_FLAG_SAFETY_ARMED
        # The vehicle climbs: the first answer is its own, not the command held from rest.
        assert list(first.controls[:4]) != list(held.controls[:4])
        assert list(second.controls[:4]) != list(first.controls[:4])
    finally:
        stop(ctl)
        sim.close()
        gcs.sock.close()
