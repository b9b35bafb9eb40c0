"""Compiled core of the GVS model: kinematics pass, generalized terms, one implicit step.

Everything here is a plain function over float64 arrays, compiled by numba (``cache=True``).
With ``NUMBA_DISABLE_JIT=1`` the very same source runs as pure numpy; the tests run that path in a
subprocess and compare it with the compiled one.

Conventions: twists/wrenches [angular; linear]; the backbone runs along the local x axis; body
(local) Jacobians; generalized velocity nu = [eta_u (UAV body twist, 6); q_dot (n_a)].
Sources: Renda et al. (2018) "Discrete Cosserat approach" / GVS; SoRoSim (Mathew et al. 2022);
paper eq:twist_SE3 and eq:jacobian_general; Magnus 4th order (Zanna) between nodes.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from tdacm import se3 as _se3

_T_C = np.array([_se3._T1, _se3._T2, _se3._T3, _se3._T4])
_DT_C = np.array([_se3._DT1, _se3._DT2, _se3._DT3, _se3._DT4])
_EXP_C = np.array([_se3._SINC, _se3._COSC, _se3._SINC3])
_TH = _se3.SERIES_THRESHOLD
_DTH = _se3.DSERIES_THRESHOLD
SQRT3_12 = math.sqrt(3.0) / 12.0

jit = njit(cache=True)


@jit
def _horner(c: np.ndarray, t2: float) -> float:
    acc = 0.0
    for k in range(c.shape[0] - 1, -1, -1):
        acc = acc * t2 + c[k]
    return acc


@jit
def mm(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Small dense matrix product by loops (faster than BLAS for 6 x n)."""
    n, m = A.shape
    p = B.shape[1]
    C = np.zeros((n, p))
    for i in range(n):
        for k in range(m):
            a = A[i, k]
            if a != 0.0:
                for j in range(p):
                    C[i, j] += a * B[k, j]
    return C


@jit
def mv(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    n, m = A.shape
    y = np.zeros(n)
    for i in range(n):
        s = 0.0
        for k in range(m):
            s += A[i, k] * x[k]
        y[i] = s
    return y


@jit
def mtv(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A^T x."""
    n, m = A.shape
    y = np.zeros(m)
    for k in range(n):
        xk = x[k]
        if xk != 0.0:
            for i in range(m):
                y[i] += A[k, i] * xk
    return y


@jit
def skew(w: np.ndarray) -> np.ndarray:
    S = np.zeros((3, 3))
    S[0, 1] = -w[2]
    S[0, 2] = w[1]
    S[1, 0] = w[2]
    S[1, 2] = -w[0]
    S[2, 0] = -w[1]
    S[2, 1] = w[0]
    return S


@jit
def ad(xi: np.ndarray) -> np.ndarray:
    A = np.zeros((6, 6))
    W = skew(xi[:3])
    V = skew(xi[3:])
    A[:3, :3] = W
    A[3:, 3:] = W
    A[3:, :3] = V
    return A


@jit
def exp_se3(xi: np.ndarray) -> np.ndarray:
    t = math.sqrt(xi[0] ** 2 + xi[1] ** 2 + xi[2] ** 2)
    if t < _TH:
        t2 = t * t
        a = _horner(_EXP_C[0], t2)
        b = _horner(_EXP_C[1], t2)
        c = _horner(_EXP_C[2], t2)
    else:
        a = math.sin(t) / t
        b = (1.0 - math.cos(t)) / (t * t)
        c = (t - math.sin(t)) / (t * t * t)
    W = skew(xi[:3])
    W2 = W @ W
    g = np.eye(4)
    g[:3, :3] += a * W + b * W2
    V = np.eye(3) + b * W + c * W2
    g[:3, 3] = V @ xi[3:]
    return g


@jit
def Ad_inv(g: np.ndarray) -> np.ndarray:
    R = g[:3, :3]
    Rt = np.ascontiguousarray(R.T)
    A = np.zeros((6, 6))
    A[:3, :3] = Rt
    A[3:, 3:] = Rt
    A[3:, :3] = -(Rt @ skew(g[:3, 3]))
    return A


@jit
def _tcoef(t: float) -> tuple[float, float, float, float]:
    t2 = t * t
    if t < _TH:
        return (_horner(_T_C[0], t2), _horner(_T_C[1], t2), _horner(_T_C[2], t2),
                _horner(_T_C[3], t2))
    s = math.sin(t)
    c = math.cos(t)
    return ((4.0 - 4.0 * c - t * s) / (2.0 * t2), (4.0 * t - 5.0 * s + t * c) / (2.0 * t2 * t),
            (2.0 - 2.0 * c - t * s) / (2.0 * t2 * t2),
            (2.0 * t - 3.0 * s + t * c) / (2.0 * t2 * t2 * t))


@jit
def _dtcoef(t: float) -> tuple[float, float, float, float]:
    t2 = t * t
    if t < _DTH:
        return (_horner(_DT_C[0], t2), _horner(_DT_C[1], t2), _horner(_DT_C[2], t2),
                _horner(_DT_C[3], t2))
    s = math.sin(t)
    c = math.cos(t)
    e13 = -t2 * c + 5.0 * t * s + 8.0 * c - 8.0
    e24 = -t2 * s - 7.0 * t * c - 8.0 * t + 15.0 * s
    return (e13 / (2.0 * t2 * t2), e24 / (2.0 * t2 * t2 * t), e13 / (2.0 * t2 ** 3),
            e24 / (2.0 * t2 ** 3 * t))


@jit
def T_and_Tdot(xi: np.ndarray, xid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """T(xi) and its time derivative for rate xid (see tdacm.se3.T, T_dot)."""
    t = math.sqrt(xi[0] ** 2 + xi[1] ** 2 + xi[2] ** 2)
    c1, c2, c3, c4 = _tcoef(t)
    d1, d2, d3, d4 = _dtcoef(t)
    wd = xi[0] * xid[0] + xi[1] * xid[1] + xi[2] * xid[2]
    a = ad(xi)
    b = ad(xid)
    a2 = mm(a, a)
    a3 = mm(a2, a)
    a4 = mm(a2, a2)
    Tm = np.eye(6) + c1 * a + c2 * a2 + c3 * a3 + c4 * a4
    ab = mm(a, b)
    ba = mm(b, a)
    da3 = mm(b, a2) + mm(a, ba) + mm(a2, b)
    da4 = mm(da3, a) + mm(a3, b)
    Td = (wd * d1) * a + c1 * b + (wd * d2) * a2 + c2 * (ab + ba) + (wd * d3) * a3 + c3 * da3 \
        + (wd * d4) * a4 + c4 * da4
    return Tm, Td


@jit
def ad_apply(x: np.ndarray, y: np.ndarray, out: np.ndarray) -> None:
    """out = ad_x y = [wx x wy; vx x wy + wx x vy] (no allocation; out must not alias)."""
    wx0, wx1, wx2, vx0, vx1, vx2 = x[0], x[1], x[2], x[3], x[4], x[5]
    wy0, wy1, wy2, vy0, vy1, vy2 = y[0], y[1], y[2], y[3], y[4], y[5]
    out[0] = wx1 * wy2 - wx2 * wy1
    out[1] = wx2 * wy0 - wx0 * wy2
    out[2] = wx0 * wy1 - wx1 * wy0
    out[3] = vx1 * wy2 - vx2 * wy1 + wx1 * vy2 - wx2 * vy1
    out[4] = vx2 * wy0 - vx0 * wy2 + wx2 * vy0 - wx0 * vy2
    out[5] = vx0 * wy1 - vx1 * wy0 + wx0 * vy1 - wx1 * vy0


@jit
def T_apply(c: np.ndarray, x: np.ndarray, y: np.ndarray, out: np.ndarray,
            sc: np.ndarray) -> None:
    """out = T(x) y with c = (c1..c4) of |x_w| (T = I + sum c_k ad_x^k); sc (>= 4, 6) scratch."""
    ad_apply(x, y, sc[0])
    ad_apply(x, sc[0], sc[1])
    ad_apply(x, sc[1], sc[2])
    ad_apply(x, sc[2], sc[3])
    for i in range(6):
        out[i] = y[i] + c[0] * sc[0, i] + c[1] * sc[1, i] + c[2] * sc[2, i] + c[3] * sc[3, i]


@jit
def Tdot_apply(c: np.ndarray, d: np.ndarray, x: np.ndarray, xd: np.ndarray, y: np.ndarray,
               out: np.ndarray, sc: np.ndarray) -> None:
    """out = (d/dt T(x)) y for rate xd; d = c_k'(t)/t * (w . w_dot) already scaled.
    sc (>= 8, 6) scratch: rows 0..4 hold a^k y, row 5 D_k, rows 6, 7 temporaries, with
    D_k = d/dt(a^k) y = b a^(k-1) y + a D_(k-1)."""
    for i in range(6):
        sc[0, i] = y[i]
        sc[5, i] = 0.0
        out[i] = 0.0
    for k in range(1, 5):
        ad_apply(x, sc[k - 1], sc[k])
    for k in range(1, 5):
        ad_apply(xd, sc[k - 1], sc[6])
        if k > 1:
            ad_apply(x, sc[5], sc[7])
            for i in range(6):
                sc[6, i] += sc[7, i]
        for i in range(6):
            sc[5, i] = sc[6, i]
            out[i] += d[k - 1] * sc[k, i] + c[k - 1] * sc[5, i]


@jit
def exp_se3_Rp(xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """exp of a twist as (R (3, 3), p (3,))."""
    t = math.sqrt(xi[0] ** 2 + xi[1] ** 2 + xi[2] ** 2)
    if t < _TH:
        t2 = t * t
        a = _horner(_EXP_C[0], t2)
        b = _horner(_EXP_C[1], t2)
        c = _horner(_EXP_C[2], t2)
    else:
        a = math.sin(t) / t
        b = (1.0 - math.cos(t)) / (t * t)
        c = (t - math.sin(t)) / (t * t * t)
    w0, w1, w2 = xi[0], xi[1], xi[2]
    W = np.array([[0.0, -w2, w1], [w2, 0.0, -w0], [-w1, w0, 0.0]])
    W2 = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            W2[i, j] = W[i, 0] * W[0, j] + W[i, 1] * W[1, j] + W[i, 2] * W[2, j]
    R = np.empty((3, 3))
    V = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            e = 1.0 if i == j else 0.0
            R[i, j] = e + a * W[i, j] + b * W2[i, j]
            V[i, j] = e + b * W[i, j] + c * W2[i, j]
    pv = np.empty(3)
    for i in range(3):
        pv[i] = V[i, 0] * xi[3] + V[i, 1] * xi[4] + V[i, 2] * xi[5]
    return R, pv


@jit
def Adinv_apply(R: np.ndarray, pv: np.ndarray, y: np.ndarray, out: np.ndarray) -> None:
    """out = Ad_{(R,p)}^-1 y = [R^T w; R^T (v - p x w)]."""
    w0, w1, w2 = y[0], y[1], y[2]
    u0 = y[3] - (pv[1] * w2 - pv[2] * w1)
    u1 = y[4] - (pv[2] * w0 - pv[0] * w2)
    u2 = y[5] - (pv[0] * w1 - pv[1] * w0)
    for i in range(3):
        out[i] = R[0, i] * w0 + R[1, i] * w1 + R[2, i] * w2
        out[3 + i] = R[0, i] * u0 + R[1, i] * u1 + R[2, i] * u2


@jit
def arm_pass(g_w_u: np.ndarray, eta_u: np.ndarray, q: np.ndarray, qd: np.ndarray,
             g_us: np.ndarray, xi_star: np.ndarray, H: np.ndarray, BZ: np.ndarray,
             with_jdot: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                       np.ndarray]:
    """Forward recursion over the N+1 nodes (node 0 = arm base): paper eq:twist_SE3,
    eq:jacobian_general, with the Zanna step Omega = H/2 (xi1 + xi2) + sqrt3 H^2/12 ad_xi1 xi2:
    g_k = g_{k-1} exp(Omega), J_k = Ad_exp(Omega)^-1 J_{k-1} + [0, T(-Omega) dOmega/dq],
    J_dot nu by the same recursion on vectors. Returns g (N+1, 4, 4) world, J (N+1, 6, nv) body
    Jacobians w.r.t. nu, Jd (N+1, 6, nv) their time derivatives (zeros unless with_jdot),
    eta (N+1, 6) body twists and Jdnu (N+1, 6) = J_dot nu.
    """
    na = q.shape[0]
    nv = 6 + na
    N = H.shape[0]
    nu = np.zeros(nv)
    for i in range(6):
        nu[i] = eta_u[i]
    for i in range(na):
        nu[6 + i] = qd[i]
    g = np.zeros((N + 1, 4, 4))
    J = np.zeros((N + 1, 6, nv))
    Jd = np.zeros((N + 1, 6, nv))
    eta = np.zeros((N + 1, 6))
    Jdnu = np.zeros((N + 1, 6))
    g[0] = g_w_u @ g_us
    Rs = np.ascontiguousarray(g_us[:3, :3])
    ps = g_us[:3, 3].copy()
    col = np.empty(6)
    out = np.empty(6)
    for j in range(6):
        col[:] = 0.0
        col[j] = 1.0
        Adinv_apply(Rs, ps, col, out)
        J[0, :, j] = out
    for i in range(6):
        s = 0.0
        for j in range(nv):
            s += J[0, i, j] * nu[j]
        eta[0, i] = s
    sc = np.empty((8, 6))
    xi1 = np.empty(6)
    cb1 = np.empty(6)
    cb2 = np.empty(6)
    xi2 = np.empty(6)
    xi1d = np.empty(6)
    xi2d = np.empty(6)
    Om = np.empty(6)
    nOm = np.empty(6)
    nOmd = np.empty(6)
    dOm = np.empty((6, na))
    tmp = np.empty(6)
    tmp2 = np.empty(6)
    cT = np.empty(4)
    dT = np.empty(4)
    Aeta = np.empty(6)
    delta = np.empty(6)
    for k in range(1, N + 1):
        h = H[k - 1]
        B1 = BZ[k - 1, 0]
        B2 = BZ[k - 1, 1]
        for i in range(6):
            s1 = xi_star[i]
            s2 = xi_star[i]
            d1 = 0.0
            d2 = 0.0
            for j in range(na):
                s1 += B1[i, j] * q[j]
                s2 += B2[i, j] * q[j]
                d1 += B1[i, j] * qd[j]
                d2 += B2[i, j] * qd[j]
            xi1[i] = s1
            xi2[i] = s2
            xi1d[i] = d1
            xi2d[i] = d2
        c = SQRT3_12 * h * h
        ad_apply(xi1, xi2, tmp)
        for i in range(6):
            Om[i] = 0.5 * h * (xi1[i] + xi2[i]) + c * tmp[i]
            nOm[i] = -Om[i]
        for j in range(na):
            for i in range(6):
                cb1[i] = B1[i, j]
                cb2[i] = B2[i, j]
            ad_apply(xi1, cb2, tmp)
            ad_apply(xi2, cb1, tmp2)
            for i in range(6):
                dOm[i, j] = 0.5 * h * (B1[i, j] + B2[i, j]) + c * (tmp[i] - tmp2[i])
        for i in range(6):
            s = 0.0
            for j in range(na):
                s += dOm[i, j] * qd[j]
            nOmd[i] = -s
        R, pv = exp_se3_Rp(Om)
        gk = np.eye(4)
        gk[:3, :3] = R
        gk[:3, 3] = pv
        g[k] = g[k - 1] @ gk
        t = math.sqrt(Om[0] ** 2 + Om[1] ** 2 + Om[2] ** 2)
        c1, c2, c3, c4 = _tcoef(t)
        cT[0] = c1
        cT[1] = c2
        cT[2] = c3
        cT[3] = c4
        # J_k = Ad^-1 J_{k-1} + [0, T(-Om) dOm]
        for j in range(nv):
            for i in range(6):
                col[i] = J[k - 1, i, j]
            Adinv_apply(R, pv, col, out)
            for i in range(6):
                J[k, i, j] = out[i]
        Adinv_apply(R, pv, eta[k - 1], Aeta)
        for j in range(na):
            for i in range(6):
                col[i] = dOm[i, j]
            T_apply(cT, nOm, col, out, sc)
            for i in range(6):
                J[k, i, 6 + j] += out[i]
        # delta = T(-Om) Om_dot: relative body twist of node k w.r.t. node k-1
        for i in range(6):
            tmp[i] = -nOmd[i]
        T_apply(cT, nOm, tmp, delta, sc)
        for i in range(6):
            eta[k, i] = Aeta[i] + delta[i]
        # J_dot nu: Ad^-1 Jdnu_{k-1} + ad_eta_k delta + Tdot(-Om) Om_dot + T(-Om) dOm_dot q_dot
        d1_, d2_, d3_, d4_ = _dtcoef(t)
        wd = nOm[0] * nOmd[0] + nOm[1] * nOmd[1] + nOm[2] * nOmd[2]
        dT[0] = wd * d1_
        dT[1] = wd * d2_
        dT[2] = wd * d3_
        dT[3] = wd * d4_
        Adinv_apply(R, pv, Jdnu[k - 1], out)
        ad_apply(eta[k], delta, tmp)
        for i in range(6):
            Jdnu[k, i] = out[i] + tmp[i]
        for i in range(6):
            tmp2[i] = -nOmd[i]
        Tdot_apply(cT, dT, nOm, nOmd, tmp2, out, sc)
        for i in range(6):
            Jdnu[k, i] += out[i]
        ad_apply(xi1d, xi2d, tmp)
        for i in range(6):
            tmp[i] *= 2.0 * c
        T_apply(cT, nOm, tmp, out, sc)
        for i in range(6):
            Jdnu[k, i] += out[i]
        if with_jdot:
            # Jd_k = Ad^-1 Jd_{k-1} - ad_delta Ad^-1 J_{k-1} + [0, Tdot dOm + T dOm_dot]
            for j in range(nv):
                for i in range(6):
                    col[i] = Jd[k - 1, i, j]
                    cb1[i] = J[k - 1, i, j]
                Adinv_apply(R, pv, col, out)
                Adinv_apply(R, pv, cb1, tmp)
                ad_apply(delta, tmp, tmp2)
                for i in range(6):
                    Jd[k, i, j] = out[i] - tmp2[i]
            for j in range(na):
                for i in range(6):
                    col[i] = dOm[i, j]
                    cb1[i] = B1[i, j]
                    cb2[i] = B2[i, j]
                Tdot_apply(cT, dT, nOm, nOmd, col, out, sc)
                ad_apply(xi1d, cb2, tmp)
                ad_apply(xi2d, cb1, tmp2)
                for i in range(6):
                    tmp[i] = c * (tmp[i] - tmp2[i])
                T_apply(cT, nOm, tmp, tmp2, sc)
                for i in range(6):
                    Jd[k, i, 6 + j] += out[i] + tmp2[i]
    return g, J, Jd, eta, Jdnu


@jit
def coad_mul(eta: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """coad_eta mu = -ad_eta^T mu for a momentum mu = [m; f]."""
    w = eta[:3]
    v = eta[3:]
    m = mu[:3]
    f = mu[3:]
    out = np.zeros(6)
    out[:3] = np.cross(w, m) + np.cross(v, f)
    out[3:] = np.cross(w, f)
    return out


@jit
def adbar(mu: np.ndarray) -> np.ndarray:
    """The skew matrix with coad_eta mu = -adbar(mu) eta."""
    A = np.zeros((6, 6))
    Sm = skew(mu[:3])
    Sf = skew(mu[3:])
    A[:3, :3] = Sm
    A[:3, 3:] = Sf
    A[3:, :3] = Sf
    return A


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
    for k in range(N1):
        wk = w[k]
        Mk = wk * Ma
        if k == N1 - 1:
            Mk = Mk + Mp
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
        mu = Mk * eta[k]
        Fk = -coad_mul(eta[k], mu) - Mk * Jdnu[k]
        for i in range(3):
            Fk[3 + i] += Mk[3] * (g[k, 0, i] * grav[0] + g[k, 1, i] * grav[1]
                                  + g[k, 2, i] * grav[2])
        f += mtv(Jk, Fk)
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
    for j in range(nv):
        wv = J_tip[:3, j]
        vv = J_tip[3:, j]
        cr = np.cross(wv, r_c)
        for i in range(3):
            Jl[i, j] = vv[i] + cr[i]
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


@jit
def spd_solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve A x = b for a symmetric positive definite A by Cholesky (loops; small n).
    Falls back to LU (np.linalg.solve) if A is not numerically positive definite."""
    n = b.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return np.linalg.solve(A, b)
        L[j, j] = math.sqrt(s)
        inv = 1.0 / L[j, j]
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s * inv
    y = np.empty(n)
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
    return x


@jit
def quat_to_R(qt: np.ndarray) -> np.ndarray:
    x, y, z, w = qt[0], qt[1], qt[2], qt[3]
    R = np.empty((3, 3))
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - z * w)
    R[0, 2] = 2 * (x * z + y * w)
    R[1, 0] = 2 * (x * y + z * w)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - x * w)
    R[2, 0] = 2 * (x * z - y * w)
    R[2, 1] = 2 * (y * z + x * w)
    R[2, 2] = 1 - 2 * (x * x + y * y)
    return R


@jit
def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (x, y, z, w) quaternions."""
    ax, ay, az, aw = a[0], a[1], a[2], a[3]
    bx, by, bz, bw = b[0], b[1], b[2], b[3]
    return np.array([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz])


@jit
def quat_exp(w: np.ndarray) -> np.ndarray:
    """Quaternion of the rotation vector w (rad)."""
    t = math.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2)
    if t < 1e-4:
        t2 = t * t
        s = 0.5 - t2 / 48.0 + t2 * t2 / 3840.0
        c = 1.0 - t2 / 8.0 + t2 * t2 / 384.0
    else:
        s = math.sin(0.5 * t) / t
        c = math.cos(0.5 * t)
    return np.array([s * w[0], s * w[1], s * w[2], c])


@jit
def pose_matrix(p: np.ndarray, qt: np.ndarray) -> np.ndarray:
    g = np.eye(4)
    g[:3, :3] = quat_to_R(qt)
    g[:3, 3] = p
    return g


@jit
def assemble(p: np.ndarray, qt: np.ndarray, eta_u: np.ndarray, q: np.ndarray,
             qd: np.ndarray, wrench_u: np.ndarray, tensions: np.ndarray, disp: np.ndarray,
             mode_disp: bool, W_tip_w: np.ndarray, with_jdot: bool,
             g_us: np.ndarray, xi_star: np.ndarray, H: np.ndarray, BZ: np.ndarray,
             Bn: np.ndarray, w: np.ndarray, Ma: np.ndarray, Mp: np.ndarray, Mu: np.ndarray,
             K: np.ndarray, D: np.ndarray, td: np.ndarray, k_t: float, l0: np.ndarray,
             grav: np.ndarray, r_c: np.ndarray, wall_o: np.ndarray, wall_n: np.ndarray,
             wall: np.ndarray):
    """All generalized terms at one state. Returns (M, F, Kt, Dt, g, J, info) with F the
    total generalized force (gravity, -C nu, -K q, -D q_dot, tendons, UAV wrench, tip wrench,
    contact), Kt / Dt the stiffness / damping for the implicit matrix, info (8 + 2 nt,) =
    [p, f_n, f_w (3), U_grav, U_elastic, U_contact, tensions (nt), tendon lengths (nt)].
    wall = [enabled, k_e, c_e, mu, v_slip, backbone]: with backbone > 0.5 every node of the
    backbone (not only the tip's contact point) is also kept out of the wall; those forces
    enter the dynamics but not info (the F/T sensor sees the tip contact only).
    """
    na = q.shape[0]
    nv = 6 + na
    nt = td.shape[0]
    g_w_u = pose_matrix(p, qt)
    g, J, _Jd, eta, Jdnu = arm_pass(g_w_u, eta_u, q, qd, g_us, xi_star, H, BZ, with_jdot)
    M, F, Ug = mass_and_bias(g, J, eta, Jdnu, w, Ma, Mp, Mu, eta_u, grav, g_w_u)
    Kt = np.zeros((nv, nv))
    Dt = np.zeros((nv, nv))
    Kq = mv(K, q)
    Dqd = mv(D, qd)
    for i in range(na):
        F[6 + i] -= Kq[i] + Dqd[i]
        for j in range(na):
            Kt[6 + i, 6 + j] = K[i, j]
            Dt[6 + i, 6 + j] = D[i, j]
    Ue = 0.5 * np.dot(q, Kq)
    # UAV thrust and torques (body frame, at the CoM)
    for i in range(3):
        F[i] += wrench_u[i]
        F[3 + i] += wrench_u[3 + i]
    # tendons
    lens, G = tendon_terms(q, xi_star, Bn, w, td)
    T = np.zeros(nt)
    for i in range(nt):
        if mode_disp:
            stretch = disp[i] + lens[i] - l0[i]
            if stretch > 0.0:
                T[i] = k_t * stretch
                for a in range(na):
                    for b in range(na):
                        Kt[6 + a, 6 + b] += k_t * G[i, a] * G[i, b]
        else:
            T[i] = max(tensions[i], 0.0)
    Qt = mtv(G, T)
    for i in range(na):
        F[6 + i] -= Qt[i]
    # external tip wrench given at the tip point in world-aligned axes [m; f]
    Rt = g[-1, :3, :3]
    Wb = np.zeros(6)
    RtT = np.ascontiguousarray(Rt.T)
    Wb[:3] = RtT @ np.ascontiguousarray(W_tip_w[:3])
    Wb[3:] = RtT @ np.ascontiguousarray(W_tip_w[3:])
    F += mtv(J[-1], Wb)
    info = np.zeros(8 + 2 * nt)
    info[0] = -np.inf
    if wall[0] > 0.5:
        nu = np.zeros(nv)
        nu[:6] = eta_u
        nu[6:] = qd
        Qc, Kc, Dc, pc, f_n, f_w = contact_terms(g[-1], J[-1], nu, r_c, wall_o, wall_n,
                                                 wall[1], wall[2], wall[3], wall[4])
        F += Qc
        Kt += Kc
        Dt += Dc
        info[0] = pc
        info[1] = f_n
        info[2:5] = f_w
        if pc > 0.0:
            info[7] = 0.5 * wall[1] * pc * pc
        if wall[5] > 0.5:
            zero3 = np.zeros(3)
            for k in range(1, J.shape[0] - 1):  # the tip is the contact point above
                xk = g[k, :3, 3]
                pk = (wall_n[0] * (wall_o[0] - xk[0]) + wall_n[1] * (wall_o[1] - xk[1])
                      + wall_n[2] * (wall_o[2] - xk[2]))
                if pk <= 0.0:
                    continue
                Qc, Kc, Dc, pk, _, _ = contact_terms(g[k], J[k], nu, zero3, wall_o, wall_n,
                                                     wall[1], wall[2], wall[3], wall[4])
                F += Qc
                Kt += Kc
                Dt += Dc
                info[7] += 0.5 * wall[1] * pk * pk
    info[5] = Ug
    info[6] = Ue
    info[8:8 + nt] = T
    info[8 + nt:] = lens
    return M, F, Kt, Dt, g, J, info


@jit
def inner_loop(p: np.ndarray, qt: np.ndarray, eta_u: np.ndarray, ctrl: np.ndarray,
               v_cmd: np.ndarray, r_cmd: float, ilp: np.ndarray, grav: np.ndarray,
               Mu: np.ndarray, dt: float) -> np.ndarray:
    """Multirotor cascade: velocity PI -> thrust vector (tilt and thrust limits) -> geometric
    attitude control (Lee et al. 2010) with yaw reference integrated from the yaw-rate set-point
    -> first-order motor lag. ctrl = [thrust, tau (3), v_int (3), yaw_ref]; returns the next ctrl.
    ilp = [m_est, k_v, k_i, w_att, zeta_att, w_yaw, max_tilt, T_min, T_max, tau_max (3),
    tau_motor, v_max, r_max].
    """
    R = quat_to_R(qt)
    m_est = ilp[0]
    vc = v_cmd.copy()
    sp = math.sqrt(np.dot(vc, vc))
    if sp > ilp[13]:
        vc = vc * (ilp[13] / sp)
    r = min(max(r_cmd, -ilp[14]), ilp[14])
    v_w = R @ eta_u[3:]
    e_v = vc - v_w
    v_int = ctrl[4:7].copy()
    a_des = ilp[1] * e_v + ilp[2] * v_int
    F_des = m_est * (a_des - grav)
    if F_des[2] < 1e-3 * m_est:
        F_des[2] = 1e-3 * m_est
    h = math.sqrt(F_des[0] ** 2 + F_des[1] ** 2)
    hmax = F_des[2] * math.tan(ilp[6])
    if h > hmax:
        F_des[0] *= hmax / h
        F_des[1] *= hmax / h
    T_cmd = F_des[0] * R[0, 2] + F_des[1] * R[1, 2] + F_des[2] * R[2, 2]
    T_cmd = min(max(T_cmd, ilp[7]), ilp[8])
    z_d = F_des / math.sqrt(np.dot(F_des, F_des))
    psi = ctrl[7]
    x_c = np.array([math.cos(psi), math.sin(psi), 0.0])
    y_d = np.cross(z_d, x_c)
    y_d /= math.sqrt(np.dot(y_d, y_d))
    x_d = np.cross(y_d, z_d)
    Rd = np.empty((3, 3))
    Rd[:, 0] = x_d
    Rd[:, 1] = y_d
    Rd[:, 2] = z_d
    E = Rd.T @ R - R.T @ Rd
    e_R = 0.5 * np.array([E[2, 1], E[0, 2], E[1, 0]])
    om = eta_u[:3]
    om_d = R.T @ np.array([0.0, 0.0, r])
    e_w = om - om_d
    tau = np.zeros(3)
    for i in range(3):
        wb = ilp[3] if i < 2 else ilp[5]
        kR = wb * wb
        kw = 2.0 * ilp[4] * wb
        tau[i] = Mu[i] * (-kR * e_R[i] - kw * e_w[i])
    Iw = Mu[:3] * om
    tau += np.cross(om, Iw)
    for i in range(3):
        tau[i] = min(max(tau[i], -ilp[9 + i]), ilp[9 + i])
    a = 1.0 - math.exp(-dt / ilp[12])
    out = ctrl.copy()
    out[0] += a * (T_cmd - ctrl[0])
    for i in range(3):
        out[1 + i] += a * (tau[i] - ctrl[1 + i])
    vlim = 2.0 * 9.81 / max(ilp[2], 1e-9)
    for i in range(3):
        out[4 + i] = min(max(v_int[i] + dt * e_v[i], -vlim), vlim)
    out[7] = psi + dt * r
    return out


@jit
def step_kernel(p, qt, eta_u, q, qd, ctrl, v_cmd, r_cmd, tensions, disp, mode_disp, W_tip_w,
                dt, theta, fixed_base, uav_on, ilp,
                g_us, xi_star, H, BZ, Bn, w, Ma, Mp, Mu, K, D, td, k_t, l0,
                grav, r_c, wall_o, wall_n, wall):
    """One linearly-implicit step (FACTS, GVS integrator):
    (M + theta dt Dt + theta^2 dt^2 Kt) a = F - theta dt Kt nu;  nu_th = nu + theta dt a;
    nu' = nu + dt a; q' = q + dt q_dot_th; g_u' = g_u exp(dt eta_th) (quaternion on the group).
    theta = 1/2 is the linearised implicit midpoint rule; > 1/2 adds high-frequency damping.
    """
    na = q.shape[0]
    nv = 6 + na
    wrench_u = np.zeros(6)
    if uav_on:
        wrench_u[:3] = ctrl[1:4]
        wrench_u[5] = ctrl[0]
    M, F, Kt, Dt, _g, _J, info = assemble(p, qt, eta_u, q, qd, wrench_u, tensions, disp,
                                        mode_disp, W_tip_w, False, g_us, xi_star, H, BZ, Bn,
                                        w, Ma, Mp, Mu, K, D, td, k_t, l0, grav, r_c, wall_o,
                                        wall_n, wall)
    nu = np.zeros(nv)
    nu[:6] = eta_u
    nu[6:] = qd
    A = M + (theta * dt) * Dt + (theta * dt) ** 2 * Kt
    rhs = F - (theta * dt) * mv(Kt, nu)
    acc = np.zeros(nv)
    if fixed_base:
        acc[6:] = spd_solve(np.ascontiguousarray(A[6:, 6:]), rhs[6:].copy())
    else:
        acc = spd_solve(A, rhs)
    nu_th = nu + (theta * dt) * acc
    nu_new = nu + dt * acc
    q_new = q + dt * nu_th[6:]
    if fixed_base:
        p_new = p.copy()
        qt_new = qt.copy()
        eta_new = np.zeros(6)
    else:
        e = exp_se3(dt * nu_th[:6])
        R = quat_to_R(qt)
        p_new = p + R @ np.ascontiguousarray(e[:3, 3])
        qt_new = quat_mul(qt, quat_exp(dt * nu_th[:3]))
        qt_new /= math.sqrt(np.dot(qt_new, qt_new))
        eta_new = nu_new[:6]
    ctrl_new = inner_loop(p, qt, eta_u, ctrl, v_cmd, r_cmd, ilp, grav, Mu, dt) if uav_on \
        else ctrl.copy()
    return p_new, qt_new, eta_new, q_new, nu_new[6:].copy(), ctrl_new, info
