"""`quadlink sitl`: the simulator side of PX4's simulator MAVLink interface. I/O shell.

The peer it must satisfy is PX4-Autopilot's simulator_mavlink (SimulatorMavlink.cpp): the
autopilot connects as a TCP client to port 4560 + instance, sends one HEARTBEAT and a
MAV_CMD_SET_MESSAGE_INTERVAL for HIL_STATE_QUATERNION, and answers each HIL_SENSOR with one
HIL_ACTUATOR_CONTROLS stamped with that sensor message's time_usec.

States (DESIGN.md): LISTEN -> CONNECTED -> FREEWHEEL -> LOCKSTEP.
- FREEWHEEL: the sensors of the current time go out and the simulator waits one period of wall
  time (scaled by the speed factor; the very first sensors wait FIRST_ANSWER_WAIT_S) for an
  answer; without one, the plant advances one control period under the held command (motors
  off until a good answer arrives) and repeats. PX4 needs these sensors to boot; a peer that
  answers at once never sees a freewheel step. A state message (HIL_STATE_QUATERNION,
  ODOMETRY) that SET_MESSAGE_INTERVAL turns on goes out at once for the sensors already sent, so
  a peer that answers on it can answer them.
- LOCKSTEP: a HIL_ACTUATOR_CONTROLS answering the current sensors (time_usec equal to theirs) is
  applied, the plant advances exactly one control period (its physics substeps inside), and the
  sensors for the new time go out. Answers stamped otherwise are held as the command but never
  step the plant. The wait is bounded and logged every lockstep_log_s with what the simulator
  waits for. At lockstep entry the noise generator is reseeded and the message schedules restart,
  so a run is deterministic bit for bit from its first command. (If the vehicle starts in the air,
  or a disturbance depends on time, how long freewheel lasted still shows: the vehicle falls
  meanwhile, and the disturbance's clock is the simulator's.)
- Real time (lockstep off): wall-clock pacing at speed_factor, the last command held; after
  actuator_timeout_s without a good command the motors stop (STATUSTEXT, counted) and the
  vehicle falls to the ground. The socket is read before every step, so a simulator behind the
  clock still steps on the newest answer; more than one period behind (a stalled process), it
  slips, letting simulated time fall behind the wall clock, rather than stepping on without
  the peer. A step whose held command answers older sensors than its own is late: the session's
  late steps and slip are logged when it ends.
When the peer closes, vanishes or stops reading (a send blocked for SEND_TIMEOUT_S), the
simulator returns to LISTEN; the next connection starts a fresh flight (on_reconnect = "fresh")
or resumes this one ("resume"); a second autopilot while one is served is told so and closed.
Bad input (garbage, CRC errors, truncated frames, unknown messages, NaN/inf or out-of-range
controls, stale answers, floods) is counted, logged once per kind and then at most every 5 s,
reported to the peer by STATUSTEXT, and never stops the simulator.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import select
import socket
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

# pymavlink sends MAVLink 1 unless told otherwise at import (DESIGN.md pitfalls); importing the
# v20 dialect directly gives MAVLink 2 framing (0xFD) regardless of the environment.
from pymavlink.dialects.v20 import common as mavlink2

from quadlink.common import fastpath
from quadlink.common import mavlink_codec as codec
from quadlink.common.faults import FaultLog
from quadlink.common.frames import WireState
from quadlink.common.poll import Poller
from quadlink.common.wire import pack
from quadlink.sitl import kernel, period, truth
from quadlink.sitl.config import SimulatorSettings
from quadlink.sitl.disturbances import make_disturbance
from quadlink.sitl.dynamics import State
from quadlink.sitl.period import Period, Sensed
from quadlink.sitl.plant import plant_advance
from quadlink.sitl.sensors import gps_reading, true_readings, with_noise
from quadlink.sitl.truth import Truth

log = logging.getLogger("quadlink.sitl")

# pymavlink's numbers under the short names this module reads them by
MAV_AUTOPILOT_PX4 = mavlink2.MAV_AUTOPILOT_PX4
MAV_AUTOPILOT_INVALID = mavlink2.MAV_AUTOPILOT_INVALID
MAV_TYPE_GENERIC = mavlink2.MAV_TYPE_GENERIC
SIM_COMPONENT = 51  # the simulator's component id (outside PX4's and MAVSDK's own)
MSG_SYSTEM_TIME, MSG_HIL_GPS = mavlink2.MAVLINK_MSG_ID_SYSTEM_TIME, mavlink2.MAVLINK_MSG_ID_HIL_GPS
MSG_HIL_STATE_QUATERNION = mavlink2.MAVLINK_MSG_ID_HIL_STATE_QUATERNION
MSG_ODOMETRY = mavlink2.MAVLINK_MSG_ID_ODOMETRY
MAV_CMD_SET_MESSAGE_INTERVAL = mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL
MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED = mavlink2.MAV_RESULT_ACCEPTED, mavlink2.MAV_RESULT_DENIED
MAV_RESULT_UNSUPPORTED = mavlink2.MAV_RESULT_UNSUPPORTED
MAV_SEVERITY_CRITICAL, MAV_SEVERITY_WARNING = (mavlink2.MAV_SEVERITY_CRITICAL,
                                               mavlink2.MAV_SEVERITY_WARNING)  # fmt: skip

FIRST_ANSWER_WAIT_S = 1.0  # the first sensors of a connection wait this long for an answer
RESEND_AFTER_S = 0.05  # an overdue answer after bad bytes (TCP): resynchronise and resend
UDP_RESEND_AFTER_S = 0.5  # an overdue answer over UDP (a datagram may be lost): resend
SEND_TIMEOUT_S = 2.0  # a peer that does not read for this long is gone


class TcpLink:
    """The accepted TCP connection: TCP_NODELAY, sends time out after SEND_TIMEOUT_S."""

    def __init__(self, sock: socket.socket) -> None:
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.settimeout(SEND_TIMEOUT_S)  # recv only runs after select: this bounds sendall
        self.sock = sock

    def fileno(self) -> int:
        return self.sock.fileno()

    def recv(self) -> bytes:
        """What arrived; b"" when the peer closed."""
        return self.sock.recv(65536)

    def send(self, data: bytes) -> None:
        self.sock.sendall(data)

    def close(self) -> None:
        self.sock.close()


class UdpLink:
    """UDP with one peer: datagrams from anyone else are counted and dropped."""

    def __init__(self, sock: socket.socket, peer: tuple[str, int], first: bytes,
                 faults: FaultLog) -> None:  # fmt: skip
        self.sock, self.peer, self.faults = sock, peer, faults
        self.pending = [first] if first else []

    def fileno(self) -> int:
        return self.sock.fileno()

    def recv(self) -> bytes:
        """One datagram from the peer, or b"" (UDP has no close: see udp_idle_s)."""
        if self.pending:
            return self.pending.pop()
        data, addr = self.sock.recvfrom(65536)
        if addr != self.peer:
            self.faults("foreign datagram", f"from {addr[0]}:{addr[1]}, serving {self.peer}")
            return b""
        return data

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.peer)

    def close(self) -> None:
        """The UDP socket outlives the session."""


@dataclass
class Flight:
    """The simulated vehicle between sessions: plant state, rotors, time."""

    t_us: int = 0
    s: State = field(default_factory=State)
    w: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)  # actual rotor speeds
    u: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)  # held motor commands in [0, 1]


class Session:
    """One connected autopilot. Owns the link; the flight outlives it."""

    def __init__(
        self,
        link: TcpLink | UdpLink,
        flight: Flight,
        cfg: SimulatorSettings,
        faults: FaultLog,
        stop: Callable[[], bool],
        listener: socket.socket | None = None,
    ) -> None:
        self.link, self.flight, self.cfg, self.faults, self.stop = link, flight, cfg, faults, stop
        self.listener = listener  # TCP: to turn a second autopilot away while this one flies
        self.udp = isinstance(link, UdpLink)
        sc = cfg.sitl
        self.mav = mavlink2.MAVLink(None, srcSystem=sc.sysid, srcComponent=SIM_COMPONENT)
        self.mav.robust_parsing = True
        self.rx = fastpath.Receiver(self.mav)  # HIL_ACTUATOR_CONTROLS by the fast path
        self.poller = Poller(sc.spin_us * 1e-6)
        self.home = sc.home
        self.dt_us = cfg.sim.control_dt_us
        self.d = make_disturbance(cfg.disturbance, cfg.plant)
        self.truth_of = Truth(cfg.plant, cfg.rotor)
        self.period = Period(cfg.plant, cfg.rotor, cfg.sim.physics_dt_us, cfg.sim.substeps,
                             sc.mag_field_ned_gauss, sc.home.alt_m)  # fmt: skip
        self.sensed: Sensed | None = None  # what the last step's period gave, at flight.t_us
        self.peer_autopilot: int | None = None
        self.intervals_us = self.default_intervals()
        self.next_us: dict[int, int] = {}
        self.inbox: list = []
        self.out = bytearray()
        self.texts = bytearray()  # STATUSTEXT waits for the end of a burst
        self.last_burst = b""  # the last step's sensor messages, for a resend
        self.lost_frame = False  # bad bytes seen since the last step
        self.sent_at = 0.0  # perf_counter when this step's HIL_SENSOR went out
        # Sensor out -> its answer in, per lockstep step: the last 100 000 (about 7 min at 250 Hz).
        self.round_trips_us: deque[float] = deque(maxlen=100_000)
        self.commands = 0
        self.answered_us = -1  # time_usec of the held command
        self.late_steps = 0  # real time: steps whose held command answers older sensors
        self.late_run = self.longest_late_run = 0  # consecutive late steps: now, the longest
        self.slipped_s = 0.0  # real time: how far simulated time fell behind the wall clock
        self.noise = cfg.sensor_noise
        self.rng = None if self.noise.off else np.random.default_rng(self.noise.seed)
        self.epoch_us = round(time.time() * 1e6) - flight.t_us  # for SYSTEM_TIME only
        self.last_rx = self.last_command_wall = time.monotonic()
        self.failsafe = False
        self.open = True
        flight.u = (0.0, 0.0, 0.0, 0.0)  # a resumed flight does not fly the last peer's command

    def default_intervals(self) -> dict[int, int]:
        """Message periods [us] before any SET_MESSAGE_INTERVAL (-1: not sent)."""
        sc = self.cfg.sitl
        return {MSG_HIL_STATE_QUATERNION: sc.state_interval_us, MSG_ODOMETRY: -1,
                MSG_SYSTEM_TIME: 1_000_000, MSG_HIL_GPS: round(1e6 / sc.gps_rate_hz)}  # fmt: skip

    # ------------------------------------------------------------ wire
    def send(self, name: str, fields: dict) -> None:
        """Encode one message into the outgoing buffer (flush() sends it)."""
        self.out += fastpath.encode(name, fields, self.mav)

    def flush(self) -> None:
        """Send the buffered messages, then any STATUSTEXT, in one write; a failed or blocked
        send ends the session."""
        if not (self.out or self.texts):
            return  # every receive() ends here: most have nothing to send
        data = bytes(self.out + self.texts)
        self.out, self.texts = bytearray(), bytearray()
        if data and self.open:
            try:
                self.link.send(data)
            except OSError as e:  # socket.timeout included: the peer stopped reading
                self._close(f"send failed: {e or type(e).__name__}")

    def statustext(self, severity: int, text: str) -> None:
        """STATUSTEXT to the peer (50 characters, as MAVLink allows), after the current burst."""
        msg = mavlink2.MAVLink_statustext_message(severity, text[:50].encode(), 0, 0)
        self.texts += pack(msg, self.mav)

    def fault(self, kind: str, detail: str) -> None:
        """Count, log (rate-limited) and report a fault to the peer."""
        if self.faults(kind, detail):
            self.statustext(MAV_SEVERITY_WARNING, f"sitl: {kind}")

    def _close(self, reason: str) -> None:
        if self.open:
            self.open = False
            rt = sorted(self.round_trips_us)
            stats = ""
            if rt:
                stats = (
                    f"; {self.commands} steps commanded, round trip sensor out -> command in "
                    f"p50 {rt[len(rt) // 2]:.0f} us, p99 {rt[int(len(rt) * 0.99)]:.0f} us"
                )
            if not self.cfg.sitl.lockstep:
                stats += (f"; real time: {self.late_steps} late steps (at most "
                          f"{self.longest_late_run} in a row), "
                          f"slipped {self.slipped_s:.3f} s")  # fmt: skip
            log.info("peer gone (%s)%s; back to listening", reason, stats)

    def receive(self, timeout_s: float) -> None:
        """Read what arrives within timeout_s and handle it (answers queue up in self.inbox)."""
        if self.udp and time.monotonic() - self.last_rx > self.cfg.sitl.udp_idle_s:
            self._close(f"nothing from the UDP peer for {self.cfg.sitl.udp_idle_s:g} s")
            return
        try:
            if self.udp and self.link.pending:  # type: ignore[union-attr]
                ready = [self.link]
            else:
                watch = [self.link] + ([self.listener] if self.listener is not None else [])
                ready = self.poller.wait(watch, timeout_s)
            if self.listener is not None and self.listener in ready and self.link not in ready:
                # A new connection: if the current peer has just closed, its end of stream is
                # about to arrive; give it a moment before turning the newcomer away.
                ready, _, _ = select.select([self.link], [], [], 0.05)
                if not ready:
                    self.refuse_second_autopilot()
                    return
            if self.link not in ready:
                return
            data = self.link.recv()
        except OSError as e:
            self._close(f"receive failed: {e}")
            return
        if not data:
            if not self.udp:
                self._close("closed by peer")
            return
        self.last_rx = time.monotonic()
        self.parse(data)
        self.flush()

    def refuse_second_autopilot(self) -> None:
        """One autopilot at a time: tell a second one so, and close it."""
        assert self.listener is not None
        try:
            conn, addr = self.listener.accept()
        except OSError:
            return
        self.faults("second autopilot refused", f"{addr[0]}:{addr[1]} while one is served")
        with conn:
            msg = mavlink2.MAVLink_statustext_message(
                MAV_SEVERITY_CRITICAL, b"sitl: busy, serving another autopilot", 0, 0
            )
            conn.settimeout(0.5)
            with contextlib.suppress(OSError):
                conn.sendall(pack(msg, self.mav))

    def parse(self, data: bytes) -> None:
        """Feed bytes to the MAVLink parser and handle every message they complete."""
        try:
            msgs = self.rx.parse(data)
        except Exception as e:  # pymavlink may raise on malformed frames even when robust
            self.fault("malformed frame", f"{type(e).__name__}: {e}")
            self.lost_frame = True
            self.resync()
            return
        for m in msgs:
            self.handle(m)

    def resync(self) -> None:
        """Drop the first byte the parser holds and parse the rest again.

        A stray frame start (0xFD and a length) makes the parser swallow what follows, real
        frames included, while it waits for a frame that never completes; called when an answer
        is overdue, this finds the frames inside.
        """
        held = self.rx.drain()
        if len(held) > 1:
            self.fault("resynchronised", f"{len(held)} held bytes parsed again, one dropped")
            self.parse(held[1:])

    def handle(self, m) -> None:
        """One incoming message."""
        name = m.get_type()
        if name == "BAD_DATA":
            reason = getattr(m, "reason", "")
            kind = "CRC error" if "crc" in reason.lower() else "garbage bytes"
            self.fault(kind, f"{reason or 'unparseable'}; {len(m.get_msgbuf())} bytes dropped")
            self.lost_frame = True
        elif name == "HIL_ACTUATOR_CONTROLS":
            if m.time_usec == self.flight.t_us and self.sent_at:
                self.round_trips_us.append((time.perf_counter() - self.sent_at) * 1e6)
            self.inbox.append(m)
        elif name == "HEARTBEAT":
            if self.peer_autopilot is None:
                log.info("peer heartbeat: autopilot %d, type %d, sysid %d", m.autopilot, m.type,
                         m.get_srcSystem())  # fmt: skip
            self.peer_autopilot = m.autopilot
            if m.autopilot == MAV_AUTOPILOT_PX4 and self.intervals_us[MSG_ODOMETRY] >= 0:
                self.intervals_us[MSG_ODOMETRY] = -1
                log.info("peer is PX4: ODOMETRY stopped (PX4 would fuse it as vision)")
        elif name == "COMMAND_LONG":
            self.on_command_long(m)
        else:
            self.fault("unhandled message", name)

    def on_command_long(self, m) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL; anything else is answered UNSUPPORTED."""
        result, was = MAV_RESULT_UNSUPPORTED, 0
        if m.command == MAV_CMD_SET_MESSAGE_INTERVAL:
            msg_id, interval = m.param1, m.param2
            if not (math.isfinite(msg_id) and math.isfinite(interval)):
                result = MAV_RESULT_DENIED
            elif int(msg_id) not in self.intervals_us:
                result = MAV_RESULT_UNSUPPORTED
            elif int(msg_id) == MSG_ODOMETRY and self.peer_autopilot == MAV_AUTOPILOT_PX4:
                result = MAV_RESULT_DENIED
            else:
                msg_id, interval = int(msg_id), int(interval)
                was = self.intervals_us[msg_id]
                self.intervals_us[msg_id] = (
                    self.default_intervals()[msg_id] if interval == 0 else max(-1, interval)
                )
                self.next_us.pop(msg_id, None)
                result = MAV_RESULT_ACCEPTED
                log.info("message %d interval set to %d us", msg_id, self.intervals_us[msg_id])
        self.send("command_ack", dict(command=m.command, result=result, progress=0,
                                      result_param2=0, target_system=m.get_srcSystem(),
                                      target_component=m.get_srcComponent()))  # fmt: skip
        if (
            result == MAV_RESULT_ACCEPTED
            and was < 0
            and msg_id in (MSG_HIL_STATE_QUATERNION, MSG_ODOMETRY)
            and self.sent_at
        ):
            # A state message just turned on goes out at once for the sensors already sent: a
            # peer that answers on it answers them, rather than the simulator stepping (in
            # freewheel) or waiting (in lockstep) without it.
            self.due(msg_id)
            self.send_state(msg_id, self.truth())

    # ------------------------------------------------------------ plant
    def apply(self, m) -> bool:
        """Take a HIL_ACTUATOR_CONTROLS as the held command; False if rejected."""
        cmd = codec.decode_actuator_controls(m.controls, m.mode)
        if cmd.u is None:  # rejected: it holds off nothing, the failsafe timer included
            self.fault("non-finite controls", f"HIL_ACTUATOR_CONTROLS.controls[0..3] = "
                       f"{list(m.controls)[:4]}: rejected, holding last command")  # fmt: skip
            return False
        if cmd.clamped:
            self.fault(
                "controls out of [0, 1]",
                f"HIL_ACTUATOR_CONTROLS.controls[0..3] = {list(m.controls)[:4]}: clamped",
            )
        self.last_command_wall = time.monotonic()
        self.answered_us = m.time_usec
        if self.failsafe:
            self.failsafe = False
            log.info("actuator commands are back: failsafe cleared")
        if not cmd.armed and any(cmd.u):
            # PX4 sends zeros while disarmed; a disarmed vehicle's motors do not turn.
            self.fault("controls while disarmed", "mode without SAFETY_ARMED: motors off")
            self.flight.u = (0.0,) * len(cmd.u)
            return True
        self.flight.u = cmd.u
        return True

    def step(self) -> None:
        """Advance the plant one control period under the held command (ZOH)."""
        f, c = self.flight, self.cfg
        w_max = c.rotor.omega_max
        w_cmd = tuple([ui * w_max for ui in f.u])
        t_end = f.t_us + self.dt_us
        self.sensed = self.period(f.s, w_cmd, f.t_us, t_end, self.d)
        if self.sensed is None:
            f.s, f.w = plant_advance(f.s, f.w, w_cmd, f.t_us, c.sim.physics_dt_us,  # type: ignore[arg-type]
                                     c.sim.substeps, c.plant, c.rotor, self.d)  # fmt: skip
        else:
            f.s, f.w = self.sensed[0], self.sensed[1]
        f.t_us = t_end
        self.lost_frame = False

    def due(self, msg_id: int) -> bool:
        """Whether the message with this id is due at the current time (its interval)."""
        interval = self.intervals_us[msg_id]
        if interval < 0:
            return False
        t = self.flight.t_us
        if t >= self.next_us.get(msg_id, t):
            self.next_us[msg_id] = t + max(interval, 1)
            return True
        return False

    def send_sensors(self) -> None:
        """HIL_SENSOR first (as Gazebo sends it: PX4 stamps what follows with the time it sets),
        then HIL_GPS, HIL_STATE_QUATERNION, ODOMETRY and SYSTEM_TIME when due."""
        f, c = self.flight, self.cfg
        if self.sensed is not None and self.sensed[0] is f.s:  # the last step's, of this state
            _, _, w, perfect = self.sensed
        else:
            w = self.truth()
            perfect = true_readings(w, c.sitl.mag_field_ned_gauss, self.home.alt_m)
        readings = with_noise(perfect, self.noise, self.rng)  # the sensors read w with noise
        self.send("hil_sensor", codec.hil_sensor(f.t_us, readings))
        if self.due(MSG_HIL_GPS):
            p_ned, v_ned = gps_reading(w, self.noise, self.rng)
            fields, clips = codec.hil_gps(f.t_us, w, self.home, p_ned=p_ned, v_ned=v_ned)
            if clips:
                self.fault("int16 clipped", "HIL_GPS velocity beyond 327 m/s")
            self.send("hil_gps", fields)
        for msg_id in (MSG_HIL_STATE_QUATERNION, MSG_ODOMETRY):
            if self.due(msg_id):
                self.send_state(msg_id, w)
        if self.due(MSG_SYSTEM_TIME):
            self.send("system_time", dict(time_unix_usec=self.epoch_us + f.t_us,
                                          time_boot_ms=f.t_us // 1000))  # fmt: skip
        self.last_burst = bytes(self.out)
        self.flush()
        self.sent_at = time.perf_counter()

    def truth(self) -> WireState:
        """The current state as the wire carries it (ground truth, before sensor noise)."""
        f = self.flight
        return self.truth_of(f.s, f.w, self.d(f.t_us * 1e-6))

    def send_state(self, msg_id: int, w: WireState) -> None:
        """HIL_STATE_QUATERNION or ODOMETRY of the current time."""
        t = self.flight.t_us
        if msg_id == MSG_ODOMETRY:
            self.send("odometry", codec.odometry(t, w))
            return
        fields, clips = codec.hil_state_quaternion(t, w, self.home)
        if clips:
            self.fault("int16 clipped", "HIL_STATE_QUATERNION velocity or acceleration")
        self.send("hil_state_quaternion", fields)

    def resend(self, why: str) -> None:
        """The last step's sensor messages again, byte for byte (same time, same noise)."""
        self.fault("sensors resent", f"{why}, t = {self.flight.t_us} us")
        self.out += self.last_burst
        self.flush()

    def heartbeat(self) -> None:
        """HEARTBEAT of the simulator: MAV_TYPE_GENERIC, MAV_AUTOPILOT_INVALID (not a vehicle)."""
        self.send("heartbeat", dict(type=MAV_TYPE_GENERIC, autopilot=MAV_AUTOPILOT_INVALID,
                                    base_mode=0, custom_mode=0, system_status=4,
                                    mavlink_version=3))  # fmt: skip
        self.flush()

    # ------------------------------------------------------------ state machine
    def period_wall_s(self) -> float:
        """One control period of wall time at the speed factor."""
        return self.dt_us * 1e-6 / self.cfg.sitl.speed_factor

    def run(self) -> None:
        """CONNECTED -> FREEWHEEL -> LOCKSTEP (or real time) until the peer goes away."""
        sc = self.cfg.sitl
        log.info("peer connected; freewheeling at t = %.3f s until the first "
                 "HIL_ACTUATOR_CONTROLS", self.flight.t_us * 1e-6)  # fmt: skip
        self.heartbeat()
        next_heartbeat = time.monotonic() + 1.0
        self.send_sensors()
        wait = max(self.period_wall_s(), FIRST_ANSWER_WAIT_S)
        while self.open and not self.stop():
            deadline = time.monotonic() + wait
            wait = self.period_wall_s()
            # Only an answer to these sensors ends the wait early; older ones are held below.
            while self.open and time.monotonic() < deadline and not self._answered():
                self.receive(deadline - time.monotonic())
            if self._answered():
                break
            for m in self.inbox:  # answers to earlier sensors: held, not stepped
                self.apply(m)
            self.inbox.clear()
            self.step()
            self.send_sensors()
            if time.monotonic() >= next_heartbeat:
                self.heartbeat()
                next_heartbeat += 1.0
        if not self.open or self.stop():
            return
        # Lockstep entry: what freewheel drew or scheduled depends on how long the peer took to
        # answer; restart both so the run is the same from here, whatever that time was.
        self.rng = None if self.noise.off else np.random.default_rng(self.noise.seed)
        self.next_us.clear()
        log.info(
            "first HIL_ACTUATOR_CONTROLS at t = %.3f s: %s",
            self.flight.t_us * 1e-6,
            "lockstep" if sc.lockstep else f"real time x{sc.speed_factor:g}",
        )
        if sc.lockstep:
            self.lockstep()
        else:
            self.real_time()

    def _answered(self) -> bool:
        """An answer to the current sensors is in the inbox."""
        t = self.flight.t_us
        return any(m.time_usec == t for m in self.inbox)

    def wait_for_answer(self) -> bool:
        """Lockstep: wait until an answer is in the inbox; False if the session ended."""
        sc = self.cfg.sitl
        t0 = time.monotonic()
        next_log, next_resend = sc.lockstep_log_s, RESEND_AFTER_S
        while self.open and not self.inbox and not self.stop():
            waited = time.monotonic() - t0
            self.receive(min(0.1, max(0.0, min(next_log, next_resend) - waited)))
            waited = time.monotonic() - t0
            if self.inbox:
                break
            if waited >= next_resend:
                if self.udp:
                    self.resend("UDP answer overdue")
                    next_resend = waited + UDP_RESEND_AFTER_S
                elif self.lost_frame or self.rx.held() > 0:
                    # After bad bytes the answer may have been swallowed by a broken frame.
                    self.resync()
                    if not self.inbox:
                        self.resend("answer overdue after bad bytes")
                    self.lost_frame = False
                    next_resend = waited + RESEND_AFTER_S
                else:
                    next_resend = waited + RESEND_AFTER_S
            if waited >= next_log:
                log.warning("lockstep: simulator waiting %.1f s for HIL_ACTUATOR_CONTROLS "
                            "answering HIL_SENSOR t = %d us from the autopilot", waited,
                            self.flight.t_us)  # fmt: skip
                next_log += sc.lockstep_log_s
            if sc.lockstep_timeout_s > 0.0 and waited >= sc.lockstep_timeout_s:
                self.statustext(MAV_SEVERITY_CRITICAL, "sitl: lockstep peer stalled")
                self.flush()
                self._close(f"no HIL_ACTUATOR_CONTROLS for {waited:.1f} s")
        return self.open and bool(self.inbox)

    def lockstep(self) -> None:
        """One plant step per HIL_ACTUATOR_CONTROLS answering the current sensors."""
        next_heartbeat = time.monotonic() + 1.0
        while self.open and not self.stop():
            if not self.inbox and not self.wait_for_answer():
                continue
            m = self.inbox.pop(0)
            self.apply(m)
            if m.time_usec != self.flight.t_us:
                # An answer to other sensors (old ones, a flood, a peer that does not stamp):
                # its command is held, but only the answer to the current sensors steps.
                self.fault("stale HIL_ACTUATOR_CONTROLS", f"time_usec {m.time_usec} is not the "
                           f"sensors' {self.flight.t_us}: held, not stepped")  # fmt: skip
                continue
            self.step()
            self.commands += 1
            self.send_sensors()
            if time.monotonic() >= next_heartbeat:
                self.heartbeat()
                next_heartbeat = time.monotonic() + 1.0

    def real_time(self) -> None:
        """Wall-clock pacing at the speed factor, last command held, actuator-timeout failsafe;
        late steps counted, a stall slipped (module docstring)."""
        sc = self.cfg.sitl
        period = self.period_wall_s()
        next_tick = time.monotonic()
        next_heartbeat = next_tick + 1.0
        while self.open and not self.stop():
            self.receive(0.0)  # behind the clock the wait below is skipped: read anyway
            while self.inbox:
                if self.apply(self.inbox.pop(0)):
                    self.commands += 1
            now = time.monotonic()
            if not self.failsafe and now - self.last_command_wall > sc.actuator_timeout_s:
                self.failsafe = True
                self.flight.u = (0.0, 0.0, 0.0, 0.0)
                self.faults("actuator timeout", f"no good HIL_ACTUATOR_CONTROLS for "
                            f"{sc.actuator_timeout_s:g} s: motors off")  # fmt: skip
                self.statustext(MAV_SEVERITY_CRITICAL, "sitl: actuator timeout, motors off")
            if self.answered_us != self.flight.t_us and not self.failsafe:
                self.late_steps += 1
                self.late_run += 1
                self.longest_late_run = max(self.longest_late_run, self.late_run)
            else:
                self.late_run = 0
            self.step()
            self.send_sensors()
            if now >= next_heartbeat:
                self.heartbeat()
                next_heartbeat += 1.0
            next_tick += period
            if next_tick < now - period:  # stalled: a burst of steps would fly without the peer
                self.slipped_s += now - next_tick
                next_tick = now
            while self.open and time.monotonic() < next_tick:
                self.receive(next_tick - time.monotonic())


def parse_host_port(text: str) -> tuple[str, int]:
    """'host:port' -> (host, port)."""
    host, _, port = text.rpartition(":")
    return host or "127.0.0.1", int(port)


class Simulator:
    """LISTEN: serve one autopilot at a time on 4560 + instance, until stopped."""

    def __init__(self, cfg: SimulatorSettings) -> None:
        self.cfg = cfg
        t0 = time.perf_counter()
        codes = {kernel.warm(), truth.warm(), period.warm()}  # one, unless a compile failed
        log.info("plant: %s (%.2f s)", ", ".join(sorted(codes)), time.perf_counter() - t0)
        self.faults = FaultLog(log=log)
        self.flight = Flight()
        self.sessions = 0
        self._stop = False
        self.listener: socket.socket | None = None

    def stop(self) -> None:
        """Ask serve_forever to return (from a signal handler or another thread)."""
        self._stop = True

    def bind(self) -> int:
        """Open the listening socket; returns the port (useful with port_base 0 in tests)."""
        sc = self.cfg.sitl
        udp = sc.transport == "udp"
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM if udp else socket.SOCK_STREAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind((sc.bind, sc.port))
        if not udp:
            s.listen(1)
        self.listener = s
        return s.getsockname()[1]

    def _next_link(self) -> TcpLink | UdpLink | None:
        """The next peer: an accepted TCP connection, the configured UDP peer, or the sender of
        the next UDP datagram."""
        assert self.listener is not None
        sc = self.cfg.sitl
        if sc.transport == "udp" and sc.udp_peer:
            # PX4's UDP mode (simulator_mavlink -u) binds and waits: the simulator speaks first.
            return UdpLink(self.listener, parse_host_port(sc.udp_peer), b"", self.faults)
        ready, _, _ = select.select([self.listener], [], [], 0.2)
        if not ready:
            return None
        try:
            if sc.transport == "udp":
                data, addr = self.listener.recvfrom(65536)
                log.info("UDP peer %s:%d", *addr)
                return UdpLink(self.listener, addr, data, self.faults)
            conn, addr = self.listener.accept()
        except OSError as e:
            self.faults("accept failed", str(e))
            return None
        log.info("connection %d from %s:%d", self.sessions + 1, *addr)
        return TcpLink(conn)

    def serve_forever(self) -> None:
        """Accept, run the session, return to listening; until stop()."""
        if self.listener is None:
            self.bind()
        assert self.listener is not None
        sc = self.cfg.sitl
        log.info("sitl instance %d listening on %s://%s:%d (sysid %d, %s)", sc.instance,
                 sc.transport, sc.bind, self.listener.getsockname()[1], sc.sysid,
                 "lockstep" if sc.lockstep else f"real time x{sc.speed_factor:g}")  # fmt: skip
        try:
            while not self._stop:
                link = self._next_link()
                if link is None:
                    continue
                if sc.on_reconnect == "fresh" or self.sessions == 0:
                    x, y, z, psi = sc.initial
                    # Time starts one period after zero: PX4 treats time_usec = 0 as "no time
                    # yet" and falls back to wall-clock sleeps.
                    self.flight = Flight(
                        t_us=self.cfg.sim.control_dt_us, s=State(x=x, y=y, z=z, psi=psi)
                    )
                self.sessions += 1
                tcp_listener = self.listener if isinstance(link, TcpLink) else None
                session = Session(link, self.flight, self.cfg, self.faults, lambda: self._stop,
                                  tcp_listener)  # fmt: skip
                try:
                    session.run()
                except Exception:  # a bug must not take the simulator down with the session
                    self.faults("session error", "unexpected exception, see the traceback")
                    log.exception("session %d ended by an unexpected error", self.sessions)
                finally:
                    link.close()
        finally:
            self.listener.close()
            self.listener = None


def speed_factor_from_env(default: float) -> float:
    """PX4_SIM_SPEED_FACTOR, as PX4's scripts and simulators honour it; default if unset."""
    text = os.environ.get("PX4_SIM_SPEED_FACTOR")
    if not text:
        return default
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"PX4_SIM_SPEED_FACTOR = {text!r}: must be a number > 0")
    return v
