"""tdacm messages -> ROS 2 messages (rosbags' Jazzy types), for the live bridge and the rosbag2
export alike: one `Converter` is the whole mapping (docs/ros2.md has the tables).

Frames (REP-103/105, the table of docs/notation.md): our frame names map to ROS names
(`FRAMES`: ``world`` -> ``map``, ``uav`` -> ``base_link``, ``camera`` ->
``camera_optical_frame``, ``ft`` -> ``ft_link``, ...). Our ``world`` is ENU (x east, y north,
z up) unless a deploy says otherwise, so by default it passes through as ``map``. A site whose
world is aligned otherwise sets ``world_convention`` as for the vehicle service (``flu``: world
x north, y west): a transform or pose whose parent is ``world`` is then rotated into ENU; with
``ros_world="ned"`` it is rotated into NED instead, and the root gets REP-103's ``_ned`` suffix.
Everything below the root (body, arm, camera, sensor) keeps its axes: ``uav`` is FLU like
``base_link``, our ``camera`` is already optical (z forward, x right, y down), so only the root
transform changes. The conversion is the bridge's own; the core and the bus keep their frames.

Times: ``header.stamp_ns`` (the run's clock) -> ``builtin_interfaces/Time``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from rosbags.typesys import Stores, get_typestore

from schemas import codec
from tdacm.devices.mavlink_frames import R_ned_world
from tdacm.quat import R_to_quat, unit_quat_to_R

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
T = TYPESTORE.types

FRAMES: dict[str, str] = {
    "world": "map",
    "uav": "base_link",
    "arm_base": "arm_base_link",
    "tip": "tip_link",
    "camera": "camera_optical_frame",
    "ft": "ft_link",
}
"""Our frame -> its ROS name (REP-105 for the vehicle; ``*_optical_frame`` for the camera)."""

# ROS topics, relative to the bridge's namespace unless absolute (REP-105's /tf, the
# diagnostics aggregator's /diagnostics; image_transport's <base>/compressed + camera_info)
WRENCH = ("force/wrench", "geometry_msgs/msg/WrenchStamped")
IMAGE = ("camera/image_raw/compressed", "sensor_msgs/msg/CompressedImage")
INFO = ("camera/camera_info", "sensor_msgs/msg/CameraInfo")
POSE = ("mocap/pose", "geometry_msgs/msg/PoseStamped")
TF = ("/tf", "tf2_msgs/msg/TFMessage")
DIAGNOSTICS = ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")
ROS_TOPICS = (WRENCH, IMAGE, INFO, POSE, TF, DIAGNOSTICS)

BEST_EFFORT_TYPES = frozenset({IMAGE[1]})
"""Published best effort (image_transport's sensor-data QoS); the rest reliable, all volatile,
keep last."""

SOURCES = ("force/wrench", "camera/image", "camera/info", "mocap/pose", "tf/frames", "health/*")
"""Our topics the bridge reads (``health/*``: every service's health)."""

R_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])

# diagnostic_msgs/DiagnosticStatus levels
OK, WARN, ERROR, STALE = 0, 1, 2, 3

Out = tuple[str, str, Any]
"""(ROS topic, ROS type, rosbags message)."""


def ros_time(stamp_ns: int) -> Any:
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)


def header(stamp_ns: int, frame_id: str) -> Any:
    return T["std_msgs/msg/Header"](stamp=ros_time(stamp_ns), frame_id=frame_id)


def vector3(v: Any) -> Any:
    return T["geometry_msgs/msg/Vector3"](x=float(v.x), y=float(v.y), z=float(v.z))


def quaternion(q: np.ndarray) -> Any:
    return T["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))


def diagnostic_level(health: Any) -> int:
    """ERROR with an active fault, WARN while degraded, STALE while starting or stopping."""
    if any(f.active for f in health.faults):
        return ERROR
    if health.state == "running":
        return OK
    return WARN if health.state == "degraded" else STALE


@dataclass
class Converter:
    """Our messages -> ``(ros_topic, ros_type, message)`` lists (`convert`).

    ``/tf`` comes from ``tf/frames`` (the whole tree) while that topic is live (a tree stamped
    within ``tf_frames_timeout_ns`` of the newest mocap sample), else from ``mocap/pose``: both
    name the tip, and a frame must have one parent. Mocap's transforms wait that long after the
    first mocap sample too, so that a tree which starts a little later is not preceded by
    mocap's ``map -> tip_link``. ``mocap/pose``'s `pose_child` is always republished as a
    PoseStamped in the world frame.
    """

    world_frame: Literal["map", "odom"] = "map"
    world_convention: Literal["flu", "enu"] = "enu"
    ros_world: Literal["enu", "ned"] = "enu"
    pose_child: str = "uav"
    hardware_id: str = "acm1"
    frames: dict[str, str] = field(default_factory=dict)
    tf_frames_timeout_ns: int = 1_000_000_000
    stats: dict[str, int] = field(default_factory=dict)
    _last_tree_ns: int | None = None
    _first_mocap_ns: int | None = None

    def __post_init__(self) -> None:
        self.names = {**FRAMES, **self.frames}
        root = self.world_frame + ("_ned" if self.ros_world == "ned" else "")
        self.names["world"] = self.frames.get("world", root)
        R_ned_w = R_ned_world(self.world_convention)
        self.R_ros_world = R_ned_w if self.ros_world == "ned" else R_ENU_NED @ R_ned_w
        # an ENU world into an ENU map is the identity: skip the 100 Hz rotation work
        self._rotate_root = not np.array_equal(self.R_ros_world, np.eye(3))
        self._handlers: dict[str, Callable[[Any], list[Out]]] = {
            "force/wrench": self.wrench,
            "camera/image": self.image,
            "camera/info": self.info,
            "mocap/pose": self.mocap,
            "tf/frames": self.tree,
        }

    def frame(self, ours: str) -> str:
        """The ROS name of one of our frames (unknown names pass through)."""
        return self.names.get(ours, ours)

    def convert(self, topic: str, msg: Any) -> list[Out]:
        """The ROS messages for one of ours on `topic` (empty for a topic not bridged)."""
        if topic.startswith("health/"):
            return self.diagnostics(msg)
        handler = self._handlers.get(topic)
        return handler(msg) if handler is not None else []

    def _count(self, name: str) -> None:
        self.stats[name] = self.stats.get(name, 0) + 1

    def wrench(self, m: Any) -> list[Out]:
        w = T[WRENCH[1]](
            header=header(m.header.stamp_ns, self.frame(m.header.frame_id)),
            wrench=T["geometry_msgs/msg/Wrench"](
                force=vector3(m.wrench.linear), torque=vector3(m.wrench.angular)
            ),
        )
        return [(WRENCH[0], WRENCH[1], w)]

    def image(self, m: Any) -> list[Out]:
        stamp = m.timestamp.seconds * 1_000_000_000 + m.timestamp.nanos
        img = T[IMAGE[1]](
            header=header(stamp, self.frame(m.frame_id)),
            format=m.format,
            data=np.frombuffer(m.data, dtype=np.uint8),
        )
        return [(IMAGE[0], IMAGE[1], img)]

    def info(self, m: Any) -> list[Out]:
        """foxglove.CameraCalibration carries sensor_msgs/CameraInfo's fields one to one."""
        stamp = m.timestamp.seconds * 1_000_000_000 + m.timestamp.nanos
        roi = T["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        ci = T[INFO[1]](
            header=header(stamp, self.frame(m.frame_id)),
            height=m.height,
            width=m.width,
            distortion_model=m.distortion_model or "plumb_bob",
            d=codec.decode_doubles(m, "D", finite=False),
            k=codec.decode_doubles(m, "K", finite=False),
            r=codec.decode_doubles(m, "R", finite=False),
            p=codec.decode_doubles(m, "P", finite=False),
            binning_x=0,
            binning_y=0,
            roi=roi,
        )
        return [(INFO[0], INFO[1], ci)]

    def _transform(self, tf: Any) -> tuple[int, str, str, np.ndarray, np.ndarray]:
        """(stamp, ROS parent, ROS child, translation, quaternion xyzw): a child of ``world``
        re-expressed in the ROS world (ENU or NED)."""
        stamp = codec.decode_timestamp(tf.timestamp)
        t, q = codec.decode_transform(tf, finite=False)
        norm = math.sqrt(float(q @ q))
        if not norm > 1e-6:  # tf2 refuses (and a NaN would follow); the caller counts it
            raise ValueError(f"{tf.parent_frame_id} -> {tf.child_frame_id}: zero quaternion")
        q = q / norm  # tf2 warns on unnormalised quaternions
        if tf.parent_frame_id == "world" and self._rotate_root:
            t = self.R_ros_world @ t
            q = R_to_quat(self.R_ros_world @ unit_quat_to_R(q))
        return stamp, self.frame(tf.parent_frame_id), self.frame(tf.child_frame_id), t, q

    @staticmethod
    def _xyz(t: np.ndarray) -> dict[str, float]:
        return {"x": float(t[0]), "y": float(t[1]), "z": float(t[2])}

    def _tf_message(self, transforms: Any) -> Any:
        out = []
        for tf in transforms:
            stamp, parent, child, t, q = self._transform(tf)
            tr = T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](**self._xyz(t)), rotation=quaternion(q)
            )
            out.append(
                T["geometry_msgs/msg/TransformStamped"](
                    header=header(stamp, parent), child_frame_id=child, transform=tr
                )
            )
        return T[TF[1]](transforms=out)

    def tree(self, m: Any) -> list[Out]:
        if not m.transforms:
            return []
        self._last_tree_ns = max(
            tf.timestamp.seconds * 1_000_000_000 + tf.timestamp.nanos for tf in m.transforms
        )
        return [(TF[0], TF[1], self._tf_message(m.transforms))]

    def mocap(self, m: Any) -> list[Out]:
        out: list[Out] = []
        for tf in m.transforms:
            if tf.child_frame_id == self.pose_child and tf.parent_frame_id == "world":
                stamp, parent, _, t, q = self._transform(tf)
                pose = T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](**self._xyz(t)), orientation=quaternion(q)
                )
                out.append((POSE[0], POSE[1], T[POSE[1]](header=header(stamp, parent), pose=pose)))
        if not m.transforms:
            return out
        newest = max(tf.timestamp.seconds * 1_000_000_000 + tf.timestamp.nanos for tf in m.transforms)
        if self._first_mocap_ns is None:
            self._first_mocap_ns = newest
        if self._last_tree_ns is None:
            skip = newest - self._first_mocap_ns < self.tf_frames_timeout_ns  # a tree may come
        else:
            skip = newest - self._last_tree_ns < self.tf_frames_timeout_ns  # the tree is live
        if skip:
            self._count("tf_from_mocap_skipped")
        else:
            out.append((TF[0], TF[1], self._tf_message(m.transforms)))
        return out

    def diagnostics(self, h: Any) -> list[Out]:
        """One DiagnosticStatus per health report: level, state and active faults, and its
        counters and per-topic statistics as key/value pairs."""
        kv = T["diagnostic_msgs/msg/KeyValue"]
        values = [
            kv(key="state", value=h.state),
            kv(key="uptime_s", value=f"{h.uptime_s:.3f}"),
            kv(key="loop_load", value=f"{h.loop_load:.4f}"),
        ]
        values += [kv(key=f"counter.{k}", value=str(v)) for k, v in sorted(h.counters.items())]
        for ts in h.topics:
            p = f"{'out' if ts.output else 'in'}.{ts.topic}"
            values += [
                kv(key=f"{p}.count", value=str(ts.count)),
                kv(key=f"{p}.rate_hz", value=f"{ts.rate_hz:.3f}"),
                kv(key=f"{p}.drops", value=str(ts.drops)),
                kv(key=f"{p}.stale", value=str(ts.stale).lower()),
            ]
        values += [kv(key=f"fault.{f.name}", value=f.detail or "active") for f in h.faults if f.active]
        active = [f.name for f in h.faults if f.active]
        status = T["diagnostic_msgs/msg/DiagnosticStatus"](
            level=diagnostic_level(h),
            name=f"tdacm/{h.service}",
            message=h.state + (f": {', '.join(active)}" if active else ""),
            hardware_id=self.hardware_id,
            values=values,
        )
        arr = T[DIAGNOSTICS[1]](header=header(h.header.stamp_ns, ""), status=[status])
        return [(DIAGNOSTICS[0], DIAGNOSTICS[1], arr)]


def resolve(namespace: str, topic: str) -> str:
    """A ROS topic under `namespace` (absolute ones as they are)."""
    if topic.startswith("/"):
        return topic
    return f"{namespace.rstrip('/')}/{topic}"


def serialize(msg: Any, ros_type: str) -> bytes:
    """CDR (little-endian, with the encapsulation header) of a rosbags message."""
    return bytes(TYPESTORE.serialize_cdr(msg, ros_type))


def type_hash(ros_type: str) -> str:
    """``RIHS01_<hex>`` of a Jazzy type (rosbags' REP-2011 hash)."""
    return str(TYPESTORE.hash_rihs01(ros_type))
