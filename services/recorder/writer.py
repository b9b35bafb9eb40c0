"""MCAP writer core of the recorder: protobuf channels, embedded schemas, rotation, off-path writes.

Two layers:

- `McapFileSink` (services/recorder/sink.py, one thread): the MCAP file(s), their schemas,
  channels, chunks, rotation, metadata and counters (`RecorderStats`, described there); a write
  error truncates the file to its last complete record and raises `RecorderError`.
- `Recorder` (here): a bounded queue plus a writer thread around the sink. `offer()` is what a
  subscriber callback calls: it takes a lock for a few counter updates, appends, and returns;
  it never blocks on I/O. A full queue drops the sample and counts it. A chunk is closed at
  least every `flush_period_s`, so a process crash loses at most the chunk in progress.

The sink's names are re-exported here, where the recorder service, the tests and the
benchmarks import them from.
"""

from __future__ import annotations

import errno
import logging
import threading
import time
from collections import deque
from collections.abc import Callable

from services.recorder.sink import (
    LIBRARY,
    META_CONFIG,
    META_RECORDING,
    META_STATS,
    PROFILE,
    McapFileSink,
    RecorderError,
    RecorderStats,
    RotationPolicy,
)

__all__ = ["LIBRARY", "META_CONFIG", "META_RECORDING", "META_STATS", "PROFILE", "McapFileSink",
           "Recorder", "RecorderError", "RecorderStats", "RotationPolicy"]

log = logging.getLogger(__name__)


class Recorder:
    """Bounded queue + writer thread around `McapFileSink`; `offer()` never blocks on I/O.

    `max_queue`: samples; `max_queue_bytes`: payload bytes held in the queue (bounded memory).
    `flush_period_s`: wall seconds between forced chunk closes (bounds crash loss in time).
    `on_error`: called once from the writer thread with the RecorderError that stopped it.
    """

    def __init__(
        self,
        sink: McapFileSink,
        max_queue: int = 200_000,
        max_queue_bytes: int = 256 * 1024 * 1024,
        flush_period_s: float = 1.0,
        idle_sleep_s: float = 0.002,
        on_error: Callable[[RecorderError], None] | None = None,
        autostart: bool = True,
    ) -> None:
        self.sink = sink
        self.stats = sink.stats
        self.max_queue = max_queue
        self.max_queue_bytes = max_queue_bytes
        self.flush_period_s = flush_period_s
        self.idle_sleep_s = idle_sleep_s
        self.on_error = on_error
        self._q: deque[tuple[str, str, str, bytes, int, int, int]] = deque()
        self._meta: deque[tuple[str, dict[str, str]]] = deque()
        self._lock = threading.Lock()
        self._qbytes = 0
        self._stop = threading.Event()
        self._sync_req = threading.Event()
        self._synced = threading.Event()
        self.error: RecorderError | None = None
        self.max_queue_seen = 0
        self._thread = threading.Thread(target=self._run, name="mcap-writer", daemon=True)
        if autostart:
            self._thread.start()

    def start(self) -> None:
        """Start the writer thread (only needed with autostart=False)."""
        if self._thread.ident is None:
            self._thread.start()

    def offer(self, key_expr: str, topic: str, type_name: str, data: bytes, log_time: int,
              seq: int, source: int = 0) -> bool:
        """Queue one sample (called on the receive path). False = dropped (counted)."""
        n = len(data)
        with self._lock:
            st = self.stats
            st.received += 1
            q = self._q
            if (self.error is not None or len(q) >= self.max_queue
                    or self._qbytes + n > self.max_queue_bytes):
                st.dropped += 1
                return False
            self._qbytes += n
            q.append((key_expr, topic, type_name, data, log_time, seq, source))
            if len(q) > self.max_queue_seen:
                self.max_queue_seen = len(q)
        return True

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Queue an MCAP metadata record (any thread); the writer thread writes it next."""
        self._meta.append((name, dict(data)))

    @property
    def queued(self) -> int:
        return len(self._q)

    def _run(self) -> None:
        q = self._q
        write = self.sink.write
        next_flush = time.monotonic() + self.flush_period_s
        try:
            while True:
                while self._meta:
                    self.sink.add_metadata(*self._meta.popleft())
                if not q:
                    if self._stop.is_set():
                        break
                    now = time.monotonic()
                    if self._sync_req.is_set():
                        self._sync_req.clear()
                        self.sink.flush()
                        next_flush = now + self.flush_period_s
                        self._synced.set()
                        continue
                    if now >= next_flush:
                        self.sink.flush()
                        next_flush = now + self.flush_period_s
                    time.sleep(self.idle_sleep_s)
                    continue
                freed = 0
                for _ in range(len(q)):
                    item = q.popleft()
                    freed += len(item[3])
                    write(*item)
                    if freed > 4 * 1024 * 1024:
                        break
                with self._lock:
                    self._qbytes -= freed
                now = time.monotonic()
                if now >= next_flush:
                    self.sink.flush()
                    next_flush = now + self.flush_period_s
            self.sink.close()
        except RecorderError as e:
            log.error("%s", e)
            with self._lock:
                self.error = e
                self.stats.dropped += len(q)
                q.clear()
                self._qbytes = 0
            if self.on_error is not None:
                self.on_error(e)

    def sync(self, timeout_s: float = 10.0) -> bool:
        """Wait until everything offered so far is written and its chunk closed (in the OS).

        Returns False on timeout or when the writer has stopped on an error.
        """
        self._synced.clear()
        self._sync_req.set()
        ok = self._synced.wait(timeout_s)
        return ok and self.error is None

    def close(self, timeout_s: float = 30.0) -> None:
        """Drain the queue, finish the file, stop the thread. Raises the writer's error if any."""
        self._stop.set()
        self.start()
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            raise RecorderError(errno.ETIMEDOUT,
                                f"writer thread did not drain {len(self._q)} samples in "
                                f"{timeout_s} s ({self.sink.current_path})")
        if self.error is not None:
            raise self.error
