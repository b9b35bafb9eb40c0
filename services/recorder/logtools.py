"""`tdacm log info` and `tdacm log export`: what a log holds, and one topic as CSV.

Both read only what the file embeds (schemas included), so they work on any tdacm MCAP file,
also one cut short by a crash or a full disk.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TextIO

from google.protobuf.descriptor import FieldDescriptor

from services.recorder.schema_registry import read_stamp, stamp_path
from services.runtime.logfile import LogFile

GAP_FACTOR = 3.0  # an inter-arrival gap longer than GAP_FACTOR x the median period is a gap


@dataclass
class TopicInfo:
    """Per-topic summary. Times in s; gaps as counts of missing sequence numbers."""

    topic: str
    type_name: str
    count: int = 0
    first_log_s: float = 0.0
    last_log_s: float = 0.0
    rate_hz: float = 0.0
    median_period_s: float = 0.0
    max_gap_s: float = 0.0
    time_gaps: int = 0
    transport_seq_missing: int = 0
    header_seq_missing: int = 0
    out_of_order: int = 0
    bytes: int = 0
    _times: list[int] = field(default_factory=list, repr=False)


@dataclass
class LogInfo:
    path: str
    truncated: bool
    messages: int
    duration_s: float
    start_ns: int
    end_ns: int
    topics: list[TopicInfo]
    metadata: dict[str, dict[str, str]]

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        for t in d["topics"]:
            t.pop("_times", None)
        return d


def _missing(seqs: list[int]) -> tuple[int, int]:
    """(missing numbers, out-of-order arrivals) in a sequence that should count up by one."""
    missing = 0
    ooo = 0
    last = None
    for s in seqs:
        if last is not None:
            if s <= last:
                ooo += 1
                continue
            missing += s - last - 1
        last = s
    return missing, ooo


def log_info(path: str | Path) -> LogInfo:
    """Topics, counts, rates and gaps of a log (one pass)."""
    lf = LogFile(path)
    topics: dict[str, TopicInfo] = {}
    tseq: dict[str, list[int]] = {}
    hseq: dict[str, list[int]] = {}
    stamps: dict[int, Any] = {}
    n = 0
    t0 = None
    t1 = None
    for m in lf.messages():
        n += 1
        ti = topics.get(m.topic)
        if ti is None:
            ti = topics[m.topic] = TopicInfo(m.topic, m.type_name)
            tseq[m.topic] = []
            hseq[m.topic] = []
        ti.count += 1
        ti.bytes += len(m.data)
        ti._times.append(m.log_time)
        tseq[m.topic].append(m.sequence)
        if m.channel_id not in stamps:
            cls = lf.message_class(m.topic)
            stamps[m.channel_id] = stamp_path(cls.DESCRIPTOR) if cls is not None else None
        sp = stamps[m.channel_id]
        if sp is not None and sp.seq_field:
            try:
                got = read_stamp(m.data, sp)
            except (ValueError, IndexError):
                got = None
            if got is not None:
                hseq[m.topic].append(got[1])
        t0 = m.log_time if t0 is None else min(t0, m.log_time)
        t1 = m.log_time if t1 is None else max(t1, m.log_time)
    for name, ti in topics.items():
        times = sorted(ti._times)
        ti.first_log_s = times[0] * 1e-9
        ti.last_log_s = times[-1] * 1e-9
        if len(times) > 1:
            periods = sorted(b - a for a, b in itertools.pairwise(times))
            med = periods[len(periods) // 2]
            ti.median_period_s = med * 1e-9
            ti.max_gap_s = periods[-1] * 1e-9
            ti.time_gaps = sum(1 for p in periods if med > 0 and p > GAP_FACTOR * med)
            span = (times[-1] - times[0]) * 1e-9
            ti.rate_hz = (len(times) - 1) / span if span > 0 else math.inf
        ti.transport_seq_missing, ti.out_of_order = _missing(tseq[name])
        if hseq[name]:
            ti.header_seq_missing, _ = _missing(hseq[name])
        ti._times = []
    start = t0 or 0
    end = t1 or 0
    return LogInfo(str(path), lf.truncated, n, (end - start) * 1e-9, start, end,
                   sorted(topics.values(), key=lambda t: t.topic), lf.metadata)


def format_info(info: LogInfo) -> str:
    """A table for humans."""
    lines = [f"{info.path}: {info.messages} messages, {info.duration_s:.3f} s"
             + (" (TRUNCATED: no summary, read to the last complete record)"
                if info.truncated else "")]
    hdr = (f"{'topic':<24} {'type':<28} {'count':>8} {'rate Hz':>9} {'max gap s':>10} "
           f"{'gaps':>5} {'seq miss':>8} {'hdr miss':>8}")
    lines += [hdr, "-" * len(hdr)]
    for t in info.topics:
        lines.append(f"{t.topic:<24} {t.type_name:<28} {t.count:>8} {t.rate_hz:>9.2f} "
                     f"{t.max_gap_s:>10.4f} {t.time_gaps:>5} {t.transport_seq_missing:>8} "
                     f"{t.header_seq_missing:>8}")
    for name, md in info.metadata.items():
        keys = ", ".join(f"{k}={v if len(v) < 60 else v[:57] + '...'}" for k, v in md.items())
        lines.append(f"[{name}] {keys}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------


def flatten(msg: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    """(column, value) pairs of a protobuf message: nested fields joined by '.', repeated
    fields indexed ``name[i]``, bytes as their length (``name.len``), enums by number."""
    for f in msg.DESCRIPTOR.fields:
        name = prefix + f.name
        value = getattr(msg, f.name)
        is_repeated = getattr(f, "is_repeated", None)
        repeated = is_repeated if is_repeated is not None else (
            f.label == FieldDescriptor.LABEL_REPEATED)
        if f.type == FieldDescriptor.TYPE_MESSAGE:
            if f.message_type.GetOptions().map_entry:
                for k in sorted(value):
                    yield f"{name}[{k}]", value[k]
            elif repeated:
                for i, sub in enumerate(value):
                    yield from flatten(sub, f"{name}[{i}].")
            else:
                yield from flatten(value, name + ".")
        elif repeated:
            for i, v in enumerate(value):
                yield f"{name}[{i}]", len(v) if isinstance(v, bytes) else v
        elif f.type == FieldDescriptor.TYPE_BYTES:
            yield name + ".len", len(value)
        else:
            yield name, value


def export_csv(path: str | Path, topic: str, out: TextIO) -> int:
    """Write every message of `topic` as one CSV row; returns the row count.

    Columns: log_time_ns, publish_time_ns, sequence, then the flattened fields in first-seen
    order (a repeated field that grows adds columns; shorter rows leave them empty).
    """
    lf = LogFile(path)
    rows: list[dict[str, Any]] = []
    columns: dict[str, None] = dict.fromkeys(("log_time_ns", "publish_time_ns", "sequence"))
    for m in lf.ordered(topics=[topic]):
        row: dict[str, Any] = {"log_time_ns": m.log_time, "publish_time_ns": m.publish_time,
                               "sequence": m.sequence}
        for k, v in flatten(lf.decode(m)):
            row[k] = v
            if k not in columns:
                columns[k] = None
        rows.append(row)
    if not rows:
        known = sorted({c.topic for c in lf.channels.values()})
        raise KeyError(f"topic {topic!r} has no messages in {path}; topics: {known}")
    w = csv.DictWriter(out, fieldnames=list(columns), extrasaction="raise")
    w.writeheader()
    for row in rows:
        w.writerow(row)
    return len(rows)


def info_json(path: str | Path) -> str:
    return json.dumps(log_info(path).as_dict(), indent=2, sort_keys=True)
