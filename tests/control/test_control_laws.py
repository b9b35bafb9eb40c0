"""The hybrid law: lambda_1, the damped inverse, the reduction to IBVS, the projection variant,
the adaptive laws against hand integration, and the baselines' shared structure."""

from __future__ import annotations

import numpy as np
import pytest

from tdacm import lines
from tdacm.control.adaptive import AdaptiveParams, W_hat_f_dot, W_hat_s_dot
from tdacm.control.laws import (
    CFTSMC,
    CISMC,
    PDPI,
    CFTSMCGains,
    ControlInputs,
    HybridParams,
    PDPIGains,
)
from tdacm.control.linalg import Q_NORMAL, DampingParams, damped_pinv, force_projector, lambda_1
from tdacm.control.rbf import RBFBasis
from tdacm.control.shaping import ThetaParams
from tdacm.errors import ShapeError

EXACT = 1e-10
"""Tolerance of identities that hold to rounding (pseudo-inverses of well-conditioned L)."""


def _triangle_L(rng: np.random.Generator, n_lines: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Features and interaction matrix of random lines on a plane 0.3-0.5 m ahead."""
    s = np.stack([rng.uniform(-1.5, 1.5, n_lines), rng.uniform(-0.3, 0.3, n_lines)], 1).ravel()
    plane = np.array([rng.normal(0, 0.2), rng.normal(0, 0.2), 1.0, -rng.uniform(0.3, 0.5)])
    return s, lines.stack_interaction(s, plane)


@pytest.mark.parametrize("n_lines", [2, 3, 4, 6])
def test_lambda_1_satisfies_assumption_decoupler(n_lines: int) -> None:
    rng = np.random.default_rng(n_lines)
    for _ in range(5):
        _, L = _triangle_L(rng, n_lines)
        Lp = np.linalg.pinv(L)
        lam = lambda_1(L, Lp)
        assert float(Q_NORMAL @ Lp @ L @ lam) == pytest.approx(1.0, abs=EXACT)
        P = force_projector(L, Lp, lam)
        # Q L^+ P = 0: the projected vision command has no component along the force direction
        np.testing.assert_allclose(Q_NORMAL @ Lp @ P, 0.0, atol=EXACT)
        np.testing.assert_allclose(P @ P, P, atol=1e-9)


def test_lambda_1_is_Q_for_full_column_rank() -> None:
    _, L = _triangle_L(np.random.default_rng(0), 3)
    np.testing.assert_allclose(lambda_1(L, np.linalg.pinv(L)), Q_NORMAL, atol=EXACT)


def test_damped_pinv_plain_when_well_conditioned_and_reports_damping() -> None:
    rng = np.random.default_rng(3)
    A = rng.normal(size=(6, 6))
    Ap, rep = damped_pinv(A)
    np.testing.assert_allclose(Ap, np.linalg.pinv(A), atol=1e-10)
    assert not rep.damped and rep.mu == 0.0
    U, _, Vt = np.linalg.svd(A)
    s = np.array([3.0, 2.0, 1.0, 0.5, 0.1, 1e-6])
    B = U @ np.diag(s) @ Vt
    p = DampingParams(sigma_min=1e-2, mu_max=0.05)
    Bp, rep = damped_pinv(B, p)
    assert rep.damped and rep.sigma_min == pytest.approx(1e-6)
    # independent damped least squares: B^T (B B^T + mu^2 I)^-1 for the singular direction
    mu2 = (1 - (1e-6 / 1e-2) ** 2) * 0.05**2
    ref = B.T @ np.linalg.inv(B @ B.T + mu2 * np.eye(6))
    np.testing.assert_allclose(Bp, ref, atol=1e-8)
    assert np.linalg.norm(Bp, 2) < 1.0 / (2 * 0.05) + 1e-9  # bounded by 1/(2 mu)



def test_damped_pinv_leaves_identically_zero_rows_out() -> None:
    """The virtual camera's J_t has no roll or pitch rows: the inverse is the Moore-Penrose
    one, undamped, and the report's sigma_min is that of the rows it has. A near-singular
    matrix in the rows it has is still damped, and a matrix of zeros is inverted as before."""
    rng = np.random.default_rng(5)
    A = rng.normal(size=(6, 6))
    A[[0, 2]] = 0.0
    p = DampingParams(sigma_min=0.2, mu_max=0.2)
    Ap, rep = damped_pinv(A, p)
    np.testing.assert_allclose(Ap, np.linalg.pinv(A), atol=1e-10)
    assert not rep.damped
    assert rep.sigma_min == pytest.approx(np.linalg.svd(A[[1, 3, 4, 5]], compute_uv=False)[-1])
    B = A.copy()
    B[5] = B[4] + 1e-4 * rng.normal(size=6)  # two of the four rows nearly parallel
    Bp, rep = damped_pinv(B, p)
    assert rep.damped and rep.sigma_min < 1e-3
    np.testing.assert_allclose(Bp[:, [0, 2]], 0.0)
    np.testing.assert_allclose(Bp[:, [1, 3, 4, 5]], damped_pinv(B[[1, 3, 4, 5]], p)[0])
    Zp, rep = damped_pinv(np.zeros((6, 4)), p)
    assert rep.damped and rep.sigma_min == 0.0 and np.all(Zp == 0.0)

def _inputs(rng: np.random.Generator, **over: object) -> ControlInputs:
    s, L = _triangle_L(rng)
    s_d = s + rng.normal(0, 0.02, 6)
    kw: dict = dict(
        dt=1e-3, e_s=lines.feature_error(s_d, s), s_d_dot=np.zeros(6), L=L,
        J_t=rng.normal(size=(6, 8)), f_n=0.0, f_dn=0.0, f_dn_dot=0.0, line_ids=(0, 1, 2),
    )
    kw.update(over)
    return ControlInputs(**kw)


def test_proposed_reduces_to_ibvs_with_force_and_nn_off() -> None:
    """Theta -> identity (C1, C2 -> 0, J = 1), k_s = 0, Gamma = 0, no force: q_dot = J_t^+ L^+ e_s."""
    tiny = ThetaParams(C1=1e-300, C2=1e-300, M=1.5, N=0.5, J=1.0, Qexp=1.0)
    g = CFTSMCGains(
        theta_s=tiny, theta_f=tiny, k_s=0.0, k_f=0.0,
        adaptive=AdaptiveParams(Gamma_s=0.0, Gamma_f=0.0),
    )
    c = CFTSMC(HybridParams(n_lines_max=3), g)
    rng = np.random.default_rng(7)
    for _ in range(5):
        inp = _inputs(rng)
        _, out = c.step(c.init_state(), inp)
        ibvs = np.linalg.pinv(inp.J_t) @ np.linalg.pinv(inp.L) @ inp.e_s
        np.testing.assert_allclose(out.q_dot_des, ibvs, rtol=1e-9, atol=1e-12)
    # the PD/PI baseline with K_d = 0 reduces to K_p-gain IBVS
    pd = PDPI(HybridParams(n_lines_max=3), PDPIGains(K_p=0.7, K_d=0.0, K_pf=0.0, K_if=0.0))
    inp = _inputs(rng)
    _, out = pd.step(pd.init_state(), inp)
    ref = 0.7 * np.linalg.pinv(inp.J_t) @ np.linalg.pinv(inp.L) @ inp.e_s
    np.testing.assert_allclose(out.q_dot_des, ref, rtol=1e-9, atol=1e-12)


def test_force_term_moves_only_along_lambda_1() -> None:
    """With e_s = 0 the command is lambda_1 (u_f / k_e + k_f sat) in camera twist."""
    rng = np.random.default_rng(11)
    inp = _inputs(rng, f_n=1.0, f_dn=2.0, J_t=None)
    inp = ControlInputs(**{**inp.__dict__, "e_s": np.zeros(6)})
    c = CFTSMC(HybridParams(n_lines_max=3), CFTSMCGains(adaptive=AdaptiveParams()))
    _, out = c.step(c.init_state(), inp)
    v = out.V_cam_cmd
    np.testing.assert_allclose(v[:5], 0.0, atol=1e-12)
    assert v[5] == pytest.approx(out.u_f / 1e4 + out.r_f, rel=1e-9)
    assert v[5] > 0.0  # force too low: push along the optical axis


@pytest.mark.parametrize("ctrl", ["proposed", "pd_pi", "cismc"])
def test_closing_speed_is_capped_with_the_direction_kept(ctrl: str) -> None:
    """A twin closing on the wall faster than the limit (Q V_cam, out of or in contact) is
    scaled so that Q V_cam equals it; a slower one, or one moving away, is untouched."""
    from tdacm.experiments.scenarios import make_controller

    rng = np.random.default_rng(13)
    base = _inputs(rng, f_n=0.0, f_dn=2.5, J_t=None)
    base = ControlInputs(**{**base.__dict__, "e_s": np.zeros(6)})  # only the force term
    cases = [(base, True), (ControlInputs(**{**base.__dict__, "f_n": 1.0}), True),
             (ControlInputs(**{**base.__dict__, "f_n": 4.0}), False)]  # pulls back
    limit = 1e-4  # m/s: below what a 1.5-2.5 N error asks for
    for inp, capped in cases:
        plain, guarded = (make_controller(ctrl, closing_speed_max=a) for a in (0.0, limit))
        _, o0 = plain.step(plain.init_state(), inp)
        _, o1 = guarded.step(guarded.init_state(), inp)
        closing = float(Q_NORMAL @ o0.V_cam_cmd)
        assert (closing > limit) == capped
        if capped:
            assert float(Q_NORMAL @ o1.V_cam_cmd) == pytest.approx(limit, rel=1e-9)
            np.testing.assert_allclose(o1.V_cam_cmd, o0.V_cam_cmd * (limit / closing),
                                       rtol=1e-9, atol=1e-15)
        else:
            np.testing.assert_allclose(o1.V_cam_cmd, o0.V_cam_cmd, rtol=0, atol=0)


def test_projection_variant_leaves_depth_to_force() -> None:
    rng = np.random.default_rng(5)
    inp = _inputs(rng, J_t=None)
    c_proj = CFTSMC(HybridParams(n_lines_max=3, vision_projection=True))
    _, out = c_proj.step(c_proj.init_state(), inp)
    assert float(Q_NORMAL @ out.V_cam_cmd) == pytest.approx(0.0, abs=1e-12)  # f_dn = f_n = 0
    c = CFTSMC(HybridParams(n_lines_max=3))
    _, out2 = c.step(c.init_state(), inp)
    np.testing.assert_allclose(out.V_cam_cmd[:5], out2.V_cam_cmd[:5], atol=1e-12)


def test_adaptive_laws_against_hand_integration() -> None:
    """Constant phi, e_s, e_f: W(t) = W0 - t Gamma phi (lambda_s e_s + k_e e_f (Q L^+)^T)^T."""
    rng = np.random.default_rng(2)
    phi = rng.uniform(0.1, 1.0, 5)
    e_s, e_f, QLp, k_e = rng.normal(size=6) * 0.01, 0.3, rng.normal(size=6) * 1e-3, 1e4
    p = AdaptiveParams(Gamma_s=0.4, Gamma_f=1.5, lambda_s=2.0)
    W_s, W_f = np.zeros((5, 6)), np.zeros(5)
    dt, n = 1e-3, 2000
    for _ in range(n):
        W_s = W_s + dt * W_hat_s_dot(W_s, phi, e_s, e_f, QLp, k_e, p)
        W_f = W_f + dt * W_hat_f_dot(W_f, phi, e_f, p)
    T = n * dt
    np.testing.assert_allclose(W_s, -T * 0.4 * np.outer(phi, 2.0 * e_s + k_e * e_f * QLp), rtol=1e-9)
    np.testing.assert_allclose(W_f, -T * 1.5 * phi * e_f, rtol=1e-9)
    # printed sign: the opposite
    pp = AdaptiveParams(Gamma_s=0.4, Gamma_f=1.5, lambda_s=2.0, sign="printed")
    assert np.allclose(W_hat_f_dot(np.zeros(5), phi, e_f, pp), 1.5 * phi * e_f)


def test_adaptive_law_with_leakage_matches_exponential_solution() -> None:
    """W_dot = Gamma (-phi e - sigma W): W(t) = -(phi e/sigma)(1 - exp(-Gamma sigma t))."""
    phi, e_f = np.array([0.5, 1.0]), 0.2
    p = AdaptiveParams(Gamma_f=2.0, leakage=0.5)
    W, dt = np.zeros(2), 1e-4
    for _ in range(20000):
        W = W + dt * W_hat_f_dot(W, phi, e_f, p)
    ref = -(phi * e_f / 0.5) * (1 - np.exp(-2.0 * 0.5 * 2.0))
    np.testing.assert_allclose(W, ref, rtol=2e-4)  # explicit Euler, O(dt) error


def test_controller_state_follows_line_ids_when_lines_drop() -> None:
    rng = np.random.default_rng(4)
    basis = RBFBasis(centres=((0.0, 0.0, 0.0),), widths=(10.0,))
    c = CFTSMC(HybridParams(n_lines_max=3),
               CFTSMCGains(adaptive=AdaptiveParams(Gamma_s=1.0), basis_s=basis, basis_f=basis))
    st = c.init_state()
    inp = _inputs(rng, J_t=None)
    st, _ = c.step(st, inp)
    W_full = st.W_hat_s.copy()
    _, L = _triangle_L(rng, 2)
    inp2 = ControlInputs(dt=1e-3, e_s=np.full(4, 0.01), s_d_dot=np.zeros(4), L=L, J_t=None,
                         f_n=0.0, f_dn=0.0, f_dn_dot=0.0, line_ids=(0, 2))
    st2, out = c.step(st, inp2)
    assert out.q_dot_des.shape == (6,)
    np.testing.assert_array_equal(st2.W_hat_s[:, 2:4], W_full[:, 2:4])  # line 1 untouched
    assert not np.allclose(st2.W_hat_s[:, 0:2], W_full[:, 0:2])
    with pytest.raises(ShapeError):
        c.step(st, ControlInputs(**{**inp2.__dict__, "line_ids": (0, 3)}))


@pytest.mark.parametrize("ctrl", [CFTSMC, PDPI, CISMC])
def test_all_controllers_share_interface_and_are_deterministic(ctrl: type) -> None:
    c = ctrl(HybridParams(n_lines_max=3))
    rng = np.random.default_rng(9)
    seq = [_inputs(rng, f_n=1.0, f_dn=2.5) for _ in range(20)]
    outs = []
    for _ in range(2):
        st = c.init_state()
        qs = []
        for inp in seq:
            st, o = c.step(st, inp)
            qs.append(o.q_dot_des)
        outs.append(np.array(qs))
    np.testing.assert_array_equal(outs[0], outs[1])
    with pytest.raises(ShapeError):
        c.step(c.init_state(), ControlInputs(**{**seq[0].__dict__, "L": np.zeros((4, 6))}))


@pytest.mark.parametrize("ctrl", [CFTSMC, PDPI, CISMC])
@pytest.mark.parametrize("projection", [False, True])
def test_held_features_drop_the_vision_feedback_and_keep_the_force_channel(
        ctrl: type, projection: bool) -> None:
    """vision_held: u_s is the feed-forward s_d_dot alone, the command is the shared structure
    with that u_s (compose, computed here apart from the step), the vision-side memory is
    unchanged, and the force channel still acts and integrates."""
    from tdacm.control.laws import compose

    c = ctrl(HybridParams(n_lines_max=3, vision_projection=projection))
    rng = np.random.default_rng(21)
    st = c.init_state()
    for _ in range(5):  # some vision-side memory to freeze
        st, _ = c.step(st, _inputs(rng, f_n=1.0, f_dn=2.5, s_d_dot=rng.normal(0, 0.1, 6)))
    inp = _inputs(rng, f_n=1.0, f_dn=2.5, s_d_dot=rng.normal(0, 0.1, 6), vision_held=True)
    st2, out = c.step(st, inp)
    np.testing.assert_array_equal(out.u_s, inp.s_d_dot)
    q_ref = compose(c.params, inp, inp.s_d_dot, out.u_f, out.r_f)[0]
    np.testing.assert_allclose(out.q_dot_des, q_ref, rtol=0, atol=EXACT)
    for name in ("W_hat_s", "int_e_s", "e_s_prev", "e_s_prev_valid", "e_s_dot_filt"):
        np.testing.assert_array_equal(getattr(st2, name), getattr(st, name), err_msg=name)
    assert out.u_f != 0.0
    if ctrl is CFTSMC:
        assert not np.array_equal(st2.W_hat_f, st.W_hat_f)  # in contact: adapts on
    else:
        assert st2.int_e_f == pytest.approx(st.int_e_f + inp.dt * 1.5)
    _, live = c.step(st, ControlInputs(**{**inp.__dict__, "vision_held": False}))
    assert not np.allclose(live.q_dot_des, out.q_dot_des)  # the feedback was acting
