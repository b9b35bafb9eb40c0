"""MCAP writer core: schemas embedded, times and sequences, rotation, drops, crash and disk full.

Files are read back with the `mcap` reader + mcap-protobuf-support (the public decoders, using
only the schemas the file embeds), never with our own reader alone.
"""

from __future__ import annotations

import os
import resource
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from schemas import force_pb2
from services.recorder.schema_registry import (
    SchemaRegistry,
    build_file_descriptor_set,
    read_stamp,
    stamp_path,
)
from services.recorder.synthetic import StreamItem, full_stream
from services.recorder.writer import (
    META_RECORDING,
    META_STATS,
    McapFileSink,
    Recorder,
    RecorderError,
    RotationPolicy,
)
from services.runtime.logfile import LogFile

ROOT = Path(__file__).resolve().parents[2]
RX_DELAY_NS = 123_456  # log_time = stamp + this in the tests (a fixed "transport delay")


def _offer_all(rec: Recorder, items: list[StreamItem], robot: str = "acm1") -> None:
    seqs: dict[str, int] = {}
    for it in items:
        seq = seqs.get(it.topic, 0) + 1
        seqs[it.topic] = seq
        rec.offer(f"tdacm/{robot}/{it.topic}", it.topic, it.msg.DESCRIPTOR.full_name,
                  it.msg.SerializeToString(), it.stamp_ns + RX_DELAY_NS, seq)


def _read_official(path: Path) -> list[tuple[str, int, int, int, object]]:
    out = []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert schema is not None and schema.encoding == "protobuf"
            out.append((channel.topic, message.log_time, message.publish_time, message.sequence,
                        decoded))
    return out


@pytest.fixture(scope="module")
def stream() -> list[StreamItem]:
    return list(full_stream(0.5, seed=3))


def test_round_trip_with_embedded_schemas_only(tmp_path: Path, stream: list[StreamItem]) -> None:
    path = tmp_path / "run.mcap"
    meta = {META_RECORDING: {"robot": "acm1", "git_revision": "abc123"},
            "tdacm.config": {"yaml": "robot: acm1\n"}}
    rec = Recorder(McapFileSink(path, metadata=meta))
    _offer_all(rec, stream)
    rec.close()
    got = _read_official(path)
    assert len(got) == len(stream)
    by_topic: dict[str, list] = {}
    for g in got:
        by_topic.setdefault(g[0], []).append(g)
    for topic in ("force/wrench", "arm/cmd", "mocap/pose", "camera/image"):
        want = [it for it in stream if it.topic == topic]
        have = by_topic[topic]
        assert len(have) == len(want)
        for i, (w, (_, log_time, publish_time, seq, decoded)) in enumerate(
                zip(want, have, strict=True)):
            assert log_time == w.stamp_ns + RX_DELAY_NS
            assert publish_time == w.stamp_ns  # header stamp / Foxglove timestamp
            assert seq == i + 1
            # decoded with classes built from the file's FileDescriptorSet: compare bytes
            assert decoded.SerializeToString() == w.msg.SerializeToString()
            assert type(decoded) is not type(w.msg)
    with open(path, "rb") as f:
        crc_checked = sum(1 for _ in make_reader(f, validate_crcs=True).iter_messages())
    assert crc_checked == len(stream)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
        names = {s.name for s in summary.schemas.values()}
        assert names == {"tdacm.v1.WrenchStamped", "tdacm.v1.ArmCommand",
                         "foxglove.FrameTransforms", "foxglove.CompressedImage"}
        md = {m.name: m.metadata for m in reader.iter_metadata()}
    assert md[META_RECORDING]["git_revision"] == "abc123"
    assert md["tdacm.config"]["yaml"] == "robot: acm1\n"
    assert md[META_STATS]["written"] == str(len(stream))
    assert md[META_STATS]["dropped"] == "0"
    # the rerun CLI (in the rerun-sdk wheel) accepts the file and maps Foxglove types
    rerun = Path(sys.executable).with_name("rerun")
    rrd = tmp_path / "run.rrd"
    r = subprocess.run([str(rerun), "mcap", "convert", str(path), "-o", str(rrd)],
                       capture_output=True, text=True, timeout=60,
                       env={**os.environ, "RERUN_ANALYTICS": "0"})
    assert r.returncode == 0, r.stderr
    assert rrd.stat().st_size > 0
    r = subprocess.run([str(rerun), "rrd", "verify", str(rrd)], capture_output=True, text=True,
                       timeout=60, env={**os.environ, "RERUN_ANALYTICS": "0"})
    assert r.returncode == 0, r.stderr + r.stdout


def test_descriptor_set_has_dependencies_first_once() -> None:
    fds = build_file_descriptor_set(force_pb2.WrenchStamped.DESCRIPTOR.file)
    names = [f.name for f in fds.file]
    assert names[-1] == force_pb2.WrenchStamped.DESCRIPTOR.file.name
    assert len(names) == len(set(names))
    for i, f in enumerate(fds.file):
        for dep in f.dependency:
            assert dep in names[:i], f"{f.name} needs {dep} before it"


INT64 = st.integers(min_value=-(2**63), max_value=2**63 - 1)


@settings(max_examples=200, deadline=None)
@given(stamp=INT64, seq=st.integers(0, 2**64 - 1), frame=st.text(max_size=20),
       fz=st.floats(allow_nan=False), status=st.integers(0, 2**32 - 1))
def test_wire_stamp_matches_protobuf_parse(stamp: int, seq: int, frame: str, fz: float,
                                           status: int) -> None:
    m = force_pb2.WrenchStamped()
    m.wrench.linear.z = fz  # serialised before or after the header: the reader must not care
    m.header.stamp_ns = stamp
    m.header.seq = seq
    m.header.frame_id = frame
    m.status = status
    sp = stamp_path(force_pb2.WrenchStamped.DESCRIPTOR)
    assert sp is not None
    parsed = force_pb2.WrenchStamped.FromString(m.SerializeToString())
    assert read_stamp(m.SerializeToString(), sp) == (parsed.header.stamp_ns, parsed.header.seq)


@settings(max_examples=100, deadline=None)
@given(seconds=st.integers(-(2**40), 2**40), nanos=st.integers(-999_999_999, 999_999_999))
def test_wire_stamp_foxglove_timestamp(seconds: int, nanos: int) -> None:
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

    m = FrameTransforms()
    t = m.transforms.add()
    t.child_frame_id = "uav"
    t.timestamp.seconds = seconds
    t.timestamp.nanos = nanos
    sp = stamp_path(FrameTransforms.DESCRIPTOR)
    assert sp is not None and sp.path == (1, 1)
    assert read_stamp(m.SerializeToString(), sp) == (seconds * 10**9 + nanos, -1)


def test_unknown_type_is_counted_not_written(tmp_path: Path) -> None:
    rec = Recorder(McapFileSink(tmp_path / "u.mcap", registry=SchemaRegistry()))
    rec.offer("tdacm/acm1/x", "x", "no.such.Type", b"\x08\x01", 10, 1)
    rec.close()
    assert rec.stats.unknown_type == 1 and rec.stats.written == 0


def test_queue_overflow_is_counted_exactly(tmp_path: Path, stream: list[StreamItem]) -> None:
    rec = Recorder(McapFileSink(tmp_path / "q.mcap"), max_queue=100, autostart=False)
    _offer_all(rec, stream[:250])
    rec.close()
    assert rec.stats.received == 250
    assert rec.stats.dropped == 150
    assert rec.stats.written == 100
    assert len(_read_official(tmp_path / "q.mcap")) == 100


def test_transport_gaps_and_late_counted(tmp_path: Path) -> None:
    m = force_pb2.WrenchStamped()
    rec = Recorder(McapFileSink(tmp_path / "g.mcap"))
    for seq in (1, 2, 5, 4, 6):  # 3 lost upstream, 4 arrives late
        rec.offer("tdacm/acm1/force/wrench", "force/wrench", "tdacm.v1.WrenchStamped",
                  m.SerializeToString(), seq, seq)
    rec.close()
    assert rec.stats.transport_gaps == 2  # 3 and 4 missing when 5 came
    assert rec.stats.late == 1


@pytest.mark.parametrize("policy", [RotationPolicy(max_bytes=200_000),
                                    RotationPolicy(max_duration_s=0.1)])
def test_rotation_keeps_every_message(tmp_path: Path, stream: list[StreamItem],
                                      policy: RotationPolicy) -> None:
    sink = McapFileSink(tmp_path / "rot.mcap", rotation=policy, chunk_size=64 * 1024)
    rec = Recorder(sink)
    _offer_all(rec, stream)
    rec.close()
    assert len(sink.files) >= 3
    assert [p.name for p in sink.files][:2] == ["rot_0000.mcap", "rot_0001.mcap"]
    total = 0
    for i, p in enumerate(sink.files):
        msgs = _read_official(p)
        total += len(msgs)
        with open(p, "rb") as f:
            md = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
        assert md[META_RECORDING]["file_index"] == str(i)
        if policy.max_duration_s is not None:
            span = msgs[-1][1] - msgs[0][1]
            assert span < policy.max_duration_s * 1e9
    assert total == len(stream)


def test_unwritable_path_is_a_clear_error(tmp_path: Path) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    with pytest.raises(RecorderError, match=r"cannot open recording file .*a_file/run\.mcap"):
        McapFileSink(blocker / "run.mcap")


# --- crash and disk-full: a real child process writing the full stream ------------------------

CHILD = textwrap.dedent("""
    import signal, sys
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)   # RLIMIT_FSIZE then gives EFBIG, not a kill
    from services.recorder.synthetic import full_stream
    from services.recorder.writer import McapFileSink, Recorder
    out, seconds, pace = sys.argv[1], float(sys.argv[2]), sys.argv[3] == "pace"
    err = []
    rec = Recorder(McapFileSink(out, chunk_size=32 * 1024), flush_period_s=0.05,
                   on_error=err.append)
    n = 0
    for it in full_stream(seconds):
        n += 1
        rec.offer("tdacm/acm1/" + it.topic, it.topic, it.msg.DESCRIPTOR.full_name,
                  it.msg.SerializeToString(), it.stamp_ns, n)
        if pace and n % 200 == 0:
            rec.sync()  # all offered so far written, chunk closed
            print(rec.stats.written, flush=True)
        if err:
            break
    try:
        rec.close()
    except Exception as e:
        print("RECORDER ERROR:", e, file=sys.stderr, flush=True)
        sys.exit(3)
""")


def _child(out: Path, seconds: float, pace: bool, preexec=None) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-c", CHILD, str(out), str(seconds), "pace" if pace else "fast"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=preexec)


def _readable_prefix(path: Path) -> int:
    lf = LogFile(path)
    n = sum(1 for _ in lf.messages())
    assert lf.truncated
    # every message up to the cut decodes with the embedded schemas
    for m in lf.messages():
        lf.decode(m)
    return n


def test_crash_loses_at_most_the_last_chunk(tmp_path: Path) -> None:
    out = tmp_path / "crash.mcap"
    p = _child(out, 5.0, pace=True)
    assert p.stdout is not None
    synced = 0
    for line in p.stdout:
        synced = int(line)
        if synced >= 2000:
            break
    p.send_signal(signal.SIGKILL)  # while it goes on writing: a chunk in progress is lost
    p.wait(10)
    n = _readable_prefix(out)
    assert n >= synced


def test_file_size_limit_is_a_clear_error_file_readable(tmp_path: Path) -> None:
    out = tmp_path / "efbig.mcap"
    limit = 600_000

    def lim() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    p = _child(out, 3.0, pace=False, preexec=lim)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 3, err
    assert "RECORDER ERROR" in err and str(out) in err and "EFBIG" in err
    assert out.stat().st_size <= limit
    assert _readable_prefix(out) > 100


def _can_mount_tmpfs() -> bool:
    if shutil.which("unshare") is None or os.geteuid() != 0:
        return False
    r = subprocess.run(["unshare", "-m", "--propagation", "private", "sh", "-c",
                        "mount -t tmpfs -o size=64k tmpfs /mnt"], capture_output=True)
    return r.returncode == 0


@pytest.mark.skipif(not _can_mount_tmpfs(), reason="needs root + unshare -m to mount a tmpfs; "
                    "the RLIMIT_FSIZE test covers the same path with EFBIG")
def test_disk_full_is_a_clear_error_file_readable(tmp_path: Path) -> None:
    mnt = tmp_path / "small"
    mnt.mkdir()
    keep = tmp_path / "kept.mcap"
    script = (f"mount -t tmpfs -o size=1m tmpfs {mnt} && "
              f"{sys.executable} -c \"$CHILD\" {mnt}/full.mcap 3 fast; rc=$?; "
              f"cp {mnt}/full.mcap {keep}; exit $rc")
    p = subprocess.run(["unshare", "-m", "--propagation", "private", "sh", "-c", script],
                       cwd=ROOT, capture_output=True, text=True, timeout=60,
                       env={**os.environ, "CHILD": CHILD})
    assert p.returncode == 3, p.stderr
    assert "ENOSPC" in p.stderr and "full.mcap" in p.stderr
    assert _readable_prefix(keep) > 100
