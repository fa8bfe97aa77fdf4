"""Fuzzing every MAVLink input with hypothesis (issue 24; the long atheris runs belong in
bench/): frames with a correct CRC for any message of the dialect and any payload bytes (random
bytes mostly die at the CRC: Auterion/mavlink-fuzz-testing's lesson), signed or not, cut short,
glued together, mixed with garbage. The oracles: no exception escapes; no handler reports an
internal error (each catches its own and says so in a STATUSTEXT, which would be a bug found);
the vehicle's state stays finite; and after the input both the vehicle and the bridge still do
their job (answer a command, forward a frame). Real UDP sockets on 127.0.0.1."""

from __future__ import annotations

import math
import socket
import struct
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import development as dialect

from quadlink.config import Config
from quadlink.controller import modes, receiver
from quadlink.controller.flight import make_laws
from quadlink.controller.hil import GroundTruth
from quadlink.controller.references import fixed_point
from quadlink.controller.vehicle import VehicleLink, VehicleProcess

MESSAGES = sorted(dialect.mavlink_map.items())
QUIET = [HealthCheck.function_scoped_fixture, HealthCheck.too_slow, HealthCheck.data_too_large]
HOVER = (0.0, 0.0, 5.0) + (0.0,) * 9


def frame(msgid: int, cls, payload: bytes, sysid: int, compid: int, seq: int, signed: bool,
          trailer: bytes) -> bytes:  # fmt: skip
    """A MAVLink 2 frame of message msgid with this payload and a correct CRC."""
    flags = 0x01 if signed else 0
    head = struct.pack("<BBBBBBBHB", 0xFD, len(payload), flags, 0, seq, sysid, compid,
                       msgid & 0xFFFF, msgid >> 16)  # fmt: skip
    crc = dialect.x25crc(head[1:] + payload)
    crc.accumulate(bytes([cls.crc_extra]))
    return head + payload + struct.pack("<H", crc.crc) + (trailer if signed else b"")


@st.composite
def frames(draw) -> bytes:
    msgid, cls = draw(st.sampled_from(MESSAGES))
    size = cls.unpacker.size  # the full payload; MAVLink 2 may cut trailing zeros
    n = draw(st.integers(1, max(1, min(255, size))))
    payload = draw(st.binary(min_size=n, max_size=n))
    sysid = draw(st.sampled_from([255, 1, 0, 250, draw(st.integers(0, 255))]))
    return frame(msgid, cls, payload, sysid, draw(st.integers(0, 255)), draw(st.integers(0, 255)),
                 draw(st.booleans()), draw(st.binary(min_size=13, max_size=13)))  # fmt: skip


@st.composite
def datagrams(draw) -> bytes:
    parts = draw(st.lists(st.one_of(frames(), frames().map(lambda f: f[: len(f) // 2]),
                                    st.binary(max_size=40)), min_size=1, max_size=4))  # fmt: skip
    return b"".join(parts)


def listened(vp: VehicleProcess) -> list[str]:
    """Every STATUSTEXT the vehicle says from now on, kept (and still sent)."""
    said: list[str] = []
    say = vp.statustext
    vp.statustext = lambda sev, text: (said.append(text), say(sev, text))  # type: ignore[method-assign]
    return said


@pytest.fixture(scope="module")
def vehicle():
    """An armed vehicle hovering at HOVER (no simulator: its state is set), its link to a
    ground station's socket; every STATUSTEXT it says kept."""
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    cfg = Config()
    laws = make_laws("hybrid-bl", cfg.nominal, cfg.gains, cfg.pid, cfg.rotor)
    vlink = VehicleLink(gcs.getsockname(), 1)
    vp = VehicleProcess(None, vlink, laws, "spiral", cfg, cfg.sim.control_dt_us,
                        cfg.sitl.home, GroundTruth("odometry", cfg.sitl.home))  # fmt: skip
    said = listened(vp)
    try:
        yield vp, gcs, said
    finally:
        vlink.close()
        gcs.close()


def deliver(vp: VehicleProcess, gcs: socket.socket, data: bytes) -> None:
    gcs.sendto(data, vp.vlink.sock.getsockname())
    deadline = time.monotonic() + 1.0
    msgs: list = []
    while time.monotonic() < deadline:
        msgs = vp.vlink.recv()
        if msgs or time.monotonic() > deadline - 0.9:  # read what came; garbage yields none
            break
        time.sleep(0.001)
    receiver.on_gcs(vp, msgs)
    vp.telemetry()
    vp.mission.poll()


@settings(max_examples=300, deadline=None, suppress_health_check=QUIET)
@given(data=datagrams())
def test_the_vehicle_survives_any_ground_station_input(vehicle, data):
    vp, gcs, said = vehicle
    vp.s, vp.t = HOVER, 1.0
    vp.v = modes.Vehicle(armed=True, landed=False, trajectory=fixed_point(0.0, 0.0, 5.0, 0.0))
    deliver(vp, gcs, data)
    assert not [t for t in said if t.startswith("internal error")], said
    assert all(math.isfinite(x) for x in vp.s)


def test_after_the_fuzzing_the_vehicle_still_answers(vehicle):
    vp, gcs, _ = vehicle
    gcs.setblocking(False)
    while True:  # drop what the fuzzing left unread
        try:
            gcs.recv(65536)
        except BlockingIOError:
            break
    gcs.settimeout(2.0)
    mav = dialect.MAVLink(None, srcSystem=255, srcComponent=190)
    deliver(vp, gcs, dialect.MAVLink_command_long_message(
        1, 1, dialect.MAV_CMD_REQUEST_MESSAGE, 0, dialect.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
        0, 0, 0, 0, 0, 0).pack(mav))  # fmt: skip
    parser, names = dialect.MAVLink(None), set()
    deadline = time.monotonic() + 3.0
    while "AUTOPILOT_VERSION" not in names and time.monotonic() < deadline:
        try:
            names |= {m.get_type() for m in parser.parse_buffer(gcs.recv(65536)) or []}
        except TimeoutError:
            break
    assert "AUTOPILOT_VERSION" in names, (vp.sysid, vp.vlink.signing.on, vp.vlink.peers)


@pytest.fixture(scope="module")
def router():
    """The bridge's router: a ground station behind its gcs endpoint, the vehicle link."""
    from quadlink.bridge.params import BridgeConfig
    from quadlink.bridge.router import Router

    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.settimeout(2.0)
    r = Router(BridgeConfig(vehicle_port_base=0, gcs=f"127.0.0.1:{gcs.getsockname()[1]}",
                            offboard="", zenoh=False))  # fmt: skip
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        yield r, gcs, vehicle
    finally:
        r.close()
        gcs.close()
        vehicle.close()


@settings(max_examples=300, deadline=None, suppress_health_check=QUIET)
@given(data=datagrams())
def test_the_bridge_survives_any_input_and_still_forwards(router, data):
    r, gcs, vehicle = router
    vehicle.sendto(data, r.address("vehicle"))
    r.poll(0.05)
    mav = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    hb = dialect.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3).pack(mav)
    vehicle.sendto(hb, r.address("vehicle"))
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        r.poll(0.05)
        try:
            gcs.settimeout(0.05)
            while True:
                if gcs.recv(65536) == hb:
                    return
        except TimeoutError:
            continue
    raise AssertionError("the bridge no longer forwards a heartbeat")
