"""The coupled model's value types: its state, its inputs, what its sensors see, and its
generalized terms (:class:`tdacm.model.CoupledSystem` takes and returns them).

Frames and units in each docstring: twists and wrenches [angular; linear]; the UAV's body twist
in ``uav`` (FLU); poses (4, 4) in ``world``; quaternions (x, y, z, w). Paper eq:main_strain
(the strain coordinates q), eq:twist_SE3.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from tdacm.model.params import ArmMode

Array = NDArray[np.float64]


@dataclass(frozen=True)
class State:
    """Full state. p_w_uav (3,) m world; quat_w_uav (4,) (x, y, z, w); eta_uav (6,) [w; v] in
    uav; q (n_q,) strain coordinates; q_dot (n_q,); thrust_torque (4,) actual [T N, tau (3) N m]
    body; v_int (3,) m/s velocity-loop integrator; yaw_ref rad; t_ns int64 ns."""

    p_w_uav: Array
    quat_w_uav: Array
    eta_uav: Array
    q: Array
    q_dot: Array
    thrust_torque: Array
    v_int: Array
    yaw_ref: float
    t_ns: int = 0

    def ctrl(self) -> Array:
        return np.concatenate([self.thrust_torque, self.v_int, [self.yaw_ref]])

    @property
    def nu(self) -> Array:
        """Generalized velocity [eta_uav; q_dot] (6 + n_q,)."""
        return np.concatenate([self.eta_uav, self.q_dot])


@dataclass(frozen=True)
class Inputs:
    """Commands to the plant. v_w_cmd (3,) m/s world velocity set-point; yaw_rate_cmd rad/s;
    arm_mode 'tension' (arm_values = 4 tendon tensions, N, clipped at 0) or 'displacement'
    (arm_values = 4 spool pulls, m, tension = k_t max(0, pull - (l0 - l(q))));
    W_tip_w (6,) external wrench [m; f] (N m, N) at the tip point, world-aligned axes."""

    v_w_cmd: Array = field(default_factory=lambda: np.zeros(3))
    yaw_rate_cmd: float = 0.0
    arm_mode: ArmMode = "tension"
    arm_values: Array = field(default_factory=lambda: np.zeros(4))
    W_tip_w: Array = field(default_factory=lambda: np.zeros(6))

    def __post_init__(self) -> None:
        # immutable: CoupledSystem reuses the conversion of an Inputs object passed again
        for name in ("v_w_cmd", "arm_values", "W_tip_w"):
            a = np.array(getattr(self, name), dtype=np.float64)
            a.setflags(write=False)
            object.__setattr__(self, name, a)


@dataclass(frozen=True)
class Observation:
    """What sensors and evaluation see. Poses (4, 4) in world; backbone (k, 3) world; F_ft (6,)
    [m; f] (N m, N): the wall's wrench on the tool, in `ft`; depth p (m, > 0 in contact, else the
    signed gap as a negative number); f_n (N); tendon lengths (m) and tensions (N)."""

    t_ns: int
    T_w_uav: Array
    T_w_base: Array
    T_w_tip: Array
    T_w_cam: Array
    T_w_ft: Array
    backbone: Array
    F_ft: Array
    p: float
    f_n: float
    tendon_lengths: Array
    tendon_tensions: Array
    V_uav: Array


@dataclass(frozen=True)
class Terms:
    """Generalized terms at a state: M (nv, nv); F (nv,) total force; Kt, Dt (nv, nv) the
    stiffness/damping the implicit step uses; energies (J); contact depth p, f_n."""

    M: Array
    F: Array
    Kt: Array
    Dt: Array
    g: Array
    J: Array
    p: float
    f_n: float
    f_w: Array
    U_gravity: float
    U_elastic: float
    U_contact: float
    tensions: Array
    tendon_lengths: Array
