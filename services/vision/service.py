"""Vision service: camera frames -> matched line features on ``vision/lines``.

``tdacm run vision --set source=folder --set path=frames/ --set backend=lsd``

Sources (``source``): ``topic`` (the sim's or a camera service's ``camera/image``), ``v4l2``
(``device``, ``width``/``height``/``fps``/``fourcc`` set in that order, buffer of 1, read back and
mismatches raised as the ``capture_settings`` fault), ``video`` and ``folder`` (``path``, paced at
``rate_hz``, ``loop``), ``http`` (an MJPEG-over-HTTP ``url``).

Each frame goes through :class:`tdacm.vision.pipeline.LinePipeline` and is published as
``tdacm.v1.LineFeatures``: the source frame's stamp, present lines sorted by stable id,
``n_reference``, backend and capture-to-publish latency. The reference (``reference``) is the
first frame, an image file, the given ``s_d``, the ``s_d`` of ``controller/reference``, or
``none`` (every detection, id = its index). A slow pipeline works on the newest frame; skipped
frames count as ``frames_dropped``, undecodable images as ``bad_images``.

``mode: capture`` is the stand-alone camera service: capture and publish ``camera/image``
(JPEG) only. ``publish_image`` adds that topic in ``lines`` mode.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from pydantic import Field

from schemas import codec, controller_pb2, vision_pb2
from services.runtime import IMAGE_CACHE, Service, ServiceSettings, memory, run_service
from services.vision.sources import Frame, LatestFrame, decode_image, encode_jpeg, open_reader
from tdacm.camera import CameraIntrinsics, from_camera_info, from_json, from_yaml
from tdacm.errors import ConfigError, TdacmError
from tdacm.vision.pipeline import FrameLines, LinePipeline


class VisionSettings(ServiceSettings):
    """Settings of the vision service (``--set key=value``)."""

    mode: Literal["lines", "capture"] = "lines"
    source: Literal["topic", "v4l2", "video", "folder", "http"] = "topic"
    device: str = Field("/dev/video0", description="V4L2 device path or index")
    path: str = Field("", description="video file or image folder")
    url: str = Field("", description="MJPEG-over-HTTP stream URL")
    width: int = Field(640, ge=16)
    height: int = Field(480, ge=16)
    fps: float = Field(30.0, gt=0)
    fourcc: str = Field("MJPG", min_length=4, max_length=4)
    rate_hz: float = Field(30.0, ge=0, description="pace of video/folder sources; 0 = no pacing")
    loop: bool = False
    backend: Literal["lsd", "edlines", "apriltag", "learned"] = "lsd"
    backend_params: dict[str, Any] = Field(default_factory=dict)
    camera_file: str | None = Field(None, description="calibration (OpenCV/ROS YAML or JSON)")
    hfov_deg: float = Field(60.0, gt=0, lt=180, description="without calibration or camera/info")
    reference: Literal["first_frame", "image", "features", "topic", "none"] = "first_frame"
    reference_image: str | None = None
    reference_keep: list[int] | None = None
    s_d: list[float] | None = None
    publish_image: bool = False
    jpeg_quality: int = Field(80, ge=10, le=100)
    frame_id: str = "camera"


class VisionService(Service[VisionSettings]):
    name = "vision"
    settings_type = VisionSettings

    def setup(self) -> None:
        s = self.settings
        if s.mode == "capture" and s.source == "topic":
            raise ConfigError("mode 'capture' needs a camera source, not the camera/image topic")
        if s.mode == "lines" and s.reference == "image" and not (
                s.reference_image and Path(s.reference_image).is_file()):
            raise ConfigError(f"reference 'image' needs an existing reference_image, got "
                              f"{s.reference_image!r}")
        if s.mode == "lines" and s.reference == "features" and not s.s_d:
            raise ConfigError("reference 'features' needs s_d = [theta_1, rho_1, ...]")
        self.cam: CameraIntrinsics | None = self._load_camera()
        self.pipe: LinePipeline | None = None
        self.box = LatestFrame()
        self.n_frames = 0
        if s.mode == "lines":
            self.lines_pub = self.publisher("vision/lines", vision_pb2.LineFeatures)
            if s.camera_file is None:
                self.subscribe("camera/info", CameraCalibration, self.on_info, queue=1)
            if s.reference == "topic":
                self.ref_sub = self.subscribe("controller/reference", controller_pb2.Reference,
                                              self.on_reference, queue=1)
        if s.mode == "capture" or (s.publish_image and s.source != "topic"):
            self.image_pub = self.publisher("camera/image", CompressedImage, cache=IMAGE_CACHE)
        if s.source == "topic":
            self.subscribe("camera/image", CompressedImage, self.on_image, queue=1)
        else:
            self.reader, mismatches = open_reader(s.source, s.device, s.path, s.url, s.width,
                                                  s.height, s.fps, s.fourcc)
            for m in mismatches:
                self.log.warning("capture setting not taken: %s", m)
            self.health.set_fault("capture_settings", bool(mismatches), "; ".join(mismatches))
            self.spawn(self.capture_loop, "capture")

    # -- inputs --------------------------------------------------------------------------------
    def _load_camera(self) -> CameraIntrinsics | None:
        f = self.settings.camera_file
        if f is None:
            return None
        text = Path(f).read_text()
        return from_json(text) if f.endswith(".json") else from_yaml(text)

    def on_info(self, msg: CameraCalibration) -> None:
        try:
            cam = from_camera_info(msg)
        except TdacmError as e:
            self.health.count("bad_camera_info")
            self.log.warning("camera/info rejected: %s", e)
            return
        if cam != self.cam:
            self.cam = cam
            self.pipe = None  # rebuilt with the new intrinsics; the reference is re-taken

    def on_reference(self, msg: controller_pb2.Reference) -> None:
        r = codec.decode_reference(msg)
        if self.pipe is None or not len(r.s_d):
            return
        line_ids = codec.reference_line_ids(r)
        ids = None if line_ids is None else list(line_ids)
        ref = self.pipe.reference
        if ref is None or not np.array_equal(ref.lines.reshape(-1), r.s_d):
            self.pipe.set_reference_features(r.s_d, ids)

    def on_image(self, msg: CompressedImage) -> None:
        img = decode_image(msg.data)
        if img is None:
            self.health.count("bad_images")
            return
        self.process(Frame(img, msg.timestamp.ToNanoseconds(), self.n_frames))

    def capture_loop(self) -> None:
        s = self.settings
        period = 1.0 / s.rate_hz if s.source in ("video", "folder") and s.rate_hz > 0 else 0.0
        seq, next_t = 0, time.monotonic()
        while not self.stopping.is_set():
            img = self.reader.read()
            if img is None:
                if s.loop and self.reader.rewind():
                    continue
                self.health.set_fault("source_ended", True, f"{s.source} source ended")
                self.log.info("source ended after %d frames", seq)
                break
            frame = Frame(img, self.clock.now_ns(), seq)
            seq += 1
            self.health.count("frames_captured")
            if hasattr(self, "image_pub"):
                self._publish_image(frame)
            if s.mode == "lines":
                if self.box.put(frame):
                    self.health.count("frames_dropped")
                self.wake()
            if period:
                next_t += period
                self.stopping.wait(max(0.0, next_t - time.monotonic()))
        self.reader.close()

    def on_idle(self) -> None:
        frame = self.box.take()
        if frame is not None:
            self.process(frame)

    # -- processing ----------------------------------------------------------------------------
    def _pipeline(self, image: np.ndarray) -> LinePipeline:
        s = self.settings
        if self.pipe is not None:
            return self.pipe
        h, w = image.shape[:2]
        cam = self.cam or CameraIntrinsics.from_fov(math.radians(s.hfov_deg), w, h)
        self.cam = cam
        pipe = LinePipeline(s.backend, cam, **s.backend_params)
        if s.reference == "image":
            if not s.reference_image:
                raise ConfigError("reference 'image' needs reference_image")
            ref = decode_image(Path(s.reference_image).read_bytes())
            if ref is None:
                raise ConfigError(f"cannot read reference image {s.reference_image}")
            pipe.set_reference_image(ref, s.reference_keep)
        elif s.reference == "features":
            if not s.s_d:
                raise ConfigError("reference 'features' needs s_d")
            pipe.set_reference_features(np.asarray(s.s_d))  # not protobuf: settings
        elif s.reference == "topic" and self.ref_sub.latest is not None:
            self.pipe = pipe
            self.on_reference(self.ref_sub.latest)
        elif s.reference == "first_frame":
            pipe.set_reference_image(image, s.reference_keep)
            self.log.info("reference taken from the first frame: %d lines",
                          len(pipe.reference or ()))
        self.pipe = pipe
        return pipe

    def process(self, frame: Frame) -> None:
        self.n_frames += 1
        pipe = self._pipeline(frame.image)
        if frame.image.shape[:2] != (pipe.cam.height, pipe.cam.width):
            self.health.count("wrong_size_images")
            return
        if pipe.reference is None:
            det = pipe.detect(frame.image)
            if self.settings.reference == "topic":
                self.health.set_fault("no_reference", True, "waiting for controller/reference")
                return
            self._publish(frame, None, det, pipe)
            return
        self.health.set_fault("no_reference", False)
        self._publish(frame, pipe.process(frame.image), None, pipe)

    def _publish(self, frame: Frame, fl: FrameLines | None, det: Any, pipe: LinePipeline) -> None:
        src, n_ref = (fl.matched, fl.matched.n_reference) if fl is not None else (det, 0)
        ids = src.ids if fl is not None else range(len(det))
        self.lines_pub.put(codec.line_features(
            frame.stamp_ns, ids, src.lines, src.segments_px, src.scores,
            frame_id=self.settings.frame_id, n_reference=n_ref, backend=pipe.backend,
            source_seq=frame.seq, latency_ns=max(0, self.clock.now_ns() - frame.stamp_ns)))

    def _publish_image(self, frame: Frame) -> None:
        m = CompressedImage()
        m.timestamp.FromNanoseconds(frame.stamp_ns)
        m.frame_id = self.settings.frame_id
        m.format = "jpeg"
        m.data = encode_jpeg(frame.image, self.settings.jpeg_quality)
        self.image_pub.put(m)


def main(argv: list[str] | None = None) -> int:
    cv2.setNumThreads(1)
    # frame-sized buffers, allocated and freed per frame, stay mapped (halves its CPU per frame)
    memory.keep_freed_heap()
    return run_service(VisionService, argv)
