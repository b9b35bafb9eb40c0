"""The recorder SIGKILLed in the middle of a run: the file reads back up to its last closed chunk.

A real recorder process (``fsync=true``, chunks closed at least every 0.25 s) records the full
1.4 MB/s stream (``tdacm run recorder.fullstream``) from a real router; the test kills it with
SIGKILL and reads the file with the ``mcap`` library's stream reader. Everything the recorder's
last health report called synced (messages in closed, fsynced chunks) must be in the file, in
order, with no hole; what was lost is printed (the chunk in progress: at most flush_period_s of
the stream, plus what was still queued). A process crash cannot show what fsync adds (closed
chunks are in the kernel either way); it shows that the file a crash leaves behind is readable
and that the synced count is a true lower bound.
"""

from __future__ import annotations

import signal
import time
from pathlib import Path

from mcap.exceptions import McapError
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader

from schemas import force_pb2, runtime_pb2
from services.runtime.logfile import LogFile
from tests.support.bus import Bus

TOPICS = ["force/wrench", "arm/cmd", "mocap/pose", "camera/image"]
FLUSH_S = 0.25


def _counter(h: runtime_pb2.Health, name: str) -> int:
    return int(h.counters[name]) if name in h.counters else 0


def test_sigkill_mid_run_leaves_everything_synced_readable(run_service, bus: Bus,
                                                          tmp_path: Path) -> None:
    out = tmp_path / "crash.mcap"
    rec = run_service("recorder", f"out={out}", "fsync=true", f"flush_period_s={FLUSH_S}",
                      f"topics={TOPICS}", "health_period_s=0.2")
    bus.wait_for("health/recorder", runtime_pb2.Health, timeout=30)
    wrenches = bus.subscribe("force/wrench", force_pb2.WrenchStamped)
    pub = run_service("recorder.fullstream")
    health = bus.subscribe("health/recorder", runtime_pb2.Health)
    deadline = time.monotonic() + 60
    last = None
    while time.monotonic() < deadline:
        last = health.get(timeout=10)
        if _counter(last, "synced") >= 5000 and _counter(last, "fsyncs") >= 4:
            break
    assert last is not None and _counter(last, "synced") >= 5000, last
    time.sleep(1.1)  # mid-chunk: a little over four flush periods later
    while not health.empty():
        last = health.get()
    synced = _counter(last, "synced")
    written = _counter(last, "written")
    rec.signal(signal.SIGKILL)
    t_kill_ns = time.time_ns()
    assert rec.wait(10) == -signal.SIGKILL
    time.sleep(0.3)
    bus_max_seq = 0
    while not wrenches.empty():
        m = wrenches.get()
        if m.header.stamp_ns <= t_kill_ns:
            bus_max_seq = max(bus_max_seq, m.header.seq)
    pub.stop()

    # the mcap library's stream reader, to the first record it cannot read
    n_msgs, n_chunks, end = 0, 0, "clean end"
    with open(out, "rb") as f:
        try:
            for r in StreamReader(f, record_size_limit=1 << 31).records:
                n_msgs += isinstance(r, Message)
        except (McapError, EOFError, ValueError) as e:
            end = type(e).__name__
    with open(out, "rb") as f:
        try:
            for r in StreamReader(f, record_size_limit=1 << 31, emit_chunks=True).records:
                n_chunks += isinstance(r, Chunk)
        except (McapError, EOFError, ValueError):
            pass
    assert end != "clean end"   # no summary, no footer: it was killed
    lf = LogFile(out)
    seqs: dict[str, list[int]] = {}
    last_log = 0
    for m in lf.messages():
        seqs.setdefault(m.topic, []).append(m.sequence)
        last_log = max(last_log, m.log_time)
    assert lf.truncated
    total = sum(len(v) for v in seqs.values())
    assert total == n_msgs
    assert total >= synced, (total, synced)
    for topic, s in seqs.items():  # in order, no hole inside: whole chunks or nothing
        assert s == list(range(s[0], s[0] + len(s))), topic
    lost_wrenches = bus_max_seq - max(seqs["force/wrench"])
    print(f"\nSIGKILL mid-run: {total} messages in {n_chunks} chunks readable (last health: "
          f"{synced} synced, {written} written); the file ends {(t_kill_ns - last_log) * 1e-6:.0f}"
          f" ms before the kill; {lost_wrenches} wrenches seen on the bus before the kill are "
          f"not in it (flush_period_s {FLUSH_S}); reader stopped on {end}")
    assert lost_wrenches >= 0
