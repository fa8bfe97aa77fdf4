"""MAVLink 2 signing on the vehicle, checked by what the vehicle did: with a key file
(`quadlink controller --vehicle --signing-key`, PX4's mavlink-signing-key.bin) it signs what it
sends; unsigned, wrong-key, replayed and tampered commands leave it disarmed, every one counted
and said; a forged frame carrying a far-future timestamp does not lock the genuine ground station
out; SETUP_SIGNING takes the first key from anyone, a change only signed with the current key,
none while armed. Real processes (sitl + controller), real UDP, pymavlink's own signing."""

from __future__ import annotations

import re
import subprocess
import sys
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from quadlink.common import keyfile
from quadlink.common import signing as sg
from tests.vehicle_stack import Gcs, vehicle_stack

KEY = bytes(range(1, 33))
OTHER = bytes(range(101, 133))
N = 10  # frames of each kind


def sign_with(gcs: Gcs, key: bytes | None) -> None:
    """The ground station's own frames (gcs.send, gcs.command) signed with key (None: not)."""
    s = gcs.mav.signing
    s.secret_key, s.sign_outgoing = key, key is not None
    s.timestamp = sg.ticks(time.time())


def forger(key: bytes | None, timestamp: int | None = None) -> mavlink2.MAVLink:
    """Frames as from the ground station's stream (system 255, component 190, link 0)."""
    mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    mav.signing.secret_key, mav.signing.sign_outgoing = key, key is not None
    mav.signing.timestamp = sg.ticks(time.time()) if timestamp is None else timestamp
    return mav


def arm_frame(mav: mavlink2.MAVLink, arm: float = 1.0) -> bytes:
    data = mavlink2.MAVLink_command_long_message(1, 1, 400, 0, arm, 0, 0, 0, 0, 0, 0).pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return data


def no_ack_and_disarmed(gcs: Gcs, frames: list[bytes], within_s: float = 2.0) -> None:
    for f in frames:
        gcs.sock.sendto(f, gcs.vehicle)
    with pytest.raises(TimeoutError):
        gcs.next("COMMAND_ACK", within_s, lambda m: m.command == 400)
    assert not gcs.next("HEARTBEAT").base_mode & 128


def refused(gcs: Gcs, since: int, reason: str, n: int) -> None:
    """The vehicle's STATUSTEXTs from `since` on count n refusals for `reason`."""
    total, deadline = 0, time.monotonic() + 15.0
    while total < n and time.monotonic() < deadline:
        try:
            text = gcs.text(lambda t: t.startswith("signing refused"), since, 6.0)
        except TimeoutError:
            break
        since = len(gcs.seen)
        total += sum(int(k) for k, why in re.findall(r"(\d+) ([a-z ]+?)(?:,|$)", text[16:])
                     if why == reason)  # fmt: skip
    assert total == n, (reason, total)


@pytest.fixture
def signed_stack(tmp_path):
    key_file = tmp_path / "mavlink" / "mavlink-signing-key.bin"
    keyfile.write_key_file(key_file, sg.Signing(KEY, 0))
    with vehicle_stack(tmp_path, "--scenario", "fixed-point", "--signing-key",
                       str(key_file)) as gcs:  # fmt: skip
        yield gcs, key_file


def test_the_vehicle_signs_and_refuses_every_frame_the_key_does_not_let_in(signed_stack):
    gcs, key_file = signed_stack
    hb = gcs.next("HEARTBEAT")
    assert gcs.raw_first[2] & sg.SIGNED_FLAG  # it signs what it sends
    link_id, ts, sig = sg.trailer(gcs.raw_first)
    assert sig == sg.signature(KEY, gcs.raw_first[:-6])
    assert abs(ts - sg.ticks(time.time())) < 5 * sg.TICKS_PER_S  # the wall clock's, not 0
    assert not hb.base_mode & 128
    gcs.next("LOCAL_POSITION_NED")

    since = len(gcs.seen)
    plain = forger(None)
    no_ack_and_disarmed(gcs, [arm_frame(plain) for _ in range(N)])
    refused(gcs, since, "unsigned", N)

    since = len(gcs.seen)
    other = forger(OTHER)
    no_ack_and_disarmed(gcs, [arm_frame(other) for _ in range(N)])
    refused(gcs, since, "bad signature", N)

    # A forged frame with a far-future timestamp, on the genuine ground station's stream ...
    no_ack_and_disarmed(gcs, [arm_frame(forger(OTHER, 2**48 - 2))])
    # ... then the genuine key still arms it.
    genuine_mav = forger(KEY)
    genuine = arm_frame(genuine_mav)
    gcs.sock.sendto(genuine, gcs.vehicle)
    assert gcs.next("COMMAND_ACK", 5.0, lambda m: m.command == 400).result == 0
    gcs.next("HEARTBEAT", 5.0, lambda m: m.base_mode & 128)
    gcs.sock.sendto(arm_frame(genuine_mav, 0.0), gcs.vehicle)  # disarm on the ground
    assert gcs.next("COMMAND_ACK", 5.0, lambda m: m.command == 400).result == 0
    gcs.next("HEARTBEAT", 5.0, lambda m: not m.base_mode & 128)

    # Replays of the genuine arm, and tampered copies (the CRC made right again).
    tampered = []
    for i in range(N):
        f = bytearray(arm_frame(genuine_mav))
        f[10] ^= 1 + i  # param1's first byte
        crc = mavlink2.x25crc(bytes(f[1 : 10 + f[1]]))
        crc.accumulate(bytes([mavlink2.MAVLink_command_long_message.crc_extra]))
        f[10 + f[1] : 12 + f[1]] = crc.crc.to_bytes(2, "little")
        tampered.append(bytes(f))
    since = len(gcs.seen)
    no_ack_and_disarmed(gcs, [genuine] * N)
    refused(gcs, since, "replay", N)
    since = len(gcs.seen)
    no_ack_and_disarmed(gcs, tampered)
    refused(gcs, since, "bad signature", N)


def test_setup_signing_as_px4_takes_it(tmp_path):
    """The first key from anyone; a change unsigned refused (as any unsigned frame); none
    while armed; the current key turns it off."""
    with vehicle_stack(tmp_path, "--scenario", "fixed-point") as gcs:
        gcs.next("HEARTBEAT")
        gcs.next("LOCAL_POSITION_NED")
        assert not gcs.raw_first[2] & sg.SIGNED_FLAG  # no key: unsigned
        since = len(gcs.seen)
        gcs.send(mavlink2.MAVLink_setup_signing_message(1, 1, list(KEY), sg.ticks(time.time())))
        assert gcs.text(lambda t: "signing" in t, since) == "MAVLink signing on"
        sign_with(gcs, KEY)  # the ground station now signs, and the vehicle does
        gcs.next("HEARTBEAT", 5.0, lambda m: m.get_signed())
        since = len(gcs.seen)
        sign_with(gcs, None)
        gcs.send(mavlink2.MAVLink_setup_signing_message(1, 1, list(OTHER), 0))
        assert gcs.text(lambda t: "signing" in t, since) == "signing refused 1 unsigned"
        sign_with(gcs, KEY)
        assert gcs.command(400, 1.0).result == 0  # the key unchanged; armed: none taken now
        since = len(gcs.seen)
        gcs.send(mavlink2.MAVLink_setup_signing_message(1, 1, list(OTHER), 0))
        assert "armed" in gcs.text(lambda t: "signing" in t, since)
        assert gcs.command(400, 0.0).result == 0
        since = len(gcs.seen)
        gcs.send(mavlink2.MAVLink_setup_signing_message(1, 1, [0] * 32, 0))
        sign_with(gcs, None)  # as MAVProxy's `signing remove`: the key sent, then dropped
        assert gcs.text(lambda t: "signing" in t, since) == "MAVLink signing off"
        assert gcs.command(400, 1.0).result == 0  # unsigned obeyed again


@pytest.mark.wall
def test_quadlink_up_flies_its_mission_signed_and_persists_the_timestamp(tmp_path):
    """`quadlink up --signing-key`: the mission runner signs with the vehicle's key through the
    bridge, which forwards the signed frames as they are; nothing is refused; the key file's
    timestamp is the wall clock's at the end (written when the vehicle stops)."""
    from tests.test_up import up

    key_file = tmp_path / "key.bin"
    keyfile.write_key_file(key_file, sg.Signing(KEY, 0))
    proc = up(tmp_path, 41, "--signing-key", str(key_file))
    out, _ = proc.communicate(timeout=240)
    assert proc.returncode == 0 and "PASS: 2 items" in out, out
    log = (tmp_path / "up" / "logs" / "controller.log").read_text()
    assert "signing refused" not in log
    back = keyfile.read_key_file(key_file)
    assert back.key == KEY and abs(back.timestamp - sg.ticks(time.time())) < 60 * sg.TICKS_PER_S


def test_the_bridge_forwards_signed_frames_checks_its_required_endpoints_and_holds_the_key(
    tmp_path,
):
    """sitl + bridge + controller with [security]: the bridge refuses unsigned frames on the
    endpoint that requires signatures (they never reach the vehicle), forwards signed frames
    byte for byte (the other ground station verifies the vehicle's signature), hands a
    SETUP_SIGNING only to the vehicle (never to another ground station nor to Zenoh), and
    signs its own Zenoh commands with the key (cmd/arm arms the signing vehicle)."""
    from tests.test_bridge import get_json, monitor
    from tests.vehicle_stack import bridged_stack, free_tcp_port

    key_file = tmp_path / "key.bin"
    keyfile.write_key_file(key_file, sg.Signing(KEY, 0))
    zport = free_tcp_port()
    config = (f'[zenoh]\nlisten = ["tcp/127.0.0.1:{zport}"]\ncommands = "open"\n[security]\n'
              f'signing_key_file = "{key_file}"\nbridge_require_signed = ["gcs"]\n')  # fmt: skip
    qgc, other = Gcs(255), Gcs(245)
    with bridged_stack(tmp_path, [qgc, other], config) as bridge:
        qgc.next("HEARTBEAT")
        other.next("HEARTBEAT")
        sign_with(qgc, KEY)
        qgc.heartbeat()
        other.heartbeat()
        qgc.next("LOCAL_POSITION_NED")
        raw = b""
        while not raw.startswith(b"\xfd"):
            raw, _ = other.sock.recvfrom(65536)
        assert sg.trailer(raw)[2] == sg.signature(KEY, raw[:-6])  # byte for byte, still signed

        no_ack_and_disarmed(qgc, [arm_frame(forger(None)) for _ in range(N)])
        log = bridge.log.read_text()
        assert log.count("refused: unsigned") >= 1  # said by the bridge ...
        ctl = (tmp_path / "ctl.log").read_text()
        assert "signing refused" not in ctl  # ... and the vehicle never saw them

        with monitor(zport) as z:
            keys: list[str] = []
            sub = z.declare_subscriber("quadlink/**", lambda s: keys.append(str(s.key_expr)))
            since = len(qgc.seen)
            qgc.send(mavlink2.MAVLink_setup_signing_message(1, 1, list(KEY), 0))
            assert qgc.text(lambda t: "signing" in t, since) == "MAVLink signing on"
            time.sleep(0.5)
            sub.undeclare()
            assert keys and not any("SETUP_SIGNING" in k for k in keys)
            n = len(other.seen)
            with pytest.raises(TimeoutError):  # all that reached the other ground station
                other.next("SETUP_SIGNING", 1.0)
            assert len(other.seen) > n + 10  # it was hearing the vehicle all along

            # The other endpoint does not require signatures: its unsigned frames reach the
            # vehicle, which refuses them and sends its counts; both sides' are on Zenoh.
            no_ack_and_disarmed(other, [arm_frame(forger(None)) for _ in range(N)])
            # The counts go with each report: the first at once, the next 5 s later.
            deadline = time.monotonic() + 12.0
            while time.monotonic() < deadline:
                ok, sec = get_json(z, "quadlink/vehicle0/telemetry/security")
                if sec["vehicle_refused"].get("unsigned", 0) >= N:
                    break
                time.sleep(0.2)
            assert sec["vehicle_refused"] == {"unsigned": N, "bad signature": 0, "replay": 0,
                                              "stale stream": 0}, sec  # fmt: skip
            assert sum(sec["bridge_refused"].values()) >= N, sec
            health = subprocess.run([sys.executable, "-m", "quadlink", "health", "--signing",
                                     str(tmp_path / "stack.toml")], capture_output=True,
                                    text=True, timeout=60)  # fmt: skip
            assert health.returncode == 0, health
            assert f"by the vehicle {N} unsigned; by the bridge" in health.stdout, health.stdout

            ok, res = get_json(z, "quadlink/vehicle0/cmd/arm", b'{"arm": true}')
            assert ok and res["result"] == "ACCEPTED", res
            qgc.next("HEARTBEAT", 5.0, lambda m: m.base_mode & 128)


def test_mavproxy_sets_up_signing_then_flies_a_mission_against_the_signing_vehicle(tmp_path):
    """MAVProxy's signing module: `signing setup PASSPHRASE` (the key: SHA-256 of it) makes the
    vehicle sign and refuse unsigned frames; MAVProxy, signing, then loads a WPL file, arms and
    flies it in MISSION mode; the vehicle reached the waypoint and landed (its own log) and
    refused nothing: MAVProxy signed all it sent."""
    from tests.test_clients import WPL, MavProxy
    from tests.vehicle_stack import free_udp_port

    plan = tmp_path / "square.txt"
    plan.write_text(WPL)
    port = free_udp_port()
    with vehicle_stack(tmp_path, gcs_port=port):
        mp = MavProxy(port, tmp_path)
        try:
            mp.expect("online system 1")
            mp.do("module load signing")
            mp.expect("Loaded module signing")
            mp.do("signing setup quadlink-test")
            mp.expect("MAVLink signing on", 10.0)
            mp.do(f"wp load {plan}")
            mp.expect("Got MISSION_ACK: TYPE_MISSION: ACCEPTED")
            # Armed, then AUTO.MISSION by DO_SET_MODE at once (MAVProxy 1.8.75's `mode MISSION`
            # fails for a PX4: pymavlink's set_mode is handed PX4's (main, sub) tuple): in
            # lockstep COM_DISARM_PRFLT's 10 s pass in a fraction of a second.
            mp.do("arm throttle")
            mp.do("long DO_SET_MODE 1 4 4")
            mp.expect("Got COMMAND_ACK: DO_SET_MODE: ACCEPTED")
            log = tmp_path / "ctl.log"
            deadline = time.monotonic() + 90.0
            while "mission complete: landed" not in log.read_text():
                assert time.monotonic() < deadline, "\n".join(mp.out[-40:])
                time.sleep(0.5)
            text = log.read_text()
            assert "item 2 reached" in text and "signing refused" not in text
        finally:
            mp.close()
