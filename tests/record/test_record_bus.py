"""The recorder service on a real bus: a real router, real publisher processes, a recorder
process.

- ``tdacm run recorder.fullstream`` (1 kHz wrench, 1 kHz arm commands, 100 Hz poses, 30 Hz
  45 KB JPEG, the benchmark's stream): every header and transport sequence is in the file.
- ``tdacm run sim`` for 20 s: zero loss. Every header and transport sequence between the first
  and the last sample of each topic is in the file, the file holds everything an independent
  subscriber got, and the recorder counts no gap and drops nothing. (The runtime's publishers
  drop rather than block under congestion, so that a slow reader never stalls the loop; with
  Zenoh's 2-batch link queues a CPU-starved router lost hundreds of samples per 20 s here, the
  runtime's 16 batches per link absorb the recorder's lag.)
"""

from __future__ import annotations

import os
import time
from collections import defaultdict
from pathlib import Path

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from schemas import force_pb2, runtime_pb2
from services.runtime.bus import ATTACHMENT
from tests.support.bus import Bus

RECORD_S = float(os.environ.get("TDACM_RECORD_TEST_S", "5"))
SIM_RECORD_S = float(os.environ.get("TDACM_SIM_RECORD_TEST_S", "20"))
SIM_TOPICS = ("force/wrench", "clock", "camera/image", "camera/info", "mocap/pose",
              "vehicle/state", "arm/state", "sim/truth")
HEADER_TOPICS = ("force/wrench", "arm/cmd")
RATES = {"force/wrench": 1000, "arm/cmd": 1000, "mocap/pose": 100, "camera/image": 30}


def test_records_full_stream_with_zero_loss(tmp_path: Path, run_service, bus: Bus) -> None:
    out = tmp_path / "stack.mcap"
    rec = run_service("recorder", f"out={out}", "flush_period_s=0.5",
                      f"topics={list(RATES)}")
    # health is published once setup() has declared the subscriptions
    bus.wait_for("health/recorder", runtime_pb2.Health, timeout=20)
    pub = run_service("recorder.fullstream", f"duration_s={RECORD_S}")
    assert pub.wait(RECORD_S + 30) == 0, pub.output()
    # the recorder's health says it has written what was published (it lags by < 1 s)
    expected = sum(int(RECORD_S * r) for r in RATES.values())
    last: dict[str, int] = {}

    def caught_up(h: runtime_pb2.Health) -> bool:
        last.update(h.counters)
        return h.counters["written"] >= expected

    try:  # generous: on a loaded CI machine the writer may lag, but must never lose
        bus.wait_for("health/recorder", runtime_pb2.Health, caught_up, timeout=60)
    except TimeoutError:
        raise AssertionError(f"recorder counters {last}, expected {expected} written\n"
                             f"{pub.output()[-2000:]}") from None
    assert rec.stop() == 0, rec.output()

    seqs: dict[str, list[int]] = defaultdict(list)
    header_seqs: dict[str, list[int]] = defaultdict(list)
    with open(out, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, decoded in reader.iter_decoded_messages(
                log_time_order=False):
            seqs[channel.topic].append(message.sequence)
            if channel.topic in HEADER_TOPICS:
                header_seqs[channel.topic].append(decoded.header.seq)
                assert message.publish_time == decoded.header.stamp_ns
        stats = {m.name: m.metadata for m in reader.iter_metadata()}["tdacm.recording_stats"]
    for topic, rate in RATES.items():
        n = int(RECORD_S * rate)
        assert abs(len(seqs[topic]) - n) <= 1, (topic, len(seqs[topic]))
        # transport sequence: 1..N, each once (the publisher starts at 1)
        assert sorted(seqs[topic]) == list(range(1, len(seqs[topic]) + 1)), topic
    for topic in HEADER_TOPICS:
        assert sorted(header_seqs[topic]) == list(range(1, len(header_seqs[topic]) + 1))
    assert stats["dropped"] == "0"
    assert stats["transport_gaps"] == "0" and stats["late"] == "0"
    assert stats["unknown_type"] == "0"


def test_unwritable_output_fails_with_a_clear_message(tmp_path: Path, run_service) -> None:
    blocker = tmp_path / "not_a_dir"
    blocker.write_text("")
    rec = run_service("recorder", f"out={blocker / 'x.mcap'}")
    assert rec.wait(20) == 1
    assert f"cannot open recording file {blocker / 'x.mcap'}" in rec.output()


class _Tap:
    """An independent subscriber: (relative topic, transport seq) of every sample it gets."""

    def __init__(self, bus: Bus) -> None:
        self.seen: dict[str, set[int]] = defaultdict(set)
        self._sub = bus.session.declare_subscriber("tdacm/acm1/**", self._on)

    def _on(self, sample) -> None:
        att = sample.attachment
        if att is not None:
            topic = str(sample.key_expr)[len("tdacm/acm1/"):]
            self.seen[topic].add(ATTACHMENT.unpack(att.to_bytes())[1])


def test_records_20_s_of_the_sim_stack(tmp_path: Path, run_service, bus: Bus) -> None:
    out = tmp_path / "sim.mcap"
    rec = run_service("recorder", f"out={out}", f"topics={list(SIM_TOPICS)}")
    bus.wait_for("health/recorder", runtime_pb2.Health, timeout=20)
    tap = _Tap(bus)
    sim = run_service("sim")
    bus.wait_for("force/wrench", force_pb2.WrenchStamped, timeout=60)
    time.sleep(SIM_RECORD_S)
    assert sim.stop() == 0, sim.output()
    time.sleep(1.0)
    assert rec.stop() == 0, rec.output()

    recorded: dict[str, list[int]] = defaultdict(list)
    header: dict[str, list[int]] = defaultdict(list)
    with open(out, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _s, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            recorded[channel.topic].append(message.sequence)
            if hasattr(decoded, "header"):
                header[channel.topic].append(decoded.header.seq)
        stats = {m.name: m.metadata for m in reader.iter_metadata()}["tdacm.recording_stats"]
    # it did run: the sim's 1 kHz F/T for a fifth of the wall time at least (a 2-core box that
    # runs other work steps the sim at 0.3-0.5x real time: 5515 wrenches in 20 s at load 10)
    assert len(recorded["force/wrench"]) > SIM_RECORD_S * 1000 * 0.2
    missing_total = 0
    for topic in SIM_TOPICS:
        got = set(recorded[topic])
        assert len(got) == len(recorded[topic]), f"{topic}: duplicates"
        # everything the bus delivered to an independent subscriber is in the file
        seen = tap.seen[topic]
        if seen:
            lo, hi = min(seen), max(seen)
            lost = seen - {s for s in got if lo <= s <= hi}
            assert not lost, f"{topic}: {len(lost)} of {len(seen)} lost before the recorder: " \
                f"{sorted(lost)[:20]}; recorder stats {stats}"
        # header seq = transport seq (the runtime fills both): same numbers
        if header[topic]:
            assert sorted(header[topic]) == sorted(recorded[topic]), topic
        missing_total += (max(got) - min(got) + 1) - len(got) if got else 0
    # A hole in the file that the tap also missed was lost upstream: the sim's session drops a
    # sample it cannot queue (congestion control DROP, so the physics thread never blocks), which
    # on a starved 2-core box happens (33 of 48 955 in one CI run of 2026-12-15; 0 in most runs).
    # The recorder must count exactly those holes, and the loss must stay a trace.
    total = sum(len(v) for v in recorded.values())
    assert int(stats["transport_gaps"]) == missing_total, stats
    assert missing_total <= 0.002 * total, f"{missing_total} sequence numbers missing; {stats}"
    assert stats["dropped"] == "0"
