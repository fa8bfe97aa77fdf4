"""Packing MAVLink messages for the wire with the sender's sequence number.

pymavlink's `msg.pack(mav)` stamps mav.seq but only `mav.send()` advances it: every process that
packs its own frames must advance it too, or every frame carries sequence 0 and a ground station
(or the bridge's counters) cannot see a lost frame.
"""

from __future__ import annotations

from typing import Any

# The parsers read development.xml, a superset of common.xml: PX4 and QGroundControl speak some
# of its messages (the standard-modes protocol the vehicle serves), and pymavlink hands a message
# it has no definition for back without its header (sequence and ids read 0).
from pymavlink.dialects.v20 import development as dialect


def receiver() -> dialect.MAVLink:
    """A MAVLink 2 parser that skips garbage instead of raising (one per stream it reads)."""
    mav = dialect.MAVLink(None)
    mav.robust_parsing = True
    return mav


def is_bad(m: Any) -> bool:
    """A receiver's report of a frame it could not read (bad CRC, garbage)."""
    return isinstance(m, dialect.MAVLink_bad_data)


def header(m: Any) -> tuple[int, int, int]:
    """(sequence, system id, component id) from the frame's own header: right for a message no
    dialect defines, whose pymavlink object reports zeros."""
    buf = m.get_msgbuf()
    if buf[0] == 0xFD:  # MAVLink 2: magic, len, incompat, compat, seq, sysid, compid
        return buf[4], buf[5], buf[6]
    return buf[2], buf[3], buf[4]  # MAVLink 1: magic, len, seq, sysid, compid


def pack(msg: Any, mav: Any) -> bytes:
    """The frame of `msg` from `mav`'s system; advances mav's sequence number."""
    data = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return data
