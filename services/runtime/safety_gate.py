"""Fail closed at an actuator: obey ``safety/state`` only while it is fresh (docs/safety.md).

Every service that moves something (vehicle, tendons, the sim's actuators, the controller's
commands) declares one :class:`SafetyGate` and asks it for the level to obey. The decision is
:func:`tdacm.safety.safety_gate`'s: the supervisor's latest level while it was received within
``deadline_s`` of this process's monotonic clock, else HOLD. A service therefore starts in HOLD,
and holds when the supervisor dies, hangs or is cut off. The stale condition is the health fault
``safety_stale`` (its count is the number of times it went stale) and is logged once per
transition.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any, Literal

from schemas import safety_pb2
from tdacm import safety as sf

SAFETY_TOPIC = "safety/state"


class SafetyGate:
    """The ``safety/state`` input of one actuator service, with its freshness deadline.

    ``service``: the owning :class:`~services.runtime.Service` (in ``setup``); ``deadline_s``:
    its ``safety_deadline_s`` setting; ``dispatch``: as :meth:`Service.subscribe` (``poll`` for a
    physics thread that calls :meth:`poll` itself). ``handler`` sees each fresh sample.
    Thread use: one consumer thread calls :meth:`decide` (the loop, or the physics thread).

    The deadline runs from the sample's receipt in the Zenoh callback (not from when the loop
    handled it), and on the loop it is a timer of its own (:meth:`Service.watch_deadline`): the
    loop wakes when the newest sample turns ``deadline_s`` old, decides (health, log) and calls
    ``on_stale`` (the service's hold, e.g. the controller's core HOLD or the vehicle's next
    set-point), instead of waiting for another input or a periodic tick. A physics thread
    (``dispatch="poll"``) judges it on each of its own steps instead.
    Under ``tdacm resim`` (``service.resim``) there is no clock: the log's samples are fed in
    its order, so the latest one counts as fresh and only "none yet" holds.
    """

    def __init__(self, service: Any, deadline_s: float, *, topic: str = SAFETY_TOPIC,
                 queue: int = 1, handler: Any = None,
                 dispatch: Literal["wake", "tick", "poll"] = "wake",
                 on_stale: Callable[[], None] | None = None) -> None:
        if not deadline_s > 0:
            from tdacm.errors import ConfigError
            raise ConfigError(f"safety_deadline_s must be > 0 s, got {deadline_s}")
        self._service = service
        self.deadline_s = deadline_s
        self.sub = service.subscribe(topic, safety_pb2.SafetyState, handler, queue=queue,
                                     stale_after_s=deadline_s, dispatch=dispatch)
        self._stale: bool | None = None  # None: not decided yet (the first decision logs)
        self._lock = threading.Lock()
        self._on_stale = on_stale
        self._expired_rx: float | None = None  # the receipt whose deadline has fired
        if dispatch != "poll" and not getattr(service, "resim", False):
            service.watch_deadline(self)

    def expiry_mono(self) -> float | None:
        """When the newest sample goes stale (monotonic s); None before the first one and once
        its deadline has fired (a missing state is a HOLD from the start, nothing to wait for)."""
        rx = self.sub.stats.last_rx_mono
        if rx is None or rx == self._expired_rx:
            return None
        # just past it: safety_gate's test is "older than", exact in ns
        return rx + self.deadline_s + 1e-4

    def expire(self) -> None:
        """The loop's deadline timer: decide now (raises ``safety_stale``, logs the HOLD) and
        hand the service its hold unless a newer sample came meanwhile."""
        self._expired_rx = self.sub.stats.last_rx_mono
        if not self.decide().fresh and self._on_stale is not None:
            self._on_stale()

    def poll(self) -> None:
        """Take pending samples now (``dispatch="poll"`` only)."""
        self._service.handle_pending(self.sub)

    def latest(self) -> safety_pb2.SafetyState | None:
        """The newest sample while it is fresh, else None (use :meth:`decide` for the level)."""
        return self.sub.latest if self.decide().fresh else None

    def decide(self) -> sf.GateDecision:
        """The level to obey now; raises/clears ``safety_stale`` and logs each transition."""
        m, now = self.sub.latest, time.monotonic_ns()
        if getattr(self._service, "resim", False):
            rx_ns = None if m is None else now
        else:
            rx = self.sub.stats.last_rx_mono
            rx_ns = None if rx is None else int(rx * 1e9)
        d = sf.safety_gate(None if m is None else int(m.level), rx_ns, now, self.deadline_s)
        stale = not d.fresh
        with self._lock:
            changed, self._stale = stale != self._stale, stale
        if changed:
            health, log = self._service.health, self._service.log
            health.set_fault("safety_stale", stale, d.reason)
            if stale:
                health.count("safety_stale")
                log.warning("HOLD: %s (deadline %.0f ms)", d.reason, self.deadline_s * 1e3)
            else:
                log.info("safety/state fresh again: obeying the supervisor (level %s)",
                         d.level.name)
        return d
