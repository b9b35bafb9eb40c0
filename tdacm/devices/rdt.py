"""ATI Net F/T: RDT records, the calibration page and READCALINFO, as pure functions.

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
import math
import struct
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field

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


# --------------------------------------------------------------------------------------------------
# Units and calibration

LBF_N = 4.4482216152605
"""One pound-force in newtons (exact by definition)."""
G0 = 9.80665

FORCE_UNITS: dict[str, float] = {
    "lbf": LBF_N,
    "N": 1.0,
    "klbf": 1000.0 * LBF_N,
    "kN": 1000.0,
    "kgf": G0,
    "gf": G0 / 1000.0,
}
"""Force unit label -> newtons per unit."""

TORQUE_UNITS: dict[str, float] = {
    "lbf-in": LBF_N * 0.0254,
    "lbf-ft": LBF_N * 0.3048,
    "N-m": 1.0,
    "N-mm": 1.0e-3,
    "kgf-cm": G0 * 0.01,
    "kN-m": 1000.0,
}
"""Torque unit label -> newton metres per unit."""

FORCE_UNIT_CODES: dict[int, str] = {1: "lbf", 2: "N", 3: "klbf", 4: "kN", 5: "kgf", 6: "gf"}
"""READCALINFO force-unit code -> label (manual, TCP interface)."""
TORQUE_UNIT_CODES: dict[int, str] = {
    1: "lbf-in", 2: "lbf-ft", 3: "N-m", 4: "N-mm", 5: "kgf-cm", 6: "kN-m",
}
"""READCALINFO torque-unit code -> label."""

_FORCE_ALIASES = {"lb": "lbf", "klb": "klbf", "kg": "kgf", "g": "gf", "n": "N", "kn": "kN"}
_TORQUE_ALIASES = {
    "nm": "N-m", "n-m": "N-m", "nmm": "N-mm", "n-mm": "N-mm", "lb-in": "lbf-in", "lbf-in": "lbf-in",
    "lb-ft": "lbf-ft", "lbf-ft": "lbf-ft", "kg-cm": "kgf-cm", "kgf-cm": "kgf-cm", "knm": "kN-m",
    "kn-m": "kN-m",
}


def normalize_force_unit(label: str) -> str:
    """Canonical force-unit label (``N``, ``lbf`` ...); raises DecodeError for an unknown one."""
    s = label.strip()
    if s in FORCE_UNITS:
        return s
    alias = _FORCE_ALIASES.get(s.lower())
    if alias is None:
        raise DecodeError(f"unknown force unit {label!r}; expected one of {sorted(FORCE_UNITS)}")
    return alias


def normalize_torque_unit(label: str) -> str:
    """Canonical torque-unit label; the device writes ``Nm``/``Nmm`` as well as ``N-m``/``N-mm``."""
    s = label.strip()
    if s in TORQUE_UNITS:
        return s
    alias = _TORQUE_ALIASES.get(s.lower())
    if alias is None:
        raise DecodeError(f"unknown torque unit {label!r}; expected one of {sorted(TORQUE_UNITS)}")
    return alias


@dataclass(frozen=True)
class Calibration:
    """Counts per force / torque unit and the units, as the device reports them."""

    counts_per_force: float
    counts_per_torque: float
    force_unit: str = "N"
    torque_unit: str = "N-m"

    def __post_init__(self) -> None:
        for name in ("counts_per_force", "counts_per_torque"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise DecodeError(f"{name} must be finite and > 0, got {v}")
        object.__setattr__(self, "force_unit", normalize_force_unit(self.force_unit))
        object.__setattr__(self, "torque_unit", normalize_torque_unit(self.torque_unit))

    @property
    def newton_per_count(self) -> float:
        """N per force count."""
        return FORCE_UNITS[self.force_unit] / self.counts_per_force

    @property
    def newton_metre_per_count(self) -> float:
        """N m per torque count."""
        return TORQUE_UNITS[self.torque_unit] / self.counts_per_torque


def counts_to_wrench(cal: Calibration, counts: Sequence[int]) -> Array:
    """Counts Fx Fy Fz Tx Ty Tz -> ``F_ft`` (6,) [torque N m; force N] in ``ft``."""
    c = np.asarray(counts, dtype=np.float64)
    if c.shape != (6,):
        raise DecodeError(f"expected 6 counts, got shape {c.shape}")
    return np.concatenate((c[3:] * cal.newton_metre_per_count, c[:3] * cal.newton_per_count))


def wrench_to_counts(cal: Calibration, F_ft: Array) -> tuple[int, int, int, int, int, int]:
    """``F_ft`` (6,) [torque N m; force N] -> counts Fx..Tz, rounded and clipped to int32.

    The inverse of :func:`counts_to_wrench` up to half a count (used by the emulator).
    """
    F = np.asarray(F_ft, dtype=np.float64)
    if F.shape != (6,):
        raise ConfigError(f"expected a wrench of shape (6,), got {F.shape}")
    if not np.all(np.isfinite(F)):
        raise ConfigError(f"wrench must be finite, got {F}")
    raw = np.concatenate((F[3:] / cal.newton_per_count, F[:3] / cal.newton_metre_per_count))
    raw = np.clip(np.rint(raw), INT32_MIN, INT32_MAX)
    return tuple(int(v) for v in raw)  # type: ignore[return-value]


# --------------------------------------------------------------------------------------------------
# netftapi2.xml


@dataclass(frozen=True)
class NetFTConfig:
    """What the service needs from ``/netftapi2.xml``: product, calibration and RDT settings."""

    product_name: str
    calibration: Calibration
    rdt_rate_hz: int | None = None       # comrdtrate
    buffer_records: int | None = None    # comrdtbsiz
    status: int | None = None            # runstat
    serial: str = ""                     # cfgcalsn
    extra: dict[str, str] = field(default_factory=dict)


_XML_MAX_BYTES = 1 << 20


def _text(root: ET.Element, tag: str, required: bool) -> str | None:
    found = root.findall(tag)
    if len(found) > 1:
        raise DecodeError(f"netftapi2.xml: field {tag!r} must appear once, got {len(found)}")
    if not found:
        if required:
            raise DecodeError(f"netftapi2.xml: required field {tag!r} is missing")
        return None
    text = (found[0].text or "").strip()
    if required and not text:
        raise DecodeError(f"netftapi2.xml: field {tag!r} is empty")
    return text


def _number(value: str, tag: str) -> float:
    try:
        v = float(value)
    except ValueError:
        raise DecodeError(f"netftapi2.xml: {tag} must be a number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise DecodeError(f"netftapi2.xml: {tag} must be finite and > 0, got {value!r}")
    return v


def _int_field(value: str | None, tag: str) -> int | None:
    if value is None or value == "":
        return None
    try:
        return int(value, 0)
    except ValueError:
        raise DecodeError(f"netftapi2.xml: {tag} must be an integer, got {value!r}") from None


def parse_netftapi2(xml: bytes | str) -> NetFTConfig:
    """Decode the ``/netftapi2.xml`` page (root ``<netft>``); DecodeError on anything malformed."""
    raw = xml.encode() if isinstance(xml, str) else xml
    if len(raw) > _XML_MAX_BYTES:
        raise DecodeError(f"netftapi2.xml larger than {_XML_MAX_BYTES} bytes: {len(raw)}")
    if b"<!DOCTYPE" in raw or b"<!ENTITY" in raw:
        raise DecodeError("netftapi2.xml must not declare a DOCTYPE or entities")
    try:
        root = ET.fromstring(raw)
    except ET.ParseError as e:
        raise DecodeError(f"netftapi2.xml is not well-formed XML: {e}") from None
    except (ValueError, LookupError) as e:  # the declaration names a codec expat cannot use
        raise DecodeError(f"netftapi2.xml declares an unusable encoding: {e}") from None
    if root.tag != "netft":
        raise DecodeError(f"netftapi2.xml root must be <netft>, got <{root.tag}>")
    product = _text(root, "prodname", required=False) or "Net F/T"
    cpf = _number(_text(root, "cfgcpf", True) or "", "cfgcpf")
    cpt = _number(_text(root, "cfgcpt", True) or "", "cfgcpt")
    fu = _text(root, "scfgfu", True) or ""
    tu = _text(root, "scfgtu", True) or ""
    cal = Calibration(cpf, cpt, fu, tu)
    rate = _int_field(_text(root, "comrdtrate", False), "comrdtrate")
    bsiz = _int_field(_text(root, "comrdtbsiz", False), "comrdtbsiz")
    status = _int_field(_text(root, "runstat", False), "runstat")
    serial = _text(root, "cfgcalsn", False) or ""
    known = {"prodname", "cfgcpf", "cfgcpt", "scfgfu", "scfgtu", "comrdtrate", "comrdtbsiz",
             "runstat", "cfgcalsn"}
    extra = {c.tag: (c.text or "").strip() for c in root if c.tag not in known}
    return NetFTConfig(product, cal, rate, bsiz, status, serial, extra)


def build_netftapi2(cfg: NetFTConfig) -> str:
    """Encode a ``/netftapi2.xml`` page with the fields of a real device (emulator side)."""
    from xml.sax.saxutils import escape

    def num(v: float) -> str:
        return str(int(v)) if float(v).is_integer() else repr(float(v))

    fields = {
        "runstat": f"0x{(cfg.status or 0) % U32:08X}",
        "runrate": str(INTERNAL_RATE_HZ),
        "prodname": cfg.product_name,
        "cfgcalsn": cfg.serial,
        "scfgfu": cfg.calibration.force_unit,
        "scfgtu": cfg.calibration.torque_unit,
        "cfgcpf": num(cfg.calibration.counts_per_force),
        "cfgcpt": num(cfg.calibration.counts_per_torque),
        "comrdte": "Enabled",
        "comrdtrate": str(cfg.rdt_rate_hz if cfg.rdt_rate_hz is not None else INTERNAL_RATE_HZ),
        "comrdtbsiz": str(cfg.buffer_records if cfg.buffer_records is not None else 1),
        **cfg.extra,
    }
    body = "".join(f"<{k}>{escape(str(v))}</{k}>" for k, v in fields.items())
    return f'<?xml version="1.0" encoding="utf-8"?>\n<netft>{body}</netft>\n'


# --------------------------------------------------------------------------------------------------
# TCP READCALINFO


def pack_calinfo_request() -> bytes:
    """The 20-byte READCALINFO request: command byte 1, 19 reserved zero bytes."""
    return bytes([TCP_READCALINFO]) + bytes(CALINFO_REQUEST_SIZE - 1)


def pack_calinfo_response(cal: Calibration, scale_factors: Sequence[int] = (1,) * 6) -> bytes:
    """The 24-byte READCALINFO reply ``!HBBII6H`` (emulator side)."""
    f_code = {v: k for k, v in FORCE_UNIT_CODES.items()}[cal.force_unit]
    t_code = {v: k for k, v in TORQUE_UNIT_CODES.items()}[cal.torque_unit]
    cpf, cpt = cal.counts_per_force, cal.counts_per_torque
    if not (float(cpf).is_integer() and float(cpt).is_integer() and cpf < U32 and cpt < U32):
        raise ConfigError(f"READCALINFO carries uint32 counts, got cpf={cpf}, cpt={cpt}")
    if len(scale_factors) != 6:
        raise ConfigError(f"expected 6 scale factors, got {len(scale_factors)}")
    return CALINFO_RESPONSE.pack(
        RDT_HEADER, f_code, t_code, int(cpf), int(cpt), *(int(s) for s in scale_factors)
    )


def unpack_calinfo_response(data: bytes) -> tuple[Calibration, tuple[int, ...]]:
    """Decode a READCALINFO reply -> (calibration, six scale factors)."""
    if len(data) != CALINFO_RESPONSE.size:
        raise DecodeError(f"READCALINFO reply must be {CALINFO_RESPONSE.size} bytes, got {len(data)}")
    header, fu, tu, cpf, cpt, *scales = CALINFO_RESPONSE.unpack(data)
    if header != RDT_HEADER:
        raise DecodeError(f"READCALINFO header must be 0x{RDT_HEADER:04x}, got 0x{header:04x}")
    if fu not in FORCE_UNIT_CODES:
        raise DecodeError(f"unknown force-unit code {fu}; expected 1..6")
    if tu not in TORQUE_UNIT_CODES:
        raise DecodeError(f"unknown torque-unit code {tu}; expected 1..6")
    cal = Calibration(float(cpf), float(cpt), FORCE_UNIT_CODES[fu], TORQUE_UNIT_CODES[tu])
    return cal, tuple(scales)


# --------------------------------------------------------------------------------------------------
# Tip-frame wrench and low-pass filter


def wrench_ft_to_tip(coAd_tip_ft: Array, F_ft: Array) -> Array:
    """``F_tip = Ad*_{T_tip_ft} F_ft`` (6,) [m; f]; paper eq. for f_n (section III-D).

    ``coAd_tip_ft`` is ``tdacm.se3.coAd(T_tip_ft)`` (6, 6), precomputed once by the caller.
    """
    return np.asarray(coAd_tip_ft, dtype=np.float64) @ np.asarray(F_ft, dtype=np.float64)


@dataclass(frozen=True)
class Biquad:
    """Second-order section ``y = (b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2) x``."""

    b: tuple[float, float, float]
    a: tuple[float, float]


def butterworth_lowpass(cutoff_hz: float, rate_hz: float) -> Biquad:
    """2nd-order Butterworth low-pass by the bilinear transform with pre-warping.

    Oppenheim & Schafer, section 7.1; unit DC gain, -3 dB at ``cutoff_hz``.
    """
    if not (0 < cutoff_hz < rate_hz / 2):
        raise ConfigError(f"cutoff must be in (0, {rate_hz / 2}) Hz, got {cutoff_hz}")
    k = math.tan(math.pi * cutoff_hz / rate_hz)
    q = 1.0 / math.sqrt(2.0)
    norm = 1.0 / (1.0 + k / q + k * k)
    b0 = k * k * norm
    return Biquad((b0, 2 * b0, b0), (2 * (k * k - 1) * norm, (1 - k / q + k * k) * norm))


def biquad_step(f: Biquad, state: Array, x: Array) -> tuple[Array, Array]:
    """One step of the transposed direct form II, per channel.

    ``state`` (2, n), ``x`` (n,) -> (new state (2, n), y (n,)). Pure: the caller keeps the state.
    """
    b0, b1, b2 = f.b
    a1, a2 = f.a
    y = b0 * x + state[0]
    s0 = b1 * x - a1 * y + state[1]
    s1 = b2 * x - a2 * y
    return np.stack((s0, s1)), y


def biquad_initial_state(f: Biquad, x0: Array) -> Array:
    """Steady-state filter state for a constant input ``x0`` (n,), so a filter starts settled."""
    b0, b1, b2 = f.b
    a1, a2 = f.a
    y = x0 * (b0 + b1 + b2) / (1 + a1 + a2)
    s1 = b2 * x0 - a2 * y
    s0 = y - b0 * x0
    return np.stack((s0, s1))
