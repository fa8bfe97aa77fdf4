"""Counting bad input without flooding the log: the first of each kind is logged at once, then
at most one line per period with the running count. Shared by the I/O shells."""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable


class FaultLog:
    """Counts faults by kind; logs the first of a kind at once, then at most every period_s."""

    def __init__(self, period_s: float = 5.0, clock: Callable[[], float] = time.monotonic,
                 log: logging.Logger | None = None) -> None:  # fmt: skip
        self.counts: dict[str, int] = {}
        self._last: dict[str, float] = {}
        self.period_s, self.clock = period_s, clock
        self.log = log or logging.getLogger("quadlink")

    def __call__(self, kind: str, detail: str) -> bool:
        """Count one `kind` fault; True when it was logged (and should be reported)."""
        n = self.counts[kind] = self.counts.get(kind, 0) + 1
        now = self.clock()
        if n == 1 or now - self._last.get(kind, -math.inf) >= self.period_s:
            self._last[kind] = now
            self.log.warning("%s: %s (count %d)", kind, detail, n)
            return True
        return False
