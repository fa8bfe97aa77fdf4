"""A soak: `quadlink up --fast --no-mission` (lockstep, the recorder attached) with a monitor
attached, the default mission flown back to back by a pymavlink mission runner on the offboard
port, every stream the vehicle has on. Sampled when a mission ends, once sample_s has passed
since the last sample: each process's memory (RSS) and open file descriptors, and the rate of
each of the vehicle's messages the runner heard. At the end, the record's summary (frames
missing, gaps). tests/test_soak.py runs a minute of it; bench/soak.py an hour, with the figure.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from quadlink.mission_runner import MissionRun
from quadlink.up import default_mission
from tests.vehicle_stack import free_tcp_port

# Every stream on: those off by default (HIGHRES_IMU, SCALED_IMU, ODOMETRY) at 50 Hz.
EXTRA_STREAMS = (105, 26, 331)


@dataclass
class Soak:
    """What a soak measured."""

    t: list[float] = field(default_factory=list)  # sample times since the start [s]
    rss_mb: dict[str, list[float]] = field(default_factory=dict)  # by process
    fds: dict[str, list[int]] = field(default_factory=dict)
    rates: list[dict[str, float]] = field(default_factory=list)  # messages/s in each window
    missions: list[bool] = field(default_factory=list)  # each mission's PASS
    reasons: list[str] = field(default_factory=list)  # the failures' reasons
    record: str = ""  # up's line on its record


def proc_stats(pid: int) -> tuple[float, int]:
    """(RSS [MB], open file descriptors) of a live process, from /proc."""
    status = Path(f"/proc/{pid}/status").read_text()
    rss_kb = int(re.search(r"VmRSS:\s+(\d+) kB", status).group(1))
    return rss_kb / 1024.0, len(os.listdir(f"/proc/{pid}/fd"))


def soak(tmp: Path, duration_s: float, instance: int, sample_s: float = 5.0) -> Soak:
    cfg = tmp / "soak.toml"
    cfg.write_text(f'[zenoh]\nlisten = ["tcp/127.0.0.1:{free_tcp_port()}"]\n'
                   "[battery]\ncapacity_mah = 1e9\n")  # fmt: skip  # no battery failsafe
    up = subprocess.Popen([sys.executable, "-m", "quadlink", "up", "--fast", "--no-mission",
                           "--instance", str(instance), "--config", str(cfg), "--out",
                           str(tmp / "up")], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                          text=True)  # fmt: skip
    out = Soak()
    monitor = None
    run = None
    try:
        line = ""
        deadline = time.monotonic() + 60.0
        while "running (" not in line and time.monotonic() < deadline:
            line = up.stdout.readline()
        pids = {n: int(p) for n, p in re.findall(r"(sitl|bridge|controller) (\d+)", line)}
        pids["up"] = up.pid
        watch = ["monitor", "--plain", "--config", str(cfg), "--instance", str(instance)]
        monitor = subprocess.Popen(
            [sys.executable, "-m", "quadlink", *watch],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        pids["monitor"] = monitor.pid
        heard: Counter = Counter()
        run = MissionRun(f"udpin:127.0.0.1:{14540 + instance}", say=lambda s: None)
        assert run.connect(60.0), "no vehicle"
        for mid in EXTRA_STREAMS:
            run.command(511, float(mid), 20_000.0)
        t0 = next_sample = time.monotonic()
        window_t = t0
        raw = run.conn.recv_match

        def recv_match(*args, **kwargs):  # every message of the vehicle's the runner reads
            m = raw(*args, **kwargs)
            if m is not None and m.get_srcSystem() == run.target[0]:
                heard[m.get_type()] += 1
            return m

        run.conn.recv_match = recv_match
        while time.monotonic() - t0 < duration_s:
            outcome = run.fly(default_mission(), 120.0, None)
            out.missions.append(outcome.ok)
            if not outcome.ok:
                out.reasons.append(outcome.reason)
            now = time.monotonic()
            if now >= next_sample:
                next_sample = now + sample_s
                out.t.append(now - t0)
                for name, pid in pids.items():
                    rss, fds = proc_stats(pid)
                    out.rss_mb.setdefault(name, []).append(rss)
                    out.fds.setdefault(name, []).append(fds)
                out.rates.append({k: n / (now - window_t) for k, n in heard.items()})
                heard.clear()
                window_t = now
    finally:
        if run is not None:
            run.close()
        for p, sig in ((monitor, signal.SIGTERM), (up, signal.SIGINT)):
            if p is None:
                continue
            p.send_signal(sig)
            try:
                rest = p.communicate(timeout=120)[0] or ""
            except subprocess.TimeoutExpired:
                p.kill()
                rest = p.communicate()[0] or ""
        m = re.search(r"record \S+: (.*)", rest)
        out.record = m.group(1) if m else rest[-500:]
    return out
