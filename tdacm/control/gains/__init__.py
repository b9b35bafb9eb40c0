"""Controllers from typed gains: :func:`make_controller` builds a law from its gains model
(:mod:`tdacm.control.gains.models`), and :data:`FULL_GAINS` holds the hand-set gains of the
full dynamics.

What the controller service needs to build its law lives here, in the pure core, and not in
:mod:`tdacm.experiments` (which re-exports it): production code imports nothing from the
experiments (the import contracts in pyproject.toml). Each gain's default is its law's
dataclass default (:mod:`tdacm.control.laws`), read through the model; the tuned gains are the
``<law>_<plant>.yaml`` files beside this module. Gains (s, N, m, as each law's docstring gives
them) in the laws' own units.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from tdacm.control.compliant import CompliantParams
from tdacm.control.delay import DelayCompensated
from tdacm.control.gains.models import (
    GAIN_MODELS,
    CISMCGainModel,
    GainOverrides,
    GainsFile,
    LawGains,
    PDPIGainModel,
    ProposedGains,
    Provenance,
    dump_gains_yaml,
    gains_model,
    law_gains,
    packaged_gains_path,
    parse_gains_yaml,
)
from tdacm.control.laws import CFTSMC, CISMC, PDPI, HybridController, HybridParams
from tdacm.control.linalg import DampingParams
from tdacm.errors import ConfigError

__all__ = ["CONTROLLERS", "FULL_GAINS", "GAIN_MODELS", "CISMCGainModel", "GainOverrides",
           "GainsFile", "LawGains", "PDPIGainModel", "ProposedGains", "Provenance",
           "dump_gains_yaml", "gains_model", "law_gains", "make_controller",
           "packaged_gains_path", "parse_gains_yaml"]

CONTROLLERS = tuple(GAIN_MODELS)
"""Names in the order of the paper's table."""

_LAWS: dict[str, Any] = {"pd_pi": PDPI, "cismc": CISMC, "proposed": CFTSMC}


def make_controller(
    name: str, gains: LawGains | Mapping[str, float] | None = None, *, projection: bool = False,
    k_e_hat: float = 1e4, n_lines_max: int = 3, adaptation_sign: str = "lyapunov",
    Q: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 1.0), closing_speed_max: float = 0.0,
    delay_compensation_s: float = 0.0, contact_threshold_N: float = 0.1,
    damping: DampingParams | None = None, compliant: CompliantParams | None = None,
) -> HybridController:
    """A controller from its gains (:func:`tdacm.control.gains.models.law_gains`: the law's
    model, or a flat mapping over its defaults; None: the defaults); ``compliant``: the
    composition for the compliant plant
    (:mod:`tdacm.control.compliant`; None: the law as printed); ``delay_compensation_s`` > 0
    wraps it in the force channel's loop-delay compensation
    (:class:`tdacm.control.delay.DelayCompensated`), which predicts only while f_n is above
    ``contact_threshold_N``; ``damping``: the damped pseudo-inverses of L and J_t
    (default :class:`tdacm.control.linalg.DampingParams`)."""
    if delay_compensation_s < 0.0:
        raise ConfigError(f"delay_compensation_s must be >= 0 s, got {delay_compensation_s}")
    g = law_gains(name, gains)
    hp = HybridParams(k_e_hat=k_e_hat, vision_projection=projection, n_lines_max=n_lines_max,
                      Q=tuple(float(x) for x in Q), closing_speed_max=closing_speed_max,
                      damping=DampingParams() if damping is None else damping,
                      compliant=compliant,
                      contact_threshold=contact_threshold_N if compliant is not None else 0.0)
    law: HybridController = _LAWS[name](hp, g.build(adaptation_sign))
    if delay_compensation_s == 0.0:
        return law
    return DelayCompensated(law, delay_compensation_s, contact_threshold_N)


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
