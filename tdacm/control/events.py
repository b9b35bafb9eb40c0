"""The controller core's events (stamped inputs), outputs (commands and status) and modes
(:mod:`tdacm.control.core`). Plain frozen data; stamps in ns, frames and units per class."""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

PAPER_PLANE_CAM = (0.0, 0.0, 3.0, -1.0)


@dataclass(frozen=True)
class LinesEvent:
    """vision/lines: ids (N,) and rows (N, 2) (theta, rho), normalised, real camera frame."""

    stamp_ns: int
    ids: tuple[int, ...]
    s: Array


@dataclass(frozen=True)
class WrenchEvent:
    """force/wrench: F_ft (6,) [m; f] (N m, N) in `ft`, the wall's wrench on the tool."""

    stamp_ns: int
    F_ft: Array


@dataclass(frozen=True)
class VehicleEvent:
    """vehicle/state: p_w_uav (3,) m, quat_w_uav (4,) xyzw, in world."""

    stamp_ns: int
    p_w_uav: Array
    quat_w_uav: Array


@dataclass(frozen=True)
class ArmEvent:
    """arm/state: q (n_q,) strains and q_dot (n_q,)."""

    stamp_ns: int
    q: Array
    q_dot: Array


@dataclass(frozen=True)
class ReferenceEvent:
    """controller/reference: s_d (2N,), s_d_dot (2N,), line ids (N,), f_dn N, f_dn_dot N/s,
    plane (4,) in world or empty."""

    stamp_ns: int
    ids: tuple[int, ...]
    s_d: Array
    s_d_dot: Array
    f_dn: float
    f_dn_dot: float
    plane_w: tuple[float, ...] = ()


@dataclass(frozen=True)
class SafetyEvent:
    """safety/state: level 0 OK, 1 HOLD, 2 RETREAT, 3 FAILSAFE; retreat_direction (3,) unit,
    world (the wall normal; zeros: back off along the camera's optical axis)."""

    stamp_ns: int
    level: int
    retreat_direction: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class OperatorEvent:
    """operator/cmd: action name START, STOP or RESET_SAFETY (others ignored)."""

    stamp_ns: int
    action: str


Event = (LinesEvent | WrenchEvent | VehicleEvent | ArmEvent | ReferenceEvent | SafetyEvent
         | OperatorEvent)


@dataclass(frozen=True)
class VehicleCmd:
    """vehicle/cmd: velocity (3,) m/s world, yaw_rate rad/s about world z, hold."""

    stamp_ns: int
    velocity_w: Array
    yaw_rate: float
    hold: bool


@dataclass(frozen=True)
class ArmCmd:
    """arm/cmd: mode 'strain_rate' with values q_dot (n_q,), or 'hold'."""

    stamp_ns: int
    mode: str
    values: Array


@dataclass(frozen=True)
class Status:
    """controller/status fields (see schemas/controller.proto)."""

    stamp_ns: int
    mode: str
    law: str
    e_s: Array
    e_f: float
    f_n: float
    delta_s_hat: Array
    delta_f_hat: float
    q_dot_des: Array
    damped_pinv: bool
    sigma_min: float
    n_lines: int
    trigger: str
    reason: str = ""
    vision_held: bool = False


Output = VehicleCmd | ArmCmd | Status


class Mode(enum.StrEnum):
    """The core's modes; ``controller/status.mode`` carries the value."""

    IDLE = "idle"                 # not started (or stopped): everything held
    SAFE = "safe"                 # the gate is closed: held, or retreating on RETREAT
    FREE_FLIGHT = "free_flight"   # servoing, the lines far from the reference
    APPROACH = "approach"         # servoing, ||e_s|| within approach_threshold
    CONTACT = "contact"           # f_n above contact_threshold_N
