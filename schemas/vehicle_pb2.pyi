from schemas import common_pb2 as _common_pb2
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class VehicleState(_message.Message):
    __slots__ = ("header", "pose", "twist", "velocity_world", "mode", "armed", "offboard", "battery_voltage", "link_ok")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    POSE_FIELD_NUMBER: _ClassVar[int]
    TWIST_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_WORLD_FIELD_NUMBER: _ClassVar[int]
    MODE_FIELD_NUMBER: _ClassVar[int]
    ARMED_FIELD_NUMBER: _ClassVar[int]
    OFFBOARD_FIELD_NUMBER: _ClassVar[int]
    BATTERY_VOLTAGE_FIELD_NUMBER: _ClassVar[int]
    LINK_OK_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    pose: _common_pb2.Pose
    twist: _common_pb2.Twist
    velocity_world: _common_pb2.Vector3
    mode: str
    armed: bool
    offboard: bool
    battery_voltage: float
    link_ok: bool
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., pose: _Optional[_Union[_common_pb2.Pose, _Mapping]] = ..., twist: _Optional[_Union[_common_pb2.Twist, _Mapping]] = ..., velocity_world: _Optional[_Union[_common_pb2.Vector3, _Mapping]] = ..., mode: _Optional[str] = ..., armed: _Optional[bool] = ..., offboard: _Optional[bool] = ..., battery_voltage: _Optional[float] = ..., link_ok: _Optional[bool] = ...) -> None: ...

class VehicleCommand(_message.Message):
    __slots__ = ("header", "velocity", "yaw_rate", "frame", "hold")
    class Frame(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
        __slots__ = ()
        WORLD: _ClassVar[VehicleCommand.Frame]
        BODY: _ClassVar[VehicleCommand.Frame]
    WORLD: VehicleCommand.Frame
    BODY: VehicleCommand.Frame
    HEADER_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_FIELD_NUMBER: _ClassVar[int]
    YAW_RATE_FIELD_NUMBER: _ClassVar[int]
    FRAME_FIELD_NUMBER: _ClassVar[int]
    HOLD_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    velocity: _common_pb2.Vector3
    yaw_rate: float
    frame: VehicleCommand.Frame
    hold: bool
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., velocity: _Optional[_Union[_common_pb2.Vector3, _Mapping]] = ..., yaw_rate: _Optional[float] = ..., frame: _Optional[_Union[VehicleCommand.Frame, str]] = ..., hold: _Optional[bool] = ...) -> None: ...
