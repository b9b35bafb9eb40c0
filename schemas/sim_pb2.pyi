from schemas import common_pb2 as _common_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class SimTruth(_message.Message):
    __slots__ = ("header", "uav", "uav_twist", "q", "q_dot", "tip", "camera", "backbone", "contact_depth", "normal_force", "wrench_ft", "tendon_tension", "real_time_factor", "step", "tendon_displacement", "dynamics", "basis")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    UAV_FIELD_NUMBER: _ClassVar[int]
    UAV_TWIST_FIELD_NUMBER: _ClassVar[int]
    Q_FIELD_NUMBER: _ClassVar[int]
    Q_DOT_FIELD_NUMBER: _ClassVar[int]
    TIP_FIELD_NUMBER: _ClassVar[int]
    CAMERA_FIELD_NUMBER: _ClassVar[int]
    BACKBONE_FIELD_NUMBER: _ClassVar[int]
    CONTACT_DEPTH_FIELD_NUMBER: _ClassVar[int]
    NORMAL_FORCE_FIELD_NUMBER: _ClassVar[int]
    WRENCH_FT_FIELD_NUMBER: _ClassVar[int]
    TENDON_TENSION_FIELD_NUMBER: _ClassVar[int]
    REAL_TIME_FACTOR_FIELD_NUMBER: _ClassVar[int]
    STEP_FIELD_NUMBER: _ClassVar[int]
    TENDON_DISPLACEMENT_FIELD_NUMBER: _ClassVar[int]
    DYNAMICS_FIELD_NUMBER: _ClassVar[int]
    BASIS_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    uav: _common_pb2.Pose
    uav_twist: _common_pb2.Twist
    q: _containers.RepeatedScalarFieldContainer[float]
    q_dot: _containers.RepeatedScalarFieldContainer[float]
    tip: _common_pb2.Pose
    camera: _common_pb2.Pose
    backbone: _containers.RepeatedCompositeFieldContainer[_common_pb2.Vector3]
    contact_depth: float
    normal_force: float
    wrench_ft: _common_pb2.Wrench
    tendon_tension: _containers.RepeatedScalarFieldContainer[float]
    real_time_factor: float
    step: int
    tendon_displacement: _containers.RepeatedScalarFieldContainer[float]
    dynamics: str
    basis: str
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., uav: _Optional[_Union[_common_pb2.Pose, _Mapping]] = ..., uav_twist: _Optional[_Union[_common_pb2.Twist, _Mapping]] = ..., q: _Optional[_Iterable[float]] = ..., q_dot: _Optional[_Iterable[float]] = ..., tip: _Optional[_Union[_common_pb2.Pose, _Mapping]] = ..., camera: _Optional[_Union[_common_pb2.Pose, _Mapping]] = ..., backbone: _Optional[_Iterable[_Union[_common_pb2.Vector3, _Mapping]]] = ..., contact_depth: _Optional[float] = ..., normal_force: _Optional[float] = ..., wrench_ft: _Optional[_Union[_common_pb2.Wrench, _Mapping]] = ..., tendon_tension: _Optional[_Iterable[float]] = ..., real_time_factor: _Optional[float] = ..., step: _Optional[int] = ..., tendon_displacement: _Optional[_Iterable[float]] = ..., dynamics: _Optional[str] = ..., basis: _Optional[str] = ...) -> None: ...

class Clock(_message.Message):
    __slots__ = ("header", "rate")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    RATE_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    rate: float
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., rate: _Optional[float] = ...) -> None: ...
