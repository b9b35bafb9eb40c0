"""Stop signals (SIGINT, SIGTERM) noted without taking a lock.

A Python signal handler runs in the main thread between two bytecodes, and so possibly while that
thread holds a lock: the condition lock inside ``Event.wait``/``clear``/``set``, a print lock, a
logging stream. A handler that sets an ``Event``, logs or prints there deadlocks the process. (A
CI run most likely hit it: a service logged "signal 15: stopping" from its handler and then hung
until the launcher killed it 8 s later; its loop clears and waits on an Event hundreds of times a
second.) So the handler only records the signal number, and the main thread, which polls anyway,
acts on it in its own time.
"""

from __future__ import annotations

import signal
import time
from types import FrameType


class StopSignal:
    """Install handlers for ``signals``; ``signum`` is the last one received (None: none yet)."""

    def __init__(self, signals: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM)) -> None:
        self.signum: int | None = None
        for s in signals:
            signal.signal(s, self._note)

    def _note(self, signum: int, frame: FrameType | None) -> None:
        self.signum = signum  # one attribute store: no lock, no I/O

    def wait(self, timeout_s: float, step_s: float = 0.05) -> bool:
        """Sleep until a stop signal came (True) or ``timeout_s`` passed (False). ``time.sleep``
        holds no lock, so the handler can run at any point of it."""
        deadline = time.monotonic() + timeout_s
        while self.signum is None:
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            time.sleep(min(step_s, left))
        return True
