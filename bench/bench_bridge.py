"""`quadlink bridge` in its own process between a vehicle-side and a ground-station-side UDP
socket on loopback (no controller: the frames are made here).

Prints, from one run: the latency the bridge adds to a frame (vehicle socket -> bridge -> ground
station socket, minus a direct loopback hop measured in the same run), p50 / p99, with the Zenoh
gateway on and off; the frames per second it routes when pushed as hard as the sender can
(the bridge's CPU share is printed beside it: "at 1 % headroom" means the rate where it is
near 99 %); and Zenoh telemetry latency, vehicle send to a subscriber's callback
(quadlink/<vehicle>/mavlink/1/1/SYSTEM_TIME), p50 / p99. DESIGN.md: bridge added latency
p99 <= 300 us.

    python bench/bench_bridge.py [--frames 3000]
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pymavlink.dialects.v20 import common as mavlink2

from quadlink.bridge.params import ZenohConfig
from quadlink.bridge.zsession import open_session
from quadlink.common.wire import pack
from tests.vehicle_stack import BridgeProcess, free_tcp_port


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process [s] (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def socket_pair() -> tuple[socket.socket, socket.socket]:
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.settimeout(2.0)
    veh = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    veh.bind(("127.0.0.1", 0))
    return veh, gcs


def hop_latencies(send, recv_sock: socket.socket, n: int, mav) -> np.ndarray:
    """One frame at a time: send, wait for it on recv_sock; microseconds each."""
    out = np.empty(n)
    for k in range(n):
        frame = pack(mavlink2.MAVLink_system_time_message(k, k & 0xFFFFFFFF), mav)
        t0 = time.perf_counter()
        send(frame)
        recv_sock.recvfrom(65536)
        out[k] = (time.perf_counter() - t0) * 1e6
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=3000)
    args = ap.parse_args()
    n = args.frames
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    with tempfile.TemporaryDirectory() as tmp:
        # A direct loopback hop, the baseline.
        veh, gcs = socket_pair()
        direct = hop_latencies(lambda f: veh.sendto(f, gcs.getsockname()), gcs, n, mav)
        results = {}
        for zenoh_on in (False, True):
            veh, gcs = socket_pair()
            zport = free_tcp_port()
            config = (f'[bridge]\ngcs = "127.0.0.1:{gcs.getsockname()[1]}"\noffboard = ""\n'
                      f'zenoh = {"true" if zenoh_on else "false"}\n'
                      f'[zenoh]\nlisten = ["tcp/127.0.0.1:{zport}"]\n')  # fmt: skip
            bridge = BridgeProcess(Path(tmp), config)
            try:
                to = ("127.0.0.1", bridge.port)
                hop_latencies(lambda f, to=to, veh=veh: veh.sendto(f, to), gcs, 200, mav)  # warm up
                lat = hop_latencies(lambda f, to=to, veh=veh: veh.sendto(f, to), gcs, n, mav)
                results[zenoh_on] = lat
                if zenoh_on:
                    zlat = zenoh_latency(zport, veh, to, n, mav)
                    slow = with_slow_subscriber(zport, veh, gcs, to, n, mav)
                else:
                    rate, cpu = throughput(veh, gcs, to, bridge.proc.pid, mav)
            finally:
                bridge.close()
    d50, d99 = np.percentile(direct, [50, 99])
    print(f"direct loopback hop: p50 {d50:.0f} us, p99 {d99:.0f} us")
    for zenoh_on, lat in results.items():
        p50, p99 = np.percentile(lat, [50, 99])
        print(f"through the bridge, zenoh {'on ' if zenoh_on else 'off'}: p50 {p50:.0f} us, "
              f"p99 {p99:.0f} us; added p50 {p50 - d50:.0f} us, p99 {p99 - d99:.0f} us "
              "(target p99 <= 300 us)")  # fmt: skip
    s50, s99 = np.percentile(slow, [50, 99])
    print(f"through the bridge with a subscriber taking 20 ms per raw frame (BLOCK): p50 "
          f"{s50:.0f} us, p99 {s99:.0f} us")  # fmt: skip
    print(f"routed, zenoh off, sender flat out: {rate:,.0f} frames/s at {cpu:.0f} % of a core")
    z50, z99 = np.percentile(zlat, [50, 99])
    print(f"zenoh telemetry, vehicle send -> subscriber: p50 {z50:.0f} us, p99 {z99:.0f} us")


def throughput(veh, gcs, to, pid: int, mav, seconds: float = 2.0) -> tuple[float, float]:
    """Frames per second reaching the ground station while the sender goes flat out, and the
    bridge's CPU share meanwhile [% of one core]."""
    frame = pack(mavlink2.MAVLink_attitude_message(0, 0.1, 0.2, 0.3, 0, 0, 0), mav)
    got = [0]
    stop = threading.Event()

    def count() -> None:
        gcs.settimeout(0.2)
        while not stop.is_set():
            try:
                gcs.recvfrom(65536)
                got[0] += 1
            except TimeoutError:
                pass

    th = threading.Thread(target=count)
    th.start()
    c0, t0 = cpu_seconds(pid), time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(50):
            veh.sendto(frame, to)
        time.sleep(0)  # let the counting thread run
    c1, t1 = cpu_seconds(pid), time.perf_counter()
    time.sleep(0.3)
    stop.set()
    th.join()
    return got[0] / (t1 - t0), 100.0 * (c1 - c0) / (t1 - t0)


def with_slow_subscriber(zport: int, veh, gcs, to, n: int, mav) -> np.ndarray:
    """Hop latencies while a subscriber to the raw frames (congestion control BLOCK) takes
    20 ms for each: the gateway falls behind and drops into its queue, routing must not."""
    with open_session(ZenohConfig(listen=(f"tcp/127.0.0.1:{zport}",)), listens=False) as z:
        sub = z.declare_subscriber("quadlink/vehicle0/mavlink_raw/vehicle/rx",
                                   lambda s: time.sleep(0.02))  # fmt: skip
        time.sleep(1.0)
        lat = hop_latencies(lambda f: veh.sendto(f, to), gcs, n, mav)
        sub.undeclare()
    return lat


def zenoh_latency(zport: int, veh, to, n: int, mav) -> np.ndarray:
    """SYSTEM_TIME frames carrying their send time; a subscriber computes the delay."""
    lat: list[float] = []
    got = threading.Event()

    def on(sample) -> None:
        msg = json.loads(sample.payload.to_bytes())["message"]
        lat.append(time.time_ns() // 1000 - msg["time_unix_usec"])
        got.set()

    with open_session(ZenohConfig(listen=(f"tcp/127.0.0.1:{zport}",)), listens=False) as z:
        sub = z.declare_subscriber("quadlink/vehicle0/mavlink/1/1/SYSTEM_TIME", on)
        time.sleep(1.0)
        for _ in range(n):
            got.clear()
            veh.sendto(pack(mavlink2.MAVLink_system_time_message(time.time_ns() // 1000, 0),
                            mav), to)  # fmt: skip
            got.wait(1.0)
        sub.undeclare()
    return np.array(lat[10:])


if __name__ == "__main__":
    main()
