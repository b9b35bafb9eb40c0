"""Vicon Tracker emulator: sends the UDP Object Stream of named objects to one destination.

Packets follow :mod:`tdacm.devices.vicon` byte for byte (``<IB`` + items ``<BH24s6d``, mm and
rad, Euler XYZ). Objects move on simple trajectories (``static`` or ``circle``) or, with
``source: bus``, follow ``sim/truth`` (uav, tip, camera poses) mapped back into the Vicon frame,
so the real mocap service runs unchanged against the simulator (hardware-in-the-loop).

Faults: ``loss`` drops that fraction of packets; at run time SIGUSR1 toggles a mute (lost stream)
and SIGUSR2 toggles ``fault_loss`` with the objects of ``fault_hide`` left out.
The sending socket binds loopback port 0 (or ``bind_port``); the ports are printed as one JSON line.
"""

from __future__ import annotations

import json
import logging
import math
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable
from typing import Literal

import numpy as np
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from pydantic import BaseModel, ConfigDict, Field

from schemas import codec, sim_pb2
from services.runtime import Service, ServiceSettings
from services.runtime.emulator import emulator_main, until_stopped
from services.runtime.signals import StopSignal
from tdacm.devices import vicon
from tdacm.model.params import Pose
from tdacm.se3 import inv

log = logging.getLogger("mocap.emulator")


class EmulatedObject(BaseModel):
    """One tracked object: its Vicon name and how it moves (poses in the Vicon frame, SI)."""

    model_config = ConfigDict(extra="forbid")
    name: str
    trajectory: Literal["static", "circle"] = "static"
    pose: Pose = Field(default_factory=Pose, description="static pose / centre")
    radius: float = Field(0.5, ge=0, description="circle radius, m")
    period_s: float = Field(10.0, gt=0, description="circle period, s")
    truth: str = Field("uav", description="bus: the sim frame followed: a SimTruth pose field "
                       "(uav, tip, camera) or a child_frame_id of the frames topic")
    T_obj_body: Pose = Field(default_factory=Pose,
                                    description="bus: our body frame in the object frame")


class ViconEmulatorSettings(ServiceSettings):
    """Settings of the Vicon emulator (``--config FILE.yaml``, ``--set key=value``)."""
    host: str = "127.0.0.1"
    bind_port: int = Field(0, ge=0, le=65535)
    dest_host: str = "127.0.0.1"
    dest_port: int = Field(vicon.VICON_PORT, ge=1, le=65535)
    rate_hz: float = Field(100.0, gt=0, le=2000)
    objects: list[EmulatedObject] = Field(
        default_factory=lambda: [EmulatedObject(name="acm1_uav")])
    loss: float = Field(0.0, ge=0, le=1, description="fraction of packets dropped")
    fault_loss: float = Field(0.4, ge=0, le=1, description="loss while the SIGUSR2 fault is on")
    fault_hide: list[str] = Field(default_factory=list,
                                  description="objects not sent while the SIGUSR2 fault is on")
    euler_order: vicon.EulerOrder = vicon.EulerOrder.XYZ_INTRINSIC
    max_packet_bytes: int = Field(vicon.DEFAULT_PACKET_BYTES, ge=80, le=65000)
    seed: int = 0
    source: Literal["trajectory", "bus"] = "trajectory"
    T_world_vicon: Pose = Field(default_factory=Pose,
                                       description="bus: the Vicon origin in tdacm world")
    bus_input: Literal["truth", "frames"] = Field(
        "truth", description="bus source: sim/truth poses, or a FrameTransforms topic (the sim's "
        "own mocap model, with topics.mocap remapped, e.g. to sim/mocap/pose)")
    bus_topic: str | None = Field(None, description="default sim/truth or sim/mocap/pose")


def trajectory_T(obj: EmulatedObject, t: float) -> np.ndarray:
    """``T_vicon_obj`` at time ``t`` (s) for a static or circular trajectory (yaw on the tangent)."""
    T = obj.pose.matrix()
    if obj.trajectory == "circle":
        w = 2 * math.pi / obj.period_s
        c, s = math.cos(w * t), math.sin(w * t)
        offset = np.array([obj.radius * c, obj.radius * s, 0.0])
        Rz = np.array([[-s, -c, 0.0], [c, -s, 0.0], [0.0, 0.0, 1.0]])  # x along the velocity
        T = T.copy()
        T[:3, 3] = T[:3, 3] + offset
        T[:3, :3] = Rz @ T[:3, :3]
    return T


class ViconEmulator:
    """Sends one frame per period to ``dest``; ``start()``, then ``close()``."""

    def __init__(self, s: ViconEmulatorSettings) -> None:
        self.s = s
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((s.host, s.bind_port))
        self._rng = np.random.default_rng(s.seed)
        self._stop = threading.Event()
        self.mute = False
        self.fault = False         # SIGUSR2: fault_loss and fault_hide apply
        self._said = (False, False)  # (mute, fault) as last logged, by the sending thread
        self.frame_number = 0
        self.stats = {"frames": 0, "packets": 0, "dropped": 0, "muted": 0}
        self._pose_fn: Callable[[EmulatedObject, float], np.ndarray | None] = (
            lambda o, t: trajectory_T(o, t))
        self._thread = threading.Thread(target=self._loop, name="vicon-tx", daemon=True)

    @property
    def ports(self) -> dict[str, int]:
        return {"bind_port": self.sock.getsockname()[1], "dest_port": self.s.dest_port}

    def set_pose_source(self, fn: Callable[[EmulatedObject, float], np.ndarray | None]) -> None:
        """``fn(object, t) -> T_vicon_obj`` or None (object not seen this frame)."""
        self._pose_fn = fn

    def start(self) -> ViconEmulator:
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.sock.close()

    def frame(self, t: float) -> vicon.ViconFrame:
        objs = []
        for o in self.s.objects:
            if self.fault and o.name in self.s.fault_hide:
                continue
            T = self._pose_fn(o, t)
            if T is not None:
                objs.append(vicon.T_to_object(o.name, T, self.s.euler_order))
        return vicon.ViconFrame(self.frame_number, tuple(objs))

    def _say_toggles(self) -> None:
        """Log a mute or fault toggled since the last frame (SIGUSR1, SIGUSR2)."""
        now = (self.mute, self.fault)
        if now == self._said:
            return
        if now[0] != self._said[0]:
            log.warning("stream %s", "muted" if now[0] else "resumed")
        if now[1] != self._said[1]:
            log.warning("fault (loss %.0f %%, hidden %s) %s", 100 * self.s.fault_loss,
                        self.s.fault_hide, "on" if now[1] else "off")
        self._said = now

    def _loop(self) -> None:
        period = 1.0 / self.s.rate_hz
        t0 = time.monotonic()
        k = 0
        dest = (self.s.dest_host, self.s.dest_port)
        while not self._stop.is_set():
            k += 1
            delay = t0 + k * period - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)
            elif delay < -1.0:             # far behind: resynchronise, frames are lost anyway
                t0, k = time.monotonic(), 0
            self.frame_number += 1
            self.stats["frames"] += 1
            self._say_toggles()
            fr = self.frame(time.monotonic() - t0 if k else 0.0)
            for pkt in vicon.pack_frames(fr, self.s.max_packet_bytes):
                if self.mute:
                    self.stats["muted"] += 1
                    continue
                loss = self.s.fault_loss if self.fault else self.s.loss
                if loss and self._rng.random() < loss:
                    self.stats["dropped"] += 1
                    continue
                try:
                    self.sock.sendto(pkt, dest)
                    self.stats["packets"] += 1
                except OSError as e:       # nobody listening yet (ICMP refused): keep going
                    log.debug("sendto %s: %s", dest, e)


class MocapEmulatorService(Service[ViconEmulatorSettings]):
    """The emulator on the bus: objects follow ``sim/truth`` (hardware-in-the-loop).

    ``T_vicon_obj = T_world_vicon^-1 T_world_x T_obj_body^-1`` for x in uav, tip, camera.
    """

    name = "mocap_emulator"
    settings_type = ViconEmulatorSettings

    def setup(self) -> None:
        self.T_vicon_world = inv(self.settings.T_world_vicon.matrix())
        self.emu = ViconEmulator(self.settings)
        self.emu.set_pose_source(self.pose)
        s = self.settings
        self.frames: dict[str, np.ndarray] = {}
        if s.bus_input == "truth":
            self.subscribe(s.bus_topic or "sim/truth", sim_pb2.SimTruth, self.on_truth, queue=1,
                           stale_after_s=0.5)
        else:
            self.subscribe(s.bus_topic or "sim/mocap/pose", FrameTransforms, self.on_frames,
                           queue=1, stale_after_s=0.5)
        self.emu.start()
        print(json.dumps({"emulator": "mocap", **self.emu.ports}), flush=True)
        self.log.info("mocap emulator (bus mode): %s", self.emu.ports)

    def on_truth(self, m: sim_pb2.SimTruth) -> None:
        for name in ("uav", "tip", "camera"):
            self.frames[name] = codec.decode_pose_matrix(getattr(m, name))

    def on_frames(self, m: FrameTransforms) -> None:
        for tf in m.transforms:
            if tf.parent_frame_id == "world":
                self.frames[tf.child_frame_id] = codec.decode_transform_matrix(tf)

    def pose(self, o: EmulatedObject, _t: float) -> np.ndarray | None:
        T = self.frames.get(o.truth)
        if T is None:
            return None
        return self.T_vicon_world @ T @ inv(o.T_obj_body.matrix())

    def teardown(self) -> None:
        self.emu.close()


def _standalone(s: ViconEmulatorSettings) -> int:
    emu = ViconEmulator(s)
    stop = StopSignal()  # the handler only notes it (services/runtime/signals.py)

    # the handlers only flip a flag: logging from a handler can deadlock on the logging lock
    # (services/runtime/signals.py); the sending thread logs the change
    signal.signal(signal.SIGUSR1, lambda *_: setattr(emu, "mute", not emu.mute))
    signal.signal(signal.SIGUSR2, lambda *_: setattr(emu, "fault", not emu.fault))
    emu.start()                # after the handlers: a signal right after the ports line is safe
    print(json.dumps({"emulator": "mocap", **emu.ports}), flush=True)
    log.info("Vicon emulator -> %s:%d, %d objects at %.0f Hz", s.dest_host, s.dest_port,
             len(s.objects), s.rate_hz)
    return until_stopped(emu.close, stop=stop)


def main(argv: list[str] | None = None) -> int:
    """``tdacm run mocap.emulator [--config F] [--set k=v]``; ``source=bus`` joins the bus."""
    return emulator_main("mocap.emulator", MocapEmulatorService, argv, _standalone)


if __name__ == "__main__":
    sys.exit(main())
