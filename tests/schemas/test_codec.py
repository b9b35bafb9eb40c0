"""schemas.codec: every wire type round-trips through the bytes bit-exactly, the parts land in
the named fields, and a NaN or a wrong shape is a clear error (DecodeError / ShapeError)."""

from __future__ import annotations

import math
from typing import TypeVar

import numpy as np
import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from google.protobuf.message import Message
from google.protobuf.timestamp_pb2 import Timestamp
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from schemas import arm_pb2, codec, common_pb2, force_pb2, sim_pb2, vehicle_pb2, vision_pb2
from tdacm.errors import DecodeError, ShapeError
from tdacm.quat import quat_to_R
from tdacm.spatial import Twist, Wrench

FINITE = st.floats(allow_nan=False, allow_infinity=False, width=64)
V3 = arrays(np.float64, (3,), elements=FINITE)
V4 = arrays(np.float64, (4,), elements=FINITE)
SIX = arrays(np.float64, (6,), elements=FINITE)
STAMP = st.integers(min_value=-(2**62), max_value=2**62)
M = TypeVar("M", bound=Message)
ROT_TOL = 8 * np.finfo(float).eps
"""A rotation rebuilt from its quaternion matches to a few ulp per entry."""


def _wire(m: M) -> M:
    """Through the bytes, as a subscriber sees it."""
    out = type(m)()
    out.ParseFromString(m.SerializeToString())
    return out


def _unit_quat(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


# ---------------------------------------------------------------------------------- geometry
@given(V3, V4)
def test_vector_quaternion_pose_round_trip(p: np.ndarray, q: np.ndarray) -> None:
    m = common_pb2.Pose()
    codec.encode_pose(m, p, q)
    p2, q2 = codec.decode_pose(_wire(m))
    np.testing.assert_array_equal(p2, p)
    np.testing.assert_array_equal(q2, q)  # as sent: not normalised
    assert (m.position.x, m.position.z, m.orientation.x, m.orientation.w) == (p[0], p[2], q[0], q[3])


@given(SIX)
def test_twist_and_wrench_round_trip_into_named_fields(xi: np.ndarray) -> None:
    tw, F = Twist.from_vector(xi), Wrench.from_vector(xi)
    mt, mw = common_pb2.Twist(), common_pb2.Wrench()
    codec.encode_twist(mt, tw)
    codec.encode_wrench(mw, F)
    assert codec.decode_twist(_wire(mt)) == tw
    assert codec.decode_wrench(_wire(mw)) == F
    # the wire's named fields, independently of the codec: angular = the first three
    assert [mw.angular.x, mw.angular.y, mw.angular.z] == xi[:3].tolist()
    assert [mt.linear.x, mt.linear.y, mt.linear.z] == xi[3:].tolist()
    # the tuple encoder of the 1 kHz producers writes the same message
    mw2 = common_pb2.Wrench()
    codec.encode_wrench_tuple(mw2, tuple(xi.tolist()))
    assert mw2.SerializeToString() == mw.SerializeToString()
    # the vector decoders (the 1 kHz path) give the same bits, in a new writable array each
    for vec, typed, m in ((codec.decode_wrench_vector, codec.decode_wrench, mw),
                          (codec.decode_twist_vector, codec.decode_twist, mt)):
        a = vec(_wire(m))
        assert a.dtype == np.float64 and a.tobytes() == typed(m).as_vector().tobytes()
        assert a.flags.writeable and a is not vec(m)


@given(STAMP)
def test_timestamp_and_header_round_trip(t_ns: int) -> None:
    ts = Timestamp()
    codec.encode_timestamp(ts, t_ns)
    assert 0 <= ts.nanos < 1_000_000_000
    assert codec.decode_timestamp(_wire(ts)) == t_ns
    if -(2**62) < t_ns < 2**62:  # protobuf's own conversion, where it is defined
        assert ts.ToNanoseconds() == t_ns
    h = common_pb2.Header()
    codec.encode_header(h, t_ns, "tip")
    assert (_wire(h).stamp_ns, h.frame_id) == (t_ns, "tip")


def test_pose_matrix_round_trips_to_rounding() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = quat_to_R(_unit_quat(rng)), rng.normal(size=3)
        m = common_pb2.Pose()
        codec.encode_pose_matrix(m, T)
        T2 = codec.decode_pose_matrix(_wire(m))
        np.testing.assert_array_equal(T2[:3, 3], T[:3, 3])
        np.testing.assert_allclose(T2[:3, :3], T[:3, :3], atol=ROT_TOL, rtol=0)
        np.testing.assert_array_equal(T2[3], [0.0, 0.0, 0.0, 1.0])
        assert m.orientation.w >= 0.0  # the sign convention of tdacm.quat.R_to_quat


def test_transforms_round_trip() -> None:
    rng = np.random.default_rng(4)
    poses = {}
    for name in ("uav", "tip", "camera"):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = quat_to_R(_unit_quat(rng)), rng.normal(size=3)
        poses[name] = T
    m = _wire(codec.frame_transforms(1_500_000_123, poses, parent="world"))
    assert [tf.child_frame_id for tf in m.transforms] == list(poses)
    for tf in m.transforms:
        assert tf.parent_frame_id == "world"
        assert codec.decode_timestamp(tf.timestamp) == 1_500_000_123
        T = codec.decode_transform_matrix(tf)
        np.testing.assert_array_equal(T[:3, 3], poses[tf.child_frame_id][:3, 3])
        np.testing.assert_allclose(T[:3, :3], poses[tf.child_frame_id][:3, :3], atol=ROT_TOL)
        t, q = codec.decode_transform(tf)
        np.testing.assert_array_equal(t, poses[tf.child_frame_id][:3, 3])
        assert q.shape == (4,)


def test_rotation_normalises_and_refuses_no_direction() -> None:
    q = common_pb2.Quaternion(x=0.0, y=0.0, z=2.0, w=2.0)  # 90 deg about z, length 2 sqrt 2
    np.testing.assert_allclose(codec.decode_rotation(q), [[0, -1, 0], [1, 0, 0], [0, 0, 1]],
                               atol=ROT_TOL)
    for bad in (common_pb2.Quaternion(), common_pb2.Quaternion(w=math.nan)):
        with pytest.raises(DecodeError, match="quaternion must be finite and non-zero"):
            codec.decode_rotation(bad)


# ---------------------------------------------------------------------------------- NaN and shapes
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_nonfinite_values_raise_naming_the_field(bad: float) -> None:
    w = common_pb2.Wrench()
    w.linear.y = bad
    with pytest.raises(DecodeError, match=r"non-finite Wrench\.linear: \[0\.0, (nan|inf|-inf), 0\.0\]"):
        codec.decode_wrench(w)
    with pytest.raises(DecodeError, match=r"non-finite Wrench\.linear"):
        codec.decode_wrench_vector(w)
    codec.decode_wrench(w.__class__(angular=w.angular))  # the angular part alone is fine
    t = common_pb2.Twist()
    t.angular.z = bad
    with pytest.raises(DecodeError, match=r"Twist\.angular"):
        codec.decode_twist(t)
    p = common_pb2.Pose()
    p.orientation.x = bad
    with pytest.raises(DecodeError, match=r"Pose\.orientation"):
        codec.decode_pose(p)
    a = arm_pb2.ArmState(q=[0.0, bad], q_dot=[0.0, 0.0])
    with pytest.raises(DecodeError, match=r"ArmState\.q:"):
        codec.decode_arm_state(a)
    lf = vision_pb2.LineFeatures()
    lf.lines.add(id=0, theta=0.1, rho=bad)
    with pytest.raises(DecodeError, match=r"LineFeatures"):
        codec.decode_lines(lf)


def test_finite_false_passes_nonfinite_values_through() -> None:
    w = common_pb2.Wrench()
    w.linear.x = math.nan
    F = codec.decode_wrench(w, finite=False)  # the safety supervisor trips on it itself
    assert math.isnan(F.as_vector()[3]) and not F.is_finite()
    assert math.isnan(codec.decode_wrench_vector(w, finite=False)[3])
    a = codec.decode_arm_state(arm_pb2.ArmState(q=[math.inf], q_dot=[0.0]), finite=False)
    assert a.q.tolist() == [math.inf]


@pytest.mark.parametrize("n", [2, 5, 6])
def test_wrong_shapes_raise_what_was_expected(n: int) -> None:
    with pytest.raises(ShapeError, match=rf"Vector3: expected a \(3,\) vector, got shape \({n},\)"):
        codec.encode_vector3(common_pb2.Vector3(), np.zeros(n))
    with pytest.raises(ShapeError, match=r"Quaternion: expected a \(4,\) vector"):
        codec.encode_quaternion(common_pb2.Quaternion(), np.zeros(n))
    with pytest.raises(ShapeError, match=r"pose: expected a \(4, 4\) matrix"):
        codec.pose_parts(np.eye(n))
    with pytest.raises(ShapeError, match=r"expected q_dot like q"):
        codec.arm_state(0, np.zeros(n), np.zeros(n - 1), [], [], [])
    with pytest.raises(ShapeError, match=r"expected q_dot like q"):
        codec.decode_arm_state(arm_pb2.ArmState(q=[0.0] * n, q_dot=[0.0]))


# ---------------------------------------------------------------------------------- messages
@given(STAMP, SIX, st.integers(0, 2**32 - 1), st.integers(0, 2**64 - 1))
def test_wrench_stamped_round_trip(t_ns: int, xi: np.ndarray, status: int, seq: int) -> None:
    m = _wire(codec.wrench_stamped(t_ns, Wrench.from_vector(xi), "tip", status, seq))
    assert isinstance(m, force_pb2.WrenchStamped)
    assert (m.header.stamp_ns, m.header.frame_id, m.status, m.device_seq) == (t_ns, "tip", status, seq)
    np.testing.assert_array_equal(codec.decode_wrench(m.wrench).as_vector(), xi)


@given(STAMP, V3, V4, SIX, V3, st.booleans())
def test_vehicle_state_round_trip(t_ns: int, p: np.ndarray, q: np.ndarray, xi: np.ndarray,
                                  v_w: np.ndarray, armed: bool) -> None:
    m = _wire(codec.vehicle_state(t_ns, p, q, Twist.from_vector(xi), v_w, mode="POSCTL",
                                  armed=armed, offboard=not armed, link_ok=True,
                                  battery_voltage=15.2))
    assert (m.header.stamp_ns, m.header.frame_id, m.mode, m.armed, m.offboard, m.link_ok,
            m.battery_voltage) == (t_ns, "world", "POSCTL", armed, not armed, True, 15.2)
    p2, q2 = codec.decode_pose(m.pose)
    np.testing.assert_array_equal(p2, p)
    np.testing.assert_array_equal(q2, q)
    np.testing.assert_array_equal(codec.decode_twist(m.twist).as_vector(), xi)
    np.testing.assert_array_equal(codec.decode_vector3(m.velocity_world), v_w)


@given(STAMP, V3, FINITE, st.booleans())
def test_vehicle_command_round_trip(t_ns: int, v: np.ndarray, yaw_rate: float, hold: bool) -> None:
    m = _wire(codec.vehicle_command(t_ns, v, yaw_rate, hold=hold,
                                    frame=vehicle_pb2.VehicleCommand.BODY))
    assert (m.header.stamp_ns, m.yaw_rate, m.hold, m.frame) == (
        t_ns, yaw_rate, hold, vehicle_pb2.VehicleCommand.BODY)
    np.testing.assert_array_equal(codec.decode_vector3(m.velocity), v)


@given(STAMP, st.integers(0, 8).flatmap(lambda n: st.tuples(
    *(arrays(np.float64, (n,), elements=FINITE) for _ in range(2)))),
       arrays(np.float64, (4,), elements=st.floats(-1e300, 1e300)), st.integers(0, 2**32 - 1))
def test_arm_state_round_trip(t_ns: int, qs: tuple[np.ndarray, np.ndarray], tendons: np.ndarray,
                              fault: int) -> None:
    q, q_dot = qs
    m = _wire(codec.arm_state(t_ns, q, q_dot, tendons, -tendons, 2 * tendons, fault))
    a = codec.decode_arm_state(m)
    assert (a.stamp_ns, a.fault, m.header.frame_id) == (t_ns, fault, "arm_base")
    for got, want in ((a.q, q), (a.q_dot, q_dot), (a.tendon_length, tendons),
                      (a.tendon_velocity, -tendons), (a.tendon_tension, 2 * tendons)):
        np.testing.assert_array_equal(got, want)
        assert got.dtype == np.float64


@given(st.lists(st.tuples(st.integers(0, 2**32 - 1), FINITE, FINITE), max_size=8), STAMP)
def test_lines_decode_to_the_feature_rows(rows: list[tuple[int, float, float]], t_ns: int) -> None:
    m = vision_pb2.LineFeatures()
    m.header.stamp_ns = t_ns
    for i, theta, rho in rows:
        m.lines.add(id=i, theta=theta, rho=rho)
    ls = codec.decode_lines(_wire(m))
    assert ls.stamp_ns == t_ns and ls.ids == tuple(r[0] for r in rows)
    assert ls.s.shape == (len(rows), 2)
    assert ls.s_flat.tolist() == [v for r in rows for v in r[1:]]  # s = [theta_1, rho_1, ...]


def test_sim_truth_backbone_and_clock() -> None:
    m = sim_pb2.SimTruth()
    pts = np.arange(12.0).reshape(4, 3)
    for p in pts:
        codec.encode_vector3(m.backbone.add(), p)
    np.testing.assert_array_equal(codec.decode_backbone(_wire(m)), pts)
    assert codec.decode_backbone(sim_pb2.SimTruth()).shape == (0, 3)
    c = _wire(codec.clock(42, 0.5))
    assert (c.header.stamp_ns, c.rate) == (42, 0.5)
    img = _wire(codec.image(-1, b"\xff\xd8", "jpeg"))
    assert (codec.decode_timestamp(img.timestamp), img.data, img.frame_id) == (-1, b"\xff\xd8",
                                                                                "camera")


def test_frame_transforms_is_the_foxglove_type() -> None:
    assert isinstance(codec.frame_transforms(0, {}), FrameTransforms)


@given(STAMP, arrays(np.float64, st.integers(0, 8), elements=FINITE))
def test_arm_command_round_trip(t_ns: int, values: np.ndarray) -> None:
    m = _wire(codec.arm_command(t_ns, arm_pb2.ArmCommand.STRAIN_RATE, values))
    assert (m.header.stamp_ns, m.header.frame_id, m.mode) == (t_ns, "arm_base",
                                                              arm_pb2.ArmCommand.STRAIN_RATE)
    assert list(m.values) == values.tolist()


def test_a_hold_command_leaves_the_velocity_unset() -> None:
    m = codec.vehicle_command(5, None, hold=True)
    assert m.hold and not m.HasField("velocity")
    assert codec.vehicle_command(5, np.zeros(3)).HasField("velocity")
