"""The reference of a run: ``controller/reference`` (s_d, s_d_dot, f_dn, f_dn_dot, plane).

Scenarios come from :mod:`tdacm.trajectories` (paper section IV): ``square`` (Test 1),
``infinity`` (Test 2) and ``hold`` (a fixed s_d from the desired camera pose of Test 1's first
corner with a constant force). Line features are invariant to a common translation of camera
and target along the wall, so the references hold for a target anywhere on the wall.

Time base: ``sim`` reads the model time of ``sim/truth`` (``step / physics_hz``), so the
distributed run sees the reference at the same model time as the in-process experiment;
``wall`` counts from the service's start (hardware; the operator starts the task).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Literal

import numpy as np
from pydantic import Field

from schemas import controller_pb2, sim_pb2
from services.runtime import Service, ServiceSettings, run_service
from tdacm import trajectories as tj


class ReferenceSettings(ServiceSettings):
    scenario: Literal["square", "infinity", "hold"] = "square"
    rate_hz: float = Field(100.0, gt=0.0, le=1000.0)
    time_base: Literal["sim", "wall"] = "sim"
    physics_hz: float = Field(1000.0, gt=0.0, description="the sim's step rate (time_base sim)")
    hold_force_N: float = Field(2.5, ge=0.0)
    duration_s: float | None = Field(None, gt=0.0, description="hold the last value after this")


class ReferenceService(Service[ReferenceSettings]):
    name = "reference"
    settings_type = ReferenceSettings

    def setup(self) -> None:
        self.pub = self.publisher("controller/reference", controller_pb2.Reference)
        self.t_model: float | None = None
        self._square: tuple[tuple[int, bool], tj.Reference] | None = None
        self.t0_mono_ns: int | None = None
        if self.settings.time_base == "sim":
            self.subscribe("sim/truth", sim_pb2.SimTruth, self.on_truth, queue=1)
        self.every(1.0 / self.settings.rate_hz, self.tick)

    def on_truth(self, m: sim_pb2.SimTruth) -> None:
        self.t_model = m.step / self.settings.physics_hz
        self.stamp_ns = m.header.stamp_ns

    def sample(self, t: float) -> tj.Reference:
        s = self.settings
        if s.duration_s is not None:
            t = min(t, s.duration_s)
        ts = np.array([t])
        if s.scenario == "square":  # piecewise constant: one sample per segment, reused
            seg = tj.square_segment(t)
            if self._square is None or self._square[0] != seg:
                self._square = (seg, tj.square_reference(ts))
            return replace(self._square[1], t=ts)
        if s.scenario == "infinity":
            return tj.infinity_reference(ts)
        ref = tj.square_reference(np.zeros(1))
        return tj.Reference(ts, ref.s_d, np.zeros_like(ref.s_d), np.array([s.hold_force_N]),
                            np.zeros(1), ref.T_w_cam_d)

    def tick(self, now_ns: int) -> None:
        if self.settings.time_base == "sim":
            if self.t_model is None:
                return  # no sim yet: publish nothing rather than a reference at a made-up time
            t, stamp = self.t_model, self.stamp_ns
        else:
            if self.t0_mono_ns is None:
                self.t0_mono_ns = now_ns
            t, stamp = (now_ns - self.t0_mono_ns) * 1e-9, now_ns
        ref = self.sample(t)
        msg = controller_pb2.Reference(
            s_d=ref.s_d[0].tolist(), s_d_dot=ref.s_d_dot[0].tolist(),
            line_ids=list(range(ref.s_d.shape[1] // 2)), f_dn=float(ref.f_dn[0]),
            f_dn_dot=float(ref.f_dn_dot[0]), plane=tj.WALL_PLANE_W.tolist())
        msg.header.stamp_ns = stamp
        msg.header.frame_id = "camera"
        if all(math.isfinite(v) for v in msg.s_d):
            self.pub.put(msg)
        else:
            self.health.count("nonfinite_reference")


def main(argv: list[str] | None = None) -> int:
    return run_service(ReferenceService, argv)
