"""A Foxglove WebSocket protocol client written against the protocol, not the SDK.

It speaks the ``foxglove.sdk.v1`` subprotocol (``foxglove.websocket.v1`` offered too, for a
server that still speaks it) with the ``websockets`` package: JSON text frames for the control
plane (``serverInfo``, ``advertise``, ``subscribe``, client ``advertise``), binary frames for data
(server Message Data: opcode 0x01, u32 subscription id, u64 log time, payload; client Message
Data: opcode 0x01, u32 client channel id, payload; little-endian). A channel's payload is
decoded with its advertised schema alone: the FileDescriptorSet goes into a fresh
``descriptor_pool`` and the class comes from ``message_factory``, so none of tdacm's generated
code takes part.
"""

from __future__ import annotations

import base64
import json
import struct
import time
from contextlib import ExitStack, suppress
from dataclasses import dataclass
from typing import Any

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.message import Message
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect
from websockets.typing import Subprotocol

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
SERVER_MESSAGE_DATA = 0x01
CLIENT_MESSAGE_DATA = 0x01


@dataclass
class Channel:
    id: int
    topic: str
    encoding: str
    schema_name: str
    schema_encoding: str
    schema: bytes

    def message_class(self) -> type[Message]:
        """The class of this channel's messages, built from the advertised schema only."""
        if self.encoding != "protobuf" or self.schema_encoding != "protobuf":
            raise ValueError(f"{self.topic}: not protobuf ({self.encoding}/{self.schema_encoding})")
        fds = descriptor_pb2.FileDescriptorSet.FromString(self.schema)
        pool = descriptor_pool.DescriptorPool()
        for f in fds.file:
            pool.Add(f)
        return message_factory.GetMessageClass(pool.FindMessageTypeByName(self.schema_name))


@dataclass
class Data:
    channel: Channel
    log_time_ns: int
    payload: bytes

    def decode(self) -> Message:
        return self.channel.message_class().FromString(self.payload)


class FoxgloveClient:
    """``FoxgloveClient(url)``: connect, read ``serverInfo``, then pump frames with :meth:`poll`."""

    def __init__(self, url: str, timeout_s: float = 10.0) -> None:
        self._stack = ExitStack()  # connect() is a context manager (websockets >= 13)
        self.ws: ClientConnection = self._stack.enter_context(
            connect(
                url,
                subprotocols=[Subprotocol(p) for p in SUBPROTOCOLS],
                open_timeout=timeout_s,
                close_timeout=1.0,
                max_size=None,
            )
        )
        self.subprotocol = self.ws.subprotocol
        self.channels: dict[int, Channel] = {}
        self.statuses: list[dict[str, Any]] = []
        self._subs: dict[int, int] = {}  # subscription id -> channel id
        self._next_sub = 1
        self._next_client_channel = 1
        self.server_info = self._first_json(timeout_s)
        if self.server_info.get("op") != "serverInfo":
            raise RuntimeError(f"expected serverInfo first, got {self.server_info}")

    def _first_json(self, timeout_s: float) -> dict[str, Any]:
        frame = self.ws.recv(timeout=timeout_s)
        if not isinstance(frame, str):
            raise RuntimeError("expected a JSON text frame first")
        return json.loads(frame)  # type: ignore[no-any-return]

    def poll(self, timeout_s: float) -> Data | None:
        """Read one frame (control frames update the state); a data frame is returned."""
        try:
            frame = self.ws.recv(timeout=timeout_s)
        except TimeoutError:
            return None
        if isinstance(frame, str):
            self._control(json.loads(frame))
            return None
        if frame[0] != SERVER_MESSAGE_DATA:
            return None  # time, service responses, ...: not used here
        sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
        return Data(self.channels[self._subs[sub_id]], log_time, bytes(frame[13:]))

    def _control(self, msg: dict[str, Any]) -> None:
        op = msg.get("op")
        if op == "advertise":
            for c in msg["channels"]:
                enc = c.get("schemaEncoding", "")
                raw = (
                    base64.b64decode(c["schema"])
                    if enc in ("protobuf", "flatbuffer")
                    else (c["schema"].encode())
                )
                self.channels[c["id"]] = Channel(
                    c["id"], c["topic"], c["encoding"], c["schemaName"], enc, raw
                )
        elif op == "unadvertise":
            for cid in msg["channelIds"]:
                self.channels.pop(cid, None)
        elif op == "status":
            self.statuses.append(msg)

    def pump(self, seconds: float) -> list[Data]:
        """Every data frame of the next ``seconds``."""
        out: list[Data] = []
        deadline = time.monotonic() + seconds
        while (left := deadline - time.monotonic()) > 0:
            d = self.poll(left)
            if d is not None:
                out.append(d)
        return out

    def by_topic(self) -> dict[str, Channel]:
        return {c.topic: c for c in self.channels.values()}

    def subscribe(self, *topics: str) -> None:
        subs = []
        for t in topics:
            ch = self.by_topic()[t]
            self._subs[self._next_sub] = ch.id
            subs.append({"id": self._next_sub, "channelId": ch.id})
            self._next_sub += 1
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def subscribe_new(self) -> None:
        """Subscribe every advertised channel not subscribed yet (channels come and go)."""
        subscribed = set(self._subs.values())
        new = [c.topic for c in self.channels.values() if c.id not in subscribed]
        if new:
            self.subscribe(*new)

    def advertise(self, topic: str, encoding: str, schema_name: str) -> int:
        """Advertise a client channel; returns its id."""
        cid = self._next_client_channel
        self._next_client_channel += 1
        self.ws.send(
            json.dumps(
                {
                    "op": "advertise",
                    "channels": [
                        {"id": cid, "topic": topic, "encoding": encoding, "schemaName": schema_name}
                    ],
                }
            )
        )
        return cid

    def publish(self, channel_id: int, payload: bytes) -> None:
        self.ws.send(struct.pack("<BI", CLIENT_MESSAGE_DATA, channel_id) + payload)

    def close(self) -> None:
        with suppress(ConnectionClosed):
            self._stack.close()
