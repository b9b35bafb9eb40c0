from schemas import common_pb2 as _common_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class TopicStats(_message.Message):
    __slots__ = ("topic", "output", "count", "rate_hz", "drops", "decode_errors", "wrong_type", "seq_gaps", "age_s", "stale", "invalid", "superseded")
    TOPIC_FIELD_NUMBER: _ClassVar[int]
    OUTPUT_FIELD_NUMBER: _ClassVar[int]
    COUNT_FIELD_NUMBER: _ClassVar[int]
    RATE_HZ_FIELD_NUMBER: _ClassVar[int]
    DROPS_FIELD_NUMBER: _ClassVar[int]
    DECODE_ERRORS_FIELD_NUMBER: _ClassVar[int]
    WRONG_TYPE_FIELD_NUMBER: _ClassVar[int]
    SEQ_GAPS_FIELD_NUMBER: _ClassVar[int]
    AGE_S_FIELD_NUMBER: _ClassVar[int]
    STALE_FIELD_NUMBER: _ClassVar[int]
    INVALID_FIELD_NUMBER: _ClassVar[int]
    SUPERSEDED_FIELD_NUMBER: _ClassVar[int]
    topic: str
    output: bool
    count: int
    rate_hz: float
    drops: int
    decode_errors: int
    wrong_type: int
    seq_gaps: int
    age_s: float
    stale: bool
    invalid: int
    superseded: int
    def __init__(self, topic: _Optional[str] = ..., output: _Optional[bool] = ..., count: _Optional[int] = ..., rate_hz: _Optional[float] = ..., drops: _Optional[int] = ..., decode_errors: _Optional[int] = ..., wrong_type: _Optional[int] = ..., seq_gaps: _Optional[int] = ..., age_s: _Optional[float] = ..., stale: _Optional[bool] = ..., invalid: _Optional[int] = ..., superseded: _Optional[int] = ...) -> None: ...

class Fault(_message.Message):
    __slots__ = ("name", "active", "detail", "count")
    NAME_FIELD_NUMBER: _ClassVar[int]
    ACTIVE_FIELD_NUMBER: _ClassVar[int]
    DETAIL_FIELD_NUMBER: _ClassVar[int]
    COUNT_FIELD_NUMBER: _ClassVar[int]
    name: str
    active: bool
    detail: str
    count: int
    def __init__(self, name: _Optional[str] = ..., active: _Optional[bool] = ..., detail: _Optional[str] = ..., count: _Optional[int] = ...) -> None: ...

class Health(_message.Message):
    __slots__ = ("header", "service", "state", "uptime_s", "topics", "counters", "faults", "loop_load")
    class CountersEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: int
        def __init__(self, key: _Optional[str] = ..., value: _Optional[int] = ...) -> None: ...
    HEADER_FIELD_NUMBER: _ClassVar[int]
    SERVICE_FIELD_NUMBER: _ClassVar[int]
    STATE_FIELD_NUMBER: _ClassVar[int]
    UPTIME_S_FIELD_NUMBER: _ClassVar[int]
    TOPICS_FIELD_NUMBER: _ClassVar[int]
    COUNTERS_FIELD_NUMBER: _ClassVar[int]
    FAULTS_FIELD_NUMBER: _ClassVar[int]
    LOOP_LOAD_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    service: str
    state: str
    uptime_s: float
    topics: _containers.RepeatedCompositeFieldContainer[TopicStats]
    counters: _containers.ScalarMap[str, int]
    faults: _containers.RepeatedCompositeFieldContainer[Fault]
    loop_load: float
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., service: _Optional[str] = ..., state: _Optional[str] = ..., uptime_s: _Optional[float] = ..., topics: _Optional[_Iterable[_Union[TopicStats, _Mapping]]] = ..., counters: _Optional[_Mapping[str, int]] = ..., faults: _Optional[_Iterable[_Union[Fault, _Mapping]]] = ..., loop_load: _Optional[float] = ...) -> None: ...
