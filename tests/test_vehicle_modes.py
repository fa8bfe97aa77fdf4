"""Adding a flight mode is one row and its entry function: a mode registered as the docs show
(docs/architecture.md) is offered in AVAILABLE_MODES, entered by QGroundControl's SET_MODE,
and shown in the HEARTBEAT's custom mode, which is how QGroundControl's mode list names the
vehicle's mode. The vehicle process runs in this process (no simulator: its state is set), its
link and the ground station on real UDP sockets."""

from __future__ import annotations

import socket
import time

import pytest
from pymavlink.dialects.v20 import development as mavlink_dev

from quadlink.common import flight_modes
from quadlink.common.flight_modes import MAIN_AUTO, SUB_EXTERNAL1, FlightMode
from quadlink.config import Config
from quadlink.controller import modes, receiver
from quadlink.controller.flight import make_laws
from quadlink.controller.hil import GroundTruth
from quadlink.controller.references import fixed_point
from quadlink.controller.vehicle import VehicleLink, VehicleProcess
from quadlink.controller.vehicle_commands import register_mode, unregister_mode

HOVER = (0.0, 0.0, 5.0) + (0.0,) * 9


def hover_higher(v: modes.Vehicle, s: tuple[float, ...], t: float):
    """The example mode: from where it is, 2 m higher, and hold there (AUTO.EXTERNAL1)."""
    if not v.armed or v.landed:
        return v, "hover higher refused: not flying"
    target = (s[0], s[1], s[2] + 2.0, s[5])
    return v._replace(sub_mode=SUB_EXTERNAL1, trajectory=fixed_point(*target), t_start=t,
                      target=target, offboard_ref=None), None  # fmt: skip


@pytest.fixture
def vehicle():
    """An armed vehicle in the air at HOVER, its link to a ground station's socket; the example
    mode registered for the test only."""
    register_mode(FlightMode("hover higher", "Hover Higher", MAIN_AUTO, SUB_EXTERNAL1),
                  hover_higher)  # fmt: skip
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.settimeout(0.2)
    cfg = Config()
    laws = make_laws("hybrid-bl", cfg.nominal, cfg.gains, cfg.pid, cfg.rotor)
    home = cfg.sitl.home
    vlink = VehicleLink(gcs.getsockname(), 1)
    vp = VehicleProcess(None, vlink, laws, "spiral", cfg, cfg.sim.control_dt_us, home,
                        GroundTruth("odometry", home))  # fmt: skip
    vp.s, vp.t = HOVER, 1.0
    vp.v = modes.Vehicle(armed=True, landed=False, trajectory=fixed_point(0.0, 0.0, 5.0, 0.0))
    try:
        yield vp, gcs
    finally:
        unregister_mode("hover higher")
        vlink.close()
        gcs.close()


def exchange(vp: VehicleProcess, gcs: socket.socket, msg, want: str, n: int = 1) -> list:
    """msg from the ground station, handled by the vehicle; the first n messages of type
    `want` it sent back."""
    gcs.setblocking(False)
    while True:  # what an earlier exchange left unread
        try:
            gcs.recv(65536)
        except BlockingIOError:
            break
    gcs.settimeout(0.2)
    mav = mavlink_dev.MAVLink(None, srcSystem=255, srcComponent=190)
    gcs.sendto(msg.pack(mav), vp.vlink.sock.getsockname())
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline and not (got := vp.vlink.recv()):
        time.sleep(0.01)
    receiver.on_gcs(vp, got)
    vp.telemetry()
    parser, out = mavlink_dev.MAVLink(None), []
    while len(out) < n and time.monotonic() < deadline:
        try:
            data = gcs.recv(65536)
        except TimeoutError:
            continue
        out += [m for m in parser.parse_buffer(data) or [] if m.get_type() == want]
    return out[:n]


def test_a_registered_mode_is_offered_entered_and_shown(vehicle):
    vp, gcs = vehicle
    n = len(flight_modes.MODES)
    offered = exchange(vp, gcs, mavlink_dev.MAVLink_command_long_message(
        1, 1, mavlink_dev.MAV_CMD_REQUEST_MESSAGE, 0, mavlink_dev.MAVLINK_MSG_ID_AVAILABLE_MODES,
        0, 0, 0, 0, 0, 0), "AVAILABLE_MODES", n)  # fmt: skip
    last = offered[-1]
    assert (last.mode_index, last.number_modes, last.mode_name) == (n, n, "Hover Higher")
    custom = MAIN_AUTO << 16 | SUB_EXTERNAL1 << 24
    assert last.custom_mode == custom and last.properties == 0  # selectable
    # QGroundControl's mode change: SET_MODE with the custom mode it read from that list.
    (hb,) = exchange(vp, gcs, mavlink_dev.MAVLink_set_mode_message(
        1, mavlink_dev.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom), "HEARTBEAT")  # fmt: skip
    assert hb.custom_mode == custom and hb.base_mode & mavlink_dev.MAV_MODE_FLAG_SAFETY_ARMED
    assert vp.v.mode_name == "hover higher"
    assert modes.reference(vp.v, vp.s, vp.t + 1.0).z[0] == pytest.approx(7.0)  # what it flies


def test_a_registered_mode_that_refuses_says_why(vehicle):
    vp, gcs = vehicle
    vp.v = vp.v._replace(landed=True)
    custom = MAIN_AUTO << 16 | SUB_EXTERNAL1 << 24
    (ack,) = exchange(vp, gcs, mavlink_dev.MAVLink_command_long_message(
        1, 1, mavlink_dev.MAV_CMD_DO_SET_MODE, 0, mavlink_dev.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        MAIN_AUTO, SUB_EXTERNAL1, 0, 0, 0, 0), "COMMAND_ACK")  # fmt: skip
    assert ack.result == mavlink_dev.MAV_RESULT_DENIED and vp.v.custom_mode != custom


def test_a_taken_pair_or_name_is_refused():
    with pytest.raises(ValueError, match="taken"):
        flight_modes.register(FlightMode("hold again", "Hold", MAIN_AUTO, 3))
    with pytest.raises(ValueError, match="taken"):
        flight_modes.register(FlightMode("hold", "Hold", MAIN_AUTO, 19))
