"""Compiled per-wrench arithmetic of the proposed law (numba, ``cache=True``).

Only elementwise IEEE operations, each in the order numpy evaluates the expression it replaces,
so every result is bit for bit the numpy one (numba contracts no multiply-add without fastmath;
``tests/control/test_control_kernels.py`` compares both on random inputs, and the golden event
stream in ``tests/control/test_core_golden.py`` covers the laws end to end). Reductions
(matrix products) and transcendental functions stay in numpy: their order and their libm are
numpy's own. With ``NUMBA_DISABLE_JIT=1`` the same source runs interpreted.
"""

from __future__ import annotations

import numpy as np
from numba import njit

jit = njit(cache=True)


@jit
def adapt_W_hat_s(
    W_hat_s: np.ndarray,
    rows: np.ndarray,
    phi_s: np.ndarray,
    e_s: np.ndarray,
    ke_ef: float,
    QL_pinv: np.ndarray,
    cross: bool,
    lambda_s: float,
    Gamma_s: float,
    sgn: float,
    leakage: float,
    dt: float,
) -> np.ndarray:
    """A copy of W_hat_s (n_phi, 2 n_lines_max) with its columns ``rows`` stepped by explicit
    Euler on eq:adaptation_laws' first line (``tdacm.control.adaptive.W_hat_s_dot``):

        drive = lambda_s e_s (+ ke_ef Q L^+ with the cross coupling; ke_ef = k_e_hat e_f)
        W[:, rows] += dt Gamma_s (sgn phi_s drive^T - leakage W[:, rows])
    """
    out = W_hat_s.copy()
    m = rows.shape[0]
    drive = np.empty(m)
    for j in range(m):
        d = lambda_s * e_s[j]
        if cross:
            d = d + ke_ef * QL_pinv[j]
        drive[j] = d
    for i in range(W_hat_s.shape[0]):
        p = phi_s[i]
        for j in range(m):
            r = rows[j]
            w = W_hat_s[i, r]
            out[i, r] = w + dt * (Gamma_s * (sgn * (p * drive[j]) - leakage * w))
    return out


@jit
def adapt_W_hat_f(
    W_hat_f: np.ndarray, phi_f: np.ndarray, e_f: float, Gamma_f: float, sgn: float, leakage: float, dt: float
) -> np.ndarray:
    """W_hat_f + dt Gamma_f (sgn phi_f e_f - leakage W_hat_f) (eq:adaptation_laws, second line;
    ``tdacm.control.adaptive.W_hat_f_dot``), as numpy evaluates it."""
    out = np.empty_like(W_hat_f)
    for i in range(W_hat_f.shape[0]):
        w = W_hat_f[i]
        out[i] = w + dt * (Gamma_f * (sgn * phi_f[i] * e_f - leakage * w))
    return out


@jit
def rbf_exponents(centres: np.ndarray, neg_b2: np.ndarray, z0: float, z1: float, z2: float) -> np.ndarray:
    """-||c_i - z||^2 / b2_i (n_phi,) for z = (z0, z1, z2): ``np.add.reduce((c - z) ** 2,
    axis=1) / -b2`` in numpy's order (its reduction over 3 runs left to right); phi = exp of
    it (numpy's exp, in the caller)."""
    n = centres.shape[0]
    out = np.empty(n)
    for i in range(n):
        a = centres[i, 0] - z0
        b = centres[i, 1] - z1
        c = centres[i, 2] - z2
        out[i] = (a * a + b * b + c * c) / neg_b2[i]
    return out
