"""Compiled per-wrench arithmetic of the proposed law (numba, ``cache=True``).

Elementwise IEEE operations, each in the order numpy evaluates the expression it replaces
(numba contracts no multiply-add without fastmath), and matrix products through ``np.dot``,
which numba hands to BLAS (scipy's OpenBLAS) as numpy's ``@`` hands them to its own: the same
gemv/dot kernel on the same operands, so every result is bit for bit the numpy one.
``tests/control/test_control_kernels.py`` compares each kernel with the numpy expressions on
random inputs (a BLAS pair that summed differently would fail there), and the golden event
stream of ``tests/control/test_core_golden.py`` covers the laws end to end. Transcendental
functions (exp, log) stay in numpy, whose implementation may differ from numba's libm. With
``NUMBA_DISABLE_JIT=1`` the same source runs interpreted.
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


@jit
def estimates(
    W_hat_s: np.ndarray,
    rows: np.ndarray,
    phi_s: np.ndarray,
    W_hat_f: np.ndarray,
    phi_f: np.ndarray,
    s_d_dot: np.ndarray,
    Theta_s: np.ndarray,
    sat_s: np.ndarray,
) -> tuple[np.ndarray, float, np.ndarray]:
    """(Delta_hat_s (2N,), Delta_hat_f, u_s (2N,)) of the proposed law (eq:final_control_law):
    ``W_hat_s[:, rows].T @ phi_s``, ``W_hat_f @ phi_f`` and
    ``s_d_dot - Delta_hat_s + Theta_s + sat_s`` (sat_s = k_s sat(e_s)), as numpy computes them."""
    n_phi, m = W_hat_s.shape[0], rows.shape[0]
    # numpy's W_hat_s[:, rows] is F-ordered, so its .T is a C (m, n_phi) array and the
    # product a row-major gemv: the same layout here (another would sum in another order)
    W_sT = np.empty((m, n_phi))
    for j in range(m):
        for i in range(n_phi):
            W_sT[j, i] = W_hat_s[i, rows[j]]
    D_s = np.dot(W_sT, phi_s)
    D_f = np.dot(W_hat_f, phi_f)
    u_s = np.empty(m)
    for j in range(m):
        u_s[j] = s_d_dot[j] - D_s[j] + Theta_s[j] + sat_s[j]
    return D_s, D_f, u_s


@jit
def compose_compliant(
    u_s: np.ndarray,
    P: np.ndarray,
    project: bool,
    L_pinv: np.ndarray,
    Lp_L_lam1: np.ndarray,
    v_f: float,
    Q: np.ndarray,
    closing_max: float,
    J_pinv: np.ndarray,
    J_f_pinv: np.ndarray,
    force_cols: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(q_dot (n_u,), V_cam (6,)) of ``tdacm.control.composition._compose_compliant`` with
    ``split_rates`` and no rate action: u_vis = P u_s (projection) or u_s, V_vis = L^+ u_vis,
    V_f = L^+ L lambda_1 v_f, V_cam = V_vis + V_f (both scaled down to ``closing_max`` along Q
    when > 0), q_dot = J_t^+ V_vis with J_f^+ V_f added in ``force_cols``."""
    # (a readonly u_s and a new array are two numba types: no ternary over them)
    V_vis = np.dot(L_pinv, np.dot(P, u_s)) if project else np.dot(L_pinv, u_s)
    n = V_vis.shape[0]
    V_f = np.empty(n)
    V_cam = np.empty(n)
    for i in range(n):
        V_f[i] = Lp_L_lam1[i] * v_f
        V_cam[i] = V_vis[i] + V_f[i]
    if closing_max > 0.0:
        closing = np.dot(Q, V_cam)
        if closing > closing_max:
            k = closing_max / closing
            for i in range(n):
                V_vis[i] = V_vis[i] * k
                V_f[i] = V_f[i] * k
                V_cam[i] = V_cam[i] * k
    q_dot = np.dot(J_pinv, V_vis)
    add = np.dot(J_f_pinv, V_f)
    for i in range(force_cols.shape[0]):
        c = force_cols[i]
        q_dot[c] = q_dot[c] + add[i]
    return q_dot, V_cam


@jit
def compose_printed(
    u_s: np.ndarray,
    P: np.ndarray,
    project: bool,
    L_pinv: np.ndarray,
    L_lam1: np.ndarray,
    v_f: float,
    Q: np.ndarray,
    closing_max: float,
) -> np.ndarray:
    """V_cam (6,) of eq:final_control_law as ``tdacm.control.composition.compose_full`` forms it
    without the compliant option: L^+ (u_vis + L lambda_1 v_f), scaled down to ``closing_max``
    along Q when > 0 (q_dot = J_t^+ V_cam stays with the caller)."""
    w = np.dot(P, u_s) if project else u_s.copy()
    for j in range(w.shape[0]):
        w[j] = w[j] + L_lam1[j] * v_f
    V_cam = np.dot(L_pinv, w)
    if closing_max > 0.0:
        closing = np.dot(Q, V_cam)
        if closing > closing_max:
            k = closing_max / closing
            for i in range(V_cam.shape[0]):
                V_cam[i] = V_cam[i] * k
    return V_cam
