"""`tdacm run ros2` on a real router, seen as a ROS 2 node running rmw_zenoh would see it: a
Zenoh subscriber on ``0/**`` gets every republished topic, each sample's key names its type and
that type's RIHS01 hash (rosbags' hash of the Jazzy definition), its payload decodes with
rosbags and (the wrench) with an independent CDR reader, its attachment is rmw_zenoh's; the
node's and the publishers' liveliness tokens answer a liveliness query in rmw_zenoh's format."""

from __future__ import annotations

import math
import queue
import struct
import time
from collections import defaultdict
from typing import Any

import numpy as np
import pytest
import xxhash
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from rosbags.typesys import Stores, get_typestore

from schemas import force_pb2, runtime_pb2
from services.recorder.synthetic import image, make_jpeg
from tests.support.bus import Bus
from tests.support.cdr import BY_TYPE, wrench_stamped
from tests.support.rmw_peer import BRIDGED, RosSide, parse_key

JAZZY = get_typestore(Stores.ROS2_JAZZY)


@pytest.fixture
def ros(zenoh_router: str) -> Any:
    r = RosSide(zenoh_router)
    yield r
    r.close()


def _wait_tokens(ros: RosSide, n: int, timeout: float = 60.0) -> set[str]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        toks = ros.tokens()
        if len(toks) >= n:
            return toks
        time.sleep(0.5)
    raise TimeoutError(f"fewer than {n} @ros2_lv tokens after {timeout} s: {ros.tokens()}")


def _tree(stamp_ns: int) -> FrameTransforms:
    m = FrameTransforms()
    for parent, child, x in (
        ("world", "uav", 0.0),
        ("uav", "arm_base", 0.0),
        ("arm_base", "tip", 0.3),
        ("tip", "camera", 0.0),
        ("tip", "ft", 0.0),
    ):
        tf = m.transforms.add(parent_frame_id=parent, child_frame_id=child)
        tf.timestamp.seconds, tf.timestamp.nanos = divmod(stamp_ns, 1_000_000_000)
        tf.translation.x, tf.rotation.w = x, 1.0
    return m


def _check_tokens(tokens: set[str]) -> dict[str, str]:
    """The node's and each publisher's token in the documented format; ROS topic -> token."""
    [node] = [t for t in tokens if "/NN/" in t]
    zid = node.split("/")[2]
    # @ros2_lv/<domain>/<zid>/<nid>/<id>/NN/<enclave>/<namespace>/<name>, '/' as '%'
    assert node == f"@ros2_lv/0/{zid}/0/0/NN/%/%acm1/tdacm_bridge"
    pubs = {}
    for t in tokens - {node}:
        parts = t.split("/")
        assert parts[:4] == ["@ros2_lv", "0", zid, "0"], t
        assert parts[5:9] == ["MP", "%", "%acm1", "tdacm_bridge"], t
        topic = parts[9].replace("%", "/")
        pubs[topic] = t
        ros_type = BRIDGED[topic]
        pkg, _, name = ros_type.split("/")
        # QoS: fields equal to rmw_zenoh's default empty; images best effort (2), depth 10
        qos = "2::,10:,:,:,," if "CompressedImage" in ros_type else "::,10:,:,:,,"
        assert parts[10:] == [f"{pkg}::msg::dds_::{name}_", JAZZY.hash_rihs01(ros_type), qos], t
    assert set(pubs) == set(BRIDGED)
    return pubs


def _publish_inputs(bus: Bus, t0: int) -> bytes:
    """One of each input (20 wrenches), in our own types; returns the JPEG sent."""
    cal = CameraCalibration(frame_id="camera", width=640, height=480, distortion_model="plumb_bob")
    cal.D.extend([0.0] * 5)
    cal.K.extend([500, 0, 320, 0, 500, 240, 0, 0, 1])
    cal.R.extend([1, 0, 0, 0, 1, 0, 0, 0, 1])
    cal.P.extend([500, 0, 320, 0, 0, 500, 240, 0, 0, 0, 1, 0])
    bus.publish("camera/info", cal)
    jpeg = make_jpeg(np.random.default_rng(0))
    bus.publish("camera/image", image(t0, jpeg))
    for k in range(20):
        w = force_pb2.WrenchStamped()
        w.header.stamp_ns, w.header.frame_id = t0 + k * 1_000_000, "ft"
        w.wrench.linear.z, w.wrench.angular.x = -0.1 * k, 0.001 * k
        bus.publish("force/wrench", w)
    mocap = FrameTransforms()
    tf = mocap.transforms.add(parent_frame_id="world", child_frame_id="uav")
    tf.timestamp.seconds, tf.timestamp.nanos = divmod(t0, 1_000_000_000)
    tf.translation.x, tf.translation.y, tf.translation.z = 1.0, 0.0, 2.0
    tf.rotation.w = 1.0
    bus.publish("mocap/pose", mocap)
    bus.publish("tf/frames", _tree(t0 + 50_000_000))
    return jpeg


Got = dict[str, list[tuple[Any, bytes, bytes]]]


def _collect(ros: RosSide, timeout: float = 60.0) -> Got:
    """(rosbags-decoded message, payload, attachment) per ROS topic, every key checked."""
    got: Got = defaultdict(list)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and (
        set(got) != set(BRIDGED) or len(got["/tf"]) < 1 or len(got["/acm1/force/wrench"]) < 20
    ):
        try:
            k, payload, att = ros.samples.get(timeout=0.5)
        except queue.Empty:
            continue
        topic, ros_type, h = parse_key(k)
        assert BRIDGED[topic] == ros_type and h == JAZZY.hash_rihs01(ros_type)
        assert att is not None, f"{k}: no attachment (rmw_zenoh drops such samples)"
        BY_TYPE[ros_type](payload)  # well-formed to the independent reader too
        got[topic].append((JAZZY.deserialize_cdr(payload, ros_type), payload, att))
    return got


def _check_attachments(wr: list[tuple[Any, bytes, bytes]], token: str, t0: int) -> None:
    """int64 sequence from 1, int64 system time (ns), then the GID as a 16-byte sequence equal
    to the XXH3-128 (low half first, little-endian) of the publisher's token."""
    seqs, stamps, gids = [], [], set()
    for _, _, att in wr:
        assert len(att) == 33
        seq, ts, n, g = struct.unpack("<qqB16s", att)
        assert n == 16
        seqs.append(seq)
        stamps.append(ts)
        gids.add(g)
    assert seqs == list(range(1, 21))
    assert all(t0 - 10**9 < t < time.time_ns() + 10**9 for t in stamps)
    assert gids == {xxhash.xxh3_128_intdigest(token.encode()).to_bytes(16, "little")}


def _check_payloads(got: Got, t0: int, jpeg: bytes) -> None:
    """The wrench with an independent CDR reader, the rest with rosbags."""
    d = wrench_stamped(got["/acm1/force/wrench"][7][1])
    assert d["stamp_ns"] == t0 + 7_000_000 and d["frame_id"] == "ft_link"
    assert d["force"] == (0.0, 0.0, -0.1 * 7) and d["torque"] == (0.001 * 7, 0.0, 0.0)
    img = got["/acm1/camera/image_raw/compressed"][0][0]
    assert img.format == "jpeg" and bytes(img.data) == jpeg
    assert got["/acm1/camera/camera_info"][0][0].k[0] == 500.0
    pose = got["/acm1/mocap/pose"][0][0]
    assert pose.header.frame_id == "map"
    # an ENU world (the default) passes through: 1 m east, 2 m up, facing east
    p, q = pose.pose.position, pose.pose.orientation
    assert (p.x, p.y, p.z) == pytest.approx((1.0, 0.0, 2.0))
    assert 2 * math.atan2(q.z, q.w) == pytest.approx(0.0)
    frames = {(t.header.frame_id, t.child_frame_id) for m, _, _ in got["/tf"] for t in m.transforms}
    assert {
        ("map", "base_link"),
        ("base_link", "arm_base_link"),
        ("arm_base_link", "tip_link"),
        ("tip_link", "camera_optical_frame"),
        ("tip_link", "ft_link"),
    } <= frames
    names = {s.name for m, _, _ in got["/diagnostics"] for s in m.status}
    assert names & {"tdacm/ros2", "tdacm/router"}  # health/* of the stack, its own included


@pytest.mark.slow
def test_ros2_node_sees_and_decodes_the_bridge(run_service: Any, bus: Bus, ros: RosSide) -> None:
    proc = run_service("ros2")
    pubs = _check_tokens(_wait_tokens(ros, 1 + len(BRIDGED)))
    t0 = time.time_ns()
    jpeg = _publish_inputs(bus, t0)
    got = _collect(ros)
    assert set(got) == set(BRIDGED), proc.output()
    _check_attachments(got["/acm1/force/wrench"], pubs["/acm1/force/wrench"], t0)
    _check_payloads(got, t0, jpeg)
    assert proc.stop() == 0, proc.output()


def _fault(h: runtime_pb2.Health, name: str) -> str | None:
    return next((f.detail for f in h.faults if f.name == name and f.active), None)


@pytest.mark.slow
def test_bad_input_is_counted_reported_and_not_republished(run_service: Any, bus: Bus, ros: RosSide) -> None:
    """A CameraCalibration whose K has 3 entries and a mocap pose with a zero quaternion: no
    ROS message (a CameraInfo needs 9, tf2 refuses a zero rotation), the ``bad_input`` fault on
    health/ros2 names both (not a trip fault), and it clears once both convert again."""
    proc = run_service("ros2")
    _wait_tokens(ros, 1 + len(BRIDGED))
    health = bus.subscribe("health/ros2", runtime_pb2.Health)
    bad_info = CameraCalibration(frame_id="camera", width=640, height=480, K=[500.0, 0.0, 320.0])
    bad_pose = FrameTransforms()
    tf = bad_pose.transforms.add(parent_frame_id="world", child_frame_id="uav")
    tf.translation.x = 5.0  # rotation left all zero
    deadline = time.monotonic() + 30.0
    while True:  # repeated: the first put of a fresh publisher may be lost
        bus.publish("camera/info", bad_info)
        bus.publish("mocap/pose", bad_pose)
        try:
            h = health.get(timeout=1.0)
        except queue.Empty:
            h = None
        detail = _fault(h, "bad_input") if h is not None else None
        if detail and "camera/info" in detail and "mocap/pose" in detail:
            break
        assert time.monotonic() < deadline, proc.output()
    assert "zero quaternion" in detail and "SerdeError" in detail
    assert h.counters["bad_input.camera/info"] >= 1 and h.counters["bad_input.mocap/pose"] >= 1
    _publish_inputs(bus, time.time_ns())  # good ones of each
    cleared = bus.wait_for("health/ros2", runtime_pb2.Health, lambda m: _fault(m, "bad_input") is None, 15.0)
    assert cleared.state == "running"
    got: dict[str, list[Any]] = defaultdict(list)
    while not ros.samples.empty():
        k, payload, _ = ros.samples.get()
        topic, ros_type, _ = parse_key(k)
        got[topic].append(JAZZY.deserialize_cdr(payload, ros_type))
    # only the good ones came out: 9-entry K, the pose at x = 1 m, never the 5 m one
    assert got["/acm1/camera/camera_info"] and all(len(m.k) == 9 for m in got["/acm1/camera/camera_info"])
    assert [m.pose.position.x for m in got["/acm1/mocap/pose"]] == pytest.approx([1.0])
    assert proc.stop() == 0, proc.output()
