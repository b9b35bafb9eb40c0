"""Topic -> message type, and message types by full name (tdacm and Foxglove).

The table is the one place that says which type travels on which topic. Services declare their
publishers and subscribers with the classes themselves; tools (echo, recorder, replay) use this.
"""

from __future__ import annotations

from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from google.protobuf import symbol_database
from google.protobuf.message import Message

from schemas import (
    arm_pb2,
    controller_pb2,
    force_pb2,
    runtime_pb2,
    safety_pb2,
    sim_pb2,
    vehicle_pb2,
    vision_pb2,
)

TOPIC_TYPES: dict[str, type[Message]] = {
    "camera/image": CompressedImage,
    "camera/info": CameraCalibration,
    "vision/lines": vision_pb2.LineFeatures,
    "force/wrench": force_pb2.WrenchStamped,
    "mocap/pose": FrameTransforms,
    "tf/frames": FrameTransforms,
    "vehicle/state": vehicle_pb2.VehicleState,
    "vehicle/cmd": vehicle_pb2.VehicleCommand,
    "arm/state": arm_pb2.ArmState,
    "arm/cmd": arm_pb2.ArmCommand,
    "controller/reference": controller_pb2.Reference,
    "controller/status": controller_pb2.ControllerStatus,
    "sim/truth": sim_pb2.SimTruth,
    "clock": sim_pb2.Clock,
    "safety/estop": safety_pb2.EStop,
    "safety/state": safety_pb2.SafetyState,
    "operator/cmd": safety_pb2.OperatorCommand,
    "operator/heartbeat": safety_pb2.OperatorCommand,  # action NONE: the ground is there
}
"""Relative topic (under tdacm/<robot>/) -> message class. Health is ``health/<service>``."""

HEALTH_TYPE = runtime_pb2.Health


def type_for_topic(topic: str) -> type[Message] | None:
    """Message class of a relative topic, or None for a topic outside the contract."""
    if topic.startswith("health/"):
        return HEALTH_TYPE
    return TOPIC_TYPES.get(topic)


def type_by_name(full_name: str) -> type[Message] | None:
    """Message class from a full protobuf name such as ``tdacm.v1.WrenchStamped``."""
    try:
        return symbol_database.Default().GetSymbol(full_name)  # type: ignore[no-any-return]
    except KeyError:
        return None
