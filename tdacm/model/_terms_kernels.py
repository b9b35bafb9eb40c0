"""Compiled generalized-force terms of the GVS model (:mod:`tdacm.model._kernels`): the mass
matrix and bias of the arm + UAV, the tendons' generalized forces, the wall contact.

Plain numba functions on float64 arrays (``cache=True``); conventions as in
:mod:`tdacm.model._kernels` (twists and wrenches [angular; linear], body Jacobians).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from tdacm.model._lie_kernels import coad_mul, mm, mtv, mv

jit = njit(cache=True)


@jit
def _coad_into(eta: np.ndarray, mu: np.ndarray, out: np.ndarray) -> None:
    """out = coad_eta mu, the operations of :func:`coad_mul` (numba's np.cross) on scalars."""
    w0, w1, w2, v0, v1, v2 = eta[0], eta[1], eta[2], eta[3], eta[4], eta[5]
    m0, m1, m2, f0, f1, f2 = mu[0], mu[1], mu[2], mu[3], mu[4], mu[5]
    out[0] = (w1 * m2 - w2 * m1) + (v1 * f2 - v2 * f1)
    out[1] = (w2 * m0 - w0 * m2) + (v2 * f0 - v0 * f2)
    out[2] = (w0 * m1 - w1 * m0) + (v0 * f1 - v1 * f0)
    out[3] = w1 * f2 - w2 * f1
    out[4] = w2 * f0 - w0 * f2
    out[5] = w0 * f1 - w1 * f0


@jit
def mass_and_bias(g: np.ndarray, J: np.ndarray, eta: np.ndarray, Jdnu: np.ndarray,
                  w: np.ndarray, Ma: np.ndarray, Mp: np.ndarray, Mu: np.ndarray,
                  eta_u: np.ndarray, grav: np.ndarray,
                  g_w_u: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Generalized mass M (nv, nv), the force vector f = -(C nu) + gravity, potential energy.

    M = Mu-block + sum_k w_k J_k^T Ma J_k + J_tip^T Mp J_tip. C nu uses J_dot nu and
    coad_eta (Ma eta). Gravity: J^T Ma [0; R^T g]. Node weights w include the section length.
    """
    N1 = J.shape[0]
    nv = J.shape[2]
    M = np.zeros((nv, nv))
    f = np.zeros(nv)
    U = 0.0
    for i in range(6):
        M[i, i] += Mu[i]
    mu_u = Mu * eta_u
    cu = coad_mul(eta_u, mu_u)
    Ru = g_w_u[:3, :3]
    gb = np.ascontiguousarray(Ru.T) @ grav
    for i in range(3):
        f[i] -= cu[i]
        f[3 + i] += -cu[3 + i] + Mu[3] * gb[i]
    U -= Mu[3] * (grav[0] * g_w_u[0, 3] + grav[1] * g_w_u[1, 3] + grav[2] * g_w_u[2, 3])
    # the per-node vectors: rows of one allocation, written element by element in the order
    # of the array expressions they replace (Mk = w_k Ma (+ Mp), mu = Mk eta_k,
    # Fk = -coad_eta_k mu - Mk Jdnu_k, f += J_k^T Fk)
    scr = np.empty((4, 6))
    Mk = scr[0]
    mu = scr[1]
    Fk = scr[2]
    cm = scr[3]
    y = np.empty(nv)
    for k in range(N1):
        wk = w[k]
        for r in range(6):
            Mk[r] = wk * Ma[r]
        if k == N1 - 1:
            for r in range(6):
                Mk[r] = Mk[r] + Mp[r]
        if Mk[3] == 0.0 and Mk[0] == 0.0:
            continue
        Jk = J[k]
        for r in range(6):
            mr = Mk[r]
            if mr == 0.0:
                continue
            for i in range(nv):
                a_ri = mr * Jk[r, i]
                if a_ri != 0.0:
                    for j in range(i, nv):
                        M[i, j] += a_ri * Jk[r, j]
        for r in range(6):
            mu[r] = Mk[r] * eta[k, r]
        _coad_into(eta[k], mu, cm)
        for r in range(6):
            Fk[r] = -cm[r] - Mk[r] * Jdnu[k, r]
        for i in range(3):
            Fk[3 + i] += Mk[3] * (g[k, 0, i] * grav[0] + g[k, 1, i] * grav[1]
                                  + g[k, 2, i] * grav[2])
        y[:] = 0.0
        for r in range(6):  # mtv(Jk, Fk)
            xr = Fk[r]
            if xr != 0.0:
                for i in range(nv):
                    y[i] += Jk[r, i] * xr
        for i in range(nv):
            f[i] += y[i]
        U -= Mk[3] * (grav[0] * g[k, 0, 3] + grav[1] * g[k, 1, 3] + grav[2] * g[k, 2, 3])
    for i in range(nv):
        for j in range(i + 1, nv):
            M[j, i] = M[i, j]
    return M, f, U


@jit
def tendon_terms(q: np.ndarray, xi_star: np.ndarray, Bn: np.ndarray, w: np.ndarray,
                 d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tendon lengths l (nt,) and G = dl/dq (nt, na): l_i = int |nu + kappa x d_i| dX.

    The generalized tendon force is Q = -G^T T (Renda et al. 2018; FACTS GVS): a tendon at +y
    gives kappa_z = T d / (E I) > 0, bending toward +y.
    """
    nt = d.shape[0]
    na = q.shape[0]
    N = Bn.shape[0]
    lens = np.zeros(nt)
    G = np.zeros((nt, na))
    for k in range(N):
        wk = w[k + 1]
        if wk == 0.0:
            continue
        Bk = Bn[k]
        xi = xi_star + mv(Bk, q)
        for i in range(nt):
            d0, d1, d2 = d[i, 0], d[i, 1], d[i, 2]
            t0 = xi[3] + xi[1] * d2 - xi[2] * d1
            t1 = xi[4] + xi[2] * d0 - xi[0] * d2
            t2 = xi[5] + xi[0] * d1 - xi[1] * d0
            nt_ = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
            t0 /= nt_
            t1 /= nt_
            t2 /= nt_
            lens[i] += wk * nt_
            dl0 = d1 * t2 - d2 * t1
            dl1 = d2 * t0 - d0 * t2
            dl2 = d0 * t1 - d1 * t0
            for a in range(na):
                G[i, a] += wk * (Bk[0, a] * dl0 + Bk[1, a] * dl1 + Bk[2, a] * dl2
                                 + Bk[3, a] * t0 + Bk[4, a] * t1 + Bk[5, a] * t2)
    return lens, G


@jit
def contact_terms(g_tip: np.ndarray, J_tip: np.ndarray, nu: np.ndarray, r_c: np.ndarray,
                  o: np.ndarray, n: np.ndarray, k_e: float, c_e: float, mu_f: float,
                  v_slip: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float,
                                          np.ndarray]:
    """Penalty wall contact at the point r_c (tip frame): generalized force Q (nv,), stiffness
    Kc (nv, nv) = k_e J_n^T J_n and damping Dc (for the implicit matrix), depth p (m), normal
    force f_n (N), world contact force f_w (3,) on the arm.
    """
    nv = nu.shape[0]
    R = g_tip[:3, :3]
    R = np.ascontiguousarray(R)
    x_c = g_tip[:3, 3] + R @ r_c
    p = np.dot(n, o - x_c)
    Q = np.zeros(nv)
    Kc = np.zeros((nv, nv))
    Dc = np.zeros((nv, nv))
    f_w = np.zeros(3)
    if p <= 0.0:
        return Q, Kc, Dc, p, 0.0, f_w
    # linear velocity of the contact point, body of the tip: v + w x r_c
    Jl = np.zeros((3, nv))
    r0, r1, r2 = r_c[0], r_c[1], r_c[2]
    for j in range(nv):  # v + w x r_c, numba's np.cross on scalars
        w0, w1, w2 = J_tip[0, j], J_tip[1, j], J_tip[2, j]
        Jl[0, j] = J_tip[3, j] + (w1 * r2 - w2 * r1)
        Jl[1, j] = J_tip[4, j] + (w2 * r0 - w0 * r2)
        Jl[2, j] = J_tip[5, j] + (w0 * r1 - w1 * r0)
    Jw = mm(np.ascontiguousarray(R), Jl)  # world linear velocity of the point per nu
    Jn = mtv(Jw, n)
    v_w = mv(Jw, nu)
    pd = -np.dot(n, v_w)
    f_n = k_e * p + c_e * pd
    if f_n < 0.0:
        f_n = 0.0
    f_w = f_n * n
    for i in range(nv):
        for j in range(nv):
            Kc[i, j] = k_e * Jn[i] * Jn[j]
            Dc[i, j] = c_e * Jn[i] * Jn[j]
    if mu_f > 0.0:
        v_t = v_w - np.dot(n, v_w) * n
        s = math.sqrt(np.dot(v_t, v_t) + v_slip * v_slip)
        gain = mu_f * f_n / s
        f_w = f_w - gain * v_t
        P = np.eye(3) - np.outer(n, n)
        JP = mm(P, Jw)
        Dc += gain * mm(np.ascontiguousarray(JP.T), JP)
    Q = mtv(Jw, f_w)
    return Q, Kc, Dc, p, f_n, f_w
