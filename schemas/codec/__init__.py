"""The codec: one tested conversion between each wire type and its numpy/dataclass form.

Services decode and encode through this package only, so that no service reads ``.angular.x``
or assembles an [angular; linear] 6-vector by hand (tests/schemas/test_no_hand_assembly.py
keeps it so). Twists and wrenches come out as :class:`tdacm.spatial.Twist` /
:class:`tdacm.spatial.Wrench`, with named parts and ``as_vector()`` in the paper's
[angular; linear] order. :mod:`schemas.codec.geometry` holds the common types (vectors,
quaternions, poses, transforms, twists, wrenches, stamps), :mod:`schemas.codec.messages` the
stamped messages. Errors: ``tdacm.errors.DecodeError`` for a non-finite value read (unless
``finite=False``), ``tdacm.errors.ShapeError`` for a wrong shape.

It is the one module of ``schemas/`` that imports ``tdacm`` (its value types, quaternions and
errors; the import contract ``schemas-leaf`` names the exception).

>>> from schemas import common_pb2
>>> m = common_pb2.Wrench()
>>> encode_wrench(m, Wrench.from_vector([0.0, 0.0, 0.1, 0.0, 0.0, -2.5]))
>>> (m.angular.z, m.linear.z), decode_wrench(m).as_vector().tolist()
((0.1, -2.5), [0.0, 0.0, 0.1, 0.0, 0.0, -2.5])
"""

from schemas.codec.geometry import (
    decode_pose,
    decode_pose_matrix,
    decode_quaternion,
    decode_rotation,
    decode_timestamp,
    decode_transform,
    decode_transform_matrix,
    decode_twist,
    decode_twist_vector,
    decode_vector3,
    decode_wrench,
    decode_wrench_vector,
    encode_header,
    encode_pose,
    encode_pose_matrix,
    encode_quaternion,
    encode_timestamp,
    encode_transform,
    encode_twist,
    encode_vector3,
    encode_wrench,
    encode_wrench_tuple,
    pose_parts,
    stamp_ns,
)
from schemas.codec.messages import (
    ArmReading,
    LineSet,
    StatusVectors,
    arm_command,
    arm_state,
    camera_info,
    clock,
    controller_status,
    decode_arm_command,
    decode_arm_state,
    decode_backbone,
    decode_camera_matrix,
    decode_doubles,
    decode_lines,
    decode_reference,
    decode_status_vectors,
    frame_transforms,
    image,
    line_features,
    reference,
    reference_line_ids,
    sim_arm_state,
    sim_truth,
    sim_vehicle_state,
    vehicle_command,
    vehicle_state,
    wrench_stamped,
)
from tdacm.spatial import Twist, Wrench

__all__ = [
    "ArmReading", "LineSet", "StatusVectors", "Twist", "Wrench", "arm_command", "arm_state",
    "camera_info", "clock", "controller_status", "decode_arm_command", "decode_arm_state",
    "decode_backbone", "decode_camera_matrix", "decode_doubles", "decode_lines", "decode_pose",
    "decode_pose_matrix", "decode_quaternion", "decode_reference", "decode_rotation",
    "decode_status_vectors", "decode_timestamp", "decode_transform", "decode_transform_matrix",
    "decode_twist", "decode_twist_vector", "decode_vector3", "decode_wrench",
    "decode_wrench_vector", "encode_header", "encode_pose", "encode_pose_matrix",
    "encode_quaternion", "encode_timestamp", "encode_transform", "encode_twist",
    "encode_vector3", "encode_wrench", "encode_wrench_tuple", "frame_transforms", "image", "line_features",
    "pose_parts", "reference", "reference_line_ids", "sim_arm_state", "sim_truth",
    "sim_vehicle_state", "stamp_ns", "vehicle_command", "vehicle_state", "wrench_stamped",
]
