"""Compiled Lie-group and small linear-algebra helpers of the GVS model's kernels
(:mod:`tdacm.model._kernels`): SE(3) exp/Ad/ad and the Magnus step's T(Omega) and its
derivative as numba functions on plain float64 arrays, quaternions, and a small SPD solve.

They re-implement :mod:`tdacm.se3` for numba (the same series coefficients and thresholds), and
tests/model/test_kernels_se3.py compares them with it, compiled and with NUMBA_DISABLE_JIT=1.
Conventions: twists [angular; linear]; quaternions (w, x, y, z).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from tdacm import se3 as _se3

jit = njit(cache=True)
# Helpers shared by two kernels are inlined into them at numba IR level, so each kernel compiles
# to what it was when it held the lines itself (no call in the inner loop).
jit_inline = njit(cache=True, inline="always")

_T_C = np.array([_se3._T1, _se3._T2, _se3._T3, _se3._T4])
_DT_C = np.array([_se3._DT1, _se3._DT2, _se3._DT3, _se3._DT4])
_EXP_C = np.array([_se3._SINC, _se3._COSC, _se3._SINC3])
_TH = _se3.SERIES_THRESHOLD
_DTH = _se3.DSERIES_THRESHOLD
SQRT3_12 = math.sqrt(3.0) / 12.0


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


@jit_inline
def _horner4(c: np.ndarray, t2: float) -> tuple[float, float, float, float]:
    """The four series of T or T_dot's coefficients (rows of c) at t^2."""
    return _horner(c[0], t2), _horner(c[1], t2), _horner(c[2], t2), _horner(c[3], t2)


@jit_inline
def _exp_coef(xi: np.ndarray) -> tuple[float, float, float]:
    """exp's coefficients sin t / t, (1 - cos t) / t^2, (t - sin t) / t^3 of t = |xi_w| (rad),
    by their series below the threshold (tdacm.se3.exp_se3)."""
    t = math.sqrt(xi[0] ** 2 + xi[1] ** 2 + xi[2] ** 2)
    if t < _TH:
        t2 = t * t
        return _horner(_EXP_C[0], t2), _horner(_EXP_C[1], t2), _horner(_EXP_C[2], t2)
    return math.sin(t) / t, (1.0 - math.cos(t)) / (t * t), (t - math.sin(t)) / (t * t * t)


@jit
def exp_se3(xi: np.ndarray) -> np.ndarray:
    a, b, c = _exp_coef(xi)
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
        return _horner4(_T_C, t2)
    s = math.sin(t)
    c = math.cos(t)
    return ((4.0 - 4.0 * c - t * s) / (2.0 * t2), (4.0 * t - 5.0 * s + t * c) / (2.0 * t2 * t),
            (2.0 - 2.0 * c - t * s) / (2.0 * t2 * t2),
            (2.0 * t - 3.0 * s + t * c) / (2.0 * t2 * t2 * t))


@jit
def _dtcoef(t: float) -> tuple[float, float, float, float]:
    t2 = t * t
    if t < _DTH:
        return _horner4(_DT_C, t2)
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
    m3 = np.empty((4, 3, 3))
    pv = np.empty(3)
    exp_se3_Rp_into(xi, m3[0], m3[1], m3[2], m3[3], pv)
    return m3[2].copy(), pv


@jit
def exp_se3_Rp_into(xi: np.ndarray, W: np.ndarray, W2: np.ndarray, R: np.ndarray,
                    V: np.ndarray, pv: np.ndarray) -> None:
    """:func:`exp_se3_Rp` into R (3, 3) and pv (3,), with W, W2, V (3, 3) scratch."""
    a, b, c = _exp_coef(xi)
    w0, w1, w2 = xi[0], xi[1], xi[2]
    W[0, 0] = 0.0
    W[0, 1] = -w2
    W[0, 2] = w1
    W[1, 0] = w2
    W[1, 1] = 0.0
    W[1, 2] = -w0
    W[2, 0] = -w1
    W[2, 1] = w0
    W[2, 2] = 0.0
    for i in range(3):
        for j in range(3):
            W2[i, j] = W[i, 0] * W[0, j] + W[i, 1] * W[1, j] + W[i, 2] * W[2, j]
    for i in range(3):
        for j in range(3):
            e = 1.0 if i == j else 0.0
            R[i, j] = e + a * W[i, j] + b * W2[i, j]
            V[i, j] = e + b * W[i, j] + c * W2[i, j]
    for i in range(3):
        pv[i] = V[i, 0] * xi[3] + V[i, 1] * xi[4] + V[i, 2] * xi[5]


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
