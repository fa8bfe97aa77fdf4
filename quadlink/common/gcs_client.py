"""A ground station's side of MAVLink's command and mission protocols, once for every quadlink
client of a vehicle (the bridge's Zenoh gateway, `quadlink mission run`). I/O shell.

A client is two callables, so that the same code serves any transport: `send(msg)` puts a
pymavlink message on the link to the vehicle (packing it is the transport's business), and
`recv(types, timeout_s, where)` is the next message received whose type is one of `types` and
for which where(m) holds, or None after timeout_s [s]. A reader of a pymavlink connection is one
as it is; a client fed by another thread (the gateway's router) reads an Inbox.

- command(): COMMAND_LONG until its COMMAND_ACK (https://mavlink.io/en/services/command.html):
  sent again when no ACK comes within timeout_s, `confirmation` 0 on the first transmission and
  one more on each resend, `tries` transmissions in all.
- upload(): one list, mission, fence or rally (its mission_type on every message), as
  https://mavlink.io/en/services/mission.html uploads it: MISSION_COUNT, then each item the
  vehicle asks for, as often as it asks (it asks again for a lost one), until its MISSION_ACK;
  MISSION_COUNT again when the vehicle says nothing for timeout_s, `tries` times in all.
"""

from __future__ import annotations

import math
import queue
import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol

from pymavlink.dialects.v20 import common as mavlink2

Send = Callable[[Any], None]
Recv = Callable[[Sequence[str], float, Callable[[Any], bool]], Any]

# What a vehicle answers these clients with: a transport that sorts what it receives hands on these.
MISSION_ANSWERS = ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK")
ANSWERS = ("COMMAND_ACK", *MISSION_ANSWERS)


class MissionItem(Protocol):
    """What MISSION_ITEM_INT carries of an item (controller.mission.Item's fields): x, y as int
    (degE7 in the global frames), z and the params as float."""

    frame: int
    command: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float


class Inbox:
    """recv() for a client whose messages another thread receives: that thread put()s them."""

    def __init__(self) -> None:
        self.q: queue.Queue = queue.Queue()

    def put(self, m: Any) -> None:
        self.q.put(m)

    def recv(self, types: Sequence[str], timeout_s: float,
             where: Callable[[Any], bool] = lambda m: True) -> Any:  # fmt: skip
        """The next message put of one of `types` for which where(m) holds; None on timeout."""
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0.0:
            try:
                m = self.q.get(timeout=left)
            except queue.Empty:
                break
            if m.get_type() in types and where(m):
                return m
        return None


def command(send: Send, recv: Recv, target: tuple[int, int], cmd: int, *params: float,
            timeout_s: float = 1.0, tries: int = 3) -> Any:  # fmt: skip
    """COMMAND_LONG `cmd` to target (sysid, compid), its params beyond those given NaN (unused);
    the COMMAND_ACK, None when none came after `tries` transmissions timeout_s [s] apart."""
    p = [*params, *([math.nan] * (7 - len(params)))]
    for n in range(tries):
        # confirmation counts the transmissions (uint8): the vehicle can tell a resend
        send(mavlink2.MAVLink_command_long_message(*target, cmd, min(n, 255), *p))
        ack = recv(["COMMAND_ACK"], timeout_s, lambda m: m.command == cmd)
        if ack is not None:
            return ack
    return None


def upload(send: Send, recv: Recv, target: tuple[int, int], items: Sequence[MissionItem],
           mission_type: int = mavlink2.MAV_MISSION_TYPE_MISSION, timeout_s: float = 2.0,
           tries: int = 3) -> Any:  # fmt: skip
    """The mission protocol's upload of one list (MAV_MISSION_TYPE: mission, fence, rally) to
    target (sysid, compid); the MISSION_ACK, None when the vehicle fell silent for timeout_s [s]
    `tries` times."""
    for _ in range(tries):
        send(mavlink2.MAVLink_mission_count_message(*target, len(items), mission_type))
        while (m := recv(MISSION_ANSWERS, timeout_s, lambda m: True)) is not None:
            if m.get_type() == "MISSION_ACK":
                return m
            # The deprecated MISSION_REQUEST is answered with MISSION_ITEM_INT too, as the
            # spec says; a request beyond the list is not for this upload.
            if 0 <= m.seq < len(items):
                it = items[m.seq]
                send(mavlink2.MAVLink_mission_item_int_message(
                    *target, m.seq, it.frame, it.command, int(m.seq == 0), it.autocontinue,
                    it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z,
                    mission_type))  # fmt: skip
    return None


def command_result(result: int) -> str:
    """A COMMAND_ACK's MAV_RESULT by its name ("ACCEPTED"); the number if pymavlink has none."""
    return _name("MAV_RESULT", "MAV_RESULT_", result)


def mission_result(result: int) -> str:
    """A MISSION_ACK's MAV_MISSION_RESULT by its name ("DENIED"); the number if pymavlink has
    none."""
    return _name("MAV_MISSION_RESULT", "MAV_MISSION_", result)


def _name(enum: str, prefix: str, value: int) -> str:
    entry = mavlink2.enums[enum].get(value)
    # pymavlink adds <ENUM>_ENUM_END one past the last value: no vehicle means that
    if entry is None or entry.name.endswith("_ENUM_END"):
        return str(value)
    return entry.name.removeprefix(prefix)
