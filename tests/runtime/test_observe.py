"""services.runtime.observe: the observers' (viewer, ROS 2 bridge) stamp decimation, and
schemas.codec.stamp_ns, which it reads, on each kind of bus message."""

from __future__ import annotations

from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

from schemas import codec, force_pb2, runtime_pb2
from services.runtime.observe import StampDecimator

MS = 1_000_000


def _wrench(t_ns: int) -> force_pb2.WrenchStamped:
    return codec.wrench_stamped(t_ns, codec.Wrench.zero())


def test_stamp_of_each_kind_of_message() -> None:
    assert codec.stamp_ns(_wrench(-5)) == -5
    img = codec.image(3 * 10**9 + 7, b"", "jpeg")
    assert codec.stamp_ns(img) == 3 * 10**9 + 7 == img.timestamp.ToNanoseconds()
    assert codec.stamp_ns(codec.frame_transforms(42, {"uav": [[1, 0, 0, 0], [0, 1, 0, 0],
                                                              [0, 0, 1, 0], [0, 0, 0, 1]]})) == 42
    assert codec.stamp_ns(FrameTransforms()) == 0  # no transform, no stamp
    h = runtime_pb2.Health()
    h.header.stamp_ns = 9
    assert codec.stamp_ns(h) == 9


def test_one_sample_per_period_of_stamp_time_per_topic() -> None:
    d = StampDecimator({"force/wrench": 10 * MS, "camera/image": 0})
    kept = [t for t in range(0, 50 * MS, MS) if not d.skip("force/wrench", _wrench(t))]
    assert kept == [0, 10 * MS, 20 * MS, 30 * MS, 40 * MS]
    # a topic without a period (or with 0) keeps every sample
    assert not any(d.skip("camera/image", CompressedImage()) for _ in range(3))
    assert not any(d.skip("vision/lines", _wrench(0)) for _ in range(3))


def test_a_stamp_that_goes_back_starts_over() -> None:
    d = StampDecimator({"force/wrench": 10 * MS})
    assert not d.skip("force/wrench", _wrench(100 * MS))
    assert d.skip("force/wrench", _wrench(105 * MS))
    assert not d.skip("force/wrench", _wrench(1 * MS))  # a replay restarted
    assert d.skip("force/wrench", _wrench(2 * MS))
