from schemas import common_pb2 as _common_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class Segment(_message.Message):
    __slots__ = ("x1", "y1", "x2", "y2")
    X1_FIELD_NUMBER: _ClassVar[int]
    Y1_FIELD_NUMBER: _ClassVar[int]
    X2_FIELD_NUMBER: _ClassVar[int]
    Y2_FIELD_NUMBER: _ClassVar[int]
    x1: float
    y1: float
    x2: float
    y2: float
    def __init__(self, x1: _Optional[float] = ..., y1: _Optional[float] = ..., x2: _Optional[float] = ..., y2: _Optional[float] = ...) -> None: ...

class Line(_message.Message):
    __slots__ = ("id", "theta", "rho", "segment", "score")
    ID_FIELD_NUMBER: _ClassVar[int]
    THETA_FIELD_NUMBER: _ClassVar[int]
    RHO_FIELD_NUMBER: _ClassVar[int]
    SEGMENT_FIELD_NUMBER: _ClassVar[int]
    SCORE_FIELD_NUMBER: _ClassVar[int]
    id: int
    theta: float
    rho: float
    segment: Segment
    score: float
    def __init__(self, id: _Optional[int] = ..., theta: _Optional[float] = ..., rho: _Optional[float] = ..., segment: _Optional[_Union[Segment, _Mapping]] = ..., score: _Optional[float] = ...) -> None: ...

class LineFeatures(_message.Message):
    __slots__ = ("header", "lines", "n_reference", "backend", "latency_ns", "source_seq")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    LINES_FIELD_NUMBER: _ClassVar[int]
    N_REFERENCE_FIELD_NUMBER: _ClassVar[int]
    BACKEND_FIELD_NUMBER: _ClassVar[int]
    LATENCY_NS_FIELD_NUMBER: _ClassVar[int]
    SOURCE_SEQ_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    lines: _containers.RepeatedCompositeFieldContainer[Line]
    n_reference: int
    backend: str
    latency_ns: int
    source_seq: int
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., lines: _Optional[_Iterable[_Union[Line, _Mapping]]] = ..., n_reference: _Optional[int] = ..., backend: _Optional[str] = ..., latency_ns: _Optional[int] = ..., source_seq: _Optional[int] = ...) -> None: ...
