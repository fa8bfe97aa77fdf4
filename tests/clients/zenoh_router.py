"""A Zenoh router for tests (zenohd is not on PyPI): a Python session in router mode listening
on the endpoint given, until SIGTERM or SIGINT."""

from __future__ import annotations

import json
import signal
import sys
import threading

import zenoh


def main(endpoint: str) -> None:
    c = zenoh.Config()
    c.insert_json5("mode", '"router"')
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("listen/endpoints", json.dumps([endpoint]))
    done = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: done.set())
    session = zenoh.open(c)
    try:
        print("router ready", flush=True)
        done.wait()
    finally:
        session.close()


if __name__ == "__main__":
    main(sys.argv[1])
