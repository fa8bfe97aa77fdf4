"""Waiting for a lockstep peer without being put to sleep. I/O shell.

A lockstep period is a ping-pong: each side sends, then waits a hundred microseconds or so for
the other's answer. A process that sleeps in select() for that wait has to be woken by the
sender's interrupt, and on these (virtual) machines the wake-up and the cold caches after it
cost tens of microseconds a hop: in bench/bench_sitl.py the full loop went from 14.3x to 17x
real time by polling instead. So a Poller polls (select with a zero timeout) for up to spin_s
before it sleeps, but only while the peer has lately answered within spin_s: a peer that keeps
its own clock (real time, a ground station) is waited for asleep after its first slow answer.
"""

from __future__ import annotations

import select
from collections.abc import Sequence
from os import sched_yield
from time import perf_counter
from typing import Protocol


class Selectable(Protocol):
    def fileno(self) -> int: ...


class Poller:
    """Readable sockets within a timeout, polled for up to spin_s first (0: never)."""

    def __init__(self, spin_s: float) -> None:
        self.spin_s = max(0.0, spin_s)
        self.spinning = self.spin_s > 0.0

    def wait(self, socks: Sequence[Selectable], timeout_s: float) -> list[Selectable]:
        """The sockets of socks that are readable (data or end of stream) within timeout_s."""
        t0 = perf_counter()
        timeout_s = max(0.0, timeout_s)
        if self.spinning:
            end = t0 + min(self.spin_s, timeout_s)
            while True:
                ready = select.select(socks, [], [], 0.0)[0]
                if ready:
                    return ready
                if perf_counter() >= end:
                    break
                sched_yield()  # the peer may share this core: let it run, it is what we wait for
        ready = select.select(socks, [], [], max(0.0, timeout_s - (perf_counter() - t0)))[0]
        # Spin next time only if this answer came within the spin: a lockstep peer's does.
        self.spinning = self.spin_s > 0.0 and bool(ready) and perf_counter() - t0 <= self.spin_s
        return ready
