"""`quadlink sitl` over real TCP on 127.0.0.1 against a client that behaves as PX4 does."""

from __future__ import annotations

import math
import random
import re
import time
from math import sqrt

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from quadlink.common.frames import euler_from_quaternion
from quadlink.common.mavlink_codec import ACCEL, BARO, GYRO, MAG, state_from_odometry
from quadlink.config import Config
from quadlink.controller.flight import control_init, control_step, make_laws
from quadlink.simulate import simulate
from tests.sitl.px4_client import MAV_AUTOPILOT_GENERIC, Px4LikeClient, SitlProcess

P = Config().plant
W_MAX = Config().rotor.omega_max
U_HOVER = sqrt(P.m * P.g / (4 * P.kt)) / W_MAX
HOME_ALT_MM = 488_000


@pytest.fixture
def sitl(tmp_path):
    procs = []

    def start(config: str = "", args: tuple[str, ...] = ()) -> SitlProcess:
        p = SitlProcess(tmp_path, config, args)
        procs.append(p)
        return p

    yield start
    for p in procs:
        p.close()


def hover(_sensor, _latest):
    return (U_HOVER,) * 4


def test_px4_like_client_hovers_without_drift(sitl):
    """10 s at the inverse-mixing command from z = 5 m. The command crosses the wire as float32,
    so thrust/weight is 1 within 2 * 2^-24 and z may drift by g 2^-23 t^2 / 2 = 6e-5 m in 10 s,
    below the 1 mm resolution of HIL_STATE_QUATERNION's altitude."""
    proc = sitl("[sitl]\ninitial = [0.0, 0.0, 5.0, 0.0]\n")
    c = Px4LikeClient(proc.port)
    sensors = c.fly(2500, hover)
    times = [s.time_usec for s in sensors]
    assert times[0] == 4000 and np.all(np.diff(times) == 4000)
    last = c.received["HIL_STATE_QUATERNION"][-1]
    assert last.alt == HOME_ALT_MM + 5000 and (last.vx, last.vy, last.vz) == (0, 0, 0)
    assert sensors[-1].fields_updated == ACCEL | GYRO | MAG | BARO == 0x1BFF
    assert sensors[-1].zacc == pytest.approx(-P.g, abs=1e-5)
    # PX4 asked for HIL_STATE_QUATERNION every 5000 us: with 4 ms steps, every other step.
    assert len(c.received["HIL_STATE_QUATERNION"]) == pytest.approx(2500 / 2, abs=2)
    assert "ODOMETRY" not in c.received
    c.close()


def generic_client(port: int) -> Px4LikeClient:
    c = Px4LikeClient(port, autopilot=MAV_AUTOPILOT_GENERIC, state_interval_us=None)
    c.set_interval(331, 4000)  # ODOMETRY every step: full-precision (float32) state
    ack = c.next("COMMAND_ACK")
    assert (ack.command, ack.result) == (511, 0)
    return c


def hybrid_policy(cfg: Config, scenario: str):
    """The paper's laws (boundary layer) on the state from ODOMETRY, as a controller would:
    controller.flight.control_step, the code the in-process runner flies."""
    traj, _, _ = cfg.scenario(scenario)
    laws = make_laws("hybrid-bl", cfg.plant, cfg.gains, cfg.pid, cfg.rotor)
    ctx: dict = {}

    def policy(sensor, latest):
        o = latest["ODOMETRY"]
        s = state_from_odometry(o.x, o.y, o.z, tuple(o.q), (o.vx, o.vy, o.vz),
                                (o.rollspeed, o.pitchspeed, o.yawspeed))  # fmt: skip
        t = (sensor.time_usec - ctx.setdefault("t0", sensor.time_usec)) * 1e-6
        ref = traj.r(t)
        if "c" not in ctx:
            ctx["c"] = control_init(laws, s, ref)
        out, ctx["c"] = control_step(laws, s, ref, ctx["c"], 0.004)
        ctx.setdefault("states", []).append(s)
        return tuple(w / cfg.rotor.omega_max for w in out.w)

    return policy, ctx


def test_flying_the_paper_controller_through_the_socket_reproduces_in_process(sitl):
    """Fixed point, boundary layer, 8 s. Over the wire the state (ODOMETRY) and the motor
    commands (HIL_ACTUATOR_CONTROLS) are float32: relative error 6e-8, about 1e-6 m at 15 m.
    The boundary-layer loop is stable and smooth, so that error stays small: the bound 1e-3 m
    leaves three orders of magnitude for its amplification over the flight."""
    cfg = Config()
    proc = sitl()
    c = generic_client(proc.port)
    policy, ctx = hybrid_policy(cfg, "fixed-point")
    c.fly(2000, policy, trigger="ODOMETRY")
    wire = np.array(ctx["states"])
    run = simulate(cfg, "fixed-point", "hybrid-bl", "none", duration_s=8.0)
    local = run.log[:, 1:13]
    assert np.max(np.abs(wire[:, :3] - local[:, :3])) < 1e-3
    assert np.max(np.abs(wire[-1, :3] - (15.0, 8.0, 5.0))) < 0.5  # it is really flying there
    c.close()


def flight_record(port: int, sleep) -> list[tuple]:
    c = generic_client(port)
    rec: list[tuple] = []

    def policy(sensor, latest):
        o = latest["ODOMETRY"]
        rec.append((sensor.time_usec, o.x, o.y, o.z, *o.q, o.vx, o.vy, o.vz, sensor.xacc,
                    sensor.zacc, sensor.xgyro))  # fmt: skip
        # A state-dependent command: climb to 2 m while turning (a yaw torque keeps it level).
        u = U_HOVER * (1.0 + 0.2 * (2.0 + o.z) + 0.3 * o.vz)
        return (u - 0.005, u + 0.005, u - 0.005, u + 0.005)

    c.fly(750, policy, sleep, trigger="ODOMETRY")
    c.close()
    return rec


def test_two_lockstep_runs_are_identical_bit_for_bit_whatever_the_timing(sitl):
    proc = sitl()
    calm = flight_record(proc.port, None)
    rng = random.Random(7)
    jittery = flight_record(proc.port, lambda: rng.choice((0.0, 0.0, 0.0005, 0.003)))
    assert calm == jittery
    # ODOMETRY, turned on after the first sensors went out, came at once for them: both runs
    # answered the very first sensors, so no freewheel step (timed by the host) came first.
    assert calm[0][0] == Config().sim.control_dt_us
    assert calm[-1][3] < -1.0  # it climbed


def test_the_compiled_simulator_sends_the_pure_python_simulators_frames(tmp_path):
    """Byte for byte, HIL_SENSOR and ODOMETRY of a climbing, turning flight: the simulator with
    its kernels (sitl.period, .kernel, .truth) and with numba off, its Python alone."""
    import os

    def frames(env: dict) -> list[bytes]:
        proc = SitlProcess(tmp_path, env=env)
        try:
            c = generic_client(proc.port)
            out: list[bytes] = []

            def policy(sensor, latest):
                o = latest["ODOMETRY"]
                out.extend((bytes(sensor.get_msgbuf()), bytes(o.get_msgbuf())))
                u = U_HOVER * (1.0 + 0.2 * (2.0 + o.z) + 0.3 * o.vz)
                return (u - 0.005, u + 0.005, u - 0.005, u + 0.005)

            c.fly(500, policy, trigger="ODOMETRY")
            c.close()
            return out
        finally:
            proc.close()

    compiled = frames(dict(os.environ, NUMBA_DISABLE_JIT="0"))
    python = frames(dict(os.environ, NUMBA_DISABLE_JIT="1"))
    assert len(compiled) == 1000 and compiled == python


def test_a_climb_and_a_positive_roll_on_the_wire(sitl):
    proc = sitl()
    c = Px4LikeClient(proc.port, state_interval_us=4000)
    c.fly(250, lambda s, latest: (1.1 * U_HOVER,) * 4)
    climb = c.received["HIL_STATE_QUATERNION"][-1]
    assert climb.alt > HOME_ALT_MM + 100 and climb.vz < 0
    # Rotor 1 (+y, left) faster than rotor 3 (right): U2 > 0, the left side up, roll right.
    c.fly(50, lambda s, latest: (1.12 * U_HOVER, 1.1 * U_HOVER, 1.08 * U_HOVER, 1.1 * U_HOVER))
    st = c.received["HIL_STATE_QUATERNION"][-1]
    roll, pitch, _ = euler_from_quaternion(tuple(st.attitude_quaternion))
    assert roll > 0.01 and st.rollspeed > 0
    assert abs(pitch) < 1e-3  # only the gyroscopic coupling: w_r != 0 when w1 != w3
    c.close()


def test_set_message_interval_and_other_commands_are_acknowledged(sitl):
    proc = sitl()
    c = Px4LikeClient(proc.port)  # PX4: asks for HIL_STATE_QUATERNION at 5000 us
    assert c.next("COMMAND_ACK").result == 0
    c.set_interval(331, 4000)  # ODOMETRY to a PX4 peer: refused
    assert c.next("COMMAND_ACK").result == 2
    c.send(mavlink2.MAVLink_command_long_message(0, 0, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    ack = c.next("COMMAND_ACK")
    assert (ack.command, ack.result) == (400, 3)  # MAV_RESULT_UNSUPPORTED
    c.fly(10, hover)
    c.close()


def still_serving(c: Px4LikeClient, proc: SitlProcess) -> int:
    """A few more lockstep steps go through; returns the last sensor time."""
    sensors = c.fly(5, hover)
    assert proc.alive()
    return sensors[-1].time_usec


def test_bad_input_is_counted_reported_and_survived(sitl):
    proc = sitl()
    c = Px4LikeClient(proc.port)
    still_serving(c, proc)
    # Garbage, ending in the start of a frame that will swallow the next real one.
    c.send_raw(b"\x00\xffnot mavlink at all\xfd\x03")
    still_serving(c, proc)
    frame = bytearray(mavlink2.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(c.mav))
    frame[-2] ^= 0x55  # CRC error
    c.send_raw(bytes(frame))
    still_serving(c, proc)
    c.send(mavlink2.MAVLink_param_request_list_message(1, 1))  # a message it does not handle
    still_serving(c, proc)
    # NaN in the motor channels: rejected, last command held, STATUSTEXT to the peer.
    s = c.next("HIL_SENSOR")
    c.actuators(s.time_usec, (math.nan, U_HOVER, U_HOVER, U_HOVER))
    while "non-finite" not in c.next("STATUSTEXT").text:
        pass
    # The STATUSTEXT follows the next step's sensors, which the search went past: answer them.
    c.actuators(c.received["HIL_SENSOR"][-1].time_usec, (U_HOVER,) * 4)
    c.fly(3, hover)
    s = c.next("HIL_SENSOR")
    c.actuators(s.time_usec, (1.5, -0.2, U_HOVER, math.inf))
    still_serving(c, proc)
    s = c.next("HIL_SENSOR")
    c.actuators(s.time_usec, (1.5, -0.2, U_HOVER, U_HOVER))  # out of range: clamped
    t_before = c.next("HIL_SENSOR").time_usec
    # A flood: 200 answers to the same sensor step the plant once.
    for _ in range(200):
        c.actuators(t_before, (U_HOVER,) * 4)
    t_after = c.next("HIL_SENSOR").time_usec
    assert t_after == t_before + 4000
    c.actuators(t_after, (U_HOVER,) * 4)
    still_serving(c, proc)
    # A flood of other traffic: 5000 heartbeats in one burst.
    hb = mavlink2.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3)
    c.send_raw(b"".join(hb.pack(c.mav) for _ in range(5000)))
    still_serving(c, proc)
    log = proc.text()
    for kind in (
        "garbage bytes",
        "CRC error",
        "unhandled message",
        "non-finite controls",
        "controls out of [0, 1]",
        "stale HIL_ACTUATOR_CONTROLS",
        "sensors resent",
    ):
        assert kind in log, kind
    assert log.count("stale HIL_ACTUATOR_CONTROLS") == 1  # logged once per kind (rate-limited)
    c.close()


def test_a_peer_that_vanishes_mid_flight_and_the_next_connection(sitl):
    proc = sitl("[sitl]\ninitial = [0.0, 0.0, 3.0, 0.0]\n")
    c = Px4LikeClient(proc.port)
    c.fly(100, hover)
    c.sock.close()  # vanishes without a word
    c2 = Px4LikeClient(proc.port)
    first = c2.fly(1, hover)[0]
    assert first.time_usec == 4000  # a fresh flight (on_reconnect = "fresh")
    c2.close()


def test_resume_keeps_the_flight(sitl):
    proc = sitl('[sitl]\non_reconnect = "resume"\n')
    c = Px4LikeClient(proc.port)
    last = c.fly(100, hover)[-1].time_usec
    c.close()
    c2 = Px4LikeClient(proc.port)
    assert c2.fly(1, hover)[0].time_usec > last
    c2.close()


def test_a_stalled_peer_is_logged_and_dropped(sitl):
    proc = sitl("[sitl]\nlockstep_log_s = 0.2\nlockstep_timeout_s = 1.0\n")
    c = Px4LikeClient(proc.port)
    c.fly(3, hover)
    c.next("HIL_SENSOR")  # and never answer it
    with pytest.raises(ConnectionError):
        while True:
            c.next(timeout_s=5.0)
    assert "lockstep: simulator waiting" in proc.text()
    assert "HIL_SENSOR t = " in proc.text()
    c2 = Px4LikeClient(proc.port)  # and it serves the next one
    c2.fly(2, hover)
    c2.close()


def test_real_time_failsafe_stops_the_motors_and_the_vehicle_lands(sitl):
    proc = sitl(
        "[sitl]\ninitial = [0.0, 0.0, 2.0, 0.0]\nactuator_timeout_s = 0.3\n"
        "state_interval_us = 20000\n",
        ("--realtime", "--speed-factor", "4"),
    )
    c = Px4LikeClient(proc.port, state_interval_us=None)
    c.fly(50, hover)  # then silence
    text = None
    while text is None:
        m = c.next()
        if m.get_type() == "STATUSTEXT" and "actuator timeout" in m.text:
            text = m
    alts = []
    while not alts or alts[-1] > HOME_ALT_MM:
        alts.append(c.next("HIL_STATE_QUATERNION", timeout_s=10.0).alt)
    assert alts[-1] == HOME_ALT_MM  # on the ground, not below it
    assert "real time x4" in proc.text() and "actuator timeout" in proc.text()
    c.close()


def test_real_time_counts_the_steps_flown_on_an_older_answer(sitl):
    """A peer that answers each HIL_SENSOR with the previous one's time is always a step behind:
    every step it commands is late, and the simulator says so when the peer goes."""
    proc = sitl("[sitl]\ninitial = [0.0, 0.0, 5.0, 0.0]\n", ("--realtime",))
    c = Px4LikeClient(proc.port)
    previous = None
    for _ in range(100):
        s = c.next("HIL_SENSOR")
        c.actuators(s.time_usec if previous is None else previous, (U_HOVER,) * 4)
        previous = s.time_usec
    c.close()
    deadline = time.monotonic() + 10.0
    while "late steps" not in proc.text() and time.monotonic() < deadline:
        time.sleep(0.05)
    m = re.search(r"(\d+) steps commanded.*real time: (\d+) late steps", proc.text())
    assert m, proc.text()
    commanded, late = int(m.group(1)), int(m.group(2))
    assert commanded >= 99 and late >= commanded - 1


def test_px4_sim_speed_factor_is_honoured(tmp_path, monkeypatch):
    monkeypatch.setenv("PX4_SIM_SPEED_FACTOR", "3")
    proc = SitlProcess(tmp_path, "", ("--realtime",))
    try:
        assert "real time x3" in proc.text()
    finally:
        proc.close()


def test_two_instances_side_by_side(sitl):
    import socket

    for _ in range(20):  # find two free consecutive ports
        with socket.socket() as a:
            a.bind(("127.0.0.1", 0))
            base = a.getsockname()[1]
        try:
            with socket.socket() as b:
                b.bind(("127.0.0.1", base + 1))
            break
        except OSError:
            continue
    p0 = sitl("", ("--port-base", str(base), "--instance", "0"))
    p1 = sitl("", ("--port-base", str(base), "--instance", "1"))
    assert (p0.port, p1.port) == (base, base + 1)
    c0, c1 = Px4LikeClient(p0.port), Px4LikeClient(p1.port)
    h0, h1 = c0.next("HEARTBEAT"), c1.next("HEARTBEAT")
    assert (h0.get_srcSystem(), h1.get_srcSystem()) == (1, 2)
    c0.fly(20, hover)
    c1.fly(20, hover)
    c0.close()
    c1.close()


def test_udp_transport_serves_the_first_sender(sitl):
    proc = sitl("[sitl]\ninitial = [0.0, 0.0, 5.0, 0.0]\nudp_idle_s = 0.5\n",
                ("--transport", "udp"))  # fmt: skip
    c = Px4LikeClient(proc.port, udp=True)
    sensors = c.fly(250, hover)
    assert np.all(np.diff([s.time_usec for s in sensors]) == 4000)
    assert c.received["HIL_STATE_QUATERNION"][-1].alt == HOME_ALT_MM + 5000
    c.close()
    # Silent for longer than udp_idle_s: the session ends, the next sender is served afresh
    # (while a session lives, datagrams from anyone else are counted and dropped).
    time.sleep(1.0)
    c2 = Px4LikeClient(proc.port, udp=True)
    first = c2.fly(1, hover)[0]
    assert proc.alive() and first.time_usec == 4000  # a fresh flight
    c2.close()


def test_a_stray_frame_start_does_not_swallow_the_answer_for_good(sitl):
    """0xFD and a length make the parser wait for 267 bytes, the real answer among them: the
    overdue answer makes the simulator resynchronise and find it."""
    proc = sitl()
    c = Px4LikeClient(proc.port)
    c.fly(3, hover)
    s = c.next("HIL_SENSOR")
    c.send_raw(b"\xfd\xff\x00")
    c.actuators(s.time_usec, (U_HOVER,) * 4)
    nxt = c.next("HIL_SENSOR", timeout_s=5.0)
    assert nxt.time_usec in (s.time_usec, s.time_usec + 4000)  # resent, or stepped
    c.actuators(nxt.time_usec, (U_HOVER,) * 4)
    still_serving(c, proc)
    assert "resynchronised" in proc.text() or "sensors resent" in proc.text()
    c.close()


def test_answers_not_stamped_with_the_sensors_time_do_not_step(sitl):
    proc = sitl()
    c = Px4LikeClient(proc.port)
    c.fly(3, hover)
    s = c.next("HIL_SENSOR")
    c.actuators(0, (U_HOVER,) * 4)  # a peer that does not stamp
    c.actuators(s.time_usec + 4000, (U_HOVER,) * 4)  # or stamps the future
    c.actuators(s.time_usec, (U_HOVER,) * 4)  # the real answer
    assert c.next("HIL_SENSOR").time_usec == s.time_usec + 4000
    assert proc.text().count("stale HIL_ACTUATOR_CONTROLS") == 1  # counted; logged once
    c.close()


def test_a_second_autopilot_is_turned_away_while_one_flies(sitl):
    proc = sitl()
    c = Px4LikeClient(proc.port)
    c.fly(3, hover)
    intruder = Px4LikeClient(proc.port)
    text = intruder.next("STATUSTEXT", timeout_s=5.0)
    assert "busy" in text.text
    with pytest.raises((ConnectionError, OSError)):
        while True:
            intruder.next(timeout_s=5.0)
    still_serving(c, proc)
    c.close()


def test_a_peer_that_stops_reading_is_dropped(sitl):
    """Real time at 200x fills the socket buffers of a client that never reads; the blocked
    send times out and the simulator serves the next connection."""
    proc = sitl("", ("--realtime", "--speed-factor", "200"))
    c = Px4LikeClient(proc.port)
    deadline = time.monotonic() + 60.0
    while "send failed" not in proc.text() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert "send failed" in proc.text()
    c.close()
    c2 = Px4LikeClient(proc.port)
    c2.fly(3, hover)
    c2.close()


def test_nan_commands_do_not_hold_off_the_real_time_failsafe(sitl):
    proc = sitl("[sitl]\nactuator_timeout_s = 0.2\n", ("--realtime",))
    c = Px4LikeClient(proc.port, state_interval_us=None)
    c.fly(5, hover)
    t_end = time.monotonic() + 3.0
    while "actuator timeout" not in proc.text() and time.monotonic() < t_end:
        s = c.next("HIL_SENSOR")
        c.actuators(s.time_usec, (math.nan,) * 4)
    assert "actuator timeout" in proc.text()
    c.close()


def test_udp_peer_mode_speaks_first_as_px4_expects(sitl):
    """PX4's UDP mode binds and waits: with udp_peer set, the simulator sends first."""
    import socket

    px4 = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    px4.bind(("127.0.0.1", 0))
    px4.settimeout(10.0)
    port = px4.getsockname()[1]
    sitl(f'[sitl]\ntransport = "udp"\nudp_peer = "127.0.0.1:{port}"\n')
    mav = mavlink2.MAVLink(None, 1, 1)
    mav.robust_parsing = True
    sensor = None
    while sensor is None:
        data, addr = px4.recvfrom(65536)
        for m in mav.parse_buffer(data) or []:
            if m.get_type() == "HIL_SENSOR":
                sensor = m
    reply = mavlink2.MAVLink_hil_actuator_controls_message(sensor.time_usec, [U_HOVER] * 4 +
                                                           [0.0] * 12, 129, 1)  # fmt: skip
    px4.sendto(reply.pack(mav), addr)
    times = []
    while len(times) < 2:
        data, _ = px4.recvfrom(65536)
        times += [m.time_usec for m in mav.parse_buffer(data) or [] if m.get_type() == "HIL_SENSOR"]
    assert sensor.time_usec + 4000 in times  # the answer stepped the plant
    px4.close()


def test_without_a_ground_the_accelerometer_reads_free_fall(sitl):
    """[rotor] ground = false: motors off, the vehicle falls and the accelerometer reads the
    specific force of free fall (drag only), not the -g of a vehicle at rest."""
    proc = sitl("[rotor]\nground = false\n")
    c = Px4LikeClient(proc.port)
    sensors = c.fly(50, lambda s, latest: (0.0,) * 4)
    assert abs(sensors[-1].zacc) < 0.5  # drag: k3/m v = 0.21 * 1.9 m/s = 0.4 m/s^2
    assert sensors[0].zacc == pytest.approx(0.0, abs=1e-9)  # at t = 4 ms: falling already
    c.close()


def test_sensor_noise_reaches_the_sensors_not_the_ground_truth(sitl):
    proc = sitl("[sensor_noise]\ngyro_std = 0.01\naccel_std = 0.1\nseed = 3\n")
    c = Px4LikeClient(proc.port, state_interval_us=4000)
    sensors = c.fly(200, hover)
    gyro = np.array([(s.xgyro, s.ygyro, s.zgyro) for s in sensors])
    assert gyro.std(axis=0) == pytest.approx((0.01,) * 3, rel=0.25)
    truth = c.received["HIL_STATE_QUATERNION"]
    assert all((m.rollspeed, m.pitchspeed, m.yawspeed) == (0.0, 0.0, 0.0) for m in truth)
    c.close()


def test_a_disarmed_command_does_not_turn_the_motors(sitl):
    """mode without SAFETY_ARMED (128) but non-zero controls: the motors stay off."""
    proc = sitl()
    c = Px4LikeClient(proc.port, state_interval_us=4000)
    for _ in range(100):
        s = c.next("HIL_SENSOR")
        c.actuators(s.time_usec, (1.0,) * 4, armed=False)
    assert c.received["HIL_STATE_QUATERNION"][-1].alt == HOME_ALT_MM  # still on the ground
    assert "controls while disarmed" in proc.text()
    c.close()
