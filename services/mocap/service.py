"""mocap: motion capture -> ``mocap/pose`` (foxglove.FrameTransforms, parent ``world``, SI).

Each named object of the mocap system maps to one of our frames::

    T_world_<frame> = T_world_vicon  T_vicon_obj  T_obj_<frame>

``T_world_vicon`` places the Vicon origin (set with the calibration wand; Vicon's z is up like
ours) in ``world``; ``T_obj_body`` places our body frame (e.g. ``uav``, FLU) in the object's
local frame as it was defined in Tracker. Both are identity by default. One FrameTransforms
message goes out per received frame, with one FrameTransform per mapped object.

Health: counters ``frames``, ``frames_lost`` (gaps in the frame number), ``malformed``,
``unknown_objects``; faults ``stream_lost`` (nothing for ``stale_after_s``), ``frame_loss``
(more than ``max_loss`` of the last ``loss_window`` frames missing) and ``object_lost`` (a mapped
object absent for ``stale_after_s`` while the stream lives).
"""

from __future__ import annotations

import collections
import time

from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from pydantic import BaseModel, ConfigDict, Field

from schemas import codec
from services.mocap.sources import PoseBatch, make_source
from services.runtime import Service, ServiceSettings, run_service
from tdacm.devices import vicon
from tdacm.errors import DecodeError
from tdacm.model.params import Pose


class ObjectMap(BaseModel):
    """Where one mocap object goes: our frame name and our frame in the object's frame."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    frame: str = Field(description="child_frame_id on the bus, e.g. uav")
    T_obj_body: Pose = Field(default_factory=Pose)


class MocapSettings(ServiceSettings):
    """Settings of the mocap service."""

    source: str = Field("vicon_udp", description="pose source kind (services/mocap/sources.py)")
    bind_host: str = Field("127.0.0.1", description="local address Tracker sends to")
    port: int = Field(vicon.VICON_PORT, ge=0, le=65535, description="UDP port Tracker sends to")
    euler_order: vicon.EulerOrder = vicon.EulerOrder.XYZ_INTRINSIC
    T_world_vicon: Pose = Field(default_factory=Pose, description="Vicon origin in world")
    objects: dict[str, ObjectMap] = Field(
        default_factory=lambda: {"acm1_uav": ObjectMap(frame="uav")},
        description="mocap object name -> our frame")
    world_frame: str = "world"
    stale_after_s: float = Field(0.2, gt=0)
    loss_window: int = Field(200, ge=10)
    max_loss: float = Field(0.1, ge=0, le=1)


class MocapService(Service[MocapSettings]):
    name = "mocap"
    settings_type = MocapSettings

    def setup(self) -> None:
        s = self.settings
        self.T_world_vicon = s.T_world_vicon.matrix()
        self.T_obj_body = {n: m.T_obj_body.matrix() for n, m in s.objects.items()}
        self.src = make_source(s.source, s)
        self.log.info("%s source on %s:%s, objects %s", s.source, s.bind_host,
                      getattr(self.src, "port", s.port), dict(s.objects))
        self.pub = self.publisher("mocap/pose", FrameTransforms)
        self.last_frame: int | None = None
        self.window: collections.deque[tuple[int, int]] = collections.deque(maxlen=s.loss_window)
        self.seen = {n: 0.0 for n in s.objects}
        self.spawn(self.rx_loop, "mocap-rx")

    def rx_loop(self) -> None:
        try:
            self._rx_loop()
        finally:
            self.src.close()

    def _rx_loop(self) -> None:
        s = self.settings
        last_rx = t_start = time.monotonic()
        while not self.stopping.is_set():
            try:
                batch = self.src.receive(min(0.05, s.stale_after_s))
            except DecodeError:
                self.health.count("malformed")
                continue
            now = time.monotonic()
            if batch is not None:
                last_rx = now
                self.health.set_fault("stream_lost", False)
                self.on_batch(batch, now)
            elif now - last_rx > s.stale_after_s:
                self.health.set_fault("stream_lost", True,
                                      f"no mocap frame for {now - last_rx:.2f} s")
                continue
            if now - t_start > s.stale_after_s:
                lost = sorted(n for n, t in self.seen.items() if now - t > s.stale_after_s)
                self.health.set_fault("object_lost", bool(lost), ", ".join(lost))

    def on_batch(self, b: PoseBatch, now: float) -> None:
        self.track_loss(b.frame_number)
        stamp = self.clock.now_ns()
        msg = FrameTransforms()
        for body in b.bodies:
            m = self.settings.objects.get(body.name)
            if m is None:
                self.health.count("unknown_objects")
                continue
            self.seen[body.name] = now
            T = vicon.vicon_to_world(self.T_world_vicon, body.T_src_obj, self.T_obj_body[body.name])
            tf = msg.transforms.add(parent_frame_id=self.settings.world_frame, child_frame_id=m.frame)
            codec.encode_transform(tf, stamp, T[:3, 3], vicon.R_to_quat(T[:3, :3]))
        if msg.transforms:
            self.pub.put(msg)

    def track_loss(self, frame: int) -> None:
        if self.last_frame is not None:
            step = (frame - self.last_frame) % (1 << 32)
            if step == 0:          # more packets of the same frame
                return
            if step < (1 << 31):
                self.health.count("frames_lost", step - 1)
                self.window.append((step - 1, 1))
            else:
                self.health.count("out_of_order")
                return
        self.last_frame = frame
        self.health.count("frames")
        if len(self.window) >= 10:
            lost = sum(w[0] for w in self.window)
            frac = lost / (lost + len(self.window))
            bad = frac > self.settings.max_loss
            self.health.set_fault("frame_loss", bad,
                                  f"{frac:.0%} of the last frames lost" if bad else "")


def main(argv: list[str] | None = None) -> int:
    return run_service(MocapService, argv)
