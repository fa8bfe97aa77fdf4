"""The controller's HIL link: the autopilot side of PX4's simulator MAVLink interface. I/O shell.

It behaves on the wire as PX4 does (SimulatorMavlink.cpp), so any PX4-compatible simulator can
take quadlink's place: a TCP client of port 4560 + instance (retrying until the simulator
listens), one HEARTBEAT, then one HIL_ACTUATOR_CONTROLS per HIL_SENSOR carrying that sensor's
time_usec, mode 1 | 128 when armed, flags 1 (lockstep). Its HEARTBEAT says MAV_AUTOPILOT_GENERIC,
so it may ask the simulator for ODOMETRY.

State source (a seam): ground truth, from ODOMETRY (full precision, float32; asked for every
control period, the default) or from HIL_STATE_QUATERNION (quantised to about 1 cm). The laws
need the state of the sensors' own time, which follows HIL_SENSOR in the simulator's burst, so
a step runs when both have arrived. Disarmed, every motor command is zero.
"""

from __future__ import annotations

import logging
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink2

from bridge import mavlink_codec as codec
from controller.flight import Laws, control_init, control_step
from controller.references import Trajectory
from sitl.frames import Home

log = logging.getLogger("quadlink.controller")

MAV_TYPE_QUADROTOR = 2
MAV_AUTOPILOT_GENERIC = 0
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_STATE_ACTIVE, MAV_STATE_STANDBY = 4, 3
MSG_ODOMETRY, MSG_HIL_STATE_QUATERNION = 331, 115


@dataclass
class Flight:
    """What the controller flies: a trajectory from the first sensors on, for duration_s."""

    trajectory: Trajectory
    duration_s: float
    armed: bool = True
    t0_us: int | None = None  # sensor time at which the trajectory starts
    rows: list[tuple] = field(default_factory=list)  # t, state, reference, command


class HilLink:
    """TCP client of the simulator; encodes and decodes with pymavlink (MAVLink 2)."""

    def __init__(self, host: str, port: int, sysid: int, connect_timeout_s: float = 30.0) -> None:
        deadline = time.monotonic() + connect_timeout_s
        next_log = time.monotonic() + 2.0
        while True:
            try:
                self.sock = socket.create_connection((host, port), timeout=2.0)
                break
            except OSError as e:
                if time.monotonic() > deadline:
                    raise ConnectionError(f"no simulator at tcp://{host}:{port}: {e}") from None
                if time.monotonic() > next_log:
                    log.info("waiting for the simulator at tcp://%s:%d", host, port)
                    next_log += 2.0
                time.sleep(0.1)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sock.settimeout(2.0)
        self.mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.mav.robust_parsing = True
        log.info("connected to the simulator at tcp://%s:%d", host, port)

    def send(self, msg) -> None:
        self.sock.sendall(msg.pack(self.mav))

    def recv(self) -> list | None:
        """The messages the next chunk completes ([] for part of a frame); None when nothing
        came for 2 s; ConnectionError when the simulator closed."""
        try:
            data = self.sock.recv(65536)
        except TimeoutError:
            return None
        if not data:
            raise ConnectionError("the simulator closed the connection")
        return self.mav.parse_buffer(data) or []

    def close(self) -> None:
        self.sock.close()


def fly(
    link: HilLink,
    laws: Laws,
    flight: Flight,
    dt_us: int,
    home: Home,
    state_source: str = "odometry",
    stop: Callable[[], bool] = lambda: False,
) -> Flight:
    """Run the laws once per HIL_SENSOR until the flight's duration has passed (or stop())."""
    link.send(mavlink2.MAVLink_heartbeat_message(MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_GENERIC,
                                                 MAV_MODE_FLAG_SAFETY_ARMED, 0,
                                                 MAV_STATE_ACTIVE, 3))  # fmt: skip
    msg_id = MSG_ODOMETRY if state_source == "odometry" else MSG_HIL_STATE_QUATERNION
    link.send(mavlink2.MAVLink_command_long_message(0, 0, 511, 0, float(msg_id), float(dt_us),
                                                    0, 0, 0, 0, 0))  # fmt: skip
    sensor_t: int | None = None  # the sensors waiting for their answer
    states: dict[int, tuple[float, ...]] = {}
    c = None
    dt = dt_us * 1e-6
    while not stop():
        msgs = link.recv()
        if msgs is None:
            log.warning("waiting for HIL_SENSOR from the simulator (nothing for 2 s)")
            continue
        for m in msgs:
            name = m.get_type()
            if name == "HIL_SENSOR":
                sensor_t = m.time_usec
            elif name == "ODOMETRY" and state_source == "odometry":
                states[m.time_usec] = codec.state_from_odometry(
                    m.x, m.y, m.z, tuple(m.q), (m.vx, m.vy, m.vz),
                    (m.rollspeed, m.pitchspeed, m.yawspeed))  # fmt: skip
            elif name == "HIL_STATE_QUATERNION" and state_source == "hil_state_quaternion":
                states[m.time_usec] = codec.state_from_hil_state_quaternion(
                    m.lat, m.lon, m.alt, m.vx, m.vy, m.vz, tuple(m.attitude_quaternion),
                    (m.rollspeed, m.pitchspeed, m.yawspeed), home)  # fmt: skip
            elif name == "COMMAND_ACK" and m.result != 0:
                log.warning("simulator refused command %d (result %d)", m.command, m.result)
            elif name == "STATUSTEXT":
                log.warning("simulator: %s", m.text)
        if sensor_t is None or sensor_t not in states:
            continue  # the step's state has not arrived yet
        s = states.pop(sensor_t)
        states = {t: v for t, v in states.items() if t > sensor_t}
        if flight.t0_us is None:
            flight.t0_us = sensor_t
        t = (sensor_t - flight.t0_us) * 1e-6
        if t >= flight.duration_s - 0.5 * dt:
            break  # as the in-process runner: duration_s / dt periods, the last one answered
        ref = flight.trajectory.r(t)
        if c is None:
            c = control_init(laws, s, ref)
        out, c = control_step(laws, s, ref, c, dt)
        u = tuple(w / laws.rotors.omega_max for w in out.w) if flight.armed else (0.0,) * 4
        link.send(mavlink2.MAVLink_hil_actuator_controls_message(
            **codec.actuator_controls(sensor_t, u, flight.armed)))  # fmt: skip
        flight.rows.append((t, *s, ref.x[0], ref.y[0], ref.z[0], ref.psi[0], *u))
        sensor_t = None
    return flight
