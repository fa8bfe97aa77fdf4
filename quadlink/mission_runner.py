"""`quadlink mission run FILE`: fly a mission file against any MAVLink vehicle and judge it.
I/O shell (pymavlink's mavutil, so any of its connection URLs works: udpin:, udpout:, tcp:).

It connects, waits for the vehicle's HEARTBEAT and a position, uploads the plan's fence and rally
points when it has them, then the mission (MISSION_COUNT, MISSION_REQUEST_INT, MISSION_ITEM_INT,
MISSION_ACK, each carrying its list's mission_type), arms, switches to AUTO.MISSION (DO_SET_MODE
1, 4, 4: PX4's encoding), and follows MISSION_ITEM_REACHED and MISSION_CURRENT until
mission_state COMPLETE (and, when the mission ends on the ground, until the vehicle disarms).
It passes when every item was reached, in order, within the timeout and, for positions, within
`tolerance_m` of the item when the vehicle says how far off it was (quadlink's STATUSTEXT
"item N reached, D m off"). It fails with the reason otherwise: the upload refused (with the
vehicle's own words), arming refused, an item not reached in time.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from typing import NamedTuple

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink is imported (DESIGN.md, pitfalls)

from pymavlink import mavutil

from quadlink.common import gcs_client
from quadlink.common.flight_modes import BY_NAME
from quadlink.controller.mission import NAV_LAND, NAV_RETURN_TO_LAUNCH, Item

mavlink = mavutil.mavlink  # the dialect mavutil reads (MAVLink 2, above)
GCS_SYSID, GCS_COMPID = 246, mavlink.MAV_COMP_ID_MISSIONPLANNER
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED


class Outcome(NamedTuple):
    """How a mission went: passed, why not, each reached item's (seq, miss [m] or NaN), the
    time it took [s]."""

    ok: bool
    reason: str
    reached: list[tuple[int, float]]
    duration_s: float


class MissionRun:
    """One mission flown over one MAVLink connection."""

    def __init__(self, url: str, say: Callable[[str], None] = print,
                 signing_key: bytes | None = None) -> None:  # fmt: skip
        self.conn = mavutil.mavlink_connection(url, source_system=GCS_SYSID,
                                               source_component=GCS_COMPID)  # fmt: skip
        if signing_key is not None:  # a ground station that holds the vehicle's key
            self.conn.setup_signing(signing_key, sign_outgoing=True)
        self.say = say
        self.target = (1, 1)
        self.last_hb = 0.0
        self.warnings: list[str] = []
        self.texts: list[str] = []

    def heartbeat(self) -> None:
        if time.monotonic() - self.last_hb >= 1.0:
            self.last_hb = time.monotonic()
            self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0,
                                         0, mavlink.MAV_STATE_ACTIVE)  # fmt: skip

    def recv(self, types: Sequence[str], timeout_s: float, where=lambda m: True):
        """The next message of one of `types` for which where(m) holds; None on timeout."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.heartbeat()
            m = self.conn.recv_match(blocking=True, timeout=0.2)
            if m is None:
                continue
            name = m.get_type()
            if name == "STATUSTEXT":
                self.texts.append(m.text)
                if m.severity <= 4:
                    self.warnings.append(m.text)
            if name in types and where(m):
                return m
        return None

    def connect(self, timeout_s: float) -> bool:
        self.heartbeat()
        hb = self.recv(["HEARTBEAT"], timeout_s, lambda m: m.type == mavlink.MAV_TYPE_QUADROTOR
                       and m.autopilot != mavlink.MAV_AUTOPILOT_INVALID)  # fmt: skip
        if hb is None:
            return False
        self.target = (hb.get_srcSystem(), hb.get_srcComponent())
        self.conn.target_system, self.conn.target_component = self.target
        return self.recv(["GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"], timeout_s) is not None

    def command(self, cmd: int, *params: float) -> int | None:
        """COMMAND_LONG (sent again after 1 s, three times); the MAV_RESULT, None if none."""
        ack = gcs_client.command(self.conn.mav.send, self.recv, self.target, cmd, *params,
                                 timeout_s=1.0, tries=3)  # fmt: skip
        return None if ack is None else ack.result

    def upload(self, items: Sequence[Item], mission_type: int = mavlink.MAV_MISSION_TYPE_MISSION
               ) -> tuple[int | None, str]:  # fmt: skip
        """The mission protocol's upload of one list (MAV_MISSION_TYPE: mission, fence, rally),
        started over after 2 s of silence, three times; (MAV_MISSION_RESULT or None, the
        vehicle's reason)."""
        self.warnings.clear()
        ack = gcs_client.upload(self.conn.mav.send, self.recv, self.target, items, mission_type,
                                timeout_s=2.0, tries=3)  # fmt: skip
        if ack is None:
            return None, "no MISSION_ACK"
        self.recv(["STATUSTEXT"], 0.3)  # the reason comes right after a refusal
        return ack.type, "; ".join(self.warnings)

    def fly(self, items: Sequence[Item], timeout_s: float, tolerance_m: float | None,
            connect_timeout_s: float = 30.0, fence: Sequence[Item] = (),
            rally: Sequence[Item] = ()) -> Outcome:  # fmt: skip
        """Upload (the fence and rally points first, when given), arm, start and follow the
        mission; its outcome."""
        t0 = time.monotonic()

        def fail(reason: str, reached=()) -> Outcome:
            self.say(f"FAIL: {reason}")
            return Outcome(False, reason, list(reached), time.monotonic() - t0)

        if not self.connect(connect_timeout_s):
            return fail(f"no vehicle (HEARTBEAT and position) within {connect_timeout_s:g} s")
        refused = self.upload_all(items, fence, rally)
        if refused is not None:
            return fail(refused)
        accepted = mavlink.MAV_RESULT_ACCEPTED
        if (r := self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)) != accepted:
            return fail(f"arming refused (result {r}): {'; '.join(self.warnings[-2:])}")
        auto_mission = (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, *BY_NAME["mission"].pair)
        if (r := self.command(mavlink.MAV_CMD_DO_SET_MODE, *auto_mission)) != accepted:
            return fail(f"AUTO.MISSION refused (result {r})")
        self.say("armed, AUTO.MISSION")
        ends_landed = items[-1].command in (NAV_LAND, NAV_RETURN_TO_LAUNCH)
        deadline = t0 + timeout_s
        complete, reached, why = self.follow(deadline, ends_landed, len(items))
        if not complete:
            nxt = len(reached)
            return fail(why or f"item {nxt} not reached within {timeout_s:g} s", reached)
        if [s for s, _ in reached] != list(range(len(items))):
            return fail(f"items reached out of order: {[s for s, _ in reached]}", reached)
        if tolerance_m is not None:
            off = [(s, d) for s, d in reached if d == d and d > tolerance_m]
            if off:
                return fail(f"items beyond {tolerance_m} m: {off}", reached)
        if ends_landed and complete and not self.landed(deadline):
            return fail("the mission ended but the vehicle did not disarm", reached)
        self.say(f"PASS: {len(items)} items in {time.monotonic() - t0:.1f} s")
        return Outcome(True, "", reached, time.monotonic() - t0)

    def upload_all(self, items: Sequence[Item], fence: Sequence[Item], rally: Sequence[Item]
                   ) -> str | None:  # fmt: skip
        """The fence and rally points first, then the mission (each only when given); why one
        was refused, or None."""
        lists = (("fence", fence, mavlink.MAV_MISSION_TYPE_FENCE),
                 ("rally", rally, mavlink.MAV_MISSION_TYPE_RALLY),
                 ("mission", items, mavlink.MAV_MISSION_TYPE_MISSION))  # fmt: skip
        for what, lst, mission_type in lists:
            if not lst:
                continue
            self.say(f"vehicle {self.target[0]}/{self.target[1]}: uploading {len(lst)} {what} "
                     "items")  # fmt: skip
            result, why = self.upload(lst, mission_type)
            if result != mavlink.MAV_MISSION_ACCEPTED:
                name = "no answer" if result is None else gcs_client.mission_result(result)
                prefix = "upload" if what == "mission" else f"{what} upload"
                return f"{prefix} refused: {name}" + (f" ({why})" if why else "")
        return None

    def follow(self, deadline: float, ends_landed: bool, n_items: int
               ) -> tuple[bool, list[tuple[int, float]], str]:  # fmt: skip
        """The mission flown until the deadline: whether the vehicle said it was complete
        (and, when it ends on the ground, disarmed), each item reached with how far off the
        vehicle said it was [m] (NaN: not said), and why it ended early ("" if it did not: a
        vehicle seen armed that disarms before the end, as one that crashed or restarted). An
        item is also reached when MISSION_CURRENT or a later MISSION_ITEM_REACHED has moved
        past it, or the mission is complete: MISSION_ITEM_REACHED is sent once and on a lossy
        link may never come (QGroundControl follows a mission by MISSION_CURRENT)."""
        reached: list[tuple[int, float]] = []
        complete = armed = False

        def past(k: int) -> None:  # every item before k reached
            for j in range(k):
                if all(s != j for s, _ in reached):
                    reached.append((j, math.nan))
                    self.say(f"item {j} reached (its MISSION_ITEM_REACHED never came)")
            reached.sort()

        while time.monotonic() < deadline:
            m = self.recv(["MISSION_ITEM_REACHED", "MISSION_CURRENT", "HEARTBEAT"],
                          deadline - time.monotonic())  # fmt: skip
            if m is None:
                break
            name = m.get_type()
            if name == "MISSION_ITEM_REACHED" and all(s != m.seq for s, _ in reached):
                past(m.seq)
                text = self.recv(["STATUSTEXT"], 1.0, lambda t, s=m.seq: f"item {s} reached"
                                 in t.text)  # fmt: skip
                miss = math.nan
                if text is not None and " m off" in text.text:
                    miss = float(text.text.split(", ")[-1].split(" m")[0])
                reached.append((m.seq, miss))
                self.say(f"item {m.seq} reached" + (f", {miss:.2f} m off" if miss == miss else ""))
            elif name == "MISSION_CURRENT" and m.mission_state == mavlink.MISSION_STATE_COMPLETE:
                complete = True
                past(n_items)
            elif name == "MISSION_CURRENT" and 0 < m.seq < n_items:
                past(m.seq)
            elif name == "HEARTBEAT" and m.get_srcSystem() == self.target[0]:
                if complete and (not ends_landed or not m.base_mode & ARMED):
                    break
                if armed and not complete and not m.base_mode & ARMED:
                    # The MISSION_CURRENT that said complete may have been lost: the 1 Hz
                    # stream repeats it.
                    if self.recv(["MISSION_CURRENT"], 2.5, lambda c: c.mission_state
                                 == mavlink.MISSION_STATE_COMPLETE) is not None:  # fmt: skip
                        past(n_items)
                        return True, reached, ""
                    return False, reached, (f"the vehicle disarmed with item {len(reached)} "
                                            "next, before the mission's end")  # fmt: skip
                armed = armed or bool(m.base_mode & ARMED)
        return complete, reached, ""

    def landed(self, deadline: float) -> bool:
        hb = self.recv(
            ["HEARTBEAT"],
            max(0.0, deadline - time.monotonic()) + 2.0,
            lambda m: m.get_srcSystem() == self.target[0] and not m.base_mode & ARMED,
        )
        return hb is not None

    def close(self) -> None:
        self.conn.close()
