"""The controller core's parameters (:class:`CoreParams`): the law, the kinematics (camera or
model), the plane, the limits and timeouts; the controller service's settings map onto them."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from tdacm import lines
from tdacm.control.laws import HybridController
from tdacm.errors import ConfigError
from tdacm.se3 import coAd

Array = NDArray[np.float64]


def _forward_camera() -> Array:
    T = np.eye(4)
    T[:3, :3] = lines.R_LEVEL_CAM_FORWARD
    return T


@dataclass(frozen=True)
class CoreParams:
    """Settings of the core (the service's settings map onto these).

    law name and a controller; jacobian 'model' or 'camera'; plane 'paper' (fixed approximate
    plane) or 'reference' (the reference's world plane moved into the camera); tool: axis (3,)
    in `tip` along which f_n is taken and force_sign (+1 if F_ft is the tool's push on the wall,
    -1 for the wall's wrench on the tool); T_tip_ft (4, 4); force_limit_N; contact_threshold_N;
    approach_threshold (||e_s||); timeouts (s) for lines, wrench and state; vision_hold_s (s):
    features older than this at a loop step are held (the vision feedback is off, the force
    loop and the reference feed-forward go on, ``ControlInputs.vision_held``) until the next
    image or the lines timeout; 0: never; retreat_speed m/s;
    auto_start; max_speed m/s and max_yaw_rate rad/s clamps; T_uav_cam (4, 4) the rigid camera
    mount used by jacobian='camera' (default: looking forward along uav x); arm_coords: the
    strain coordinates (indices into q) the arm can be commanded on, None for all of them (the
    paper's kinematic assumption). A tendon-driven rod bends but neither twists nor stretches
    measurably under its tendons, so on hardware J_t keeps the bending columns only and the
    other rates are commanded zero (``CoupledSystem.strain_coords`` maps strain names to them).
    arm_basis: (n_q, m) the arm's m input directions in q instead (it wins over arm_coords):
    q_dot = arm_basis u and J_t's arm columns J_arm arm_basis, e.g. the directions the tendons
    can realise on a multi-term strain basis (:func:`tdacm.control.compliant.tendon_rate_basis`).
    """

    controller: HybridController
    law: str = "proposed"
    jacobian: Literal["model", "camera"] = "camera"
    system: Any = None
    plane: Literal["paper", "reference"] = "paper"
    T_tip_ft: Array = field(default_factory=lambda: np.eye(4))
    T_uav_cam: Array = field(default_factory=lambda: _forward_camera())
    tool_axis_tip: tuple[float, float, float] = (0.0, 0.0, 1.0)
    force_sign: float = 1.0
    force_limit_N: float = 15.0
    contact_threshold_N: float = 0.0
    approach_threshold: float = 0.05
    lines_timeout_s: float = 0.2
    wrench_timeout_s: float = 0.02
    state_timeout_s: float = 0.1
    vision_hold_s: float = 0.15
    retreat_speed: float = 0.05
    auto_start: bool = False
    max_speed: float = 1.0
    max_yaw_rate: float = 1.0
    arm_coords: tuple[int, ...] | None = None
    arm_basis: Array | None = None

    def __post_init__(self) -> None:
        if self.jacobian == "model" and self.system is None:
            raise ConfigError("jacobian='model' needs a tdacm.model CoupledSystem as `system`")
        if self.arm_coords is not None and self.system is not None:
            n_q = self.system.n_q
            if len(set(self.arm_coords)) != len(self.arm_coords) or not all(
                    0 <= i < n_q for i in self.arm_coords):
                raise ConfigError(f"arm_coords: expected distinct indices in 0..{n_q - 1}, got "
                                  f"{self.arm_coords}")
        if self.arm_basis is not None:
            n_q = 0 if self.system is None else self.system.n_q
            A = np.asarray(self.arm_basis)
            if A.ndim != 2 or A.shape[0] != n_q or A.shape[1] < 1 or not np.all(np.isfinite(A)):
                raise ConfigError(f"arm_basis: expected finite ({n_q}, m), got shape {A.shape}")
        if self.force_limit_N <= 0.0:
            raise ConfigError(f"force_limit_N must be > 0, got {self.force_limit_N}")
        if not self.vision_hold_s >= 0.0:
            raise ConfigError(f"vision_hold_s must be >= 0 s, got {self.vision_hold_s}")

    @cached_property
    def arm_index(self) -> list[int]:
        """The strain coordinates commanded: arm_coords, or all of them."""
        n_q = 0 if self.system is None else self.system.n_q
        return list(range(n_q)) if self.arm_coords is None else list(self.arm_coords)

    @cached_property
    def controllable(self) -> list[int]:
        """Columns of the model J (6, 4 + n_q) the law uses: UAV x, y, z, yaw and arm_coords."""
        return [0, 1, 2, 3, *(4 + i for i in self.arm_index)]

    @cached_property
    def coAd_tip_ft(self) -> Array:
        """(6, 6) coAd(T_tip_ft): a wrench in `ft` to `tip` (:func:`normal_force`)."""
        return coAd(self.T_tip_ft)

    @cached_property
    def tool_axis(self) -> Array:
        """(3,) tool_axis_tip as an array."""
        return np.asarray(self.tool_axis_tip)

    @cached_property
    def signed_tool_axis(self) -> Array:
        """(3,) force_sign * tool_axis (:func:`normal_force`'s first product, kept)."""
        return self.force_sign * self.tool_axis

    def law_jacobian(self, J: Array) -> Array:
        """J_t (6, 4 + m) from the model's J (6, 4 + n_q): the UAV's columns and the arm's
        inputs (arm_basis, else the arm_coords columns)."""
        if self.arm_basis is None:
            return J[:, self.controllable]
        return np.hstack([J[:, :4], J[:, 4:] @ np.asarray(self.arm_basis)])

    def strain_rates(self, u_arm: Array) -> Array:
        """q_dot (n_q,) of the arm's inputs u_arm (m,)."""
        n_q = 0 if self.system is None else self.system.n_q
        if self.arm_basis is not None:
            return np.asarray(self.arm_basis) @ u_arm
        q_dot = np.zeros(n_q)
        q_dot[self._arm_slots] = u_arm
        return q_dot

    @cached_property
    def _arm_slots(self) -> slice | list[int]:
        """arm_index as an index: a slice where consecutive (the same elements, cheaper)."""
        a = self.arm_index
        if a and a == list(range(a[0], a[0] + len(a))):
            return slice(a[0], a[0] + len(a))
        return a
