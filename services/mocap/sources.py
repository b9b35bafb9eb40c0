"""Pose sources of the mocap service. Vicon Tracker's UDP object stream is the one built in.

A source yields :class:`PoseBatch` es: the poses of one frame (or one packet of it) in the mocap
system's own frame, in SI units. To add Vicon DataStream or VRPN, implement :class:`PoseSource`
(``receive`` + ``close``) and register a factory in :data:`SOURCES`; the service (frame mapping,
health, publishing) stays as it is.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from tdacm.devices import vicon
from tdacm.errors import ConfigError, DecodeError


@dataclass(frozen=True)
class BodyPose:
    """One rigid body: its name in the mocap system and ``T_src_obj`` (4, 4), metres."""

    name: str
    T_src_obj: np.ndarray


@dataclass(frozen=True)
class PoseBatch:
    """The bodies of one frame; ``frame_number`` as the mocap system counts (for loss)."""

    frame_number: int
    bodies: tuple[BodyPose, ...]


class PoseSource(Protocol):
    """What the mocap service needs from a mocap system."""

    def receive(self, timeout_s: float) -> PoseBatch | None:
        """The next batch, or None if nothing came within ``timeout_s``.

        Raises DecodeError for a malformed message (the service counts it and goes on).
        """

    def close(self) -> None: ...


class ViconUdpSource:
    """Vicon Tracker UDP Object Stream: listens on ``bind_host:port`` (Tracker sends to it)."""

    def __init__(self, bind_host: str, port: int, euler_order: vicon.EulerOrder) -> None:
        self.order = euler_order
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        try:
            self.sock.bind((bind_host, port))
        except OSError as e:
            self.sock.close()
            raise ConfigError(f"cannot bind UDP {bind_host}:{port}: {e}") from None

    @property
    def port(self) -> int:
        return int(self.sock.getsockname()[1])

    def receive(self, timeout_s: float) -> PoseBatch | None:
        self.sock.settimeout(timeout_s)
        try:
            data = self.sock.recv(65536)
        except TimeoutError:
            return None
        except ConnectionRefusedError:
            time.sleep(min(timeout_s, 0.05))
            return None
        frame = vicon.unpack_frame(data)
        return PoseBatch(frame.frame_number, tuple(
            BodyPose(o.name, vicon.object_to_T(o, self.order)) for o in frame.objects))

    def close(self) -> None:
        self.sock.close()


SOURCES: dict[str, Callable[..., PoseSource]] = {
    "vicon_udp": lambda s: ViconUdpSource(s.bind_host, s.port, s.euler_order),
}
"""Source kind -> factory taking the service settings."""


def make_source(kind: str, settings: Any) -> PoseSource:
    try:
        factory = SOURCES[kind]
    except KeyError:
        raise ConfigError(f"unknown pose source {kind!r}; available: {sorted(SOURCES)}") from None
    return factory(settings)


__all__ = ["SOURCES", "BodyPose", "DecodeError", "PoseBatch", "PoseSource", "ViconUdpSource",
           "make_source"]
