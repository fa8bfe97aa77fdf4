"""Flight records: Zenoh to MCAP (`quadlink record`), and the frames read back
(quadlink.output.run_from_record turns them into the paper's figures). I/O shell.

A record holds the raw MAVLink frames of every endpoint as the bridge received them (topics
quadlink/<vehicle>/mavlink_raw/<endpoint>/rx, message encoding "mavlink2", the MCAP sequence
being the frame's MAVLink sequence number) and the curated telemetry JSON (topics
quadlink/<vehicle>/telemetry/<stream>, encoding "json"), each stamped with the time it arrived.
It proves itself lossless: the recorder follows every sender's sequence numbers and writes what
is missing into the metadata record "quadlink.loss" (and prints it). Foxglove opens the file; the
JSON topics plot there without a plugin.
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
        self.session = open_session(z, listens=False)
        self.subs = [self.session.declare_subscriber(f"{self.prefix}/{k}", self._on_sample)
                     for k in ("mavlink_raw/*/rx", "telemetry/*")]  # fmt: skip
        self.stop = threading.Event()
        self.writer = threading.Thread(target=self._write_loop, daemon=True, name="mcap")
        self.writer.start()

    def _on_sample(self, sample) -> None:
        self.q.put((str(sample.key_expr), sample.payload.to_bytes(), time.time_ns()))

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
                for m in mav.parse_buffer(data) or []:
                    if is_bad(m):
                        st.crc_errors += 1
                        continue
                    seq, sysid, compid = header(m)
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
        self.writer.join(10.0)
        summary = {"loss": self.loss(), "messages": self.counts}
        self.w.add_metadata("quadlink.loss",
                            {k: json.dumps(v) for k, v in summary["loss"].items()})  # fmt: skip
        self.w.finish()
        self.f.close()
        self.session.close()
        return summary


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
