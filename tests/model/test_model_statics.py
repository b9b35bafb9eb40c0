"""Statics against closed forms and an independent Cosserat BVP (tests/model/cosserat_ref.py)."""

from __future__ import annotations

import importlib.util
import logging
import math
from pathlib import Path

import numpy as np
import pytest

from tdacm.model.params import SimParams
from tdacm.model.statics import solve_statics
from tdacm.model.system import CoupledSystem

log = logging.getLogger(__name__)
CURV_TOL = 1e-10
"""relative tolerance of the analytic constant curvature."""
LOADS_N = (0.1, 0.5, 2.5)
CONSTANT_ERR_RANGE = (0.15, 0.35)
"""one constant-strain section is off by ~25% under a tip force (Galerkin limit; FACTS)."""
VARIABLE_ERR_MAX = 0.01


def _ref_module():
    path = Path(__file__).with_name("cosserat_ref.py")
    spec = importlib.util.spec_from_file_location("cosserat_ref_model_tests", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _fixed(basis: str, **arm: object) -> CoupledSystem:
    p = SimParams.preset("seed").with_basis(basis)
    if arm:
        p = p.updated(arm={**p.arm.model_dump(), **arm})
    return CoupledSystem(p, fixed_base=True)


@pytest.mark.parametrize("basis", ["constant", "quadratic", "sections2"])
@pytest.mark.parametrize("axis", [1, 2])
def test_pure_tip_moment_gives_constant_curvature(basis, axis):
    S = _fixed(basis)
    EI = S.params.arm.EI
    Mz = 0.01  # N m, a large bend: kappa L = 0.1
    W = np.zeros(6)
    W[axis] = Mz
    r = solve_statics(S, W_tip=W, wrench_frame="tip", gravity=False, contact=False)
    kappa = np.zeros(6)
    for i, lab in enumerate(S.labels):
        if lab.endswith("p0]"):
            kappa[["torsion", "bend_y", "bend_z", "extension", "shear_y", "shear_z"].index(
                lab.split("[")[0])] = r.q[i]
        else:
            assert abs(r.q[i]) < 1e-12 * Mz / EI  # higher powers vanish
    assert abs(kappa[axis] - Mz / EI) < CURV_TOL * Mz / EI
    assert np.abs(np.delete(kappa, axis)).max() < 1e-12


def test_pure_torsion_moment():
    S = _fixed("constant")
    GJ = S.params.arm.shear_modulus * 2 * S.params.arm.I
    r = solve_statics(S, W_tip=(0.002, 0, 0, 0, 0, 0), wrench_frame="tip", gravity=False,
                      contact=False)
    assert abs(r.q[S.labels.index("torsion[s0,p0]")] - 0.002 / GJ) < CURV_TOL * 0.002 / GJ


@pytest.mark.parametrize("tendon, axis, sign", [(0, 2, 1.0), (1, 1, -1.0), (2, 2, -1.0),
                                                (3, 1, 1.0)])
def test_tendon_bends_toward_its_side_with_T_d_over_EI(tendon, axis, sign):
    S = _fixed("constant")
    a = S.params.arm
    T = 0.5
    ten = np.zeros(4)
    ten[tendon] = T
    r = solve_statics(S, tensions=ten, gravity=False, contact=False)
    lab = ["torsion", "bend_y", "bend_z"][axis] + "[s0,p0]"
    kappa = r.q[S.labels.index(lab)]
    assert abs(kappa - sign * T * a.tendon_radius / a.EI) < CURV_TOL * T * a.tendon_radius / a.EI
    # the tip moves toward the tendon's side of the cross-section
    side = np.array([0.0, math.cos(a.tendon_angles[tendon]), math.sin(a.tendon_angles[tendon])])
    assert float(side @ r.T_base_tip[:3, 3]) > 0.01
    # compression of the backbone by the tension: EA eps = -T
    eps = r.q[S.labels.index("extension[s0,p0]")]
    assert abs(eps + T / (a.young * a.area)) < 1e-9 * T / (a.young * a.area)


def test_negative_tension_is_slack():
    S = _fixed("constant")
    r = solve_statics(S, tensions=(-1.0, 0, 0, 0), gravity=False, contact=False)
    assert np.abs(r.q).max() == 0.0


@pytest.fixture(scope="module")
def cosserat_tips():
    a = SimParams.preset("seed").arm
    ref = _ref_module()
    return ref.cantilever_tip(a.length, a.EI, a.shear_modulus * 2 * a.I, a.young * a.area,
                              [np.array([0.0, 0.0, -F]) for F in LOADS_N])


@pytest.mark.parametrize("basis", ["constant", "sections3", "linear", "quadratic"])
def test_tip_force_vs_cosserat_bvp(basis, cosserat_tips):
    S = _fixed(basis)
    L = S.params.arm.length
    errs = []
    for F, tip_ref in zip(LOADS_N, cosserat_tips, strict=True):
        r = solve_statics(S, W_tip=(0, 0, 0, 0, 0, -F), gravity=False, contact=False)
        defl = np.linalg.norm(tip_ref - np.array([L, 0, 0]))
        errs.append(float(np.linalg.norm(r.T_base_tip[:3, 3] - tip_ref) / defl))
    log.info("basis %s: tip error / deflection at %s N = %s", basis, LOADS_N, errs)
    print(f"\n[model accuracy] basis={basis} loads={LOADS_N} rel_tip_err={errs}")
    if basis == "constant":
        assert CONSTANT_ERR_RANGE[0] < errs[0] < CONSTANT_ERR_RANGE[1]
    if basis == "quadratic":
        assert max(errs) < VARIABLE_ERR_MAX
    # refining never makes it worse than one constant section
    assert errs[0] <= 0.3


def test_static_push_on_wall_is_series_spring():
    """Straight rod pushed axially into the wall by delta: f = k_e p and p + f L/EA = delta."""
    p = SimParams.preset("seed")
    S = CoupledSystem(p, fixed_base=True)
    a, k_e = p.arm, p.wall.k_e
    delta = 2e-5  # m, f ~ 0.2 N below the buckling load
    T_w_base = np.eye(4)
    T_w_base[:3, :3] = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])  # arm along +y
    T_w_base[1, 3] = -a.length + delta
    r = solve_statics(S, T_w_base=T_w_base, gravity=False, contact=True)
    f_ref = delta / (1 / k_e + a.length / (a.young * a.area))
    assert abs(r.f_n - k_e * r.p) < 1e-12 * f_ref
    assert abs(r.f_n - f_ref) < 1e-9 * f_ref
