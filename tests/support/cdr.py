"""A small CDR reader written from the OMG CDR rules and the ROS 2 ``.msg`` definitions,
independent of rosbags, for tests that check the bridge's payloads.

The rules (OMG CDR, XCDR1 "plain" as ROS 2's Fast-CDR writes it): a 4-byte encapsulation header
(``00 01 00 00``: CDR, little-endian), then each primitive aligned to its own size counted from
the end of that header; a string is a uint32 length that counts the terminating NUL, then the
bytes; a sequence (``T[]``) is a uint32 count then the elements; a fixed array (``T[9]``) is the
elements alone. The decoders below follow the field order of each Jazzy message definition
(common_interfaces, jazzy) and return plain dicts.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any, TypeVar

X = TypeVar("X")


class CdrReader:
    def __init__(self, data: bytes) -> None:
        if data[:4] != b"\x00\x01\x00\x00":
            raise ValueError(f"not CDR little-endian: header {data[:4].hex()}")
        self.body = data[4:]
        self.pos = 0

    def _read(self, fmt: str) -> Any:
        size = struct.calcsize(fmt)
        self.pos += -self.pos % size
        (v,) = struct.unpack_from("<" + fmt, self.body, self.pos)
        self.pos += size
        return v

    def u8(self) -> int:
        return int(self._read("B"))

    def u32(self) -> int:
        return int(self._read("I"))

    def i32(self) -> int:
        return int(self._read("i"))

    def f64(self) -> float:
        return float(self._read("d"))

    def f64s(self, n: int) -> tuple[float, ...]:
        return tuple(self.f64() for _ in range(n))

    def bytes_seq(self) -> bytes:
        n = self.u32()
        raw = self.body[self.pos : self.pos + n]
        if len(raw) != n:
            raise ValueError(f"a uint8[] of {n} bytes runs past the end")
        self.pos += n
        return bytes(raw)

    def string(self) -> str:
        raw = self.bytes_seq()
        if not raw.endswith(b"\x00"):
            raise ValueError("CDR string without its NUL")
        return raw[:-1].decode()

    def seq(self, element: Callable[[CdrReader], X]) -> list[X]:
        return [element(self) for _ in range(self.u32())]

    def end(self) -> None:
        """Every byte read (a writer may not pad after the last field)."""
        if self.pos != len(self.body):
            raise ValueError(f"{len(self.body) - self.pos} bytes left after the message")


def _header(r: CdrReader) -> dict[str, Any]:
    """std_msgs/Header: builtin_interfaces/Time (int32 sec, uint32 nanosec), string frame_id."""
    sec, nanosec = r.i32(), r.u32()
    return {"stamp_ns": sec * 1_000_000_000 + nanosec, "frame_id": r.string()}


def _decode(data: bytes, body: Callable[[CdrReader], dict[str, Any]]) -> dict[str, Any]:
    r = CdrReader(data)
    out = body(r)
    r.end()
    return out


def wrench_stamped(data: bytes) -> dict[str, Any]:
    """geometry_msgs/msg/WrenchStamped: Header, Wrench (Vector3 force, Vector3 torque)."""

    def body(r: CdrReader) -> dict[str, Any]:
        h = _header(r)
        return {**h, "force": r.f64s(3), "torque": r.f64s(3)}

    return _decode(data, body)


def pose_stamped(data: bytes) -> dict[str, Any]:
    """geometry_msgs/msg/PoseStamped: Header, Pose (Point position, Quaternion x y z w)."""

    def body(r: CdrReader) -> dict[str, Any]:
        h = _header(r)
        return {**h, "position": r.f64s(3), "orientation": r.f64s(4)}

    return _decode(data, body)


def compressed_image(data: bytes) -> dict[str, Any]:
    """sensor_msgs/msg/CompressedImage: Header, string format, uint8[] data."""

    def body(r: CdrReader) -> dict[str, Any]:
        h = _header(r)
        return {**h, "format": r.string(), "data": r.bytes_seq()}

    return _decode(data, body)


def camera_info(data: bytes) -> dict[str, Any]:
    """sensor_msgs/msg/CameraInfo: Header, uint32 height, width, string distortion_model,
    float64[] d, float64[9] k, float64[9] r, float64[12] p, uint32 binning_x, binning_y,
    RegionOfInterest roi (uint32 x_offset, y_offset, height, width, bool do_rectify)."""

    def body(r: CdrReader) -> dict[str, Any]:
        h = _header(r)
        height, width, model = r.u32(), r.u32(), r.string()
        d = r.f64s(r.u32())
        k, rr, p = r.f64s(9), r.f64s(9), r.f64s(12)
        binning = (r.u32(), r.u32())
        roi = (r.u32(), r.u32(), r.u32(), r.u32(), bool(r.u8()))
        return {**h, "height": height, "width": width, "distortion_model": model, "d": d,
                "k": k, "r": rr, "p": p, "binning": binning, "roi": roi}  # fmt: skip

    return _decode(data, body)


def tf_message(data: bytes) -> list[dict[str, Any]]:
    """tf2_msgs/msg/TFMessage: TransformStamped[] (Header, string child_frame_id, Transform:
    Vector3 translation, Quaternion rotation x y z w)."""

    def transform(r: CdrReader) -> dict[str, Any]:
        h = _header(r)
        child = r.string()
        return {**h, "child_frame_id": child, "translation": r.f64s(3), "rotation": r.f64s(4)}

    return _decode(data, lambda r: {"transforms": r.seq(transform)})["transforms"]  # type: ignore[no-any-return]


def diagnostic_array(data: bytes) -> dict[str, Any]:
    """diagnostic_msgs/msg/DiagnosticArray: Header, DiagnosticStatus[] (byte level, string name,
    message, hardware_id, KeyValue[] values: string key, value)."""

    def status(r: CdrReader) -> dict[str, Any]:
        level, name, message, hw = r.u8(), r.string(), r.string(), r.string()
        values = dict(r.seq(lambda q: (q.string(), q.string())))
        return {"level": level, "name": name, "message": message, "hardware_id": hw,
                "values": values}  # fmt: skip

    def body(r: CdrReader) -> dict[str, Any]:
        h = _header(r)
        return {**h, "status": r.seq(status)}

    return _decode(data, body)


BY_TYPE: dict[str, Callable[[bytes], Any]] = {
    "geometry_msgs/msg/WrenchStamped": wrench_stamped,
    "sensor_msgs/msg/CompressedImage": compressed_image,
    "sensor_msgs/msg/CameraInfo": camera_info,
    "geometry_msgs/msg/PoseStamped": pose_stamped,
    "tf2_msgs/msg/TFMessage": tf_message,
    "diagnostic_msgs/msg/DiagnosticArray": diagnostic_array,
}
"""ROS type -> its decoder."""
