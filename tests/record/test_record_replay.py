"""Replay onto a real bus: order (ties by sequence), filters, window, rate, clock, loop, replace.

The log is written by the recorder's own sink with chosen log times and sequences, so every
expectation is computed here from that table. Timing is only checked from below (a replay is
never early), which cannot flake.
"""

from __future__ import annotations

import itertools
import threading
import time
from pathlib import Path

import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

from schemas import arm_pb2, force_pb2, runtime_pb2, sim_pb2
from services.recorder.replay import shift_stamp
from services.recorder.writer import McapFileSink, Recorder
from services.runtime.bus import ATTACHMENT
from services.runtime.logfile import LogFile
from tests.support.bus import Bus

T0 = 5_000_000_000
N = 400  # wrench and command at 1 kHz over 0.4 s of log time
ROBOT_PREFIX = "tdacm/acm1/"


def _log(path: Path) -> list[tuple[int, int, str, int]]:
    """Write the test log; returns its (log_time, seq, topic, header_seq) table."""
    rec = Recorder(McapFileSink(path))
    table = []

    def put(topic: str, msg, log_time: int, seq: int) -> None:
        rec.offer(ROBOT_PREFIX + topic, topic, msg.DESCRIPTOR.full_name, msg.SerializeToString(),
                  log_time, seq)
        table.append((log_time, seq, topic, getattr(getattr(msg, "header", None), "seq", -1)))

    for i in range(N):
        t = T0 + i * 1_000_000
        w = force_pb2.WrenchStamped()
        w.header.stamp_ns, w.header.seq = t - 50_000, i + 1
        c = arm_pb2.ArmCommand(values=[float(i)])
        c.header.stamp_ns, c.header.seq = t - 10_000, i + 1
        put("arm/cmd", c, t, 2 * i + 2)      # same log time as the wrench: tie ...
        put("force/wrench", w, t, 2 * i + 1)  # ... broken by sequence: the wrench first
        if i % 10 == 0:
            f = FrameTransforms()
            tr = f.transforms.add(child_frame_id="uav")
            tr.timestamp.seconds, tr.timestamp.nanos = divmod(t, 1_000_000_000)
            tr.rotation.w = 1.0
            put("mocap/pose", f, t + 300_000, i // 10 + 1)
        if i % 100 == 0:
            put("health/sim", runtime_pb2.Health(service="sim"), t + 1, i // 100 + 1)
    rec.close()
    return table


@pytest.fixture(scope="module")
def log_file(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list]:
    path = tmp_path_factory.mktemp("replay") / "in.mcap"
    return path, _log(path)


class Tap:
    """Every sample under tdacm/acm1/** in arrival order: (key, payload, transport seq)."""

    def __init__(self, bus: Bus) -> None:
        self.items: list[tuple[str, bytes, int]] = []
        self._lock = threading.Lock()
        self._sub = bus.session.declare_subscriber("tdacm/acm1/**", self._on)

    def _on(self, sample) -> None:
        att = sample.attachment
        seq = ATTACHMENT.unpack(att.to_bytes())[1] if att is not None else -1
        with self._lock:
            self.items.append((str(sample.key_expr), sample.payload.to_bytes(), seq))

    def topics(self) -> list[str]:
        return [k[len(ROBOT_PREFIX):] for k, _, _ in self.items]


def _expected(table: list, keep) -> list[tuple[str, int]]:
    rows = sorted((r for r in table if keep(r)), key=lambda r: (r[0], r[1]))
    return [(r[2], r[0]) for r in rows]


def test_ordered_breaks_ties_by_sequence(log_file) -> None:
    path, table = log_file
    got = [(m.topic, m.log_time, m.sequence) for m in LogFile(path).ordered()]
    want = sorted(((r[2], r[0], r[1]) for r in table), key=lambda r: (r[1], r[2]))
    assert got == want
    assert got[0][0] == "force/wrench" and got[1][0] == "arm/cmd"


def test_replay_original_timing_order_and_filters(log_file, run_service, bus: Bus) -> None:
    path, table = log_file
    tap = Tap(bus)
    t0 = time.monotonic()
    p = run_service("recorder.replay", f"file={path}")
    assert p.wait(30) == 0, p.output()
    elapsed = time.monotonic() - t0
    time.sleep(0.3)
    assert "health/sim" not in tap.topics()  # recorded health/* is excluded by default
    got = [t for t in tap.topics() if not t.startswith("health/")]  # live health: ignore
    want = [t for t, _ in _expected(table, lambda r: not r[2].startswith("health/"))]
    assert got == want  # ties by sequence
    assert elapsed >= (N - 1) * 1e-3  # never early
    # payloads are the recorded bytes: header sequences are the original ones
    seqs = [force_pb2.WrenchStamped.FromString(b).header.seq for k, b, _ in tap.items
            if k.endswith("force/wrench")]
    assert seqs == list(range(1, N + 1))
    # each replayed topic has a fresh publisher: transport sequence 1..n
    arm = [s for k, _, s in tap.items if k.endswith("arm/cmd")]
    assert arm == list(range(1, N + 1))


def test_replay_window_include_clock_loop_fast(log_file, run_service, bus: Bus) -> None:
    path, table = log_file
    tap = Tap(bus)
    p = run_service("recorder.replay", f"file={path}", "as_fast_as_possible=true", "loop=true",
                    "max_loops=2", "start_s=0.1", "end_s=0.3", "include=['force/*', 'mocap/*']",
                    "clock=true", "clock_period_s=0.01")
    assert p.wait(30) == 0, p.output()
    time.sleep(0.3)
    lo, hi = T0 + 100_000_000, T0 + 300_000_000
    want = [t for t, _ in _expected(
        table, lambda r: lo <= r[0] <= hi and r[2] in ("force/wrench", "mocap/pose"))]
    got = [t for t in tap.topics() if t in ("force/wrench", "mocap/pose")]
    assert got == want + want  # two passes of the window, nothing else
    assert "arm/cmd" not in tap.topics()
    clocks = [sim_pb2.Clock.FromString(b).header.stamp_ns for k, b, _ in tap.items
              if k.endswith("/clock")]
    assert clocks[0] == lo
    assert all(b > a for a, b in itertools.pairwise(clocks))  # monotonic over loops
    first_pass = [c for c in clocks if c <= hi]
    assert all(b - a >= 10_000_000 for a, b in itertools.pairwise(first_pass))


def test_replace_replays_only_named_topic_and_warns_on_live(log_file, run_service,
                                                           bus: Bus) -> None:
    path, _ = log_file
    tap = Tap(bus)
    stop = threading.Event()

    def live() -> None:  # a live wrench publisher that the replay should have replaced
        m = force_pb2.WrenchStamped()
        m.header.frame_id = "live"
        while not stop.is_set():
            bus.publish("force/wrench", m)
            time.sleep(0.02)

    th = threading.Thread(target=live, daemon=True)
    th.start()
    t0 = time.monotonic()
    p = run_service("recorder.replay", f"file={path}", "replace=['force/wrench']", "rate=4")
    assert p.wait(30) == 0, p.output()
    stop.set()
    th.join()
    assert time.monotonic() - t0 >= (N - 1) * 1e-3 / 4
    assert "also has a live publisher" in p.output()
    topics = set(tap.topics())
    assert "arm/cmd" not in topics and "mocap/pose" not in topics
    replayed = [m for m in (force_pb2.WrenchStamped.FromString(b) for k, b, _ in tap.items
                            if k.endswith("force/wrench")) if m.header.frame_id != "live"]
    assert [m.header.seq for m in replayed] == list(range(1, N + 1))


def test_shift_stamp_all_kinds() -> None:
    w = force_pb2.WrenchStamped()
    w.header.stamp_ns = 10
    shift_stamp(w, 5)
    assert w.header.stamp_ns == 15
    f = FrameTransforms()
    for _ in range(2):
        t = f.transforms.add()
        t.timestamp.seconds, t.timestamp.nanos = 1, 999_999_999
    shift_stamp(f, 2)
    assert [(t.timestamp.seconds, t.timestamp.nanos) for t in f.transforms] == [(2, 1)] * 2
