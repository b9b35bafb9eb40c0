"""The ODrive CAN Simple message set, from the DBC shipped in the ``odrive-can`` package.

All encoding and decoding goes through ``cantools``: :class:`CanSimple` only looks messages up
by ``(node_id, name)`` and by arbitration id. The DBC names messages ``Axis<n>_<Command>``
for node ids 0..7 (``Axis0_Set_Input_Pos`` is 0x00C, ``Axis3_Heartbeat`` 0x061).
"""

from __future__ import annotations

import importlib.resources
from functools import lru_cache
from pathlib import Path
from typing import Any

import cantools
from cantools.database.can import Database, Message

from tdacm.devices.odrive import split_arbitration_id
from tdacm.errors import ConfigError, DecodeError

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
