"""Inverses and the decoupling vector of the hybrid law (assum:invertibility, assum:decoupler).

- :func:`damped_pinv`: Moore-Penrose inverse that switches to a damped least-squares inverse
  (Nakamura and Hanafusa 1986; Maciejewski and Klein 1988) when the smallest singular value falls
  below ``sigma_min``, and reports when it did.
- :func:`dls`: damped least squares with a constant damping (the tendon service's estimate).
- :func:`lambda_1`: the minimum-norm vector with Q L^+ L lambda_1 = 1 (assum:decoupler).
- :func:`force_projector`: (I - L lambda_1 Q L^+), which removes the part of a feature-space
  command that moves the contact point along the force direction (the projection variant).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tdacm.errors import ConfigError, NumericalError, ShapeError

Array = NDArray[np.float64]

Q_NORMAL = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
"""Direction matrix Q (1, 6) of eq:force_rate: the linear z component of a [w; v] twist."""


@dataclass(frozen=True)
class PinvReport:
    """What :func:`damped_pinv` did: singular values, whether damping applied, and mu (same unit
    as the singular values)."""

    sigma_min: float
    sigma_max: float
    damped: bool
    mu: float

    @property
    def condition(self) -> float:
        return float("inf") if self.sigma_min == 0.0 else self.sigma_max / self.sigma_min


@dataclass(frozen=True)
class DampingParams:
    """Damped pseudo-inverse settings: damping starts below ``sigma_min`` and reaches ``mu_max``
    at a singular value of 0."""

    sigma_min: float = 1e-3
    mu_max: float = 1e-2

    def __post_init__(self) -> None:
        if not (self.sigma_min > 0.0 and self.mu_max >= 0.0):
            raise ConfigError(f"need sigma_min > 0 and mu_max >= 0, got {self}")


def _svd_gufunc() -> Any:
    """numpy's thin-SVD gufunc (what ``np.linalg.svd(a, full_matrices=False)`` calls on a real
    matrix), or None where this numpy lays its private module out otherwise."""
    try:
        from numpy.linalg import _umath_linalg  # numpy >= 2: the private C module
    except ImportError:  # pragma: no cover - other numpy layouts take np.linalg.svd
        return None
    return getattr(_umath_linalg, "svd_s", None)


_SVD_S = _svd_gufunc()


def _raise_nonconvergence(err: str, flag: int) -> None:
    raise np.linalg.LinAlgError("SVD did not converge")


def svd_thin(A: Array) -> tuple[Array, Array, Array]:
    """``np.linalg.svd(A, full_matrices=False)`` for a real float64 (m, n) matrix: the same
    LAPACK call (numpy's own gufunc, so bit for bit the same U, s, Vt), without the wrapper's
    type dispatch (several us per call at the force loop's rate). Non-convergence raises
    ``LinAlgError`` as numpy does."""
    if _SVD_S is None:  # pragma: no cover
        U, s, Vt = np.linalg.svd(A, full_matrices=False)
        return U, s, Vt
    with np.errstate(call=_raise_nonconvergence, invalid="call", over="ignore",
                     divide="ignore", under="ignore"):
        U, s, Vt = _SVD_S(A, signature="d->ddd")
    return U, s, Vt


def pinv(A: Array) -> Array:
    """``np.linalg.pinv(A)`` (default rcond 1e-15) of a real float64 (m, n) matrix, its own
    arithmetic in its order (tests/control/test_control_kernels.py compares them bit for bit)
    without the wrapper's dispatch."""
    if 0 in A.shape:
        return np.linalg.pinv(A)
    U, s, Vt = svd_thin(np.array(A, dtype=np.float64))  # pinv conjugates: a copy
    large = s > 1e-15 * np.amax(s, axis=-1, keepdims=True)
    s = np.divide(1, s, where=large, out=s)
    s[~large] = 0
    return np.matmul(np.transpose(Vt), np.multiply(s[..., np.newaxis], np.transpose(U)))


def damped_pinv(A: Array, p: DampingParams = DampingParams()) -> tuple[Array, PinvReport]:
    """A^+ (n, m) for A (m, n), damped near singularity; returns (inverse, report).

    With singular values s_i: 1/s_i when s_min >= sigma_min, else s_i / (s_i^2 + mu^2) with
    mu^2 = (1 - (s_min/sigma_min)^2) mu_max^2 (a continuous switch).

    Rows of A that are identically zero are no task and are left out (their columns of the
    inverse are zero, which is what the Moore-Penrose inverse gives them too): the virtual
    camera's J_t (``tdacm.lines.virtual_camera_jacobian``) has no roll or pitch rows by
    construction, and those structural zeros are not a singularity to damp. A matrix of zeros
    is inverted as before (zeros, reported damped at sigma_min 0).
    """
    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or 0 in A.shape:
        raise ShapeError(f"expected a non-empty matrix, got shape {A.shape}")
    if not np.all(np.isfinite(A)):
        raise NumericalError("damped_pinv got a matrix with non-finite entries")
    task = np.any(A != 0.0, axis=1)
    if task.any() and not task.all():
        inv_r, rep = _damped_pinv(A[task], p)
        inv = np.zeros((A.shape[1], A.shape[0]))
        inv[:, task] = inv_r
        return inv, rep
    return _damped_pinv(A, p)


def _damped_pinv(A: Array, p: DampingParams) -> tuple[Array, PinvReport]:
    """:func:`damped_pinv` of a checked A with no zero row (or all of them zero)."""
    U, s, Vt = svd_thin(A)
    s_min, s_max = float(s[-1]), float(s[0])
    if s_min >= p.sigma_min:
        inv_s = 1.0 / s
        mu = 0.0
        damped = False
    else:
        mu2 = (1.0 - (s_min / p.sigma_min) ** 2) * p.mu_max**2
        mu = float(np.sqrt(mu2))
        with np.errstate(divide="ignore", invalid="ignore"):
            inv_s = np.where(s**2 + mu2 > 0.0, s / (s**2 + mu2), 0.0)
        damped = True
    return (Vt.T * inv_s) @ U.T, PinvReport(s_min, s_max, damped, mu)


DLS_DAMPING = 1e-6
"""Damping of :func:`dls` (in the unit of J J^T: m^2 for the tendon map)."""


def dls(J: np.ndarray, y: np.ndarray, damping: float = DLS_DAMPING) -> np.ndarray:
    """Damped least squares ``J^T (J J^T + damping I)^-1 y`` (min-norm when J is wide).

    A constant (Tikhonov) damping, with no SVD: the tendon service's estimate of q from the
    pulls, every tick. Not :func:`damped_pinv`, whose damping switches on only below
    ``sigma_min`` and which reports; the two differ by design, not by accident."""
    return J.T @ np.linalg.solve(J @ J.T + damping * np.eye(J.shape[0]), y)


def lambda_1(L: Array, L_pinv: Array, Q: Array = Q_NORMAL) -> Array:
    """Minimum-norm decoupling vector (6,) with Q L^+ L lambda_1 = 1 (assum:decoupler).

    lambda_1 = (Q L^+ L)^T / ||Q L^+ L||^2. With 2N >= 6 and L full column rank, L^+ L = I and
    lambda_1 = Q^T.
    """
    r = np.asarray(Q, dtype=float) @ L_pinv @ L
    n2 = float(r @ r)
    if n2 < 1e-12:
        raise NumericalError(
            f"no decoupling vector: Q L^+ L is {n2 ** 0.5:.3g} in norm (the features do not see"
            " motion along the force direction)"
        )
    return r / n2


def force_projector(L: Array, L_pinv: Array, lam1: Array, Q: Array = Q_NORMAL) -> Array:
    """P = I - L lambda_1 Q L^+ (2N, 2N): Q L^+ P = 0, so P u moves nothing along Q.

    It is idempotent because Q L^+ L lambda_1 = 1.
    """
    n = L.shape[0]
    return np.eye(n) - np.outer(L @ lam1, np.asarray(Q, dtype=float) @ L_pinv)
