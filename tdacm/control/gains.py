"""Controllers from flat gain dictionaries: the hand-set, tuned-start and full-dynamics gains of
the three laws and :func:`make_controller`, which builds a law from them.

What the controller service needs to build its law lives here, in the pure core, and not in
:mod:`tdacm.experiments` (which re-exports it): production code imports nothing from the
experiments (the import contracts in pyproject.toml). The gains are flat ``"C1_s"``-keyed
dictionaries; gains (s, N, m, as each law's docstring gives them) in the laws' own units.
"""

from __future__ import annotations

from typing import Any

from tdacm.control.adaptive import AdaptiveParams
from tdacm.control.compliant import CompliantParams
from tdacm.control.delay import DelayCompensated
from tdacm.control.laws import (
    CFTSMC,
    CISMC,
    PDPI,
    CFTSMCGains,
    CISMCGains,
    HybridController,
    HybridParams,
    PDPIGains,
)
from tdacm.control.linalg import DampingParams
from tdacm.control.shaping import ThetaParams
from tdacm.errors import ConfigError

CONTROLLERS = ("pd_pi", "cismc", "proposed")
"""Names in the order of the paper's table."""

DEFAULT_GAINS: dict[str, dict[str, float]] = {
    "proposed": {"C1_s": 1.0, "C2_s": 0.5, "k_s": 0.02, "C1_f": 1.0, "C2_f": 2.0, "k_f": 2e-5,
                 "Gamma_s": 1e-3, "Gamma_f": 2.0},
    "pd_pi": {"K_p": 1.0, "K_d": 0.0, "K_pf": 5.0, "K_if": 5.0},
    "cismc": {"k_i": 0.5, "k_sigma": 1.0, "eta": 0.01, "k_if": 2.0, "k_sigmaf": 5.0, "eta_f": 0.5},
}
"""Hand-set starting gains (the first candidate of every tuning run)."""

FIXED_PROPOSED = {"M_s": 1.5, "N_s": 0.6, "M_f": 1.2, "N_f": 0.7, "J": 1.0, "Qexp": 1.0,
                  "delta_s": 0.01, "delta_f": 0.2, "lambda_s": 1.0}
"""Exponents and boundary layers of the proposed law held fixed during tuning."""


def make_controller(
    name: str, gains: dict[str, float] | None = None, *, projection: bool = False,
    k_e_hat: float = 1e4, n_lines_max: int = 3, adaptation_sign: str = "lyapunov",
    Q: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 1.0), closing_speed_max: float = 0.0,
    delay_compensation_s: float = 0.0, contact_threshold_N: float = 0.1,
    damping: DampingParams | None = None, compliant: CompliantParams | None = None,
) -> HybridController:
    """A controller from a flat gain dictionary (keys of DEFAULT_GAINS[name]; missing keys take
    the defaults); ``compliant``: the composition for the compliant plant
    (:mod:`tdacm.control.compliant`; None: the law as printed); ``delay_compensation_s`` > 0
    wraps it in the force channel's loop-delay compensation
    (:class:`tdacm.control.delay.DelayCompensated`), which predicts only while f_n is above
    ``contact_threshold_N``; ``damping``: the damped pseudo-inverses of L and J_t
    (default :class:`tdacm.control.linalg.DampingParams`)."""
    if delay_compensation_s < 0.0:
        raise ConfigError(f"delay_compensation_s must be >= 0 s, got {delay_compensation_s}")
    law = _make_law(name, gains, projection=projection, k_e_hat=k_e_hat,
                    n_lines_max=n_lines_max, adaptation_sign=adaptation_sign, Q=Q,
                    closing_speed_max=closing_speed_max, damping=damping, compliant=compliant,
                    contact_threshold=contact_threshold_N if compliant is not None else 0.0)
    if delay_compensation_s == 0.0:
        return law
    return DelayCompensated(law, delay_compensation_s, contact_threshold_N)


def _make_law(
    name: str, gains: dict[str, float] | None, *, projection: bool, k_e_hat: float,
    n_lines_max: int, adaptation_sign: str, Q: tuple[float, ...], closing_speed_max: float,
    damping: DampingParams | None = None, compliant: CompliantParams | None = None,
    contact_threshold: float = 0.0,
) -> HybridController:
    if name not in DEFAULT_GAINS:
        raise ConfigError(f"controller must be one of {list(DEFAULT_GAINS)}, got {name!r}")
    g: dict[str, Any] = {**DEFAULT_GAINS[name], **(gains or {})}
    unknown = set(g) - set(DEFAULT_GAINS[name])
    if unknown:
        raise ConfigError(f"unknown gains for {name}: {sorted(unknown)}")
    hp = HybridParams(k_e_hat=k_e_hat, vision_projection=projection, n_lines_max=n_lines_max,
                      Q=tuple(float(x) for x in Q), closing_speed_max=closing_speed_max,
                      damping=DampingParams() if damping is None else damping,
                      compliant=compliant, contact_threshold=contact_threshold)
    if name == "pd_pi":
        return PDPI(hp, PDPIGains(**g))
    if name == "cismc":
        return CISMC(hp, CISMCGains(**g))
    f = FIXED_PROPOSED
    return CFTSMC(hp, CFTSMCGains(
        theta_s=ThetaParams(C1=g["C1_s"], C2=g["C2_s"], M=f["M_s"], N=f["N_s"], J=f["J"],
                            Qexp=f["Qexp"]),
        theta_f=ThetaParams(C1=g["C1_f"], C2=g["C2_f"], M=f["M_f"], N=f["N_f"], J=f["J"],
                            Qexp=f["Qexp"]),
        k_s=g["k_s"], delta_s=f["delta_s"], k_f=g["k_f"], delta_f=f["delta_f"],
        adaptive=AdaptiveParams(Gamma_s=g["Gamma_s"], Gamma_f=g["Gamma_f"],
                                lambda_s=f["lambda_s"], sign=adaptation_sign),  # type: ignore[arg-type]
    ))


FULL_GAINS: dict[str, dict[str, Any]] = {
    "pd_pi": {"k_e_hat": 10.0, "gains": {"K_p": 1.0, "K_d": 0.0, "K_pf": 0.3, "K_if": 2.8}},
    "proposed": {"k_e_hat": 40.0, "gains": {"C1_s": 0.5162980107777554,
                                            "C2_s": 0.1468199402882138,
                                            "k_s": 0.02335004289069805, "Gamma_s": 1e-6,
                                            "C1_f": 0.3, "C2_f": 0.05, "k_f": 0.0,
                                            "Gamma_f": 8.0}},
    "cismc": {"k_e_hat": 600.0, "gains": {"k_i": 0.1, "k_sigma": 1.5, "eta": 0.01, "k_if": 7.5,
                                          "k_sigmaf": 16.0, "eta_f": 0.4}},
}
"""Hand-set gains for the full dynamics (docs/full_dynamics.md, 2026-12-22), one force loop in
each law's coordinates. In contact the UAV cannot move: its velocity PI (k_v 3 1/s, k_i 1
1/s^2) turns a set-point v into a push f = m_est (k_v + k_i/s) v, m_est = 2.36 kg. With a PI
force channel v = (P e_f + I int e_f) / k_e_hat the slow closed-loop pole sits near the UAV's
zero at -k_i/k_v; P/k_e_hat ~ 0.03 m/s/N keeps the direct push m_est k_v P/k_e_hat near 0.2
(more chatters), and I/k_e_hat ~ 0.28 m/s^2/N puts the pair at -0.42 and -1.7 1/s (f_n within
5 % after about 3 s). The proposed law's shaper Theta carries a unit proportional term (J = 1),
hence k_e_hat 40 N/m; CISMC's I = k_if (k_sigmaf + eta_f/phi_f) is at most P^2/4, hence 600.
Vision gains: PD/PI K_p 1, the proposed law's tuned ones, CISMC k_i 0.1, k_sigma 1.5 (its
defaults k_i 0.5, k_sigma 1 settled ||e_s|| to 0.024 only, in the last 2 s before 17 s)."""
