"""The bridge's CDR payloads, one per bridged type, decoded by tests/support/cdr.py (written from
the CDR rules and the .msg definitions, not from rosbags) and checked field by field against the
tdacm message they came from."""

from __future__ import annotations

import math
import struct

import pytest
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

from schemas import runtime_pb2
from services.ros2 import convert as cv
from tests.support import cdr

STAMP = 1_734_000_123_456_789_012


def _payloads(topic: str, msg: object, conv: cv.Converter | None = None) -> dict[str, bytes]:
    """ROS topic -> CDR of what the bridge publishes for one of our messages."""
    out = (conv or cv.Converter()).convert(topic, msg)
    return {t: cv.serialize(m, ros_type) for t, ros_type, m in out}


def test_compressed_image() -> None:
    jpeg = bytes(range(256)) * 7 + b"\xff\xd9"  # an odd length: no padding after the data
    m = CompressedImage(frame_id="camera", format="jpeg", data=jpeg)
    m.timestamp.seconds, m.timestamp.nanos = divmod(STAMP, 1_000_000_000)
    d = cdr.compressed_image(_payloads("camera/image", m)["camera/image_raw/compressed"])
    assert d == {"stamp_ns": STAMP, "frame_id": "camera_optical_frame", "format": "jpeg", "data": jpeg}


def test_camera_info() -> None:
    m = CameraCalibration(
        frame_id="camera",
        width=640,
        height=480,
        distortion_model="plumb_bob",
        D=[0.1, -0.2, 0.001, 0.002, 0.03],
        K=[600.0, 0, 319.5, 0, 610.0, 239.5, 0, 0, 1],
        R=[1, 0, 0, 0, 1, 0, 0, 0, 1],
        P=[600.0, 0, 319.5, 0, 0, 610.0, 239.5, 0, 0, 0, 1, 0],
    )
    m.timestamp.seconds, m.timestamp.nanos = divmod(STAMP, 1_000_000_000)
    d = cdr.camera_info(_payloads("camera/info", m)["camera/camera_info"])
    assert (d["stamp_ns"], d["frame_id"], d["height"], d["width"]) == (
        STAMP,
        "camera_optical_frame",
        480,
        640,
    )
    assert d["distortion_model"] == "plumb_bob"
    assert (d["d"], d["k"], d["r"], d["p"]) == (tuple(m.D), tuple(m.K), tuple(m.R), tuple(m.P))
    assert d["binning"] == (0, 0) and d["roi"] == (0, 0, 0, 0, False)


def _transforms(*rows: tuple[str, str, tuple[float, float, float], float]) -> FrameTransforms:
    m = FrameTransforms()
    for parent, child, t, yaw in rows:
        tf = m.transforms.add(parent_frame_id=parent, child_frame_id=child)
        tf.timestamp.seconds, tf.timestamp.nanos = divmod(STAMP, 1_000_000_000)
        tf.translation.x, tf.translation.y, tf.translation.z = t
        tf.rotation.z, tf.rotation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    return m


def test_pose_stamped_and_tf_from_mocap() -> None:
    """flu world (x north, y west) -> ENU map: (1, 2, 3) is 2 m west (x = -2), 1 m north
    (y = 1); a yaw of 0.3 rad from north is pi/2 + 0.3 from east."""
    flu = cv.Converter(world_convention="flu", tf_frames_timeout_ns=0)  # no wait for a tree
    out = _payloads("mocap/pose", _transforms(("world", "uav", (1.0, 2.0, 3.0), 0.3)), flu)
    pose = cdr.pose_stamped(out["mocap/pose"])
    assert (pose["stamp_ns"], pose["frame_id"]) == (STAMP, "map")
    assert pose["position"] == pytest.approx((-2.0, 1.0, 3.0), abs=1e-12)
    qx, qy, qz, qw = pose["orientation"]
    assert (qx, qy) == pytest.approx((0.0, 0.0), abs=1e-12)
    assert 2 * math.atan2(qz, qw) == pytest.approx(math.pi / 2 + 0.3)
    [tf] = cdr.tf_message(out["/tf"])
    assert (tf["frame_id"], tf["child_frame_id"]) == ("map", "base_link")
    assert tf["translation"] == pytest.approx(pose["position"]) and tf["rotation"] == pose["orientation"]


def test_tf_tree_keeps_everything_below_the_root() -> None:
    tree = _transforms(
        ("world", "uav", (0.0, 0.0, 1.5), 0.0),
        ("uav", "arm_base", (0.05, 0.0, -0.1), 0.0),
        ("arm_base", "tip", (0.3, 0.01, 0.0), 0.2),
        ("tip", "camera", (0.0, 0.0, 0.02), -1.0),
        ("tip", "ft", (0.0, 0.0, 0.0), 0.0),
    )
    rows = cdr.tf_message(_payloads("tf/frames", tree)["/tf"])
    assert [(r["frame_id"], r["child_frame_id"]) for r in rows] == [
        ("map", "base_link"),
        ("base_link", "arm_base_link"),
        ("arm_base_link", "tip_link"),
        ("tip_link", "camera_optical_frame"),
        ("tip_link", "ft_link"),
    ]
    for src, r in zip(tree.transforms[1:], rows[1:], strict=True):
        assert r["stamp_ns"] == STAMP
        assert r["translation"] == (src.translation.x, src.translation.y, src.translation.z)
        assert r["rotation"] == (src.rotation.x, src.rotation.y, src.rotation.z, src.rotation.w)


def test_diagnostic_array() -> None:
    h = runtime_pb2.Health(service="force", state="degraded", uptime_s=12.5, loop_load=0.25)
    h.header.stamp_ns = STAMP
    h.counters["rdt_gaps"] = 7
    h.topics.add(topic="force/wrench", output=True, count=1000, rate_hz=999.5, drops=2)
    h.faults.add(name="stale_input", active=True, detail="no RDT for 0.2 s")
    h.faults.add(name="old_fault", active=False)
    d = cdr.diagnostic_array(_payloads("health/force", h, cv.Converter(hardware_id="acm7"))["/diagnostics"])
    assert (d["stamp_ns"], d["frame_id"]) == (STAMP, "")
    [st] = d["status"]
    assert (st["level"], st["name"], st["message"], st["hardware_id"]) == (
        2,
        "tdacm/force",
        "degraded: stale_input",
        "acm7",
    )
    assert st["values"] == {
        "state": "degraded",
        "uptime_s": "12.500",
        "loop_load": "0.2500",
        "counter.rdt_gaps": "7",
        "out.force/wrench.count": "1000",
        "out.force/wrench.rate_hz": "999.500",
        "out.force/wrench.drops": "2",
        "out.force/wrench.stale": "false",
        "fault.stale_input": "no RDT for 0.2 s",
    }


def test_the_reader_refuses_what_is_not_cdr() -> None:
    good = _payloads("mocap/pose", _transforms(("world", "uav", (0.0, 0.0, 0.0), 0.0)))["mocap/pose"]
    with pytest.raises(ValueError, match="header"):
        cdr.pose_stamped(b"\x00\x00\x00\x00" + good[4:])  # big-endian CDR is not what we write
    with pytest.raises(ValueError, match="left"):
        cdr.pose_stamped(good + b"\x00" * 8)
    with pytest.raises(struct.error):  # short
        cdr.pose_stamped(good[:-8])
