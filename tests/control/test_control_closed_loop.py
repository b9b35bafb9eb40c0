"""Closed-loop convergence of ||e_s|| and e_f: Test 1 shortened (force step 2.5 -> 0.5 N) on
the ideal velocity plant, printed law against the projection variant, and a short run of the
compliant model (tdacm.model) through the same law."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from tdacm.control.gains import LawGains, PDPIGainModel, packaged_gains_path, parse_gains_yaml
from tdacm.experiments import scenarios as scn
from tdacm.experiments.runner import run

E_S_TOL = 0.01
"""Test 1's steady-state bound on ||e_s|| (issue 5)."""
FORCE_REL_TOL = 0.05
"""Test 1's steady-state force band, relative to the set-point."""

HAND = PDPIGainModel(K_p=4.0, K_pf=30.0, K_if=30.0)


def _short_test1(projection: bool, name: str = "pd_pi", gains: LawGains | None = None,  # type: ignore[no-untyped-def]
                 duration: float = 2.0):
    sc = replace(scn.test1("case1", duration=duration), force_switch_time=duration / 2)
    c = scn.make_controller(name, gains, projection=projection)
    return run(c, sc)


def test_projection_variant_converges_on_both_force_levels() -> None:
    tr = _short_test1(True, gains=HAND)
    before = (tr.t > 0.8) & (tr.t <= 1.0)
    after = tr.t > 1.8
    assert np.max(tr.e_s_norm[before]) < E_S_TOL and np.max(tr.e_s_norm[after]) < E_S_TOL
    assert abs(np.mean(tr.f_n[before]) - 2.5) < FORCE_REL_TOL * 2.5
    assert abs(np.mean(tr.f_n[after]) - 0.5) < FORCE_REL_TOL * 0.5


def test_printed_law_fights_over_depth_after_the_force_step() -> None:
    """Same gains, law as printed: vision pins the depth of s_d (2.5 N), so after the step to
    0.5 N the force stays far from the set-point while ||e_s|| stays small."""
    tr = _short_test1(False, gains=HAND)
    after = tr.t > 1.8
    assert np.max(tr.e_s_norm[after]) < E_S_TOL
    assert abs(np.mean(tr.f_n[after]) - 0.5) > FORCE_REL_TOL * 0.5


def test_proposed_converges_with_tuned_gains() -> None:
    g = parse_gains_yaml(packaged_gains_path("proposed", "ideal").read_text()).model()
    tr = _short_test1(True, "proposed", g, duration=3.5)
    after = tr.t > 3.2
    assert not tr.diverged
    assert np.max(tr.e_s_norm[after]) < E_S_TOL
    assert abs(np.mean(tr.f_n[after]) - 0.5) < FORCE_REL_TOL * 0.5


def test_compliant_model_runs_through_the_same_law() -> None:
    from tdacm.experiments.compliant import run_model

    sc = replace(scn.test3(), duration=0.3)
    c = scn.make_controller("pd_pi", HAND, projection=True)
    tr = run_model(c, sc)
    assert not tr.diverged
    assert np.all(np.isfinite(tr.e_s_norm))
    assert tr.e_s_norm[-1] < tr.e_s_norm[0]  # the image error decreases


def test_compliant_model_with_the_law_on_the_bending_strains() -> None:
    """What a tendon drive actuates: J_t keeps the bending columns (its pseudo-inverse damped),
    the torsion and extension rates are commanded zero."""
    from tdacm.experiments.compliant import TENDON_DAMPING, TENDON_STRAINS, run_model

    sc = replace(scn.test3(), duration=0.3)
    c = scn.make_controller("pd_pi", HAND, projection=True, damping=TENDON_DAMPING)
    tr = run_model(c, sc, strains=TENDON_STRAINS)
    assert not tr.diverged
    assert tr.e_s_norm[-1] < tr.e_s_norm[0]
