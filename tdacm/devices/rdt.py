"""ATI Net F/T: the RDT protocol (requests, records, sequence numbers, the status word), pure.

The calibration (units, ``/netftapi2.xml``, READCALINFO) is :mod:`tdacm.devices.netft_cal`; the
tip-frame wrench and the low-pass filter are :mod:`tdacm.devices.ft_filter`.

Sources (ATI Net F/T manual 9620-05-NET FT, sections "Raw Data Transfer (RDT)", "TCP interface",
"XML configuration page"; cross-checked against ATI's sample C code and the netft-cpp client):

- RDT request, UDP port 49152, big-endian ``!HHI``: header 0x1234, command, sample count
  (0 = stream until stopped). Commands: 0x0000 stop, 0x0002 start real-time streaming,
  0x0003 start buffered streaming, 0x0041 reset threshold latch, 0x0042 set software bias.
- RDT record, big-endian ``!3I6i`` (36 bytes): rdt_sequence, ft_sequence, status,
  Fx Fy Fz Tx Ty Tz in counts. A buffered packet carries several records back to back.
- Calibration: ``GET /netftapi2.xml`` gives ``cfgcpf`` / ``cfgcpt`` (counts per force / torque
  unit) and ``scfgfu`` / ``scfgtu`` (unit strings); TCP port 49151 READCALINFO takes a 20-byte
  request (command byte 1, 19 reserved) and answers 24 bytes ``!HBBII6H``: 0x1234, force-unit code,
  torque-unit code, counts per force, counts per torque, six 16-bit scale factors.
- Status word: 0 is healthy; 0x80010000 (summary + monitor-condition latch) is a warning; any other
  non-zero value is an error. Bit meanings in :data:`STATUS_BITS`.

Wrenches leave this module in the tdacm order ``[torque (N m); force (N)]`` (``F_ft``, frame ``ft``).
"""

from __future__ import annotations

import enum
import struct
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tdacm.errors import ConfigError, DecodeError

Array = NDArray[np.float64]

RDT_PORT = 49152
"""UDP port of the RDT interface."""
TCP_PORT = 49151
"""TCP port of the command interface (READCALINFO)."""
HTTP_PORT = 80
"""HTTP port of the configuration pages (``/netftapi2.xml``)."""
RDT_HEADER = 0x1234
"""First 16-bit word of every RDT request and of every TCP response."""
INTERNAL_RATE_HZ = 7000
"""Internal sample rate of the Net F/T: the highest RDT output rate."""
MAX_BUFFERED_RECORDS = 40
"""Largest ``comrdtbsiz`` (records per buffered packet)."""

REQUEST = struct.Struct("!HHI")
RECORD = struct.Struct("!3I6i")
CALINFO_REQUEST_SIZE = 20
CALINFO_RESPONSE = struct.Struct("!HBBII6H")
TCP_READCALINFO = 1
"""TCP command byte of READCALINFO (READFT is 0)."""

U32 = 1 << 32
INT32_MIN, INT32_MAX = -(1 << 31), (1 << 31) - 1


class RdtCommand(enum.IntEnum):
    """RDT command word (manual, table "RDT commands")."""

    STOP = 0x0000
    START_REALTIME = 0x0002
    START_BUFFERED = 0x0003
    RESET_LATCH = 0x0041
    SET_BIAS = 0x0042


# --------------------------------------------------------------------------------------------------
# Requests and records


@dataclass(frozen=True)
class RdtRequest:
    """One decoded RDT request."""

    command: int
    sample_count: int


def pack_request(command: int, sample_count: int = 0) -> bytes:
    """Encode an 8-byte RDT request; ``sample_count`` 0 means "until stopped"."""
    if not 0 <= command <= 0xFFFF:
        raise ConfigError(f"RDT command must fit 16 bits, got {command}")
    if not 0 <= sample_count < U32:
        raise ConfigError(f"RDT sample count must fit 32 bits unsigned, got {sample_count}")
    return REQUEST.pack(RDT_HEADER, command, sample_count)


def unpack_request(data: bytes) -> RdtRequest:
    """Decode an RDT request; raises DecodeError unless it is 8 bytes starting with 0x1234."""
    if len(data) != REQUEST.size:
        raise DecodeError(f"RDT request must be {REQUEST.size} bytes, got {len(data)}")
    header, command, count = REQUEST.unpack(data)
    if header != RDT_HEADER:
        raise DecodeError(f"RDT request header must be 0x{RDT_HEADER:04x}, got 0x{header:04x}")
    return RdtRequest(command=command, sample_count=count)


@dataclass(frozen=True)
class RdtRecord:
    """One 36-byte RDT record: sequence numbers, status word and six counts Fx Fy Fz Tx Ty Tz."""

    rdt_sequence: int
    ft_sequence: int
    status: int
    counts: tuple[int, int, int, int, int, int]


def pack_record(record: RdtRecord) -> bytes:
    """Encode one record (36 bytes); sequences and status wrap modulo 2**32."""
    counts = record.counts
    if len(counts) != 6:
        raise ConfigError(f"an RDT record carries 6 counts, got {len(counts)}")
    for c in counts:
        if not INT32_MIN <= c <= INT32_MAX:
            raise ConfigError(f"RDT counts are int32, got {c}")
    return RECORD.pack(
        record.rdt_sequence % U32, record.ft_sequence % U32, record.status % U32, *counts
    )


def unpack_records(data: bytes) -> list[RdtRecord]:
    """Decode one RDT packet: one record (real-time) or several back to back (buffered)."""
    n, rest = divmod(len(data), RECORD.size)
    if n == 0 or rest:
        raise DecodeError(
            f"RDT packet must be a positive multiple of {RECORD.size} bytes, got {len(data)}"
        )
    out = []
    for rdt_seq, ft_seq, status, *counts in RECORD.iter_unpack(data):
        out.append(RdtRecord(rdt_seq, ft_seq, status, tuple(counts)))  # type: ignore[arg-type]
    return out


class SeqKind(enum.Enum):
    """How a sequence number relates to the previous one."""

    NEXT = "next"            # prev + 1 (mod 2**32)
    GAP = "gap"              # records were lost in between
    DUPLICATE = "duplicate"  # same number again
    BACKWARD = "backward"    # older than the previous one (reordered) or a restart


@dataclass(frozen=True)
class SeqStep:
    """Result of :func:`sequence_step`: the kind and how many records are missing (GAP only)."""

    kind: SeqKind
    missing: int = 0


def sequence_step(prev: int, cur: int) -> SeqStep:
    """Compare two 32-bit sequence numbers with wrap-around (RFC 1982 serial arithmetic)."""
    delta = (cur - prev) % U32
    if delta == 1:
        return SeqStep(SeqKind.NEXT)
    if delta == 0:
        return SeqStep(SeqKind.DUPLICATE)
    if delta < (1 << 31):
        return SeqStep(SeqKind.GAP, missing=delta - 1)
    return SeqStep(SeqKind.BACKWARD)


# --------------------------------------------------------------------------------------------------
# Status word

STATUS_BITS: dict[int, str] = {
    0x80000000: "error summary",
    0x40000000: "CPU or RAM error",
    0x20000000: "digital board error",
    0x10000000: "analog board error",
    0x08000000: "serial link communication error",
    0x04000000: "program memory verification error",
    0x02000000: "halted due to configuration errors",
    0x01000000: "settings validation error",
    0x00800000: "configuration incompatible with calibration",
    0x00400000: "network communication failure",
    0x00200000: "CAN communication error",
    0x00100000: "RDT communication error",
    0x00080000: "EtherNet/IP protocol failure",
    0x00040000: "DeviceNet protocol failure",
    0x00020000: "transducer saturation or A/D error",
    0x00010000: "monitor condition latched",
    0x00004000: "watchdog timeout error",
    0x00002000: "stack check error",
    0x00001000: "serial EEPROM I2C failure",
    0x00000800: "serial flash SPI failure",
    0x00000400: "analog board watchdog timeout",
    0x00000200: "excessive strain gage excitation current",
    0x00000100: "insufficient strain gage excitation current",
    0x00000080: "artificial analog ground out of range",
    0x00000040: "analog board power supply too high",
    0x00000020: "analog board power supply too low",
    0x00000010: "serial link data unavailable",
    0x00000008: "reference voltage or power monitoring error",
    0x00000004: "internal temperature error",
    0x00000002: "HTTP protocol failure",
}
"""Status bit -> meaning, most significant first (Net F/T manual, "System status code")."""

STATUS_SUMMARY = 0x80000000
STATUS_MONITOR_LATCH = 0x00010000
STATUS_SATURATION = 0x00020000


class StatusSeverity(enum.Enum):
    OK = "ok"
    WARN = "warn"
    ERROR = "error"


def classify_status(status: int) -> StatusSeverity:
    """0 -> OK; exactly summary + monitor latch (0x80010000) -> WARN; anything else -> ERROR."""
    status %= U32
    if status == 0:
        return StatusSeverity.OK
    if status == STATUS_SUMMARY | STATUS_MONITOR_LATCH:
        return StatusSeverity.WARN
    return StatusSeverity.ERROR


def decode_status(status: int) -> tuple[str, ...]:
    """Names of the set bits, most significant first; unknown bits appear as ``bit N``."""
    status %= U32
    names = []
    for bit in range(31, -1, -1):
        mask = 1 << bit
        if status & mask:
            names.append(STATUS_BITS.get(mask, f"bit {bit}"))
    return tuple(names)
