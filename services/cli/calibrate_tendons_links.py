"""The two links of ``tdacm calibrate tendons`` (services/cli/calibrate_tendons.py): the drives
on CAN (python-can on the tendons service's interface, CAN Simple through the DBC, feedback per
motor, and any command frame from another client, which means a second master on the bus) and
the bus it is gated by (``safety/state``, with its receipt time for the fail-closed deadline, and
the newest ``mocap/pose`` of each frame for the straightness check)."""

from __future__ import annotations

import argparse
import threading
import time
from typing import Any

import can
import numpy as np

from schemas import codec
from services.tendons.can_link import open_bus, recv_frame
from services.tendons.enable import MotorFeedback
from services.tendons.odrive_can import CanSimple
from services.tendons.service import TendonsSettings
from tdacm import safety as sf
from tdacm.errors import DecodeError

COMMANDS = {"Set_Input_Pos", "Set_Input_Vel", "Set_Input_Torque", "Set_Axis_State",
            "Set_Controller_Mode"}
"""Frames that only a master sends: seen from another client, the bus has two."""


class Drives:
    """The CAN side: python-can on the tendons settings' interface; feedback per motor."""

    def __init__(self, s: TendonsSettings) -> None:
        self.s, self.cs = s, CanSimple()
        self.bus = open_bus(s)
        self.index = {node: i for i, node in enumerate(s.node_ids)}
        self.fb = [MotorFeedback() for _ in s.node_ids]
        self.torque_seq = [0] * len(s.node_ids)
        self.foreign: set[int] = set()
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._rx, name="calibrate-can", daemon=True)
        self.thread.start()

    def send(self, i: int, name: str, **signals: float) -> None:
        can_id, data = self.cs.encode(self.s.node_ids[i], name, **signals)
        self.bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))

    def _rx(self) -> None:
        while not self.stop.is_set():
            try:
                got = recv_frame(self.bus, self.cs, self.index)
            except can.CanError:
                time.sleep(0.05)
                continue
            except DecodeError:
                continue
            if got is None:
                continue
            i, name, sig = got
            with self.lock:
                if name in COMMANDS:
                    self.foreign.add(self.s.node_ids[i])  # the hub does not echo our own frames
                elif self.fb[i].update(name, sig) and name == "Get_Torques":
                    self.torque_seq[i] += 1

    def snapshot(self) -> tuple[list[MotorFeedback], list[int]]:
        with self.lock:
            return [MotorFeedback(**vars(m)) for m in self.fb], list(self.torque_seq)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(1.0)
        self.bus.shutdown()


class Observer:
    """The Zenoh side: ``safety/state`` (receipt time, level) and the newest mocap poses."""

    def __init__(self, args: argparse.Namespace) -> None:
        from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

        from schemas import safety_pb2
        from services.cli.bustools import open_bus
        from services.runtime.bus import decode, key
        from tdacm.quat import quat_to_R

        self.lock = threading.Lock()
        self.level: int | None = None
        self.rx_ns: int | None = None
        self.poses: dict[str, tuple[float, np.ndarray]] = {}

        def on_safety(sample: Any) -> None:
            try:
                m = decode(safety_pb2.SafetyState, sample.payload.to_bytes(),
                           str(sample.encoding))
            except Exception:
                return
            with self.lock:
                self.level, self.rx_ns = int(m.level), time.monotonic_ns()

        def on_pose(sample: Any) -> None:
            try:
                m = decode(FrameTransforms, sample.payload.to_bytes(), str(sample.encoding))
            except Exception:
                return
            for tf in m.transforms:
                p, q = codec.decode_transform(tf, finite=False)
                g = np.eye(4)
                g[:3, :3] = quat_to_R(q)
                g[:3, 3] = p
                with self.lock:
                    self.poses[tf.child_frame_id] = (time.monotonic(), g)

        self.session = open_bus(args, "tdacm calibrate tendons")
        self.subs = [
            self.session.declare_subscriber(key(args.robot, "safety/state"), on_safety),
            self.session.declare_subscriber(key(args.robot, args.pose_topic), on_pose)]

    def gate(self, deadline_s: float) -> sf.GateDecision:
        with self.lock:
            level, rx = self.level, self.rx_ns
        return sf.safety_gate(level, rx, time.monotonic_ns(), deadline_s)

    def pose(self, frame: str, max_age_s: float) -> np.ndarray | None:
        with self.lock:
            got = self.poses.get(frame)
        return None if got is None or time.monotonic() - got[0] > max_age_s else got[1]

    def close(self) -> None:
        for sub in self.subs:
            sub.undeclare()
        self.session.close()
