"""The compiled per-wrench arithmetic (tdacm.control._kernels) against the numpy expressions it
replaces, bit for bit, on random inputs and every option of the adaptive laws."""

from __future__ import annotations

import numpy as np
import pytest

from tdacm.control._kernels import (
    adapt_W_hat_f,
    adapt_W_hat_s,
    compose_compliant,
    compose_printed,
    estimates,
    rbf_exponents,
)
from tdacm.control.adaptive import AdaptiveParams, W_hat_f_dot, W_hat_s_dot
from tdacm.control.rbf import RBFBasis, rbf_inputs

OPTIONS = [
    AdaptiveParams(Gamma_s=1e-3, Gamma_f=2.0, lambda_s=1.0),
    AdaptiveParams(Gamma_s=0.3, Gamma_f=0.7, lambda_s=2.5, sign="printed"),
    AdaptiveParams(Gamma_s=0.05, Gamma_f=1.1, lambda_s=0.4, cross_coupling=False, leakage=0.2),
]


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("a", OPTIONS)
@pytest.mark.parametrize("ids", [(0, 1, 2), (2, 0), (5, 1, 3, 7)])
def test_adapt_W_hat_s_is_numpys_euler_step(a: AdaptiveParams, ids: tuple[int, ...]) -> None:
    rng = np.random.default_rng(len(ids))
    for _ in range(20):
        W = rng.normal(size=(27, 16)) * 10.0 ** rng.integers(-6, 2)
        rows = np.stack([2 * np.array(ids), 2 * np.array(ids) + 1], axis=1).ravel()
        phi, e_s, QLp = rng.random(27), rng.normal(size=rows.size), rng.normal(size=rows.size)
        e_f, k_e, dt = float(rng.normal()), 1e4, float(rng.uniform(1e-4, 2e-2))
        W0 = W.copy()
        ref = W.copy()
        ref[:, rows] = W[:, rows] + dt * W_hat_s_dot(W[:, rows], phi, e_s, e_f, QLp, k_e, a)
        got = adapt_W_hat_s(
            W, rows, phi, e_s, k_e * e_f, QLp, a.cross_coupling, a.lambda_s, a.Gamma_s, a.s, a.leakage, dt
        )
        assert _same(got, ref)
        assert _same(W, W0)  # a new array; the state's is never written


@pytest.mark.parametrize("a", OPTIONS)
def test_adapt_W_hat_f_is_numpys_euler_step(a: AdaptiveParams) -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        W, phi = rng.normal(size=27), rng.random(27)
        e_f, dt = float(rng.normal() * 3), float(rng.uniform(1e-4, 2e-2))
        ref = W + dt * W_hat_f_dot(W, phi, e_f, a)
        assert _same(adapt_W_hat_f(W, phi, e_f, a.Gamma_f, a.s, a.leakage, dt), ref)


def test_phi3_is_the_basis_bit_for_bit() -> None:
    rng = np.random.default_rng(5)
    grid = RBFBasis.grid((0.0, -2.0, 0.0), (0.4, 2.0, 5.0), 3, 1.0)
    c = rng.normal(size=(11, 3))
    b = rng.uniform(0.1, 3.0, size=11)
    free = RBFBasis(tuple(map(tuple, c)), tuple(b))
    for basis in (grid, free):
        for _ in range(200):
            z0, z1, z2 = float(abs(rng.normal())), float(rng.normal() * 2), float(rng.random() * 5)
            got = basis.phi3(z0, z1, z2)
            assert _same(got, basis(rbf_inputs(z0, z1, z2)))
            # and the formula itself, written out independently
            d2 = np.sum((basis._c - np.array([z0, z1, z2])) ** 2, axis=1)
            widths = np.asarray(basis.widths)
            assert _same(got, np.exp(-d2 / (2.0 * widths * widths)))


def test_rbf_exponents_shape_and_sign() -> None:
    c = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 2.0]])
    got = rbf_exponents(c, np.array([-2.0, -8.0]), 0.0, 0.0, 0.0)
    assert got.tolist() == [0.0, -9.0 / 8.0]


def test_phi3_refuses_another_input_size() -> None:
    from tdacm.errors import ShapeError

    with pytest.raises(ShapeError, match="3 inputs"):
        RBFBasis(((0.0, 1.0),), (1.0,)).phi3(0.0, 0.0, 0.0)


@pytest.mark.parametrize("ids", [(0,), (0, 2), (2, 0, 1), (5, 1, 3, 7), tuple(range(8))])
def test_estimates_are_numpys(ids: tuple[int, ...]) -> None:
    """W_hat_s[:, rows].T @ phi etc. as the law wrote them (numpy's fancy index is F-ordered:
    the kernel must multiply in that layout to sum in numpy's order)."""
    rng = np.random.default_rng(len(ids) + 10)
    rows = np.stack([2 * np.array(ids), 2 * np.array(ids) + 1], axis=1).ravel()
    for _ in range(30):
        W_s_all, W_f, phi_s, phi_f = (
            rng.normal(size=(27, 16)),
            rng.normal(size=27),
            rng.random(27),
            rng.random(27),
        )
        s_d_dot, Th, sat_s = (rng.normal(size=rows.size) for _ in range(3))
        W_s = W_s_all[:, rows]
        D_s_ref = W_s.T @ phi_s
        D_s, D_f, u_s = estimates(W_s_all, rows, phi_s, W_f, phi_f, s_d_dot, Th, sat_s)
        assert _same(D_s, D_s_ref)
        assert D_f == float(W_f @ phi_f)
        assert _same(u_s, s_d_dot - D_s_ref + Th + sat_s)


def _laws_case(rng: np.random.Generator, n_lines: int, n_u: int):
    from tdacm.control.linalg import damped_pinv, force_projector, lambda_1

    L = rng.normal(size=(2 * n_lines, 6))
    Q = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    L_pinv, _ = damped_pinv(L)
    lam1 = lambda_1(L, L_pinv, Q)
    P = force_projector(L, L_pinv, lam1, Q)
    J_t = rng.normal(size=(6, n_u))
    J_t[3:5] = 0.0  # the virtual camera's structural zero rows
    J_pinv, _ = damped_pinv(J_t)
    return L, Q, L_pinv, lam1, P, J_t, J_pinv


@pytest.mark.parametrize("n_lines", [2, 3, 4])
@pytest.mark.parametrize("closing_max", [0.0, 1e-3])
def test_compose_kernels_are_the_laws_composition(n_lines: int, closing_max: float) -> None:
    """compose_printed / compose_compliant against compose_full's numpy code
    (tdacm.control.laws) on random L, J_t and commands, both variants of the projection."""
    from tdacm.control.compliant import CompliantParams, split_rates

    rng = np.random.default_rng(n_lines)
    c = CompliantParams.for_uav_arm(3)
    for _ in range(30):
        L, Q, L_pinv, lam1, P, J_t, J_pinv = _laws_case(rng, n_lines, 7)
        J_f_pinv = np.linalg.pinv(J_t[:, list(c.force_cols)])
        u_s, v_f = rng.normal(size=2 * n_lines) * 0.01, float(rng.normal()) * 0.01
        for project in (False, True):
            u_vis = P @ u_s if project else u_s
            # the printed composition
            V_ref = L_pinv @ (u_vis + (L @ lam1) * v_f)
            if closing_max > 0.0 and float(Q @ V_ref) > closing_max:
                V_ref = V_ref * (closing_max / float(Q @ V_ref))
            got = compose_printed(u_s, P, project, L_pinv, L @ lam1, v_f, Q, closing_max)
            assert _same(got, V_ref)
            # the compliant one
            V_vis, V_f = L_pinv @ u_vis, (L_pinv @ (L @ lam1)) * v_f
            V_cam = V_vis + V_f
            if closing_max > 0.0 and float(Q @ V_cam) > closing_max:
                k = closing_max / float(Q @ V_cam)
                V_vis, V_f, V_cam = V_vis * k, V_f * k, V_cam * k
            q_ref = split_rates(c, J_t, J_pinv, V_vis, V_f, None, J_f_pinv)
            q, V = compose_compliant(
                u_s,
                P,
                project,
                L_pinv,
                L_pinv @ (L @ lam1),
                v_f,
                Q,
                closing_max,
                J_pinv,
                J_f_pinv,
                c.force_cols_array,
            )
            assert _same(V, V_cam)
            assert _same(q, q_ref)


def test_svd_thin_and_pinv_are_numpys() -> None:
    """tdacm.control.linalg's direct SVD and pinv against np.linalg's, bit for bit, on full
    rank, rank deficient, tall, wide and F-ordered (fancy-indexed) matrices."""
    from tdacm.control.linalg import pinv, svd_thin

    rng = np.random.default_rng(11)
    cases = []
    for m, n in [(6, 3), (4, 7), (6, 6), (8, 6), (1, 5), (5, 1)]:
        for _ in range(20):
            cases.append(rng.normal(size=(m, n)))
    low = rng.normal(size=(6, 2)) @ rng.normal(size=(2, 5))  # rank 2: cut-off singular values
    cases += [low, np.zeros((3, 4)), rng.normal(size=(6, 10))[:, [0, 1, 2]]]
    for A in cases:
        U, s, Vt = svd_thin(A)
        U0, s0, Vt0 = np.linalg.svd(A, full_matrices=False)
        assert _same(U, U0) and _same(s, s0) and _same(Vt, Vt0)
        assert _same(pinv(A), np.linalg.pinv(A))
    assert _same(pinv(np.zeros((0, 3))), np.linalg.pinv(np.zeros((0, 3))))


def test_svd_thin_raises_on_nan() -> None:
    from tdacm.control.linalg import svd_thin

    with pytest.raises(np.linalg.LinAlgError):
        svd_thin(np.full((3, 3), np.nan))


_WARM_SCRIPT = """
import sys
from tdacm.control import _kernels as k
from tdacm.control.warm import warm_up
from tests.control import core_stream as cs

kernels = [getattr(k, n) for n in ("adapt_W_hat_s", "adapt_W_hat_f", "rbf_exponents",
                                   "estimates", "compose_compliant", "compose_printed")]
for name in sys.argv[1:]:
    assert warm_up(cs.build(name).params) > 0, name
    before = [len(f.signatures) for f in kernels]
    cs.run(cs.build(name))
    after = [len(f.signatures) for f in kernels]
    assert before == after, (name, before, after)
print("ok")
"""


def test_warm_up_compiles_what_a_stream_calls() -> None:
    """After tdacm.control.warm.warm_up, the recorded stream (every event kind, held vision,
    contact on and off) needs no kernel signature the warm-up did not compile: the first real
    wrench never waits for numba. A fresh process, so that the counts start at zero."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    names = ["proposed/camera", "proposed/full-strains/paper", "proposed/full-tendons/reference"]
    r = subprocess.run(
        [sys.executable, "-c", _WARM_SCRIPT, *names],
        cwd=root,
        timeout=600,
        env={**os.environ, "PYTHONPATH": str(root)},
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr[-2000:]
