"""services.runtime.memory: freed heap pages go back to the OS (glibc), measured on the RSS, in
process and in a real service that absorbed a burst."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from schemas import force_pb2, runtime_pb2
from services.runtime import memory
from tests.support.bus import Bus
from tests.support.procs import REPO, Proc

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


def _private(proc: psutil.Process) -> int:
    """Bytes of the process's own memory (RssAnon): its RSS without file pages and without the
    Zenoh shared-memory pages of other publishers that it has mapped (RssShmem)."""
    m = proc.memory_info()
    return int(m.rss - m.shared)


def _peak_rss(pid: int) -> int:
    """Bytes: the process's RSS high-water mark (VmHWM)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024
    raise AssertionError(f"no VmHWM for pid {pid}")


def _burst(trim: bool, zenoh_router: str, bus: Bus, tmp_path: Path) -> tuple[float, int, float]:
    """One freeze-and-burst run of the relay service: (the rise of its own memory 3 s after the
    burst, MB; the samples it took; the rise of its RSS high-water mark during the burst, MB)."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    cfg = tmp_path / "zenoh.json5"  # a receive buffer that holds the whole burst for it
    cfg.write_text("{ transport: { link: { tcp: { so_rcvbuf: 16777216 } } } }\n")
    relay = Proc([sys.executable, str(REPO / "tests" / "runtime" / "relay_service.py"),
                  "--set", f"zenoh.connect=['{zenoh_router}']", "--set", "health_period_s=0.5",
                  "--set", f"trim_period_s={0.5 if trim else 0}",
                  "--set", f"zenoh.config_file={cfg}",
                  "--set", "zenoh.recovery_cache=0"])  # it relays what it gets: keep none
    try:
        bus.wait_for("health/relay", runtime_pb2.Health, timeout=20)
        proc = psutil.Process(relay.pid)
        big = force_pb2.WrenchStamped()
        big.header.frame_id = "x" * 50_000
        for _ in range(50):  # warm the allocator up on messages of this size
            bus.publish("test/in", big)
            time.sleep(0.005)
        time.sleep(2.0)
        level, hwm = _private(proc), _peak_rss(relay.pid)
        before = _taken(bus)
        relay.signal(signal.SIGSTOP)
        for _ in range(600):  # 200 per second for 3 s: the kernel holds 16 MB of them for it
            bus.publish("test/in", big)
            time.sleep(0.005)
        relay.signal(signal.SIGCONT)
        time.sleep(3.0)  # the backlog is handled, and trimmed at a later tick
        step_mb = (_private(proc) - level) / 2**20
        peak_mb = (_peak_rss(relay.pid) - hwm) / 2**20
        burst = _taken(bus) - before
    finally:
        relay.signal(signal.SIGCONT)
        assert relay.stop() == 0, relay.output()
    return step_mb, burst, peak_mb


@pytest.mark.skipif(not memory.available(), reason="no malloc_trim in this libc")
@pytest.mark.parametrize("trim", [True, False], ids=["trimmed", "untrimmed"])
def test_a_service_returns_the_pages_of_a_burst_it_absorbed(trim: bool, zenoh_router: str,
                                                             bus: Bus, tmp_path: Path) -> None:
    """A real service, frozen (SIGSTOP) while 30 MB are sent to it, then let go: its own memory
    comes back to its level when the runtime trims its heap (``trim_period_s``), and without the
    trim it keeps the burst's high-water mark.

    The untrimmed run is the control, and it cannot always show the fault: glibc gives the
    top of the heap back by itself when the freed chunks there pass its trim threshold, which
    depends on the order the backlog was handled in (seen on this box: +19 MB high-water, 2.4
    MB kept). So it is repeated up to three times and skipped, with its numbers, when no run
    kept the burst; ``test_freed_blocks_go_back_to_the_os`` is the deterministic case (a
    fragmented heap that only malloc_trim returns)."""
    seen = []
    for attempt in range(1 if trim else 3):
        step_mb, burst, peak_mb = _burst(trim, zenoh_router, bus, tmp_path / str(attempt))
        assert burst >= 200, burst  # 10 MB or more reached it after the freeze
        if trim:
            assert step_mb < 4.0, (step_mb, burst, peak_mb)
            return
        if step_mb > 4.0:  # the fault is real: without the trim the burst stayed
            return
        seen.append(f"kept {step_mb:.1f} MB of a +{peak_mb:.1f} MB high-water")
    pytest.skip("untrimmed control: glibc returned the burst by itself in every run "
                f"({'; '.join(seen)})")


def _taken(bus: Bus) -> int:
    """Samples of test/in that the relay took off the bus so far (handled or ring-dropped), from
    its newest health report."""
    h = bus.wait_for("health/relay", runtime_pb2.Health, timeout=10)  # one sent after the call
    return sum(int(s.count + s.drops + s.superseded) for s in h.topics if s.topic == "test/in")


FRAMES_PROBE = r"""
import resource, sys
import numpy as np
import psutil
from services.runtime import memory
if sys.argv[1] == "keep":
    assert memory.keep_freed_heap()
def frame():  # what a vision frame allocates and frees: BGR, float32 copies, a grey image
    bgr = np.full((480, 640, 3), 7, np.uint8)
    f = bgr.astype(np.float32)
    g = (0.5 * f[..., 1] + 0.25 * (f[..., 0] + f[..., 2])).astype(np.uint8)
    return int(g[0, 0])
for _ in range(5):
    frame()
f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(40):
    frame()
faults = (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0) / 40
rss = psutil.Process().memory_info().rss
released = memory.release_free_memory()
print(faults, rss - psutil.Process().memory_info().rss, released)
"""


@pytest.mark.skipif(not memory.available(), reason="no malloc_trim/mallopt in this libc")
def test_kept_heap_serves_frame_buffers_without_page_faults() -> None:
    """glibc's defaults map and unmap (or trim) each frame-sized buffer, so every frame faults
    its pages in again; after keep_freed_heap the same frames fault none, and malloc_trim
    still gives the kept pages back."""
    def run(mode: str) -> tuple[float, int, bool]:
        out = subprocess.run([sys.executable, "-c", FRAMES_PROBE, mode], capture_output=True,
                             text=True, check=True, timeout=60).stdout.split()
        return float(out[0]), int(out[1]), out[2] == "True"

    default_faults = run("default")[0]
    kept_faults, given_back, released = run("keep")
    assert default_faults > 500, default_faults       # 1.2 MB float32 + 0.9 MB: ~500 pages
    assert kept_faults < 5, kept_faults
    assert released and given_back > 4 * 2**20, given_back   # the kept ~5 MB of frame buffers
