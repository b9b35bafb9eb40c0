from schemas import common_pb2 as _common_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class ArmState(_message.Message):
    __slots__ = ("header", "q", "q_dot", "tendon_length", "tendon_velocity", "tendon_tension", "fault")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    Q_FIELD_NUMBER: _ClassVar[int]
    Q_DOT_FIELD_NUMBER: _ClassVar[int]
    TENDON_LENGTH_FIELD_NUMBER: _ClassVar[int]
    TENDON_VELOCITY_FIELD_NUMBER: _ClassVar[int]
    TENDON_TENSION_FIELD_NUMBER: _ClassVar[int]
    FAULT_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    q: _containers.RepeatedScalarFieldContainer[float]
    q_dot: _containers.RepeatedScalarFieldContainer[float]
    tendon_length: _containers.RepeatedScalarFieldContainer[float]
    tendon_velocity: _containers.RepeatedScalarFieldContainer[float]
    tendon_tension: _containers.RepeatedScalarFieldContainer[float]
    fault: int
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., q: _Optional[_Iterable[float]] = ..., q_dot: _Optional[_Iterable[float]] = ..., tendon_length: _Optional[_Iterable[float]] = ..., tendon_velocity: _Optional[_Iterable[float]] = ..., tendon_tension: _Optional[_Iterable[float]] = ..., fault: _Optional[int] = ...) -> None: ...

class ArmCommand(_message.Message):
    __slots__ = ("header", "mode", "values")
    class Mode(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
        __slots__ = ()
        HOLD: _ClassVar[ArmCommand.Mode]
        STRAIN_RATE: _ClassVar[ArmCommand.Mode]
        TENDON_DISPLACEMENT: _ClassVar[ArmCommand.Mode]
        TENDON_TENSION: _ClassVar[ArmCommand.Mode]
    HOLD: ArmCommand.Mode
    STRAIN_RATE: ArmCommand.Mode
    TENDON_DISPLACEMENT: ArmCommand.Mode
    TENDON_TENSION: ArmCommand.Mode
    HEADER_FIELD_NUMBER: _ClassVar[int]
    MODE_FIELD_NUMBER: _ClassVar[int]
    VALUES_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    mode: ArmCommand.Mode
    values: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., mode: _Optional[_Union[ArmCommand.Mode, str]] = ..., values: _Optional[_Iterable[float]] = ...) -> None: ...
