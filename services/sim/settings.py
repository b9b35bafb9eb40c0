"""Settings of ``tdacm run sim`` (the service: services/sim/service.py, which documents them).

Topic names, output rates (Hz of sim time, 0: off), the camera's intrinsics and encoding, the
wall's picture, and the model and pacing. Kept apart from the service so that the service's
module holds what it does, not what it can be told.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from services.runtime import ServiceSettings
from tdacm import camera as cm
from tdacm import safety as sf
from tdacm.errors import ConfigError
from tdacm.model.params import SimParams, plant_basis


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Topics(_Section):
    """Topic names (relative to ``tdacm/<robot>/``)."""

    vehicle_cmd: str = "vehicle/cmd"
    arm_cmd: str = "arm/cmd"
    camera_image: str = "camera/image"
    camera_info: str = "camera/info"
    force: str = "force/wrench"
    mocap: str = "mocap/pose"
    frames: str = Field("tf/frames", description="the transform tree of the truth (docs/notation.md, Frames)")
    vehicle_state: str = "vehicle/state"
    arm_state: str = "arm/state"
    truth: str = "sim/truth"
    clock: str = "clock"
    safety: str = "safety/state"
    clock_in: str = Field("clock", description="lockstep: the driving Clock topic")


class Rates(_Section):
    """Output rates in Hz of sim time; 0 switches an output off."""

    camera: float = Field(30.0, ge=0.0)
    force: float = Field(1000.0, ge=0.0)
    mocap: float = Field(100.0, ge=0.0)
    frames: float = Field(30.0, ge=0.0, description="tf/frames: the camera's rate, for viewers")
    vehicle_state: float = Field(100.0, ge=0.0)
    arm_state: float = Field(100.0, ge=0.0)
    truth: float = Field(100.0, ge=0.0)
    clock: float = Field(1000.0, ge=0.0)


class CameraSettings(_Section):
    """Intrinsics (or an OpenCV/ROS calibration file) and the encoding of ``camera/image``."""

    calibration_file: Path | None = Field(None, description="OpenCV/ROS YAML or JSON calibration")
    fx: float = Field(cm.CameraIntrinsics().fx, gt=0.0)
    fy: float = Field(cm.CameraIntrinsics().fy, gt=0.0)
    cx: float = 319.5
    cy: float = 239.5
    width: int = Field(640, gt=0)
    height: int = Field(480, gt=0)
    dist: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    format: Literal["jpeg", "png"] = "jpeg"
    jpeg_quality: int = Field(90, ge=1, le=100)

    def intrinsics(self) -> cm.CameraIntrinsics:
        if self.calibration_file is None:
            return cm.CameraIntrinsics(self.fx, self.fy, self.cx, self.cy, self.width, self.height, self.dist)
        try:
            text = self.calibration_file.read_text()
        except OSError as exc:
            raise ConfigError(f"camera.calibration_file: {exc.strerror}") from exc
        is_json = self.calibration_file.suffix.lower() == ".json"
        return cm.from_json(text) if is_json else cm.from_yaml(text)


class SceneSettings(_Section):
    """The wall's picture (the wall itself is the model's ``wall``: point and normal)."""

    triangle_center: tuple[float, float] | Literal["auto"] = Field(
        "auto", description="(u, v) m on the wall, or 'auto': where the initial camera looks"
    )
    triangle_side_m: float = Field(0.2, gt=0.0)
    triangle_style: Literal["filled", "outline", "none"] = "filled"
    tags: bool = False
    tag_size_m: float = Field(0.04, gt=0.0)
    texture_amplitude: float = Field(0.0, ge=0.0)
    distractor_lines: int = Field(0, ge=0)
    distractor_rects: int = Field(0, ge=0)
    occluders: int = Field(0, ge=0)
    color: bool = False
    px_per_m: float = Field(1500.0, gt=0.0)
    noise_sigma: float = Field(2.0, ge=0.0, description="sensor noise std (DN)")
    blur_sigma_px: float = Field(0.0, ge=0.0)
    seed: int = 0


class SimSettings(ServiceSettings):
    """Settings of ``tdacm run sim`` (see the module docstring)."""

    preset: str = Field("seed", description="model preset (tdacm/model/presets) if no file")
    params_file: Path | None = Field(None, description="SimParams YAML; overrides preset")
    basis: str | None = Field(
        None,
        description="named strain basis, e.g. quadratic, sections3, constant; None: the "
        "dynamics' own (tdacm.model.params.plant_basis: quadratic for the full dynamics, the "
        "preset's constant section for the kinematic plant)",
    )
    physics_hz: float = Field(1000.0, gt=0.0, le=20000.0, description="model steps per sim s")
    pacing: Literal["realtime", "lockstep"] = Field(
        "realtime",
        description="realtime: paced to wall time x real_time_factor; lockstep: "
        "advance to the stamps of Clock messages on topics.clock_in",
    )
    real_time_factor: float = Field(1.0, gt=0.0, le=1000.0, description="sim s per wall s")
    max_lag_s: float = Field(0.05, gt=0.0, description="realtime: lag that counts a time slip")
    steps_per_wake: int = Field(
        1,
        ge=1,
        le=20,
        description="realtime: physics steps run back to back per wake-up; a "
        "thread woken 1000 times a second runs each step several times slower than in a burst "
        "(cold caches), so 2 halves the wake-ups at the cost of up to 1 step of extra latency",
    )
    start_time_ns: int | None = Field(
        None,
        description="sim time of the first step (ns); default: wall time at start "
        "(realtime) or the first driving clock stamp (lockstep)",
    )
    initial_position: tuple[float, float, float] = Field(
        (0.0, -0.86, 1.0), description="UAV start (m, world): the camera about 1/3 m from the wall"
    )
    initial_yaw: float = Field(math.pi / 2, description="rad; pi/2 faces +y, the default wall")
    vehicle_cmd_timeout_s: float = Field(
        0.5, gt=0.0, description="older vehicle/cmd -> zero-velocity hold (counted)"
    )
    arm_cmd_timeout_s: float = Field(0.5, gt=0.0, description="older STRAIN_RATE arm/cmd -> hold (counted)")
    seed: int = Field(0, description="seed of the sensor noise")
    dynamics: Literal["full", "kinematic"] = Field(
        "full",
        description="full: tendon motors, compliant arm and UAV attitude dynamics "
        "(tdacm.actuators); kinematic: the paper's kinematic model, commands realised exactly "
        "or through the lags below (tdacm.kinematic)",
    )
    kinematic_uav_tau_s: float = Field(0.0, ge=0.0, description="kinematic: UAV velocity lag")
    kinematic_arm_tau_s: float = Field(0.0, ge=0.0, description="kinematic: strain lag")
    obey_safety: bool = Field(
        True,
        description="act as the vehicle and tendon services do on safety/state: HOLD or "
        "FAILSAFE hold the UAV and the tendons, RETREAT backs the UAV off along "
        "retreat_direction at retreat_speed; no safety/state fresher than safety_deadline_s "
        "holds too (fail closed). false: the device services downstream obey it (HIL)",
    )
    safety_deadline_s: float = Field(
        sf.SAFETY_DEADLINE_S, gt=0.0, description="s of the sim's monotonic clock (obey_safety)"
    )
    retreat_speed: float = Field(0.05, ge=0.0, description="m/s, RETREAT (as services/vehicle)")
    lockstep_sync_camera: bool = Field(
        True, description="lockstep: render each frame before stepping on (no frame drops)"
    )
    topics: Topics = Field(default_factory=Topics)
    rates: Rates = Field(default_factory=Rates)
    camera: CameraSettings = Field(default_factory=CameraSettings)
    scene: SceneSettings = Field(default_factory=SceneSettings)

    @model_validator(mode="after")
    def _check(self) -> SimSettings:
        for name, r in self.rates.model_dump().items():
            if r > self.physics_hz:
                raise ValueError(f"rates.{name} = {r} Hz exceeds physics_hz = {self.physics_hz}")
        if self.pacing == "lockstep" and self.rates.clock > 0 and self.topics.clock == self.topics.clock_in:
            raise ValueError(
                "lockstep follows topics.clock_in; publishing clock on the same "
                "topic would drive itself: set rates.clock=0 or another topic"
            )
        try:  # fail at start-up, before any session opens, on a bad model or camera
            self.sim_params()
            self.camera.intrinsics()
        except ConfigError as exc:
            raise ValueError(str(exc)) from None
        return self

    def sim_params(self) -> SimParams:
        p = SimParams.from_yaml(self.params_file) if self.params_file else SimParams.preset(self.preset)
        p = p.model_copy(update={"dt": 1.0 / self.physics_hz})
        basis = plant_basis(self.dynamics, self.basis)
        return p.with_basis(basis) if basis else p
