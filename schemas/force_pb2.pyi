from schemas import common_pb2 as _common_pb2
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class WrenchStamped(_message.Message):
    __slots__ = ("header", "wrench", "status", "device_seq")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    WRENCH_FIELD_NUMBER: _ClassVar[int]
    STATUS_FIELD_NUMBER: _ClassVar[int]
    DEVICE_SEQ_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    wrench: _common_pb2.Wrench
    status: int
    device_seq: int
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., wrench: _Optional[_Union[_common_pb2.Wrench, _Mapping]] = ..., status: _Optional[int] = ..., device_seq: _Optional[int] = ...) -> None: ...
