"""Packing MAVLink messages for the wire with the sender's sequence number.

pymavlink's `msg.pack(mav)` stamps mav.seq but only `mav.send()` advances it: every process that
packs its own frames must advance it too, or every frame carries sequence 0 and a ground station
(or the bridge's counters) cannot see a lost frame.
"""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import common as mavlink2


def receiver() -> mavlink2.MAVLink:
    """A MAVLink 2 parser that skips garbage instead of raising (one per stream it reads)."""
    mav = mavlink2.MAVLink(None)
    mav.robust_parsing = True
    return mav


def pack(msg: Any, mav: Any) -> bytes:
    """The frame of `msg` from `mav`'s system; advances mav's sequence number."""
    data = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return data
