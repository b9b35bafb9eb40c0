"""MCAP file layer of the recorder: protobuf channels, embedded schemas, rotation, crash-safe writes.

`McapFileSink` (one thread): opens the file(s), registers one schema (FileDescriptorSet of the
type's file and its dependencies) and one channel per (topic, type), writes each message with
``log_time`` = receive time, ``publish_time`` = header stamp (Foxglove types: ``timestamp``)
and ``sequence`` = the publisher's transport sequence; zstd chunks; rotation by size or
duration; metadata (``tdacm.recording`` at the start of each file, ``tdacm.recording_stats``
at the end). Bytes go straight to the OS after every chunk (no user-space buffer), and a chunk
is closed at least every `flush_period_s` (by `services.recorder.writer.Recorder`), so a process
crash loses at most the chunk in progress. With `fsync`, every closed chunk (by size or by time)
is also fsynced, and the new file's directory entry once: a power loss then loses at most the
chunk in progress too. `chunked` / `synced` count the messages in closed chunks / in fsynced
ones. On a write error (disk full, file size limit) the file is truncated back to its last
complete record, so it stays readable as an MCAP file without summary, and `RecorderError`
names it.

Counters (`RecorderStats`): received, written, dropped (queue full or after an error),
unknown_type (no generated module defines the type: the sample cannot carry a schema and is not
written), late (transport sequence not above the last one seen on that key: reordered or
duplicated upstream), transport_gaps (sequence numbers skipped upstream, i.e. lost before the
recorder, what the file lacks), unrecovered (of those, the ones a caching publisher was asked
for and no longer held: set by the service), no_stamp (type without a stamp, or stamp absent:
publish_time = log_time), bad_payload (bytes that are not protobuf: written anyway, publish_time = log_time).
"""

from __future__ import annotations

import errno
import json
import logging
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

from mcap.well_known import MessageEncoding, SchemaEncoding

from services.recorder.fastmcap import ChunkedWriter as Writer
from services.recorder.schema_registry import SchemaRegistry, stamp_reader
from tdacm.errors import TdacmError

log = logging.getLogger(__name__)

PROFILE = ""  # MCAP profile: none (protobuf channels need no profile)
LIBRARY = "tdacm-recorder/0.1 (mcap-python)"
META_RECORDING = "tdacm.recording"
META_STATS = "tdacm.recording_stats"
META_CONFIG = "tdacm.config"


class RecorderError(TdacmError, OSError):
    """The recording cannot go on: unwritable path, disk full, file size limit."""


@dataclass(frozen=True)
class RotationPolicy:
    """Start a new file once the current one reaches `max_bytes` or spans `max_duration_s` of
    log time. None disables that limit; both None = one file."""

    max_bytes: int | None = None
    max_duration_s: float | None = None

    @property
    def enabled(self) -> bool:
        return self.max_bytes is not None or self.max_duration_s is not None


@dataclass
class RecorderStats:
    """Cumulative counters of one recording (all files). See the module docstring."""

    received: int = 0
    written: int = 0
    dropped: int = 0
    unknown_type: int = 0
    late: int = 0
    transport_gaps: int = 0
    unrecovered: int = 0
    no_stamp: int = 0
    bad_payload: int = 0
    bytes_payload: int = 0
    chunked: int = 0  # messages in closed chunks: in the OS, they survive a process crash
    synced: int = 0  # ... and fsynced (fsync on): they survive a power loss
    fsyncs: int = 0
    files: int = 0
    per_topic: dict[str, int] = field(default_factory=dict)

    def as_metadata(self) -> dict[str, str]:
        d = asdict(self)
        per_topic = d.pop("per_topic")
        out = {k: str(v) for k, v in d.items()}
        out["per_topic"] = json.dumps(per_topic, sort_keys=True)
        return out


class _RawFile:
    """Unbuffered file for mcap.Writer: every write reaches the OS; tracks the offset.

    mcap.Writer wraps `RawIOBase` instances in a BufferedWriter, so this is a plain object.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._pos = 0
        self.good = 0  # offset after the last write that fully succeeded

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data)
        total = len(view)
        done = 0
        while done < total:
            n = os.write(self._fd, view[done:])  # raises OSError (ENOSPC, EFBIG, EIO)
            if n == 0:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            done += n
            self._pos += n
        self.good = self._pos
        return total

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        pass

    def fsync(self) -> None:
        os.fsync(self._fd)

    def truncate_to_good(self) -> None:
        """Cut a half-written record off the end (ftruncate needs no free space)."""
        try:
            os.ftruncate(self._fd, self.good)
        except OSError as e:
            log.error("cannot truncate %s to %d bytes: %s", self.path, self.good, e)

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


def _segment_path(out: Path, index: int, rotating: bool) -> Path:
    if not rotating:
        return out
    return out.with_name(f"{out.stem}_{index:04d}{out.suffix or '.mcap'}")


class McapFileSink:
    """Writes raw protobuf samples into MCAP file(s). Not thread-safe: one writer thread.

    `out`: the file (with rotation: ``<stem>_0000.mcap``, ``<stem>_0001.mcap``, ...).
    `metadata`: MCAP metadata records (name -> str map) written at the start of every file.
    `chunk_size`: bytes of uncompressed messages per chunk (bounds crash loss).
    """

    def __init__(
        self,
        out: Path | str,
        registry: SchemaRegistry | None = None,
        metadata: dict[str, dict[str, str]] | None = None,
        chunk_size: int = 256 * 1024,
        compression: str = "zstd",
        rotation: RotationPolicy = RotationPolicy(),
        stats: RecorderStats | None = None,
        fsync: bool = False,
    ) -> None:
        self.out = Path(out)
        self.registry = registry or SchemaRegistry()
        self.metadata = dict(metadata or {})
        self.chunk_size = chunk_size
        self.compression = compression
        self.rotation = rotation
        self.stats = stats if stats is not None else RecorderStats()
        self.fsync = fsync
        self.files: list[Path] = []
        self._file: _RawFile | None = None
        self._writer: Writer | None = None
        self._schemas: dict[str, int] = {}
        self._channels: dict[tuple[str, str], tuple[int, Callable[[bytes], int | None]]] = {}
        self._last_seq: dict[tuple[str, int], int] = {}
        self._first_log_time: int | None = None
        self._failed: RecorderError | None = None
        self._unknown_logged: set[str] = set()
        self._rotating = rotation.enabled
        self._chunked_before = 0  # messages in closed chunks of earlier files (rotation)
        self._chunks_seen = 0
        self._open(0)

    # -- files ---------------------------------------------------------------------------------
    def _open(self, index: int) -> None:
        path = _segment_path(self.out, index, self.rotation.enabled)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._file = _RawFile(path)
        except OSError as e:
            raise RecorderError(
                e.errno, f"cannot open recording file {path}: {e.strerror or e}"
            ) from e
        if self.fsync:  # the file's directory entry, so that a power loss keeps the file
            self._fsync_dir(path.parent)
        self.files.append(path)
        self.stats.files += 1
        self._writer = Writer(self._file, chunk_size=self.chunk_size,
                              compression=self.compression)
        self._schemas.clear()
        self._channels.clear()
        self._chunks_seen = 0
        self._first_log_time = None
        self._guard(lambda w: w.start(profile=PROFILE, library=LIBRARY))
        rec = dict(self.metadata.get(META_RECORDING, {}))
        rec["file_index"] = str(index)
        if index > 0:
            rec["previous_file"] = self.files[-2].name
        for name, data in self.metadata.items():
            self._guard(lambda w, n=name, d=data: w.add_metadata(
                n, rec if n == META_RECORDING else d))
        if META_RECORDING not in self.metadata:
            self._guard(lambda w: w.add_metadata(META_RECORDING, rec))
        log.info("recording to %s", path)

    @staticmethod
    def _fsync_dir(directory: Path) -> None:
        try:
            fd = os.open(directory, os.O_RDONLY)
        except OSError as e:
            raise RecorderError(e.errno, f"cannot open {directory} to fsync it: {e.strerror}"
                                ) from e
        try:
            os.fsync(fd)
        except OSError as e:
            log.warning("fsync of directory %s failed: %s", directory, e)
        finally:
            os.close(fd)

    def _chunk_closed(self) -> None:
        """After a chunk was written: fsync it (policy) and update `chunked` / `synced`."""
        w = self._writer
        assert w is not None and self._file is not None  # invariant, not input
        if w.chunk_count == self._chunks_seen:
            return
        self._chunks_seen = w.chunk_count
        self.stats.chunked = self._chunked_before + w.message_count
        if self.fsync:
            try:
                self._file.fsync()
            except OSError as e:
                raise self._fail(e) from e
            self.stats.fsyncs += 1
            self.stats.synced = self.stats.chunked

    def _guard(self, op: Callable[[Writer], object]) -> None:
        """Run a writer operation; an OSError becomes RecorderError, the file kept readable."""
        if self._failed is not None:
            raise self._failed
        assert self._writer is not None  # invariant, not input
        try:
            op(self._writer)
        except OSError as e:
            raise self._fail(e) from e

    def _fail(self, e: OSError) -> RecorderError:
        assert self._file is not None
        self._file.truncate_to_good()
        self._file.close()
        name = errno.errorcode.get(e.errno or 0, "EIO")
        self._failed = RecorderError(
            e.errno,
            f"writing {self._file.path} failed: {e.strerror or e} ({name}); the file is kept "
            f"readable up to its last complete chunk ({self._file.good} bytes, no summary; "
            f"`tdacm log info` reads it)",
        )
        return self._failed

    @property
    def failed(self) -> RecorderError | None:
        return self._failed

    @property
    def current_path(self) -> Path:
        return self.files[-1]

    def _channel(self, topic: str, type_name: str, key_expr: str
                 ) -> tuple[int, Callable[[bytes], int | None]] | None:
        ch = self._channels.get((topic, type_name))
        if ch is not None:
            return ch
        info = self.registry.lookup(type_name)
        if info is None:
            return None
        schema_id = self._schemas.get(type_name)
        holder: list[int] = []
        if schema_id is None:
            self._guard(lambda w: holder.append(w.register_schema(
                name=type_name, encoding=SchemaEncoding.Protobuf, data=info.file_descriptor_set)))
            schema_id = holder.pop()
            self._schemas[type_name] = schema_id
        self._guard(lambda w: holder.append(w.register_channel(
            topic=topic, message_encoding=MessageEncoding.Protobuf, schema_id=schema_id,
            metadata={"key_expr": key_expr})))
        ch = (holder.pop(), stamp_reader(info.stamp))
        self._channels[(topic, type_name)] = ch
        return ch

    # -- messages ------------------------------------------------------------------------------
    def write(self, key_expr: str, topic: str, type_name: str, data: bytes, log_time: int,
              seq: int, source: int = 0) -> bool:
        """Write one sample; False if its type is unknown (counted). Raises RecorderError.

        `seq`: the publisher's transport sequence; `source`: the publisher id (gaps and late
        arrivals are counted per (key, publisher)).
        """
        st = self.stats
        if self._rotating:
            if self._first_log_time is None:
                self._first_log_time = log_time
            elif self._should_rotate(log_time):
                self.rotate()
                self._first_log_time = log_time
        ch = self._channels.get((topic, type_name)) or self._channel(topic, type_name, key_expr)
        if ch is None:
            if type_name not in self._unknown_logged:
                self._unknown_logged.add(type_name)
                log.warning("%s: type %r has no generated module here; not recorded (counted "
                            "as unknown_type)", topic, type_name)
            st.unknown_type += 1
            return False
        channel_id, read = ch
        try:
            stamp = read(data)
        except (ValueError, IndexError):
            st.bad_payload += 1
            stamp = None
        if stamp is None:
            st.no_stamp += 1
            stamp = log_time
        stream = (key_expr, source)
        last = self._last_seq.get(stream)
        if last is not None:
            if seq <= last:
                st.late += 1
            elif seq > last + 1:
                st.transport_gaps += seq - last - 1
        if last is None or seq > last:
            self._last_seq[stream] = seq
        if self._failed is not None:
            raise self._failed
        try:
            self._writer.add_message(  # type: ignore[union-attr]
                channel_id=channel_id, log_time=log_time, data=data,
                publish_time=stamp, sequence=seq & 0xFFFFFFFF)
        except OSError as e:
            raise self._fail(e) from e
        if self._writer.chunk_count != self._chunks_seen:  # type: ignore[union-attr]
            self._chunk_closed()  # the message closed a full chunk
        st.written += 1
        st.bytes_payload += len(data)
        st.per_topic[topic] = st.per_topic.get(topic, 0) + 1
        return True

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Write a metadata record now, and at the start of every later file (rotation)."""
        self._guard(lambda w: w.add_metadata(name, data))
        if name != META_RECORDING:
            self.metadata[name] = dict(data)

    def _should_rotate(self, log_time: int) -> bool:
        r = self.rotation
        if not r.enabled:
            return False
        if r.max_duration_s is not None and self._first_log_time is not None and (
                log_time - self._first_log_time) >= r.max_duration_s * 1e9:
            return True
        return r.max_bytes is not None and self._file is not None and (
            self._file.tell() >= r.max_bytes)

    def flush(self) -> None:
        """Close the chunk in progress; everything written so far is then in the OS."""
        self._guard(lambda w: w.flush())
        self._chunk_closed()

    def _finish_current(self) -> None:
        self._guard(lambda w: w.add_metadata(META_STATS, self.stats.as_metadata()))
        self._guard(lambda w: w.finish())
        assert self._file is not None and self._writer is not None
        if self.fsync:
            self._file.fsync()
            self.stats.fsyncs += 1
        self._chunked_before += self._writer.message_count
        self.stats.chunked = self._chunked_before
        if self.fsync:
            self.stats.synced = self._chunked_before
        self._file.close()

    def rotate(self) -> None:
        """Finish the current file (summary + stats) and open the next segment."""
        self._finish_current()
        self._open(len(self.files))

    def close(self) -> None:
        """Finish the current file. After a failure this only releases the descriptor."""
        if self._failed is not None:
            return
        self._finish_current()
