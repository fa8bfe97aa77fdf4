"""quadlink.common.signing against pymavlink's own signed frames: a genuine frame is accepted
once; unsigned, another key, replayed, tampered and stale frames are refused and counted; and a
forged frame carrying a far-future timestamp moves no state (pymavlink 2.4.50's receiver is
locked out by it: shown here too, so the test says why check() exists)."""

from __future__ import annotations

import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from quadlink.common import keyfile
from quadlink.common import signing as sg

KEY = bytes(range(32))
OTHER = bytes(32 - i for i in range(32))


def sender(key: bytes, timestamp: int, sysid: int = 255, link_id: int = 0) -> mavlink2.MAVLink:
    mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=190)
    mav.signing.secret_key, mav.signing.sign_outgoing = key, True
    mav.signing.timestamp, mav.signing.link_id = timestamp, link_id
    return mav


def arm(mav: mavlink2.MAVLink) -> bytes:
    return mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav)


def check(s: sg.Signing, frame: bytes) -> str | None:
    (m,) = mavlink2.MAVLink(None).parse_buffer(frame)
    return s.check(frame, m.get_msgId(), m.get_srcSystem(), m.get_srcComponent())


def now() -> int:
    return sg.ticks(time.time())


def test_a_genuine_frame_is_accepted_once_and_a_replay_refused():
    s = sg.Signing(KEY, now())
    f = arm(sender(KEY, now()))
    assert check(s, f) is None and s.accepted == 1
    assert check(s, f) == "replay"
    assert s.refused == {"replay": 1}


def test_unsigned_frames_are_refused_but_the_allow_list():
    s = sg.Signing(KEY, now())
    plain = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    assert check(s, arm(plain)) == "unsigned"
    hb = plain.heartbeat_encode(6, 8, 0, 0, 0).pack(plain)
    radio = plain.radio_status_encode(1, 2, 3, 4, 5, 6, 7).pack(plain)
    assert check(s, hb) is None and check(s, radio) is None
    v1 = plain.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(
        plain, force_mavlink1=True
    )
    assert check(s, v1) == "unsigned"  # MAVLink 1 cannot be signed
    assert s.refused == {"unsigned": 2}


def test_another_key_and_a_tampered_frame_are_refused():
    s = sg.Signing(KEY, now())
    assert check(s, arm(sender(OTHER, now()))) == "bad signature"
    f = bytearray(arm(sender(KEY, now())))
    f[14] ^= 0x01  # param1's byte, the CRC recomputed as a tamperer would
    body = f[1 : 10 + f[1]]
    crc = mavlink2.x25crc(bytes(body))
    crc.accumulate(bytes([mavlink2.MAVLink_command_long_message.crc_extra]))
    f[10 + f[1] : 12 + f[1]] = crc.crc.to_bytes(2, "little")
    assert check(s, bytes(f)) == "bad signature"
    assert s.refused == {"bad signature": 2} and s.accepted == 0


def test_a_new_stream_60_s_behind_is_stale_and_one_59_s_behind_accepted():
    s = sg.Signing(KEY, now())
    assert check(s, arm(sender(KEY, s.timestamp - 6_100_000, sysid=250))) == "stale stream"
    assert check(s, arm(sender(KEY, s.timestamp - 5_900_000, sysid=251))) is None


def test_a_forged_far_future_timestamp_moves_no_state():
    far = 2**48 - 2
    s = sg.Signing(KEY, now())
    assert check(s, arm(sender(OTHER, far))) == "bad signature"
    assert s.streams == {} and s.timestamp < far
    assert check(s, arm(sender(KEY, now()))) is None  # the genuine ground station still heard


def test_pymavlink_2_4_50_is_locked_out_by_that_frame():
    """Why check() exists: pymavlink stores the stream's timestamp before the signature test."""
    rx = mavlink2.MAVLink(None)
    rx.robust_parsing = True
    rx.signing.secret_key, rx.signing.timestamp = KEY, now()
    rx.parse_buffer(arm(sender(OTHER, 2**48 - 2)))
    (m,) = rx.parse_buffer(arm(sender(KEY, now())))
    assert m.get_type() == "BAD_DATA"


def test_setup_signing_trusts_the_first_key_then_needs_the_current_one():
    s = sg.Signing()
    assert not s.on and check(s, arm(mavlink2.MAVLink(None))) is None  # off: all accepted
    assert s.setup(KEY, 5, signed_ok=False, armed=True) == "rejected while armed"
    assert s.setup(KEY, 5, signed_ok=False, armed=False) is None and s.on
    assert s.setup(OTHER, 5, signed_ok=False, armed=False) is not None and s.key == KEY
    assert s.setup(bytes(32), 0, signed_ok=True, armed=False) is None and not s.on


def test_the_timestamp_never_runs_behind_the_clock_and_always_advances():
    s = sg.Signing(KEY, 0)
    a = s.next_timestamp(time.time())
    assert abs(a - now()) < sg.TICKS_PER_S
    assert s.next_timestamp(0.0) == a + 1


def test_the_key_file_is_px4s_40_bytes(tmp_path):
    p = tmp_path / "mavlink" / "mavlink-signing-key.bin"
    assert not keyfile.read_key_file(p).on
    keyfile.write_key_file(p, sg.Signing(KEY, 123456789))
    assert p.read_bytes() == KEY + (123456789).to_bytes(8, "little")
    assert p.stat().st_mode & 0o777 == 0o600
    back = keyfile.read_key_file(p)
    assert back.key == KEY and back.timestamp == 123456789
    p.write_bytes(b"short")
    with pytest.raises(ValueError, match="40"):
        keyfile.read_key_file(p)
