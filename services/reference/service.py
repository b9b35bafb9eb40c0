"""The reference of a run: ``controller/reference`` (s_d, s_d_dot, f_dn, f_dn_dot, plane).

Scenarios come from :mod:`tdacm.trajectories` (paper s4): ``square`` (Test 1),
``infinity`` (Test 2) and ``hold`` (a fixed s_d from the desired camera pose of Test 1's first
corner with a constant force). Line features are invariant to a common translation of camera
and target along the wall, so the references hold for a target anywhere on the wall.

Force levels: the paper's (Test 1: 2.5 N, then 0.5 N after 17 s; Test 2: 2.5 (1 + sin) N), or,
with ``plant_dynamics`` 'full' (the compliant plant, the aircraft), inside the capability envelope:
Test 1 pushes ``tdacm.buckling.setpoint(model_preset)`` (0.75 x the chain limit), then 0.5 N;
Test 2's sinusoid runs between 0.2 N and that value (issue 16, item 4; docs/envelope.md).
``force_levels_N`` sets (lo, hi) by hand.

Time base: ``sim`` reads the model time of ``sim/truth`` (``step / physics_hz``), so the
distributed run sees the reference at the same model time as the in-process experiment;
``wall`` counts from the service's start (hardware; the operator starts the task).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from schemas import codec, controller_pb2, sim_pb2
from services.runtime import Service, ServiceSettings, run_service
from tdacm import buckling
from tdacm import trajectories as tj
from tdacm.errors import ConfigError

_PAPER_LEVELS = {"square": (0.5, 2.5), "infinity": None, "hold": None}
"""(lo, hi) N of each scenario as printed (None: the profile's own, Test 2's 0-5 N)."""
_FULL_LOW_N = {"square": 0.5, "infinity": 0.2, "hold": 0.0}
"""N: the lower level on the full dynamics (issue 16, item 4)."""


class ReferenceSettings(ServiceSettings):
    scenario: Literal["square", "infinity", "hold"] = "square"
    rate_hz: float = Field(100.0, gt=0.0, le=1000.0)
    time_base: Literal["sim", "wall"] = "sim"
    physics_hz: float = Field(1000.0, gt=0.0, description="the sim's step rate (time_base sim)")
    hold_force_N: float | None = Field(
        None, ge=0.0, description="N: the hold scenario's force; None: 2.5, or the envelope's "
        "set-point with plant_dynamics 'full'")
    duration_s: float | None = Field(None, gt=0.0, description="hold the last value after this")
    plant_dynamics: Literal["kinematic", "full"] = Field(
        "kinematic", description="'full' (the compliant plant, the aircraft): set-points inside "
        "the capability envelope, 0.75 x model_preset's chain limit (module doc)")
    model_preset: str = Field("seed_probe", description="the preset whose chain limit sets the "
                              "set-point with plant_dynamics 'full' (tdacm.buckling)")
    force_levels_N: tuple[float, float] | None = Field(
        None, description="(lo, hi) N instead of the paper's or the envelope's levels: Test 1 "
        "pushes hi then lo after 17 s, Test 2 runs between lo and hi")

    @model_validator(mode="after")
    def _check_levels(self) -> ReferenceSettings:
        lv = self.force_levels_N
        if lv is not None and not 0.0 <= lv[0] <= lv[1]:
            raise ValueError(f"force_levels_N: expected (lo, hi) with 0 <= lo <= hi N, got {lv}")
        if self.plant_dynamics == "full" and lv is None:
            try:
                buckling.chain_limit(self.model_preset)
            except ConfigError as e:
                raise ValueError(str(e)) from None
        return self

    def levels(self) -> tuple[float, float] | None:
        """(lo, hi) N of the force profile, or None for the scenario's printed one."""
        if self.force_levels_N is not None:
            return self.force_levels_N
        if self.plant_dynamics == "full":
            return _FULL_LOW_N[self.scenario], buckling.setpoint(self.model_preset)
        return _PAPER_LEVELS[self.scenario]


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
        self.levels = self.settings.levels()
        st = self.settings
        self.hold_force = (st.hold_force_N if st.hold_force_N is not None
                           else (self.levels[1] if self.levels else 2.5))
        self.log.info("reference: %s, force levels %s N (%s dynamics)", st.scenario,
                      "the paper's" if self.levels is None else
                      f"{self.levels[0]:.3f}/{self.levels[1]:.3f}", st.plant_dynamics)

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
                lo, hi = self.levels or (0.5, 2.5)
                self._square = (seg, tj.square_reference(ts, f_hi=hi, f_lo=lo))
            return replace(self._square[1], t=ts)
        if s.scenario == "infinity":
            return tj.infinity_reference(ts, force_range=self.levels)
        ref = tj.square_reference(np.zeros(1))
        return tj.Reference(ts, ref.s_d, np.zeros_like(ref.s_d), np.array([self.hold_force]),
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
        if not np.isfinite(ref.s_d[0]).all():
            self.health.count("nonfinite_reference")
            return
        self.pub.put(codec.reference(stamp, ref.s_d[0], ref.s_d_dot[0], float(ref.f_dn[0]),
                                     float(ref.f_dn_dot[0]), tj.WALL_PLANE_W))


def main(argv: list[str] | None = None) -> int:
    return run_service(ReferenceService, argv)
