"""MJPEG-over-HTTP camera emulator: ``tdacm run vision.camera_emulator``.

Serves ``multipart/x-mixed-replace`` JPEG frames at a paced rate (30 fps by default) on
``GET /stream.mjpg`` (also ``/``), one JPEG on ``GET /snapshot.jpg`` and counters on
``GET /stats``, the way IP cameras and ``mjpg-streamer`` do, so that ``cv2.VideoCapture(url)``
reads it as a live camera. Frame sources (``source``):

- ``folder``: the images of ``path`` (``*.jpg``, ``*.jpeg``, ``*.png``) in name order, looped;
- ``video``: a video file (``path``) decoded with OpenCV, looped;
- ``render``: :func:`tdacm.render.render` of the paper's target, the camera on a slow circle;
- ``bus``: the ``camera/image`` topic (foxglove.CompressedImage), for hardware-in-the-loop.

Each part carries ``X-Frame-Index`` (the emulator's frame counter) next to ``Content-Length``.
Test hook (never on a real camera): ``GET /tdacm/fault?stuck=1`` re-sends the last frame, byte for
byte, while the frame index advances (a driver that re-delivers one buffer: only the content
shows it, the supervisor's stuck-at check of ``vision/lines``); ``stuck=0`` ends it.
Binds loopback; port 0 picks a free port; the port is printed as one JSON line.
"""

from __future__ import annotations

import itertools
import json
import logging
import math
import sys
import threading
import time
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Literal
from urllib.parse import parse_qs, urlparse

import cv2
import numpy as np
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from pydantic import Field

from services.runtime import EXIT_CONFIG, EXIT_OK, Service, ServiceSettings
from services.runtime.emulator import emulator_main
from services.runtime.signals import StopSignal
from tdacm.errors import ConfigError

log = logging.getLogger("camera_emulator")
BOUNDARY = "tdacmframe"
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")


class CameraEmulatorSettings(ServiceSettings):
    """Settings of the MJPEG camera emulator (``--config FILE.yaml``, ``--set key=value``)."""
    host: str = "127.0.0.1"
    port: int = Field(0, ge=0, le=65535)
    fps: float = Field(30.0, gt=0, le=240)
    source: Literal["folder", "video", "render", "bus"] = "render"
    path: str = ""
    loop: bool = True
    jpeg_quality: int = Field(90, ge=10, le=100)
    bus_topic: str = Field("camera/image", description="bus: the CompressedImage topic served "
                           "(HIL: the sim's images remapped, e.g. to sim/camera/image)")


def _encode(img: np.ndarray, quality: int) -> bytes:
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ConfigError(f"could not JPEG-encode an image of shape {img.shape}")
    return buf.tobytes()


def folder_frames(path: str, quality: int, loop: bool) -> Iterator[bytes]:
    """JPEG bytes of each image in ``path`` in name order (JPEGs are passed through as they are)."""
    files = sorted(p for p in Path(path).iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise ConfigError(f"no {'/'.join(IMAGE_SUFFIXES)} images in folder {path!r}")
    frames = []
    for f in files:
        if f.suffix.lower() in (".jpg", ".jpeg"):
            frames.append(f.read_bytes())
        else:
            img = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
            if img is None:
                raise ConfigError(f"cannot read image {f}")
            frames.append(_encode(img, quality))
    while True:
        yield from frames
        if not loop:
            return


def video_frames(path: str, quality: int, loop: bool) -> Iterator[bytes]:
    """Frames of a video file, decoded by OpenCV and JPEG-encoded, looped."""
    if not Path(path).is_file():
        raise ConfigError(f"no video file {path!r}")
    while True:
        cap = cv2.VideoCapture(path)
        n = 0
        while True:
            ok, img = cap.read()
            if not ok:
                break
            n += 1
            yield _encode(img, quality)
        cap.release()
        if n == 0:
            raise ConfigError(f"OpenCV decoded no frame from {path!r}")
        if not loop:
            return


def render_frames(s: CameraEmulatorSettings) -> Iterator[bytes]:
    """The paper's target by :mod:`tdacm.render` (default 640x480 intrinsics), camera on a 2 cm circle."""
    from tdacm.camera import CameraIntrinsics
    from tdacm.render import look_at, render
    from tdacm.scene import SceneParams, build_scene

    scene = build_scene(SceneParams())
    cam = CameraIntrinsics()
    k = 0
    while True:
        a = 2 * math.pi * k / (10 * s.fps)
        eye = [0.02 * math.cos(a), -0.4, 1.0 + 0.02 * math.sin(a)]
        yield _encode(render(scene, cam, look_at(eye, [0.0, 0.0, 1.0])), s.jpeg_quality)
        k += 1


class FrameHub:
    """The latest JPEG and its index; clients wait on it. Paced by :meth:`run`."""

    def __init__(self) -> None:
        self.cond = threading.Condition()
        self.jpeg = b""
        self.index = 0
        self.clients = 0
        self.parts_sent = 0
        self.stuck = False  # test hook: re-send the last frame with a new index
        self.started = time.monotonic()

    def publish(self, jpeg: bytes) -> None:
        with self.cond:
            if not (self.stuck and self.jpeg):
                self.jpeg = jpeg
            self.index += 1
            self.cond.notify_all()

    def wait_next(self, after: int, timeout: float) -> tuple[int, bytes] | None:
        with self.cond:
            if not self.cond.wait_for(lambda: self.index > after, timeout):
                return None
            return self.index, self.jpeg


def pace(hub: FrameHub, frames: Iterator[bytes], fps: float, stop: threading.Event) -> None:
    """Publish one frame every 1/fps s on an absolute schedule (no drift under load)."""
    t0 = time.monotonic()
    k = 0
    for jpeg in frames:
        if stop.is_set():
            return
        hub.publish(jpeg)
        k += 1
        delay = t0 + k / fps - time.monotonic()
        if delay > 0:
            stop.wait(delay)
        elif delay < -1.0:   # far behind: restart the schedule rather than burst a second of video
            t0, k = time.monotonic(), 0


def _make_handler(hub: FrameHub, stop: threading.Event) -> type[BaseHTTPRequestHandler]:
    class Handler(BaseHTTPRequestHandler):
        protocol_version = "HTTP/1.0"

        def log_message(self, fmt: str, *args: object) -> None:
            log.debug("http: " + fmt, *args)

        def do_GET(self) -> None:
            if self.path in ("/", "/stream.mjpg", "/video"):
                self._stream()
            elif self.path == "/snapshot.jpg":
                got = hub.wait_next(0, 2.0)
                if got is None:
                    self.send_error(503, "no frame yet")
                    return
                self.send_response(200)
                self.send_header("Content-Type", "image/jpeg")
                self.send_header("Content-Length", str(len(got[1])))
                self.end_headers()
                self.wfile.write(got[1])
            elif self.path.startswith("/tdacm/fault"):
                q = parse_qs(urlparse(self.path).query)
                if "stuck" in q:
                    hub.stuck = q["stuck"][-1] in ("1", "true")
                body = json.dumps({"stuck": hub.stuck}).encode()
                self.send_response(200)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)
            elif self.path == "/stats":
                el = max(time.monotonic() - hub.started, 1e-9)
                body = json.dumps({"frames": hub.index, "fps": hub.index / el,
                                   "clients": hub.clients, "parts_sent": hub.parts_sent}).encode()
                self.send_response(200)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)
            else:
                self.send_error(404)

        def _stream(self) -> None:
            self.send_response(200)
            self.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
            self.send_header("Cache-Control", "no-cache, private")
            self.send_header("Pragma", "no-cache")
            self.end_headers()
            hub.clients += 1
            last = hub.index - 1 if hub.index else 0
            try:
                while not stop.is_set():
                    got = hub.wait_next(last, 1.0)
                    if got is None:
                        continue
                    last, jpeg = got
                    head = (f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\n"
                            f"Content-Length: {len(jpeg)}\r\nX-Frame-Index: {last}\r\n\r\n")
                    self.wfile.write(head.encode() + jpeg + b"\r\n")
                    hub.parts_sent += 1
            except (TimeoutError, BrokenPipeError, ConnectionResetError):
                pass
            finally:
                hub.clients -= 1

    return Handler


def serve(s: CameraEmulatorSettings, hub: FrameHub, frames: Iterator[bytes],
          stop: threading.Event) -> tuple[ThreadingHTTPServer, threading.Thread]:
    """Start the pacer and the HTTP server; print the port line. Returns (server, pacer)."""
    server = ThreadingHTTPServer((s.host, s.port), _make_handler(hub, stop))
    server.daemon_threads = True
    pacer = threading.Thread(target=pace, args=(hub, frames, s.fps, stop), daemon=True)
    pacer.start()
    threading.Thread(target=server.serve_forever, args=(0.05,), daemon=True).start()
    port = server.server_address[1]
    print(json.dumps({"emulator": "camera", "port": port,
                      "url": f"http://{s.host}:{port}/stream.mjpg"}), flush=True)
    log.info("MJPEG camera on http://%s:%d/stream.mjpg (%s, %.0f fps)", s.host, port, s.source,
             s.fps)
    return server, pacer


class CameraEmulatorService(Service[CameraEmulatorSettings]):
    """The emulator on the bus: serves ``camera/image`` as MJPEG (hardware-in-the-loop)."""

    name = "camera_emulator"
    settings_type = CameraEmulatorSettings

    def setup(self) -> None:
        self.jpeg = b""
        self.subscribe(self.settings.bus_topic, CompressedImage, self.on_image, queue=1,
                       stale_after_s=1.0)
        self.hub = FrameHub()
        self.server, _ = serve(self.settings, self.hub, self.frames(), self.stopping)

    def on_image(self, m: CompressedImage) -> None:
        if m.format.lower() in ("jpeg", "jpg"):
            self.jpeg = m.data
            return
        img = cv2.imdecode(np.frombuffer(m.data, np.uint8), cv2.IMREAD_UNCHANGED)
        if img is None:
            self.health.count("undecodable_images")
            return
        self.jpeg = _encode(img, self.settings.jpeg_quality)

    def frames(self) -> Iterator[bytes]:
        while not self.stopping.is_set():
            if self.jpeg:
                yield self.jpeg
            else:
                self.stopping.wait(0.01)

    def teardown(self) -> None:
        self.server.shutdown()
        self.server.server_close()


def _standalone(s: CameraEmulatorSettings) -> int:
    stop = threading.Event()
    if s.source == "folder":
        frames = folder_frames(s.path, s.jpeg_quality, s.loop)
    elif s.source == "video":
        frames = video_frames(s.path, s.jpeg_quality, s.loop)
    else:
        frames = render_frames(s)
    try:
        first = next(frames)   # fail now, with the reason, if the source is unusable
    except (ConfigError, StopIteration) as e:
        log.error("camera source %s: %s", s.source, e or "no frame")
        return EXIT_CONFIG
    hub = FrameHub()
    server, pacer = serve(s, hub, itertools.chain([first], frames), stop)
    signalled = StopSignal()  # the handler only notes it (services/runtime/signals.py)
    try:
        while not signalled.wait(0.5):
            if not pacer.is_alive():
                log.info("source exhausted")
                break
    finally:
        stop.set()
        server.shutdown()
        server.server_close()
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """``tdacm run vision.camera_emulator [--config F] [--set k=v]``; ``source=bus`` joins the bus."""
    return emulator_main("vision.camera_emulator", CameraEmulatorService, argv, _standalone,
                         instance="camera_emulator")


if __name__ == "__main__":
    sys.exit(main())
