"""Controllers from typed gains: :func:`make_controller` builds a law from its gains model
(:mod:`tdacm.control.gains.models`), and :func:`full_gains` loads the full dynamics' gains.

What the controller service needs to build its law lives here, in the pure core, and not in
:mod:`tdacm.experiments` (which re-exports it): production code imports nothing from the
experiments (the import contracts in pyproject.toml). Each gain's default is its law's
dataclass default (:mod:`tdacm.control.laws`), read through the model; the tuned and hand-set
gains are data, the ``<law>_<plant>.yaml`` files beside this module (``ideal``: tuned by
``tdacm experiment tune --install``; ``full``: hand-set, with their ``k_e_hat``). Gains (s, N,
m, as each law's docstring gives them) in the laws' own units.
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
    HandSetProvenance,
    LawGains,
    PDPIGainModel,
    ProposedGains,
    Provenance,
    dump_gains_yaml,
    gains_model,
    law_gains,
    packaged_gains,
    packaged_gains_path,
    parse_gains_yaml,
)
from tdacm.control.laws import CFTSMC, CISMC, PDPI, HybridController, HybridParams
from tdacm.control.linalg import DampingParams
from tdacm.errors import ConfigError

__all__ = ["CONTROLLERS", "GAIN_MODELS", "CISMCGainModel", "GainOverrides", "GainsFile",
           "HandSetProvenance", "LawGains", "PDPIGainModel", "ProposedGains", "Provenance",
           "dump_gains_yaml", "full_gains", "gains_model", "law_gains", "make_controller",
           "packaged_gains", "packaged_gains_path", "parse_gains_yaml"]

CONTROLLERS = tuple(GAIN_MODELS)
"""Names in the order of the paper's table."""

_LAWS: dict[str, Any] = {"pd_pi": PDPI, "cismc": CISMC, "proposed": CFTSMC}


def make_controller(
    name: str, gains: LawGains | Mapping[str, float] | None = None, *, projection: bool = False,
    k_e_hat: float = HybridParams.k_e_hat, n_lines_max: int = 3,
    adaptation_sign: str = "lyapunov", Q: tuple[float, ...] = HybridParams.Q,
    closing_speed_max: float = HybridParams.closing_speed_max,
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
    (default :class:`tdacm.control.linalg.DampingParams`). ``k_e_hat`` (N/m), ``Q`` and
    ``closing_speed_max`` default to :class:`~tdacm.control.laws.HybridParams`' own."""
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


def full_gains(law: str) -> GainsFile:
    """The full dynamics' gains of ``law`` and their ``k_e_hat``: the shipped
    ``<law>_full.yaml`` (hand-set, docs/full_dynamics.md, unless a tuned file was installed
    over it; its provenance says which)."""
    return packaged_gains(law, "full")
