"""Our chunked MCAP writer against the reference writer (mcap.writer.Writer) on the same messages:
the summary (chunk indexes, statistics) and the indexed read agree."""

from __future__ import annotations

import io
import itertools

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from services.recorder.fastmcap import ChunkedWriter

CHUNK = 4096


def _write(w: object, n: int) -> None:
    w.start()  # type: ignore[attr-defined]
    sid = w.register_schema("s", "protobuf", b"")  # type: ignore[attr-defined]
    ch = [w.register_channel(f"t{i}", "protobuf", sid) for i in range(3)]  # type: ignore[attr-defined]
    for k in range(n):
        w.add_message(ch[k % 3], log_time=1000 + k, data=bytes([k % 251]) * (20 + k % 90),  # type: ignore[attr-defined]
                      publish_time=1000 + k, sequence=k)
    w.finish()  # type: ignore[attr-defined]


def test_summary_and_indexed_read_match_the_reference_writer() -> None:
    ours, ref = io.BytesIO(), io.BytesIO()
    _write(ChunkedWriter(ours, chunk_size=CHUNK), 3000)
    _write(Writer(ref, chunk_size=CHUNK, compression=CompressionType.ZSTD), 3000)
    s_ours = make_reader(io.BytesIO(ours.getvalue())).get_summary()
    s_ref = make_reader(io.BytesIO(ref.getvalue())).get_summary()
    assert s_ours is not None and s_ref is not None
    assert s_ours.statistics.chunk_count == len(s_ours.chunk_indexes)
    assert s_ours.statistics.message_count == s_ref.statistics.message_count == 3000
    # chunk boundaries differ by a message (we close a chunk once it is past the size) but the
    # indexes tile the log in order, as the reference's do
    assert abs(len(s_ours.chunk_indexes) - len(s_ref.chunk_indexes)) <= 1
    idx = sorted(s_ours.chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert idx[0].message_start_time == 1000 and idx[-1].message_end_time == 3999
    for a, b in itertools.pairwise(idx):
        assert a.message_end_time + 1 == b.message_start_time
        assert a.chunk_start_offset + a.chunk_length + a.message_index_length \
            == b.chunk_start_offset
        assert sorted(a.message_index_offsets) == sorted(c.id for c in s_ours.channels.values())
        assert a.compression == "zstd"
    # the reader seeks through our chunk indexes: every message, in order
    got = [(m.log_time, m.sequence, m.data) for _, _, m in
           make_reader(io.BytesIO(ours.getvalue())).iter_messages(log_time_order=True)]
    want = [(m.log_time, m.sequence, m.data) for _, _, m in
            make_reader(io.BytesIO(ref.getvalue())).iter_messages(log_time_order=True)]
    assert got == want
