"""`tdacm log info` and `tdacm log export` on a log whose contents are known exactly."""

from __future__ import annotations

import csv
import io
import json
import subprocess
import sys
from pathlib import Path

import pytest

from schemas import arm_pb2, force_pb2
from services.recorder.logtools import export_csv, log_info
from services.recorder.writer import McapFileSink, Recorder

ROOT = Path(__file__).resolve().parents[2]
T0 = 2_000_000_000
MISSING_HEADER = {100, 101, 102}  # header seqs never published (a gap in the source)
LOST_TRANSPORT = {500}  # transport seqs lost between publisher and recorder


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("logtools") / "k.mcap"
    rec = Recorder(McapFileSink(path))
    seq = 0
    for i in range(1, 1001):  # 1 kHz wrench, header seq i
        if i in MISSING_HEADER:
            continue
        seq += 1
        if seq in LOST_TRANSPORT:
            continue
        w = force_pb2.WrenchStamped()
        w.header.stamp_ns, w.header.seq, w.header.frame_id = T0 + i * 1_000_000, i, "ft"
        w.wrench.linear.z = -0.001 * i
        rec.offer("tdacm/acm1/force/wrench", "force/wrench", "tdacm.v1.WrenchStamped",
                  w.SerializeToString(), T0 + i * 1_000_000 + 7, seq)
    for i in range(1, 11):  # 10 Hz commands with a growing values list
        c = arm_pb2.ArmCommand(mode=arm_pb2.ArmCommand.STRAIN_RATE,
                               values=[0.5 * k for k in range(i % 3 + 1)])
        c.header.stamp_ns, c.header.seq = T0 + i * 100_000_000, i
        rec.offer("tdacm/acm1/arm/cmd", "arm/cmd", "tdacm.v1.ArmCommand", c.SerializeToString(),
                  T0 + i * 100_000_000, i)
    rec.close()
    return path


def test_info_counts_rates_gaps(log: Path) -> None:
    info = log_info(log)
    t = {x.topic: x for x in info.topics}
    w = t["force/wrench"]
    assert w.count == 1000 - len(MISSING_HEADER) - len(LOST_TRANSPORT)
    assert w.header_seq_missing == len(MISSING_HEADER) + len(LOST_TRANSPORT)
    assert w.transport_seq_missing == len(LOST_TRANSPORT)
    assert w.median_period_s == pytest.approx(1e-3)
    assert w.max_gap_s == pytest.approx(4e-3)  # 99 -> 103
    assert w.time_gaps == 1  # the 4 ms one (> 3 x median); 499 -> 501 is 2 ms
    assert w.rate_hz == pytest.approx((w.count - 1) / 0.999, rel=1e-9)
    assert t["arm/cmd"].count == 10 and t["arm/cmd"].rate_hz == pytest.approx(10.0)
    assert not info.truncated
    assert info.metadata["tdacm.recording_stats"]["written"] == str(w.count + 10)


def test_info_cli_json(log: Path) -> None:
    r = subprocess.run([sys.executable, "-m", "services.cli.main", "log", "info", str(log),
                        "--json"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert {x["topic"] for x in d["topics"]} == {"force/wrench", "arm/cmd"}


def test_export_csv_values(log: Path, tmp_path: Path) -> None:
    buf = io.StringIO()
    n = export_csv(log, "force/wrench", buf)
    rows = list(csv.DictReader(io.StringIO(buf.getvalue())))
    assert n == len(rows) == 996
    first = rows[0]
    assert int(first["publish_time_ns"]) == T0 + 1_000_000
    assert int(first["log_time_ns"]) == T0 + 1_000_000 + 7
    assert first["header.frame_id"] == "ft"
    assert float(first["wrench.linear.z"]) == -0.001  # full precision round trip
    out = tmp_path / "cmd.csv"
    r = subprocess.run([sys.executable, "-m", "services.cli.main", "log", "export", str(log),
                        "--topic", "arm/cmd", "--csv", "-o", str(out)], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    cmd = list(csv.DictReader(out.open()))
    assert len(cmd) == 10
    assert "values[2]" in cmd[0]  # columns from the longest row
    assert cmd[0]["values[1]"] == "0.5" and cmd[0]["values[2]"] == ""  # i=1: 2 values
    assert cmd[0]["mode"] == "1"


def test_export_unknown_topic_lists_topics(log: Path) -> None:
    with pytest.raises(KeyError, match="force/wrench"):
        export_csv(log, "nope", io.StringIO())
