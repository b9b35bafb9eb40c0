"""Independent Cosserat-rod reference for a cantilever under a dead tip force (no gravity).

Written from the rod equations (Antman; Till et al. 2019), NOT from tdacm.model: states
p (3) world, quaternion (4, x y z w), internal moment m (3) world; the internal force is the
constant tip load n = F. Bending/torsion u = Kb^-1 R^T m; extension v_x = 1 + (R^T n)_x / EA
(shear rigid). Solved with scipy solve_bvp and load continuation.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_bvp


def _R(qv: np.ndarray) -> np.ndarray:
    x, y, z, w = qv / np.linalg.norm(qv, axis=0)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def cantilever_tip(L: float, EI: float, GJ: float, EA: float, forces: list[np.ndarray],
                   n_mesh: int = 200, tol: float = 1e-9) -> list[np.ndarray]:
    """Tip positions (3,) for each dead tip force (3,) N (base at 0, rod along +x)."""
    s = np.linspace(0.0, L, n_mesh)
    y = np.zeros((10, n_mesh))
    y[0] = s
    y[6] = 1.0
    out = []
    kb = np.array([GJ, EI, EI])
    steps = []
    F_prev = np.zeros(3)
    for F in forces:
        F = np.asarray(F, dtype=float)
        n_sub = max(1, int(np.ceil(np.linalg.norm(F - F_prev) / 0.1)))
        steps.extend(F_prev + (F - F_prev) * (k + 1) / n_sub for k in range(n_sub))
        steps.append(None)  # marker: record the tip here
        F_prev = F
    for F in steps:
        if F is None:
            out.append(y[:3, -1].copy())
            continue

        def rhs(_s, Y, F=F):
            qv = Y[3:7]
            m = Y[7:10]
            R = _R(qv)  # (3, 3, k)
            Rt_m = np.einsum("jik,jk->ik", R, m)
            Rt_n = np.einsum("jik,j->ik", R, F)
            u = Rt_m / kb[:, None]
            v = np.zeros_like(u)
            v[0] = 1.0 + Rt_n[0] / EA
            dp = np.einsum("ijk,jk->ik", R, v)
            x, yq, z, w = qv
            ux, uy, uz = u
            dq = 0.5 * np.array([w * ux + yq * uz - z * uy,
                                 w * uy + z * ux - x * uz,
                                 w * uz + x * uy - yq * ux,
                                 -x * ux - yq * uy - z * uz])
            dm = -np.cross(dp.T, F).T
            return np.vstack([dp, dq, dm])

        def bc(ya, yb):
            return np.concatenate([ya[:3], ya[3:6], [ya[6] - 1.0], yb[7:10]])

        sol = solve_bvp(rhs, bc, s, y, tol=tol, max_nodes=100000)
        if not sol.success:
            raise RuntimeError(f"reference BVP failed at F = {F}: {sol.message}")
        y = sol.sol(s)
    return out
