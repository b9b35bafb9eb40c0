"""Test-side helpers for the supervisor's outputs and inputs on a real bus: the next
``safety/state`` that matches, and the operator's reset."""

from __future__ import annotations

import queue
import time
from collections.abc import Callable

from schemas import safety_pb2
from tests.support.bus import Bus

WAIT_S = 30.0  # generous: only a failing run waits it out


def next_state(q: queue.Queue[safety_pb2.SafetyState],
               pred: Callable[[safety_pb2.SafetyState], bool],
               timeout: float = WAIT_S) -> safety_pb2.SafetyState:
    """The next ``SafetyState`` from ``q`` (``Bus.subscribe``) with ``pred(m)``, within
    ``timeout`` s; TimeoutError otherwise."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            m = q.get(timeout=0.5)
        except queue.Empty:
            continue
        if pred(m):
            return m
    raise TimeoutError("no matching safety/state")


def reset(bus: Bus, source: str = "test") -> None:
    """The operator's RESET_SAFETY on ``operator/cmd``, stamped now."""
    op = safety_pb2.OperatorCommand(action=safety_pb2.OperatorCommand.RESET_SAFETY, source=source)
    op.header.stamp_ns = time.time_ns()
    bus.publish("operator/cmd", op)
