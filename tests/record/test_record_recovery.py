"""The recorder recovers what the transport dropped, from the publishers' caches.

The runtime's publishers drop rather than block (a slow reader must never stall the loop), so a
recorder that is descheduled long enough loses samples at the router. Each publisher keeps its
last samples (``zenoh.recovery_cache``) and the recorder's advanced subscribers fetch a gap from
there, holding the later samples back until it is filled.

Here the recorder process is frozen (SIGSTOP) for 1.5 s in a 1.4 MB/s stream (``tdacm run
recorder.fullstream`` with DROP congestion control), behind a router whose socket buffers are
small: far more than the link can hold. With recovery, the file holds every transport sequence of
every topic, in order. Without it (``recover=false``), the same freeze leaves gaps: the fault is
real.
"""

from __future__ import annotations

import itertools
import signal
import time
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path

import pytest
from mcap.reader import make_reader

from schemas import force_pb2, runtime_pb2
from tests.support.bus import Bus
from tests.support.procs import Proc, start_router, start_service

STREAM_S = 6.0
FREEZE_AT_S, FREEZE_S = 2.0, 1.5
RATES = {"force/wrench": 1000, "arm/cmd": 1000, "mocap/pose": 100, "camera/image": 30}


@pytest.fixture
def small_router(tmp_path: Path) -> Iterator[str]:
    """A router with 64 KiB TCP send buffers and one batch per link queue: a frozen reader
    overflows its link at once."""
    cfg = tmp_path / "router.json5"
    cfg.write_text("{ transport: { link: { tcp: { so_sndbuf: 65536 } } } }\n")
    proc, endpoint = start_router(None, f"zenoh.config_file={cfg}", "zenoh.tx_queue_batches=1")
    yield endpoint
    proc.stop()


def _record(tmp_path: Path, endpoint: str, recover: bool) -> tuple[dict[str, list[int]],
                                                                     dict[str, str]]:
    out = tmp_path / f"recover_{recover}.mcap"
    procs: list[Proc] = []
    bus = Bus(endpoint)
    try:
        rec = start_service("recorder", endpoint, f"out={out}", "flush_period_s=0.5",
                            f"topics={list(RATES)}", "so_rcvbuf_kib=64",
                            f"recover={str(recover).lower()}")
        procs.append(rec)
        bus.wait_for("health/recorder", runtime_pb2.Health, timeout=20)
        # 4 s of cache: the freeze and a slow machine's catch-up after it fit with room
        pub = start_service("recorder.fullstream", endpoint, f"duration_s={STREAM_S}",
                            "reliable=false", "zenoh.recovery_cache=4096")
        procs.append(pub)
        bus.wait_for("force/wrench", force_pb2.WrenchStamped, timeout=20)
        time.sleep(FREEZE_AT_S)
        rec.signal(signal.SIGSTOP)
        time.sleep(FREEZE_S)
        rec.signal(signal.SIGCONT)
        assert pub.wait(STREAM_S + 30) == 0, pub.output()
        time.sleep(2.0)  # the recovery queries and the last heartbeats are answered
        assert rec.stop(timeout_s=15) == 0, rec.output()
    finally:
        for p in procs:
            p.signal(signal.SIGCONT)
            p.stop()
        bus.close()
    seqs: dict[str, list[int]] = defaultdict(list)
    with open(out, "rb") as f:
        reader = make_reader(f)
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            seqs[channel.topic].append(message.sequence)  # in file (= arrival) order
        stats = {m.name: m.metadata for m in reader.iter_metadata()}["tdacm.recording_stats"]
    return seqs, stats


def test_a_frozen_recorder_recovers_every_sample_in_order(tmp_path: Path,
                                                          small_router: str) -> None:
    seqs, stats = _record(tmp_path, small_router, recover=True)
    for topic, rate in RATES.items():
        got = seqs[topic]
        assert len(got) >= 0.9 * STREAM_S * rate, (topic, len(got))
        # the subscription may miss the stream's first samples (it starts first, but a
        # publisher's first puts can precede the route); from there on: every one, in order
        assert got == list(range(got[0], got[0] + len(got))), (
            topic, [(a, b) for a, b in itertools.pairwise(got) if b != a + 1][:5])
    assert stats["transport_gaps"] == "0", stats
    assert stats["unrecovered"] == "0", stats
    assert stats["dropped"] == "0" and stats["late"] == "0", stats


def test_without_recovery_the_same_freeze_loses_samples(tmp_path: Path,
                                                        small_router: str) -> None:
    seqs, stats = _record(tmp_path, small_router, recover=False)
    lost = int(stats["transport_gaps"])
    assert lost > 100, stats
    missing = sum(max(s) - min(s) + 1 - len(s) for s in seqs.values())
    assert missing == lost, (missing, stats)
