"""The clock of a run: wall time, or the sim's ``clock`` topic (lock-step and replay)."""

from __future__ import annotations

import threading
import time


class Clock:
    """Wall clock: ``now_ns`` is ``time.time_ns()``."""

    sim = False

    def now_ns(self) -> int:
        return time.time_ns()

    def started(self) -> bool:
        return True


class SimClock(Clock):
    """Time taken from the latest ``clock`` message; 0 until the first arrives."""

    sim = True

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._now_ns = 0
        self._seen = False

    def advance(self, stamp_ns: int) -> bool:
        """Move to ``stamp_ns``; returns False (and keeps time) if it would go backwards."""
        with self._lock:
            if self._seen and stamp_ns < self._now_ns:
                return False
            self._now_ns = stamp_ns
            self._seen = True
            return True

    def now_ns(self) -> int:
        with self._lock:
            return self._now_ns

    def started(self) -> bool:
        return self._seen
