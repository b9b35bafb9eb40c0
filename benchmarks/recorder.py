"""Recorder throughput on the full stream, against the raw mcap writer in the same run (JSON).

The full stream: 1 kHz wrench, 1 kHz arm commands, 100 Hz poses, 30 Hz 45 KB JPEG images
(2,130 msg/s, about 1.4 MB/s). Measured, all on pre-serialised bytes as they come off the bus:

- ``raw``: ``mcap.writer.Writer.add_message`` in a loop (zstd, same chunk size), the ceiling.
- ``our_chunked_writer_alone``: `services.recorder.fastmcap.ChunkedWriter` in the same loop.
- ``recorder``: ``Recorder.offer`` (the receive-path call) for every sample, then ``close()``
  (drain + finish): what the recorder sustains, queue, stamp reading and counters included.
- ``paced``: samples offered at `--multiple` x the live rate with the default-size queue;
  reports drops (goal: 0) and the deepest the queue got.

Goal (issue 7): recorder >= 20x the live rate with no loss, and >= 50% of the raw writer.

    python benchmarks/recorder.py [--seconds 10] [--multiple 20]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path
from typing import Any

from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer

from services.recorder.fastmcap import ChunkedWriter
from services.recorder.schema_registry import SchemaRegistry
from services.recorder.synthetic import full_stream
from services.recorder.writer import McapFileSink, Recorder

CHUNK = 256 * 1024


def build(seconds: float) -> list[tuple[str, str, str, bytes, int, int]]:
    out = []
    seqs: dict[str, int] = {}
    for it in full_stream(seconds, seed=1):
        s = seqs[it.topic] = seqs.get(it.topic, 0) + 1
        out.append((f"tdacm/acm1/{it.topic}", it.topic, it.msg.DESCRIPTOR.full_name,
                    it.msg.SerializeToString(), it.stamp_ns, s))
    return out


def bench_raw(items: list, path: Path, fast: bool = False) -> float:
    """The writer alone, no queue/thread/stamps: mcap's Writer, or ours (`fast`)."""
    reg = SchemaRegistry()
    t0 = time.perf_counter()
    with open(path, "wb") as f:
        w: Any = (ChunkedWriter(f, chunk_size=CHUNK) if fast
                  else Writer(f, chunk_size=CHUNK, compression=CompressionType.ZSTD))
        w.start()
        channels: dict[str, int] = {}
        for _key, topic, type_name, data, stamp, seq in items:
            ch = channels.get(topic)
            if ch is None:
                info = reg.lookup(type_name)
                assert info is not None
                sid = w.register_schema(type_name, SchemaEncoding.Protobuf,
                                        info.file_descriptor_set)
                ch = channels[topic] = w.register_channel(topic, MessageEncoding.Protobuf, sid)
            w.add_message(ch, log_time=stamp, data=data, publish_time=stamp, sequence=seq)
        w.finish()
    return time.perf_counter() - t0


def bench_recorder(items: list, path: Path) -> tuple[float, float, Recorder]:
    rec = Recorder(McapFileSink(path, chunk_size=CHUNK), max_queue=len(items) + 1,
                   max_queue_bytes=1 << 40)
    t0 = time.perf_counter()
    for key, topic, type_name, data, stamp, seq in items:
        rec.offer(key, topic, type_name, data, stamp, seq)
    t_offer = time.perf_counter() - t0
    rec.close()
    return time.perf_counter() - t0, t_offer, rec


def bench_paced(items: list, path: Path, rate_msgs_s: float) -> dict[str, float]:
    rec = Recorder(McapFileSink(path, chunk_size=CHUNK))
    t0 = time.perf_counter()
    batch = max(1, int(rate_msgs_s * 0.001))  # offer in 1 ms bursts, like a bus would
    for i in range(0, len(items), batch):
        due = t0 + i / rate_msgs_s
        while time.perf_counter() < due:
            time.sleep(0.0002)
        for key, topic, type_name, data, stamp, seq in items[i:i + batch]:
            rec.offer(key, topic, type_name, data, stamp, seq)
    t_offered = time.perf_counter() - t0
    rec.close()
    wall = time.perf_counter() - t0
    return {"offered_rate_msgs_s": len(items) / t_offered, "wall_s": wall,
            "dropped": rec.stats.dropped, "written": rec.stats.written,
            "max_queue_seen": rec.max_queue_seen, "queue_capacity": rec.max_queue}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="seconds of live data")
    ap.add_argument("--multiple", type=float, default=20.0, help="paced run: x live rate")
    ap.add_argument("--repeat", type=int, default=3, help="best of N for raw and recorder")
    a = ap.parse_args(argv)
    items = build(a.seconds)
    n = len(items)
    nbytes = sum(len(it[3]) for it in items)
    live_msgs_s = n / a.seconds
    live_mb_s = nbytes / a.seconds / 1e6
    with tempfile.TemporaryDirectory() as d:
        dp = Path(d)
        raw_s = min(bench_raw(items, dp / "raw.mcap") for _ in range(a.repeat))
        fast_s = min(bench_raw(items, dp / "fast.mcap", fast=True) for _ in range(a.repeat))
        runs = [bench_recorder(items, dp / "rec.mcap") for _ in range(a.repeat)]
        rec_s, offer_s, rec = min(runs, key=lambda r: r[0])
        file_mb = os.path.getsize(dp / "rec.mcap") / 1e6
        paced = bench_paced(items, dp / "paced.mcap", a.multiple * live_msgs_s)
    out = {
        "benchmark": "recorder",
        "python": platform.python_version(),
        "stream": {"seconds": a.seconds, "messages": n, "payload_mb": nbytes / 1e6,
                   "live_msgs_s": live_msgs_s, "live_mb_s": live_mb_s},
        "raw_writer": {"s": raw_s, "msgs_s": n / raw_s, "mb_s": nbytes / raw_s / 1e6},
        "our_chunked_writer_alone": {"s": fast_s, "msgs_s": n / fast_s,
                                     "mb_s": nbytes / fast_s / 1e6},
        "recorder": {"s": rec_s, "msgs_s": n / rec_s, "mb_s": nbytes / rec_s / 1e6,
                     "offer_us_per_msg": offer_s / n * 1e6, "dropped": rec.stats.dropped,
                     "written": rec.stats.written, "file_mb": file_mb},
        "paced": {"multiple_of_live": a.multiple, **paced},
        "ratios": {"recorder_vs_raw": raw_s / rec_s,
                   "recorder_vs_live": (n / rec_s) / live_msgs_s},
        "goal": {"recorder_vs_live_min": 20.0, "recorder_vs_raw_min": 0.5,
                 "met": bool(raw_s / rec_s >= 0.5 and (n / rec_s) / live_msgs_s >= 20.0
                             and paced["dropped"] == 0 and rec.stats.dropped == 0)},
    }
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
