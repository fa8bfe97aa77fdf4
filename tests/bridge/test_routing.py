"""mavlink-router's rules: broadcasts reach everyone but their source, targeted frames only the
links behind which their target was seen; sequence gaps and floods are counted."""

from __future__ import annotations

from quadlink.bridge.routing import LinkStats, TokenBucket, destinations

LINKS = ["vehicle", "qgc", "mavsdk", "zenoh"]
SEEN = {"vehicle": {(1, 1)}, "qgc": {(255, 190)}, "mavsdk": {(245, 190)}, "zenoh": {(250, 191)}}


def test_a_broadcast_reaches_every_link_but_its_source():
    assert destinations("vehicle", LINKS, SEEN, 0, 0) == ["qgc", "mavsdk", "zenoh"]


def test_a_targeted_frame_reaches_only_the_link_behind_its_target():
    assert destinations("vehicle", LINKS, SEEN, 245, 190) == ["mavsdk"]
    assert destinations("qgc", LINKS, SEEN, 1, 0) == ["vehicle"]  # any component of system 1
    assert destinations("qgc", LINKS, SEEN, 1, 1) == ["vehicle"]
    assert destinations("qgc", LINKS, SEEN, 1, 42) == []  # no such component seen
    assert destinations("qgc", LINKS, SEEN, 77, 0) == []  # no such system
    assert destinations("qgc", LINKS, SEEN, 255, 190) == []  # never back to the source


def test_sequence_gaps_count_lost_frames_per_sender_and_wrap_at_256():
    st = LinkStats()
    assert st.received(1, 1, 254, 20) == 0
    assert st.received(1, 1, 255, 20) == 0
    assert st.received(1, 1, 2, 20) == 2  # 0 and 1 lost across the wrap
    assert st.received(2, 1, 9, 20) == 0  # another sender has its own sequence
    assert st.received(1, 1, 2, 20) == 0  # a duplicate is not 255 lost frames
    assert (st.rx_frames, st.rx_bytes, st.seq_gaps) == (5, 100, 2)


def test_the_token_bucket_passes_the_rate_and_cuts_the_rest():
    b = TokenBucket(rate=100.0, burst=10.0)
    passed = sum(b.take(k * 1e-4) for k in range(10_000))  # 10 000 events in 1 s
    assert 105 <= passed <= 112  # the burst plus 100 per second


def test_a_frame_no_dialect_defines_keeps_its_header_and_counts_no_loss():
    """pymavlink hands back a message it has no definition for (here ArduPilot's AHRS, which
    development.xml lacks) with sequence and ids 0; the router and recorder read them from the
    frame's own header, so a sender mixing such frames with known ones shows no gaps (the
    vehicle's CURRENT_MODE read by a common.xml parser once showed 76 in a minute)."""
    from pymavlink.dialects.v20 import ardupilotmega, common, development

    from quadlink.common.wire import header, is_bad, pack, receiver

    tx = common.MAVLink(None, srcSystem=7, srcComponent=1)
    msgs = [common.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3),
            ardupilotmega.MAVLink_ahrs_message(0, 0, 0, 0, 0, 0, 0),
            development.MAVLink_current_mode_message(0, 4 << 16, 4 << 16)] * 3  # fmt: skip
    frames = b"".join(pack(m, tx) for m in msgs)
    st = LinkStats()
    got = receiver().parse_buffer(frames)
    assert [m.get_type() for m in got][:3] == ["HEARTBEAT", "UNKNOWN_163", "CURRENT_MODE"]
    for m in got:
        assert not is_bad(m)
        seq, sysid, compid = header(m)
        assert (sysid, compid) == (7, 1)
        st.received(sysid, compid, seq, len(m.get_msgbuf()))
    assert [header(m)[0] for m in got] == list(range(9)) and st.seq_gaps == 0
