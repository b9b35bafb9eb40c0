"""Kinematics helpers at arbitrary abscissae (pure numpy, for rendering and evaluation).

The per-step kinematics (nodes, Jacobians, J_dot nu) live in the compiled kernel
(`tdacm.model._kernels.arm_pass`) and are reached through `CoupledSystem`. Paper eq:twist_SE3.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from tdacm import se3
from tdacm.model import basis as bs

if TYPE_CHECKING:
    from tdacm.model.system import CoupledSystem, State

Array = NDArray[np.float64]


def poses_at(system: CoupledSystem, state: State, X: Array) -> Array:
    """World poses (k, 4, 4) of the cross-sections at abscissae X (k,) in [0, L] (m).

    From the node just below each X, one 4th-order Zanna step over the remainder (the pose
    recursion g_{a_i} = g_{a_{i-1}} exp(h_i (B q_a + xi*)), unlabelled, before eq:twist_SE3).
    """
    X = np.asarray(X, dtype=float)
    L = system.params.arm.length
    if np.any(X < -1e-12) or np.any(X > L + 1e-12):
        raise ValueError(f"expected abscissae in [0, {L}], got {X.min()}..{X.max()}")
    g_nodes = system.node_poses(state)
    Xn = system.disc.X
    q = np.asarray(state.q)
    arm = system.params.arm
    bounds = system.disc.section_bounds
    out = np.zeros((len(X), 4, 4))
    c = math.sqrt(3.0) / 12.0
    for i, x in enumerate(X):
        k = int(np.clip(np.searchsorted(Xn, x, side="right") - 1, 0, len(Xn) - 1))
        h = x - Xn[k]
        if h <= 0.0:
            out[i] = g_nodes[k]
            continue
        s = int(np.clip(np.searchsorted(bounds, Xn[k], side="right") - 1, 0, len(bounds) - 2))
        x1, x2 = (Xn[k] + z * h for z in bs.ZANNA)
        xi1 = bs.XI_STAR + bs.basis_at(arm, x1, s) @ q
        xi2 = bs.XI_STAR + bs.basis_at(arm, x2, s) @ q
        Om = 0.5 * h * (xi1 + xi2) + c * h * h * (se3.ad(xi1) @ xi2)
        out[i] = g_nodes[k] @ se3.exp_se3(Om)
    return out
