"""A fast path for the MAVLink messages that cross every lockstep period (HIL_SENSOR,
HIL_STATE_QUATERNION, ODOMETRY and HIL_GPS out of the simulator, HIL_ACTUATOR_CONTROLS back):
each message's wire layout taken once from pymavlink's generated class (its struct, field order,
array lengths, CRC extra), then one struct pack and one CRC call per frame. The frames are
pymavlink's byte for byte (MAVLink 2, unsigned, trailing zero bytes of the payload cut down to
one, as MAVLink 2 sends them; tests/test_fastpath.py checks it over random fields and every
truncation); pymavlink still encodes and decodes everything else.
"""

from __future__ import annotations

import os
import struct
import sys
from collections.abc import Callable, Mapping
from functools import cached_property
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2
from pymavlink.generator import mavcrc

from quadlink.common.wire import pack

_HEADER = struct.Struct("<BBBBBBBHB")  # magic, len, incompat, compat, seq, sysid, compid, msgid
_CRC = struct.Struct("<H")
MAGIC_V2 = 0xFD


def _crc(data: bytes, extra: int) -> int:
    """CRC-16/MCRF4XX, MAVLink's, of data then the message's CRC extra byte: fastcrc's when
    pymavlink found it (chained: the CRC has no final XOR), else pymavlink's own."""
    if _MCRF4XX is not None:
        return _MCRF4XX(_EXTRA[extra], _MCRF4XX(data, 0xFFFF))
    return mavcrc.x25crc(data + _EXTRA[extra]).crc


_MCRF4XX = mavcrc.mcrf4xx
_EXTRA = [bytes((i,)) for i in range(256)]


class Layout:
    """One message's wire layout, read from its pymavlink class."""

    def __init__(self, cls: Any) -> None:
        self.cls, self.id = cls, cls.id
        self.extra = cls.crc_extra
        self.struct = cls.unpacker
        self.fields = tuple(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
        msg_id = self.id

        def header(m: Any) -> Any:
            f = m._msgbuf
            return mavlink2.MAVLink_header(msg_id, f[2], f[3], f[1], f[4], f[5], f[6])

        # The decoded message's class: pymavlink's, with what its __init__ (and
        # MAVLink_message's) set besides the fields as class attributes, and its header made
        # from the frame when first asked for (get_srcSystem, get_seq, ...), so a decode sets
        # only the fields, the frame, the payload and the CRC.
        self.decoded = type(cls.__name__, (cls,), {
            "__module__": cls.__module__, "_fieldnames": cls.fieldnames, "_type": cls.msgname,
            "_signed": False, "_link_id": None, "_instances": None,
            "_instance_field": cls.instance_field, "_instance_offset": cls.instance_offset,
            "_header": cached_property(header)})  # fmt: skip
        # The per-field work of packing and unpacking, written out once for this message as
        # pymavlink's generator writes its pack(): no loop over the fields per frame. _payload
        # is what pymavlink's decode keeps, msgbuf[6:-2] (its MAVLink 1 header length, also
        # for MAVLink 2 frames).
        packed, built, i = [], [], 0
        for name, n in self.fields:
            packed.append(f"*f[{name!r}]" if n else f"f[{name!r}]")
            built.append(f"{name!r}: " + (f"list(v[{i}:{i + n}])" if n else f"v[{i}]"))
            i += n or 1
        ns: dict[str, Any] = {"_pack": self.struct.pack, "_unpack": self.struct.unpack,
                              "_size": self.struct.size, "_new": object.__new__,
                              "_cls": self.decoded}  # fmt: skip
        source = (
            f"def payload(f):\n    return _pack({', '.join(packed)})\n"
            "def decode(frame, crc):\n"
            "    n = frame[1]\n"
            "    p = frame[10 : 10 + n]\n"
            "    v = _unpack(p if n == _size else p + bytes(_size - n))\n"
            "    m = _new(_cls)\n"
            "    m.__dict__ = {'_payload': frame[6:-2], '_msgbuf': bytearray(frame), '_crc': crc, "
            f"{', '.join(built)}}}\n"
            "    return m\n"
        )
        exec(source, ns)  # fmt: skip
        self.payload: Callable[[Mapping[str, Any]], bytes] = ns["payload"]
        """The full payload of a mapping of every field by name (arrays as sequences)."""
        self.decode: Callable[[bytes, int], Any] = ns["decode"]
        """The message of a whole, checked frame and its CRC, as pymavlink's decode gives it."""

    def frame(self, fields: Mapping[str, Any], seq: int, sysid: int, compid: int) -> bytes:
        """The MAVLink 2 frame of `fields`, as pymavlink packs it."""
        p = self.payload(fields)
        n = max(1, len(p.rstrip(b"\0")))
        body = _HEADER.pack(MAGIC_V2, n, 0, 0, seq, sysid, compid, self.id & 0xFFFF,
                            self.id >> 16)[1:] + p[:n]  # fmt: skip
        return b"\xfd" + body + _CRC.pack(_crc(body, self.extra))


# QUADLINK_FASTPATH=0 sends everything through pymavlink: the benchmarks' baseline.
ENABLED = os.environ.get("QUADLINK_FASTPATH", "1") != "0"
FAST = ("hil_sensor", "hil_state_quaternion", "odometry", "hil_gps", "hil_actuator_controls")
LAYOUTS = {name: Layout(getattr(mavlink2, f"MAVLink_{name}_message")) for name in FAST}


def encode(name: str, fields: Mapping[str, Any], mav: Any) -> bytes:
    """The frame of message `name` (pymavlink's lower-case name) from `mav`'s system, advancing
    its sequence number: by the fast path where it has the layout, else by pymavlink."""
    layout = LAYOUTS.get(name) if ENABLED else None
    if layout is None or mav.signing.sign_outgoing:
        return pack(getattr(mavlink2, f"MAVLink_{name}_message")(**fields), mav)
    data = layout.frame(fields, mav.seq, mav.srcSystem, mav.srcComponent)
    mav.seq = (mav.seq + 1) % 256
    return data


BY_ID = {layout.id: layout for layout in LAYOUTS.values()}


class Receiver:
    """The messages of a byte stream, as pymavlink's parser `mav` (robust) gives them: while
    the stream is clean (whole MAVLink 2 frames of messages the dialect defines, unsigned, CRCs
    good), each frame is taken whole, a fast-path message decoded by its layout and any other
    by `mav`; from the first thing that is not (garbage, a stray frame start, a damaged or
    signed frame), everything goes to `mav` until it holds nothing back, so a bad stream is
    read, reported and resynchronised exactly as pymavlink alone reads it."""

    def __init__(self, mav: Any) -> None:
        self.mav, self.buf = mav, bytearray()
        self.known = sys.modules[type(mav).__module__].mavlink_map

    def parse(self, data: bytes) -> list:
        """The messages `data` completes."""
        self.buf += data
        b, out = self.buf, []
        while b:
            if self.mav.buf_len() == 0 and b[0] == MAGIC_V2:
                if len(b) < 10:
                    break  # wait for the header
                total = 12 + b[1] + (13 if b[2] & 1 else 0)  # header, payload, CRC, signature
                if len(b) < total:
                    break  # wait for the frame
                msgid = b[7] | b[8] << 8 | b[9] << 16
                cls = self.known.get(msgid)
                if cls is not None and not b[2] & 1:
                    crc = _CRC.unpack_from(b, total - 2)[0]
                    frame = bytes(b) if total == len(b) else bytes(b[:total])
                    if crc == _crc(frame[1:-2], cls.crc_extra):
                        del b[:total]
                        layout = BY_ID.get(msgid) if ENABLED else None
                        if layout is not None:
                            out.append(layout.decode(frame, crc))
                        else:
                            out += self.mav.parse_buffer(frame) or []
                        continue
            out += self.mav.parse_buffer(bytes(b)) or []
            b.clear()
        return out

    def held(self) -> int:
        """How many bytes wait for a frame's end (the receiver's and its parser's)."""
        return len(self.buf) + self.mav.buf_len()

    def drain(self) -> bytes:
        """The bytes held back, by the receiver or its parser, waiting for a frame's end; both
        emptied (a stray frame start can hold real frames back: the caller parses them again)."""
        mav = self.mav
        held = bytes(self.buf) + bytes(mav.buf[mav.buf_index :])
        self.buf.clear()
        mav.buf, mav.buf_index = bytearray(), 0
        mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
        mav.have_prefix_error = False
        return held
