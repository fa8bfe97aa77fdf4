"""The controller's HIL link: the autopilot side of PX4's simulator MAVLink interface. I/O shell.

It behaves on the wire as PX4 does (SimulatorMavlink.cpp), so any PX4-compatible simulator can
take quadlink's place: a TCP client of port 4560 + instance (retrying until the simulator
listens), one HEARTBEAT, then one HIL_ACTUATOR_CONTROLS per HIL_SENSOR carrying that sensor's
time_usec, mode 1 | 128 when armed, flags 1 (lockstep). Its HEARTBEAT says MAV_AUTOPILOT_GENERIC,
so it may ask the simulator for ODOMETRY.

State source (a seam): ground truth, from ODOMETRY (full precision, float32; asked for every
control period, the default) or from HIL_STATE_QUATERNION (quantised to about 1 cm), or the
sensor-based estimate of controller.estimator from HIL_SENSOR and HIL_GPS. Ground truth of the
sensors' own time follows HIL_SENSOR in the simulator's burst, so that step runs when both have
arrived; the estimate answers each HIL_SENSOR at once. Disarmed, every motor command is zero.
"""

from __future__ import annotations

import logging
import select
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from math import isfinite, sqrt

from pymavlink.dialects.v20 import common as mavlink2

from quadlink.common import fastpath
from quadlink.common import mavlink_codec as codec
from quadlink.common.faults import FaultLog
from quadlink.common.frames import Home
from quadlink.common.poll import Poller
from quadlink.common.wire import pack
from quadlink.controller import kernel
from quadlink.controller.estimator import (
    Estimate,
    EstimatorGains,
    estimated_state,
    estimator_gps,
    estimator_init,
    estimator_predict,
)
from quadlink.controller.flight import Laws, guarded_step
from quadlink.controller.references import Trajectory
from quadlink.sitl.sensors import isa_altitude_m

log = logging.getLogger("quadlink.controller")

MSG_ODOMETRY = mavlink2.MAVLINK_MSG_ID_ODOMETRY
MSG_HIL_STATE_QUATERNION = mavlink2.MAVLINK_MSG_ID_HIL_STATE_QUATERNION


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

    def __init__(self, host: str, port: int, sysid: int, connect_timeout_s: float = 30.0,
                 spin_s: float = 0.0) -> None:  # fmt: skip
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
        self.rx = fastpath.Receiver(self.mav)  # HIL_SENSOR and the state by the fast path
        self.poller = Poller(spin_s)  # the sensors of a lockstep simulator are polled for
        self.faults = FaultLog(log=log)  # messages that cannot be used (unusable)
        log.info("connected to the simulator at tcp://%s:%d", host, port)

    @classmethod
    def try_connect(cls, host: str, port: int, sysid: int, spin_s: float = 0.0) -> HilLink | None:
        """One quick attempt: the link, or None if the simulator is not listening."""
        try:
            return cls(host, port, sysid, connect_timeout_s=0.0, spin_s=spin_s)
        except ConnectionError:
            return None

    def send(self, msg) -> None:
        self.sock.sendall(pack(msg, self.mav))

    def send_actuators(self, t_us: int, u: tuple[float, ...], armed: bool) -> None:
        """HIL_ACTUATOR_CONTROLS for the sensors of t_us, by the fast path."""
        fields = codec.actuator_controls(t_us, u, armed)
        self.sock.sendall(fastpath.encode("hil_actuator_controls", fields, self.mav))

    def recv(self) -> list | None:
        """The messages the next chunk completes ([] for part of a frame); None when nothing
        came for 2 s; ConnectionError when the simulator closed."""
        if not self.poller.wait([self.sock], 2.0):
            return None
        return self.read()

    def read(self) -> list:
        """recv() once the socket is known to be readable (a caller's own poll said so)."""
        data = self.sock.recv(65536)
        if not data:
            raise ConnectionError("the simulator closed the connection")
        out = []
        for m in self.rx.parse(data):
            why = unusable(m)
            if why is None:
                out.append(m)
                continue
            self.faults(f"bad {m.get_type()}", why)
            if m.get_type() == "HIL_SENSOR":  # its step is still answered: kept, marked
                m._quadlink_bad = True
                out.append(m)
        return out

    def pending(self, timeout_s: float) -> bool:
        """Something arrives within timeout_s."""
        return bool(select.select([self.sock], [], [], timeout_s)[0])

    def close(self) -> None:
        self.sock.close()


def unusable(m) -> str | None:
    """Why a message from the simulator cannot be used, None if it can: a reading or a state
    that is not finite, no pressure (no altitude), an attitude that is no rotation (|q| off 1
    by over 10 %), a position off the Earth. A simulator's bug, a corrupted link: the message
    is dropped and counted (a HIL_SENSOR only marked: its step is still answered)."""
    name = m.get_type()
    if name == "HIL_SENSOR":
        values = (m.xacc, m.yacc, m.zacc, m.xgyro, m.ygyro, m.zgyro, m.xmag, m.ymag, m.zmag,
                  m.abs_pressure, m.pressure_alt, m.temperature)  # fmt: skip
        if not all(isfinite(v) for v in values) or m.abs_pressure <= 0.0:
            return f"readings {values}: not finite, or no pressure"
    elif name in ("ODOMETRY", "HIL_STATE_QUATERNION"):
        q = tuple(m.q) if name == "ODOMETRY" else tuple(m.attitude_quaternion)
        values = (m.x, m.y, m.z, m.vx, m.vy, m.vz) if name == "ODOMETRY" else ()
        rates = (m.rollspeed, m.pitchspeed, m.yawspeed)
        if not all(isfinite(v) for v in (*q, *values, *rates)):
            return f"q {q}, {values}, rates {rates}: not finite"
        if abs(sqrt(sum(c * c for c in q)) - 1.0) > 0.1:
            return f"q {q}: not a rotation"
    if name in ("HIL_GPS", "HIL_STATE_QUATERNION") and not (
            abs(m.lat) <= 900_000_000 and abs(m.lon) <= 1_800_000_000):  # fmt: skip
        return f"lat {m.lat}, lon {m.lon} [degE7]: off the Earth"
    return None


# A step's state comes in the same write as its HIL_SENSOR. When none follows within this, the
# sensors came before the state was asked for (the first step): they are answered with the held
# command instead of leaving the lockstep simulator to wait for its resend timeout.
STATE_WAIT_S = 0.005


def state_requests(msg_id: int, dt_us: int) -> list:
    """SET_MESSAGE_INTERVAL for the state message the controller reads, every control period,
    and off for the other one (each costs the simulator an encode and us a decode)."""
    other = MSG_HIL_STATE_QUATERNION if msg_id == MSG_ODOMETRY else MSG_ODOMETRY
    return [mavlink2.MAVLink_command_long_message(0, 0, mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                  float(mid), float(us), 0, 0, 0, 0, 0)
            for mid, us in ((msg_id, dt_us), (other, -1))]  # fmt: skip


class GroundTruth:
    """State source: the simulator's ground truth of the sensors' own time."""

    def __init__(self, source: str, home: Home) -> None:
        self.msg_id = MSG_ODOMETRY if source == "odometry" else MSG_HIL_STATE_QUATERNION
        self.home = home
        self.states: dict[int, tuple[float, ...]] = {}

    def on_message(self, m) -> None:
        """Keep the states the messages carry."""
        name = m.get_type()
        if name == "ODOMETRY" and self.msg_id == MSG_ODOMETRY:
            self.states[m.time_usec] = kernel.state_from_odometry(
                m.x, m.y, m.z, m.q, (m.vx, m.vy, m.vz),
                (m.rollspeed, m.pitchspeed, m.yawspeed))  # fmt: skip
        elif name == "HIL_STATE_QUATERNION" and self.msg_id == MSG_HIL_STATE_QUATERNION:
            self.states[m.time_usec] = codec.state_from_hil_state_quaternion(
                m.lat, m.lon, m.alt, m.vx, m.vy, m.vz, tuple(m.attitude_quaternion),
                (m.rollspeed, m.pitchspeed, m.yawspeed), self.home)  # fmt: skip

    def state_for(self, t_us: int) -> tuple[float, ...] | None:
        """The state at t_us once it has arrived (it follows HIL_SENSOR in each burst)."""
        s = self.states.pop(t_us, None)
        if s is not None and self.states:  # older states than these sensors' are never asked for
            self.states = {t: v for t, v in self.states.items() if t > t_us}
        return s


class SensorEstimate:
    """State source: controller.estimator on HIL_SENSOR and HIL_GPS, as an autopilot would.

    Each HIL_SENSOR is predicted at once (the laws answer it); a HIL_GPS, which follows its
    step's HIL_SENSOR, corrects the estimate for the next step. Until the first fix there is no
    estimate and the motors stay off.
    """

    msg_id = MSG_ODOMETRY  # ground truth still asked for, only to log the estimate's error

    def __init__(self, home: Home, field_ned: tuple[float, float, float], g: float,
                 dt: float) -> None:  # fmt: skip
        self.home, self.field, self.g, self.dt = home, field_ned, g, dt
        self.k = EstimatorGains()
        self.e: Estimate | None = None
        self.last = None  # the last HIL_SENSOR
        self.t_gps: int | None = None
        self.ready: dict[int, tuple[float, ...]] = {}
        self.truth: dict[int, tuple[float, ...]] = {}

    def on_message(self, m) -> None:
        """Predict on HIL_SENSOR, correct on HIL_GPS (one that is not later than the last is
        not used), keep ODOMETRY as the truth to log. A HIL_SENSOR HilLink marked unusable
        is not predicted on: its step has no estimate."""
        name = m.get_type()
        if name == "HIL_SENSOR" and getattr(m, "_quadlink_bad", False):
            return
        if name == "HIL_SENSOR":
            self.last = m
            if self.e is not None:
                self.e = estimator_predict(
                    self.e, (m.xacc, m.yacc, m.zacc), (m.xgyro, m.ygyro, m.zgyro),
                    (m.xmag, m.ymag, m.zmag), isa_altitude_m(m.abs_pressure),
                    self.home.alt_m, self.field, self.g, self.dt, self.k)  # fmt: skip
                self.ready = {m.time_usec: estimated_state(self.e)}
        elif name == "HIL_GPS" and m.fix_type >= 3:
            p, v = codec.gps_from_hil_gps(m.lat, m.lon, m.alt, m.vn, m.ve, m.vd, self.home)
            if self.e is None and self.last is not None:
                s = self.last
                self.e = estimator_init((s.xacc, s.yacc, s.zacc), (s.xmag, s.ymag, s.zmag),
                                        p, v, self.field)  # fmt: skip
                log.info("state estimate initialised from the first GPS fix")
            elif self.e is not None and self.t_gps is not None:
                if m.time_usec <= self.t_gps:
                    return
                self.e = estimator_gps(self.e, p, v, (m.time_usec - self.t_gps) * 1e-6, self.k)
            self.t_gps = m.time_usec
        elif name == "ODOMETRY":
            self.truth[m.time_usec] = codec.state_from_odometry(
                m.x, m.y, m.z, tuple(m.q), (m.vx, m.vy, m.vz),
                (m.rollspeed, m.pitchspeed, m.yawspeed))  # fmt: skip

    def state_for(self, t_us: int) -> tuple[float, ...] | None:
        """The estimate of t_us, or None before the first fix."""
        return self.ready.pop(t_us, None)


class _Scenario:
    """fly()'s loop state: the sensors waiting for their answer, the laws' state, the last
    command, and (estimating) the row waiting for its step's ground truth."""

    def __init__(self, link: HilLink, laws: Laws, flight: Flight, dt_us: int,
                 source: GroundTruth | SensorEstimate) -> None:  # fmt: skip
        self.link, self.laws, self.flight, self.source = link, laws, flight, source
        self.dt = dt_us * 1e-6
        self.estimated = isinstance(source, SensorEstimate)
        self.sensor_t: int | None = None
        self.c = None
        self.u: tuple[float, ...] = (0.0,) * 4
        self.untrue: int | None = None

    def on_message(self, m) -> bool:
        """One message from the simulator, the laws run when its sensors have their state;
        True once the flight's duration has passed."""
        name, source = m.get_type(), self.source
        source.on_message(m)
        if self.untrue is not None and isinstance(source, SensorEstimate):
            truth = source.truth.pop(self.untrue, None)  # ODOMETRY follows the HIL_SENSOR
            if truth is not None:
                self.flight.rows[-1] = (*self.flight.rows[-1][:-6], *truth[:6])
                source.truth = {k: v for k, v in source.truth.items() if k > self.untrue}
                self.untrue = None
        if name == "HIL_SENSOR":
            if self.sensor_t is not None:  # no state came for the previous sensors: motors off
                self.link.send_actuators(self.sensor_t, (0.0,) * 4, False)
            self.sensor_t = m.time_usec
        elif name == "COMMAND_ACK" and m.result != 0:
            log.warning("simulator refused command %d (result %d)", m.command, m.result)
        elif name == "STATUSTEXT":
            log.warning("simulator: %s", m.text)
        s = None if self.sensor_t is None else source.state_for(self.sensor_t)
        return s is not None and self.control(s)

    def control(self, s: tuple[float, ...]) -> bool:
        """The laws for the waiting sensors at state s, answered and logged; True (nothing
        answered) once duration_s / dt periods have been, as the in-process runner counts."""
        flight, t_us = self.flight, self.sensor_t
        assert t_us is not None
        if flight.t0_us is None:
            flight.t0_us = t_us
        t = (t_us - flight.t0_us) * 1e-6
        if t >= flight.duration_s - 0.5 * self.dt:
            return True
        ref = flight.trajectory.r(t)
        out, self.c, self.laws, failed = guarded_step(self.laws, s, ref, self.c, self.dt)
        if failed is not None:
            log.error("the law failed at t = %.3f s (%s); %s flies the rest", t, failed,
                      self.laws.kind)  # fmt: skip
        w_max = self.laws.rotors.omega_max
        self.u = tuple([w / w_max for w in out.w]) if flight.armed else (0.0,) * 4
        self.link.send_actuators(t_us, self.u, flight.armed)
        truth = (float("nan"),) * 6 if self.estimated else s[:6]  # an estimate's comes later
        flight.rows.append((t, *s, ref.x[0], ref.y[0], ref.z[0], ref.psi[0], *self.u, *truth))
        self.untrue = t_us if self.estimated else None
        self.sensor_t = None
        return False

    def hold(self) -> None:
        """Sensors still waiting after a read: before the first fix (estimating) the motors
        off, else when no state comes within STATE_WAIT_S the held command."""
        if self.sensor_t is None:
            return
        no_fix = isinstance(self.source, SensorEstimate) and self.source.e is None
        if no_fix or not self.link.pending(STATE_WAIT_S):
            off = no_fix or not self.flight.armed
            self.link.send_actuators(self.sensor_t, (0.0,) * 4 if no_fix else self.u, not off)
            self.sensor_t = None


def fly(
    link: HilLink,
    laws: Laws,
    flight: Flight,
    dt_us: int,
    home: Home,
    state_source: str = "odometry",
    stop: Callable[[], bool] = lambda: False,
    field_ned: tuple[float, float, float] = (0.2097, 0.0110, 0.4300),
) -> Flight:
    """Run the laws once per HIL_SENSOR until the flight's duration has passed (or stop())."""
    link.send(mavlink2.MAVLink_heartbeat_message(
        mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_GENERIC,
        mavlink2.MAV_MODE_FLAG_SAFETY_ARMED, 0, mavlink2.MAV_STATE_ACTIVE, 3))  # fmt: skip
    source: GroundTruth | SensorEstimate
    if state_source == "estimator":
        source = SensorEstimate(home, field_ned, laws.p.g, dt_us * 1e-6)
    else:
        source = GroundTruth(state_source, home)
    for msg in state_requests(source.msg_id, dt_us):
        link.send(msg)
    loop = _Scenario(link, laws, flight, dt_us, source)
    while not stop():
        msgs = link.recv()
        if msgs is None:
            log.warning("waiting for HIL_SENSOR from the simulator (nothing for 2 s)")
            continue
        # Message by message, not read by read: a loop behind the simulator (real time on a
        # busy machine) gets several steps in one read, and each is controlled in turn.
        for m in msgs:
            if loop.on_message(m):
                return flight
        loop.hold()
    return flight
