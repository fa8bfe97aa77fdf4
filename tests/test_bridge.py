"""`quadlink bridge` between the real controller and pymavlink ground stations (sitl + bridge +
controller processes, UDP and Zenoh on 127.0.0.1): two ground stations at once, targeted
routing, bad input survived and counted, and the Zenoh gateway (telemetry, info, commands)."""

from __future__ import annotations

import json
import time

import pytest
import zenoh
from pymavlink.dialects.v20 import common as mavlink2

from bridge.params import ZenohConfig
from bridge.zsession import open_session
from tests.vehicle_stack import Gcs, bridged_stack, free_tcp_port


@pytest.fixture
def zport() -> int:
    return free_tcp_port()


def zenoh_config(port: int) -> str:
    return f'[zenoh]\nlisten = ["tcp/127.0.0.1:{port}"]\n'


def monitor(port: int) -> zenoh.Session:
    """A peer session connected to the bridge, as a monitor opens it."""
    return open_session(ZenohConfig(listen=(f"tcp/127.0.0.1:{port}",)), listens=False)


def test_two_ground_stations_see_and_command_and_replies_reach_their_own(tmp_path, zport):
    qgc, sdk = Gcs(255), Gcs(245)
    with bridged_stack(tmp_path, [qgc, sdk], zenoh_config(zport)) as bridge:
        qgc.next("HEARTBEAT")
        sdk.next("HEARTBEAT")
        for g in (qgc, sdk):
            g.heartbeat()  # the bridge learns who is behind which link
        qgc.next("LOCAL_POSITION_NED")
        assert sdk.command(512, 148.0).result == 0  # REQUEST_MESSAGE AUTOPILOT_VERSION
        assert sdk.next("AUTOPILOT_VERSION", 2.0).capabilities & 4  # MISSION_INT
        assert qgc.command(400, 1.0).result == 0  # both can command
        sdk.next("HEARTBEAT", 3.0, lambda m: m.base_mode & 128)  # and both see the result
        assert sdk.command(400, 0.0).result == 0  # disarm on the ground
        time.sleep(0.5)
        acks_at_qgc = [(m.command, m.target_system) for m in qgc.seen
                       if m.get_type() == "COMMAND_ACK"]  # fmt: skip
        assert acks_at_qgc == [(400, 255)]  # the ACKs addressed to 245 never reached it
        assert all(m.target_system == 245 for m in sdk.seen if m.get_type() == "COMMAND_ACK")
        assert "vehicle" in bridge.text() and bridge.proc.poll() is None


def test_bad_input_is_counted_and_routing_goes_on(tmp_path, zport):
    """Garbage, a truncated frame, a CRC error and a flood from a ground station: counted per
    link (the Zenoh info queryable says so), and the vehicle still answers afterwards."""
    gcs = Gcs()
    with bridged_stack(tmp_path, [gcs], zenoh_config(zport)) as bridge:
        gcs.next("HEARTBEAT")
        hb = mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(gcs.mav)
        gcs.sock.sendto(b"\x00garbage\xfd\x01", gcs.vehicle)
        gcs.sock.sendto(hb[:-3], gcs.vehicle)  # cut short
        bad = bytearray(hb)
        bad[-1] ^= 0xFF
        gcs.sock.sendto(bytes(bad), gcs.vehicle)  # CRC error
        for _ in range(3000):  # a flood: 3000 frames at once, beyond the burst of 500
            gcs.sock.sendto(hb, gcs.vehicle)
        time.sleep(0.3)
        assert gcs.command(512, 148.0, timeout_s=5.0).result == 0  # routing goes on
        with monitor(zport) as z:
            info = None
            for _ in range(20):
                replies = list(z.get("quadlink/vehicle0/info", timeout=2.0))
                if replies and replies[0].ok:
                    info = json.loads(replies[0].ok.payload.to_bytes())
                    break
                time.sleep(0.2)
        assert info is not None
        st = info["links"]["gcs"]
        assert st["crc_errors"] >= 1 and st["truncated"] >= 1 and st["flood_dropped"] > 1000
        assert bridge.proc.poll() is None
        for kind in ("bad frame", "truncated frame", "flood"):
            assert kind in bridge.text()
