"""What a bus sample is on the wire: key expressions, the protobuf encoding that names the type,
the 16-byte attachment, decoding with clear errors and the finite-number check. Re-exported by
:mod:`services.runtime.bus`.
"""

from __future__ import annotations

import math
import struct
from typing import Any, TypeVar

import zenoh
from google.protobuf.descriptor import FieldDescriptor
from google.protobuf.message import DecodeError as ProtoDecodeError
from google.protobuf.message import Message

from tdacm.errors import DecodeError

M = TypeVar("M", bound=Message)
ATTACHMENT = struct.Struct("<QQ")
ENCODING_PREFIX = "application/protobuf;"
# bytes: the largest payload a subscription takes of these types (GuardSettings has the default
# for every other type and the per-topic overrides): a 4K JPEG is a few MB, a health report with
# many topics tens of KB; everything else on the bus is well under 64 KB
TYPE_PAYLOAD_CAPS: dict[str, int] = {
    "foxglove.CompressedImage": 16 << 20,
    "foxglove.RawImage": 32 << 20,
    "tdacm.v1.Health": 1 << 20,
}


def key(robot: str, topic: str) -> str:
    """Absolute key expression of a relative topic: ``tdacm/<robot>/<topic>``."""
    return f"tdacm/{robot}/{topic.strip('/')}"


def encoding_for(msg_type: type[Message]) -> zenoh.Encoding:
    return zenoh.Encoding.APPLICATION_PROTOBUF.with_schema(msg_type.DESCRIPTOR.full_name)


def type_name_of(encoding: str) -> str | None:
    """``application/protobuf;tdacm.v1.X`` -> ``tdacm.v1.X``; None for any other encoding."""
    if encoding.startswith(ENCODING_PREFIX):
        return encoding[len(ENCODING_PREFIX):]
    return None


def nonfinite_field(msg: Message, prefix: str = "") -> str | None:
    """Path of the first NaN/inf float or double field in ``msg``, or None if all are finite."""
    for name, kind in _finite_plan(msg.DESCRIPTOR):
        if kind == _FLOAT:
            if not math.isfinite(getattr(msg, name)):
                return prefix + name
        elif kind == _FLOATS:
            for i, v in enumerate(getattr(msg, name)):
                if not math.isfinite(v):
                    return f"{prefix}{name}[{i}]"
        elif kind == _MESSAGE:
            if msg.HasField(name):
                bad = nonfinite_field(getattr(msg, name), f"{prefix}{name}.")
                if bad:
                    return bad
        else:
            for i, m in enumerate(getattr(msg, name)):
                bad = nonfinite_field(m, f"{prefix}{name}[{i}].")
                if bad:
                    return bad
    return None


_FLOAT, _FLOATS, _MESSAGE, _MESSAGES = range(4)
_FinitePlan = tuple[tuple[str, int], ...]
_finite_plans: dict[Any, _FinitePlan] = {}


def _finite_plan(desc: Any) -> _FinitePlan:
    """The fields of a message type that can hold a float, in declaration order (cached per
    type: the check runs on every sample of every subscription, up to several kHz)."""
    plan = _finite_plans.get(desc)
    if plan is None:
        rows: list[tuple[str, int]] = []
        for fd in desc.fields:
            rep = _is_repeated(fd)
            if fd.type in (FieldDescriptor.TYPE_DOUBLE, FieldDescriptor.TYPE_FLOAT):
                rows.append((fd.name, _FLOATS if rep else _FLOAT))
            elif fd.type == FieldDescriptor.TYPE_MESSAGE and not (
                    fd.message_type.GetOptions().map_entry):
                rows.append((fd.name, _MESSAGES if rep else _MESSAGE))
        plan = _finite_plans[desc] = tuple(rows)
    return plan


def _is_repeated(fd: FieldDescriptor) -> bool:
    return bool(fd.is_repeated) if hasattr(fd, "is_repeated") else fd.label == fd.LABEL_REPEATED


def decode(msg_type: type[M], payload: bytes, encoding: str) -> M:
    """Decode a sample, or raise DecodeError saying what was expected and what came."""
    expected = msg_type.DESCRIPTOR.full_name
    got = type_name_of(encoding)
    if got != expected:
        raise DecodeError(f"expected {ENCODING_PREFIX}{expected}, got {encoding!r}")
    msg = msg_type()
    try:
        msg.ParseFromString(payload)
    except (ProtoDecodeError, RuntimeError, ValueError) as exc:
        raise DecodeError(f"malformed {expected} ({len(payload)} bytes): {exc}") from exc
    return msg
