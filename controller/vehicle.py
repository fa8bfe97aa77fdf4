"""The controller as a MAVLink vehicle: its links, its event loop, and the wiring between the
pieces PX4 would call its modules. I/O shell.

Two links: the HIL link to the simulator (controller.hil: one HIL_ACTUATOR_CONTROLS per
HIL_SENSOR, as PX4's simulator_mavlink) and the vehicle link to ground stations (VehicleLink:
UDP, MAVLink 2, system id 1 + instance, component 1; it sends to a configured address, the
bridge at 127.0.0.1:14590 + instance by default, and answers every sender where its packets
come from). What each part decides lives in its own module:

  controller.commander       when it may arm, what each failsafe does (pure)
  controller.modes           the flight modes and what each flies (pure)
  controller.setpoints       offboard setpoints from their messages (pure)
  controller.commands        COMMAND_LONG/INT as one value, the guided commands' targets (pure)
  controller.vehicle_commands  the command table: one handler per MAV_CMD, the ACK's result
  controller.streams         the telemetry table: one encoder per message, default rates
  controller.receiver        the message table: one handler per ground-station message
  controller.param_service   the parameter protocol and what each parameter sets
  controller.mission_link    the mission protocol (missions, fences, rally points)
  controller.navigator       what the vehicle does with them: missions, returns
  controller.flight          the control laws and allocation of one period (pure)

Telemetry runs on wall time, so ground stations see the vehicle whatever the simulator's pace;
HEARTBEAT also goes at once when the vehicle arms, disarms or changes mode (in lockstep at 25x,
PX4's 10 s of COM_DISARM_PRFLT pass in 0.4 s of wall time, between two scheduled ones).
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import socket
import struct
import time
from collections import Counter
from collections.abc import Callable
from functools import partial
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

from quadlink.common import keyfile, wire
from quadlink.common import signing as sg
from quadlink.common.faults import FaultLog
from quadlink.common.frames import Home
from quadlink.common.poll import Poller
from quadlink.common.shell import resolved
from quadlink.common.version import VERSION
from quadlink.common.wire import header, is_bad, pack
from quadlink.controller import (
    battery,
    calibration,
    commander,
    failures,
    flight,
    geofence,
    hil,
    mission_link,
    modes,
    navigator,
    param_service,
    receiver,
    streams,
)
from quadlink.controller.config import ControllerSettings
from quadlink.controller.hil import GroundTruth, HilLink, SensorEstimate
from quadlink.controller.param_service import ParamService
from quadlink.controller.params import VehicleConfig
from quadlink.controller.references import Ref, Trajectory

log = logging.getLogger("quadlink.vehicle")

# A connected simulator that sends nothing for this long is gone: a network cut or a frozen host
# closes no socket, and a simulator, lockstep or not, never waits on a vehicle that has answered.
SIM_SILENT_S = 3.0
HEARTBEAT_ID = mavlink2.MAVLINK_MSG_ID_HEARTBEAT


class VehicleLink:
    """UDP to ground stations: sends to `target` and to every address that has sent to it.
    With a signing key (quadlink.common.signing) it signs what it sends and refuses what the
    key does not let in, before any handler sees it."""

    def __init__(self, target: tuple[str, int], sysid: int,
                 signing: sg.Signing | None = None) -> None:  # fmt: skip
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("0.0.0.0", 0))
        self.sock.setblocking(False)
        self.peers: list[tuple[str, int]] = [resolved(*target)]
        self.mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1)
        # A parser without the key: signatures are checked by self.signing (pymavlink's own
        # check lets one forged frame lock a stream out: quadlink.common.signing).
        self.rx = wire.receiver()
        self.signing = signing if signing is not None else sg.Signing()
        self.truncated = 0  # datagrams that ended in a frame cut short (tests/test_fuzz.py)
        self.faults = FaultLog(log=log)  # messages a field of which does not fit

    def fileno(self) -> int:
        return self.sock.fileno()

    def send(self, msg) -> None:
        """Sign (with a key) and send; a message with a field out of its type's range (a state
        gone wild: an estimator fed garbage) is counted and not sent, never a crash."""
        sg.prepare(self.mav, self.signing, time.time())
        try:
            data = pack(msg, self.mav)
        except (struct.error, OverflowError, ValueError) as e:
            self.faults(f"unencodable {msg.get_type()}", str(e))
            return
        for peer in self.peers:
            with contextlib.suppress(OSError):  # a ground station not there yet
                self.sock.sendto(data, peer)

    def recv(self) -> list:
        """Every message waiting that signing lets in, from whoever sent it (its address
        becomes a peer). A message let in signed carries _quadlink_signed = True."""
        out = []
        while True:
            try:
                data, addr = self.sock.recvfrom(65536)
            except OSError:  # BlockingIOError included: nothing more waits
                return out
            if addr not in self.peers:
                self.peers.append(addr)
                log.info("ground station at %s:%d", *addr)
            msgs = self.rx.parse_buffer(data) or []
            if self.rx.buf_len() > 0:  # a datagram's cut frame must not swallow the next one
                self.truncated += 1
                self.rx = wire.receiver()
            for m in msgs:
                if is_bad(m):
                    continue
                frame = bytes(m.get_msgbuf())
                _, sysid, compid = header(m)
                if self.signing.check(frame, m.get_msgId(), sysid, compid) is None:
                    m._quadlink_signed = self.signing.on and sg.is_signed(frame)
                    out.append(m)

    def close(self) -> None:
        self.sock.close()


@dataclasses.dataclass
class SimLink:
    """What the vehicle knows of its simulator link [s, time.monotonic]."""

    last_sensor_wall: float = -math.inf  # the last HIL_SENSOR
    heard_wall: float = 0.0  # the last bytes
    # Whether this link has carried sensors, and whether an earlier one was lost: a connection
    # is not the simulator back (a frozen host's kernel still accepts it).
    heard: bool = False
    lost: bool = False


class VehicleProcess:
    """The event loop: HIL steps as they come, ground-station traffic, wall-time telemetry."""

    def __init__(self, hil: HilLink | None, vlink: VehicleLink, laws: flight.Laws, scenario: str,
                 cfg: ControllerSettings, dt_us: int, home: Home,
                 source: GroundTruth | SensorEstimate) -> None:  # fmt: skip
        self.hil, self.vlink, self.laws, self.cfg = hil, vlink, laws, cfg
        self.sysid = vlink.mav.srcSystem
        self.scenario_name = scenario
        self.scenario: Trajectory = cfg.scenario(scenario)[0]
        self.dt_us, self.home, self.source = dt_us, home, source
        self.v = modes.Vehicle()
        self.s: tuple[float, ...] | None = None  # the latest state
        self.t = 0.0  # sim time of the latest state [s]
        self.c = None  # control state
        self.overruns = 0  # a plug-in law's periods running longer than the period
        self.sensor_t: int | None = None  # the sensors waiting for their answer
        # The simulator's last HIL_SENSOR and HIL_GPS, for the streams that relay them.
        self.imu = self.gps = None
        self.offsets = calibration.NONE  # what PREFLIGHT_CALIBRATION found, applied to
        self.cal: calibration.Run | None = None  # HIL_SENSOR as it comes; one under way
        self.sim = SimLink(heard_wall=time.monotonic())
        self.inputs = receiver.Inputs()
        self.latched = commander.Latched()
        self.poller = Poller(cfg.sitl.spin_us * 1e-6)  # a lockstep simulator's sensors
        self.schedule = streams.Schedule()
        self.boot = time.monotonic()
        self.after_ack: list[Callable[[], object]] = []  # what a command's ACK is followed by
        # The last period's: the law's internals by name, and what else QL_LAWS carries.
        self.internals: tuple[tuple[str, float], ...] = ()
        self.debug: tuple[float, ...] | None = None
        self.ref: Ref | None = None  # the last period's reference
        self.last_u: tuple[float, ...] = (0.0,) * 4  # the last motor command sent
        self.failsafe, self.battery_cfg = cfg.failsafe, cfg.battery
        self.battery = battery.Battery()
        self.vehicle_cfg = cfg.vehicle  # MIS_TAKEOFF_ALT and COM_DISARM_PRFLT change it
        # DO_CHANGE_SPEED's speeds until disarmed (ephemeral, as PX4's): cruise, climb, descent
        self.speed_override: dict[str, float] = {}
        self.autopilot = (mavlink2.MAV_AUTOPILOT_PX4 if cfg.vehicle.autopilot == "px4"
                          else mavlink2.MAV_AUTOPILOT_GENERIC)  # fmt: skip
        self.shown: tuple[bool, int] | None = None  # (armed, custom_mode) of the last HEARTBEAT
        self.zones: tuple[geofence.Zone, ...] = ()  # the uploaded fence, in the paper's frame
        self.rally: tuple[tuple[float, float], ...] = ()
        self.failures = failures.NONE  # what MAV_CMD_INJECT_FAILURE failed
        self.held: dict[int, tuple[float, ...]] = {}  # each failed sensor's last good sample
        ml = mission_link
        checks = {ml.MISSION_TYPE_MISSION: partial(navigator.check_mission, self),
                  ml.MISSION_TYPE_FENCE: geofence.check_fence,
                  ml.MISSION_TYPE_RALLY: geofence.check_rally}  # fmt: skip
        self.mission = ml.MissionProtocol(
            self.sysid, vlink.send, self.statustext, checks, partial(navigator.mission_busy, self),
            partial(navigator.set_mission_current, self),
            partial(navigator.on_list_changed, self))  # fmt: skip
        self.params = ParamService(vlink.send, self.statustext, partial(param_service.values, self),
                                   partial(param_service.apply, self))  # fmt: skip
        self.security = cfg.security
        self.key_file = Path(cfg.security.signing_key_file) if cfg.security.signing_key_file \
            else None  # fmt: skip
        self.refusals_said: Counter = Counter()  # the refusals the last STATUSTEXT counted
        self.refusals_wall = -math.inf  # when it went
        self.persisted_wall = time.monotonic()

    # ------------------------------------------------------------ HIL side
    def on_hil(self, msgs: list) -> None:
        """Message by message, not read by read: a controller behind the simulator (real time
        on a busy machine) gets several steps in one read, and each is controlled in turn."""
        for m in msgs:
            usable = not getattr(m, "_quadlink_bad", False)  # hil.unusable: timing only
            if m.get_type() == "HIL_SENSOR" and usable:  # failed and corrected before use
                self.fail_sensors(m)
                self.calibrate(m)
            if not (m.get_type() == "HIL_GPS" and self.failures.gps_off):
                self.source.on_message(m)  # the receiver off: nothing reaches the estimator
            if m.get_type() == "HIL_GPS":
                self.gps = m
            if m.get_type() == "HIL_SENSOR":
                if usable:
                    self.imu = m
                if self.sensor_t is not None:  # no state came for the previous one:
                    self.answer(self.sensor_t, self.last_u, self.v.armed)  # hold the command
                self.sensor_t = m.time_usec
                self.sim.last_sensor_wall = time.monotonic()
                if not self.sim.heard:  # sensors: the simulator itself (not a busy one's words)
                    self.sim.heard = True
                    if self.sim.lost:
                        self.sim.lost = False
                        self.statustext(mavlink2.MAV_SEVERITY_INFO, "simulator link back")
            if self.sensor_t is not None:
                self.control()

    def control(self) -> None:
        """The laws for the waiting sensors, once their state is in; answered. The modes move
        on by themselves (modes.update), the commander's failsafes act, then the mode flies."""
        assert self.sensor_t is not None
        s = self.source.state_for(self.sensor_t)
        if s is None:
            if isinstance(self.source, SensorEstimate) and self.source.e is None:
                self.answer(self.sensor_t, (0.0,) * 4, False)
                self.sensor_t = None
            return
        t_us, self.sensor_t = self.sensor_t, None
        self.s, self.t = s, t_us * 1e-6
        self.v, text, events = modes.update(self.v, s, self.t, self.flight_cfg)
        navigator.on_mission_events(self, events)
        if text:
            self.statustext(mavlink2.MAV_SEVERITY_INFO, text)
        if not self.v.armed:
            self.speed_override.clear()
            self.c, self.last_u = None, (0.0,) * 4
            self.answer(t_us, self.last_u, False)
            self.battery = battery.step(self.battery, (0.0,) * 4, self.laws.p.kb,
                                        self.dt_us * 1e-6, self.battery_cfg, False)  # fmt: skip
            return
        fence = self.fence  # one a period: the commander's and the steered modes'
        health = self.health(s, fence)
        self.latched, texts, action = commander.commander_step(
            self.v, self.latched, health, self.failsafe, self.battery_cfg)  # fmt: skip
        for severity, said in texts:
            self.statustext(severity, said)
        if action is not None:
            self.v = commander.act(action, self.v, s, self.t, self.flight_cfg, self.safe_point(s))
        self.fly(t_us, s, fence)

    def fly(self, t_us: int, s: tuple[float, ...], fence: geofence.Fence) -> None:
        """One period of the mode (modes.step): the laws track its reference, or the attitude
        loop flies the attitude its input asks for."""
        i, dt = self.inputs, self.dt_us * 1e-6
        inputs = modes.Inputs(i.setpoint, i.manual, i.target, self.latched.target_lost,
                              i.follow_bearing)  # fmt: skip
        period = modes.step(self.v, inputs, s, self.t, dt, self.flight_cfg, fence)
        self.v, i.follow_bearing = period.v, period.bearing
        if period.ref is None:
            sp = period.attitude
            assert sp is not None
            if period.climb_rate is not None:
                sp = sp._replace(thrust=flight.climb_thrust(self.laws, s, period.climb_rate))
            self.fly_attitude(t_us, s, sp)
            return
        law, t0 = self.laws, time.perf_counter()
        out, self.c, self.laws, failed = flight.guarded_step(law, s, period.ref, self.c, dt)
        if failed is None and law.family == "plugin":
            self.overruns, failed = flight.overran(self.overruns, time.perf_counter() - t0, dt,
                                                   self.failsafe.law_overrun_periods)  # fmt: skip
            if failed is not None:
                self.laws, self.c = flight.fallback_of(law), None
        if failed is not None:
            self.law_failed(law, failed, s)
        self.command_rotors(t_us, s, period.ref, out)

    def law_failed(self, law: flight.Laws, why: str, s: tuple[float, ...]) -> None:
        """A plug-in law failed: said (STATUSTEXT, log; the record has both), the built-in law
        flying, and [failsafe] law_failure_action taken."""
        action = self.failsafe.law_failure_action
        self.overruns = 0
        log.error("controller %s failed: %s; %s takes over, %s", law.kind, why, self.laws.kind,
                  action)  # fmt: skip
        self.statustext(mavlink2.MAV_SEVERITY_CRITICAL, f"Controller failed: {why}"[:50])
        self.statustext(mavlink2.MAV_SEVERITY_CRITICAL,
                        f"{self.laws.kind} took over: {action}")  # fmt: skip
        self.v = commander.act(action, self.v, s, self.t, self.flight_cfg, self.safe_point(s))

    def health(self, s: tuple[float, ...], fence: geofence.Fence) -> commander.Health:
        """What the commander judges by, now."""
        now, i = time.monotonic(), self.inputs

        def age(value: object, wall: float) -> float:
            return now - wall if value is not None else math.inf

        silent = None if i.gcs_heartbeat_wall is None else now - i.gcs_heartbeat_wall
        return commander.Health(self.battery_read.soc, not self.failures.gps_off,
                                geofence.breached(fence, s), silent,
                                age(i.setpoint, i.setpoint_wall), age(i.manual, i.manual_wall),
                                age(i.target, i.target_wall))  # fmt: skip

    def arming_refusal(self) -> str | None:
        sim_alive = time.monotonic() - self.sim.last_sensor_wall < commander.SIM_ALIVE_S
        return commander.arming_refusal(sim_alive, self.s, not self.failures.gps_off,
                                        self.outside_fence(), self.failures.missing)  # fmt: skip

    @property
    def battery_read(self) -> battery.Battery:
        """The pack as the vehicle reads it: empty while a battery failure is injected."""
        if self.failures.battery_empty:
            return battery.emptied(self.battery, self.battery_cfg)
        return self.battery

    def fail_sensors(self, m) -> None:
        """A HIL_SENSOR as the injected sensor failures give it (controller.failures), in
        place, where PX4's simulator_mavlink applies them: before everything that reads it.
        Each sensor's last sample is kept throughout, so that a failure holds the one before
        it."""
        fields = {k: getattr(m, k) for k in m.fieldnames}
        out, self.held = failures.sensor_sample(self.failures, fields, self.held,
                                                self.failsafe.failure_seed)  # fmt: skip
        if self.failures.sensors:
            for k, v in out.items():
                setattr(m, k, v)

    def calibrate(self, m) -> None:
        """A HIL_SENSOR: its raw readings to the calibration under way, then corrected in place
        by the offsets found (the estimator and HIGHRES_IMU read it so, as PX4's do)."""
        gyro, accel = (m.xgyro, m.ygyro, m.zgyro), (m.xacc, m.yacc, m.zacc)
        mag = (m.xmag, m.ymag, m.zmag)
        if self.cal is not None:
            self.cal, self.offsets, said = calibration.sample(
                self.cal, self.offsets, self.s, self.v.armed, gyro, accel, mag,
                self.cfg.sitl.mag_field_ned_gauss, self.laws.p.g)  # fmt: skip
            for failed, text in said:
                self.statustext(mavlink2.MAV_SEVERITY_CRITICAL if failed
                                else mavlink2.MAV_SEVERITY_INFO, text)  # fmt: skip
        if self.offsets is not calibration.NONE:
            (m.xgyro, m.ygyro, m.zgyro), (m.xacc, m.yacc, m.zacc), (m.xmag, m.ymag, m.zmag) = (
                calibration.correct(self.offsets, gyro, accel, mag))  # fmt: skip

    def fly_attitude(self, t_us: int, s: tuple[float, ...], sp: modes.AttitudeSetpoint) -> None:
        """An attitude setpoint, shaped (modes.follow_attitude): the law's attitude loop flies
        it (flight.attitude_step), the mode's reference follows the vehicle, and the position
        laws start afresh (bumpless) when a position setpoint or a mode takes over."""
        self.v = modes.follow_attitude(self.v, sp, s, self.dt_us * 1e-6,
                                       self.laws.attitude_wn)  # fmt: skip
        w_prev = tuple(u * self.laws.rotors.omega_max for u in self.last_u)
        jets = self.v.attitude_ref
        assert jets is not None
        try:
            out = flight.attitude_step(self.laws, s, *jets, sp.thrust, w_prev)
        except Exception as e:
            if self.laws.family != "plugin":
                raise
            law, self.laws = self.laws, flight.fallback_of(self.laws)
            out = flight.attitude_step(self.laws, s, *jets, sp.thrust, w_prev)
            self.law_failed(law, flight.failure_text(e), s)
        self.c = None
        self.command_rotors(t_us, s, modes.reference(self.v, s, self.t), out)

    def command_rotors(self, t_us: int, s: tuple[float, ...], ref: Ref, out) -> None:
        """Answer the sensors with this period's rotor commands; log the laws' internals; drain
        the battery by them."""
        self.ref = ref
        self.internals = tuple(zip(self.laws.internals, out.internals, strict=False))
        self.debug = (*out.U_asked, *out.attitude_d, *out.w, *s[:6], ref.x[0], ref.y[0],
                      ref.z[0], ref.psi[0])  # fmt: skip
        w = failures.rotor_speeds(self.failures, out.w, self.failsafe.motor_slow_thrust)
        self.last_u = tuple(wi / self.laws.rotors.omega_max for wi in w)
        self.answer(t_us, self.last_u, True)
        # The autopilot's model of its rotors (the nominal kb), as PX4's SITL battery.
        self.battery = battery.step(self.battery, w, self.laws.p.kb, self.dt_us * 1e-6,
                                    self.battery_cfg, True)  # fmt: skip

    def answer(self, t_us: int, u: tuple[float, ...], armed: bool) -> None:
        if self.hil is not None:
            self.hil.send_actuators(t_us, u, armed)

    @property
    def flight_cfg(self) -> VehicleConfig:
        """[vehicle] as flown: its speeds replaced by DO_CHANGE_SPEED's while armed."""
        if not self.speed_override:
            return self.vehicle_cfg
        return dataclasses.replace(self.vehicle_cfg, **self.speed_override)

    @property
    def fence(self) -> geofence.Fence:
        """The uploaded zones and the GF_MAX_* limits."""
        fs = self.failsafe
        return geofence.Fence(self.zones, fs.fence_radius_m, fs.fence_alt_m)

    def outside_fence(self) -> bool:
        return self.s is not None and commander.outside_fence(
            geofence.allows(self.fence, self.s), self.failsafe.fence_action)  # fmt: skip

    # ------------------------------------------------------------ ground stations
    def statustext(self, severity: int, text: str) -> None:
        log.info("%s", text)
        self.vlink.send(mavlink2.MAVLink_statustext_message(severity, text[:50].encode(), 0, 0))

    def report(self, refusal: str | None, done: str) -> int:
        """A command's outcome said: the refusal (DENIED) or what was done (ACCEPTED)."""
        if refusal is not None:
            self.statustext(mavlink2.MAV_SEVERITY_WARNING, refusal)
            return mavlink2.MAV_RESULT_DENIED
        self.statustext(mavlink2.MAV_SEVERITY_INFO, done)
        return mavlink2.MAV_RESULT_ACCEPTED

    # ------------------------------------------------------------ signing
    def signing_duties(self) -> None:
        """Say what signing refused since it last said (at most every refusal_report_s), and
        keep the key file's timestamp current (every persist_s)."""
        now, s = time.monotonic(), self.vlink.signing
        if s.refused != self.refusals_said and now - self.refusals_wall >= \
                self.security.refusal_report_s:  # fmt: skip
            new = s.refused - self.refusals_said
            self.refusals_said, self.refusals_wall = Counter(s.refused), now
            self.statustext(mavlink2.MAV_SEVERITY_WARNING, "signing refused " + ", ".join(
                f"{n} {why}" for why, n in sorted(new.items())))  # fmt: skip
            ms_boot = int((now - self.boot) * 1000) & 0xFFFFFFFF
            for why, name in sg.COUNTERS.items():  # every count, for the bridge's Zenoh
                self.vlink.send(mavlink2.MAVLink_named_value_int_message(
                    ms_boot, name.encode(), s.refused[why]))  # fmt: skip
        if s.on and now - self.persisted_wall >= self.security.persist_s:
            self.persist_signing()

    def persist_signing(self) -> None:
        """The key and our timestamp to the key file (when there is one)."""
        self.persisted_wall = time.monotonic()
        if self.key_file is not None:
            try:
                keyfile.write_key_file(self.key_file, self.vlink.signing)
            except OSError as e:
                log.error("signing key file %s: %s", self.key_file, e)

    # ------------------------------------------------------------ missions
    def return_to_launch(self, s: tuple[float, ...]) -> tuple[modes.Vehicle, str | None]:
        """RTL (a command, a mode, a failsafe) to the closest of home and the rally points."""
        return modes.return_to_launch(self.v, s, self.t, self.flight_cfg, self.safe_point(s))

    def safe_point(self, s: tuple[float, ...]) -> tuple[float, float]:
        """Where a return from s lands: the closest of home and the rally points."""
        return geofence.nearest_safe_point(s, self.rally)

    # ------------------------------------------------------------ telemetry
    def snapshot(self) -> streams.Snapshot:
        ms_boot = int((time.monotonic() - self.boot) * 1000) & 0xFFFFFFFF
        return streams.Snapshot(
            self.v, self.s, self.t, ms_boot, self.home, self.autopilot,
            self.arming_refusal() is None, self.battery_read, self.battery_cfg,
            self.latched.battery_level, self.failures, self.imu, self.gps,
            len(self.mission.items), self.ref, self.internals, self.debug, self.last_u,
            self.laws.p.g)  # fmt: skip

    def send_stream(self, mid: int, snap: streams.Snapshot | None = None) -> None:
        msg = streams.STREAMS[mid].encode(snap or self.snapshot())
        for m in msg if isinstance(msg, list) else () if msg is None else (msg,):
            self.vlink.send(m)
        if mid == HEARTBEAT_ID:
            self.shown = (self.v.armed, self.v.custom_mode)

    def telemetry(self) -> float:
        """Send what is due; seconds until the next is due."""
        if (self.v.armed, self.v.custom_mode) != self.shown and (
                self.schedule.intervals[HEARTBEAT_ID] >= 0):  # fmt: skip
            self.send_stream(HEARTBEAT_ID)  # a change of state at once, and every second
        due, wait = self.schedule.due(time.monotonic())
        if due:
            snap = self.snapshot()
            for mid in due:
                self.send_stream(mid, snap)
        return wait

    # ------------------------------------------------------------ loop
    def run(self, stop: Callable[[], bool],
            reconnect: Callable[[], HilLink | None] | None = None) -> None:  # fmt: skip
        """Until stop(): serve both links. When the simulator goes, say so loudly, keep serving
        ground stations, and reconnect (reconnect() tries once a second) when it is back."""
        self.greet_simulator()
        major, minor, patch, _ = streams.PX4_VERSION
        identity = f"PX4 {major}.{minor}.{patch} interface" if self.autopilot == \
            mavlink2.MAV_AUTOPILOT_PX4 else "generic autopilot"  # fmt: skip
        self.statustext(mavlink2.MAV_SEVERITY_INFO, f"quadlink {VERSION}: {identity}, simulated")
        next_try = 0.0
        while not stop():
            wait = self.telemetry()
            self.signing_duties()
            self.mission.poll()
            if self.sensor_t is not None:  # sensors waiting for their state
                wait = min(wait, hil.STATE_WAIT_S)
            watch = [self.vlink] + ([self.hil.sock] if self.hil is not None else [])
            ready = self.poller.wait(watch, wait)
            if self.vlink in ready:
                receiver.on_gcs(self, self.vlink.recv())
            self.serve_simulator(ready)
            if self.hil is None and reconnect is not None and time.monotonic() >= next_try:
                next_try = time.monotonic() + 1.0
                link = reconnect()
                if link is not None:
                    self.hil = link
                    self.greet_simulator()

    def serve_simulator(self, ready: list) -> None:
        """The simulator's messages, or the held command for sensors whose state never came,
        or the link declared lost (a failed read or send, or silence)."""
        if self.hil is None:
            return
        now = time.monotonic()
        try:
            if self.hil.sock in ready:
                msgs = self.hil.read()
                self.sim.heard_wall = time.monotonic()
                if msgs:
                    self.on_hil(msgs)
            elif self.sensor_t is not None and now - self.sim.last_sensor_wall >= hil.STATE_WAIT_S:
                t_us, self.sensor_t = self.sensor_t, None
                self.answer(t_us, self.last_u, self.v.armed)  # no state came: hold
            elif now - self.sim.heard_wall > SIM_SILENT_S:
                self.simulator_lost(f"nothing from the simulator for {SIM_SILENT_S:g} s")
        except (ConnectionError, OSError) as e:
            self.simulator_lost(str(e))

    def greet_simulator(self) -> None:
        """What PX4 sends a simulator on connecting: one HEARTBEAT, the state it wants. A
        simulator that resets the connection as it is made (one shutting down still accepts)
        is dropped, and the loop tries again."""
        if self.hil is None:
            return
        self.sim.heard_wall, self.sim.heard = time.monotonic(), False
        try:
            self.hil.send(mavlink2.MAVLink_heartbeat_message(
                mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_GENERIC, 0, 0,
                mavlink2.MAV_STATE_STANDBY, 3))  # fmt: skip
            for msg in hil.state_requests(self.source.msg_id, self.dt_us):
                self.hil.send(msg)
        except (ConnectionError, OSError) as e:
            self.simulator_lost(str(e))

    def simulator_lost(self, why: str) -> None:
        """The motors can do nothing useful without the simulator: disarm, tell everyone (once
        an outage: a new connection that never carried sensors is dropped quietly)."""
        if self.hil is not None:
            self.hil.close()
        self.hil = None
        if not self.sim.heard:
            log.info("simulator connection dropped before it carried sensors: %s", why)
            return
        self.sim.heard, self.sim.lost = False, True
        log.error("simulator link lost: %s", why)
        self.sensor_t, self.s, self.c = None, None, None
        self.v = modes.Vehicle()  # the simulator starts a fresh flight when it returns
        self.statustext(mavlink2.MAV_SEVERITY_CRITICAL, "simulator link lost: disarmed, waiting")
