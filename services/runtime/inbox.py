"""The Zenoh callback's side of an input: what it keeps of a sample (:class:`RawSample`), the
bounded queue it fills (:class:`Inbox`), the loop's wake-up (:class:`Wakeup`), and the counters
of a topic (:class:`TopicStats`). Re-exported by :mod:`services.runtime.bus`.
"""

from __future__ import annotations

import contextlib
import queue
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import NamedTuple

import zenoh

from services.runtime.bus_codec import ATTACHMENT


@dataclass
class TopicStats:
    """Counters of one input or output. Updated on the loop thread, read by health."""

    topic: str
    output: bool
    stale_after_s: float | None = None
    count: int = 0
    drops: int = 0
    superseded: int = 0
    decode_errors: int = 0
    wrong_type: int = 0
    seq_gaps: int = 0
    invalid: int = 0
    oversized: int = 0  # dropped before decoding: payload over the cap
    not_newer: int = 0  # newer-only input: refused, sequence or stamp not newer
    not_newer_safe: int = 0  # ... but delivered all the same: it only makes things safer
    newer_only_resyncs: int = 0  # newer-only input: accepted after a silence, whatever its stamp
    # monotonic s: an input's receipt (Zenoh callback) of its newest accepted sample; an
    # output's last put
    last_rx_mono: float | None = None
    _count_at_last_report: int = 0
    _last_report_mono: float = field(default_factory=time.monotonic)

    def age_s(self, now_mono: float | None = None) -> float:
        if self.last_rx_mono is None:
            return -1.0
        return (time.monotonic() if now_mono is None else now_mono) - self.last_rx_mono

    def is_stale(self, now_mono: float | None = None) -> bool:
        """True if a threshold is set and no sample came within it (or none came yet)."""
        if self.stale_after_s is None:
            return False
        age = self.age_s(now_mono)
        return age < 0 or age > self.stale_after_s

    def rate_since_report(self, now_mono: float) -> float:
        dt = now_mono - self._last_report_mono
        rate = (self.count - self._count_at_last_report) / dt if dt > 0 else 0.0
        self._count_at_last_report = self.count
        self._last_report_mono = now_mono
        return rate


class RawSample(NamedTuple):
    """What the Zenoh callback keeps of a sample: enough to decode, check and record it (a
    tuple: built in 0.5 us, a frozen dataclass in 1.6 us, on every sample)."""

    key: str
    payload: bytes
    encoding: str
    publisher_id: int | None
    seq: int | None
    rx_time_ns: int
    # when the Zenoh callback received it, this process's monotonic clock (ns): the age of an
    # input counts from here, not from when a (possibly lagging) loop handled it
    rx_mono_ns: int


def _raw(sample: zenoh.Sample) -> RawSample:
    att = sample.attachment
    pid = seq = None
    if att is not None:
        b = att.to_bytes()
        if len(b) == ATTACHMENT.size:
            pid, seq = ATTACHMENT.unpack(b)
    return RawSample(str(sample.key_expr), sample.payload.to_bytes(), str(sample.encoding),
                     pid, seq, time.time_ns(), time.monotonic_ns())


class Wakeup:
    """The loop's wake-up, ``threading.Event``'s ``set``/``is_set``/``clear``/``wait`` on one C
    queue: ``Event.set`` and ``wait`` run a ``Condition`` in Python (a new lock per wait), and
    a Zenoh callback sets it for every sample.

    ``set`` queues a token only when it is not set already; ``clear`` takes the tokens back.
    The loop clears before it drains its inputs, so a sample pushed before a ``set`` that saw
    the flag still up is drained in that same pass, and one pushed after the clear queues a
    token that ends the next ``wait`` at once."""

    def __init__(self) -> None:
        self._q: queue.SimpleQueue[None] = queue.SimpleQueue()
        self._set = False

    def set(self) -> None:
        if not self._set:
            self._set = True
            self._q.put(None)

    def is_set(self) -> bool:
        return self._set

    def clear(self) -> None:
        self._set = False
        while not self._q.empty():
            with contextlib.suppress(queue.Empty):
                self._q.get_nowait()

    def wait(self, timeout: float | None = None) -> bool:
        """True once set (at once if it is), False when ``timeout`` s passed first."""
        if self._set:
            return True
        try:
            self._q.get(timeout=timeout)
        except queue.Empty:
            return self._set
        return True


class Inbox:
    """Bounded queue filled by a Zenoh callback; the oldest sample is dropped when full."""

    def __init__(self, maxlen: int, wakeup: Wakeup | threading.Event | None, stats: TopicStats,
                 max_payload: int | None = None) -> None:
        if maxlen < 1:
            raise ValueError(f"queue must hold at least 1 sample, got {maxlen}")
        self._max_payload = max_payload
        self.last_oversized = 0  # size of the last oversized payload (for the log)
        self._q: deque[RawSample] = deque(maxlen=maxlen)
        self._lock = threading.Lock()
        self._wakeup = wakeup
        self._stats = stats
        self._last_seq: dict[int, int] = {}

    def _track_seq(self, raw: RawSample) -> None:
        """Count sequence numbers the bus lost, per publisher (ring drops are counted apart)."""
        if raw.publisher_id is None or raw.seq is None:
            return
        last = self._last_seq.get(raw.publisher_id)
        if last is not None and raw.seq > last + 1:
            self._stats.seq_gaps += raw.seq - last - 1
        if len(self._last_seq) > 64:  # bound memory against churn of publishers
            self._last_seq.clear()
        self._last_seq[raw.publisher_id] = raw.seq

    def push(self, sample: zenoh.Sample) -> None:  # Zenoh thread: no Zenoh calls, no blocking
        if self._max_payload is not None:
            n = len(sample.payload)  # no copy: the bytes are taken only below the cap
            if n > self._max_payload:
                self._stats.oversized += 1
                self.last_oversized = n
                if self._wakeup is not None:
                    self._wakeup.set()
                return
        raw = _raw(sample)
        with self._lock:
            self._track_seq(raw)
            if len(self._q) == self._q.maxlen:  # a newest-only input replaces by design
                if self._q.maxlen == 1:
                    self._stats.superseded += 1
                else:
                    self._stats.drops += 1
            self._q.append(raw)
        if self._wakeup is not None:
            self._wakeup.set()

    def __len__(self) -> int:
        with self._lock:
            return len(self._q)

    def drain(self) -> list[RawSample]:
        with self._lock:
            items = list(self._q)
            self._q.clear()
        return items
