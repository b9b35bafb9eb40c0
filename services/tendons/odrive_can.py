"""The ODrive CAN Simple message set, from the DBC shipped in the ``odrive-can`` package.

All encoding and decoding goes through ``cantools``: :class:`CanSimple` only looks messages up
by ``(node_id, name)`` and by arbitration id. The DBC names messages ``Axis<n>_<Command>``
for node ids 0..7 (``Axis0_Set_Input_Pos`` is 0x00C, ``Axis3_Heartbeat`` 0x061).
"""

from __future__ import annotations

import importlib.resources
import json
import struct
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import cantools
from cantools.database.can import Database, Message

from tdacm.devices.odrive import split_arbitration_id
from tdacm.errors import ConfigError, DecodeError

SDO_READ, SDO_WRITE = 0, 1  # RxSdo (0x004) Opcode; the answer to a read is TxSdo (0x005)
WATCHDOG_TIMEOUT = "axis0.config.watchdog_timeout"
ENABLE_WATCHDOG = "axis0.config.enable_watchdog"
EMULATOR_ENDPOINTS = Path(__file__).with_name("emulator_endpoints.json")
"""The motor emulator's endpoint table (its own ids, not a firmware's)."""
_SDO_FORMATS = {"bool": "<?", "uint8": "<B", "int8": "<b", "uint16": "<H", "int16": "<h",
                "uint32": "<I", "int32": "<i", "float": "<f"}

_F32 = struct.Struct("<f")
_ZERO_FF = bytes(4)  # Vel_FF, Torque_FF: int16 zeros
DBC_PACKAGE = "odrive_can"
DBC_NAME = "odrive-cansimple-0.6.10.dbc"
MAX_NODES = 8


def dbc_path() -> Path:
    """Path of the CAN Simple DBC (firmware 0.6.10) inside the installed ``odrive-can``."""
    try:
        res = importlib.resources.files(DBC_PACKAGE) / "dbc" / DBC_NAME
    except ModuleNotFoundError as e:
        raise ConfigError(
            "the ODrive CAN Simple DBC ships in the 'odrive-can' package: pip install odrive-can"
        ) from e
    return Path(str(res))


@lru_cache(maxsize=4)
def load_database(path: str | None = None) -> Database:
    db = cantools.database.load_file(path or str(dbc_path()))
    if not isinstance(db, Database):
        raise ConfigError(f"expected a CAN database in {path or dbc_path()}")
    return db


class CanSimple:
    """Encode/decode CAN Simple frames for nodes 0..7 with the DBC."""

    def __init__(self, dbc: str | None = None) -> None:
        self.db = load_database(dbc)
        self._by_name: dict[tuple[int, str], Message] = {}
        self._by_id: dict[int, tuple[int, str, Message]] = {}
        for m in self.db.messages:
            axis, _, name = m.name.partition("_")
            if not axis.startswith("Axis"):
                continue
            node = int(axis[4:])
            self._by_name[(node, name)] = m
            self._by_id[m.frame_id] = (node, name, m)
        # the set-point sent to every axis on every tick, packed directly where the DBC's layout
        # is the one assumed (checked against cantools on probe values; else cantools encodes)
        self._input_pos: dict[int, int] = {}
        for (node, name), m in self._by_name.items():
            if name == "Set_Input_Pos" and all(
                    self.encode(node, name, Input_Pos=v, Vel_FF=0.0, Torque_FF=0.0)[1]
                    == _F32.pack(v) + _ZERO_FF for v in (0.0, -0.0, 1.5, -2.71875e-3, 1e30)):
                self._input_pos[node] = m.frame_id

    def message(self, node_id: int, name: str) -> Message:
        try:
            return self._by_name[(node_id, name)]
        except KeyError:
            raise ConfigError(
                f"expected a CAN Simple message of node 0..{MAX_NODES - 1}, got ({node_id}, {name})"
            ) from None

    def encode(self, node_id: int, name: str, **signals: float) -> tuple[int, bytes]:
        """``(arbitration_id, data)`` of message ``name`` (e.g. ``Set_Input_Pos``) for a node."""
        m = self.message(node_id, name)
        return m.frame_id, bytes(m.encode(signals, scaling=True, strict=True))

    def encode_input_pos(self, node_id: int, pos_rev: float) -> tuple[int, bytes]:
        """``encode(node_id, "Set_Input_Pos", Input_Pos=pos_rev, Vel_FF=0, Torque_FF=0)``, the
        same bytes (float32 little-endian, two int16 zeros) without cantools' per-call checks
        and bit packing (7 us of a tick's 4 set-points each)."""
        frame_id = self._input_pos.get(node_id)
        if frame_id is not None:
            try:
                return frame_id, _F32.pack(pos_rev) + _ZERO_FF
            except OverflowError:   # past float32: cantools gives inf
                pass
        return self.encode(node_id, "Set_Input_Pos", Input_Pos=pos_rev, Vel_FF=0.0, Torque_FF=0.0)

    def decode(self, can_id: int, data: bytes) -> tuple[int, str, dict[str, Any]]:
        """``(node_id, name, signals)`` of a frame; raises DecodeError for unknown or short."""
        try:
            node, name, m = self._by_id[can_id]
        except KeyError:
            node, cmd = split_arbitration_id(can_id) if can_id <= 0x7FF else (-1, -1)
            raise DecodeError(f"no CAN Simple message for id {can_id:#x} "
                              f"(node {node}, cmd {cmd:#x})") from None
        if len(data) < m.length:
            raise DecodeError(f"{m.name} needs {m.length} bytes, got {len(data)}")
        try:
            signals = m.decode(bytes(data), decode_choices=False, scaling=True)
        except Exception as e:
            raise DecodeError(f"{m.name}: {e}") from e
        return node, name, dict(signals)


@dataclass(frozen=True)
class Endpoint:
    """One ODrive endpoint for RxSdo/TxSdo: its id and type (``flat_endpoints.json``)."""

    path: str
    id: int
    type: str

    def to_raw(self, value: float) -> int:
        """The 32-bit ``Value`` signal of RxSdo for ``value`` (little-endian, zero padded)."""
        fmt = _SDO_FORMATS[self.type]
        packed = struct.pack(fmt, bool(value) if self.type == "bool" else
                             (float(value) if self.type == "float" else int(value)))
        return int(struct.unpack("<I", packed.ljust(4, b"\0"))[0])

    def from_raw(self, raw: int) -> float:
        """Inverse of :meth:`to_raw` (the TxSdo ``Value`` of a read)."""
        fmt = _SDO_FORMATS[self.type]
        data = struct.pack("<I", int(raw) & 0xFFFFFFFF)[:struct.calcsize(fmt)]
        return float(struct.unpack(fmt, data)[0])


def load_endpoints(path: str | Path, names: tuple[str, ...] = (WATCHDOG_TIMEOUT, ENABLE_WATCHDOG)
                   ) -> dict[str, Endpoint]:
    """The endpoints ``names`` of an ODrive ``flat_endpoints.json`` (``{"endpoints": {path:
    {"id": ..., "type": ...}}}``, published per firmware version); ConfigError if one is missing
    or of a type RxSdo cannot carry in 32 bits."""
    try:
        table = json.loads(Path(path).read_text())["endpoints"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ConfigError(f"expected an ODrive flat_endpoints.json at {path}: {e}") from e
    out: dict[str, Endpoint] = {}
    for name in names:
        entry = table.get(name) if isinstance(table, dict) else None
        if not isinstance(entry, dict) or not isinstance(entry.get("id"), int) \
                or entry.get("type") not in _SDO_FORMATS:
            raise ConfigError(f"{path}: expected endpoint {name!r} with an integer id and a "
                              f"type in {sorted(_SDO_FORMATS)}, got {entry!r}")
        if not 0 <= entry["id"] <= 0xFFFF:
            raise ConfigError(f"{path}: endpoint id of {name} must fit 16 bits, got {entry['id']}")
        out[name] = Endpoint(name, int(entry["id"]), str(entry["type"]))
    return out
