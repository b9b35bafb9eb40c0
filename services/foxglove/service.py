"""The Foxglove bridge (``tdacm run foxglove``; ``tdacm up deploy/sim.yaml --profile foxglove``).

A ``foxglove-sdk`` WebSocket server, bound to ``host:port`` (127.0.0.1:8765 by default), that
Foxglove opens as "Foxglove WebSocket" (``ws://127.0.0.1:8765``, subprotocol ``foxglove.sdk.v1``):

- every bus topic under ``tdacm/<robot>/`` is a channel with its protobuf schema
  (``services.foxglove.channels``); samples are forwarded as they are, undecoded, with the
  bridge's receive time as log time, to the clients that subscribed;
- ``vision/annotations`` (made here, ``services.foxglove.overlay``): the detected and desired
  lines over the camera image;
- client publish: a panel may send ``operator/cmd`` and ``safety/estop`` and nothing else,
  checked by ``services.foxglove.client_publish`` and published under the bridge's own identity
  (``foxglove`` in services/cli/acl.py, which grants it exactly the operator's two topics);
  everything else is refused and counted on health as ``client_refused.<reason>``.

The server's callbacks run on the SDK's threads: they only queue; the service loop checks and
publishes. Forwarding runs on the loop too (``dispatch="tick"``: one pass per wake, not one
wake per sample), so nothing here can block a publisher on the bus. docs/foxglove.md.
"""

from __future__ import annotations

import collections
import time
from collections.abc import Callable
from typing import Any

import foxglove
from foxglove.websocket import Capability, ChannelView, Client, ClientChannel, ServerListener
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from google.protobuf.message import DecodeError
from pydantic import Field

from schemas import controller_pb2, vision_pb2
from services.foxglove import overlay
from services.foxglove.channels import ChannelTable
from services.foxglove.client_publish import ALLOWED, ENCODINGS, Accepted, ClientGate, Refused
from services.runtime import Service, ServiceSettings, run_service
from services.runtime.bus import RawSample, type_name_of
from services.runtime.health import Health
from tdacm.errors import ConfigError

WARN_EVERY_S = 2.0  # one log line per refusal reason this often: a flood must not flood the log


class FoxgloveSettings(ServiceSettings):
    host: str = Field(
        "127.0.0.1",
        description="address the WebSocket server binds; loopback "
        "by default (reach it from elsewhere over an SSH tunnel)",
    )
    port: int = Field(8765, ge=0, le=65535, description="WebSocket port (0: a free one, logged)")
    topics: str = Field("**", description="key expression under tdacm/<robot>/ to forward")
    client_publish: bool = Field(
        True, description="let a panel send operator/cmd and safety/estop (nothing else is ever accepted)"
    )
    client_rate_hz: float = Field(
        5.0,
        gt=0.0,
        description="client messages per topic and second at most; an engaged e-stop or a STOP always passes",
    )
    message_backlog: int = Field(
        1024,
        ge=16,
        description="messages queued per client; the "
        "oldest data message is dropped when a slow client's is full",
    )
    queue: int = Field(
        20000,
        ge=16,
        description="bus samples kept between loop passes (about 2,100 msg/s arrive in the full sim stream)",
    )
    max_payload_bytes: int = Field(
        8_000_000, ge=1024, description="bus samples larger than this are dropped (counted as oversized)"
    )
    annotation_thickness_px: float = Field(2.0, gt=0.0, description="line width, px")


class _Listener(ServerListener):
    """The server's callbacks (SDK threads): queue the client-publish events for the loop.

    The queue is bounded: under a flood the oldest events go (counted as
    ``client_events_dropped``), so the newest, an e-stop pressed during the flood, is kept.
    """

    def __init__(
        self, events: collections.deque[tuple[Any, ...]], wake: Callable[[], None], health: Health
    ) -> None:
        self.events = events
        self.wake = wake
        self.health = health

    def _put(self, event: tuple[Any, ...]) -> None:
        if len(self.events) == self.events.maxlen:
            self.health.count("client_events_dropped")
        self.events.append(event)
        self.wake()

    def on_client_advertise(self, client: Client, channel: ClientChannel) -> None:
        self._put(("advertise", client.id, channel.id, channel.topic, channel.encoding, channel.schema_name))

    def on_client_unadvertise(self, client: Client, client_channel_id: int) -> None:
        self._put(("unadvertise", client.id, client_channel_id))

    def on_message_data(self, client: Client, client_channel_id: int, data: bytes) -> None:
        self._put(("message", client.id, client_channel_id, bytes(data), time.monotonic()))

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self._put(("subscribe", client.id, channel.topic))

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        return None


class FoxgloveService(Service[FoxgloveSettings]):
    name = "foxglove"
    settings_type = FoxgloveSettings

    def setup(self) -> None:
        s = self.settings
        self.context = foxglove.Context()
        self.table = ChannelTable(self.context)
        self.table.advertise_known()
        self.overlay = overlay.LineOverlay(s.annotation_thickness_px)
        self.annotations = self.table.add(overlay.TOPIC, ImageAnnotations)
        self.gate = ClientGate(s.client_publish, s.client_rate_hz)
        self.pubs = {t: self.publisher(t, cls) for t, cls in ALLOWED.items()} if s.client_publish else {}
        self._events: collections.deque[tuple[Any, ...]] = collections.deque(maxlen=4096)
        self._warned: dict[str, float] = {}
        self.prefix = f"tdacm/{s.robot}/"
        self.subscribe_raw(
            self.key(s.topics), self.forward, queue=s.queue, dispatch="tick", max_payload=s.max_payload_bytes
        )
        self.server = self._serve()
        self.log.info(
            "serving ws://%s:%d (%d channels; client publish %s)",
            s.host,
            self.server.port,
            len(self.table),
            "on" if s.client_publish else "off",
        )

    def _serve(self) -> foxglove.WebSocketServer:
        s = self.settings
        try:
            return foxglove.start_server(
                name=f"tdacm {s.robot}",
                host=s.host,
                port=s.port,
                context=self.context,
                capabilities=[Capability.ClientPublish] if s.client_publish else [],
                supported_encodings=list(ENCODINGS),
                message_backlog_size=s.message_backlog,
                server_listener=_Listener(self._events, self.wake, self.health),
            )
        except RuntimeError as exc:  # the SDK's FoxgloveError, e.g. the port is taken
            raise ConfigError(
                f"cannot serve on {s.host}:{s.port}: {exc} (another bridge? --set port=..., or "
                "TDACM_FOXGLOVE_PORT in the deploy files)"
            ) from exc

    # -- bus -> clients ---------------------------------------------------------------------
    def forward(self, raw: RawSample) -> None:
        """One bus sample to its channel (advertised on first sight if new)."""
        topic = raw.key.removeprefix(self.prefix)
        type_name = type_name_of(raw.encoding)
        if type_name is None:
            self.health.count("dropped.not_protobuf")
            return
        ch = self.table.get(topic, type_name)
        if isinstance(ch, str):
            self.health.count(f"dropped.{ch}")
            return
        if topic in overlay.INPUTS:
            self._overlay(topic, raw)
        if ch.has_sinks():
            ch.log(raw.payload, log_time=raw.rx_time_ns)
            self.health.count("forwarded")

    def _overlay(self, topic: str, raw: RawSample) -> None:
        try:
            if topic == "camera/info":
                self.overlay.on_camera_info(CameraCalibration.FromString(raw.payload))
            elif topic == "controller/reference":
                self.overlay.on_reference(controller_pb2.Reference.FromString(raw.payload))
            elif topic == "tf/frames":
                self.overlay.on_frames(FrameTransforms.FromString(raw.payload))
            elif self.annotations.has_sinks():
                ann = self.overlay.annotations(vision_pb2.LineFeatures.FromString(raw.payload))
                self.annotations.log(ann.SerializeToString(), log_time=raw.rx_time_ns)
        except DecodeError:
            self.health.count("overlay_decode_errors")

    # -- clients -> bus ---------------------------------------------------------------------
    def on_idle(self) -> None:
        while self._events:
            ev = self._events.popleft()
            if ev[0] == "advertise":
                refused = self.gate.advertise(*ev[1:])
                if refused is not None:
                    self._refuse(ev[1], refused)
            elif ev[0] == "unadvertise":
                self.gate.unadvertise(*ev[1:])
            elif ev[0] == "message":
                self._client_message(*ev[1:])
            elif ev[0] == "subscribe":
                self.health.count("client_subscriptions")

    def _client_message(self, client: int, channel: int, data: bytes, mono_s: float) -> None:
        got = self.gate.message(client, channel, data, mono_s)
        if isinstance(got, Refused):
            self._refuse(client, got)
            return
        self._publish(client, got)

    def _publish(self, client: int, got: Accepted) -> None:
        msg: Any = got.msg
        # the header is the bridge's (newer-only rule on the bridge's stream, as the CLI's)
        msg.header.stamp_ns = time.time_ns()
        msg.source = f"foxglove:{client}" + (f":{msg.source}" if msg.source else "")
        self.pubs[got.topic].put(msg)
        self.health.count(f"client_sent.{got.topic}")
        self.log.info("client %d: %s sent (%s)", client, got.topic, str(msg).replace("\n", " ")[:200])

    def _refuse(self, client: int, why: Refused) -> None:
        self.health.count(f"client_refused.{why.reason}")
        now = time.monotonic()
        if now - self._warned.get(why.reason, -WARN_EVERY_S) >= WARN_EVERY_S:
            self._warned[why.reason] = now
            self.log.warning("client %d refused (%s): %s", client, why.reason, why.detail)
        self.server.publish_status(
            f"tdacm bridge refused ({why.reason}): {why.detail}",
            foxglove.StatusLevel.Warning,
            id=f"refused-{client}",
        )

    def teardown(self) -> None:
        server = getattr(self, "server", None)
        if server is not None:
            server.stop()
        table = getattr(self, "table", None)
        if table is not None:
            table.close()


def main(argv: list[str] | None = None) -> int:
    return run_service(FoxgloveService, argv)
