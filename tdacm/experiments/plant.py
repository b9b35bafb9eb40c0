"""The ideal velocity plant: a rigid camera that moves with the commanded twist (optionally
through a first-order actuator lag), carrying a rigid probe on its optical axis that pushes on the
wall with the paper's contact model f_n = k_e p for p >= 0 (the text before eq:force_rate).

It is the simple plant of the experiments and tests; the compliant-arm dynamics come from
``tdacm.model`` (MODEL) where that is installed. Pure and deterministic: all noise comes from a
seeded generator owned by the caller.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from tdacm.errors import ConfigError
from tdacm.se3 import cross, exp_se3

Array = NDArray[np.float64]


@dataclass(frozen=True)
class IdealPlantParams:
    """probe_length (m, along the optical axis), k_e (N/m, true wall stiffness), c_e (N s/m),
    actuator_tau (s, 0 = none), the wall y = 0 with free side y < 0 (world)."""

    probe_length: float = 1.0 / 3.0 + 2.5e-4
    k_e: float = 1e4
    c_e: float = 0.0
    actuator_tau: float = 0.0

    def __post_init__(self) -> None:
        if self.probe_length <= 0.0 or self.k_e <= 0.0 or self.c_e < 0.0 or self.actuator_tau < 0.0:
            raise ConfigError(f"invalid ideal plant parameters: {self}")


@dataclass(frozen=True)
class IdealPlantState:
    """T_w_cam (4, 4) camera pose in world; V_cam (6,) its current body twist [w; v]."""

    T_w_cam: Array
    V_cam: Array


def initial_state(T_w_cam: Array) -> IdealPlantState:
    return IdealPlantState(np.array(T_w_cam, dtype=float), np.zeros(6))


def probe_point(p: IdealPlantParams, T_w_cam: Array) -> Array:
    """Probe tip (3,) m in world."""
    return T_w_cam[:3, :3] @ np.array([0.0, 0.0, p.probe_length]) + T_w_cam[:3, 3]


def penetration(p: IdealPlantParams, T_w_cam: Array) -> float:
    """Depth p (m) of the probe tip into the wall y = 0 (negative when free)."""
    return float(probe_point(p, T_w_cam)[1])


def normal_force(p: IdealPlantParams, s: IdealPlantState) -> float:
    """f_n = k_e p + c_e p_dot for p >= 0, else 0 (N), never pulling: the paper's contact model
    (the text before eq:force_rate) with a damping c_e added."""
    pen = penetration(p, s.T_w_cam)
    if pen <= 0.0:
        return 0.0
    R = s.T_w_cam[:3, :3]
    r = np.array([0.0, 0.0, p.probe_length])
    v_tip_w = R @ (s.V_cam[3:] + cross(s.V_cam[:3], r))
    return max(p.k_e * pen + p.c_e * float(v_tip_w[1]), 0.0)


def step(
    p: IdealPlantParams, s: IdealPlantState, V_cmd: Array, dt: float, V_dist: Array | None = None
) -> IdealPlantState:
    """Advance by dt: V follows V_cmd through the lag; T <- T exp((V + V_dist) dt)."""
    V = V_cmd if p.actuator_tau == 0.0 else s.V_cam + dt / (p.actuator_tau + dt) * (V_cmd - s.V_cam)
    V_move = V if V_dist is None else V + V_dist
    return replace(s, T_w_cam=s.T_w_cam @ exp_se3(V_move * dt), V_cam=np.array(V, dtype=float))
