"""SE(3) and SO(3) operations in the [angular; linear] twist order of the paper.

A twist ``xi = [w; v]`` (rad/s or rad/m first, then m/s or 1) maps to the matrix
``hat(xi) = [[w~, v], [0, 0]]``. A wrench ``F = [m; f]`` (N m, N) is dual to it.

Closed forms are switched to Taylor series (to order theta^22) below ``SERIES_THRESHOLD`` rad,
so every function is accurate to a few ulp near zero rotation instead of losing digits to
cancellation. Source: Murray, Li, Sastry (1994) ch. 2; Renda et al. (2018) and SoRoSim for the
tangent operator T and its derivative.

>>> import numpy as np
>>> xi = np.array([0.1, -0.2, 0.3, 1.0, 2.0, 3.0])
>>> bool(np.allclose(log_se3(exp_se3(xi)), xi))
True
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
from numpy.typing import NDArray

from tdacm.errors import ShapeError

Array = NDArray[np.float64]

SERIES_THRESHOLD = 1.0
"""rad: below this the closed forms lose digits to cancellation, so a series is used."""


def _coeffs(*pairs: tuple[int, int]) -> tuple[float, ...]:
    return tuple(float(Fraction(p, q)) for p, q in pairs)


def _series(c: tuple[float, ...], t2: float) -> float:
    """Evaluate sum_k c[k] t^(2k) by Horner's rule in t2 = t^2."""
    acc = 0.0
    for ck in reversed(c):
        acc = acc * t2 + ck
    return acc


# Taylor coefficients (in theta^2) of the scalar functions used below; generated with sympy.
_SINC = _coeffs(
    (1, 1), (-1, 6), (1, 120), (-1, 5040), (1, 362880), (-1, 39916800), (1, 6227020800),
    (-1, 1307674368000), (1, 355687428096000), (-1, 121645100408832000),
    (1, 51090942171709440000), (-1, 25852016738884976640000),
)
_COSC = _coeffs(
    (1, 2), (-1, 24), (1, 720), (-1, 40320), (1, 3628800), (-1, 479001600), (1, 87178291200),
    (-1, 20922789888000), (1, 6402373705728000), (-1, 2432902008176640000),
    (1, 1124000727777607680000), (-1, 620448401733239439360000),
)
_SINC3 = _coeffs(
    (1, 6), (-1, 120), (1, 5040), (-1, 362880), (1, 39916800), (-1, 6227020800),
    (1, 1307674368000), (-1, 355687428096000), (1, 121645100408832000),
    (-1, 51090942171709440000), (1, 25852016738884976640000), (-1, 15511210043330985984000000),
)
_T1 = _coeffs(
    (1, 2), (0, 1), (-1, 720), (1, 20160), (-1, 1209600), (1, 119750400), (-1, 17435658240),
    (1, 3487131648000), (-1, 914624815104000), (1, 304112751022080000),
    (-1, 124888969753067520000), (1, 62044840173323943936000),
)
_T2 = _coeffs(
    (1, 6), (0, 1), (-1, 5040), (1, 181440), (-1, 13305600), (1, 1556755200), (-1, 261534873600),
    (1, 59281238016000), (-1, 17377871486976000), (1, 6386367771463680000),
    (-1, 2872446304320552960000), (1, 1551121004333098598400000),
)
_T3 = _coeffs(
    (1, 24), (-1, 360), (1, 13440), (-1, 907200), (1, 95800320), (-1, 14529715200),
    (1, 2988969984000), (-1, 800296713216000), (1, 270322445352960000),
    (-1, 112400072777760768000), (1, 56404400157567221760000), (-1, 33607621760550469632000000),
)
_T4 = _coeffs(
    (1, 120), (-1, 2520), (1, 120960), (-1, 9979200), (1, 1245404160), (-1, 217945728000),
    (1, 50812489728000), (-1, 15205637551104000), (1, 5676771352412160000),
    (-1, 2585201673888497664000), (1, 1410110003939180544000000),
    (-1, 907405787534862680064000000),
)


def _sinc(t: float) -> float:
    """sin(t)/t."""
    return _series(_SINC, t * t) if t < SERIES_THRESHOLD else np.sin(t) / t


def _cosc(t: float) -> float:
    """(1 - cos t)/t^2."""
    return _series(_COSC, t * t) if t < SERIES_THRESHOLD else (1.0 - np.cos(t)) / (t * t)


def _sinc3(t: float) -> float:
    """(t - sin t)/t^3."""
    return _series(_SINC3, t * t) if t < SERIES_THRESHOLD else (t - np.sin(t)) / t**3


def cross(a: Array, b: Array) -> Array:
    """a x b for (3,) or (N, 3) arrays: ``np.cross``'s result, bit for bit (the same products
    and differences) at a tenth of its cost (about 25 us in NumPy 2 for two 3-vectors, which
    hot per-step code such as the sim's F/T pays at 1 kHz)."""
    if np.ndim(a) == 1 and np.ndim(b) == 1:
        a0, a1, a2 = (float(x) for x in a)
        b0, b1, b2 = (float(x) for x in b)
        return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])
    A, B = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    A0, A1, A2 = A[..., 0], A[..., 1], A[..., 2]
    B0, B1, B2 = B[..., 0], B[..., 1], B[..., 2]
    return np.stack([A1 * B2 - A2 * B1, A2 * B0 - A0 * B2, A0 * B1 - A1 * B0], axis=-1)


def skew(w: Array) -> Array:
    """so(3) hat: (3,) -> (3, 3) with skew(w) @ x == cross(w, x)."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def unskew(W: Array) -> Array:
    """so(3) vee: (3, 3) skew matrix -> (3,)."""
    return np.array([W[2, 1], W[0, 2], W[1, 0]])


def hat(xi: Array) -> Array:
    """se(3) hat: twist (6,) [w; v] -> (4, 4)."""
    X = np.zeros((4, 4))
    X[:3, :3] = skew(xi[:3])
    X[:3, 3] = xi[3:]
    return X


def vee(X: Array) -> Array:
    """se(3) vee: (4, 4) -> twist (6,) [w; v]."""
    return np.concatenate([unskew(X[:3, :3]), X[:3, 3]])


def exp_so3(w: Array) -> Array:
    """Rodrigues' formula: rotation vector (3,) rad -> R (3, 3)."""
    t = float(np.linalg.norm(w))
    W = skew(w)
    return np.eye(3) + _sinc(t) * W + _cosc(t) * (W @ W)


def log_so3(R: Array) -> Array:
    """Inverse of exp_so3 on the principal branch, |w| <= pi. R (3, 3) -> (3,) rad."""
    cos_t = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    t = float(np.arccos(cos_t))
    if t < np.pi - 1e-6:
        return unskew(R - R.T) / (2.0 * _sinc(t))
    # Near pi, sin t -> 0: take the axis from the symmetric part instead.
    S = (R + R.T) / 2.0 - cos_t * np.eye(3)
    k = int(np.argmax(np.diag(S)))
    axis = S[:, k] / np.sqrt(max(S[k, k], 1e-300))
    if np.dot(unskew(R - R.T), axis) < 0.0:
        axis = -axis
    return t * axis / np.linalg.norm(axis)


def _left_jacobian_so3(w: Array) -> Array:
    """SO(3) left Jacobian V(w) = I + (1-cos)/t^2 W + (t-sin)/t^3 W^2."""
    t = float(np.linalg.norm(w))
    W = skew(w)
    return np.eye(3) + _cosc(t) * W + _sinc3(t) * (W @ W)


def exp_se3(xi: Array) -> Array:
    """Exponential map: twist (6,) [w; v] -> g (4, 4) in SE(3)."""
    g = np.eye(4)
    g[:3, :3] = exp_so3(xi[:3])
    g[:3, 3] = _left_jacobian_so3(xi[:3]) @ xi[3:]
    return g


def log_se3(g: Array) -> Array:
    """Logarithm: g (4, 4) -> twist (6,) [w; v] with |w| <= pi."""
    w = log_so3(g[:3, :3])
    v = np.linalg.solve(_left_jacobian_so3(w), g[:3, 3])
    return np.concatenate([w, v])


def inv(g: Array) -> Array:
    """Inverse of a rigid transform (4, 4)."""
    R, p = g[:3, :3], g[:3, 3]
    gi = np.eye(4)
    gi[:3, :3] = R.T
    gi[:3, 3] = -R.T @ p
    return gi


def Ad(g: Array) -> Array:
    """Adjoint of g = (R, p), (6, 6): maps a twist in the child frame to the parent frame."""
    R, p = g[:3, :3], g[:3, 3]
    A = np.zeros((6, 6))
    A[:3, :3] = R
    A[3:, 3:] = R
    A[3:, :3] = skew(p) @ R
    return A


def Ad_inv(g: Array) -> Array:
    """Ad(g)^-1 = Ad(g^-1), without a matrix inverse."""
    R, p = g[:3, :3], g[:3, 3]
    A = np.zeros((6, 6))
    A[:3, :3] = R.T
    A[3:, 3:] = R.T
    A[3:, :3] = -R.T @ skew(p)
    return A


def coAd(g: Array) -> Array:
    """Co-adjoint Ad*_g = Ad_g^-T (6, 6): maps a wrench [m; f] in the child frame to the parent.

    Used for f_n = Q Ad*_{t_g_f} F_f (the paper's unlabelled equation after eq:error_main).
    """
    R, p = g[:3, :3], g[:3, 3]
    A = np.zeros((6, 6))
    A[:3, :3] = R
    A[3:, 3:] = R
    A[:3, 3:] = skew(p) @ R
    return A


def ad(xi: Array) -> Array:
    """Lie-algebra adjoint ad_xi (6, 6): ad_xi eta = [xi, eta] for twists [w; v]."""
    A = np.zeros((6, 6))
    W = skew(xi[:3])
    A[:3, :3] = W
    A[3:, 3:] = W
    A[3:, :3] = skew(xi[3:])
    return A


def coad(xi: Array) -> Array:
    """Co-adjoint of the Lie algebra, coad_xi = -ad_xi^T (6, 6)."""
    return -ad(xi).T


def T(xi: Array) -> Array:
    """Tangent operator T(xi) = sum_k ad_xi^k / (k+1)! (6, 6) (SoRoSim's dexp; the paper's T_{a_i}
    of eq:twist_SE3 and eq:jacobian_general).

    It maps the rate of xi to the spatial twist of exp(xi): (d/dt exp(xi^)) exp(-xi^) = (T xi_dot)^.
    The body-frame version is Ad_exp(xi)^-1 T(xi) = T(-xi).
    """
    t = float(np.linalg.norm(xi[:3]))
    a = ad(xi)
    a2 = a @ a
    t2 = t * t
    if t < SERIES_THRESHOLD:
        c1, c2, c3, c4 = (_series(c, t2) for c in (_T1, _T2, _T3, _T4))
    else:
        s, c = np.sin(t), np.cos(t)
        c1 = (4.0 - 4.0 * c - t * s) / (2.0 * t2)
        c2 = (4.0 * t - 5.0 * s + t * c) / (2.0 * t2 * t)
        c3 = (2.0 - 2.0 * c - t * s) / (2.0 * t2 * t2)
        c4 = (2.0 * t - 3.0 * s + t * c) / (2.0 * t2 * t2 * t)
    return np.eye(6) + c1 * a + c2 * a2 + c3 * (a2 @ a) + c4 * (a2 @ a2)


def _dseries(c: tuple[float, ...]) -> tuple[float, ...]:
    """Coefficients (in t^2) of c'(t)/t for c(t) = sum_k c[k] t^(2k)."""
    return tuple(2.0 * k * c[k] for k in range(1, len(c)))


_DT1, _DT2, _DT3, _DT4 = (_dseries(c) for c in (_T1, _T2, _T3, _T4))
DSERIES_THRESHOLD = 1.5
"""rad: below this c_k'(t)/t is evaluated by its series (the closed forms cancel to O(t^6))."""


def _T_coeffs(t: float) -> tuple[float, float, float, float]:
    """The scalar coefficients c1..c4 of T(xi) = I + c1 a + c2 a^2 + c3 a^3 + c4 a^4."""
    t2 = t * t
    if t < SERIES_THRESHOLD:
        return (_series(_T1, t2), _series(_T2, t2), _series(_T3, t2), _series(_T4, t2))
    s, c = np.sin(t), np.cos(t)
    return (
        (4.0 - 4.0 * c - t * s) / (2.0 * t2),
        (4.0 * t - 5.0 * s + t * c) / (2.0 * t2 * t),
        (2.0 - 2.0 * c - t * s) / (2.0 * t2 * t2),
        (2.0 * t - 3.0 * s + t * c) / (2.0 * t2 * t2 * t),
    )


def _T_dcoeffs(t: float) -> tuple[float, float, float, float]:
    """c_k'(t)/t for k = 1..4 (finite at t = 0)."""
    t2 = t * t
    if t < DSERIES_THRESHOLD:
        return (_series(_DT1, t2), _series(_DT2, t2), _series(_DT3, t2), _series(_DT4, t2))
    s, c = np.sin(t), np.cos(t)
    e13 = -t2 * c + 5.0 * t * s + 8.0 * c - 8.0
    e24 = -t2 * s - 7.0 * t * c - 8.0 * t + 15.0 * s
    return (e13 / (2.0 * t2 * t2), e24 / (2.0 * t2 * t2 * t), e13 / (2.0 * t2**3),
            e24 / (2.0 * t2**3 * t))


def T_dot(xi: Array, xi_dot: Array) -> Array:
    """Time derivative of the tangent operator, d/dt T(xi(t)) for rate xi_dot (6, 6).

    Differentiates T = I + c1 a + c2 a^2 + c3 a^3 + c4 a^4 (a = ad_xi) term by term, with
    dc_k/dt = (c_k'(t)/t) (w . w_dot), t = |w|, and c_k'(t)/t by series near zero (exact to
    machine precision at t = 0). Renda et al. (2018), eq. of the Jacobian derivative; SoRoSim.
    """
    t = float(np.linalg.norm(xi[:3]))
    c1, c2, c3, c4 = _T_coeffs(t)
    d1, d2, d3, d4 = (d * float(np.dot(xi[:3], xi_dot[:3])) for d in _T_dcoeffs(t))
    a = ad(xi)
    b = ad(xi_dot)
    a2 = a @ a
    a3 = a2 @ a
    ab = a @ b
    ba = b @ a
    da2 = ab + ba
    da3 = b @ a2 + a @ ba + a2 @ b
    da4 = da3 @ a + a3 @ b
    return d1 * a + c1 * b + d2 * a2 + c2 * da2 + d3 * a3 + c3 * da3 + d4 * (a2 @ a2) + c4 * da4


def dexp(xi: Array) -> Array:
    """Alias of T(xi), the name used by Pinocchio/SoRoSim for the tangent of exp (6, 6)."""
    return T(xi)


def check_transform(T: Array, name: str) -> Array:
    """``T`` as a float64 (4, 4) array; ShapeError naming ``name`` otherwise."""
    g = np.asarray(T, dtype=np.float64)
    if g.shape != (4, 4):
        raise ShapeError(f"{name}: expected a (4, 4) transform, got shape {g.shape}")
    return g


def yaw_of(R_w_b: Array) -> float:
    """ZYX yaw (rad) of a body rotation (3, 3) in world (z up): atan2(R[1, 0], R[0, 0])."""
    R = np.asarray(R_w_b, dtype=np.float64)
    if R.shape != (3, 3):
        raise ShapeError(f"expected a (3, 3) rotation, got shape {R.shape}")
    return float(np.arctan2(R[1, 0], R[0, 0]))
