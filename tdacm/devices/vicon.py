"""Vicon Tracker UDP Object Stream, as pure functions.

Layout (Vicon Tracker user guide, "UDP Object Stream"; all little-endian; cross-checked against
third-party parsers): a packet starts with ``<IB`` (frame number, number of items in the block);
each item is a 3-byte header ``<BH`` (item id, data size) followed by its data. Item id 0 is an
object: ``<24s6d`` (72 bytes): NUL-padded name, translation x y z in millimetres, rotation x y z
in radians as Euler angles XYZ. One object makes an 80-byte packet. Tracker sends to UDP port
51001 by default, at the camera rate (up to a few hundred Hz).

Rotation convention: the angles (rx, ry, rz) compose as the intrinsic sequence X, then Y', then Z''
(``R = Rx(rx) Ry(ry) Rz(rz)``), the reading used by the published Tracker parsers. The mocap service
exposes the other reading (extrinsic, ``Rz Ry Rx``) as a setting, so a lab can flip it after the
one-object check of docs/hardware.md without a code change.
"""

from __future__ import annotations

import enum
import struct
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tdacm import quat
from tdacm.errors import ConfigError, DecodeError

Array = NDArray[np.float64]

VICON_PORT = 51001
"""Default destination port of the Tracker UDP object stream."""
HEADER = struct.Struct("<IB")
ITEM_HEADER = struct.Struct("<BH")
OBJECT = struct.Struct("<24s6d")
ITEM_OBJECT = 0
"""Item id of an object."""
NAME_BYTES = 24
DEFAULT_PACKET_BYTES = 1024
"""Tracker's default UDP buffer size: up to 13 objects per packet."""


class EulerOrder(enum.StrEnum):
    """How (rx, ry, rz) compose into a rotation matrix."""

    XYZ_INTRINSIC = "xyz_intrinsic"  # R = Rx @ Ry @ Rz
    XYZ_EXTRINSIC = "xyz_extrinsic"  # R = Rz @ Ry @ Rx


@dataclass(frozen=True)
class ViconObject:
    """One tracked object as Tracker sends it: mm and rad, in the Vicon world frame."""

    name: str
    translation_mm: tuple[float, float, float]
    rotation_rad: tuple[float, float, float]


@dataclass(frozen=True)
class ViconFrame:
    """One packet: frame number and its objects (unknown item ids are skipped)."""

    frame_number: int
    objects: tuple[ViconObject, ...]


def _pack_object(obj: ViconObject) -> bytes:
    name = obj.name.encode("utf-8")
    if len(name) > NAME_BYTES - 1:
        raise ConfigError(f"Vicon object names hold at most {NAME_BYTES - 1} bytes, got {obj.name!r}")
    body = OBJECT.pack(name, *obj.translation_mm, *obj.rotation_rad)
    return ITEM_HEADER.pack(ITEM_OBJECT, OBJECT.size) + body


def pack_frame(frame: ViconFrame) -> bytes:
    """Encode one packet holding all objects of ``frame`` (at most 255)."""
    if len(frame.objects) > 255:
        raise ConfigError(f"a packet holds at most 255 items, got {len(frame.objects)}")
    head = HEADER.pack(frame.frame_number % (1 << 32), len(frame.objects))
    return head + b"".join(_pack_object(o) for o in frame.objects)


def pack_frames(frame: ViconFrame, max_bytes: int = DEFAULT_PACKET_BYTES) -> Iterator[bytes]:
    """Split a frame into packets of at most ``max_bytes``, each with the same frame number."""
    per = (max_bytes - HEADER.size) // (ITEM_HEADER.size + OBJECT.size)
    if per < 1:
        raise ConfigError(f"max_bytes={max_bytes} cannot hold one object")
    objs = frame.objects
    if not objs:
        yield pack_frame(frame)
        return
    for i in range(0, len(objs), per):
        yield pack_frame(ViconFrame(frame.frame_number, objs[i : i + per]))


def unpack_frame(data: bytes) -> ViconFrame:
    """Decode one packet; raises DecodeError on truncation, a wrong object size or a bad name."""
    if len(data) < HEADER.size:
        raise DecodeError(f"Vicon packet needs at least {HEADER.size} bytes, got {len(data)}")
    frame_number, n_items = HEADER.unpack_from(data, 0)
    off = HEADER.size
    objects = []
    for i in range(n_items):
        if off + ITEM_HEADER.size > len(data):
            raise DecodeError(f"Vicon packet truncated in item header {i} of {n_items}")
        item_id, size = ITEM_HEADER.unpack_from(data, off)
        off += ITEM_HEADER.size
        if off + size > len(data):
            raise DecodeError(
                f"Vicon item {i}: {size} data bytes announced, {len(data) - off} left"
            )
        if item_id == ITEM_OBJECT:
            if size != OBJECT.size:
                raise DecodeError(f"Vicon object item must be {OBJECT.size} bytes, got {size}")
            raw_name, tx, ty, tz, rx, ry, rz = OBJECT.unpack_from(data, off)
            try:
                name = raw_name.split(b"\0", 1)[0].decode("utf-8")
            except UnicodeDecodeError:
                raise DecodeError(f"Vicon object {i}: name is not UTF-8: {raw_name!r}") from None
            vals = np.array([tx, ty, tz, rx, ry, rz])
            if not np.all(np.isfinite(vals)):
                raise DecodeError(f"Vicon object {name!r}: non-finite pose {vals}")
            objects.append(ViconObject(name, (tx, ty, tz), (rx, ry, rz)))
        off += size
    return ViconFrame(frame_number, tuple(objects))


# --------------------------------------------------------------------------------------------------
# Rotations


def _rx(a: float) -> Array:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a: float) -> Array:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])


def _rz(a: float) -> Array:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def euler_xyz_to_R(r: Sequence[float], order: EulerOrder = EulerOrder.XYZ_INTRINSIC) -> Array:
    """(rx, ry, rz) rad -> R (3, 3); intrinsic: ``Rx Ry Rz``, extrinsic: ``Rz Ry Rx``."""
    rx, ry, rz = (float(v) for v in r)
    if order is EulerOrder.XYZ_INTRINSIC:
        return _rx(rx) @ _ry(ry) @ _rz(rz)
    return _rz(rz) @ _ry(ry) @ _rx(rx)


def R_to_euler_xyz(R: Array, order: EulerOrder = EulerOrder.XYZ_INTRINSIC) -> tuple[float, ...]:
    """Inverse of :func:`euler_xyz_to_R` on the principal branch (|ry| <= pi/2)."""
    R = np.asarray(R, dtype=np.float64)
    if order is EulerOrder.XYZ_INTRINSIC:
        # R = Rx Ry Rz: R[0,2] = sin ry; R[1,2] = -sin rx cos ry; R[0,1] = -cos ry sin rz
        ry = float(np.arcsin(np.clip(R[0, 2], -1.0, 1.0)))
        rx = float(np.arctan2(-R[1, 2], R[2, 2]))
        rz = float(np.arctan2(-R[0, 1], R[0, 0]))
    else:
        # R = Rz Ry Rx: R[2,0] = -sin ry; R[2,1] = cos ry sin rx; R[1,0] = sin rz cos ry
        ry = float(np.arcsin(np.clip(-R[2, 0], -1.0, 1.0)))
        rx = float(np.arctan2(R[2, 1], R[2, 2]))
        rz = float(np.arctan2(R[1, 0], R[0, 0]))
    return rx, ry, rz


def R_to_quat(R: Array) -> Array:
    """Rotation matrix -> unit quaternion (x, y, z, w) with w >= 0 (Shepperd's method)."""
    R = np.asarray(R, dtype=np.float64)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = np.array([(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s,
                      0.25 * s])
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = np.empty(4)
        q[i] = 0.25 * s
        q[j] = (R[j, i] + R[i, j]) / s
        q[k] = (R[k, i] + R[i, k]) / s
        q[3] = (R[k, j] - R[j, k]) / s
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def quat_to_R(q: Sequence[float]) -> Array:
    """Quaternion (x, y, z, w) -> R (3, 3); normalised first, DecodeError if it is zero."""
    v = np.array([float(c) for c in q])
    n = float(np.linalg.norm(v))
    if not np.isfinite(n) or n < 1e-12:
        raise DecodeError(f"quaternion must be finite and non-zero, got {tuple(v.tolist())}")
    return quat.quat_to_R(v / n)


# --------------------------------------------------------------------------------------------------
# Frames


def object_to_T(obj: ViconObject, order: EulerOrder = EulerOrder.XYZ_INTRINSIC) -> Array:
    """``T_vicon_obj`` (4, 4), SI (metres), from one object item."""
    T = np.eye(4)
    T[:3, :3] = euler_xyz_to_R(obj.rotation_rad, order)
    T[:3, 3] = np.asarray(obj.translation_mm, dtype=np.float64) * 1e-3
    return T


def T_to_object(name: str, T_vicon_obj: Array,
                order: EulerOrder = EulerOrder.XYZ_INTRINSIC) -> ViconObject:
    """Inverse of :func:`object_to_T` (emulator side)."""
    t = tuple(float(v) * 1e3 for v in np.asarray(T_vicon_obj)[:3, 3])
    r = R_to_euler_xyz(np.asarray(T_vicon_obj)[:3, :3], order)
    return ViconObject(name, t, r)  # type: ignore[arg-type]


def vicon_to_world(T_world_vicon: Array, T_vicon_obj: Array, T_obj_body: Array) -> Array:
    """``T_world_body = T_world_vicon T_vicon_obj T_obj_body`` (4, 4).

    ``T_world_vicon`` places the Vicon origin (set by the calibration wand) in tdacm ``world``;
    ``T_obj_body`` places our body frame (e.g. ``uav`` FLU) in the Vicon object's local frame.
    """
    return np.asarray(T_world_vicon) @ np.asarray(T_vicon_obj) @ np.asarray(T_obj_body)
