"""V_dot of eq:V_def along simulated closed loops, on a plant where the proof's assumptions hold
exactly (s_dot = L v + W_s^T phi, f_dot = k_e Q v + W_f^T phi, known W), with the adaptive-law
sign derived in tdacm.control.adaptive; the printed sign breaks V_dot <= 0."""

from __future__ import annotations

import numpy as np

from tdacm import lines
from tdacm.control.adaptive import AdaptiveParams
from tdacm.control.laws import CFTSMC, CFTSMCGains, ControlInputs, HybridParams
from tdacm.control.rbf import RBFBasis, rbf_inputs
from tdacm.control.shaping import ThetaParams

DT = 1e-3
VDOT_TOL = 1e-12
"""V_dot is an exact sum of non-positive terms plus cancelling ones: allow rounding only."""

BASIS = RBFBasis.grid((0.0, -1.0, 0.0), (0.2, 1.0, 1.0), 2, 0.3)


def _plant() -> tuple[np.ndarray, np.ndarray]:
    s = np.array([0.0, 0.11, -1.05, -0.25, 1.05, -0.15])
    return s, lines.stack_interaction(s, (0.0, 0.0, 3.0, -1.0))


def _vision_only_run(sign: str) -> tuple[np.ndarray, np.ndarray]:
    """No contact (e_f = 0): V = lambda_s/2 |e_s|^2 + 1/2 W~^T Gamma^-1 W~; returns (V_dot, V)."""
    rng = np.random.default_rng(0)
    _, L = _plant()
    W_true = rng.normal(0.0, 0.02, (BASIS.n_phi, 6))
    lam_s, Gam = 2.0, 5.0
    g = CFTSMCGains(
        theta_s=ThetaParams(C1=0.5, C2=0.5, M=1.5, N=0.6, J=1.0, Qexp=1.0), k_s=0.01,
        delta_s=0.01, adaptive=AdaptiveParams(Gamma_s=Gam, Gamma_f=0.0, lambda_s=lam_s, sign=sign),
        basis_s=BASIS, basis_f=BASIS,
    )
    c = CFTSMC(HybridParams(n_lines_max=3), g)
    st = c.init_state()
    e = rng.normal(0.0, 0.03, 6)  # e_s = s_d - s, s_d constant
    Vdot, V = [], []
    for _ in range(4000):
        inp = ControlInputs(dt=DT, e_s=e, s_d_dot=np.zeros(6), L=L, J_t=None, f_n=0.0, f_dn=0.0,
                            f_dn_dot=0.0, line_ids=(0, 1, 2))
        st_next, out = c.step(st, inp)
        phi = BASIS(rbf_inputs(float(np.linalg.norm(e)), 0.0, 0.0))
        e_dot = -(L @ out.V_cam_cmd + W_true.T @ phi)
        W_tilde = W_true - st.W_hat_s
        W_hat_dot = (st_next.W_hat_s - st.W_hat_s) / DT
        Vdot.append(lam_s * e @ e_dot - np.sum(W_tilde * W_hat_dot) / Gam)
        V.append(0.5 * lam_s * e @ e + 0.5 * np.sum(W_tilde**2) / Gam)
        e = e + DT * e_dot
        st = st_next
    return np.array(Vdot), np.array(V)


def test_vdot_nonpositive_vision_channel_with_derived_sign() -> None:
    Vdot, V = _vision_only_run("lyapunov")
    assert Vdot.max() <= VDOT_TOL
    assert V[-1] < 0.2 * V[0]


def test_printed_sign_makes_vdot_positive() -> None:
    Vdot, V = _vision_only_run("printed")
    assert Vdot.max() > 1000 * VDOT_TOL
    assert V[-1] > V.min()  # the weight error grows once e_s is small


def test_vdot_nonpositive_force_channel_with_derived_sign() -> None:
    """Force channel alone (features blind to the push): V = e_f^2/2 + W~_f^2/(2 Gamma_f).

    V_dot = -e_f Theta(e_f) - k_e k_f e_f sat(e_f/delta_f) <= 0 (the robust term enters with
    k_e k_f, since eq:final_control_law does not divide it by k_e_hat)."""
    rng = np.random.default_rng(1)
    _, L = _plant()
    k_e = 1e4
    W_true = rng.normal(0.0, 0.5, BASIS.n_phi)
    Gam = 20.0
    g = CFTSMCGains(
        theta_f=ThetaParams(C1=1.0, C2=1.0, M=1.3, N=0.7, J=1.0, Qexp=1.0), k_f=1e-5, delta_f=0.1,
        adaptive=AdaptiveParams(Gamma_s=0.0, Gamma_f=Gam), basis_s=BASIS, basis_f=BASIS,
    )
    c = CFTSMC(HybridParams(n_lines_max=3, k_e_hat=k_e), g)
    st = c.init_state()
    f, f_d = 0.5, 1.0
    Vdot = []
    for _ in range(5000):
        inp = ControlInputs(dt=DT, e_s=np.zeros(6), s_d_dot=np.zeros(6), L=L, J_t=None, f_n=f,
                            f_dn=f_d, f_dn_dot=0.0, line_ids=(0, 1, 2))
        st_next, out = c.step(st, inp)
        e_f = f_d - f
        phi = BASIS(rbf_inputs(0.0, e_f, f_d))
        f_dot = k_e * out.V_cam_cmd[5] + W_true @ phi
        W_tilde = W_true - st.W_hat_f
        W_hat_dot = (st_next.W_hat_f - st.W_hat_f) / DT
        Vdot.append(e_f * (-f_dot) - W_tilde @ W_hat_dot / Gam)
        f = f + DT * f_dot
        st = st_next
    assert max(Vdot) <= VDOT_TOL
    assert abs(f_d - f) < 1e-3
