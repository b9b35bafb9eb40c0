"""A publisher's protobuf encoding: upb's ``SerializeToString``, bytes for bytes, but cheap for a
message carrying one large ``bytes`` field (a raw image).

upb's encoder takes about 1.2 ms for a 640x480 RGB frame (921,600 bytes of data; 5 us for
100 kB and 0.36 ms for 4 MB on this box: it is the buffer growth in that size range, not the
copy, which is 40 us). That is with glibc's defaults, under which each freed frame-sized buffer
gives its pages back and the next one faults them in again; a service keeps them
(``memory.keep_freed_heap``), and there upb takes 75-110 us and this 90-120 us (re-encoding
parsed frames, 2026-12-22). The wire format is each present field's tag, length and value in field
number order, so the same bytes are the message without that field encoded up to the field's
number, the field itself (tag, varint length, data) and the rest after it: two small upb
encodes and one join. Used only for types whose fields are all singular (no repeated, map or
oneof: what the copy below handles) and at least ``LARGE`` bytes of data;
``tests/runtime/test_wire.py`` compares the bytes with upb's.
"""

from __future__ import annotations

from functools import cache
from typing import Any

from google.protobuf.descriptor import Descriptor, FieldDescriptor
from google.protobuf.internal.encoder import TagBytes, _VarintBytes
from google.protobuf.message import Message

LARGE = 256 * 1024
"""bytes: below this upb's own encoding is as cheap."""


def _singular(fd: FieldDescriptor) -> bool:
    rep = fd.is_repeated if hasattr(fd, "is_repeated") else fd.label == fd.LABEL_REPEATED
    return not rep and fd.containing_oneof is None


def _has_presence(fd: FieldDescriptor) -> bool:
    """Whether the field tells set from default (a message field; a proto2 scalar)."""
    if hasattr(fd, "has_presence"):
        return bool(fd.has_presence)
    return fd.type == FieldDescriptor.TYPE_MESSAGE


@cache
def large_field(desc: Descriptor) -> tuple[str, int, bytes] | None:
    """(name, number, tag bytes) of the one top-level bytes field of a type whose fields are
    all singular, else None (upb's encoding for it)."""
    if not all(_singular(fd) for fd in desc.fields):
        return None
    found = [fd for fd in desc.fields if fd.type == FieldDescriptor.TYPE_BYTES]
    if len(found) != 1:
        return None
    fd = found[0]
    return fd.name, fd.number, TagBytes(fd.number, 2)  # wire type 2: length-delimited


def serialize(msg: Message) -> bytes:
    """``msg.SerializeToString()``, the same bytes (module doc)."""
    big = large_field(msg.DESCRIPTOR)
    if big is None:
        return msg.SerializeToString()
    name, number, tag = big
    data: Any = getattr(msg, name)
    if len(data) < LARGE:
        return msg.SerializeToString()
    lo, hi = type(msg)(), type(msg)()
    # not ListFields(): it copies the large field out of upb once more (30 us for 900 kB)
    for fd in msg.DESCRIPTOR.fields:
        if fd.number == number or (_has_presence(fd) and not msg.HasField(fd.name)):
            continue  # a field without presence at its default is not encoded, either way
        part = lo if fd.number < number else hi
        if fd.type == FieldDescriptor.TYPE_MESSAGE:
            getattr(part, fd.name).CopyFrom(getattr(msg, fd.name))
        else:
            setattr(part, fd.name, getattr(msg, fd.name))
    return b"".join((lo.SerializeToString(), tag, _VarintBytes(len(data)), data, hi.SerializeToString()))
