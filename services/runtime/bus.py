"""Typed Zenoh publishers and subscriptions with per-topic statistics.

Wire rules (see ``schemas/``): a sample's encoding is ``application/protobuf;<full type name>``,
and its attachment is 16 bytes, little-endian: a random publisher id (u64) then the publisher's
sequence number (u64). Subscribers use the encoding to reject wrong types and the attachment to
count gaps, per publisher. Zenoh callbacks only enqueue (calling Zenoh or blocking inside them is
not allowed); decoding and handlers run on the service's loop thread.
The session config lives in :mod:`services.runtime.bus_config`, the wire encoding in
:mod:`services.runtime.bus_codec` and the callback side of an input (its queue, the loop's
wake-up) in :mod:`services.runtime.inbox`; all are re-exported here.
"""

from __future__ import annotations

import logging
import random
import threading
import time
from collections.abc import Callable
from typing import Any, Generic

import zenoh
import zenoh.ext

from services.runtime.bus_codec import (
    ATTACHMENT,
    ENCODING_PREFIX,
    TYPE_PAYLOAD_CAPS,
    M,
    decode,
    encoding_for,
    key,
    nonfinite_field,
    type_name_of,
)
from services.runtime.bus_config import open_session, zenoh_config
from services.runtime.inbox import Inbox, RawSample, TopicStats, Wakeup
from services.runtime.wire import serialize
from tdacm.errors import DecodeError

__all__ = [
    "ATTACHMENT", "ENCODING_PREFIX", "RECOVERY_HEARTBEAT_S", "TYPE_PAYLOAD_CAPS", "Inbox",
    "NewerOnly", "Publisher", "RawSample", "Subscription", "TopicStats", "Wakeup", "decode",
    "encoding_for", "key", "nonfinite_field", "open_session", "type_name_of", "zenoh_config",
]

log = logging.getLogger(__name__)

# s: how often a caching publisher announces its last sequence number, so that a reader that lost
# the newest samples (no later one came to show the gap) asks for them again
RECOVERY_HEARTBEAT_S = 0.5


class Publisher(Generic[M]):
    """Typed publisher. ``put`` fills ``header.seq`` (if the type has a header) and the attachment.

    Congestion control is DROP by default: a subscriber that falls behind (a recorder starved of
    CPU) loses samples, which its health counts as ``seq_gaps``, and nobody else waits. With
    BLOCK, the router holds every sample of the publishing session until that one reader's queue
    has room: on a loaded 2-core box the sim -> controller -> sim loop then stalled for 50-300
    ms a few times a minute (loop latency p99 139 ms against 51 ms with DROP, >100 ms episodes
    107 against 4 in 25 s), long enough to push the probe into the wall at the closing-speed
    cap. ``reliable_block=True`` is for publishers whose every sample must reach a recording
    (replay, ``tdacm run recorder.fullstream``); Zenoh closes a link blocked for 5 s.

    ``cache`` > 0 makes it a Zenoh advanced publisher that keeps its last ``cache`` samples and
    heartbeats its sequence number: the recorder (an advanced subscriber with recovery) sees a
    transport gap, fetches the lost samples from that cache and records the stream whole and in
    order, while every other reader and the publisher itself still never wait. A put costs a
    few us more (p50 28.1 against 25.7 us at 1 kHz, ``benchmarks/bus_latency.py``).
    """

    def __init__(self, session: zenoh.Session, robot: str, topic: str, msg_type: type[M], *,
                 express: bool = False, reliable_block: bool = False,
                 priority: zenoh.Priority | None = None, cache: int = 0) -> None:
        self.topic = topic
        self.key = key(robot, topic)
        self.msg_type = msg_type
        self.stats = TopicStats(topic=topic, output=True)
        self._has_header = "header" in msg_type.DESCRIPTOR.fields_by_name
        self._id = random.getrandbits(64)
        self._seq = 0
        self._lock = threading.Lock()
        kwargs: dict[str, Any] = {
            "encoding": encoding_for(msg_type),
            "congestion_control": zenoh.CongestionControl.BLOCK if reliable_block
            else zenoh.CongestionControl.DROP,
            "express": express,
        }
        if priority is not None:
            kwargs["priority"] = priority
        self._pub: zenoh.Publisher | zenoh.ext.AdvancedPublisher
        if cache > 0:
            # replies to a recovery query go at low priority and may drop: they must never hold
            # up the live stream of this session (a reply lost is a miss the recorder counts)
            replies = zenoh.ext.RepliesConfig(congestion_control=zenoh.CongestionControl.DROP,
                                              priority=zenoh.Priority.DATA_LOW)
            self._pub = zenoh.ext.declare_advanced_publisher(
                session, self.key,
                cache=zenoh.ext.CacheConfig(cache, replies_config=replies),
                sample_miss_detection=zenoh.ext.MissDetectionConfig(
                    heartbeat=RECOVERY_HEARTBEAT_S, sporadic_heartbeat=None), **kwargs)
        else:
            self._pub = session.declare_publisher(self.key, **kwargs)

    def put(self, msg: M) -> int:
        """Publish ``msg``; returns the sequence number it got. Thread-safe."""
        if not isinstance(msg, self.msg_type):
            raise TypeError(f"{self.topic} carries {self.msg_type.DESCRIPTOR.full_name}, "
                            f"got {type(msg).__name__}")
        with self._lock:
            self._seq += 1
            seq = self._seq
            if self._has_header:
                msg.header.seq = seq  # type: ignore[attr-defined]
            # upb's bytes; a raw image's in a fraction of upb's time (services/runtime/wire.py)
            self._pub.put(serialize(msg), attachment=ATTACHMENT.pack(self._id, seq))
            self.stats.count += 1
            self.stats.last_rx_mono = time.monotonic()
        return seq

    def put_bytes(self, payload: bytes, seq_hint: int | None = None) -> int:
        """Publish an already serialised message of this type (replay, relays)."""
        with self._lock:
            self._seq += 1
            seq = self._seq if seq_hint is None else seq_hint
            self._pub.put(payload, attachment=ATTACHMENT.pack(self._id, seq))
            self.stats.count += 1
            self.stats.last_rx_mono = time.monotonic()
        return seq

    def undeclare(self) -> None:
        self._pub.undeclare()


class NewerOnly:
    """The newer-only rule of a command input (``subscribe(..., newer_only=True)``).

    A sample is refused when

    - its ``header.seq`` is not above the last one accepted from the same publisher (the
      attachment's random publisher id: a duplicate, a reordered or a re-sent sample), or
    - it comes from a publisher not accepted before and its ``header.stamp_ns`` is more than
      ``rewind_s`` older than the newest stamp accepted on the topic (a stale or replayed
      command: a replay is a new publisher with old stamps).

    Stamps are compared across publishers only, and only with ``rewind_s`` of slack, because
    one publisher's stamps need not be monotonic: the controller stamps each command with the
    stamp of the input it was computed from (a frame is sensed tens of ms before the wrench
    that preceded its features), and its hold on a ``safety/state`` with the supervisor's
    stamp, which in the sim is wall time ahead of the sim's own time (a stamp rule within one
    publisher refused its commands for 2 s after every trip in the fault stack).

    A restarted publisher has a new publisher id (its ``header.seq`` starts at 1 again) and
    stamps from the same clock, so it is accepted at once. One that comes back on a new time
    base (a restarted sim) is accepted after ``resync_after_s`` with nothing accepted on the
    topic (the subscriber's monotonic time), counted as ``newer_only_resyncs``.
    """

    def __init__(self, rewind_s: float, resync_after_s: float) -> None:
        self.rewind_ns = int(rewind_s * 1e9)
        self.resync_after_s = resync_after_s
        self._seq: dict[int | None, int] = {}
        self._newest_stamp: int | None = None
        self._last_accept_mono: float | None = None

    def check(self, publisher_id: int | None, seq: int, stamp_ns: int, mono_s: float
              ) -> tuple[str | None, bool]:
        """(why it is refused or None, whether it was accepted after a silence)."""
        resync = (self._last_accept_mono is not None
                  and mono_s - self._last_accept_mono > self.resync_after_s)
        last_seq = self._seq.get(publisher_id)
        if last_seq is not None and seq <= last_seq and not resync:
            return f"seq {seq} not above {last_seq} from the same publisher", False
        newest = self._newest_stamp
        if (last_seq is None and newest is not None and stamp_ns < newest - self.rewind_ns
                and not resync):
            return (f"a new publisher's stamp {(newest - stamp_ns) * 1e-9:.3f} s older than "
                    f"the newest accepted"), False
        return None, resync

    def accept(self, publisher_id: int | None, seq: int, stamp_ns: int, mono_s: float) -> None:
        if len(self._seq) > 64:  # bound memory against churn of publishers
            self._seq.clear()
        self._seq[publisher_id] = seq
        if self._newest_stamp is None or stamp_ns > self._newest_stamp or (
                self._last_accept_mono is not None
                and mono_s - self._last_accept_mono > self.resync_after_s):
            self._newest_stamp = stamp_ns
        self._last_accept_mono = mono_s


class Subscription(Generic[M]):
    """A typed input: decode, validate, count, and hand samples to the handler in order.

    ``latest`` is the newest valid message (or None); ``age_s``/``is_stale`` follow the threshold.
    ``wakeup`` None: a sample does not wake the consumer, which processes on its own schedule
    (``polled``: the owner calls :meth:`process` from its own thread, never the service loop).
    """

    def __init__(self, session: zenoh.Session, robot: str, topic: str, msg_type: type[M] | None,
                 handler: Callable[[M], None] | None, *, queue: int,
                 wakeup: Wakeup | threading.Event | None,
                 stale_after_s: float | None, validate: Callable[[M], str | None] | None,
                 check_finite: bool, raw_handler: Callable[[RawSample], None] | None = None,
                 absolute_key: str | None = None, polled: bool = False,
                 max_payload: int | None = None, newer_only: NewerOnly | None = None,
                 safe: Callable[[M], bool] | None = None) -> None:
        self.topic = topic
        self.max_payload = max_payload
        self.newer_only = newer_only
        self.safe = safe
        self.polled = polled
        self.key = absolute_key or key(robot, topic)
        self.msg_type = msg_type
        self.handler = handler
        self.raw_handler = raw_handler
        self.validate = validate
        self.check_finite = check_finite
        self.stats = TopicStats(topic=topic, output=False, stale_after_s=stale_after_s)
        self.latest: M | None = None
        self._inbox = Inbox(queue, wakeup, self.stats, max_payload)
        self._sub = session.declare_subscriber(self.key, self._inbox.push)
        self._error_log_mono = 0.0
        self._oversized_seen = 0

    def age_s(self) -> float:
        return self.stats.age_s()

    def pending(self) -> int:
        """Samples received and not handled yet."""
        return len(self._inbox)

    def has_work(self) -> bool:
        """Whether :meth:`process` has anything to do: a sample, or an oversized one to report.
        Unlocked (the loop asks every input on every wake-up): a sample that comes after the
        answer sets the wake-up again."""
        return bool(self._inbox._q) or self.stats.oversized != self._oversized_seen

    def is_stale(self) -> bool:
        return self.stats.is_stale()

    def _complain(self, what: str) -> None:
        now = time.monotonic()
        if now - self._error_log_mono > 5.0:  # once per interval: a flood must not flood the log
            log.warning("%s: %s (decode errors %d, wrong type %d, invalid %d so far)", self.topic,
                        what, self.stats.decode_errors, self.stats.wrong_type, self.stats.invalid)
            self._error_log_mono = now

    def process(self, on_error: Callable[[Exception], None] | None = None) -> int:
        """Decode and dispatch pending samples on the calling (loop) thread; returns how many.

        ``on_error``: called with a handler's exception (inside its ``except`` block), and the
        next sample is handled; without it the exception propagates and the rest of the batch
        is lost (the runtime always passes one: each failure is counted)."""
        n = 0
        if self.stats.oversized != self._oversized_seen:
            self._oversized_seen = self.stats.oversized
            self._complain(f"dropped a {self._inbox.last_oversized}-byte payload over the "
                           f"{self.max_payload}-byte cap ({self.stats.oversized} so far)")
        for raw in self._inbox.drain():
            if self.raw_handler is not None:
                self.stats.count += 1
                self.stats.last_rx_mono = raw.rx_mono_ns * 1e-9
                self._dispatch(self.raw_handler, raw, on_error)
                n += 1
                continue
            assert self.msg_type is not None
            try:
                msg = decode(self.msg_type, raw.payload, raw.encoding)
            except DecodeError as exc:
                if type_name_of(raw.encoding) != self.msg_type.DESCRIPTOR.full_name:
                    self.stats.wrong_type += 1
                else:
                    self.stats.decode_errors += 1
                self._complain(str(exc))
                continue
            problem = nonfinite_field(msg) if self.check_finite else None
            if problem is None and self.validate is not None:
                problem = self.validate(msg)
            elif problem is not None:
                problem = f"non-finite value in {problem}"
            if problem is not None:
                self.stats.invalid += 1
                self._complain(f"rejected {self.msg_type.DESCRIPTOR.full_name}: {problem}")
                continue
            if self.newer_only is not None and not self._newer(raw, msg):
                continue
            self.stats.count += 1
            # receipt time: a sample that waited in the ring is that much older (fail closed:
            # a safety/state handled late counts as old as it is, SafetyGate)
            self.stats.last_rx_mono = raw.rx_mono_ns * 1e-9
            self.latest = msg
            if self.handler is not None:
                self._dispatch(self.handler, msg, on_error)
            n += 1
        return n

    @staticmethod
    def _dispatch(fn: Callable[[Any], None], arg: Any,
                  on_error: Callable[[Exception], None] | None) -> None:
        if on_error is None:
            fn(arg)
            return
        try:
            fn(arg)
        except Exception as exc:
            on_error(exc)

    def undeclare(self) -> None:
        self._sub.undeclare()

    def _newer(self, raw: RawSample, msg: M) -> bool:
        """The newer-only rule (:class:`NewerOnly`); False for a sample that must not reach the
        handler. A refused sample that ``safe`` says only makes things safer (a hold, an
        engaged e-stop) is delivered all the same: refusing it could only keep motion going."""
        assert self.newer_only is not None
        header = getattr(msg, "header", None)
        seq = int(header.seq) if header is not None else int(raw.seq or 0)
        stamp = int(header.stamp_ns) if header is not None else raw.rx_time_ns
        mono = time.monotonic()
        why, resync = self.newer_only.check(raw.publisher_id, seq, stamp, mono)
        if why is not None:
            if self.safe is not None and self.safe(msg):
                self.stats.not_newer_safe += 1
                return True
            self.stats.not_newer += 1
            self._complain(f"refused a {self.msg_type.DESCRIPTOR.full_name if self.msg_type else ''}"
                           f" that is not newer: {why} ({self.stats.not_newer} so far)")
            return False
        if resync:
            self.stats.newer_only_resyncs += 1
            log.info("%s: accepted after %.1f s of silence whatever its stamp (a restarted "
                     "publisher?)", self.topic, self.newer_only.resync_after_s)
        self.newer_only.accept(raw.publisher_id, seq, stamp, mono)
        return True
