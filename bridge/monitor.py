"""Monitors fed from Zenoh alone: `quadlink monitor`, a live terminal view, and
`quadlink foxglove`, a Foxglove WebSocket server. I/O shell around `render` (pure formatting).

Both subscribe to quadlink/<vehicle>/telemetry/* (the bridge's curated JSON: state, reference,
laws, status, links) and ask the bridge's info queryable for message rates.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Mapping
from typing import Any

from quadlink.bridge.params import ZenohConfig
from quadlink.bridge.zsession import key_prefix, open_session
from quadlink.common.flight_modes import BY_PAIR
from quadlink.common.mavlink_codec import DEBUG_FIELDS


def _f(v: Any, spec: str = "7.2f") -> str:
    return format(v, spec) if isinstance(v, int | float) and math.isfinite(v) else "-".rjust(7)


def _internals(laws: Mapping[str, Any]) -> dict[str, Any]:
    """The law's internals of a laws sample: what is not QL_LAWS's fixed part."""
    fixed = {"t", "time_usec", *DEBUG_FIELDS[5:]}
    return {k: v for k, v in laws.items() if k not in fixed}


def render(latest: Mapping[str, Mapping[str, Any]], rates: Mapping[str, float],
           vehicle: str, now: float) -> str:  # fmt: skip
    """The monitor's screen: position against reference, attitude, the law's internals,
    U1..U4 and rotor speeds, the vehicle's status, link health and message rates."""
    st, ref = latest.get("state", {}), latest.get("reference", {})
    laws, status, links = latest.get("laws", {}), latest.get("status", {}), latest.get("links", {})
    p = st.get("position_ned", [math.nan] * 3)
    r = ref.get("position_ned", [math.nan] * 3)
    att = [math.degrees(a) for a in st.get("attitude_rpy", [math.nan] * 3)]
    age = now - st["t"] if "t" in st else math.nan
    row = BY_PAIR.get((status.get("main_mode"), status.get("sub_mode")))
    mode = row.name if row is not None else "?"
    mission = status.get("mission", {})
    lines = [
        f"quadlink/{vehicle}   {'ARMED' if status.get('armed') else 'disarmed'}   mode {mode}"
        f"   mission {mission.get('seq', '-')}/{mission.get('total', '-')}"
        f"   state age {_f(age, '.2f')} s",
        "            north      east      down",
        "position " + " ".join(_f(v, "9.3f") for v in p),
        "reference" + " ".join(_f(v, "9.3f") for v in r),
        "error    " + " ".join(_f(a - b, "9.3f") for a, b in zip(p, r, strict=False)),
        "attitude  roll " + _f(att[0]) + "  pitch " + _f(att[1]) + "  yaw " + _f(att[2]) + " deg",
        "internals "
        + "  ".join(f"{k} {_f(v, '8.4f')}" for k, v in list(_internals(laws).items())[:5]),
        "inputs    "
        + "  ".join(f"{k} {_f(laws.get(k), '7.3f')}" for k in ("U1", "U2", "U3", "U4")),
        "rotors    "
        + "  ".join(f"{k} {_f(laws.get(k), '6.1f')}" for k in ("w1", "w2", "w3", "w4"))
        + "  rad/s",
        "links",
    ]
    for name, c in sorted(links.get("links", {}).items()):
        lines.append(
            f"  {name:<28} rx {c['rx_frames']:>7} tx {c['tx_frames']:>7}  crc "
            f"{c['crc_errors']}  gaps {c['seq_gaps']}  flood {c['flood_dropped']}"
            f"  dropped {c.get('tx_dropped', 0)}"
        )
    if rates:
        top = sorted(rates.items(), key=lambda kv: -kv[1])[:8]
        lines.append("rates     " + "  ".join(f"{k} {v:.0f}" for k, v in top) + "  Hz")
    return "\n".join(lines)


class TelemetryFeed:
    """The latest value of every telemetry stream of one vehicle, and its message rates."""

    def __init__(self, z: ZenohConfig, vehicle: str) -> None:
        self.prefix = key_prefix(vehicle)
        self.latest: dict[str, dict[str, Any]] = {}
        self.rates: dict[str, float] = {}
        self.lock = threading.Lock()
        self.session = open_session(z, listens=False)
        self.sub = self.session.declare_subscriber(f"{self.prefix}/telemetry/*", self._on)
        self.callbacks: list = []
        for reply in self.session.get(f"{self.prefix}/telemetry/*", timeout=1.0):
            if reply.ok is not None:  # what the bridge has now, before the first sample
                self._on(reply.ok)

    def _on(self, sample) -> None:
        stream = str(sample.key_expr).rsplit("/", 1)[-1]
        try:
            value = json.loads(sample.payload.to_bytes())
        except ValueError:
            return
        with self.lock:
            self.latest[stream] = value
        for cb in self.callbacks:
            cb(stream, value)

    def refresh_rates(self) -> None:
        for reply in self.session.get(f"{self.prefix}/info", timeout=1.0):
            if reply.ok is not None:
                self.rates = json.loads(reply.ok.payload.to_bytes()).get("message_rates_hz", {})

    def close(self) -> None:
        self.sub.undeclare()
        self.session.close()


def run_monitor(z: ZenohConfig, vehicle: str, duration_s: float | None, plain: bool,
                stopped: list) -> None:  # fmt: skip
    """Redraw the view 5 times a second (plain: print it once a second) until stopped."""
    feed = TelemetryFeed(z, vehicle)
    t_end = time.monotonic() + duration_s if duration_s else math.inf
    next_rates = 0.0
    try:
        while not stopped and time.monotonic() < t_end:
            if time.monotonic() >= next_rates:
                feed.refresh_rates()
                next_rates = time.monotonic() + 2.0
            with feed.lock:
                screen = render(feed.latest, feed.rates, vehicle, time.time())
            if plain:
                print(screen + "\n", flush=True)
                time.sleep(1.0)
            else:
                print("\x1b[H\x1b[2J" + screen, flush=True)
                time.sleep(0.2)
    finally:
        feed.close()


def run_foxglove(z: ZenohConfig, vehicle: str, host: str, port: int, stopped: list) -> None:
    """A Foxglove WebSocket server with the vehicle's telemetry: every stream as a JSON topic
    /<stream> (Plot panels: /state.position_ned[2], /laws.sigma1, ...), and /pose,
    /reference_pose (foxglove.PoseInFrame in frame "map", ENU) for the 3D panel."""
    import foxglove
    from foxglove.channels import PoseInFrameChannel
    from foxglove.messages import Pose, PoseInFrame, Quaternion, Vector3

    from quadlink.common.frames import euler_from_frd_ned, ned_to_enu, quaternion_from_euler

    server = foxglove.start_server(name=f"quadlink {vehicle}", host=host, port=port)
    channels: dict[str, foxglove.Channel] = {}
    pose = PoseInFrameChannel("/pose")
    ref_pose = PoseInFrameChannel("/reference_pose")

    def in_frame(p_ned, rpy) -> PoseInFrame:
        x, y, zz = ned_to_enu(tuple(p_ned))
        w, qx, qy, qz = quaternion_from_euler(*euler_from_frd_ned(*rpy))
        return PoseInFrame(frame_id="map", pose=Pose(position=Vector3(x=x, y=y, z=zz),
                           orientation=Quaternion(x=qx, y=qy, z=qz, w=w)))  # fmt: skip

    def forward(stream: str, value: dict) -> None:
        ch = channels.get(stream)
        if ch is None:
            ch = channels[stream] = foxglove.Channel(f"/{stream}", message_encoding="json")
        ch.log(value)
        if stream == "state":
            pose.log(in_frame(value["position_ned"], value["attitude_rpy"]))
        elif stream == "reference":
            ref_pose.log(in_frame(value["position_ned"], (0.0, 0.0, value["yaw"])))

    feed = TelemetryFeed(z, vehicle)
    feed.callbacks.append(forward)
    print(f"foxglove: ws://{host}:{server.port} (Foxglove: Open connection, Foxglove WebSocket)",
          flush=True)  # fmt: skip
    try:
        while not stopped:
            time.sleep(0.1)
    finally:
        feed.close()
        server.stop()
