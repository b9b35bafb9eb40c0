"""Fail closed (issue 17): an actuator obeys the supervisor's level only while its word is fresh.

Every actuator path (controller, vehicle, tendons) calls :func:`safety_gate` with its own
deadline; :mod:`services.runtime.safety_gate` is the services' adapter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from tdacm.errors import ConfigError
from tdacm.safety.params import Level

SUPERVISOR_PERIOD_S = 0.1
"""The supervisor's ``publish_period_s`` default: ``safety/state`` at least this often."""
SAFETY_DEADLINE_S = 3 * SUPERVISOR_PERIOD_S
"""Default freshness deadline of ``safety/state`` at every actuator: 3 supervisor periods."""


@dataclass(frozen=True)
class GateDecision:
    """The level an actuator obeys: ``level``; ``fresh`` false when the supervisor's word is
    missing or older than the deadline (then ``level`` is HOLD and ``reason`` says why)."""

    level: Level
    fresh: bool
    reason: str


def safety_gate(level: int | None, rx_mono_ns: int | None, now_mono_ns: int,
                deadline_s: float = SAFETY_DEADLINE_S) -> GateDecision:
    """Fail closed: the level of the latest ``safety/state`` only while it is fresh.

    ``level``: that sample's level (None: none received yet); ``rx_mono_ns``: when this process
    received it, on its own monotonic clock (ns); ``now_mono_ns``: the same clock now. Missing,
    older than ``deadline_s`` (s) or an unknown level: HOLD. Freshness is judged by receipt
    time, not by the message's stamp: the stamp is in the clock of the run (sim time in
    simulation, the recording's time under replay), which can stand still, run faster than
    the wall or come from another host, while a dead supervisor is a matter of wall time here.
    """
    if not (math.isfinite(deadline_s) and deadline_s > 0):
        raise ConfigError(f"safety deadline must be finite and > 0 s, got {deadline_s}")
    if level is None or rx_mono_ns is None:
        return GateDecision(Level.HOLD, False, "no safety/state from the supervisor yet")
    age_ns = now_mono_ns - rx_mono_ns
    if age_ns > round(deadline_s * 1e9):  # in ns: exact at the deadline
        return GateDecision(Level.HOLD, False, f"safety/state stale: {age_ns * 1e-6:.0f} ms > "
                                               f"{deadline_s * 1e3:.0f} ms")
    try:
        return GateDecision(Level(level), True, "")
    except ValueError:
        return GateDecision(Level.HOLD, True, f"unknown safety level {level}")
