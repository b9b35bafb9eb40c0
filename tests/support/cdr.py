"""A small CDR reader written from the OMG CDR rules, independent of rosbags, for tests that
check the bridge's payloads: little-endian (encapsulation 0x0001), each primitive aligned to its
size counted from the end of the 4-byte encapsulation header, strings as a uint32 length that
includes the terminating NUL."""

from __future__ import annotations

import struct


class CdrReader:
    def __init__(self, data: bytes) -> None:
        if data[:4] != b"\x00\x01\x00\x00":
            raise ValueError(f"not CDR little-endian: header {data[:4].hex()}")
        self.body = data[4:]
        self.pos = 0

    def _read(self, fmt: str) -> float | int:
        size = struct.calcsize(fmt)
        self.pos += -self.pos % size
        (v,) = struct.unpack_from("<" + fmt, self.body, self.pos)
        self.pos += size
        return v  # type: ignore[no-any-return]

    def u32(self) -> int:
        return int(self._read("I"))

    def i32(self) -> int:
        return int(self._read("i"))

    def f64(self) -> float:
        return float(self._read("d"))

    def string(self) -> str:
        n = self.u32()
        raw = self.body[self.pos : self.pos + n]
        self.pos += n
        if not raw.endswith(b"\x00"):
            raise ValueError("CDR string without its NUL")
        return raw[:-1].decode()

    def done(self) -> bool:
        return self.pos == len(self.body)


def wrench_stamped(data: bytes) -> dict[str, object]:
    """geometry_msgs/msg/WrenchStamped: Header (Time sec, nanosec; frame_id), force, torque."""
    r = CdrReader(data)
    sec, nanosec, frame = r.i32(), r.u32(), r.string()
    force = tuple(r.f64() for _ in range(3))
    torque = tuple(r.f64() for _ in range(3))
    if not r.done():
        raise ValueError("bytes left after a WrenchStamped")
    return {"stamp_ns": sec * 1_000_000_000 + nanosec, "frame_id": frame, "force": force, "torque": torque}
