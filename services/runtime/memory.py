"""Give the heap's free pages back to the OS (glibc ``malloc_trim``).

A service that absorbs bursts (the recorder's Zenoh FIFO and write queue while it is
descheduled) frees the memory afterwards, but glibc keeps the freed pages of its arenas
mapped: the RSS stays at the burst's high-water mark, and a soak cannot tell that from a
leak. ``malloc_trim(0)`` returns every whole free page of every arena (glibc >= 2.8). Elsewhere
(musl, macOS) there is nothing to call and this is a no-op.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
from collections.abc import Callable

log = logging.getLogger(__name__)


def _load() -> Callable[[int], int] | None:
    name = ctypes.util.find_library("c")
    if name is None:
        return None
    try:
        fn = ctypes.CDLL(name).malloc_trim
    except (OSError, AttributeError):
        return None
    fn.argtypes, fn.restype = [ctypes.c_size_t], ctypes.c_int
    return fn  # type: ignore[no-any-return]


_malloc_trim = _load()


def release_free_memory() -> bool:
    """Return the free heap pages to the OS; True if glibc released any."""
    if _malloc_trim is None:
        return False
    return bool(_malloc_trim(0))


def available() -> bool:
    """Whether this libc has malloc_trim."""
    return _malloc_trim is not None
