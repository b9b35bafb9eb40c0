"""Protobuf type lookup for the recorder: full type name -> descriptor, embedded schema, stamp.

The bus carries every sample with the encoding ``application/protobuf;<full type name>``. The
recorder never decodes the payload; it needs, per type, (1) the FileDescriptorSet to embed in the
MCAP schema record (the message's file and all its transitive dependencies, dependencies first)
and (2) where the message keeps its time stamp, so that ``publish_time`` can be read straight
from the wire bytes. Types come from the project's ``schemas`` package and from
``foxglove_schemas_protobuf``; both are imported on first use so that every generated file is in
the default descriptor pool.

Stamp rules, checked in this order on the message descriptor:

1. a field of type ``tdacm.v1.Header`` -> its ``stamp_ns`` (int64 ns);
2. a field of type ``google.protobuf.Timestamp`` (Foxglove's ``timestamp``) -> seconds*1e9+nanos;
3. the first message-typed field (repeated or not) whose type satisfies rule 1 or 2, e.g.
   ``foxglove.FrameTransforms.transforms[0].timestamp``.
"""

from __future__ import annotations

import importlib
import logging
import pkgutil
from collections.abc import Callable
from dataclasses import dataclass

from google.protobuf import descriptor_pool
from google.protobuf.descriptor import Descriptor, FieldDescriptor

from schemas.descriptors import build_file_descriptor_set

log = logging.getLogger(__name__)

HEADER_TYPE = "tdacm.v1.Header"
TIMESTAMP_TYPE = "google.protobuf.Timestamp"
PROTOBUF_ENCODING_PREFIX = "application/protobuf;"

STAMP_NONE = 0
STAMP_HEADER = 1
STAMP_TIMESTAMP = 2


@dataclass(frozen=True)
class StampPath:
    """Where a message keeps its stamp on the wire.

    `path`: field numbers from the top-level message down to the Header/Timestamp sub-message.
    `kind`: STAMP_HEADER (read `stamp_ns`, and `seq`) or STAMP_TIMESTAMP (seconds, nanos).
    `stamp_field`, `seq_field`: field numbers inside that sub-message (seq_field 0 = none).
    """

    path: tuple[int, ...]
    kind: int
    stamp_field: int
    nanos_field: int
    seq_field: int


@dataclass(frozen=True)
class TypeInfo:
    """Everything the writer needs about one protobuf message type."""

    full_name: str
    descriptor: Descriptor
    file_descriptor_set: bytes
    stamp: StampPath | None


def _direct_stamp(desc: Descriptor) -> StampPath | None:
    for f in desc.fields:
        if f.type != FieldDescriptor.TYPE_MESSAGE:
            continue
        sub = f.message_type
        if sub.full_name == HEADER_TYPE:
            stamp = sub.fields_by_name.get("stamp_ns")
            if stamp is None:
                return None
            seq = sub.fields_by_name.get("seq")
            return StampPath((f.number,), STAMP_HEADER, stamp.number, 0,
                             seq.number if seq is not None else 0)
    for f in desc.fields:
        if f.type == FieldDescriptor.TYPE_MESSAGE and f.message_type.full_name == TIMESTAMP_TYPE:
            sub = f.message_type
            return StampPath((f.number,), STAMP_TIMESTAMP, sub.fields_by_name["seconds"].number,
                             sub.fields_by_name["nanos"].number, 0)
    return None


def stamp_path(desc: Descriptor) -> StampPath | None:
    """The stamp rule of the module docstring applied to `desc`; None if it has no stamp."""
    direct = _direct_stamp(desc)
    if direct is not None:
        return direct
    for f in desc.fields:
        if f.type == FieldDescriptor.TYPE_MESSAGE:
            inner = _direct_stamp(f.message_type)
            if inner is not None:
                return StampPath((f.number, *inner.path), inner.kind, inner.stamp_field,
                                 inner.nanos_field, inner.seq_field)
    return None


def _import_pb2_modules(package: str) -> None:
    try:
        pkg = importlib.import_module(package)
    except ImportError:
        log.debug("package %s not importable", package)
        return
    paths = getattr(pkg, "__path__", None)
    if paths is None:
        return
    for info in pkgutil.walk_packages(paths, prefix=package + "."):
        if info.name.endswith("_pb2") or info.ispkg:
            try:
                importlib.import_module(info.name)
            except Exception as e:  # a broken generated file must not stop recording others
                log.warning("cannot import %s: %s", info.name, e)


class SchemaRegistry:
    """Resolves full protobuf type names to `TypeInfo`, caching each one.

    Lookups go to the default descriptor pool; the first miss imports every ``*_pb2`` module of
    the ``schemas`` and ``foxglove_schemas_protobuf`` packages (and `extra_packages`).
    """

    def __init__(self, extra_packages: tuple[str, ...] = ()) -> None:
        self._cache: dict[str, TypeInfo | None] = {}
        self._packages = ("schemas.registry", "schemas", "foxglove_schemas_protobuf",
                          *extra_packages)
        self._imported = False

    def _find(self, full_name: str) -> Descriptor | None:
        pool = descriptor_pool.Default()
        try:
            return pool.FindMessageTypeByName(full_name)
        except KeyError:
            pass
        if not self._imported:
            self._imported = True
            for p in self._packages:
                _import_pb2_modules(p)
            try:
                return pool.FindMessageTypeByName(full_name)
            except KeyError:
                return None
        return None

    def lookup(self, full_name: str) -> TypeInfo | None:
        """`TypeInfo` of `full_name`, or None when no generated module defines it."""
        if full_name in self._cache:
            return self._cache[full_name]
        desc = self._find(full_name)
        info = None
        if desc is not None:
            fds = build_file_descriptor_set(desc.file).SerializeToString()
            info = TypeInfo(full_name, desc, fds, stamp_path(desc))
        self._cache[full_name] = info
        return info


def type_name_from_encoding(encoding: str) -> str | None:
    """``application/protobuf;tdacm.v1.WrenchStamped`` -> ``tdacm.v1.WrenchStamped``."""
    if encoding.startswith(PROTOBUF_ENCODING_PREFIX):
        name = encoding[len(PROTOBUF_ENCODING_PREFIX):].strip()
        return name or None
    return None


# --------------------------------------------------------------------------------------------
# Wire-level stamp reader (protobuf encoding spec, "Message Structure"): no decode, no copies.


def _varint(buf: bytes, i: int) -> tuple[int, int]:
    result = 0
    shift = 0
    while True:
        b = buf[i]
        i += 1
        result |= (b & 0x7F) << shift
        if b < 0x80:
            return result, i
        shift += 7
        if shift > 63:
            raise ValueError("varint longer than 10 bytes")


def _find_field(buf: bytes, start: int, end: int, number: int) -> tuple[int, int] | None:
    """(start, end) of the first length-delimited field `number` in buf[start:end]."""
    i = start
    while i < end:
        key, i = _varint(buf, i)
        wt = key & 7
        if wt == 2:
            n, i = _varint(buf, i)
            if key >> 3 == number:
                return i, i + n
            i += n
        elif wt == 0:
            while buf[i] & 0x80:
                i += 1
            i += 1
        elif wt == 1:
            i += 8
        elif wt == 5:
            i += 4
        else:
            raise ValueError(f"unsupported wire type {wt}")
    return None


def _varint_fields(buf: bytes, start: int, end: int) -> dict[int, int]:
    out: dict[int, int] = {}
    i = start
    while i < end:
        key, i = _varint(buf, i)
        wt = key & 7
        if wt == 0:
            v, i = _varint(buf, i)
            out[key >> 3] = v
        elif wt == 2:
            n, i = _varint(buf, i)
            i += n
        elif wt == 1:
            i += 8
        elif wt == 5:
            i += 4
        else:
            raise ValueError(f"unsupported wire type {wt}")
    return out


def _signed64(v: int) -> int:
    return v - (1 << 64) if v >= 1 << 63 else v


def read_stamp(data: bytes, sp: StampPath) -> tuple[int, int] | None:
    """(stamp_ns, header_seq) read from serialized `data`; header_seq is -1 for Timestamp types.

    Returns None when the stamp sub-message is absent (e.g. an empty FrameTransforms). Raises
    ValueError on bytes that are not a valid protobuf encoding.
    """
    start, end = 0, len(data)
    for number in sp.path:
        span = _find_field(data, start, end, number)
        if span is None:
            return None
        start, end = span
    if end > len(data):
        raise ValueError("length-delimited field runs past the end of the message")
    fields = _varint_fields(data, start, end)
    if sp.kind == STAMP_HEADER:
        return _signed64(fields.get(sp.stamp_field, 0)), fields.get(sp.seq_field, 0)
    seconds = _signed64(fields.get(sp.stamp_field, 0))
    nanos = _signed64(fields.get(sp.nanos_field, 0))
    return seconds * 1_000_000_000 + nanos, -1


def stamp_reader(sp: StampPath | None) -> Callable[[bytes], int | None]:
    """A function data -> stamp_ns (None if absent) specialised for `sp`.

    For the common layout (header = field 1 serialised first, stamp_ns = its field 1, as every
    protobuf runtime writes fields in number order) it reads the varint in place; anything else
    goes through `read_stamp`. Raises ValueError/IndexError on malformed bytes.
    """
    if sp is None:
        return lambda data: None

    def general(data: bytes) -> int | None:
        got = read_stamp(data, sp)
        return None if got is None else got[0]

    if not (sp.kind == STAMP_HEADER and sp.path == (1,) and sp.stamp_field == 1):
        return general

    def fast(data: bytes) -> int | None:
        # 0x0A = field 1, length-delimited; then a one-byte length; then 0x08 = field 1 varint
        if len(data) > 3 and data[0] == 0x0A and data[1] < 0x80 and data[2] == 0x08:
            v, _ = _varint(data, 3)
            return v - (1 << 64) if v >= 1 << 63 else v
        return general(data)

    return fast
