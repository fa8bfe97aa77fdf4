"""Process faults under `quadlink up --restart`: each child killed with SIGKILL mid-mission and
started again, as compose's restart policy does. What recovers and how fast, checked by what
the vehicle and the mission runner then did, that nothing hangs, and that the record marks
the gap; no process or port is left."""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import time

import pytest
from mcap.reader import make_reader

from tests.test_up import alive, pids, ports_free, up

pytestmark = pytest.mark.wall  # `quadlink up` sends to the host's 14550


def kill_mid_mission(tmp_path, instance: int, victim: str, when: str) -> tuple[str, dict]:
    """`quadlink up --fast --restart 1` flying the default mission, `victim` killed once `when`
    is said; (its output, the children it named)."""
    proc = up(tmp_path, instance, "--restart", "1")
    lines: list[str] = []
    out = ""
    try:
        while not any(when in ln for ln in lines):
            line = proc.stdout.readline()  # up says something every second or two
            assert line, "".join(lines)  # up ended before `when`
            lines.append(line)
        children = pids(next(ln for ln in lines if "running (" in ln))
        os.kill(children[victim], signal.SIGKILL)
        out, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:  # the test failed: up's own cleanup, then whatever is left
            proc.send_signal(signal.SIGINT)
            try:
                proc.communicate(timeout=60)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            text = "".join(lines) + out
            for pid in map(int, re.findall(r"(?:sitl|bridge|controller|pid) (\d+)", text)):
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
    text = "".join(lines) + out
    children.update({f"restarted {p}": int(p) for p in re.findall(r"\(pid (\d+)\)", text)})
    return text, children


def record_of(tmp_path) -> dict[str, list]:
    """The record's own topics: the gaps it marked and the events it was told or saw."""
    out: dict[str, list] = {"gap": [], "event": []}
    with (tmp_path / "up" / "flight.mcap").open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            kind = channel.topic.rsplit("/", 1)[-1]
            if "/record/" in channel.topic:
                out[kind].append(json.loads(message.data))
    return out


def restart_s(out: str, name: str) -> float:
    """How long `name` took to serve again, as up said (printed: pytest -s shows it)."""
    m = re.search(rf"{name} serves again \(pid \d+\) ([\d.]+) s after", out)
    assert m, out
    print(f"\n{name} killed mid-mission: serving again {m.group(1)} s after")
    return float(m.group(1))


def test_the_bridge_killed_mid_mission_is_back_within_seconds_and_the_mission_passes(tmp_path):
    """The bridge holds no flight state: restarted, it routes again (the mission runner's
    endpoint and the recorder's Zenoh session reconnect), the mission passes, and the record
    has the gap and the events. The frames in flight when it died are lost (the dead bridge's
    socket buffer and queue), and counted: a handful."""
    out, children = kill_mid_mission(tmp_path, 46, "bridge", "armed, AUTO.MISSION")
    assert "bridge exited with status -9: restarting" in out and "PASS: 2 items" in out, out
    assert restart_s(out, "bridge") < 10.0
    rec = record_of(tmp_path)
    assert rec["gap"], rec
    assert any("bridge exited with status -9" in e["text"] for e in rec["event"])
    lost = re.search(r"(\d+) missing by their MAVLink sequence numbers", out)
    assert lost and int(lost.group(1)) < 50, out
    assert not any(alive(p) for p in children.values()) and ports_free(46)


@pytest.mark.parametrize(("instance", "victim", "said"), [
    (47, "controller", "restarted: its time_boot_ms went from"),
    (48, "sitl", "simulator link lost"),
])  # fmt: skip
def test_the_controller_or_the_simulator_killed_mid_flight_loses_the_flight_not_the_stack(
    tmp_path, instance, victim, said
):
    """The controller holds the flight (a restarted one boots disarmed, as PX4 does) and the
    simulator the vehicle (a restarted one starts a fresh flight on the ground): either back
    within seconds, the vehicle serves ground stations again, and the mission runner fails at
    once with the reason instead of waiting out its timeout."""
    t0 = time.monotonic()
    out, children = kill_mid_mission(tmp_path, instance, victim, "item 0 reached")
    assert f"{victim} exited with status -9: restarting" in out, out
    assert restart_s(out, victim) < 10.0
    assert "FAIL: the vehicle disarmed with item 1 next, before the mission's end" in out
    assert time.monotonic() - t0 < 100.0  # the runner's timeout is 300 s
    log = tmp_path / "up" / "logs" / ("controller.log" if victim == "sitl" else "bridge.log")
    rec = record_of(tmp_path)
    texts = " ".join(e["text"] for e in rec["event"]) + log.read_text()
    assert said in texts or said in out, texts
    assert rec["gap"] and re.search(r"\b0 missing by their MAVLink sequence", out), out
    assert not any(alive(p) for p in children.values()) and ports_free(instance)
