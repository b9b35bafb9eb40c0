"""Error shapers of the CFTSMC: sig, Theta and sat (paper eq:theta_FNFTSM, eq:sat_s, eq:sat_f).

All functions are pure, elementwise or norm-based, and defined at ``e = 0`` by continuity
(every term vanishes there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tdacm.errors import ConfigError

Array = NDArray[np.float64]


def sig(e: ArrayLike, kappa: float) -> Array:
    """Generalised sign sig(e)^kappa = |e|^kappa sign(e), elementwise (the paper's notation; the
    sig^J term of eq:theta_FNFTSM)."""
    x = np.asarray(e, dtype=float)
    return np.sign(x) * np.abs(x) ** kappa


@dataclass(frozen=True)
class ThetaParams:
    """Constraint parameters and gains of the shaper Theta (eq:theta_FNFTSM).

    ``M > 1``, ``N in (0, 1)``, ``J > 0``, ``Q > 0`` (named ``Qexp`` here, since ``Q`` is the
    direction matrix of the force model), ``C1, C2 > 0``.
    """

    C1: float = 1.0
    C2: float = 1.0
    M: float = 1.5
    N: float = 0.5
    J: float = 1.0
    Qexp: float = 1.0

    def __post_init__(self) -> None:
        if not self.M > 1.0:
            raise ConfigError(f"Theta needs M > 1, got {self.M}")
        if not 0.0 < self.N < 1.0:
            raise ConfigError(f"Theta needs N in (0, 1), got {self.N}")
        if not (self.J > 0.0 and self.Qexp > 0.0):
            raise ConfigError(f"Theta needs J > 0 and Q > 0, got J={self.J}, Q={self.Qexp}")
        if not (self.C1 > 0.0 and self.C2 > 0.0):
            raise ConfigError(f"Theta needs C1, C2 > 0, got C1={self.C1}, C2={self.C2}")

    @cached_property
    def _log_terms(self) -> tuple[float, float, float, float, float]:
        """(Q J, log C1, (M - 1)/(Q J), log C2, (N - 1)/(Q J)): :func:`Theta`'s constants,
        computed as it computes them."""
        qj = self.Qexp * self.J
        return (qj, np.log(self.C1), (self.M - 1.0) / qj, np.log(self.C2), (self.N - 1.0) / qj)


def Theta(e: ArrayLike, p: ThetaParams) -> Array:
    """Fast non-singular fixed-time shaper (eq:theta_FNFTSM), e: (n,) or scalar -> same shape.

    Theta(e) = (C1 ||e||^((M-1)/(QJ)) + C2 ||e||^((N-1)/(QJ)))^(QJ) e + sig^J(e).
    The bracket is evaluated in the log domain, so tiny ``||e||`` (where the N-term is huge) stays
    finite; at ``e = 0`` the result is 0 by continuity, since N > 0.
    """
    x = np.asarray(e, dtype=float)
    r = float(np.linalg.norm(x))
    out = sig(x, p.J)
    if r == 0.0:
        return out
    qj = p.Qexp * p.J
    log_r = np.log(r)
    log_bracket = np.logaddexp(
        np.log(p.C1) + (p.M - 1.0) / qj * log_r, np.log(p.C2) + (p.N - 1.0) / qj * log_r
    )
    return out + np.exp(qj * log_bracket) * x


def Theta_scalar(e: float, p: ThetaParams) -> float:
    """:func:`Theta` of a scalar ``e`` (eq:theta_FNFTSM), the same arithmetic without the array
    handling (the force channel's e_f at every wrench): ``float(Theta(e, p))`` bit for bit."""
    x = float(e)
    r = math.sqrt(x * x)  # np.linalg.norm of one element: sqrt(x . x)
    # sig(x, J) = np.sign(x) |x|^J: np.sign is 0 at +-0 and nan at nan; C pow() as numpy's
    sgn = 1.0 if x > 0.0 else (-1.0 if x < 0.0 else (0.0 if x == 0.0 else math.nan))
    try:
        out = sgn * abs(x) ** p.J
    except OverflowError:  # numpy gives inf (with a warning) where Python raises
        out = float(sig(x, p.J))
    if r == 0.0:
        return out
    qj, log_C1, a1, log_C2, a2 = p._log_terms
    log_r = np.log(r)
    log_bracket = np.logaddexp(log_C1 + a1 * log_r, log_C2 + a2 * log_r)
    return float(out + np.exp(qj * log_bracket) * x)


def sat_scalar(e: float, delta: float) -> float:
    """:func:`sat` of a scalar ``e`` (eq:sat_f): ``float(sat(e, delta))`` bit for bit (clip = min/max)."""
    if not delta > 0.0:
        raise ConfigError(f"sat needs delta > 0, got {delta}")
    return min(max(float(e) / delta, -1.0), 1.0)


def sat(e: ArrayLike, delta: float) -> Array:
    """Boundary-layer saturation sat(e/delta), elementwise (eq:sat_s, eq:sat_f).

    sign(e_i) where |e_i| >= delta, e_i/delta inside the layer.
    """
    if not delta > 0.0:
        raise ConfigError(f"sat needs delta > 0, got {delta}")
    return np.clip(np.asarray(e, dtype=float) / delta, -1.0, 1.0)
