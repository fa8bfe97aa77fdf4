"""`quadlink relay`: the faults it applies are the faults asked for (loss, duplication,
corruption, reordering within binomial bounds; the delay never shorter than asked; the cap's
spacing; TCP stalls hold the bytes and resets reset), and the paper's spiral still flies to its
landing through it at 5 % loss and 20 ms delay on the ground-station link (real processes,
real UDP and TCP on 127.0.0.1)."""

from __future__ import annotations

import contextlib
import json
import math
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from quadlink.bridge.impair import Faults, Lane, schedule, stalled
from quadlink.common.schema import ConfigError
from tests.vehicle_stack import free_tcp_port, free_udp_port


def within(k: int, n: int, p: float, sigmas: float = 5.0) -> bool:
    """k of n events is what probability p gives, within `sigmas` binomial standard deviations."""
    return abs(k - n * p) <= sigmas * math.sqrt(n * p * (1.0 - p)) + 1.0


def test_each_fault_happens_as_often_as_asked():
    rng, n = np.random.default_rng(7), 20000
    f = Faults(loss=0.1, duplicate=0.05, corrupt=0.02, reorder=0.2, delay_s=0.05)
    lane = Lane()
    out = [schedule(f, lane, rng, b"\x55" * 40, 1.0) for _ in range(n)]
    c = lane.counts
    assert within(c["lost"], n, 0.1)
    kept = n - c["lost"]
    assert within(c["duplicated"], kept, 0.05) and within(c["corrupted"], kept, 0.02)
    assert within(c["reordered"], kept + c["duplicated"], 0.2)
    flipped = [d for copies in out for _, d in copies if d != b"\x55" * 40]
    assert all(bin(int.from_bytes(d, "big") ^ int.from_bytes(b"\x55" * 40, "big")).count("1")
               == 1 for d in flipped)  # fmt: skip
    times = [t for copies in out for t, _ in copies]
    assert set(np.round(times, 9)) == {1.0, 1.05}  # at once (reordered) or delayed


def test_the_delay_never_falls_short_and_the_cap_spaces_datagrams():
    rng, lane = np.random.default_rng(1), Lane()
    f = Faults(delay_s=0.02, jitter_s=0.005)
    ts = [schedule(f, lane, rng, b"x", 0.0)[0][0] for _ in range(1000)]
    assert min(ts) >= 0.015 and max(ts) <= 0.025
    capped, lane = Faults(rate_bps=8000.0, queue_s=0.5), Lane()  # 1000 bytes/s
    t = [schedule(capped, lane, rng, bytes(100), 0.0) for _ in range(10)]
    # each waits for the one before; the 7th would wait 0.6 s, beyond queue_s
    assert [round(c[0][0], 6) for c in t[:6]] == [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
    assert sum(not c for c in t) == 4 and lane.counts["queue full"] == 4


def test_stalls_and_bad_values():
    f = Faults(stall_every_s=2.0, stall_s=0.5)
    assert stalled(f, 1.0) == 0.0 and stalled(f, 1.6) == pytest.approx(0.4)
    with pytest.raises(ConfigError):
        Faults(loss=1.5)
    with pytest.raises(ConfigError):
        Faults(delay_s=math.nan)


def relay(tmp_path, kind: str, listen: int, target: int, *args: str) -> subprocess.Popen:
    log = tmp_path / f"relay_{listen}.log"
    proc = subprocess.Popen([sys.executable, "-m", "quadlink", "relay", kind, "--listen",
                             f"127.0.0.1:{listen}", "--target", f"127.0.0.1:{target}", *args],
                            stderr=log.open("w"))  # fmt: skip
    deadline = time.monotonic() + 20.0
    while "relay ready" not in log.read_text():
        assert proc.poll() is None and time.monotonic() < deadline, log.read_text()
        time.sleep(0.05)
    return proc


def stop(proc: subprocess.Popen) -> None:
    proc.terminate()
    try:
        proc.wait(10.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def test_the_udp_relay_loses_and_delays_what_it_is_asked_to(tmp_path):
    lport, tport = free_udp_port(), free_udp_port()
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", tport))
    sink.settimeout(2.0)  # the reader stops after 2 s of silence
    stats = tmp_path / "stats.json"
    proc = relay(tmp_path, "udp", lport, tport, "--loss", "0.2", "--delay", "0.03", "--seed",
                 "3", "--stats", str(stats))  # fmt: skip
    src = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    n, sent, lat, via = 2000, {}, [], []

    def read() -> None:  # as it arrives: a socket's buffer holds a few hundred datagrams
        with contextlib.suppress(TimeoutError):
            while True:
                data, addr = sink.recvfrom(64)
                lat.append(time.monotonic() - sent[int.from_bytes(data, "big")])
                via[:] = [addr]

    reader = threading.Thread(target=read)
    reader.start()
    try:
        for i in range(n):
            sent[i] = time.monotonic()
            src.sendto(i.to_bytes(4, "big"), ("127.0.0.1", lport))
            time.sleep(0.0005)
        reader.join(10.0)
        assert within(n - len(lat), n, 0.2)
        assert min(lat) >= 0.03  # never sooner than the delay asked
        for _ in range(20):  # the way back: to the last address that sent to the relay
            sink.sendto(b"back", via[0])
        src.settimeout(2.0)
        assert src.recv(64) == b"back"
    finally:
        stop(proc)
        sink.close()
    counts = json.loads(stats.read_text())
    assert counts["up"]["in"] == n and counts["up"]["lost"] == n - len(lat)


def test_the_tcp_relay_stalls_and_resets(tmp_path):
    lport, tport = free_tcp_port(), free_tcp_port()
    srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    srv.bind(("127.0.0.1", tport))
    srv.listen(1)
    proc = relay(tmp_path, "tcp", lport, tport, "--stall-every", "1.0", "--stall", "0.5",
                 "--reset-after", "3.0")  # fmt: skip
    try:
        c = socket.create_connection(("127.0.0.1", lport), timeout=5.0)
        t0 = time.monotonic()
        s, _ = srv.accept()
        s.settimeout(5.0)
        got: list[float] = []  # when each byte reached the server [s since open]

        def read() -> None:
            with contextlib.suppress(OSError):
                s.settimeout(0.3)
                while data := s.recv(100):
                    got.extend([time.monotonic() - t0] * len(data))

        reader = threading.Thread(target=read)
        reader.start()
        while time.monotonic() - t0 < 2.0:
            c.sendall(b"x")
            time.sleep(0.02)
        reader.join(5.0)
        # Nothing arrives in a stall's window (0.5-1.0 s, 1.5-2.0 s after opening): what was
        # sent then waits for its end.
        assert any(t < 0.45 for t in got)
        assert not any(0.7 < t < 0.9 or 1.7 < t < 1.9 for t in got), got  # 0.2 s of slack
        with pytest.raises((ConnectionResetError, ConnectionAbortedError, OSError)):
            c.settimeout(5.0)
            while True:
                if not c.recv(100):
                    raise ConnectionResetError("closed")
        assert time.monotonic() - t0 >= 2.9  # reset at 3 s, not before
    finally:
        stop(proc)
        srv.close()


def test_tcp_loss_is_a_retransmission_late_by_the_rto_and_nothing_is_lost(tmp_path):
    """--loss on TCP: every byte arrives, in order; a lost segment (one write here, 40 ms apart)
    comes again after three more (fast retransmit: 120 ms) or the 200 ms timeout, the stream
    behind it waiting, as often as asked."""
    lport, tport = free_tcp_port(), free_tcp_port()
    srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    srv.bind(("127.0.0.1", tport))
    srv.listen(1)
    stats = tmp_path / "stats.json"
    proc = relay(tmp_path, "tcp", lport, tport, "--loss", "0.2", "--rto", "0.2", "--seed", "2",
                 "--stats", str(stats))  # fmt: skip
    n, sent, late = 100, {}, []
    try:
        c = socket.create_connection(("127.0.0.1", lport), timeout=5.0)
        c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        s, _ = srv.accept()
        s.settimeout(3.0)
        got = bytearray()

        def read() -> None:
            with contextlib.suppress(OSError):
                while len(got) < n and (data := s.recv(100)):
                    now = time.monotonic()
                    late.extend(now - sent[b] for b in data)
                    got.extend(data)

        reader = threading.Thread(target=read)
        reader.start()
        for i in range(n):
            sent[i] = time.monotonic()
            c.sendall(bytes([i]))
            time.sleep(0.04)
        reader.join(10.0)
        assert bytes(got) == bytes(range(n))  # all of it, in order
    finally:
        stop(proc)
        srv.close()
    retransmitted = json.loads(stats.read_text())["up"]["retransmitted"]
    assert within(retransmitted, n, 0.2) and retransmitted >= 8  # seeded: 20 expected
    # Each lost segment arrives three writes (120 ms) late or more, and what waited behind it.
    assert sum(t >= 0.1 for t in late) >= retransmitted
    assert max(late) < 0.2 * 4  # no segment waits beyond a few timeouts


@pytest.mark.wall
def test_the_spiral_flies_through_5_percent_loss_and_20_ms_on_the_ground_station_link(tmp_path):
    """quadlink up --no-mission (real time), its bridge's ground-station endpoint sending to the
    relay, the relay forwarding to a pymavlink mission runner: the paper's spiral, then the
    landing, uploaded and flown."""
    from quadlink.mission_runner import MissionRun
    from quadlink.up import default_mission

    lport, gport = free_udp_port(), free_udp_port()
    cfg = tmp_path / "relay.toml"
    cfg.write_text(f'[bridge]\ngcs = "127.0.0.1:{lport}"\noffboard = ""\n'
                   f'[zenoh]\nlisten = ["tcp/127.0.0.1:{free_tcp_port()}"]\n')  # fmt: skip
    stats = tmp_path / "stats.json"
    rel = relay(tmp_path, "udp", lport, gport, "--loss", "0.05", "--delay", "0.02", "--seed",
                "5", "--stats", str(stats))  # fmt: skip
    stack = subprocess.Popen([sys.executable, "-m", "quadlink", "up", "--no-mission",
                              "--instance", "45", "--config", str(cfg), "--out",
                              str(tmp_path / "up")], stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True)  # fmt: skip
    run = MissionRun(f"udpin:127.0.0.1:{gport}", say=lambda s: None)
    try:
        assert run.connect(60.0)
        outcome = run.fly(default_mission(), 240.0, None)
        assert outcome.ok, outcome.reason
    finally:
        run.close()
        stack.terminate()
        stack.communicate(timeout=60)
        stop(rel)
    counts = json.loads(stats.read_text())
    assert counts["up"]["lost"] > 0 and counts["down"]["lost"] > 0  # the loss was there
