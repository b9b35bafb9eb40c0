"""Give the heap's free pages back to the OS (glibc ``malloc_trim``), or keep them between
frames (``mallopt``).

A service that absorbs bursts (the recorder's Zenoh FIFO and write queue while it is
descheduled) frees the memory afterwards, but glibc keeps the freed pages of its arenas
mapped: the RSS stays at the burst's high-water mark, and a soak cannot tell that from a
leak. ``malloc_trim(0)`` returns every whole free page of every arena (glibc >= 2.8). Elsewhere
(musl, macOS) there is nothing to call and this is a no-op.

The other way round, a service that allocates and frees image-sized buffers on every frame
(vision: a decoded 640x480 BGR frame, its grey image, four float32 gradient and blur images)
pays glibc's defaults on each of them: blocks above the mmap threshold are mapped and unmapped,
and a free top of the heap above the trim threshold is given back, so each frame faults its
buffers in again (1470 page faults and 13 ms CPU per frame against 0 and 6 ms, measured on the
vision pipeline). :func:`keep_freed_heap` raises both thresholds; the periodic ``malloc_trim``
still returns what is free. Every service that trims (``trim_period_s``) calls it at start:
a camera topic's subscriber and publisher allocate frame-sized buffers per frame too (the
receive copy, the decode, the encode): the 640x480 echo of ``benchmarks/bus_latency.py`` made
three ``brk`` calls and 485 page faults a round trip and spent 1.2-1.6 ms of system time on
them, more than the rest of the echo; kept, 10-35 faults and 0.1-0.2 ms.

It also makes one malloc arena (``ARENAS``), so that ``malloc_trim`` reaches every free page.
It trims only the bins of a thread's arena (glibc's per-thread heaps: what a Zenoh callback
allocates), and such a heap gives its top back only in ``free``, above the trim threshold:
with per-thread arenas and 2-8 MB kept, the burst relay of tests/runtime/test_runtime_memory.py
kept 3-7 MB after the trim, with one arena 0-0.1 MB. Small allocations still come from each
thread's cache without the arena's lock; the 64 B echo's CPU a round trip did not change
(205-256 against 214-327 us, loaded box).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
from collections.abc import Callable

log = logging.getLogger(__name__)


M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
M_ARENA_MAX = -8
"""glibc's ``mallopt`` parameters (malloc.h)."""
ARENAS = 1
"""malloc arenas of a process that keeps its freed heap (module doc)."""


def _load(symbol: str, argtypes: list[type]) -> Callable[..., int] | None:
    name = ctypes.util.find_library("c")
    if name is None:
        return None
    try:
        fn = getattr(ctypes.CDLL(name), symbol)
    except (OSError, AttributeError):
        return None
    fn.argtypes, fn.restype = argtypes, ctypes.c_int
    return fn  # type: ignore[no-any-return]


_malloc_trim = _load("malloc_trim", [ctypes.c_size_t])
_mallopt = _load("mallopt", [ctypes.c_int, ctypes.c_int])


def release_free_memory() -> bool:
    """Return the free heap pages to the OS; True if glibc released any."""
    if _malloc_trim is None:
        return False
    return bool(_malloc_trim(0))


def available() -> bool:
    """Whether this libc has malloc_trim."""
    return _malloc_trim is not None


def keep_freed_heap(mmap_threshold: int = 16 << 20, trim_threshold: int = 64 << 20,
                    arenas: int = ARENAS) -> bool:
    """Serve blocks below ``mmap_threshold`` bytes from the heap, keep up to ``trim_threshold``
    bytes of its free top mapped and use ``arenas`` malloc arenas (glibc ``mallopt``; module
    doc; the arenas hold for threads started after the call). True if all were taken; False
    where there is no ``mallopt`` (nothing changes there)."""
    if _mallopt is None:
        return False
    return all(_mallopt(param, value) == 1 for param, value in (
        (M_ARENA_MAX, arenas), (M_MMAP_THRESHOLD, mmap_threshold),
        (M_TRIM_THRESHOLD, trim_threshold)))
