"""Opening the Zenoh session of a quadlink process from [zenoh] (DESIGN.md: peer mode with
explicit endpoints and multicast scouting off locally; clients of a router under compose)."""

from __future__ import annotations

import json

import zenoh

from quadlink.bridge.params import ZenohConfig

PREFIX = "quadlink"


def key_prefix(vehicle: str) -> str:
    """quadlink/<vehicle>: every key expression of one vehicle starts here."""
    return f"{PREFIX}/{vehicle}"


def session_config(z: ZenohConfig, listens: bool) -> zenoh.Config:
    """The session's config: the bridge (listens) opens [zenoh] listen; a monitor connects to
    [zenoh] connect, or to the bridge's listen endpoints when connect is empty."""
    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(z.mode))
    c.insert_json5("scouting/multicast/enabled", "false")
    connect = list(z.connect) if (listens or z.connect) else list(z.listen)
    listen = list(z.listen) if listens else []
    c.insert_json5("connect/endpoints", json.dumps(connect))
    c.insert_json5("listen/endpoints", json.dumps(listen))
    return c


def open_session(z: ZenohConfig, listens: bool) -> zenoh.Session:
    """A Zenoh session as [zenoh] says (see session_config)."""
    return zenoh.open(session_config(z, listens))
