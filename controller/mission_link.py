"""The vehicle's side of the MAVLink mission protocol (https://mavlink.io/en/services/mission.html).

Upload: MISSION_COUNT, then the vehicle asks for each item with MISSION_REQUEST_INT addressed to
the uploader, asks again after RETRY_S without an answer (RETRIES times, then drops the upload
with MISSION_ACK OPERATION_CANCELLED), checks every item as it comes and the whole mission at the
end (controller.mission.check_mission), and ends with one MISSION_ACK. A refused upload keeps the
old mission. Download: MISSION_REQUEST_LIST, MISSION_COUNT, then MISSION_ITEM_INT per
MISSION_REQUEST_INT (MISSION_ITEM per the deprecated MISSION_REQUEST). MISSION_CLEAR_ALL and
MISSION_SET_CURRENT as the spec says. Three lists, each its own mission_type: MISSION, FENCE
and RALLY (controller.geofence); every message of a transfer carries its list's type, one
upload is under way at a time, and MISSION_CLEAR_ALL of type ALL clears all three.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink2

from quadlink.controller import mission as ms

log = logging.getLogger("quadlink.mission")

RETRY_S = 1.0  # re-request an item not answered within this long (DESIGN.md, ground stations)
RETRIES = 5
MISSION_TYPE_MISSION, MISSION_TYPE_FENCE = (mavlink2.MAV_MISSION_TYPE_MISSION,
                                            mavlink2.MAV_MISSION_TYPE_FENCE)  # fmt: skip
MISSION_TYPE_RALLY = mavlink2.MAV_MISSION_TYPE_RALLY
MISSION_TYPE_ALL = mavlink2.MAV_MISSION_TYPE_ALL
LISTS = {MISSION_TYPE_MISSION: "mission", MISSION_TYPE_FENCE: "fence", MISSION_TYPE_RALLY: "rally"}
OUR_COMPONENTS = (0, 1, 190)  # the autopilot, and MAV_COMP_ID_MISSIONPLANNER some GCSes target
MAV_SEVERITY_WARNING, MAV_SEVERITY_INFO = mavlink2.MAV_SEVERITY_WARNING, mavlink2.MAV_SEVERITY_INFO


@dataclass
class Upload:
    """An upload under way."""

    peer: tuple[int, int]  # the uploader's (sysid, compid)
    count: int
    mission_type: int = MISSION_TYPE_MISSION
    items: list[ms.Item] = field(default_factory=list)
    asked_wall: float = 0.0
    retries: int = 0


def item_from_message(m) -> ms.Item:
    """MISSION_ITEM_INT as it is; MISSION_ITEM's float degrees as degE7 in global frames."""
    x, y = m.x, m.y
    if m.get_type() == "MISSION_ITEM":
        scale = 1e7 if m.frame in ms.GLOBAL_FRAMES else 1.0
        x, y = round(x * scale), round(y * scale)
    return ms.Item(m.frame, m.command, m.autocontinue, m.param1, m.param2, m.param3, m.param4,
                   int(x), int(y), float(m.z))  # fmt: skip


Check = Callable[[Sequence[ms.Item]], "ms.Refusal | None"]


class MissionProtocol:
    """The mission protocol endpoint. `send` puts a message on the vehicle link, `say` a
    STATUSTEXT; `check` judges a whole list by its mission_type, `busy` refuses changes to the
    mission while it is flown, `set_current` jumps to an item (False: no such item), `changed`
    hears which list was replaced."""

    def __init__(self, sysid: int, send: Callable[[object], None],
                 say: Callable[[int, str], None], check: Mapping[int, Check],
                 busy: Callable[[], str | None], set_current: Callable[[int], bool],
                 changed: Callable[[int], None] = lambda mission_type: None) -> None:  # fmt: skip
        self.sysid, self.send, self.say = sysid, send, say
        self.check, self.busy, self.set_current, self.changed = check, busy, set_current, changed
        self.lists: dict[int, tuple[ms.Item, ...]] = {t: () for t in LISTS}
        self.upload: Upload | None = None
        # (peer, mission_type, last seq, result) of the last upload, to answer a lost ACK again
        self.finished: tuple[tuple[int, int], int, int, int] | None = None
        self.faults = 0  # messages that fit no transfer

    @property
    def items(self) -> tuple[ms.Item, ...]:
        """The mission."""
        return self.lists[MISSION_TYPE_MISSION]

    def replace(self, mission_type: int, items: Sequence[ms.Item]) -> None:
        self.lists[mission_type] = tuple(items)
        self.changed(mission_type)

    # ------------------------------------------------------------ messages
    def on_message(self, m) -> None:
        """One mission message from a ground station."""
        if m.target_system not in (0, self.sysid) or m.target_component not in OUR_COMPONENTS:
            return
        peer = (m.get_srcSystem(), m.get_srcComponent())
        kind = m.get_type()
        mission_type = getattr(m, "mission_type", MISSION_TYPE_MISSION)
        if kind == "MISSION_ACK":
            return  # the end of a download: nothing to do
        if kind == "MISSION_SET_CURRENT":
            if not self.set_current(m.seq):
                self.say(MAV_SEVERITY_WARNING, f"mission: no item {m.seq}")
            return
        if mission_type not in (*LISTS, MISSION_TYPE_ALL) or (
                mission_type == MISSION_TYPE_ALL and kind != "MISSION_CLEAR_ALL"):  # fmt: skip
            self.ack(peer, ms.UNSUPPORTED, mission_type)
            return
        if kind == "MISSION_COUNT":
            self.on_count(peer, m.count, mission_type)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self.on_item(peer, m, mission_type)
        elif kind == "MISSION_REQUEST_LIST":
            self.send(mavlink2.MAVLink_mission_count_message(
                *peer, len(self.lists[mission_type]), mission_type))  # fmt: skip
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self.on_request(peer, m.seq, kind == "MISSION_REQUEST_INT", mission_type)
        elif kind == "MISSION_CLEAR_ALL":
            self.on_clear(peer, mission_type)

    def on_clear(self, peer: tuple[int, int], mission_type: int) -> None:
        types = tuple(LISTS) if mission_type == MISSION_TYPE_ALL else (mission_type,)
        why = self.busy() if MISSION_TYPE_MISSION in types else None
        if why is not None:
            self.refuse(peer, ms.Refusal(ms.DENIED, f"mission clear refused: {why}"),
                        mission_type)  # fmt: skip
            return
        if self.upload is not None and self.upload.mission_type in types:
            self.upload = None
        for t in types:
            self.replace(t, ())
        self.ack(peer, ms.ACCEPTED, mission_type)
        self.say(MAV_SEVERITY_INFO, " and ".join(LISTS[t] for t in types) + " cleared")

    def on_count(self, peer: tuple[int, int], count: int, mission_type: int) -> None:
        name = LISTS[mission_type]
        if self.upload is not None and self.upload.peer != peer:
            self.ack(peer, ms.DENIED, mission_type)  # one upload at a time; its owner may restart
            return
        why = self.busy() if mission_type == MISSION_TYPE_MISSION else None
        if why is not None:
            self.refuse(peer, ms.Refusal(ms.DENIED, f"mission upload refused: {why}"),
                        mission_type)  # fmt: skip
            return
        if count > ms.MAX_ITEMS:
            self.refuse(peer, ms.Refusal(ms.NO_SPACE, f"{name} of {count} items: too many"),
                        mission_type)  # fmt: skip
            return
        if count == 0:
            self.upload = None
            self.replace(mission_type, ())
            self.ack(peer, ms.ACCEPTED, mission_type)
            self.say(MAV_SEVERITY_INFO, f"{name} cleared")
            return
        self.upload = Upload(peer, count, mission_type)
        self.request()

    def on_item(self, peer: tuple[int, int], m, mission_type: int) -> None:
        up = self.upload
        if up is None or up.peer != peer or up.mission_type != mission_type:
            if self.finished is not None and self.finished[:3] == (peer, mission_type, m.seq):
                self.ack(peer, self.finished[3], mission_type)  # our ACK was lost: again
            else:
                self.faults += 1
                log.warning("%s item %d from %s with no upload of it under way",
                            LISTS[mission_type], m.seq, peer)  # fmt: skip
            return
        if m.seq != len(up.items):
            if m.seq > len(up.items):
                self.request()  # skipped one: ask for the one we need
            return  # a duplicate of one we have
        item = item_from_message(m)
        # Mission items are judged as they come; a fence's polygon only once it is whole.
        why = ms.check_item(m.seq, item) if mission_type == MISSION_TYPE_MISSION else None
        if why is None:
            up.items.append(item)
            up.retries = 0
            if len(up.items) < up.count:
                self.request()
                return
            why = self.check[mission_type](up.items)
        self.finished = (peer, mission_type, m.seq, ms.ACCEPTED if why is None else why.result)
        if why is not None:
            self.refuse(peer, why, mission_type)
            return
        self.upload = None
        self.replace(mission_type, up.items)
        self.ack(peer, ms.ACCEPTED, mission_type)
        n = len(up.items)
        self.say(MAV_SEVERITY_INFO, f"{LISTS[mission_type]}: {n} item{'s' * (n != 1)} accepted")

    def on_request(self, peer: tuple[int, int], seq: int, as_int: bool, mission_type: int
                   ) -> None:  # fmt: skip
        items = self.lists[mission_type]
        if not 0 <= seq < len(items):
            self.ack(peer, ms.INVALID_SEQUENCE, mission_type)
            return
        it = items[seq]
        x, y = it.x, it.y
        if as_int:
            make = mavlink2.MAVLink_mission_item_int_message
        else:  # the deprecated float form: degrees
            make = mavlink2.MAVLink_mission_item_message
            scale = 1e-7 if it.frame in ms.GLOBAL_FRAMES else 1.0
            x, y = x * scale, y * scale  # type: ignore[assignment]
        self.send(make(*peer, seq, it.frame, it.command, 0, it.autocontinue, it.param1,
                       it.param2, it.param3, it.param4, x, y, it.z, mission_type))  # fmt: skip

    # ------------------------------------------------------------ time
    def poll(self, now: float | None = None) -> None:
        """Ask again for an item not answered, or drop an abandoned upload."""
        up = self.upload
        if up is None:
            return
        now = time.monotonic() if now is None else now
        if now - up.asked_wall < RETRY_S:
            return
        if up.retries >= RETRIES:
            self.upload = None
            self.ack(up.peer, ms.OPERATION_CANCELLED, up.mission_type)
            self.say(MAV_SEVERITY_WARNING, f"{LISTS[up.mission_type]} upload timed out at item "
                     f"{len(up.items)}: old kept")  # fmt: skip
            return
        up.retries += 1
        self.request()

    # ------------------------------------------------------------ replies
    def request(self) -> None:
        up = self.upload
        assert up is not None
        up.asked_wall = time.monotonic()
        self.send(mavlink2.MAVLink_mission_request_int_message(*up.peer, len(up.items),
                                                               up.mission_type))  # fmt: skip

    def ack(self, peer: tuple[int, int], result: int, mission_type: int = 0) -> None:
        self.send(mavlink2.MAVLink_mission_ack_message(*peer, result, mission_type))

    def refuse(self, peer: tuple[int, int], why: ms.Refusal, mission_type: int) -> None:
        """An upload refused: the old list stays."""
        if self.upload is not None and self.upload.peer == peer:
            self.upload = None
        self.ack(peer, why.result, mission_type)
        self.say(MAV_SEVERITY_WARNING, why.reason)
