"""Frame sources of the vision service: V4L2 camera, video file, image folder, MJPEG-over-HTTP.

Each source is read on its own thread by the service; :class:`LatestFrame` hands the newest
frame to the processing loop and counts the frames it overwrote (drops), so a slow consumer
always works on the newest frame.

V4L2 follows the order the driver needs (FACTS.md, "Camera"): open with ``CAP_V4L2``, set the
fourcc (MJPG) **before** width, height and fps, set ``CAP_PROP_BUFFERSIZE`` to 1, then read every
property back; :func:`check_properties` lists the mismatches, which the service reports on
health. OpenCV reads ``multipart/x-mixed-replace`` MJPEG streams over HTTP through its FFmpeg
backend.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from tdacm.errors import ConfigError

log = logging.getLogger("tdacm.vision.sources")

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".pgm", ".ppm", ".tif", ".tiff")
PROP_TOL = 1e-3


@dataclass(frozen=True)
class Frame:
    """One captured image: ``image`` uint8 (H, W[, 3]) BGR, ``stamp_ns`` on the service clock at
    capture, ``seq`` the source's frame counter (from 0)."""

    image: NDArray[np.uint8]
    stamp_ns: int
    seq: int


class LatestFrame:
    """A one-slot, thread-safe mailbox: ``put`` replaces an unconsumed frame (a drop)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._frame: Frame | None = None

    def put(self, frame: Frame) -> bool:
        """Store ``frame``; returns True when it replaced one never taken (count it a drop)."""
        with self._lock:
            dropped = self._frame is not None
            self._frame = frame
            return dropped

    def take(self) -> Frame | None:
        with self._lock:
            f, self._frame = self._frame, None
            return f


def fourcc_code(fourcc: str) -> int:
    if len(fourcc) != 4:
        raise ConfigError(f"fourcc: expected 4 characters, got {fourcc!r}")
    return int(cv2.VideoWriter.fourcc(*fourcc))


def fourcc_text(code: float) -> str:
    c = int(code)
    return "".join(chr((c >> (8 * k)) & 0xFF) for k in range(4))


def check_properties(cap: cv2.VideoCapture, wanted: dict[int, float]) -> list[str]:
    """Read back each property set on ``cap``; one line per value the device did not take."""
    names = {cv2.CAP_PROP_FOURCC: "fourcc", cv2.CAP_PROP_FRAME_WIDTH: "width",
             cv2.CAP_PROP_FRAME_HEIGHT: "height", cv2.CAP_PROP_FPS: "fps",
             cv2.CAP_PROP_BUFFERSIZE: "buffersize"}
    out = []
    for prop, value in wanted.items():
        got = cap.get(prop)
        if prop == cv2.CAP_PROP_FOURCC:
            if int(got) != int(value):
                out.append(f"fourcc: asked {fourcc_text(value)!r}, got {fourcc_text(got)!r}")
        elif abs(got - value) > PROP_TOL * max(1.0, abs(value)):
            out.append(f"{names.get(prop, str(prop))}: asked {value:g}, got {got:g}")
    return out


def open_v4l2(device: str, width: int, height: int, fps: float,
              fourcc: str = "MJPG") -> tuple[cv2.VideoCapture, list[str]]:
    """Open a V4L2 camera in the order that works; returns it and the property mismatches."""
    dev: int | str = int(device) if device.isdigit() else device
    cap = cv2.VideoCapture(dev, cv2.CAP_V4L2)
    if not cap.isOpened():
        raise ConfigError(f"cannot open V4L2 device {device!r}")
    wanted = {cv2.CAP_PROP_FOURCC: float(fourcc_code(fourcc)),
              cv2.CAP_PROP_FRAME_WIDTH: float(width), cv2.CAP_PROP_FRAME_HEIGHT: float(height),
              cv2.CAP_PROP_FPS: float(fps), cv2.CAP_PROP_BUFFERSIZE: 1.0}
    for prop, value in wanted.items():  # dict order: fourcc first, as the driver needs
        cap.set(prop, value)
    return cap, check_properties(cap, wanted)


class CaptureReader:
    """``read() -> image | None`` (None = end of stream) over a ``cv2.VideoCapture``."""

    def __init__(self, cap: cv2.VideoCapture, what: str) -> None:
        if not cap.isOpened():
            raise ConfigError(f"cannot open {what}")
        self.cap = cap
        self.what = what
        fps = cap.get(cv2.CAP_PROP_FPS)
        self.native_fps = float(fps) if fps and np.isfinite(fps) and fps > 0 else 0.0

    def read(self) -> NDArray[np.uint8] | None:
        ok, img = self.cap.read()
        return img if ok and img is not None else None

    def rewind(self) -> bool:
        return bool(self.cap.set(cv2.CAP_PROP_POS_FRAMES, 0))

    def close(self) -> None:
        self.cap.release()


class FolderReader:
    """Images of a folder in name order; an unreadable file raises ConfigError on read."""

    def __init__(self, folder: str) -> None:
        p = Path(folder)
        if not p.is_dir():
            raise ConfigError(f"image folder {folder!r} does not exist")
        self.files = sorted(f for f in p.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES)
        if not self.files:
            raise ConfigError(f"image folder {folder!r} holds no images ({IMAGE_SUFFIXES})")
        self.native_fps = 0.0
        self._i = 0

    def read(self) -> NDArray[np.uint8] | None:
        if self._i >= len(self.files):
            return None
        f = self.files[self._i]
        self._i += 1
        img = cv2.imread(str(f), cv2.IMREAD_COLOR)
        if img is None:
            raise ConfigError(f"cannot decode image {f}")
        return img

    def rewind(self) -> bool:
        self._i = 0
        return True

    def close(self) -> None:
        pass


def open_reader(kind: str, device: str, path: str, url: str, width: int, height: int,
                fps: float, fourcc: str) -> tuple[CaptureReader | FolderReader, list[str]]:
    """The reader for a source kind (v4l2, video, folder, http) and its setting mismatches."""
    if kind == "v4l2":
        cap, mismatches = open_v4l2(device, width, height, fps, fourcc)
        return CaptureReader(cap, f"V4L2 device {device}"), mismatches
    if kind == "video":
        if not Path(path).is_file():
            raise ConfigError(f"video file {path!r} does not exist")
        return CaptureReader(cv2.VideoCapture(path), f"video {path}"), []
    if kind == "folder":
        return FolderReader(path), []
    if kind == "http":
        if not url.startswith(("http://", "https://")):
            raise ConfigError(f"url: expected http:// or https://, got {url!r}")
        return CaptureReader(cv2.VideoCapture(url, cv2.CAP_FFMPEG), f"stream {url}"), []
    raise ConfigError(f"unknown source kind {kind!r}")


def decode_image(data: bytes) -> NDArray[np.uint8] | None:
    """JPEG/PNG bytes -> BGR or grey uint8 image; None if the bytes are not an image."""
    if not data:
        return None
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None or img.dtype != np.uint8:
        return None
    if img.ndim == 3 and img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
    return img


def encode_jpeg(image: NDArray[np.uint8], quality: int) -> bytes:
    ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ConfigError("JPEG encoding failed")
    return buf.tobytes()
