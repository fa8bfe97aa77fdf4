"""Flight records: Zenoh to MCAP (`quadlink record`), and the frames read back
(quadlink.output.run_from_record turns them into the paper's figures). I/O shell.

A record holds the raw MAVLink frames of every endpoint as the bridge received them (topics
quadlink/<vehicle>/mavlink_raw/<endpoint>/rx, message encoding "mavlink2", the MCAP sequence
being the frame's MAVLink sequence number) and the curated telemetry JSON (topics
quadlink/<vehicle>/telemetry/<stream>, encoding "json"), each stamped with the time it arrived.
It proves itself lossless: the recorder follows every sender's sequence numbers and writes what
is missing into the metadata record "quadlink.loss" (and prints it). Half a second or more
without a frame from the vehicle is a gap (a process that died, a link cut): written where it
ends, as a message on quadlink/<vehicle>/record/gap ({"from", "to" [s since the epoch],
"seconds"}) and in the metadata record "quadlink.gaps"; the frames missing across it are the
gap's, not counted as lost (a process that restarted numbers its frames afresh). A sender whose
time_boot_ms goes back has restarted: said on quadlink/<vehicle>/record/event ({"text"}).
`quadlink up` adds there what it saw happen (a child that died, and when it served again).
Foxglove opens the file; the JSON topics plot there without a plugin.
"""

from __future__ import annotations

import json
import logging
import queue
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from mcap.reader import make_reader
from mcap.writer import Writer

from quadlink.bridge.params import ZenohConfig
from quadlink.bridge.routing import LinkStats
from quadlink.bridge.zsession import key_prefix, open_session
from quadlink.common.wire import dialect, header, is_bad, receiver

log = logging.getLogger("quadlink.record")

RAW_ENCODING = "mavlink2"
VEHICLE_RX = "mavlink_raw/vehicle/rx"  # the vehicle link's frames, under the vehicle's prefix
GAP_S = 0.5  # ATTITUDE streams at 20 Hz: ten periods without a frame from the vehicle is a gap


class Recorder:
    """Subscribes to one vehicle's raw frames and telemetry and writes them to an MCAP file."""

    def __init__(self, path: Path, z: ZenohConfig, vehicle: str) -> None:
        self.path, self.prefix = Path(path), key_prefix(vehicle)
        self.f = self.path.open("wb")
        self.w = Writer(self.f)
        self.w.start(profile="", library="quadlink")
        self.channels: dict[str, int] = {}
        self.q: queue.Queue = queue.Queue()
        self.stats: dict[str, LinkStats] = {}  # per raw topic: frames and sequence gaps
        self.parsers: dict[str, dialect.MAVLink] = {}
        self.counts: dict[str, int] = {}
        self.first_ns: int | None = None
        self.last_vehicle_ns: int | None = None
        self.gaps: list[dict[str, float]] = []
        self.events: list[str] = []
        # Each vehicle sender's latest time_boot_ms, by message: the streams run on the wall
        # clock since boot, NAMED_VALUE_FLOAT on simulated time (controller.streams.laws).
        self.boot_ms: dict[tuple[int, int, int], int] = {}
        self.session = open_session(z, listens=False)
        self.subs = [self.session.declare_subscriber(f"{self.prefix}/{k}", self._on_sample)
                     for k in ("mavlink_raw/*/rx", "telemetry/*")]  # fmt: skip
        self.stop = threading.Event()
        self.writer = threading.Thread(target=self._write_loop, daemon=True, name="mcap")
        self.writer.start()

    def _on_sample(self, sample) -> None:
        self.q.put((str(sample.key_expr), sample.payload.to_bytes(), time.time_ns()))

    def note(self, text: str) -> None:
        """An event in the record, now (record/event): what the caller saw happen."""
        self.events.append(text)
        self.q.put((f"{self.prefix}/record/event", json.dumps({"text": text}).encode(),
                    time.time_ns()))  # fmt: skip

    def _restarted(self, topic: str, m, sysid: int, compid: int, t_ns: int) -> bool:
        """Whether a vehicle sender restarted: a message's time_boot_ms went back by over a
        second."""
        boot = getattr(m, "time_boot_ms", None)
        if topic != f"{self.prefix}/{VEHICLE_RX}" or boot is None:
            return False
        key = (sysid, compid, m.get_msgId())
        last = self.boot_ms.get(key)
        self.boot_ms[key] = boot
        if last is None or boot >= last - 1000:
            return False
        text = f"{sysid}/{compid} restarted: its time_boot_ms went from {last} to {boot} ms"
        log.warning("record: %s", text)
        self.events.append(text)
        self._put_json("record/event", t_ns, {"text": text})
        return True

    def _gap(self, topic: str, t_ns: int, st: LinkStats) -> None:
        """The vehicle's frame at t_ns: a gap if the last came more than GAP_S before."""
        if topic != f"{self.prefix}/{VEHICLE_RX}":
            return
        last, self.last_vehicle_ns = self.last_vehicle_ns, t_ns
        if last is None or t_ns - last <= GAP_S * 1e9:
            return
        gap = {"from": last * 1e-9, "to": t_ns * 1e-9, "seconds": (t_ns - last) * 1e-9}
        self.gaps.append(gap)
        st.last_seq.clear()  # what is missing across the gap is the gap's
        log.warning("record: nothing from the vehicle for %.1f s", gap["seconds"])
        self._put_json("record/gap", t_ns, gap)

    def _put_json(self, key: str, t_ns: int, obj: Any) -> None:
        """The recorder's own message on quadlink/<vehicle>/<key>, from the writer thread."""
        self.w.add_message(self._channel(f"{self.prefix}/{key}"), t_ns, json.dumps(obj).encode(),
                           t_ns, 0)  # fmt: skip

    def _channel(self, topic: str) -> int:
        ch = self.channels.get(topic)
        if ch is None:
            enc = RAW_ENCODING if "/mavlink_raw/" in topic else "json"
            ch = self.channels[topic] = self.w.register_channel(topic, enc, 0)
        return ch

    def _write_loop(self) -> None:
        while not (self.stop.is_set() and self.q.empty()):
            try:
                topic, data, t_ns = self.q.get(timeout=0.1)
            except queue.Empty:
                continue
            self.first_ns = self.first_ns or t_ns
            seq = 0
            if "/mavlink_raw/" in topic:
                mav = self.parsers.get(topic) or self.parsers.setdefault(topic, receiver())
                st = self.stats.setdefault(topic, LinkStats())
                self._gap(topic, t_ns, st)
                for m in mav.parse_buffer(data) or []:
                    if is_bad(m):
                        st.crc_errors += 1
                        continue
                    seq, sysid, compid = header(m)
                    if self._restarted(topic, m, sysid, compid, t_ns):
                        st.last_seq.pop((sysid, compid), None)
                    st.received(sysid, compid, seq, len(data))
            self.counts[topic] = self.counts.get(topic, 0) + 1
            self.w.add_message(self._channel(topic), t_ns, data, t_ns, seq)

    def loss(self) -> dict[str, Any]:
        """Frames and frames missing (by MAVLink sequence) per raw topic."""
        return {t: {"frames": st.rx_frames, "lost": st.seq_gaps, "bad": st.crc_errors}
                for t, st in self.stats.items()}  # fmt: skip

    def close(self) -> dict[str, Any]:
        """Drain, write the loss summary, finish the file; the summary."""
        for s in self.subs:
            s.undeclare()
        self.stop.set()
        self.writer.join()  # it ends once the queue is drained: the file is whole
        summary = {"loss": self.loss(), "messages": self.counts, "gaps": self.gaps,
                   "events": self.events}  # fmt: skip
        self.w.add_metadata("quadlink.loss",
                            {k: json.dumps(v) for k, v in summary["loss"].items()})  # fmt: skip
        self.w.add_metadata("quadlink.gaps", {str(i): json.dumps(g)
                                              for i, g in enumerate(self.gaps)})  # fmt: skip
        self.w.finish()
        self.f.close()
        self.session.close()
        return summary


def summary_line(summary: dict[str, Any]) -> str:
    """What a record holds, in one line: frames, frames missing, gaps."""
    lost = sum(v["lost"] for v in summary["loss"].values())
    frames = sum(v["frames"] for v in summary["loss"].values())
    gaps = summary.get("gaps", [])
    longest = f" (longest {max(g['seconds'] for g in gaps):.1f} s)" if gaps else ""
    return (f"{frames} frames, {lost} missing by their MAVLink sequence numbers, "
            f"{len(gaps)} gaps{longest}")  # fmt: skip


def read_frames(path: Path, topic_filter: Callable[[str], bool] = lambda t: True):
    """(topic, log_time [s], decoded message) for every raw frame in a record, in order."""
    parsers: dict[str, dialect.MAVLink] = {}
    with Path(path).open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            if channel.message_encoding != RAW_ENCODING or not topic_filter(channel.topic):
                continue
            mav = parsers.get(channel.topic) or parsers.setdefault(channel.topic, receiver())
            for m in mav.parse_buffer(message.data) or []:
                if not is_bad(m):
                    yield channel.topic, message.log_time * 1e-9, m
