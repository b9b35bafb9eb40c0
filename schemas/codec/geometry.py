"""The geometry wire types (schemas/common.proto, Foxglove's FrameTransform, protobuf's Timestamp)
<-> numpy and :mod:`tdacm.spatial`.

``decode_*`` reads a message into new float64 arrays (or a :class:`~tdacm.spatial.Twist` /
:class:`~tdacm.spatial.Wrench`). With ``finite=True`` (the default) a NaN or an infinity raises
``DecodeError`` naming the field and its values; ``finite=False`` passes it through, for the
safety supervisor, which trips on it itself. ``encode_*`` fills a (sub)message in place, as
protobuf wants for nested fields, and raises ``ShapeError`` on a wrong shape; it writes
non-finite values as given (a subscriber's runtime rejects them, counted as ``invalid``).

Quaternions are scalar-last (x, y, z, w) as on the wire and in :mod:`tdacm.quat`; a pose decodes
to its parts as sent (no normalisation, so a value read is the value written);
:func:`decode_rotation` and the ``*_matrix`` decoders normalise first.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from google.protobuf.timestamp_pb2 import Timestamp
from numpy.typing import ArrayLike, NDArray

from schemas import common_pb2
from tdacm.errors import DecodeError, ShapeError
from tdacm.quat import R_to_quat, quat_to_R
from tdacm.spatial import Twist, Wrench

Array = NDArray[np.float64]
NS_PER_S = 1_000_000_000

QUAT_MIN_NORM = 1e-12
"""A quaternion shorter than this has no direction: it is rejected, not normalised."""


def _finite(what: str, values: tuple[float, ...]) -> None:
    for v in values:
        if not math.isfinite(v):
            raise DecodeError(f"non-finite {what}: {list(values)}")


def _shaped(what: str, a: ArrayLike, n: int) -> Array:
    v = np.asarray(a, dtype=np.float64)
    if v.shape != (n,):
        raise ShapeError(f"{what}: expected a ({n},) vector, got shape {v.shape}")
    return v


# ---------------------------------------------------------------------------------- vectors
def decode_vector3(v: Any, *, finite: bool = True, what: str = "Vector3") -> Array:
    """``Vector3`` (or any message with x, y, z) -> (3,) float64, in the message's unit."""
    xyz = (v.x, v.y, v.z)
    if finite:
        _finite(what, xyz)
    return np.array(xyz, dtype=np.float64)


def encode_vector3(out: Any, a: ArrayLike) -> None:
    """(3,) -> ``out.x, out.y, out.z``."""
    out.x, out.y, out.z = _shaped("Vector3", a, 3).tolist()  # Python floats, the same bits


def decode_quaternion(q: Any, *, finite: bool = True, what: str = "Quaternion") -> Array:
    """``Quaternion`` -> (4,) (x, y, z, w) as sent (not normalised)."""
    xyzw = (q.x, q.y, q.z, q.w)
    if finite:
        _finite(what, xyzw)
    return np.array(xyzw, dtype=np.float64)


def encode_quaternion(out: Any, q: ArrayLike) -> None:
    """(4,) (x, y, z, w) -> ``out``."""
    out.x, out.y, out.z, out.w = _shaped("Quaternion", q, 4).tolist()


def decode_rotation(q: Any) -> Array:
    """``Quaternion`` of any non-zero length -> (3, 3) rotation, normalised first; a zero or
    non-finite quaternion raises ``DecodeError`` (it names no rotation)."""
    v = decode_quaternion(q, finite=False)
    n = float(np.linalg.norm(v))
    if not math.isfinite(n) or n < QUAT_MIN_NORM:
        raise DecodeError(f"quaternion must be finite and non-zero, got {tuple(v.tolist())}")
    return quat_to_R(v / n)


def _matrix(R: Array, p: Array) -> Array:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def pose_parts(T: ArrayLike) -> tuple[Array, Array]:
    """(4, 4) pose -> (position (3,), quaternion (4,) x, y, z, w with w >= 0)."""
    M = np.asarray(T, dtype=np.float64)
    if M.shape != (4, 4):
        raise ShapeError(f"pose: expected a (4, 4) matrix, got shape {M.shape}")
    return M[:3, 3].copy(), R_to_quat(M[:3, :3])


# ---------------------------------------------------------------------------------- poses
def decode_pose(p: common_pb2.Pose, *, finite: bool = True) -> tuple[Array, Array]:
    """``Pose`` -> (position (3,) m, quaternion (4,) x, y, z, w as sent)."""
    return (decode_vector3(p.position, finite=finite, what="Pose.position"),
            decode_quaternion(p.orientation, finite=finite, what="Pose.orientation"))


def decode_pose_matrix(p: common_pb2.Pose) -> Array:
    """``Pose`` -> (4, 4) ``T``, the rotation normalised (:func:`decode_rotation`)."""
    return _matrix(decode_rotation(p.orientation),
                   decode_vector3(p.position, what="Pose.position"))


def encode_pose(out: common_pb2.Pose, position: ArrayLike, quaternion: ArrayLike) -> None:
    """Position (3,) m and quaternion (4,) (x, y, z, w) -> ``Pose``."""
    encode_vector3(out.position, position)
    encode_quaternion(out.orientation, quaternion)


def encode_pose_matrix(out: common_pb2.Pose, T: ArrayLike) -> None:
    """(4, 4) ``T`` -> ``Pose`` (:func:`pose_parts`)."""
    encode_pose(out, *pose_parts(T))


def decode_transform(tf: FrameTransform, *, finite: bool = True) -> tuple[Array, Array]:
    """Foxglove ``FrameTransform`` -> (translation (3,) m, rotation (4,) x, y, z, w as sent)."""
    return (decode_vector3(tf.translation, finite=finite, what="FrameTransform.translation"),
            decode_quaternion(tf.rotation, finite=finite, what="FrameTransform.rotation"))


def decode_transform_matrix(tf: FrameTransform) -> Array:
    """Foxglove ``FrameTransform`` -> (4, 4) ``T_parent_child``, the rotation normalised."""
    return _matrix(decode_rotation(tf.rotation),
                   decode_vector3(tf.translation, what="FrameTransform.translation"))


def encode_transform(tf: FrameTransform, t_ns: int, translation: ArrayLike,
                     quaternion: ArrayLike) -> None:
    """Stamp ``t_ns`` (ns), translation (3,) m and rotation (4,) (x, y, z, w) -> ``tf``."""
    encode_timestamp(tf.timestamp, t_ns)
    encode_vector3(tf.translation, translation)
    encode_quaternion(tf.rotation, quaternion)


# ---------------------------------------------------------------------------------- twists, wrenches
def _six(what: str, m: Any, finite: bool) -> Array:
    # one new (6,) array, the sub-messages read once: the 1 kHz path (force/wrench, read by the
    # controller, safety, the recorder) costs no more than reading the fields by hand did
    w, v = m.angular, m.linear
    c = (w.x, w.y, w.z, v.x, v.y, v.z)
    ok = math.isfinite
    if finite and not (ok(c[0]) and ok(c[1]) and ok(c[2]) and ok(c[3]) and ok(c[4])
                       and ok(c[5])):
        bad_angular = not all(map(ok, c[:3]))
        raise DecodeError(f"non-finite {what}.{'angular' if bad_angular else 'linear'}: "
                          f"{list(c[:3] if bad_angular else c[3:])}")
    return np.array(c, dtype=np.float64)


def _put(out: Any, s: Twist | Wrench) -> None:
    ax, ay, az, lx, ly, lz = s.as_tuple()
    w, v = out.angular, out.linear
    w.x, w.y, w.z = ax, ay, az
    v.x, v.y, v.z = lx, ly, lz


def decode_twist(m: common_pb2.Twist, *, finite: bool = True) -> Twist:
    """``Twist`` -> :class:`~tdacm.spatial.Twist` (rad/s, m/s)."""
    return Twist.adopt(_six("Twist", m, finite))


def decode_twist_vector(m: common_pb2.Twist, *, finite: bool = True) -> Array:
    """``Twist`` -> the (6,) ``[w; v]`` (rad/s, m/s), a new writable array."""
    return _six("Twist", m, finite)


def encode_twist(out: common_pb2.Twist, tw: Twist) -> None:
    """:class:`~tdacm.spatial.Twist` -> ``Twist``."""
    _put(out, tw)


def decode_wrench(m: common_pb2.Wrench, *, finite: bool = True) -> Wrench:
    """``Wrench`` -> :class:`~tdacm.spatial.Wrench` (torque N m, force N)."""
    return Wrench.adopt(_six("Wrench", m, finite))


def decode_wrench_vector(m: common_pb2.Wrench, *, finite: bool = True) -> Array:
    """``Wrench`` -> the (6,) ``[m; f]`` (N m, N) of the paper's ``F_f``, a new writable array:
    ``decode_wrench(m).as_vector()`` without the value type, for the 1 kHz consumers."""
    return _six("Wrench", m, finite)


def encode_wrench(out: common_pb2.Wrench, w: Wrench) -> None:
    """:class:`~tdacm.spatial.Wrench` -> ``Wrench``."""
    _put(out, w)


def encode_wrench_tuple(out: common_pb2.Wrench, w: tuple[float, ...]) -> None:
    """``(m_x, m_y, m_z, f_x, f_y, f_z)`` (N m, N) as Python floats -> ``Wrench``: the 1 kHz
    producers' path (the force service's RDT records), without a value type or an array."""
    a, f = out.angular, out.linear
    a.x, a.y, a.z, f.x, f.y, f.z = w


# ---------------------------------------------------------------------------------- time
def decode_timestamp(ts: Timestamp) -> int:
    """protobuf ``Timestamp`` (Foxglove's ``timestamp``) -> int ns."""
    return int(ts.seconds) * NS_PER_S + int(ts.nanos)


def stamp_ns(msg: Any) -> int:
    """The stamp of any bus message, int ns: a tdacm header's ``stamp_ns``, a Foxglove
    message's ``timestamp``, or a ``FrameTransforms``' first transform's; 0 if it has none."""
    if hasattr(msg, "header"):
        return int(msg.header.stamp_ns)
    if hasattr(msg, "timestamp"):
        return decode_timestamp(msg.timestamp)
    if hasattr(msg, "transforms") and len(msg.transforms):
        return decode_timestamp(msg.transforms[0].timestamp)
    return 0


def encode_timestamp(ts: Timestamp, t_ns: int) -> None:
    """int ns -> ``Timestamp`` (``nanos`` in [0, 1e9), so a negative stamp has seconds < 0)."""
    ts.seconds, ts.nanos = divmod(int(t_ns), NS_PER_S)


def encode_header(h: common_pb2.Header, t_ns: int, frame_id: str) -> None:
    """The sensing stamp (int ns, the run's clock) and frame of a tdacm header; ``seq`` is the
    runtime's (its publisher fills it)."""
    h.stamp_ns, h.frame_id = int(t_ns), frame_id


__all__ = [
    "decode_pose", "decode_pose_matrix", "decode_quaternion", "decode_rotation",
    "decode_timestamp", "decode_transform", "decode_transform_matrix", "decode_twist",
    "decode_twist_vector", "decode_vector3", "decode_wrench", "decode_wrench_vector",
    "encode_header", "encode_pose", "encode_pose_matrix", "encode_quaternion",
    "encode_timestamp", "encode_transform", "encode_twist", "encode_vector3", "encode_wrench",
    "pose_parts", "stamp_ns",
]
