from schemas import common_pb2 as _common_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class EStop(_message.Message):
    __slots__ = ("header", "engaged", "source", "reason")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    ENGAGED_FIELD_NUMBER: _ClassVar[int]
    SOURCE_FIELD_NUMBER: _ClassVar[int]
    REASON_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    engaged: bool
    source: str
    reason: str
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., engaged: _Optional[bool] = ..., source: _Optional[str] = ..., reason: _Optional[str] = ...) -> None: ...

class SafetyState(_message.Message):
    __slots__ = ("header", "level", "latched", "reasons", "since_ns", "retreat_direction")
    class Level(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
        __slots__ = ()
        OK: _ClassVar[SafetyState.Level]
        HOLD: _ClassVar[SafetyState.Level]
        RETREAT: _ClassVar[SafetyState.Level]
        FAILSAFE: _ClassVar[SafetyState.Level]
    OK: SafetyState.Level
    HOLD: SafetyState.Level
    RETREAT: SafetyState.Level
    FAILSAFE: SafetyState.Level
    HEADER_FIELD_NUMBER: _ClassVar[int]
    LEVEL_FIELD_NUMBER: _ClassVar[int]
    LATCHED_FIELD_NUMBER: _ClassVar[int]
    REASONS_FIELD_NUMBER: _ClassVar[int]
    SINCE_NS_FIELD_NUMBER: _ClassVar[int]
    RETREAT_DIRECTION_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    level: SafetyState.Level
    latched: bool
    reasons: _containers.RepeatedScalarFieldContainer[str]
    since_ns: int
    retreat_direction: _common_pb2.Vector3
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., level: _Optional[_Union[SafetyState.Level, str]] = ..., latched: _Optional[bool] = ..., reasons: _Optional[_Iterable[str]] = ..., since_ns: _Optional[int] = ..., retreat_direction: _Optional[_Union[_common_pb2.Vector3, _Mapping]] = ...) -> None: ...

class OperatorCommand(_message.Message):
    __slots__ = ("header", "action", "source", "acknowledge_gone")
    class Action(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
        __slots__ = ()
        NONE: _ClassVar[OperatorCommand.Action]
        ARM: _ClassVar[OperatorCommand.Action]
        DISARM: _ClassVar[OperatorCommand.Action]
        OFFBOARD: _ClassVar[OperatorCommand.Action]
        START: _ClassVar[OperatorCommand.Action]
        STOP: _ClassVar[OperatorCommand.Action]
        RESET_SAFETY: _ClassVar[OperatorCommand.Action]
        LAND: _ClassVar[OperatorCommand.Action]
    NONE: OperatorCommand.Action
    ARM: OperatorCommand.Action
    DISARM: OperatorCommand.Action
    OFFBOARD: OperatorCommand.Action
    START: OperatorCommand.Action
    STOP: OperatorCommand.Action
    RESET_SAFETY: OperatorCommand.Action
    LAND: OperatorCommand.Action
    HEADER_FIELD_NUMBER: _ClassVar[int]
    ACTION_FIELD_NUMBER: _ClassVar[int]
    SOURCE_FIELD_NUMBER: _ClassVar[int]
    ACKNOWLEDGE_GONE_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    action: OperatorCommand.Action
    source: str
    acknowledge_gone: _containers.RepeatedScalarFieldContainer[str]
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., action: _Optional[_Union[OperatorCommand.Action, str]] = ..., source: _Optional[str] = ..., acknowledge_gone: _Optional[_Iterable[str]] = ...) -> None: ...
