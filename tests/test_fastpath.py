"""The fast path's frames are pymavlink's byte for byte: over random field values of every type
(NaN and infinities included), for every message it carries, and for every MAVLink 2 truncation
(each count of trailing fields zero, the payload cut down to one byte at most); and they decode
back to the same fields with pymavlink."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from quadlink.common import fastpath

INT_RANGES = {"int8_t": (-(2**7), 2**7 - 1), "uint8_t": (0, 2**8 - 1),
              "int16_t": (-(2**15), 2**15 - 1), "uint16_t": (0, 2**16 - 1),
              "int32_t": (-(2**31), 2**31 - 1), "uint32_t": (0, 2**32 - 1),
              "int64_t": (-(2**63), 2**63 - 1), "uint64_t": (0, 2**64 - 1)}  # fmt: skip
FLOATS = st.floats(width=32, allow_nan=True, allow_infinity=True)


def value(kind: str):
    if kind == "float":
        return FLOATS
    if kind == "double":
        return st.floats(allow_nan=True, allow_infinity=True)
    return st.integers(*INT_RANGES[kind])


def fields_of(layout: fastpath.Layout):
    """A strategy of every field of the message, by name."""
    kinds = dict(zip(layout.cls.fieldnames, layout.cls.fieldtypes, strict=True))
    return st.fixed_dictionaries({
        name: st.lists(value(kinds[name]), min_size=n, max_size=n) if n else value(kinds[name])
        for name, n in layout.fields})  # fmt: skip


def pymavlink_frame(name: str, fields: dict, seq: int) -> bytes:
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    mav.seq = seq
    return getattr(mavlink2, f"MAVLink_{name}_message")(**fields).pack(mav)


@pytest.mark.parametrize("name", sorted(fastpath.LAYOUTS))
@settings(max_examples=200, deadline=None)
@given(data=st.data(), seq=st.integers(0, 255))
def test_the_fast_frames_are_pymavlinks_byte_for_byte(name, data, seq):
    layout = fastpath.LAYOUTS[name]
    fields = data.draw(fields_of(layout))
    assert layout.frame(fields, seq, 1, 1) == pymavlink_frame(name, fields, seq)


def zero(v):
    return [0] * len(v) if isinstance(v, list) else 0


@pytest.mark.parametrize("name", sorted(fastpath.LAYOUTS))
def test_every_truncation_is_cut_as_pymavlink_cuts_it(name):
    """Fields all 1 (floats 1.5), then the last k fields in wire order set to zero, for every
    k: MAVLink 2 drops the trailing zero bytes (keeping one), and so does the fast path."""
    layout = fastpath.LAYOUTS[name]
    kinds = dict(zip(layout.cls.fieldnames, layout.cls.fieldtypes, strict=True))
    ones = {}
    for fname, n in layout.fields:
        one = 1.5 if kinds[fname] in ("float", "double") else 1
        ones[fname] = [one] * n if n else one
    lengths = set()
    for k in range(len(layout.fields) + 1):
        fields = dict(ones)
        for fname, _ in layout.fields[len(layout.fields) - k :]:
            fields[fname] = zero(fields[fname])
        frame = layout.frame(fields, 7, 1, 1)
        assert frame == pymavlink_frame(name, fields, 7), k
        lengths.add(frame[1])
    assert min(lengths) == 1 and len(lengths) > 2  # all-zero keeps one byte; cuts vary


def test_encode_advances_the_sequence_and_decodes_back():
    mav = mavlink2.MAVLink(None, srcSystem=3, srcComponent=1)
    fields = dict(time_usec=5, controls=[0.5] * 4 + [0.0] * 12, mode=129, flags=0)
    frames = [fastpath.encode("hil_actuator_controls", fields, mav) for _ in range(3)]
    rx = mavlink2.MAVLink(None)
    msgs = rx.parse_buffer(b"".join(frames))
    assert [m.get_seq() for m in msgs] == [0, 1, 2] and mav.seq == 3
    assert msgs[0].controls[:4] == [0.5] * 4 and msgs[0].mode == 129
    # A message it has no layout for goes through pymavlink, sequence and all.
    hb = fastpath.encode("heartbeat", dict(type=2, autopilot=12, base_mode=0, custom_mode=0,
                                           system_status=3, mavlink_version=3), mav)  # fmt: skip
    assert rx.parse_buffer(hb)[0].get_seq() == 3 and mav.seq == 4
    assert not math.isnan(msgs[0].controls[0])


def same(a, b) -> bool:
    """Two pymavlink messages with the same class, type, header, fields (NaN equal to NaN),
    frame, payload and CRC, whatever their getters read."""

    def seen(m):
        return (type(m).__name__, m.get_type(), m.get_msgId(), vars(m.get_header()),
                str(m.to_dict()), str(m), bytes(m.get_msgbuf()), bytes(m.get_payload()),
                m.get_crc(), m.get_signed(), m.get_link_id(), m.get_fieldnames())  # fmt: skip

    return isinstance(a, type(b)) and seen(a) == seen(b)


@pytest.mark.parametrize("name", sorted(fastpath.LAYOUTS))
@settings(max_examples=100, deadline=None)
@given(data=st.data(), seq=st.integers(0, 255))
def test_the_fast_decoding_is_pymavlinks(name, data, seq):
    fields = data.draw(fields_of(fastpath.LAYOUTS[name]))
    frame = pymavlink_frame(name, fields, seq)
    ours = fastpath.Receiver(mavlink2.MAVLink(None)).parse(frame)
    theirs = mavlink2.MAVLink(None).parse_buffer(frame)
    assert len(ours) == len(theirs) == 1 and same(ours[0], theirs[0])


def stream():
    """Frames as the simulator sends a period, with a HEARTBEAT (no fast path) among them."""
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=51)
    sensor = dict(time_usec=4000, xacc=0.0, yacc=0.0, zacc=-9.8, xgyro=0.0, ygyro=0.0,
                  zgyro=0.0, xmag=0.2, ymag=0.0, zmag=0.4, abs_pressure=955.0,
                  diff_pressure=0.0, pressure_alt=488.0, temperature=15.0,
                  fields_updated=0x1FFF, id=0)  # fmt: skip
    hb = mavlink2.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3)
    return b"".join([fastpath.encode("hil_sensor", sensor, mav), pack_of(hb, mav),
                     fastpath.encode("hil_sensor", sensor, mav)])  # fmt: skip


def robust() -> mavlink2.MAVLink:
    """A parser as the links have it: skipping garbage instead of raising."""
    mav = mavlink2.MAVLink(None)
    mav.robust_parsing = True
    return mav


def pack_of(msg, mav) -> bytes:
    from quadlink.common.wire import pack

    return pack(msg, mav)


def types(msgs) -> list[str]:
    return [m.get_type() for m in msgs]


@settings(max_examples=200, deadline=None)
@given(cuts=st.lists(st.integers(0, 400), max_size=6), garbage=st.binary(max_size=20),
       flips=st.lists(st.integers(0, 168), max_size=3), stray=st.booleans())  # fmt: skip
def test_the_receiver_reads_any_stream_as_pymavlink_alone_reads_it(cuts, garbage, flips, stray):
    """Clean or not (garbage, a stray frame start, damaged bytes), in any chunking, the
    receiver gives the messages pymavlink's robust parser gives fed the same chunks, in the
    same order."""
    clean = stream() * 2
    data = bytearray(garbage + (b"\xfd\x30" if stray else b"") + clean)
    for k in flips:
        data[len(data) - len(clean) + k] ^= 0x5A
    data = bytes(data)
    rx, ref = fastpath.Receiver(robust()), robust()
    edges = sorted({0, len(data), *(c for c in cuts if c < len(data))})
    chunks = [data[a:z] for a, z in itertools.pairwise(edges)]
    got = [m for c in chunks for m in rx.parse(c)]
    assert types(got) == types([m for c in chunks for m in ref.parse_buffer(c) or []])


def test_a_clean_stream_comes_out_whole_in_any_chunking():
    data = stream()
    for size in (1, 7, 33, len(data)):  # byte by byte up to all at once
        rx = fastpath.Receiver(robust())
        got = [m for k in range(0, len(data), size) for m in rx.parse(data[k : k + size])]
        assert types(got) == ["HIL_SENSOR", "HEARTBEAT", "HIL_SENSOR"]
        assert [m.get_seq() for m in got] == [0, 1, 2]


def test_a_stray_frame_start_holds_frames_back_until_drained():
    """0xFD and a large length before real frames: the receiver waits for that frame's end, as
    pymavlink would; drained, the held bytes parsed again without the stray start give the
    frames back (the simulator's resync)."""
    rx = fastpath.Receiver(robust())
    assert rx.parse(b"\xfd\xff" + stream()) == [] and rx.held() > 0
    held = rx.drain()
    assert rx.held() == 0 and held.startswith(b"\xfd\xff")
    assert types(rx.parse(held[2:])) == ["HIL_SENSOR", "HEARTBEAT", "HIL_SENSOR"]
