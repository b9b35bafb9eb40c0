"""Adaptive laws of the RBF-network estimates W_hat_s, W_hat_f (eq:adaptation_laws).

Sign, derived from the Lyapunov function eq:V_def with the paper's e = s_d - s:
the control law enters -Delta_hat, so e_dot_s contains (Delta_hat_s - Delta_s) = -W_tilde_s^T phi_s
- eps_s, and the force error, through s_dot in eq:StiffnessModel2, contains
-k_e Q L^+ (W_tilde_s^T phi_s) - W_tilde_f^T phi_f. The W_tilde terms of V_dot cancel only with

    W_hat_s_dot = -Gamma_s phi_s (lambda_s e_s + k_e_hat e_f (Q L^+)^T)^T      (n_phi, 2N)
    W_hat_f_dot = -Gamma_f phi_f e_f                                          (n_phi,)

i.e. the opposite sign to the printed eq:adaptation_laws (``sign="lyapunov"``, the default).
``sign="printed"`` keeps the printed sign for comparison. The printed W_f law also carries a
``lambda_s e_s phi_f^T`` term; e_s does not contain W_tilde_f (Delta_f does not enter the image
dynamics), so the Lyapunov derivation gives no such term and it is not implemented.
Integration is explicit Euler at the controller step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from tdacm.errors import ConfigError

Array = NDArray[np.float64]

AdaptationSign = Literal["lyapunov", "printed"]


@dataclass(frozen=True)
class AdaptiveParams:
    """Gains of eq:adaptation_laws: Gamma_s, Gamma_f (scalars times identity), lambda_s > 0.

    ``cross_coupling`` keeps the k_e_hat e_f (Q L^+)^T term of the W_s law; ``leakage`` >= 0 is an
    optional sigma-modification (-leakage * Gamma * W_hat), 0 as in the paper.
    """

    Gamma_s: float = 0.0
    Gamma_f: float = 0.0
    lambda_s: float = 1.0
    sign: AdaptationSign = "lyapunov"
    cross_coupling: bool = True
    leakage: float = 0.0

    def __post_init__(self) -> None:
        if self.Gamma_s < 0.0 or self.Gamma_f < 0.0 or self.lambda_s <= 0.0:
            raise ConfigError(f"need Gamma_s, Gamma_f >= 0 and lambda_s > 0, got {self}")
        if self.sign not in ("lyapunov", "printed"):
            raise ConfigError(f"sign must be 'lyapunov' or 'printed', got {self.sign!r}")
        if self.leakage < 0.0:
            raise ConfigError(f"leakage must be >= 0, got {self.leakage}")

    @property
    def s(self) -> float:
        """The sign factor: -1 for the Lyapunov-derived law, +1 for the printed one."""
        return -1.0 if self.sign == "lyapunov" else 1.0


def W_hat_s_dot(
    W_hat_s: Array, phi_s: Array, e_s: Array, e_f: float, QL_pinv: Array, k_e_hat: float,
    p: AdaptiveParams,
) -> Array:
    """Rate of W_hat_s (n_phi, 2N) (eq:adaptation_laws, first line; sign in the module doc).

    phi_s (n_phi,), e_s (2N,), e_f N, QL_pinv = Q L^+ (2N,), k_e_hat N/m.
    """
    drive = p.lambda_s * e_s
    if p.cross_coupling:
        drive = drive + k_e_hat * e_f * QL_pinv
    # np.outer(phi_s, drive), its arithmetic without the dispatch
    outer = np.multiply(np.asarray(phi_s).ravel()[:, np.newaxis],
                        np.asarray(drive).ravel()[np.newaxis, :])
    return p.Gamma_s * (p.s * outer - p.leakage * W_hat_s)


def W_hat_f_dot(W_hat_f: Array, phi_f: Array, e_f: float, p: AdaptiveParams) -> Array:
    """Rate of W_hat_f (n_phi,) (eq:adaptation_laws, second line; sign in the module doc)."""
    return p.Gamma_f * (p.s * phi_f * e_f - p.leakage * W_hat_f)
