"""Link faults for `quadlink relay`, with netem's meanings (tc-netem(8)), seeded. Pure.

`tc netem` needs the kernel's sch_netem, which these machines lack, and Toxiproxy is TCP
only; so the relay applies them in user space. Per datagram (UDP), in this order: loss
(dropped with probability `loss`), corruption (one random bit flipped with probability
`corrupt`), duplication (sent twice with probability `duplicate`), then a delay of `delay_s`
plus U(-jitter_s, +jitter_s) (at least 0) unless `reorder` sends it at once (netem's reorder:
that fraction goes ahead of the delayed ones); at a bandwidth cap (`rate_bps`) each one also
waits for the ones before it to be sent, and one that would wait longer than `queue_s` is
dropped. Delivery is in the order of the times so drawn, as netem's time-ordered queue: jitter
can reorder too. A byte stream (TCP) takes the delay, jitter (order kept), cap and stalls; it
cannot duplicate or corrupt without breaking what TCP guarantees, and its loss is what a real TCP
link shows of it (Recovery): a lost segment (one read of the relay's) is sent again once three
later segments have reached the receiver (RFC 5681's fast retransmit: their duplicate ACKs back,
the retransmission forward, three one-way delays after the third) or, if fewer come, `rto_s`
after it was sent (RFC 6298's timeout; 200 ms, Linux's TCP_RTO_MIN), and the stream behind it
waits for it (head-of-line blocking). One loss at a time: the segments held behind a lost one
are not drawn, so of a steady stream a fraction loss / (1 + 3 loss) is lost (7.7 % at 10 %).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from quadlink.common.schema import ConfigError

RTO_S = 0.2  # Linux's TCP_RTO_MIN [s]


@dataclass(frozen=True, slots=True)
class Faults:
    """What the relay does to each direction's traffic (module docstring)."""

    loss: float = 0.0  # probability, per datagram
    delay_s: float = 0.0
    jitter_s: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    corrupt: float = 0.0
    rate_bps: float = 0.0  # bit/s; 0: no cap
    queue_s: float = 1.0  # at the cap, a datagram waiting longer is dropped
    stall_every_s: float = 0.0  # TCP: every this often ... (0: never)
    stall_s: float = 0.0  # ... forward nothing for this long
    reset_after_s: float = 0.0  # TCP: reset each connection this long after it opened (0: never)
    rto_s: float = RTO_S  # TCP: a lost segment is sent again this much later

    def __post_init__(self) -> None:
        for name in ("loss", "duplicate", "reorder", "corrupt"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ConfigError(f"relay: {name} = {v}: a probability, in [0, 1]")
        for name in ("delay_s", "jitter_s", "rate_bps", "queue_s", "stall_every_s", "stall_s",
                     "reset_after_s", "rto_s"):  # fmt: skip
            v = getattr(self, name)
            if not (v >= 0.0 and np.isfinite(v)):
                raise ConfigError(f"relay: {name} = {v}: must be finite and >= 0")
        if self.stall_s and self.stall_s >= self.stall_every_s:
            raise ConfigError("relay: stall_s must be shorter than stall_every_s")


@dataclass
class Lane:
    """One direction's state: when the cap frees up, and what was done, by kind."""

    busy_until: float = -np.inf
    counts: Counter = field(default_factory=Counter)


def schedule(f: Faults, lane: Lane, rng: np.random.Generator, data: bytes, now: float
             ) -> list[tuple[float, bytes]]:  # fmt: skip
    """(time to send, bytes) for each copy of the datagram that arrived at `now` [s]."""
    lane.counts["in"] += 1
    if f.loss and rng.random() < f.loss:
        lane.counts["lost"] += 1
        return []
    if f.corrupt and data and rng.random() < f.corrupt:
        bit = int(rng.integers(len(data) * 8))
        b = bytearray(data)
        b[bit // 8] ^= 1 << (bit % 8)
        data = bytes(b)
        lane.counts["corrupted"] += 1
    copies = 1
    if f.duplicate and rng.random() < f.duplicate:
        copies = 2
        lane.counts["duplicated"] += 1
    out = []
    for _ in range(copies):
        at = now
        if f.rate_bps:
            start = max(now, lane.busy_until)
            if start - now > f.queue_s:
                lane.counts["queue full"] += 1
                continue
            lane.busy_until = start + len(data) * 8.0 / f.rate_bps
            at = lane.busy_until
        if f.reorder and rng.random() < f.reorder:
            lane.counts["reordered"] += 1
        else:
            wobble = rng.uniform(-f.jitter_s, f.jitter_s) if f.jitter_s else 0.0
            at += max(0.0, f.delay_s + wobble)
        out.append((at, data))
    lane.counts["out"] += len(out)
    return out


DUPACKS = 3  # RFC 5681: the third duplicate ACK sends the lost segment again


@dataclass
class Recovery:
    """A TCP direction's lost segment, from when it was sent, and what waits behind it."""

    lost_at: float
    held: list[bytes]
    later: int = 0  # segments sent after it

    def due(self, f: Faults, now: float) -> float | None:
        """When what is held reaches the receiver, once known (None: not yet)."""
        if self.later >= DUPACKS:
            return now + 3.0 * f.delay_s
        if now >= self.lost_at + f.rto_s:
            return now + f.delay_s
        return None


def segment_lost(f: Faults, lane: Lane, rng: np.random.Generator) -> bool:
    """Whether a TCP segment is lost (and will be sent again: Recovery)."""
    if f.loss and rng.random() < f.loss:
        lane.counts["retransmitted"] += 1
        return True
    return False


def stalled(f: Faults, since_open_s: float) -> float:
    """How long a byte stream open for since_open_s [s] stays stalled from now (0: not)."""
    if not f.stall_s:
        return 0.0
    phase = since_open_s % f.stall_every_s
    return max(0.0, f.stall_every_s - phase) if phase >= f.stall_every_s - f.stall_s else 0.0
