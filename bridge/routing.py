"""Where a MAVLink frame goes: mavlink-router's rules, as pure functions and counters. Pure.

A frame from a link reaches every other link (a broadcast) unless it names a target: then only
the links behind which that system (and, when target_component is not 0, that component) has
been seen sending. A frame never goes back to the link it came from. The frame itself is
forwarded as its bytes, never re-encoded, so MAVLink 2 signatures survive.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable, Mapping
from dataclasses import dataclass, field

Link = Hashable


def destinations(source: Link, links: Iterable[Link],
                 seen: Mapping[Link, set[tuple[int, int]]], target_system: int,
                 target_component: int) -> list[Link]:  # fmt: skip
    """The links a frame from `source` goes to. `seen[link]` holds the (sysid, compid) pairs
    that sent on that link; target_system 0 (or a message without one) is a broadcast."""
    others = [k for k in links if k != source]
    if target_system == 0:
        return others

    def behind(k: Link) -> bool:
        ids = seen.get(k, set())
        if target_component == 0:
            return any(s == target_system for s, _ in ids)
        return (target_system, target_component) in ids

    return [k for k in others if behind(k)]


def setup_signing_destinations(out: list[Link], is_vehicle: Mapping[Link, bool],
                               target_system: int) -> list[Link]:  # fmt: skip
    """Where a SETUP_SIGNING may go of the links `out` routing chose: only to the vehicle it
    names. Its key must never be forwarded on (common.xml) nor broadcast: not to another
    ground station, not to Zenoh, not into a record."""
    return [k for k in out if is_vehicle[k]] if target_system else []


@dataclass
class LinkStats:
    """What crossed one link: frames and bytes each way, and what was wrong with what came in
    (CRC errors, frames cut short, sequence gaps per sender, frames dropped as a flood) and what
    could not go out."""

    rx_frames: int = 0
    rx_bytes: int = 0
    tx_frames: int = 0
    tx_bytes: int = 0
    crc_errors: int = 0
    truncated: int = 0
    seq_gaps: int = 0  # frames missing, by each sender's sequence numbers
    flood_dropped: int = 0
    unroutable: int = 0  # targeted at a system no link has seen
    tx_dropped: int = 0  # frames that could not go to this link (a full TCP queue, a socket error)
    signing_refused: int = 0  # [security] bridge_require_signed: frames the key did not let in
    last_seq: dict[tuple[int, int], int] = field(default_factory=dict)

    def received(self, sysid: int, compid: int, seq: int, size: int) -> int:
        """Count a good frame; the number of frames its sequence number says were lost."""
        self.rx_frames += 1
        self.rx_bytes += size
        last = self.last_seq.get((sysid, compid))
        self.last_seq[(sysid, compid)] = seq
        if last is None:
            return 0
        lost = (seq - last - 1) % 256
        if lost > 128:  # far behind: a duplicate or a reordered frame, not 200 lost ones
            return 0
        self.seq_gaps += lost
        return lost

    def as_dict(self) -> dict[str, int]:
        return {k: v for k, v in vars(self).items() if k != "last_seq"}


class TokenBucket:
    """At most `rate` events a second on average, `burst` at once; time in s from the caller."""

    def __init__(self, rate: float, burst: float) -> None:
        self.rate, self.burst = rate, burst
        self.tokens, self.t = burst, None

    def take(self, now: float) -> bool:
        """One event at `now`: True if within the rate."""
        if self.t is not None:
            self.tokens = min(self.burst, self.tokens + (now - self.t) * self.rate)
        self.t = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        return False
