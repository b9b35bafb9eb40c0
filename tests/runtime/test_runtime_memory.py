"""services.runtime.memory: freed heap pages go back to the OS (glibc), measured on the RSS."""

from __future__ import annotations

import subprocess
import sys

import pytest

from services.runtime import memory

PROBE = r"""
import psutil
from services.runtime.memory import release_free_memory
p = psutil.Process()
blocks = [bytes(1500) + i.to_bytes(4, "little") for i in range(60_000)]  # 90 MB of malloc chunks
keep = blocks[::64]  # a live block every 96 kB: the heap cannot shrink from its top
del blocks
before = p.memory_info().rss
released = release_free_memory()
after = p.memory_info().rss
print(before, after, released, len(keep))
"""


@pytest.mark.skipif(not memory.available(), reason="no malloc_trim in this libc")
def test_freed_blocks_go_back_to_the_os() -> None:
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                         check=True, timeout=60).stdout.split()
    before, after, released = int(out[0]), int(out[1]), out[2] == "True"
    assert released
    assert before - after > 50 * 2**20, (before, after)  # most of the 89 MB freed
