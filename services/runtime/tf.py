"""``tf/frames``: the transform tree on the bus as ``foxglove.FrameTransforms`` (docs/notation.md, Frames).

One message carries every edge of :data:`tdacm.frames.PARENT` (world -> uav -> arm_base -> tip
-> camera, tip -> ft), each a ``FrameTransform`` with ``parent_frame_id``, ``child_frame_id``,
its timestamp (ns of the stack's clock: sim time on the sim) and the child's pose in the parent
(m, unit quaternion x y z w). The sim (services/sim/frames.py) and, on hardware, the frames
service (services/frames) publish it; the viewer, the Foxglove and the ROS 2 bridges read it.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

from schemas import codec
from tdacm.frames import Edge
from tdacm.quat import quat_to_R

TF_TOPIC = "tf/frames"


def frame_transforms_msg(edges: Iterable[Edge], stamps_ns: dict[str, int] | int) -> FrameTransforms:
    """The message of ``edges``; ``stamps_ns``: one stamp for all, or one per child frame."""
    m = FrameTransforms()
    for e in edges:
        t_ns = stamps_ns if isinstance(stamps_ns, int) else stamps_ns[e.child]
        tf = m.transforms.add(parent_frame_id=e.parent, child_frame_id=e.child)
        codec.encode_transform(tf, t_ns, *codec.pose_parts(e.T))
    return m


def edges_of(msg: FrameTransforms) -> list[Edge]:
    """The edges a ``FrameTransforms`` message carries, in its order."""
    out = []
    for tf in msg.transforms:
        p, q = codec.decode_transform(tf, finite=False)  # as sent: not normalised
        T = np.eye(4)
        T[:3, :3] = quat_to_R(q)
        T[:3, 3] = p
        out.append(Edge(tf.parent_frame_id, tf.child_frame_id, T))
    return out
