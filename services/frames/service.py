"""frames: ``tf/frames`` on hardware, from the UAV's pose and ``arm/state`` through the model.

The sim publishes the tree from its truth (services/sim/frames.py); on the aircraft and the HIL
bench nothing knows every frame, so this service composes it (``tdacm.frames.tree_from_model``):
world -> uav from ``mocap/pose`` (the ``uav_frame`` child; ``uav_source: vehicle``: the pose of
``vehicle/state``, for a flight without mocap), uav -> arm_base -> tip from the strains of
``arm/state`` through the model of ``model_preset`` (the tendon service's), tip -> camera and
tip -> ft from the model's mounts. A service of its own rather than a part of mocap or tendons:
it needs both streams, one from the ground and one from the aircraft, and neither device loop
should wait on the other's, nor on a viewer's output.

At ``rate_hz`` it publishes the tree of the newest pose and strains; while either is missing or
older than ``stale_after_s`` it publishes nothing (a tree of a stale pose would place the camera
where it was): fault ``input_stale``, counter ``stale_skips``. An ``arm/state`` whose strains do
not fit the model is dropped (``arm_state_mismatch``). Stamps: world -> uav carries the pose's,
the arm's edges the arm state's.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from pydantic import Field

from schemas import arm_pb2, codec, vehicle_pb2
from services.runtime import Service, ServiceSettings, run_service
from services.runtime.tf import TF_TOPIC, frame_transforms_msg
from tdacm.frames import tree_from_model
from tdacm.model import CoupledSystem, SimParams
from tdacm.quat import quat_to_R


class FramesSettings(ServiceSettings):
    rate_hz: float = Field(30.0, gt=0.0, le=1000.0, description="tf/frames per second")
    uav_source: Literal["mocap", "vehicle"] = Field(
        "mocap", description="world -> uav: mocap/pose (child uav_frame) or vehicle/state"
    )
    uav_frame: str = Field("uav", description="the mocap child frame of the vehicle body")
    model_preset: str = Field(
        "seed",
        description="tdacm.model preset whose strain basis "
        "arm/state uses and whose mounts (T_uav_base, T_tip_cam, "
        "T_tip_ft) the tree takes",
    )
    model_basis: str | None = Field(
        None,
        description="named strain basis of arm/state's q (as the tendon service's and "
        "the controller's model_basis); None: the preset's own",
    )
    stale_after_s: float = Field(
        0.5, gt=0.0, description="s: an input older than this stops the tree (fault input_stale)"
    )


def _pose(p: np.ndarray, q: np.ndarray) -> np.ndarray | None:
    """T (4, 4) of a position (3,) and an (x, y, z, w) orientation (4,) as sent; None when not
    a rotation."""
    n = float(np.linalg.norm(q))
    if not (np.isfinite(n) and abs(n - 1.0) < 1e-3):
        return None
    T = np.eye(4)
    T[:3, :3] = quat_to_R(q / n)
    T[:3, 3] = p
    return T


class FramesService(Service[FramesSettings]):
    name = "frames"
    settings_type = FramesSettings

    def setup(self) -> None:
        s = self.settings
        params = SimParams.preset(s.model_preset)
        self.system = CoupledSystem(params.with_basis(s.model_basis) if s.model_basis else params)
        self.uav: tuple[np.ndarray, int] | None = None
        self.q: tuple[np.ndarray, int] | None = None
        stale = s.stale_after_s
        if s.uav_source == "mocap":
            self.uav_in = self.subscribe("mocap/pose", FrameTransforms, self.on_mocap, stale_after_s=stale)
        else:
            self.uav_in = self.subscribe(
                "vehicle/state", vehicle_pb2.VehicleState, self.on_vehicle, stale_after_s=stale
            )
        self.arm_in = self.subscribe("arm/state", arm_pb2.ArmState, self.on_arm, stale_after_s=stale)
        self.pub = self.publisher(TF_TOPIC, FrameTransforms)
        self.health.set_fault("input_stale", True, "no pose and strains yet")
        self.every(1.0 / s.rate_hz, self.tick)

    def on_mocap(self, m: FrameTransforms) -> None:
        for tf in m.transforms:
            if tf.child_frame_id == self.settings.uav_frame:
                T = _pose(*codec.decode_transform(tf, finite=False))
                if T is None:
                    self.health.count("bad_pose")
                    return
                self.uav = (T, tf.timestamp.seconds * 1_000_000_000 + tf.timestamp.nanos)
                return

    def on_vehicle(self, m: vehicle_pb2.VehicleState) -> None:
        T = _pose(*codec.decode_pose(m.pose, finite=False))
        if T is None:
            self.health.count("bad_pose")
            return
        self.uav = (T, m.header.stamp_ns)

    def on_arm(self, m: arm_pb2.ArmState) -> None:
        if len(m.q) != self.system.n_q:
            self.health.count("arm_state_mismatch")
            return
        self.q = (codec.decode_doubles(m, "q"), m.header.stamp_ns)

    def tick(self, now_ns: int) -> None:
        stale = [
            n
            for n, v, sub in (("uav pose", self.uav, self.uav_in), ("arm/state", self.q, self.arm_in))
            if v is None or sub.is_stale()
        ]
        self.health.set_fault(
            "input_stale",
            bool(stale),
            f"{', '.join(stale)} older than {self.settings.stale_after_s} s or absent" if stale else "",
        )
        if stale:
            self.health.count("stale_skips")
            return
        assert self.uav is not None and self.q is not None
        edges = tree_from_model(self.system, self.uav[0], self.q[0])
        t_arm = self.q[1]
        self.pub.put(
            frame_transforms_msg(
                edges, {"uav": self.uav[1], "arm_base": t_arm, "tip": t_arm, "camera": t_arm, "ft": t_arm}
            )
        )


def main(argv: list[str] | None = None) -> int:
    return run_service(FramesService, argv)
