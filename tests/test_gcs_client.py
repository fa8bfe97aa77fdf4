"""quadlink.common.gcs_client against a scripted vehicle: real UDP on 127.0.0.1, real pymavlink
framing, through both transports its callers use (an Inbox fed by a reader thread, as the
bridge's gateway has it; `quadlink mission run`'s mavutil connection). A command is sent again
with the next confirmation when its ACK does not come; an upload answers every request,
including a lost item's second one, and ends at the vehicle's MISSION_ACK, whatever it says;
a silent vehicle is given up on after `tries` timeouts."""

from __future__ import annotations

import math
import socket
import threading
import time
from collections.abc import Callable, Iterator

import pytest
from pymavlink.dialects.v20 import common as mavlink2
from pymavlink.dialects.v20 import development

from quadlink.common import gcs_client
from quadlink.common.wire import pack, receiver
from quadlink.controller import mission as ms
from quadlink.mission_runner import MissionRun

pytestmark = pytest.mark.timeout(60)

T = 0.3  # [s] the clients' timeout here: short, and long enough for a busy machine's loopback
VEHICLE = (1, 1)
ITEMS = [ms.Item(ms.FRAME_GLOBAL_RELATIVE_ALT_INT, ms.NAV_TAKEOFF, z=3.0),
         ms.Item(ms.FRAME_GLOBAL_RELATIVE_ALT_INT, ms.NAV_WAYPOINT, 1, 1.0, 0.25, 0.0, math.nan,
                 473977418, 85455939, 4.0),
         ms.Item(ms.FRAME_GLOBAL_RELATIVE_ALT_INT, ms.NAV_LAND, 0)]  # fmt: skip


class Peer:
    """One end of a UDP link on 127.0.0.1 with a reader thread: each message it receives goes to
    on_message(m); send() answers whoever spoke last (or `to`, before anyone has)."""

    def __init__(self, ids: tuple[int, int], to: tuple[str, int] | None = None) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.mav = development.MAVLink(None, *ids)
        self.rx = receiver()
        self.peer = to
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.run, daemon=True, name=type(self).__name__)
        self.thread.start()

    def run(self) -> None:
        while not self.stop.is_set():
            try:
                data, self.peer = self.sock.recvfrom(65536)
            except TimeoutError:
                continue
            for m in self.rx.parse_buffer(data) or []:
                self.on_message(m)

    def on_message(self, m) -> None:
        raise NotImplementedError

    def send(self, msg) -> None:
        self.sock.sendto(pack(msg, self.mav), self.peer)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(2.0)
        self.sock.close()


class Vehicle(Peer):
    """A vehicle: every message but HEARTBEAT it hears goes to `heard` and to
    answer(vehicle, m), which replies with vehicle.send()."""

    def __init__(self, answer: Callable[[Vehicle, object], None]) -> None:
        self.answer = answer
        self.heard: list = []
        super().__init__(VEHICLE)

    def on_message(self, m) -> None:
        if m.get_type() != "HEARTBEAT":
            self.heard.append(m)
            self.answer(self, m)

    def kinds(self, name: str) -> list:
        return [m for m in self.heard if m.get_type() == name]


class InboxClient(Peer):
    """The gateway's way: the reader thread puts what it receives into an Inbox."""

    def __init__(self, port: int) -> None:
        self.inbox = gcs_client.Inbox()
        self.recv = self.inbox.recv
        super().__init__((255, 190), ("127.0.0.1", port))

    def on_message(self, m) -> None:
        self.inbox.put(m)


class MavutilClient:
    """`quadlink mission run`'s way: MissionRun's mavutil connection and its recv()."""

    def __init__(self, port: int) -> None:
        self.run = MissionRun(f"udpout:127.0.0.1:{port}", say=lambda text: None)
        self.send, self.recv = self.run.conn.mav.send, self.run.recv

    def close(self) -> None:
        self.run.close()


@pytest.fixture(params=[InboxClient, MavutilClient], ids=["inbox", "mavutil"])
def fly(request) -> Iterator[Callable]:
    """fly(answer) -> (vehicle, client): a vehicle that answers so, and a client of it."""
    opened: list = []

    def start(answer: Callable[[Vehicle, object], None]):
        vehicle = Vehicle(answer)
        opened.append(vehicle)
        client = request.param(vehicle.port)
        opened.append(client)
        return vehicle, client

    yield start
    for thing in reversed(opened):
        thing.close()


def ack_from_the_second(vehicle: Vehicle, m) -> None:
    """COMMAND_ACK for a COMMAND_LONG's second transmission; the first is "lost", and answered
    only by an ACK of another command, which the client must not take for its own."""
    if m.get_type() != "COMMAND_LONG":
        return
    if len(vehicle.kinds("COMMAND_LONG")) == 1:
        vehicle.send(mavlink2.MAVLink_command_ack_message(m.command + 1, 0, 255, 0, 255, 190))
        return
    vehicle.send(mavlink2.MAVLink_command_ack_message(m.command, mavlink2.MAV_RESULT_ACCEPTED,
                                                      255, 0, 255, 190))  # fmt: skip


def test_a_command_whose_first_transmission_is_lost_is_sent_again_and_acknowledged(fly):
    vehicle, client = fly(ack_from_the_second)
    ack = gcs_client.command(client.send, client.recv, VEHICLE,
                             mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 21196.0, timeout_s=T,
                             tries=3)  # fmt: skip
    assert ack is not None and ack.command == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM
    assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
    sent = vehicle.kinds("COMMAND_LONG")
    assert [m.confirmation for m in sent] == [0, 1]  # the spec's counter: one more per resend
    for m in sent:
        assert (m.target_system, m.target_component) == VEHICLE
        assert (m.param1, m.param2) == (1.0, 21196.0)
        assert all(math.isnan(p) for p in (m.param3, m.param4, m.param5, m.param6, m.param7))


def test_a_command_never_acknowledged_is_sent_tries_times_then_given_up(fly):
    vehicle, client = fly(lambda vehicle, m: None)
    t0 = time.monotonic()
    ack = gcs_client.command(client.send, client.recv, VEHICLE, mavlink2.MAV_CMD_NAV_LAND,
                             timeout_s=T, tries=3)  # fmt: skip
    elapsed = time.monotonic() - t0
    assert ack is None
    assert 3 * T * 0.9 <= elapsed < 3 * T + 2.0  # each transmission waited for, none for long
    time.sleep(0.1)  # the last transmission's datagram reaches the vehicle's thread
    assert [m.confirmation for m in vehicle.kinds("COMMAND_LONG")] == [0, 1, 2]


class Uploadee:
    """The vehicle's side of an upload: asks for each item in turn (MISSION_REQUEST_INT; the
    deprecated MISSION_REQUEST for item 2), first for one beyond the list, which the client
    must not answer; drops the first copy of item `lose` and asks for it again (as its own
    timeout would); refuses with MISSION_ACK DENIED on getting item `refuse_at`; ignores the
    first `ignore_counts` MISSION_COUNTs. The list's mission_type on every message; the items
    it keeps in `got`."""

    def __init__(self, refuse_at: int | None = None, lose: int | None = None,
                 ignore_counts: int = 0) -> None:  # fmt: skip
        self.refuse_at, self.lose, self.ignore_counts = refuse_at, lose, ignore_counts
        self.count = 0
        self.got: list = []

    def __call__(self, vehicle: Vehicle, m) -> None:
        kind = m.get_type()
        if kind == "MISSION_COUNT":
            if len(vehicle.kinds(kind)) <= self.ignore_counts:
                return
            self.count, self.got = m.count, []
            self.request(vehicle, m.count + 5, m.mission_type)
            self.request(vehicle, 0, m.mission_type)
        elif kind == "MISSION_ITEM_INT":
            if m.seq == self.refuse_at:
                self.ack(vehicle, mavlink2.MAV_MISSION_DENIED, m.mission_type)
            elif m.seq == self.lose and sum(i.seq == m.seq for i in vehicle.kinds(kind)) == 1:
                self.request(vehicle, m.seq, m.mission_type)  # lost on the way: asked again
            else:
                if m.seq == len(self.got):
                    self.got.append(m)
                if len(self.got) < self.count:
                    self.request(vehicle, len(self.got), m.mission_type)
                else:
                    self.ack(vehicle, mavlink2.MAV_MISSION_ACCEPTED, m.mission_type)

    @staticmethod
    def request(vehicle: Vehicle, seq: int, mission_type: int) -> None:
        make = mavlink2.MAVLink_mission_request_message if seq == 2 else (
            mavlink2.MAVLink_mission_request_int_message)  # fmt: skip
        vehicle.send(make(255, 190, seq, mission_type))

    @staticmethod
    def ack(vehicle: Vehicle, result: int, mission_type: int) -> None:
        vehicle.send(mavlink2.MAVLink_mission_ack_message(255, 190, result, mission_type))


@pytest.mark.parametrize("mission_type", [mavlink2.MAV_MISSION_TYPE_MISSION,
                                          mavlink2.MAV_MISSION_TYPE_FENCE,
                                          mavlink2.MAV_MISSION_TYPE_RALLY])  # fmt: skip
def test_an_upload_answers_each_request_a_lost_items_second_too_until_the_ack(fly, mission_type):
    uploadee = Uploadee(lose=1)
    vehicle, client = fly(uploadee)
    ack = gcs_client.upload(client.send, client.recv, VEHICLE, ITEMS, mission_type,
                            timeout_s=T, tries=3)  # fmt: skip
    assert ack is not None and ack.type == mavlink2.MAV_MISSION_ACCEPTED
    assert ack.mission_type == mission_type
    sent = vehicle.kinds("MISSION_ITEM_INT")
    assert [m.seq for m in sent] == [0, 1, 1, 2]  # item 1 twice; nothing for the seq beyond
    assert len(vehicle.kinds("MISSION_COUNT")) == 1
    count = vehicle.kinds("MISSION_COUNT")[0]
    assert (count.target_system, count.target_component, count.count) == (*VEHICLE, 3)
    assert {m.mission_type for m in (count, *sent)} == {mission_type}
    assert [m.current for m in uploadee.got] == [1, 0, 0]
    for m, it in zip(uploadee.got, ITEMS, strict=True):
        assert (m.target_system, m.target_component) == VEHICLE
        got = (m.frame, m.command, m.autocontinue, m.param1, m.param2, m.param3, m.param4, m.x,
               m.y, m.z)  # fmt: skip
        assert all(a == b or (a != a and b != b) for a, b in zip(got, it, strict=True)), got


def test_a_refused_upload_ends_at_the_vehicles_mission_ack(fly):
    vehicle, client = fly(Uploadee(refuse_at=1))
    ack = gcs_client.upload(client.send, client.recv, VEHICLE, ITEMS, timeout_s=T, tries=3)
    assert ack is not None and ack.type == mavlink2.MAV_MISSION_DENIED
    assert gcs_client.mission_result(ack.type) == "DENIED"
    assert [m.seq for m in vehicle.kinds("MISSION_ITEM_INT")] == [0, 1]
    assert len(vehicle.kinds("MISSION_COUNT")) == 1  # a refusal is an answer: not tried again


def test_a_lost_mission_count_is_sent_again(fly):
    vehicle, client = fly(Uploadee(ignore_counts=1))
    ack = gcs_client.upload(client.send, client.recv, VEHICLE, ITEMS, timeout_s=T, tries=3)
    assert ack is not None and ack.type == mavlink2.MAV_MISSION_ACCEPTED
    assert len(vehicle.kinds("MISSION_COUNT")) == 2


def test_an_upload_to_a_silent_vehicle_is_given_up_after_tries_timeouts(fly):
    vehicle, client = fly(lambda vehicle, m: None)
    t0 = time.monotonic()
    ack = gcs_client.upload(client.send, client.recv, VEHICLE, ITEMS, timeout_s=T, tries=2)
    elapsed = time.monotonic() - t0
    assert ack is None
    assert 2 * T * 0.9 <= elapsed < 2 * T + 2.0
    time.sleep(0.1)
    assert [m.count for m in vehicle.kinds("MISSION_COUNT")] == [3, 3]


def test_mission_run_reports_a_refusal_with_the_vehicles_reason_and_a_commands_result():
    """MissionRun on gcs_client: the MISSION_ACK's code and the STATUSTEXT after it; a
    COMMAND_ACK's result as a number."""

    def answer(vehicle: Vehicle, m) -> None:
        if m.get_type() == "MISSION_COUNT":
            vehicle.send(mavlink2.MAVLink_mission_ack_message(255, 190, mavlink2.MAV_MISSION_DENIED,
                                                              m.mission_type))  # fmt: skip
            vehicle.send(mavlink2.MAVLink_statustext_message(
                mavlink2.MAV_SEVERITY_WARNING, b"item 1 outside the geofence"))  # fmt: skip
        elif m.get_type() == "COMMAND_LONG":
            vehicle.send(mavlink2.MAVLink_command_ack_message(m.command, mavlink2.MAV_RESULT_DENIED,
                                                              0, 0, 246, 190))  # fmt: skip

    vehicle = Vehicle(answer)
    run = MissionRun(f"udpout:127.0.0.1:{vehicle.port}", say=lambda text: None)
    try:
        assert run.upload(ITEMS, mavlink2.MAV_MISSION_TYPE_FENCE) == (
            mavlink2.MAV_MISSION_DENIED, "item 1 outside the geofence")  # fmt: skip
        assert run.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == (
            mavlink2.MAV_RESULT_DENIED)  # fmt: skip
        assert [m.mission_type for m in vehicle.kinds("MISSION_COUNT")] == [1]
    finally:
        run.close()
        vehicle.close()


def test_results_read_by_pymavlinks_names_and_unknown_ones_as_numbers():
    assert gcs_client.command_result(mavlink2.MAV_RESULT_ACCEPTED) == "ACCEPTED"
    assert gcs_client.command_result(mavlink2.MAV_RESULT_TEMPORARILY_REJECTED) == (
        "TEMPORARILY_REJECTED")  # fmt: skip
    assert gcs_client.command_result(mavlink2.MAV_RESULT_IN_PROGRESS) == "IN_PROGRESS"
    assert gcs_client.mission_result(mavlink2.MAV_MISSION_INVALID_SEQUENCE) == "INVALID_SEQUENCE"
    assert gcs_client.mission_result(mavlink2.MAV_MISSION_OPERATION_CANCELLED) == (
        "OPERATION_CANCELLED")  # fmt: skip
    end = max(mavlink2.enums["MAV_RESULT"])  # pymavlink's MAV_RESULT_ENUM_END: not a result
    for value in (end, 200):
        assert gcs_client.command_result(value) == str(value)
    assert gcs_client.mission_result(200) == "200"
