"""services/runtime/wire.py: a publisher's encoding is upb's, bytes for bytes, on images either
side of the large-payload cut and on types it must leave to upb."""

from __future__ import annotations

import numpy as np
import pytest
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

from schemas import force_pb2
from services.runtime.wire import LARGE, large_field, serialize


def _data(n: int, seed: int) -> bytes:
    return np.random.default_rng(seed).integers(0, 256, size=n, dtype=np.uint8).tobytes()


@pytest.mark.parametrize("n", [0, 10, LARGE - 1, LARGE, 640 * 480 * 3, 3 << 20])
def test_raw_image_bytes_are_upbs(n: int) -> None:
    m = RawImage(width=640, height=480, encoding="rgb8", step=1920, data=_data(n, n), frame_id="cam")
    m.timestamp.seconds, m.timestamp.nanos = 12, 345
    assert serialize(m) == m.SerializeToString()
    back = RawImage()
    back.ParseFromString(serialize(m))
    assert back == m


@pytest.mark.parametrize(
    "fields", [{}, {"format": "rgb8"}, {"frame_id": "cam"}, {"format": "jpeg", "frame_id": "c", "ts": True},
               {"format": "", "ts_empty": True}]
)
def test_compressed_image_bytes_are_upbs(fields: dict) -> None:
    m = CompressedImage(data=_data(640 * 480 * 3, 1))
    if "format" in fields:
        m.format = fields["format"]
    if "frame_id" in fields:
        m.frame_id = fields["frame_id"]
    if fields.get("ts"):
        m.timestamp.seconds = 7
    if fields.get("ts_empty"):  # present and all zero: upb encodes it as an empty message
        m.timestamp.SetInParent()
    assert serialize(m) == m.SerializeToString()


def test_types_without_one_bytes_field_stay_with_upb() -> None:
    assert large_field(force_pb2.WrenchStamped.DESCRIPTOR) is None
    assert large_field(RawImage.DESCRIPTOR) == ("data", 6, bytes([6 << 3 | 2]))
    w = force_pb2.WrenchStamped()
    w.wrench.linear.z = 2.5
    assert serialize(w) == w.SerializeToString()
