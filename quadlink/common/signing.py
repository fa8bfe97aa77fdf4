"""MAVLink 2 message signing as the vehicle applies it: the MAVLink guide's rules
(mavlink-devguide en/guide/message_signing.md) with PX4's choices (PX4-Autopilot
docs/en/mavlink/message_signing.md): the key file, the unsigned allow-list, SETUP_SIGNING's
trust on first use. Pure (the key file: quadlink.common.keyfile).

A signed frame ends in 13 bytes: link id (1), timestamp (6, 10 us units since 2015-01-01 GMT),
signature (6) = the first 6 bytes of SHA-256(key + every byte of the frame before it). The
receiver checks, in this order, so that no frame without the key moves any state:
  1. the signature (a frame signed with another key, or tampered: "bad signature");
  2. its stream (link id, system, component): a timestamp not after the stream's last one is a
     replay; a stream not seen before more than 60 s behind our clock is stale.
pymavlink 2.4.50's check_signature stores the stream's timestamp before comparing the signature,
so one forged frame carrying timestamp 2^48 - 1 refuses that stream's every later genuine frame;
check() below is written not to.
"""

from __future__ import annotations

import hashlib
import hmac
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

from quadlink.common.schema import param

KEY_BYTES = 32
EPOCH_UNIX_S = 1_420_070_400  # 2015-01-01T00:00:00Z
TICKS_PER_S = 100_000  # the timestamp's unit is 10 us
NEW_STREAM_BEHIND = 6_000_000  # 60 s: a new stream further behind our clock is refused
SIGNED_FLAG = 0x01  # MAVLINK_IFLAG_SIGNED, the incompat flag
TRAILER = 13
# PX4's allow-list: accepted unsigned while signing is on (mavlink_sign_control: HEARTBEAT,
# RADIO_STATUS, ADSB_VEHICLE, COLLISION).
UNSIGNED_OK = frozenset({0, 109, 246, 247})
SETUP_SIGNING = 256
MAX_STREAMS = 256  # only frames with the key make streams; bounded all the same
REASONS = ("unsigned", "bad signature", "replay", "stale stream")
# The vehicle's refusal counts as it sends them (NAMED_VALUE_INT, names of at most 10 characters)
# with each "signing refused" STATUSTEXT; the bridge puts them on Zenoh (telemetry/security).
COUNTERS = dict(zip(REASONS, ("SGN_UNSIGN", "SGN_BADSIG", "SGN_REPLAY", "SGN_STALE"), strict=True))


def ticks(unix_s: float) -> int:
    """The signing timestamp of Unix time unix_s [s]."""
    return max(0, int((unix_s - EPOCH_UNIX_S) * TICKS_PER_S))


def is_signed(frame: bytes) -> bool:
    """Whether the frame is MAVLink 2 with the signed flag (MAVLink 1 frames never are)."""
    return len(frame) > TRAILER + 12 and frame[0] == 0xFD and bool(frame[2] & SIGNED_FLAG)


def signature(key: bytes, frame_before_signature: bytes) -> bytes:
    """The 6-byte signature of a frame whose bytes up to its timestamp are given."""
    return hashlib.sha256(key + frame_before_signature).digest()[:6]


def trailer(frame: bytes) -> tuple[int, int, bytes]:
    """(link id, timestamp, signature) of a signed frame."""
    t = frame[-TRAILER:]
    return t[0], int.from_bytes(t[1:7], "little"), t[7:]


@dataclass
class Signing:
    """One vehicle's signing state: the key (all zero: off), our timestamp, every stream's last
    timestamp, and the refusals counted by reason."""

    key: bytes = bytes(KEY_BYTES)
    timestamp: int = 0
    streams: dict[tuple[int, int, int], int] = field(default_factory=dict)
    refused: Counter = field(default_factory=Counter)
    accepted: int = 0  # signed frames accepted

    @property
    def on(self) -> bool:
        """Signing is on while the key is not all zero (PX4, MAVLink's SETUP_SIGNING)."""
        return any(self.key)

    def check(self, frame: bytes, msgid: int, sysid: int, compid: int) -> str | None:
        """None if the frame is accepted, else why not (one of REASONS; counted). Only a
        correctly signed frame updates its stream and our timestamp."""
        if not self.on:
            return None
        if not is_signed(frame):
            if msgid in UNSIGNED_OK:
                return None
            return self._refuse("unsigned")
        link_id, ts, sig = trailer(frame)
        if not hmac.compare_digest(sig, signature(self.key, frame[:-6])):
            return self._refuse("bad signature")
        stream = (link_id, sysid, compid)
        last = self.streams.get(stream)
        if last is not None and ts <= last:
            return self._refuse("replay")
        if last is None and ts + NEW_STREAM_BEHIND < self.timestamp:
            return self._refuse("stale stream")
        if last is None and len(self.streams) >= MAX_STREAMS:
            del self.streams[min(self.streams, key=self.streams.__getitem__)]
        self.streams[stream] = ts
        self.timestamp = max(self.timestamp, ts)
        self.accepted += 1
        return None

    def _refuse(self, reason: str) -> str:
        self.refused[reason] += 1
        return reason

    def next_timestamp(self, unix_s: float) -> int:
        """Our timestamp for the next frame sent: never behind the wall clock (a ground station
        that starts listening later would refuse a stream 60 s behind its clock), and always
        after the last one sent."""
        self.timestamp = max(self.timestamp + 1, ticks(unix_s))
        return self.timestamp

    def setup(self, key: bytes, initial_timestamp: int, signed_ok: bool, armed: bool
              ) -> str | None:  # fmt: skip
        """SETUP_SIGNING as PX4 applies it: None if the key was taken, else why not. The first
        key is taken from any link (trust on first use); a change, or turning signing off (an
        all-zero key), only from a frame signed with the current key (signed_ok); never while
        armed."""
        if armed:
            return "rejected while armed"
        if len(key) != KEY_BYTES:
            return "a key is 32 bytes"
        if self.on and not signed_ok:
            return "a new key must be signed with the current one"
        self.key = bytes(key)
        self.timestamp = max(self.timestamp, initial_timestamp)
        self.streams.clear()
        return None


def prepare(mav: Any, s: Signing, unix_s: float) -> None:
    """pymavlink's sender `mav` set to sign its next frame with s (or not, s off): the key and
    s.next_timestamp. Only for packing: a parser with the key set runs pymavlink's own check."""
    out = mav.signing
    out.sign_outgoing = s.on
    if s.on:
        out.secret_key, out.timestamp = s.key, s.next_timestamp(unix_s)


@dataclass(frozen=True, slots=True)
class SecurityConfig:
    """[security]: MAVLink 2 signing on the ground-station link (quadlink.common.signing)."""

    signing_key_file: str = param(
        "", doc="PX4's mavlink-signing-key.bin (the key, 32 bytes, then the timestamp, uint64 "
        "little-endian): signing is on while its key is not all zero, and SETUP_SIGNING writes "
        "it; empty: no file, so a key SETUP_SIGNING sets lasts until the process ends"
    )  # fmt: skip
    refusal_report_s: float = param(
        5.0, "s", lo=0.0, lo_open=True, doc="at most one STATUSTEXT of refused frames this often"
    )
    persist_s: float = param(
        60.0, "s", lo=0.0, lo_open=True, doc="the timestamp written to the key file this often "
        "(the MAVLink guide: at least once a minute)"
    )  # fmt: skip
    bridge_require_signed: tuple[str, ...] = param(
        (), strings=True, doc="the bridge's endpoints (gcs, offboard, ep0, ...) whose frames "
        "must be signed with the key file's key: the bridge refuses the rest as the vehicle does"
    )  # fmt: skip
