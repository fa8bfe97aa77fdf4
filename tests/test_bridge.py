"""`quadlink bridge` between the real controller and pymavlink ground stations (sitl + bridge +
controller processes, UDP and Zenoh on 127.0.0.1): two ground stations at once, targeted
routing, bad input survived and counted, and the Zenoh gateway (telemetry, info, commands)."""

from __future__ import annotations

import contextlib
import itertools
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh
from pymavlink.dialects.v20 import common as mavlink2

from quadlink.bridge.params import ZenohConfig
from quadlink.bridge.zsession import open_session
from quadlink.up import stop
from tests.vehicle_stack import Gcs, bridged_stack, foxglove_state, free_tcp_port

CLIENTS = Path(__file__).parent / "clients"


@pytest.fixture
def zport() -> int:
    return free_tcp_port()


def zenoh_config(port: int) -> str:
    """The bridge on `port`, cmd/* open to anyone: these tests are about what the commands do;
    who may send them is tests/test_zenoh_access.py's."""
    return f'[zenoh]\nlisten = ["tcp/127.0.0.1:{port}"]\ncommands = "open"\n'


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
    link (the Zenoh info queryable says so), and the vehicle still answers afterwards.

    The bucket counts frames as the router reads them, and a busy router reads this flood at a
    few thousand frames/s (the kernel holds the rest): at the default 5000 frames/s nothing
    needs cutting. At 1000 frames/s some always does."""
    gcs = Gcs()
    flood_limit = "max_rx_rate = 1000.0\n"
    with bridged_stack(tmp_path, [gcs], zenoh_config(zport), bridge_table=flood_limit) as bridge:
        gcs.next("HEARTBEAT")
        hb = mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(gcs.mav)
        gcs.sock.sendto(b"\x00garbage\xfd\x01", gcs.vehicle)
        gcs.sock.sendto(hb[:-3], gcs.vehicle)  # cut short
        bad = bytearray(hb)
        bad[-1] ^= 0xFF
        gcs.sock.sendto(bytes(bad), gcs.vehicle)  # CRC error
        for _ in range(3000):  # a flood: 3000 frames at once, beyond the burst of 500
            gcs.sock.sendto(hb, gcs.vehicle)
        # Routing goes on: once the router has read what the kernel held of the flood, a
        # command gets through (retried as ground stations do, while the backlog drains).
        ack = None
        for _ in range(5):
            with contextlib.suppress(TimeoutError):
                ack = gcs.command(512, 148.0, timeout_s=1.0)
                break
        assert ack is not None and ack.result == 0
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
        # The flood: how many pass depends on how fast this machine sends and reads (the rate
        # itself is tests/bridge/test_routing.py's); some must have been cut.
        assert st["crc_errors"] >= 1 and st["truncated"] >= 1 and st["flood_dropped"] > 0
        assert bridge.proc.poll() is None
        for kind in ("bad frame", "truncated frame", "flood"):
            assert kind in bridge.text()


def get_json(z: zenoh.Session, key: str, payload: bytes | None = None, timeout_s: float = 5.0):
    """The first reply to a get: (ok, JSON)."""
    for reply in z.get(key, payload=payload, timeout=timeout_s):
        if reply.ok is not None:
            return True, json.loads(reply.ok.payload.to_bytes())
        return False, json.loads(reply.err.payload.to_bytes())
    raise TimeoutError(f"no reply to {key}")


def test_zenoh_telemetry_streams_at_its_rates_and_commands_reach_the_vehicle(tmp_path, zport):
    """During a real take-off: ATTITUDE decoded at about 20 Hz and telemetry/state at about
    10 Hz; arm, takeoff and mode by get are acknowledged by the vehicle; arm by put has its
    result published; a malformed command gets an error and sends nothing; the bridge's
    liveliness token and the latest status are there for a late monitor."""
    gcs = Gcs()
    with bridged_stack(tmp_path, [gcs], zenoh_config(zport)):
        gcs.next("LOCAL_POSITION_NED")
        with monitor(zport) as z:
            tokens = list(z.liveliness().get("quadlink/vehicle0/alive/*", timeout=2.0))
            assert [str(t.ok.key_expr) for t in tokens] == ["quadlink/vehicle0/alive/bridge"]
            got: dict[str, list[float]] = {"att": [], "state": []}
            subs = [
                z.declare_subscriber(
                    "quadlink/vehicle0/mavlink/1/1/ATTITUDE",
                    lambda s: got["att"].append(time.monotonic()),
                ),
                z.declare_subscriber(
                    "quadlink/vehicle0/telemetry/state",
                    lambda s: got["state"].append(time.monotonic()),
                ),
            ]
            ok, res = get_json(z, "quadlink/vehicle0/cmd/arm", b'{"arm": true}')
            assert ok and res == {"ok": True, "result": "ACCEPTED", "command": 400}
            ok, res = get_json(z, "quadlink/vehicle0/cmd/takeoff", b'{"altitude": 2.0}')
            assert ok and res["result"] == "ACCEPTED"
            gcs.next("LOCAL_POSITION_NED", 30.0, lambda m: m.z < -1.8)
            time.sleep(2.0)
            for s in subs:
                s.undeclare()
            rate = {k: (len(v) - 1) / (v[-1] - v[0]) for k, v in got.items()}
            assert 15.0 < rate["att"] < 25.0 and 7.0 < rate["state"] < 13.0, rate
            state = json.loads(
                next(
                    iter(z.get("quadlink/vehicle0/telemetry/state", timeout=2.0))
                ).ok.payload.to_bytes()
            )
            assert state["position_ned"][2] < -1.8
            ok, status = get_json(z, "quadlink/vehicle0/telemetry/status")
            assert ok and status["armed"] is True
            ok, res = get_json(z, "quadlink/vehicle0/cmd/mode", b'{"mode": "land"}')
            assert ok and res["result"] == "ACCEPTED"
            gcs.next("HEARTBEAT", 30.0, lambda m: not m.base_mode & 128)  # landed, disarmed
            results = []
            sub = z.declare_subscriber(
                "quadlink/vehicle0/cmd_result/arm",
                lambda s: results.append(json.loads(s.payload.to_bytes())),
            )
            time.sleep(0.3)
            z.put("quadlink/vehicle0/cmd/arm", b'{"arm": true}')
            deadline = time.monotonic() + 5.0
            while not results and time.monotonic() < deadline:
                time.sleep(0.05)
            sub.undeclare()
            assert results and results[0]["result"] == "ACCEPTED"
            gcs.next("HEARTBEAT", 3.0, lambda m: m.base_mode & 128)
            n_before = sum(m.get_type() == "COMMAND_ACK" for m in gcs.seen)
            for bad in (b"not json", b'{"arm": "yes"}', b"[1, 2]"):
                ok, res = get_json(z, "quadlink/vehicle0/cmd/arm", bad)
                assert not ok and "arm" in res["error"]
            ok, res = get_json(z, "quadlink/vehicle0/cmd/selfdestruct", b"{}")
            assert not ok and "unknown command" in res["error"]
            time.sleep(0.3)
            gcs.next("HEARTBEAT")
            assert sum(m.get_type() == "COMMAND_ACK" for m in gcs.seen) == n_before


def test_a_mission_uploaded_over_zenoh_is_accepted(tmp_path, zport):
    from quadlink.controller import mission as ms

    gcs = Gcs()
    with bridged_stack(tmp_path, [gcs], zenoh_config(zport)):
        gcs.next("HEARTBEAT")
        items = [{"command": ms.NAV_TAKEOFF, "frame": 6, "z": 3.0},
                 {"command": ms.NAV_LAND, "frame": 6}]  # fmt: skip
        with monitor(zport) as z:
            ok, res = get_json(z, "quadlink/vehicle0/cmd/mission",
                               json.dumps({"items": items}).encode())  # fmt: skip
            assert ok and res == {"ok": True, "result": "ACCEPTED"}
            bad = [{"command": 183, "frame": 2}]  # DO_SET_SERVO
            ok, res = get_json(z, "quadlink/vehicle0/cmd/mission",
                               json.dumps({"items": bad}).encode())  # fmt: skip
            assert ok and res == {"ok": False, "result": "UNSUPPORTED"}
        assert [it.command for it in gcs.download()] == [ms.NAV_TAKEOFF, ms.NAV_LAND]


def test_zenoh_setpoints_fly_offboard_with_the_heading_they_give(tmp_path, zport):
    """cmd/setpoint as a script sends it, a few times a second: OFFBOARD takes it, the vehicle
    goes there and turns to its yaw (the bridge ignored every yaw before), and a velocity
    setpoint moves it at that velocity."""
    gcs = Gcs(keep_alive=True)
    with bridged_stack(tmp_path, [gcs], zenoh_config(zport)):
        gcs.next("HEARTBEAT")
        with monitor(zport) as z:
            assert get_json(z, "quadlink/vehicle0/cmd/arm", b'{"arm": true}')[1]["ok"]
            assert get_json(z, "quadlink/vehicle0/cmd/takeoff", b'{"altitude": 3.0}')[1]["ok"]
            gcs.next("LOCAL_POSITION_NED", 30.0, lambda m: m.z < -2.8)

            def stream(setpoint: dict, until, timeout_s: float) -> bool:
                """setpoint every 0.1 s until until() holds (by the vehicle's own telemetry);
                whether it did within timeout_s."""
                deadline = time.monotonic() + timeout_s
                while time.monotonic() < deadline:
                    ok, res = get_json(z, "quadlink/vehicle0/cmd/setpoint",
                                       json.dumps(setpoint).encode())  # fmt: skip
                    assert ok and res["result"] == "SENT", res
                    if until():
                        return True
                    time.sleep(0.1)
                return False

            # NED yaw 2.5 rad (143 deg, facing south-east); the vehicle took off facing east.
            assert abs(gcs.next("ATTITUDE", 2.0).yaw - 1.5708) < 0.05
            there = {"x": 2.0, "y": 1.0, "z": -4.0, "yaw": 2.5}
            stream(there, lambda: False, 0.3)
            ok, res = get_json(z, "quadlink/vehicle0/cmd/mode", b'{"mode": "offboard"}')
            assert ok and res["result"] == "ACCEPTED", res

            def arrived() -> bool:
                p = gcs.next("LOCAL_POSITION_NED", 2.0)
                yaw = gcs.next("ATTITUDE", 2.0).yaw
                return math.dist((p.x, p.y, p.z), (2.0, 1.0, -4.0)) < 0.2 and abs(yaw - 2.5) < 0.05

            assert stream(there, arrived, 40.0), "not there, or not facing south-east"
            north = {"vx": 1.0, "vy": 0.0, "vz": 0.0}  # yaw not given: the heading stays

            def moving_north() -> bool:
                p = gcs.next("LOCAL_POSITION_NED", 2.0)
                return abs(p.vx - 1.0) < 0.15 and abs(p.vy) < 0.15 and p.x > 3.0

            assert stream(north, moving_north, 40.0), "not moving north at 1 m/s"
            assert abs(gcs.next("ATTITUDE", 2.0).yaw - 2.5) < 0.05


class ZenohRouter:
    """tests/clients/zenoh_router.py on `port`, stopped on close()."""

    def __init__(self, port: int) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, str(CLIENTS / "zenoh_router.py"), f"tcp/127.0.0.1:{port}"],
            stdout=subprocess.PIPE, text=True)  # fmt: skip
        assert "router ready" in self.proc.stdout.readline()

    def close(self) -> None:
        stop(self.proc)


def test_a_zenoh_router_outage_does_not_disturb_routing_and_the_gateway_reconnects(tmp_path):
    """Bridge and monitor are clients of a router (as under docker compose). With the router
    gone the ground station still gets every HEARTBEAT; with it back, the monitor gets
    telemetry again."""
    port = free_tcp_port()
    zcfg = f'[zenoh]\nmode = "client"\nlisten = []\nconnect = ["tcp/127.0.0.1:{port}"]\n'
    router = ZenohRouter(port)
    gcs = Gcs()
    client = ZenohConfig(mode="client", listen=(), connect=(f"tcp/127.0.0.1:{port}",))
    try:
        with bridged_stack(tmp_path, [gcs], zcfg) as bridge:
            gcs.next("HEARTBEAT")

            def telemetry_arrives(timeout_s: float) -> bool:
                with open_session(client, listens=False) as z:
                    seen = []
                    sub = z.declare_subscriber("quadlink/vehicle0/mavlink/1/1/ATTITUDE",
                                               lambda s: seen.append(1))  # fmt: skip
                    deadline = time.monotonic() + timeout_s
                    while not seen and time.monotonic() < deadline:
                        time.sleep(0.05)
                    sub.undeclare()
                    return bool(seen)

            assert telemetry_arrives(5.0)
            router.close()
            t0, i0 = time.monotonic(), len(gcs.seen)
            beats = 0
            while time.monotonic() - t0 < 4.0:
                gcs.next("HEARTBEAT", 2.0)
                beats += 1
            assert beats >= 3  # 1 Hz while Zenoh is down
            seqs = [m.get_seq() for m in gcs.seen[i0:] if m.get_srcSystem() == 1]
            assert len(seqs) > 100  # and not one frame lost: the vehicle's sequence is whole
            gaps = [(a, b) for a, b in itertools.pairwise(seqs) if (b - a) % 256 != 1]
            assert not gaps, (gaps, [m.get_type() for m in gcs.seen[i0 : i0 + 40]])
            router = ZenohRouter(port)
            assert telemetry_arrives(15.0)  # the gateway's session found the router again
            assert bridge.proc.poll() is None
    finally:
        router.close()


@pytest.mark.slow
@pytest.mark.wall  # a minute of real time, mostly waiting
def test_a_60_s_flight_at_250_hz_is_recorded_without_loss_and_replays(tmp_path, zport):
    """The spiral in real time for 60 s with ATTITUDE, LOCAL_POSITION_NED,
    POSITION_TARGET_LOCAL_NED and QL_LAWS at 250 Hz: `quadlink record` gets every frame the
    controller numbered (no gap in its MAVLink sequence), and `quadlink plot` draws the paper's
    figures from the record, the spiral tracked in them (the record samples within 4 ms of each
    other: at the spiral's 10 m/s that is 4 cm)."""
    config = zenoh_config(zport) + ("[sitl]\nlockstep = false\n"
                                    "[scenario.spiral]\nduration_s = 60.0\n")  # fmt: skip
    gcs = Gcs()
    out = tmp_path / "flight.mcap"
    with bridged_stack(tmp_path, [gcs], config, "--scenario", "spiral", "--controller",
                       "hybrid-bl"):  # fmt: skip
        cfg = tmp_path / "rec.toml"
        cfg.write_text(zenoh_config(zport))
        rec = subprocess.Popen([sys.executable, "-m", "quadlink", "record", str(out), "--config",
                                str(cfg)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)  # fmt: skip
        try:
            gcs.next("LOCAL_POSITION_NED")
            for mid in (30, 32, 85, 350):  # attitude, position, reference, laws at 250 Hz
                assert gcs.command(511, float(mid), 4000.0).result == 0
            time.sleep(1.0)  # the recorder's subscriptions are in place
            assert gcs.command(400, 1.0).result == 0
            assert gcs.command(300).result == 0  # MISSION_START: the spiral
            time.sleep(61.0)
        finally:
            rec.terminate()
            stdout, stderr = rec.communicate(timeout=30)
    summary = json.loads(stdout.strip().splitlines()[-1])
    vehicle = summary["loss"]["quadlink/vehicle0/mavlink_raw/vehicle/rx"]
    assert vehicle["lost"] == 0 and vehicle["bad"] == 0, (vehicle, stderr[-2000:])
    # Four 250 Hz streams for 60 s are 60 000 frames. A starved controller drops stream slots
    # rather than bursting (CI's loaded host once kept 56 230): the rate is bench/'s to measure;
    # here, that the fast streams ran, and that every frame numbered arrived (above).
    assert vehicle["frames"] > 60 * 250 * 4 // 2
    plot = subprocess.run(
        [sys.executable, "-m", "quadlink", "plot", str(out), "--out", str(tmp_path / "fig")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert plot.returncode == 0, plot.stderr
    for name in ("positions.png", "sliding_surfaces.png", "control_inputs.png", "path_3d.png"):
        assert (tmp_path / "fig" / name).stat().st_size > 10_000
    from quadlink.output import run_from_record

    run = run_from_record(out)
    t0 = run["t"][np.argmax(np.abs(run["x_d"] - run["x_d"][0]) > 0.5)]  # the spiral starts
    # After the 5 m step to the spiral's start has settled (it took 4 to 8 s in real time).
    flying = (run["t"] > t0 + 10.0) & (run["t"] < t0 + 55.0)
    assert np.ptp(run["x_d"][flying]) > 9.0  # a = 5 m
    # In process the spiral's RMSE after 5 s is 0.045 m; from these records 0.035-0.045 m, also
    # with two busy loops competing for the two cores (5 % late steps, as the sitl logs).
    rmse = np.sqrt(np.mean((run["x"] - run["x_d"])[flying] ** 2))
    late = [ln for f in tmp_path.glob("sitl_*.log") for ln in f.read_text().splitlines()
            if "late steps" in ln]  # fmt: skip
    assert rmse < 0.1, late


def test_the_monitor_and_foxglove_show_a_flight_from_zenoh_alone(tmp_path, zport):
    """`quadlink monitor --plain` prints the armed vehicle's position, its links and rates;
    `quadlink foxglove` advertises the telemetry and the poses to a WebSocket client speaking
    Foxglove's protocol, and streams /state to it."""
    gcs = Gcs()
    with bridged_stack(tmp_path, [gcs], zenoh_config(zport)):
        gcs.next("LOCAL_POSITION_NED")
        assert gcs.command(400, 1.0).result == 0
        assert gcs.command(22).result == 0
        cfg = tmp_path / "mon.toml"
        cfg.write_text(zenoh_config(zport))
        mon = subprocess.run([sys.executable, "-m", "quadlink", "monitor", "--plain",
                              "--duration", "3", "--config", str(cfg)], capture_output=True,
                             text=True, timeout=60)  # fmt: skip
        assert mon.returncode == 0, mon.stderr
        last = mon.stdout.strip().split("\n\n")[-1]
        assert "ARMED" in last and ("mode takeoff" in last or "mode hold" in last), last
        assert "position " in last and "vehicle:" in last and "ATTITUDE" in last, last
        port = free_tcp_port()
        fox = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "quadlink",
                "foxglove",
                "--port",
                str(port),
                "--config",
                str(cfg),
            ],
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            assert "foxglove: ws://" in fox.stdout.readline()
            topics, state = foxglove_state(f"ws://127.0.0.1:{port}")
            assert {"/state", "/pose", "/links"} <= topics, topics
            assert len(state["position_ned"]) == 3
        finally:
            fox.terminate()
            fox.wait(10.0)


def test_a_client_that_vanishes_is_forgotten_and_the_others_keep_their_telemetry(tmp_path):
    """A client of a udp-listen endpoint writes, gets telemetry, and closes its socket: the
    bridge forgets it after peer_timeout_s (and survives the ICMP errors meanwhile); the ground
    station and a second client keep theirs."""
    gcs = Gcs()
    port = free_tcp_port()  # a free number; the bridge binds it for UDP
    config = f'endpoints = ["udp-listen:127.0.0.1:{port}"]\npeer_timeout_s = 1.0\nzenoh = false\n'
    with bridged_stack(tmp_path, [gcs], "", bridge_table=config) as bridge:
        gcs.next("HEARTBEAT")
        gone, stays = Gcs(200), Gcs(201)
        for c in (gone, stays):
            c.vehicle = ("127.0.0.1", port)
            c.heartbeat()
            c.next("HEARTBEAT", 5.0)
        gone.sock.close()
        deadline = time.monotonic() + 10.0
        while "forgotten" not in bridge.text() and time.monotonic() < deadline:
            stays.heartbeat()
            stays.next("HEARTBEAT", 2.0)
        assert "forgotten" in bridge.text()
        assert stays.command(512, 148.0).result == 0 and gcs.next("HEARTBEAT", 3.0)
        assert bridge.proc.poll() is None
