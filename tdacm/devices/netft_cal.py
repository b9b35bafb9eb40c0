"""ATI Net F/T calibration: force and torque units, counts to wrench, ``/netftapi2.xml`` and
READCALINFO, as pure functions.

Sources: ATI Net F/T manual 9620-05-NET FT, sections "TCP interface" and "XML configuration page"
(the layouts are summarised in :mod:`tdacm.devices.rdt`'s docstring). ``GET /netftapi2.xml`` gives
``cfgcpf`` / ``cfgcpt`` (counts per force / torque unit) and ``scfgfu`` / ``scfgtu`` (unit
strings); TCP port 49151 READCALINFO answers 24 bytes ``!HBBII6H``.

Wrenches leave this module in the tdacm order ``[torque (N m); force (N)]`` (``F_ft``, frame ``ft``).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from tdacm.devices.rdt import (
    CALINFO_REQUEST_SIZE,
    CALINFO_RESPONSE,
    INT32_MAX,
    INT32_MIN,
    INTERNAL_RATE_HZ,
    RDT_HEADER,
    TCP_READCALINFO,
    U32,
    Array,
)
from tdacm.errors import ConfigError, DecodeError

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
    return np.array(counts_to_wrench_tuple(cal, counts), dtype=np.float64)


def counts_to_wrench_tuple(cal: Calibration, counts: Sequence[int]) -> tuple[float, ...]:
    """:func:`counts_to_wrench` as six floats [torque N m; force N], for the 1 kHz record path:
    the same IEEE products (an int32 count is exact in a double), without numpy's per-call cost."""
    if len(counts) != 6:
        raise DecodeError(f"expected 6 counts, got {len(counts)}")
    fx, fy, fz, tx, ty, tz = counts
    kf, kt = cal.newton_per_count, cal.newton_metre_per_count
    return (float(tx) * kt, float(ty) * kt, float(tz) * kt,
            float(fx) * kf, float(fy) * kf, float(fz) * kf)


def _int32(x: float) -> int:
    """``x`` rounded half to even (as ``np.rint``) and clipped to int32."""
    return min(INT32_MAX, max(INT32_MIN, round(x)))


def wrench_to_counts(cal: Calibration, F_ft: Array) -> tuple[int, int, int, int, int, int]:
    """``F_ft`` (6,) [torque N m; force N] -> counts Fx..Tz, rounded half to even and clipped to
    int32.

    The inverse of :func:`counts_to_wrench` up to half a count (used by the emulator, per record:
    plain floats, the same quotients as numpy's).
    """
    F = np.asarray(F_ft, dtype=np.float64)
    if F.shape != (6,):
        raise ConfigError(f"expected a wrench of shape (6,), got {F.shape}")
    tx, ty, tz, fx, fy, fz = F.tolist()
    if not all(map(math.isfinite, (tx, ty, tz, fx, fy, fz))):
        raise ConfigError(f"wrench must be finite, got {F}")
    kf, kt = cal.newton_per_count, cal.newton_metre_per_count
    return (_int32(fx / kf), _int32(fy / kf), _int32(fz / kf),
            _int32(tx / kt), _int32(ty / kt), _int32(tz / kt))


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
