"""The recorder service on a real bus: a real router, a full-rate publisher process, a recorder
process. Every header sequence and every transport sequence must be in the file.

The sim service is another engineer's; until it runs a stack, the publisher is
``tdacm run recorder.fullstream`` (1 kHz wrench, 1 kHz arm commands, 100 Hz poses, 30 Hz 45 KB
JPEG), the same stream the benchmark uses.
"""

from __future__ import annotations

import os
from collections import defaultdict
from pathlib import Path

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from schemas import runtime_pb2
from tests.support.bus import Bus

RECORD_S = float(os.environ.get("TDACM_RECORD_TEST_S", "20"))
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
    assert stats["dropped"] == "0" and stats["dropped_receive"] == "0"
    assert stats["transport_gaps"] == "0" and stats["late"] == "0"
    assert stats["unknown_type"] == "0"


def test_unwritable_output_fails_with_a_clear_message(tmp_path: Path, run_service) -> None:
    blocker = tmp_path / "not_a_dir"
    blocker.write_text("")
    rec = run_service("recorder", f"out={blocker / 'x.mcap'}")
    assert rec.wait(20) == 1
    assert f"cannot open recording file {blocker / 'x.mcap'}" in rec.output()
