"""rmw_zenoh's key, token, QoS and attachment formats, and the tdacm -> ROS 2 conversion.

The expected strings are written out here from rmw_zenoh's design doc (ros2/rmw_zenoh
docs/design.md at 2feea92b, "Topic and Service name mapping to Zenoh key expressions", "Graph
Cache", "Publishers"), its examples copied verbatim, not built with the bridge's helpers;
payloads are decoded with a struct-based CDR reader (tests/support/cdr.py) and with rosbags'
deserializer; type hashes are checked against hashes published from ROS 2 Jazzy itself."""

from __future__ import annotations

import math
import struct
from typing import Any

import numpy as np
import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from rosbags.typesys import Stores, get_typestore

from schemas import force_pb2, runtime_pb2
from services.ros2 import convert as cv
from services.ros2 import rmw
from tests.support.cdr import wrench_stamped

JAZZY = get_typestore(Stores.ROS2_JAZZY)

STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
# std_msgs/String: rmw_zenoh's design doc (its demo_nodes_cpp examples); the bridge's six types:
# the RIHS01 table extracted from a Jazzy install (`ros2 topic info -v`) in
# copper-project/copper-rs components/payloads/cu_ros_payloads/all_rihs.md (09fc8632)
PUBLISHED_JAZZY_HASHES = {
    "std_msgs/msg/String": STRING_HASH,
    "geometry_msgs/msg/WrenchStamped": (
        "RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77"
    ),
    "sensor_msgs/msg/CompressedImage": (
        "RIHS01_15640771531571185e2efc8a100baf923961a4d15d5569652e6cb6691e8e371a"
    ),
    "sensor_msgs/msg/CameraInfo": "RIHS01_b3dfd68ff46c9d56c80fd3bd4ed22c7a4ddce8c8348f2f59c299e73118e7e275",
    "geometry_msgs/msg/PoseStamped": (
        "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8"
    ),
    "tf2_msgs/msg/TFMessage": "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
    "diagnostic_msgs/msg/DiagnosticArray": (
        "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e"
    ),
}


@pytest.mark.parametrize("ros_type", sorted(PUBLISHED_JAZZY_HASHES))
def test_rosbags_hash_is_the_jazzy_one(ros_type: str) -> None:
    assert cv.type_hash(ros_type) == PUBLISHED_JAZZY_HASHES[ros_type]


def test_every_bridged_type_has_a_published_hash() -> None:
    assert {t for _, t in cv.ROS_TOPICS} <= set(PUBLISHED_JAZZY_HASHES)


def test_the_design_docs_examples_verbatim() -> None:
    """design.md's demo_nodes_cpp examples, rebuilt from their parts."""
    s = "std_msgs/msg/String"
    assert rmw.topic_keyexpr(0, "/chatter", s, STRING_HASH) == (
        "0/chatter/std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
    )
    assert rmw.topic_keyexpr(0, "/robot1/chatter", s, STRING_HASH) == (
        "0/robot1/chatter/std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
    )
    listener = rmw.Node(2, "aac3178e146ba6f1fc6e6a4085e77f21", 0, "/", "listener")
    assert listener.token() == "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
    talker = rmw.Node(2, "8b20917502ee955ac4476e0266340d5c", 0, "/", "talker")
    assert talker.publisher_token(10, "/chatter", s, STRING_HASH, rmw.Qos(depth=7)) == (
        "@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/"
        "std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18/"
        "::,7:,:,:,,"
    )


def test_key_expression_and_tokens() -> None:
    h = cv.type_hash("geometry_msgs/msg/WrenchStamped")
    assert (
        rmw.topic_keyexpr(0, "/acm1/force/wrench", "geometry_msgs/msg/WrenchStamped", h)
        == f"0/acm1/force/wrench/geometry_msgs::msg::dds_::WrenchStamped_/{h}"
    )
    node = rmw.Node(domain_id=7, zid="a1b2", node_id=0, namespace="/acm1", name="tdacm_bridge")
    assert node.token() == "@ros2_lv/7/a1b2/0/0/NN/%/%acm1/tdacm_bridge"
    assert (
        node.publisher_token(3, "/tf", "tf2_msgs/msg/TFMessage", "RIHS01_x", rmw.Qos())
        == "@ros2_lv/7/a1b2/0/3/MP/%/%acm1/tdacm_bridge/%tf/tf2_msgs::msg::dds_::TFMessage_/"
        "RIHS01_x/::,10:,:,:,,"
    )
    root = rmw.Node(0, "ff", 0, "/", "n")
    assert root.token() == "@ros2_lv/0/ff/0/0/NN/%/%/n"


def test_qos_fields_equal_to_the_default_are_empty() -> None:
    assert rmw.Qos(depth=42).keyexpr() == "::,:,:,:,,"
    # best effort (2), transient local (1), keep all (2), depth 5
    assert rmw.Qos(reliability=2, durability=1, history=2, depth=5).keyexpr() == "2:1:2,5:,:,:,,"


def test_attachment_layout() -> None:
    gid = bytes(range(16))
    raw = rmw.attachment(5, 1_700_000_000_123_456_789, gid)
    # int64 seq, int64 ns, then the GID as a sequence: LEB128 length (16) and the bytes
    assert raw == struct.pack("<qqB16s", 5, 1_700_000_000_123_456_789, 16, gid)
    with pytest.raises(ValueError):
        rmw.attachment(1, 0, b"short")


def test_gid_is_the_xxh3_128_of_the_token_low_half_first() -> None:
    import xxhash

    token = "@ros2_lv/0/ff/0/1/MP/%/%/n/%tf/tf2_msgs::msg::dds_::TFMessage_/RIHS01_x/::,10:,:,:,,"
    d = xxhash.xxh3_128(token.encode()).digest()  # canonical: high 64 bits first, big-endian
    assert rmw.gid(token) == d[8:][::-1] + d[:8][::-1]


def test_wrench_cdr_decodes_independently() -> None:
    m = force_pb2.WrenchStamped()
    m.header.stamp_ns, m.header.frame_id = 12_000_000_345, "ft"
    m.wrench.linear.x, m.wrench.linear.y, m.wrench.linear.z = 0.5, -1.25, -2.5
    m.wrench.angular.x, m.wrench.angular.z = 0.01, -0.03
    [(topic, ros_type, msg)] = cv.Converter().convert("force/wrench", m)
    assert (topic, ros_type) == ("force/wrench", "geometry_msgs/msg/WrenchStamped")
    d = wrench_stamped(cv.serialize(msg, ros_type))
    assert d == {
        "stamp_ns": 12_000_000_345,
        "frame_id": "ft_link",
        "force": (0.5, -1.25, -2.5),
        "torque": (0.01, 0.0, -0.03),
    }


def _frames(*tfs: tuple[str, str, tuple[float, float, float], float, int]) -> FrameTransforms:
    """(parent, child, translation, yaw rad, stamp ns) each."""
    m = FrameTransforms()
    for parent, child, t, yaw, stamp in tfs:
        tf = m.transforms.add(parent_frame_id=parent, child_frame_id=child)
        tf.timestamp.seconds, tf.timestamp.nanos = divmod(stamp, 1_000_000_000)
        tf.translation.x, tf.translation.y, tf.translation.z = t
        tf.rotation.z, tf.rotation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    return m


def _yaw(q: object) -> float:
    return 2 * math.atan2(q.z, q.w)  # type: ignore[attr-defined]


def _pose(conv: cv.Converter) -> Any:
    """The PoseStamped of a vehicle at world (1, 2, 3) m with yaw 0 (facing world x)."""
    out = conv.convert("mocap/pose", _frames(("world", "uav", (1.0, 2.0, 3.0), 0.0, 10**9)))
    return next(m for t, _, m in out if t == "mocap/pose")


def test_an_enu_world_passes_through_as_map() -> None:
    out = cv.Converter(tf_frames_timeout_ns=0).convert(
        "mocap/pose", _frames(("world", "uav", (1.0, 2.0, 3.0), 0.4, 10**9))
    )
    pose = next(m for t, _, m in out if t == "mocap/pose")
    assert pose.header.frame_id == "map"
    p = pose.pose.position
    assert (p.x, p.y, p.z) == pytest.approx((1.0, 2.0, 3.0))
    assert _yaw(pose.pose.orientation) == pytest.approx(0.4)
    tf = next(m for t, _, m in out if t == "/tf").transforms[0]
    assert (tf.header.frame_id, tf.child_frame_id) == ("map", "base_link")


def test_a_flu_world_is_rotated_into_enu() -> None:
    """flu: world x is north, y west. In ENU a point 1 m north is at y = 1, 2 m west at x = -2,
    and a vehicle facing north (yaw 0 in world) has yaw +pi/2 from east."""
    pose = _pose(cv.Converter(world_convention="flu"))
    p = pose.pose.position
    assert (p.x, p.y, p.z) == pytest.approx((-2.0, 1.0, 3.0))
    assert _yaw(pose.pose.orientation) == pytest.approx(math.pi / 2)


def test_ned_on_request() -> None:
    """NED: x north, y east, z down, and the root named map_ned (REP-103's suffix)."""
    ned = _pose(cv.Converter(ros_world="ned"))  # ENU world (1 east, 2 north, 3 up)
    assert ned.header.frame_id == "map_ned"
    p = ned.pose.position
    assert (p.x, p.y, p.z) == pytest.approx((2.0, 1.0, -3.0))
    flu = _pose(cv.Converter(ros_world="ned", world_convention="flu")).pose.position
    assert (flu.x, flu.y, flu.z) == pytest.approx((1.0, -2.0, -3.0))


def test_tf_comes_from_the_tree_while_it_is_live() -> None:
    c = cv.Converter()
    chain = _frames(
        ("world", "uav", (0, 0, 1), 0.0, 10**9),
        ("uav", "arm_base", (0, 0, -0.1), 0.0, 10**9),
        ("arm_base", "tip", (0.3, 0, 0), 0.2, 10**9),
        ("tip", "camera", (0, 0, 0.02), 0.0, 10**9),
        ("tip", "ft", (0, 0, 0), 0.0, 10**9),
    )
    [(topic, _, tree)] = c.convert("tf/frames", chain)
    assert topic == "/tf"
    assert [(t.header.frame_id, t.child_frame_id) for t in tree.transforms] == [
        ("map", "base_link"),
        ("base_link", "arm_base_link"),
        ("arm_base_link", "tip_link"),
        ("tip_link", "camera_optical_frame"),
        ("tip_link", "ft_link"),
    ]
    # below the root nothing is rotated
    assert _yaw(tree.transforms[2].transform.rotation) == pytest.approx(0.2)
    assert tree.transforms[2].transform.translation.x == pytest.approx(0.3)
    mocap = _frames(
        ("world", "uav", (0, 0, 1), 0.0, 10**9 + 10**7), ("world", "tip", (0.3, 0, 0.9), 0.0, 10**9 + 10**7)
    )
    assert [t for t, _, _ in c.convert("mocap/pose", mocap)] == ["mocap/pose"]
    assert c.stats["tf_from_mocap_skipped"] == 1
    late = _frames(("world", "uav", (0, 0, 1), 0.0, 3 * 10**9))  # the tree went quiet
    assert [t for t, _, _ in c.convert("mocap/pose", late)] == ["mocap/pose", "/tf"]


def test_mocap_tf_waits_a_second_for_a_tree() -> None:
    """Without any tree yet, mocap's /tf starts 1 s (of stamps) after its first sample: a
    tf/frames starting within that second is not preceded by map -> tip_link from mocap."""
    c = cv.Converter()
    mocap = [_frames(("world", "uav", (0, 0, 1), 0.0, 10**9 + k * 10**8)) for k in range(12)]
    topics = [[t for t, _, _ in c.convert("mocap/pose", m)] for m in mocap]
    assert topics[:10] == [["mocap/pose"]] * 10  # 0 .. 0.9 s after the first
    assert topics[10:] == [["mocap/pose", "/tf"]] * 2
    c2 = cv.Converter()
    c2.convert("mocap/pose", mocap[0])
    c2.convert("tf/frames", _frames(("world", "uav", (0, 0, 1), 0.0, 10**9 + 5 * 10**8)))
    assert all("/tf" not in [t for t, _, _ in c2.convert("mocap/pose", m)] for m in mocap[1:])


def test_diagnostics_levels() -> None:
    h = runtime_pb2.Health(service="vision", state="running", uptime_s=2.5, loop_load=0.1)
    h.topics.add(topic="camera/image", count=10, rate_hz=30.0)
    c = cv.Converter(hardware_id="acm2")
    [(topic, ros_type, arr)] = c.convert("health/vision", h)
    assert (topic, ros_type) == cv.DIAGNOSTICS
    st = arr.status[0]
    assert (st.level, st.name, st.hardware_id, st.message) == (0, "tdacm/vision", "acm2", "running")
    assert {v.key: v.value for v in st.values}["in.camera/image.rate_hz"] == "30.000"
    h.state = "degraded"
    assert c.convert("health/vision", h)[0][2].status[0].level == 1
    h.faults.add(name="stale_input", active=True)
    st = c.convert("health/vision", h)[0][2].status[0]
    assert (st.level, st.message) == (2, "degraded: stale_input")
    h.ClearField("faults")
    h.state = "starting"
    assert c.convert("health/vision", h)[0][2].status[0].level == 3
    back = JAZZY.deserialize_cdr(cv.serialize(arr, ros_type), ros_type)
    assert back.status[0].name == "tdacm/vision"


def test_camera_info_fields_one_to_one() -> None:
    from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration

    from tdacm.camera import CameraIntrinsics, to_camera_info

    cal = CameraCalibration(frame_id="camera", **to_camera_info(CameraIntrinsics()))
    [(_, ros_type, ci)] = cv.Converter().convert("camera/info", cal)
    back = JAZZY.deserialize_cdr(cv.serialize(ci, ros_type), ros_type)
    assert back.header.frame_id == "camera_optical_frame"
    assert (back.width, back.height, back.distortion_model) == (cal.width, cal.height, "plumb_bob")
    for ours, theirs in ((cal.K, back.k), (cal.D, back.d), (cal.R, back.r), (cal.P, back.p)):
        np.testing.assert_array_equal(theirs, list(ours))


def test_the_bridge_is_opt_in_in_the_sim_stack() -> None:
    from services.cli.compose import load_stack
    from tests.support.procs import REPO

    assert "ros2" not in load_stack(REPO / "deploy/sim.yaml").services
    spec = load_stack(REPO / "deploy/sim.yaml", profiles=["ros2"]).services["ros2"]
    assert spec.argv[:3] == ["tdacm", "run", "ros2"] and spec.depends_on == ["router"]
