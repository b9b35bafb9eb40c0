"""The full-rate sensor/command stream of the stack, synthesised: for recorder tests and benchmarks.

Rates as on the aircraft: 1 kHz ``force/wrench``, 1 kHz ``arm/cmd``, 100 Hz ``mocap/pose``,
30 Hz ``camera/image`` (a real ~45 KB JPEG). `full_stream` yields them in stamp order;
``tdacm run recorder.fullstream`` publishes them on the bus at that rate.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from google.protobuf.message import Message

from schemas import arm_pb2, codec, force_pb2

WRENCH_HZ = 1000
COMMAND_HZ = 1000
POSE_HZ = 100
IMAGE_HZ = 30
JPEG_TARGET_BYTES = 45_000


def make_jpeg(rng: np.random.Generator, target_bytes: int = JPEG_TARGET_BYTES) -> bytes:
    """A 640x480 JPEG of smooth noise + edges whose size is close to `target_bytes`."""
    import cv2  # opencv is a core dependency; imported here to keep module import light

    base = rng.normal(128, 40, (60, 80)).astype(np.float32)
    img = cv2.resize(base, (640, 480), interpolation=cv2.INTER_CUBIC)
    img += rng.normal(0, 6, img.shape).astype(np.float32)
    cv2.line(img, (100, 400), (540, 80), 255, 3)
    u8 = np.clip(img, 0, 255).astype(np.uint8)
    best = b""
    for q in range(95, 10, -5):
        ok, buf = cv2.imencode(".jpg", u8, [cv2.IMWRITE_JPEG_QUALITY, q])
        if not ok:
            raise RuntimeError("cv2.imencode failed")
        best = buf.tobytes()
        if len(best) <= target_bytes:
            break
    return best


def wrench(stamp_ns: int, k: int) -> force_pb2.WrenchStamped:
    F = codec.Wrench(angular=(0.01 * math.sin(k * 1e-3), 0.02 * math.cos(k * 1e-3), 0.0),
                     linear=(0.0, 0.0, -2.5 + 0.1 * math.sin(k * 7e-3)))
    return codec.wrench_stamped(stamp_ns, F, "ft", device_seq=k)


def arm_command(stamp_ns: int, k: int) -> arm_pb2.ArmCommand:
    return codec.arm_command(stamp_ns, arm_pb2.ArmCommand.STRAIN_RATE,
                             [0.1 * math.sin(k * 1e-3 + i) for i in range(4)])


def pose(stamp_ns: int, k: int) -> FrameTransforms:
    m = FrameTransforms()
    for name, off in (("uav", 0.0), ("wall", 1.0)):
        t = m.transforms.add()
        t.timestamp.seconds, t.timestamp.nanos = divmod(stamp_ns, 1_000_000_000)
        t.parent_frame_id = "world"
        t.child_frame_id = name
        t.translation.x = off + 0.01 * math.sin(k * 0.01)
        t.translation.y = 0.0
        t.translation.z = 1.5
        t.rotation.w = 1.0
    return m


def image(stamp_ns: int, jpeg: bytes) -> CompressedImage:
    m = CompressedImage()
    m.timestamp.seconds, m.timestamp.nanos = divmod(stamp_ns, 1_000_000_000)
    m.frame_id = "camera"
    m.format = "jpeg"
    m.data = jpeg
    return m


@dataclass(frozen=True)
class StreamItem:
    topic: str
    stamp_ns: int
    msg: Message


def full_stream(duration_s: float, t0_ns: int = 1_000_000_000, seed: int = 0,
                n_jpegs: int = 4) -> Iterator[StreamItem]:
    """The full stream over `duration_s`, in stamp order (ties: wrench, cmd, pose, image)."""
    rng = np.random.default_rng(seed)
    jpegs = [make_jpeg(rng) for _ in range(n_jpegs)]
    n_ms = round(duration_s * 1000)
    next_image_ns = 0
    n_img = 0
    for k in range(n_ms):
        dt_ns = k * 1_000_000
        t = t0_ns + dt_ns
        yield StreamItem("force/wrench", t, wrench(t, k))
        yield StreamItem("arm/cmd", t, arm_command(t, k))
        if k % (1000 // POSE_HZ) == 0:
            yield StreamItem("mocap/pose", t, pose(t, k))
        if dt_ns >= next_image_ns:
            yield StreamItem("camera/image", t, image(t, jpegs[n_img % n_jpegs]))
            n_img += 1
            next_image_ns = (n_img * 1_000_000_000) // IMAGE_HZ


def live_rates() -> dict[str, float]:
    """Messages per second of each topic of the full stream."""
    return {"force/wrench": WRENCH_HZ, "arm/cmd": COMMAND_HZ, "mocap/pose": POSE_HZ,
            "camera/image": IMAGE_HZ}
