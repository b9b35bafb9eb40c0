"""Bus topics -> Foxglove channels: one channel per topic, with its protobuf schema.

A channel's topic is the bus topic relative to ``tdacm/<robot>/`` (``force/wrench``), as in the
recorder's MCAP files, so that one Foxglove layout serves the live bridge and a recording. Its
message encoding is ``protobuf`` and its schema the message type's FileDescriptorSet (the type
and every file it imports, ``schemas.descriptors``), which a client needs to decode it and
nothing else. Channels for the topics of ``schemas.registry.TOPIC_TYPES`` exist from the start
(a layout finds them before data flows); any other topic (``health/<service>``, a topic added
later) gets a channel when its first sample arrives, with the type its encoding names.
"""

from __future__ import annotations

import importlib
import logging

import foxglove
from google.protobuf.message import Message

from schemas.descriptors import build_file_descriptor_set
from schemas.registry import TOPIC_TYPES, type_by_name

log = logging.getLogger(__name__)

ENCODING = "protobuf"


def message_class(full_name: str) -> type[Message] | None:
    """The generated class of ``tdacm.v1.X`` or ``foxglove.X``, or None if none is known."""
    cls = type_by_name(full_name)
    if cls is None and full_name.startswith("foxglove."):
        # the registry imports the Foxglove types it names; the others load on first use
        short = full_name.removeprefix("foxglove.")
        try:
            importlib.import_module(f"foxglove_schemas_protobuf.{short}_pb2")
        except ImportError:
            return None
        cls = type_by_name(full_name)
    return cls


def schema_of(cls: type[Message]) -> foxglove.Schema:
    """The Foxglove schema of a message class: its name and FileDescriptorSet."""
    fds = build_file_descriptor_set(cls.DESCRIPTOR.file).SerializeToString()
    return foxglove.Schema(name=cls.DESCRIPTOR.full_name, encoding=ENCODING, data=fds)


class ChannelTable:
    """The bridge's channels on one Foxglove context; call from one thread."""

    def __init__(self, context: foxglove.Context) -> None:
        self.context = context
        self._channels: dict[str, tuple[str, foxglove.Channel]] = {}

    def __len__(self) -> int:
        return len(self._channels)

    def advertise_known(self) -> None:
        """A channel for every topic of the registry (``schemas.registry.TOPIC_TYPES``)."""
        for topic, cls in TOPIC_TYPES.items():
            self.add(topic, cls)

    def add(self, topic: str, cls: type[Message]) -> foxglove.Channel:
        ch = foxglove.Channel(topic, schema=schema_of(cls), message_encoding=ENCODING, context=self.context)
        self._channels[topic] = (cls.DESCRIPTOR.full_name, ch)
        return ch

    def get(self, topic: str, type_name: str) -> foxglove.Channel | str:
        """The channel of ``topic`` for samples of ``type_name`` (advertised on first sight),
        or why there is none: ``unknown_type`` (no generated class of that name) or
        ``type_mismatch`` (the topic's channel has another type)."""
        got = self._channels.get(topic)
        if got is not None:
            return got[1] if got[0] == type_name else "type_mismatch"
        cls = message_class(type_name)
        if cls is None:
            return "unknown_type"
        log.info("advertising %s (%s), first seen on the bus", topic, type_name)
        return self.add(topic, cls)

    def close(self) -> None:
        for _, ch in self._channels.values():
            ch.close()
        self._channels.clear()
