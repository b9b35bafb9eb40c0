"""Reading tdacm MCAP logs, complete or cut short (crash, disk full), with embedded schemas only.

`LogFile` streams the records in file order, so a file without summary or footer is read up to
its last complete record (`truncated` tells). Decoding uses only the FileDescriptorSet stored in
the file's schema records (mcap-protobuf-support's decoder), never our generated modules, so a
log stays readable after the schemas change.
"""

from __future__ import annotations

import heapq
import logging
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap_protobuf.decoder import DecoderFactory

from tdacm.errors import DecodeError

log = logging.getLogger(__name__)

REORDER_WINDOW_NS = 2_000_000_000


@dataclass(frozen=True)
class LogMessage:
    """One message of a log. Times in ns; `sequence` = the publisher's transport sequence."""

    topic: str
    type_name: str
    key_expr: str
    log_time: int
    publish_time: int
    sequence: int
    channel_id: int
    data: bytes


class LogFile:
    """A tdacm MCAP file. Iterate `messages()` (file order) or `ordered()` (by time)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"no such log file: {self.path}")
        self.truncated = False
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self._decoders = DecoderFactory()

    def _records(self) -> Iterator[Any]:
        with open(self.path, "rb") as f:
            reader = StreamReader(f, record_size_limit=1 << 31)
            try:
                yield from reader.records
            except (McapError, EOFError, struct.error, ValueError) as e:
                # EndOfFile, a cut record, or a chunk whose CRC/length does not add up
                self.truncated = True
                log.info("%s ends early (%s): read up to the last complete record",
                         self.path, type(e).__name__)

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[LogMessage]:
        """Messages in file order, optionally only on `topics`."""
        want = set(topics) if topics is not None else None
        for r in self._records():
            if isinstance(r, Message):
                ch = self.channels.get(r.channel_id)
                if ch is None:
                    raise DecodeError(f"{self.path}: message on undeclared channel {r.channel_id}")
                if want is not None and ch.topic not in want:
                    continue
                sc = self.schemas.get(ch.schema_id)
                yield LogMessage(ch.topic, sc.name if sc else "", ch.metadata.get("key_expr", ""),
                                 r.log_time, r.publish_time, r.sequence, r.channel_id, r.data)
            elif isinstance(r, Channel):
                self.channels[r.id] = r
            elif isinstance(r, Schema):
                self.schemas[r.id] = r
            elif isinstance(r, Metadata):
                self.metadata[r.name] = dict(r.metadata)

    def ordered(self, topics: Iterable[str] | None = None,
                window_ns: int = REORDER_WINDOW_NS) -> Iterator[LogMessage]:
        """Messages by (log_time, sequence, channel): ties in time broken by sequence.

        A heap holds `window_ns` of log time, so memory stays bounded on long logs; the writer
        appends in receive order, so disorder in a file is far below the window.
        """
        heap: list[tuple[int, int, int, int, LogMessage]] = []
        for n, m in enumerate(self.messages(topics)):
            heapq.heappush(heap, (m.log_time, m.sequence, m.channel_id, n, m))
            while heap and heap[0][0] < m.log_time - window_ns:
                yield heapq.heappop(heap)[-1]
        while heap:
            yield heapq.heappop(heap)[-1]

    def read_metadata(self) -> dict[str, dict[str, str]]:
        """All metadata records (a full pass over the file)."""
        for _ in self.messages(topics=()):
            pass
        return self.metadata

    def decode(self, m: LogMessage) -> Any:
        """The protobuf message of `m`, built from the schema embedded in this file."""
        ch = self.channels[m.channel_id]
        decoder = self._decoders.decoder_for(ch.message_encoding, self.schemas.get(ch.schema_id))
        if decoder is None:
            raise DecodeError(f"{self.path}: channel {ch.topic} has no protobuf schema")
        return decoder(m.data)

    def message_class(self, topic: str) -> Any:
        """The protobuf class of `topic` built from its embedded schema (None if absent)."""
        for ch in self.channels.values():
            if ch.topic == topic:
                sc = self.schemas.get(ch.schema_id)
                if sc is None:
                    return None
                dec = self._decoders.decoder_for(ch.message_encoding, sc)
                return None if dec is None else type(dec(b""))
        return None
