"""What every process's command line does the same way: one-line usage errors, durations as
arguments, log lines on stderr named by role (quadlink.sitl, quadlink.vehicle, ...), a stop on
SIGINT or SIGTERM, and the addresses it is given, looked up once. I/O shell."""

from __future__ import annotations

import argparse
import logging
import math
import signal
import socket
import sys
from collections.abc import Callable
from typing import NoReturn

LOG_FORMAT = "%(asctime)s %(name)s %(levelname)s %(message)s"


class OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (the usage stays in --help)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def positive_seconds(text: str) -> float:
    """A duration in s: finite and > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not (math.isfinite(v) and v > 0.0):
        raise argparse.ArgumentTypeError(f"{text} s: must be a finite number > 0")
    return v


def log_to_stderr() -> None:
    """INFO and above on stderr, each line with its time and the logger (the role) it came from."""
    logging.basicConfig(level=logging.INFO, stream=sys.stderr, format=LOG_FORMAT)


def stop_on_signals(on_stop: Callable[[], object] | None = None) -> list[str]:
    """A list that gets the signal's name when SIGINT or SIGTERM arrives (true once stopped);
    on_stop, if given, is called too."""
    stopped: list[str] = []

    def handler(n: int, _frame: object) -> None:
        stopped.append(signal.Signals(n).name)
        if on_stop is not None:
            on_stop()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, handler)
    return stopped


def resolved(host: str, port: int) -> tuple[str, int]:
    """(host, port) with host as its IPv4 address, looked up once. A name handed to sendto is
    looked up again for every datagram (under compose, a query to Docker's DNS each time, on
    the sender's loop), and a peer's replies come from its address, not its name, so a peer
    configured by name and then heard from was sent every frame twice. A name that does not
    resolve yet stays a name (sendto keeps trying it)."""
    try:
        return socket.gethostbyname(host), port
    except OSError as e:
        logging.getLogger("quadlink").warning("%s does not resolve (%s): sending by name", host, e)
        return host, port
