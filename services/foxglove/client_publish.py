"""What a Foxglove client may publish through the bridge: the gate between a panel and the bus.

A client may publish only what the operator may publish with ``tdacm operator`` and ``tdacm
estop``: ``operator/cmd`` and ``safety/estop``, the two topics that services/cli/acl.py grants
the bridge's own identity ``foxglove`` (as it grants them ``operator``, the CLI's), and only
while the bridge's ``client_publish`` setting is on. Each message is checked against its
schema before it leaves:

- the client channel must be advertised on one of the two topics (a leading ``/`` is allowed),
  with encoding ``protobuf`` (binary) or ``json`` (what Foxglove's Publish panel sends) and
  ``schemaName`` the topic's full protobuf name;
- the payload must decode as that type: protobuf bytes with no field outside the schema, or
  JSON with no unknown key; every enum value defined, every float finite, no ``NONE`` action;
- at most ``rate_hz`` messages per topic and second, except a message that can only stop motion
  (an engaged e-stop, an operator STOP: ``services.runtime.commands.only_safer``).

Everything else is refused with one of :data:`REASONS`, which the service counts on its health
(``client_refused.<reason>``). The header is the bridge's: ``stamp_ns`` is its wall clock when it
accepted the message, ``seq`` comes from its publisher, so a client cannot choose them (the
supervisor's newer-only rule then judges the bridge's stream like the CLI's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from google.protobuf import json_format, unknown_fields
from google.protobuf.descriptor import FieldDescriptor
from google.protobuf.message import DecodeError, Message

from schemas import safety_pb2
from services.runtime.bus import nonfinite_field
from services.runtime.commands import only_safer

ALLOWED: dict[str, type[Message]] = {
    "operator/cmd": safety_pb2.OperatorCommand,
    "safety/estop": safety_pb2.EStop,
}
"""Relative topic -> message class: the operator's topics (services/cli/acl.py)."""
ENCODINGS = ("protobuf", "json")
MAX_PAYLOAD_BYTES = 4096  # an operator command is tens of bytes
MAX_TEXT = 256  # characters of a free-text field (source, reason, a service name)
REASONS = (
    "disabled",
    "topic",
    "encoding",
    "schema",
    "unknown_channel",
    "oversized",
    "malformed",
    "invalid",
    "rate",
)
"""Why a client message was refused (``client_refused.<reason>`` on health)."""


@dataclass(frozen=True)
class Refused:
    reason: str  # one of REASONS
    detail: str


@dataclass(frozen=True)
class Accepted:
    topic: str
    msg: Message


@dataclass(frozen=True)
class _Channel:
    topic: str | None  # None: refused at advertise (``refusal`` says why)
    encoding: str
    refusal: Refused | None


def schema_problem(msg: Message, prefix: str = "") -> str | None:
    """Why a decoded message is not a valid instance of its schema, or None: fields outside
    the schema, undefined enum values, non-finite floats, over-long strings (recursive)."""
    if len(unknown_fields.UnknownFieldSet(msg)):
        return f"{prefix or 'message'} has fields outside {msg.DESCRIPTOR.full_name}"
    bad = nonfinite_field(msg)
    if bad is not None:
        return f"non-finite value in {prefix}{bad}"
    for fd, value in msg.ListFields():
        values = list(value) if _repeated(fd) else [value]
        for v in values:
            if fd.type == FieldDescriptor.TYPE_ENUM and v not in fd.enum_type.values_by_number:
                return f"{prefix}{fd.name} = {v} is not a {fd.enum_type.full_name}"
            if fd.type == FieldDescriptor.TYPE_STRING and len(v) > MAX_TEXT:
                return f"{prefix}{fd.name} longer than {MAX_TEXT} characters"
            if fd.type == FieldDescriptor.TYPE_MESSAGE:
                inner = schema_problem(v, f"{prefix}{fd.name}.")
                if inner is not None:
                    return inner
    return None


def _repeated(fd: FieldDescriptor) -> bool:
    return bool(fd.is_repeated) if hasattr(fd, "is_repeated") else fd.label == fd.LABEL_REPEATED


def _decode(cls: type[Message], encoding: str, data: bytes) -> Message | Refused:
    msg = cls()
    try:
        if encoding == "json":
            json_format.Parse(data.decode("utf-8"), msg, ignore_unknown_fields=False)
        else:
            msg.ParseFromString(data)
    except (DecodeError, json_format.ParseError, UnicodeDecodeError, RuntimeError, ValueError) as exc:
        return Refused("malformed", f"not a {cls.DESCRIPTOR.full_name} ({encoding}): {exc}")
    problem = schema_problem(msg)
    if (
        problem is None
        and isinstance(msg, safety_pb2.OperatorCommand)
        and (msg.action == safety_pb2.OperatorCommand.NONE)
    ):
        problem = "action NONE commands nothing"
    return Refused("invalid", problem) if problem is not None else msg


class ClientGate:
    """Client channels and their messages -> :class:`Accepted` or :class:`Refused`.

    Not thread-safe: the service calls it from its loop thread. ``enabled`` False (the
    ``client_publish`` setting off) refuses everything as ``disabled``. Times are monotonic s.
    """

    def __init__(self, enabled: bool, rate_hz: float) -> None:
        self.enabled = enabled
        self.min_period_s = 1.0 / rate_hz if rate_hz > 0 else 0.0
        self._channels: dict[tuple[int, int], _Channel] = {}
        self._last_s: dict[str, float] = {}

    def advertise(
        self, client: int, channel: int, topic: str, encoding: str, schema_name: str
    ) -> Refused | None:
        """Note a client channel; returns why its messages will be refused, or None."""
        rel = topic[1:] if topic.startswith("/") else topic
        cls = ALLOWED.get(rel)
        refusal = None
        if not self.enabled:
            refusal = Refused("disabled", "client publishing is off (client_publish=false)")
        elif cls is None:
            refusal = Refused("topic", f"{topic!r} is not one of {sorted(ALLOWED)}")
        elif encoding not in ENCODINGS:
            refusal = Refused("encoding", f"{topic}: encoding {encoding!r} not in {ENCODINGS}")
        elif schema_name != cls.DESCRIPTOR.full_name:
            refusal = Refused(
                "schema", f"{topic}: schema {schema_name!r}, expected {cls.DESCRIPTOR.full_name}"
            )
        if len(self._channels) > 1024:  # bound memory against a client that never unadvertises
            self._channels.clear()
        self._channels[(client, channel)] = _Channel(rel if refusal is None else None, encoding, refusal)
        return refusal

    def unadvertise(self, client: int, channel: int) -> None:
        self._channels.pop((client, channel), None)

    def message(self, client: int, channel: int, data: bytes, now_s: float) -> Accepted | Refused:
        """Check one client message (the payload of a Client Message Data frame)."""
        ch = self._channels.get((client, channel))
        if ch is None:
            return Refused("unknown_channel", f"client {client}: channel {channel} not advertised")
        if ch.refusal is not None or ch.topic is None:
            return ch.refusal or Refused("topic", "refused at advertise")
        if len(data) > MAX_PAYLOAD_BYTES:
            return Refused("oversized", f"{ch.topic}: {len(data)} bytes > {MAX_PAYLOAD_BYTES}")
        got = _decode(ALLOWED[ch.topic], ch.encoding, data)
        if isinstance(got, Refused):
            return got
        last = self._last_s.get(ch.topic, -math.inf)
        if now_s - last < self.min_period_s and not only_safer(got):
            return Refused("rate", f"{ch.topic}: more than {1 / self.min_period_s:g} per second")
        self._last_s[ch.topic] = now_s
        return Accepted(ch.topic, got)
