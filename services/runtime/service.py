"""The one way a service is written: a ``Service`` subclass run by ``run_service``.

Lifecycle: parse ``--config``/``--set`` -> open the Zenoh session -> answer ``@settings/<instance>``
(provenance.py) -> declare the liveliness token ``tdacm/<robot>/@live/<instance>`` -> ``setup()``
-> loop -> ``teardown()`` -> close. The loop runs on one thread: it drains subscriptions (handlers
run here, in arrival order), fires timers and publishes ``health/<instance>``. SIGINT/SIGTERM stop
it cleanly within ``STOP_TIMEOUT_S``."""

from __future__ import annotations

import collections
import fnmatch
import gc
import heapq
import logging
import os
import sys
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar, Generic, Literal, Protocol, TypeVar

import zenoh
from google.protobuf.message import Message

from schemas import runtime_pb2, sim_pb2
from services.runtime import memory
from services.runtime.bus import (
    TYPE_PAYLOAD_CAPS,
    NewerOnly,
    Publisher,
    RawSample,
    Subscription,
    TopicStats,
    Wakeup,
    key,
    open_session,
)
from services.runtime.clock import Clock, SimClock
from services.runtime.health import Health
from services.runtime.launch import EXIT_CONFIG as EXIT_CONFIG
from services.runtime.launch import EXIT_FAILURE as EXIT_FAILURE
from services.runtime.launch import EXIT_OK as EXIT_OK
from services.runtime.launch import configure_logging as configure_logging
from services.runtime.launch import parse_args as parse_args
from services.runtime.launch import settings_from_cli as settings_from_cli
from services.runtime.provenance import answer_settings
from services.runtime.settings import ServiceSettings
from services.runtime.signals import StopSignal
from tdacm.errors import ConfigError

M = TypeVar("M", bound=Message)
S = TypeVar("S", bound=ServiceSettings)

STOP_TIMEOUT_S = 1.5
SESSION_CLOSE_TIMEOUT_S = 3.0
"""A Zenoh session close that has not returned by then is abandoned (logged): now and then it
blocks for seconds (eclipse-zenoh/zenoh#2675 reports ~10 s), past the launcher's 8 s grace, and
the service would be SIGKILLed after it had stopped cleanly."""
HEALTH_CACHE = 8  # health samples kept for recovery: a few seconds of a 1 Hz report
IMAGE_CACHE = 64  # camera frames kept for recovery: ~2 s at 30 Hz (frames are 30-900 KB)
HANDLER_FAULT = "handler_errors_repeated"
"""Health fault: ``guards.handler_error_threshold`` handler exceptions within
``guards.handler_error_window_s`` (a trip fault of the supervisor, tdacm/safety/)."""


class Deadline(Protocol):
    """An input deadline the loop watches (:meth:`Service.watch_deadline`)."""

    def expiry_mono(self) -> float | None:
        """Monotonic s at which it expires; None while nothing is due (expired already)."""
        ...

    def expire(self) -> None:
        """Called on the loop thread once, after ``expiry_mono()`` has passed."""
        ...


@dataclass(order=True)
class _Timer:
    due: float
    period: float = field(compare=False)
    fn: Callable[[int], None] = field(compare=False)
    name: str = field(compare=False)


class Service(Generic[S]):
    """Base class of every service. Subclasses set ``name``, ``settings_type`` and ``setup``."""

    name: ClassVar[str] = "service"
    settings_type: ClassVar[type[ServiceSettings]] = ServiceSettings
    resim = False  # set by ``tdacm resim`` before setup(): inputs fed from a log, no clock

    def __init__(self, settings: S) -> None:
        instance = settings.instance or self.name
        if settings.zenoh.identity is None:  # its certificate is its instance name (tdacm certs)
            settings = settings.model_copy(update={
                "zenoh": settings.zenoh.model_copy(update={"identity": instance})})
        self.settings = settings
        self.instance = instance
        self.log = logging.getLogger(f"tdacm.{self.instance}")
        self.health = Health(self.instance)
        self.stopping = threading.Event()
        self.clock: Clock = SimClock() if settings.clock == "sim" else Clock()
        self.session: zenoh.Session | None = None
        self._wakeup = Wakeup()
        self._subs: list[Subscription[Any]] = []
        self._pubs: list[Publisher[Any]] = []
        self._timers: list[_Timer] = []
        self._deadlines: list[Deadline] = []
        self._threads: list[threading.Thread] = []
        self._token: Any = None
        self.session_close_hung = False  # close() gave up on a blocked session close
        self._health_pub: Publisher[runtime_pb2.Health] | None = None
        self._handler_error_log = 0.0
        self._handler_error_times: collections.deque[float] = collections.deque()

    # -- declarations, for setup() -------------------------------------------------------------
    def publisher(self, topic: str, msg_type: type[M], *, express: bool = False,
                  reliable_block: bool = False, cache: int | None = None) -> Publisher[M]:
        """A typed publisher on ``tdacm/<robot>/<topic>`` (congestion: :class:`Publisher`).

        It keeps ``zenoh.recovery_cache`` samples for a recorder to recover (``cache``: fewer,
        for large messages; a blocking publisher loses nothing and keeps none).
        """
        assert self.session is not None, "declare publishers in setup()"
        pub = Publisher(self.session, self.settings.robot, topic, msg_type, express=express,
                        reliable_block=reliable_block,
                        cache=0 if reliable_block else self._recovery_cache(cache))
        self._pubs.append(pub)
        return pub

    def _recovery_cache(self, at_most: int | None) -> int:
        """Samples a publisher keeps for recovery: the setting, or fewer."""
        kept = self.settings.zenoh.recovery_cache
        return kept if at_most is None else min(at_most, kept)

    def subscribe(self, topic: str, msg_type: type[M], handler: Callable[[M], None] | None = None,
                  *, queue: int = 1, stale_after_s: float | None = None,
                  validate: Callable[[M], str | None] | None = None,
                  check_finite: bool = True,
                  dispatch: Literal["wake", "tick", "poll"] = "wake",
                  newer_only: bool = False, safe: Callable[[M], bool] | None = None,
                  max_payload: int | None = None) -> Subscription[M]:
        """A typed input. ``queue=1`` keeps only the newest sample (a slow consumer never lags);
        larger queues keep that many, dropping the oldest, and count the drops.

        ``dispatch``: ``wake`` (each sample wakes the loop: lowest latency), ``tick`` (samples
        wait for the loop's next wake, a timer or another input: a kHz stream that a timer
        checks costs one wake-up per tick instead of one per sample), ``poll`` (the loop never
        handles it; the service calls ``handle_pending(sub)`` from its own thread, e.g. a physics
        thread that reads the newest command every step).

        Input guards (``guards`` settings): a payload over ``max_payload`` bytes (default: the
        topic's ``guards.payload_caps`` entry, else the type's ``TYPE_PAYLOAD_CAPS``, else
        ``guards.payload_cap_bytes``) is dropped before it is copied or decoded, counted as
        ``oversized``. ``newer_only`` (command topics) refuses a sample whose sequence or stamp
        is not newer than the last accepted (:class:`~services.runtime.bus.NewerOnly`), counted
        as ``not_newer``, unless ``safe(msg)`` says it only makes things safer.
        """
        assert self.session is not None, "declare subscriptions in setup()"
        sub: Subscription[M] = Subscription(
            self.session, self.settings.robot, topic, msg_type, handler, queue=queue,
            wakeup=self._wakeup if dispatch == "wake" else None, stale_after_s=stale_after_s,
            validate=validate, check_finite=check_finite, polled=dispatch == "poll",
            max_payload=max_payload if max_payload is not None
            else self.payload_cap(topic, msg_type),
            newer_only=NewerOnly(self.settings.guards.newer_only_rewind_s,
                                 self.settings.guards.newer_only_resync_after_s)
            if newer_only else None, safe=safe)
        self._subs.append(sub)
        return sub

    def payload_cap(self, topic: str, msg_type: type[Message]) -> int:
        """Largest payload (bytes) an input of ``topic`` takes (``subscribe``)."""
        g = self.settings.guards
        for glob, cap in g.payload_caps.items():
            if fnmatch.fnmatchcase(topic, glob):
                return cap
        return TYPE_PAYLOAD_CAPS.get(msg_type.DESCRIPTOR.full_name, g.payload_cap_bytes)

    def subscribe_raw(self, key_expr: str, handler: Callable[[RawSample], None], *, queue: int = 10000,
                      dispatch: Literal["wake", "tick"] = "wake", max_payload: int | None = None) -> Any:
        """Undecoded samples of a key expression (recorder, bridges); the rest as :meth:`subscribe`."""
        assert self.session is not None, "declare subscriptions in setup()"
        sub: Subscription[Any] = Subscription(
            self.session, self.settings.robot, key_expr, None, None, queue=queue, validate=None,
            wakeup=self._wakeup if dispatch == "wake" else None, stale_after_s=None,
            check_finite=False, raw_handler=handler, absolute_key=key_expr, max_payload=max_payload)
        self._subs.append(sub)
        return sub

    def every(self, period_s: float, fn: Callable[[int], None], name: str | None = None) -> None:
        """Call ``fn(now_ns)`` every ``period_s`` of the service clock (on the loop thread)."""
        if not period_s > 0:
            raise ConfigError(f"timer period must be > 0 s, got {period_s}")
        heapq.heappush(self._timers, _Timer(self._clock_s() + period_s, period_s, fn,
                                            name or getattr(fn, "__name__", "timer")))

    def watch_deadline(self, d: Deadline) -> None:
        """Wake the loop at ``d.expiry_mono()`` (this process's monotonic s, whatever the
        service clock) and call ``d.expire()`` on it once that has passed, after the inputs
        pending then were handled: an input deadline checked on a timer of its own, not only
        when another sample arrives (SafetyGate)."""
        self._deadlines.append(d)

    def spawn(self, target: Callable[[], None], name: str | None = None) -> threading.Thread:
        """Run ``target`` on its own daemon thread; it must return once ``stopping`` is set.
        An exception in it is logged, counted and stops the service (exit status 1)."""
        def runner() -> None:
            try:
                target()
            except Exception:
                self.log.error("thread %s died:\n%s", t.name, traceback.format_exc())
                self.health.count("thread_crashes")
                self._failed = True
                self.stop()
        t = threading.Thread(target=runner, name=name or getattr(target, "__name__", "io"),
                             daemon=True)
        self._threads.append(t)
        if self.session is not None and self.health.state == "running":
            t.start()
        return t

    def wake(self) -> None:
        """Wake the loop (e.g. from an I/O thread that queued work for it)."""
        self._wakeup.set()

    def key(self, topic: str) -> str:
        return key(self.settings.robot, topic)

    # -- hooks -----------------------------------------------------------------------------------
    def setup(self) -> None:
        """Declare publishers, subscriptions, timers and threads."""

    def teardown(self) -> None:
        """Release devices; called once after the loop ends, before the session closes."""

    def on_idle(self) -> None:
        """Called each loop iteration after handlers and timers (rarely needed)."""

    # -- lifecycle -------------------------------------------------------------------------------
    _failed = False
    stop_signal: StopSignal | None = None  # set by run_service; the loop acts on it

    def stop(self) -> None:
        self.stopping.set()
        self._wakeup.set()

    def _clock_s(self) -> float:
        return self.clock.now_ns() * 1e-9 if self.clock.sim else time.monotonic()

    def _on_clock(self, msg: sim_pb2.Clock) -> None:
        assert isinstance(self.clock, SimClock)
        if not self.clock.advance(msg.header.stamp_ns):
            self.health.count("clock_backwards")

    def start(self) -> None:
        if self.settings.trim_period_s > 0 and memory.available():
            memory.keep_freed_heap()  # the periodic trim returns the pages (memory.py)
        self.session = open_session(self.settings.zenoh)
        self._settings_q: Any = answer_settings(self.session, self.settings.robot, self.name, self)
        self._token = self.session.liveliness().declare_token(
            key(self.settings.robot, f"@live/{self.instance}"))
        self._health_pub = Publisher(self.session, self.settings.robot,
                                     f"health/{self.instance}", runtime_pb2.Health,
                                     cache=self._recovery_cache(HEALTH_CACHE))
        if self.clock.sim:
            self.subscribe("clock", sim_pb2.Clock, self._on_clock, queue=64)
        self.setup()
        # what start-up built (modules, the model, Zenoh, settings: ~130k objects) lives as long
        # as the process: out of the collector's reach, a full collection no longer walks it
        # (80 ms on an idle core, 100-370 ms on a loaded 2-core box: a stalled loop each time)
        gc.collect()
        gc.freeze()
        self.health.state = "running"
        for t in self._threads:
            if not t.is_alive() and t.ident is None:
                t.start()
        self.every(self.settings.health_period_s, self._publish_health, "health")
        if self.settings.trim_period_s > 0 and memory.available():
            self.every(self.settings.trim_period_s, self._trim_heap, "trim")

    def trim_ready(self) -> bool:
        """Whether now is a good time to trim the heap (a subclass may wait for its queues to
        drain: trimming mid-burst returns pages that are needed again at once)."""
        return True

    def _trim_heap(self, now_ns: int) -> None:
        """Return the heap's free pages to the OS (tens of us), so that the RSS shows what the
        service holds and not the high-water mark of the last burst it absorbed."""
        if self.trim_ready() and memory.release_free_memory():
            self.health.count("heap_trims")

    def _publish_health(self, now_ns: int) -> None:
        assert self._health_pub is not None
        if self._handler_error_times:
            self._handler_errors_check(time.monotonic())
        stats: list[TopicStats] = [s.stats for s in self._subs] + [p.stats for p in self._pubs]
        self._health_pub.put(self.health.message(now_ns, stats, self.settings.health_period_s))

    def _handler_failed(self, exc: Exception) -> None:
        """Count a handler exception; past the threshold within the window it is the
        ``handler_errors_repeated`` fault, and health goes out at once (the supervisor trips
        on it: a handler that raises on every step no longer does its job)."""
        self.health.count("handler_errors")
        self.health.set_fault("handler_error", True, f"{type(exc).__name__}: {exc}")
        now = time.monotonic()
        times = self._handler_error_times
        times.append(now)
        if self._handler_errors_check(now) and self._health_pub is not None:
            self._publish_health(self.clock.now_ns())

    def _handler_errors_check(self, now: float) -> bool:
        """Update the ``handler_errors_repeated`` fault; True on its rising edge."""
        g = self.settings.guards
        times = self._handler_error_times
        while times and now - times[0] > g.handler_error_window_s:
            times.popleft()
        was = HANDLER_FAULT in self.health.active_faults()
        active = len(times) >= g.handler_error_threshold
        if active != was and (active or not times):  # clears only once the window is empty
            self.health.set_fault(HANDLER_FAULT, active,
                                  f"{len(times)} handler exceptions within "
                                  f"{g.handler_error_window_s:.1f} s (threshold "
                                  f"{g.handler_error_threshold})")
            if active:
                self.log.error("%s: %d handler exceptions within %.1f s", HANDLER_FAULT,
                               len(times), g.handler_error_window_s)
        return active and not was

    def _call(self, fn: Callable[..., None], *args: Any) -> None:
        try:
            fn(*args)
        except Exception as exc:  # a bad handler must be seen, counted and survived
            self._handler_failed(exc)
            now = time.monotonic()
            if now - self._handler_error_log > 5.0:
                self.log.error("handler %s failed:\n%s", getattr(fn, "__qualname__", fn),
                               traceback.format_exc())
                self._handler_error_log = now

    def handle_pending(self, sub: Subscription[Any]) -> None:
        """Handle ``sub``'s pending samples on the calling thread; a failing handler is counted
        and reported, never raised (the loop does this for every input not ``dispatch="poll"``)."""
        def failed(exc: Exception) -> None:  # called inside the handler's except block
            self._handler_failed(exc)
            if time.monotonic() - self._handler_error_log > 5.0:
                self.log.error("input %s: handler failed:\n%s", sub.topic, traceback.format_exc())
                self._handler_error_log = time.monotonic()

        try:
            sub.process(on_error=failed)  # one sample's failure leaves the others to run
        except Exception as exc:
            failed(exc)

    def run(self) -> None:
        """The loop: wait for samples or the next timer, dispatch, repeat until stopped (or until
        ``stop_signal`` has noted SIGINT/SIGTERM: at most one wait, 50 ms, later)."""
        while not self.stopping.is_set():
            sig = self.stop_signal
            if sig is not None and sig.signum is not None:
                self.log.info("signal %d: stopping", sig.signum)
                self.stop()
                break
            now = self._clock_s()
            timeout = 0.05
            if self._timers:
                timeout = min(timeout, max(0.0, self._timers[0].due - now))
            if self.clock.sim:
                timeout = min(timeout, 0.002)
            if self._deadlines:
                mono = time.monotonic()
                for d in self._deadlines:
                    due = d.expiry_mono()
                    if due is not None:
                        timeout = min(timeout, max(0.0, due - mono))
            if timeout > 0:
                self._wakeup.wait(timeout)
            self._wakeup.clear()
            t0 = time.perf_counter()
            for sub in self._subs:
                if not sub.polled and sub.has_work():
                    self.handle_pending(sub)
            if self._deadlines:
                mono = time.monotonic()
                for d in self._deadlines:
                    due = d.expiry_mono()
                    if due is not None and due <= mono:
                        self._call(d.expire)
            now = self._clock_s()
            while self._timers and self._timers[0].due <= now and not self.stopping.is_set():
                timer = heapq.heappop(self._timers)
                self._call(timer.fn, self.clock.now_ns())
                timer.due += timer.period
                if timer.due < now:  # fell behind: skip missed ticks rather than burst
                    self.health.count(f"timer_overruns.{timer.name}")
                    timer.due = now + timer.period
                heapq.heappush(self._timers, timer)
            self._call(self.on_idle)
            self.health.busy_s += time.perf_counter() - t0

    def close(self) -> None:
        self.health.state = "stopping"
        self.stopping.set()
        try:
            self.teardown()
        except Exception:
            self.log.error("teardown failed:\n%s", traceback.format_exc())
            self._failed = True
        deadline = time.monotonic() + STOP_TIMEOUT_S
        for t in self._threads:
            if t.is_alive():
                t.join(max(0.0, deadline - time.monotonic()))
                if t.is_alive():
                    self.log.warning("thread %s did not stop in time", t.name)
        if self.session is not None:
            session, token = self.session, self._token
            self.session = self._token = None

            def close_session() -> None:
                if token is not None:
                    token.undeclare()
                session.close()

            closer = threading.Thread(target=close_session, name="session-close", daemon=True)
            closer.start()
            closer.join(SESSION_CLOSE_TIMEOUT_S)
            self.session_close_hung = closer.is_alive()
            if self.session_close_hung:
                self.log.warning("the Zenoh session did not close within %.0f s: exiting "
                                 "without it", SESSION_CLOSE_TIMEOUT_S)


def run_service(cls: type[Service[Any]], argv: list[str] | None = None) -> int:
    """Parse arguments, run ``cls`` until SIGINT/SIGTERM, and return the exit status.

    0: clean stop; 1: the service failed (setup, a thread, teardown); 2: bad configuration.
    """
    settings = settings_from_cli(cls.name, cls.settings_type, argv)
    if isinstance(settings, int):
        return settings
    instance = settings.instance or cls.name
    configure_logging(settings.log_level, instance)
    svc = cls(settings)
    svc.stop_signal = StopSignal()  # noted by the handler, acted on by the loop (signals.py)
    try:
        svc.start()
        svc.log.info("running (robot %s)", settings.robot)
        svc.run()
    except ConfigError as exc:
        svc.log.error("configuration: %s", exc)
        svc.close()
        return EXIT_CONFIG
    except Exception:
        svc.log.error("failed:\n%s", traceback.format_exc())
        svc.close()
        return EXIT_FAILURE
    svc.close()
    svc.log.info("stopped")
    rc = EXIT_FAILURE if svc._failed else EXIT_OK
    if svc.session_close_hung:  # interpreter shutdown would wait on the blocked native call
        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(rc)
    return rc
