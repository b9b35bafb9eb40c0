from schemas import common_pb2 as _common_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class Reference(_message.Message):
    __slots__ = ("header", "s_d", "s_d_dot", "line_ids", "f_dn", "f_dn_dot", "plane")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    S_D_FIELD_NUMBER: _ClassVar[int]
    S_D_DOT_FIELD_NUMBER: _ClassVar[int]
    LINE_IDS_FIELD_NUMBER: _ClassVar[int]
    F_DN_FIELD_NUMBER: _ClassVar[int]
    F_DN_DOT_FIELD_NUMBER: _ClassVar[int]
    PLANE_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    s_d: _containers.RepeatedScalarFieldContainer[float]
    s_d_dot: _containers.RepeatedScalarFieldContainer[float]
    line_ids: _containers.RepeatedScalarFieldContainer[int]
    f_dn: float
    f_dn_dot: float
    plane: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., s_d: _Optional[_Iterable[float]] = ..., s_d_dot: _Optional[_Iterable[float]] = ..., line_ids: _Optional[_Iterable[int]] = ..., f_dn: _Optional[float] = ..., f_dn_dot: _Optional[float] = ..., plane: _Optional[_Iterable[float]] = ...) -> None: ...

class ControllerStatus(_message.Message):
    __slots__ = ("header", "mode", "law", "e_s", "e_f", "f_n", "delta_s_hat", "delta_f_hat", "q_dot_des", "damped_pinv", "sigma_min", "n_lines", "compute_ns", "input_seq", "trigger", "reason", "vision_held", "lines_seq", "wrench_seq", "vehicle_seq", "arm_seq", "reference_seq", "compute_cpu_ns")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    MODE_FIELD_NUMBER: _ClassVar[int]
    LAW_FIELD_NUMBER: _ClassVar[int]
    E_S_FIELD_NUMBER: _ClassVar[int]
    E_F_FIELD_NUMBER: _ClassVar[int]
    F_N_FIELD_NUMBER: _ClassVar[int]
    DELTA_S_HAT_FIELD_NUMBER: _ClassVar[int]
    DELTA_F_HAT_FIELD_NUMBER: _ClassVar[int]
    Q_DOT_DES_FIELD_NUMBER: _ClassVar[int]
    DAMPED_PINV_FIELD_NUMBER: _ClassVar[int]
    SIGMA_MIN_FIELD_NUMBER: _ClassVar[int]
    N_LINES_FIELD_NUMBER: _ClassVar[int]
    COMPUTE_NS_FIELD_NUMBER: _ClassVar[int]
    INPUT_SEQ_FIELD_NUMBER: _ClassVar[int]
    TRIGGER_FIELD_NUMBER: _ClassVar[int]
    REASON_FIELD_NUMBER: _ClassVar[int]
    VISION_HELD_FIELD_NUMBER: _ClassVar[int]
    LINES_SEQ_FIELD_NUMBER: _ClassVar[int]
    WRENCH_SEQ_FIELD_NUMBER: _ClassVar[int]
    VEHICLE_SEQ_FIELD_NUMBER: _ClassVar[int]
    ARM_SEQ_FIELD_NUMBER: _ClassVar[int]
    REFERENCE_SEQ_FIELD_NUMBER: _ClassVar[int]
    COMPUTE_CPU_NS_FIELD_NUMBER: _ClassVar[int]
    header: _common_pb2.Header
    mode: str
    law: str
    e_s: _containers.RepeatedScalarFieldContainer[float]
    e_f: float
    f_n: float
    delta_s_hat: _containers.RepeatedScalarFieldContainer[float]
    delta_f_hat: float
    q_dot_des: _containers.RepeatedScalarFieldContainer[float]
    damped_pinv: bool
    sigma_min: float
    n_lines: int
    compute_ns: int
    input_seq: int
    trigger: str
    reason: str
    vision_held: bool
    lines_seq: int
    wrench_seq: int
    vehicle_seq: int
    arm_seq: int
    reference_seq: int
    compute_cpu_ns: int
    def __init__(self, header: _Optional[_Union[_common_pb2.Header, _Mapping]] = ..., mode: _Optional[str] = ..., law: _Optional[str] = ..., e_s: _Optional[_Iterable[float]] = ..., e_f: _Optional[float] = ..., f_n: _Optional[float] = ..., delta_s_hat: _Optional[_Iterable[float]] = ..., delta_f_hat: _Optional[float] = ..., q_dot_des: _Optional[_Iterable[float]] = ..., damped_pinv: _Optional[bool] = ..., sigma_min: _Optional[float] = ..., n_lines: _Optional[int] = ..., compute_ns: _Optional[int] = ..., input_seq: _Optional[int] = ..., trigger: _Optional[str] = ..., reason: _Optional[str] = ..., vision_held: _Optional[bool] = ..., lines_seq: _Optional[int] = ..., wrench_seq: _Optional[int] = ..., vehicle_seq: _Optional[int] = ..., arm_seq: _Optional[int] = ..., reference_seq: _Optional[int] = ..., compute_cpu_ns: _Optional[int] = ...) -> None: ...
