"""The capability envelope (tdacm.model.envelope) against independent computations: the
small-angle energy model of docs/full_dynamics/chain_buckling.py, re-derived here over N
constant-curvature sections; Euler's column with a rigid lever; the tendon-length Jacobian;
and a force ramp on the full dynamics."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tdacm.model import SimParams
from tdacm.model.envelope import (
    StaticChain,
    chain_critical_load,
    critical_load,
    describe_null_space,
    tendon_null_space,
)
from tdacm.model.envelope_ramp import ramp_onset

PROBE = 0.31358333  # m: seed_probe's contact point ahead of the tip, along the tip x


def _perfect(**update: object) -> SimParams:
    """seed_probe with the contact on the arm axis and a weightless arm: the perfect column
    of the energy model (no eccentricity, no sag)."""
    return SimParams.preset("seed_probe").updated(
        wall={"contact_offset": (PROBE, 0.0, 0.0)}, arm={"density": 1.0, **update})


def energy_model(EI: float, L: float, a: float, N: int, k_t: float = 0.0, r: float = 0.0,
                 k_R: float | None = None, b: float = 0.0) -> float:
    """Lateral buckling load (N) of: UAV yaw psi about its CoM (spring k_R, None: clamped),
    a rigid lever b to the arm base, N sections of constant curvature kappa_j over L, a rigid
    probe a, a dead load F along the axis at the probe's end, free laterally at both ends.
    U = 1/2 k_R psi^2 + 1/2 EI sum kappa_j^2 h + 1/2 (2 k_t r^2) (sum kappa_j h)^2 (the pair of
    tendons in the bending plane), shortening 1/2 [b psi^2 + int theta^2 dX + a theta_L^2]
    with theta(X) = psi + int_0^X kappa: F_cr is the least eigenvalue of K0 v = F H v."""
    h = L / N
    off = 0 if k_R is None else 1
    n = N + off
    K0 = np.zeros((n, n))
    K0[off:, off:] += EI * h * np.eye(N)
    g = np.zeros(n)
    g[off:] = h
    K0 += 2.0 * k_t * r**2 * np.outer(g, g)
    if k_R is not None:
        K0[0, 0] += k_R

    def c(X: float) -> np.ndarray:  # theta(X) = c(X) . x
        out = np.zeros(n)
        if k_R is not None:
            out[0] = 1.0
        for j in range(N):
            out[off + j] = min(max(X - j * h, 0.0), h)
        return out

    H = np.zeros((n, n))
    xs, ws = np.polynomial.legendre.leggauss(4)  # theta^2 is quadratic per section: exact
    for j in range(N):
        for x, w in zip(xs, ws, strict=True):
            cj = c(j * h + (x + 1.0) / 2.0 * h)
            H += w * h / 2.0 * np.outer(cj, cj)
    H += a * np.outer(c(L), c(L))
    if k_R is not None:
        H[0, 0] += b
    lam = np.linalg.eigvals(np.linalg.solve(H, K0)).real
    return float(lam[lam > 0].min())


def test_energy_model_reproduces_the_design_figures():
    # the figures DESIGN.md quotes: ~2.0 N arm alone, 1.83 N one-section chain, 1.33 N converged
    p = SimParams.preset("seed_probe")
    a, L, EI = PROBE, p.arm.length, p.arm.EI
    k_t, r = p.arm.tendon_stiffness, p.arm.tendon_radius
    k_R = p.uav.inner_loop.yaw_bandwidth**2 * p.uav.inertia[2]
    b = p.T_uav_base.xyz[0]
    assert k_R == pytest.approx(2.56)
    assert energy_model(EI, L, a, 64, k_t, r) == pytest.approx(2.0, abs=0.02)
    assert energy_model(EI, L, a, 1, k_t, r, k_R, b) == pytest.approx(1.82, abs=0.01)
    assert energy_model(EI, L, a, 64, k_t, r, k_R, b) == pytest.approx(1.32, abs=0.01)


@pytest.mark.parametrize(("basis", "N"), [("constant", 1), ("sections2", 2), ("sections4", 4)])
def test_arm_with_tendons_matches_the_energy_model_per_basis(basis, N):
    p = _perfect()
    c = critical_load(p, "arm", basis=basis, preload=5.0, gravity=False, null_modes=False)
    ref = energy_model(p.arm.EI, p.arm.length, PROBE, N, p.arm.tendon_stiffness,
                       p.arm.tendon_radius)
    assert c.f_cr == pytest.approx(ref, rel=3e-3)


def test_bare_rod_matches_euler_with_a_rigid_lever():
    # cantilever + rigid lever a, dead axial load, free laterally: cos(kL) = k a sin(kL)
    p = _perfect()
    L, EI = p.arm.length, p.arm.EI
    lo, hi = 1e-6, math.pi / (2 * L)
    for _ in range(200):  # bisection on kL tan(kL) = L / a
        k = 0.5 * (lo + hi)
        lo, hi = (k, hi) if k * L * math.tan(k * L) < L / PROBE else (lo, k)
    euler = EI * k * k
    errs = []
    for basis in ("constant", "sections4"):
        c = critical_load(p, "arm", basis=basis, tendons=False, gravity=False, P_max=1.0,
                          dP=0.02, null_modes=False)
        errs.append(abs(c.f_cr - euler) / euler)
    assert errs[1] < 3e-3 < errs[0]  # converges on Euler's load


def test_chain_matches_the_energy_model_with_a_stiff_attitude_hold():
    # the energy model has the UAV's yaw only: hold roll/pitch stiffly (30 rad/s) and put the
    # arm axis through the CoM so that the thrust tilt and the pitch do not couple in
    p = _perfect()
    il = p.uav.inner_loop.model_copy(update={"att_bandwidth": 30.0})
    p = p.model_copy(update={"uav": p.uav.model_copy(update={"inner_loop": il}),
                             "T_uav_base": p.T_uav_base.model_copy(update={"xyz": (0.15, 0, 0)})})
    c = critical_load(p, "chain", basis="sections2", preload=5.0, null_modes=False)
    k_R = il.yaw_bandwidth**2 * p.uav.inertia[2]
    ref = energy_model(p.arm.EI, p.arm.length, PROBE, 2, p.arm.tendon_stiffness,
                       p.arm.tendon_radius, k_R, 0.15)
    assert c.kind == "lateral bifurcation" and "uav_yaw" in c.mode
    assert c.f_cr == pytest.approx(ref, rel=0.015)


def test_tendon_null_space_holds_the_s_bends():
    one = StaticChain(SimParams.preset("seed_probe"), "arm").S
    assert describe_null_space(one) == {"torsion": 1, "bend_y": 0, "bend_z": 0, "extension": 0}
    S = StaticChain(SimParams.preset("seed_probe").with_basis("sections3"), "arm").S
    assert describe_null_space(S) == {"torsion": 3, "bend_y": 2, "bend_z": 2, "extension": 2}
    Z = tendon_null_space(S)
    assert Z.shape == (12, 9)
    # an S-bend: every tendon length unchanged to first order
    q = np.zeros(S.n_q)
    iz = S.strain_coords(("bend_z",))
    q[iz[0]], q[iz[2]] = 0.1, -0.1
    dl = S.tendon_lengths(q) - S.tendon_rest_lengths
    assert np.abs(dl).max() < 1e-3 * 0.1 * S.params.arm.tendon_radius * S.params.arm.length
    assert np.linalg.norm(Z.T @ q) == pytest.approx(np.linalg.norm(q))
    # a constant bend is what the tendons do resist
    q2 = np.zeros(S.n_q)
    q2[list(iz)] = 0.1
    assert np.linalg.norm(Z.T @ q2) < 1e-9


def test_chain_limit_is_tendon_null_and_below_the_arm_alone():
    p = SimParams.preset("seed_probe")
    arm = critical_load(p, "arm", basis="sections2", null_modes=False)
    chain = critical_load(p, "chain", basis="sections2")
    assert chain.f_cr < arm.f_cr
    # the seed chain folds in its tendon-null in-plane S-bend with the UAV's pitch
    assert chain.kind == "in-plane fold" and chain.null_share > 0.99
    assert chain.f_null == chain.f_cr


def test_ramp_on_the_full_dynamics_diverges_at_the_static_limit():
    # short version of the validation: start at 85 % of the push on the static path and ramp
    p = SimParams.preset("seed_probe")
    f_cr = chain_critical_load(p, "constant")
    c = critical_load(p, "chain", basis="constant", null_modes=False)
    assert f_cr == c.f_cr
    ch = StaticChain(p.with_basis("constant"), "chain")
    eq = ch.initial()
    for P in np.linspace(0.0, 0.85 * c.P_cr, 5)[1:]:
        eq = ch.solve(float(P), eq)
    assert eq.f_n < 0.8 * f_cr
    r = ramp_onset(p, basis="constant", rate=0.05, duration=6.0, start=eq, kick=0.005)
    assert math.isfinite(r.f_onset)
    assert abs(r.f_onset - f_cr) / f_cr < 0.10


def test_cli_envelope_json(capsys):
    from services.cli.model import main

    assert main(["envelope", "--preset", "seed_probe", "--bases", "constant", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    row = out["rows"][0]
    assert row["basis"] == "constant" and out["converged"]["basis"] == "constant"
    assert row["chain"]["f_cr_N"] < row["arm"]["f_cr_N"]
    assert out["yaw_stiffness_Nm_per_rad"] == pytest.approx(2.56)
    assert out["tendon_null_modes"]["by_strain"]["torsion"] == 1
    # the committed ramp validation is shown with its provenance, within 10 % of its static
    ramp = out["ramp"]
    assert ramp, "docs/envelope/ramp.json holds no seed_probe ramp"
    for rec in ramp.values():
        assert rec["provenance"]["commit"] and rec["provenance"]["utc"]
        assert abs(rec["relative_difference"]) < 0.10
    from services.cli.envelope import human

    text = human(out)
    assert "converged (constant)" in text and "ramp on the full dynamics" in text
