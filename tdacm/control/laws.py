"""Hybrid vision/force control laws sharing one structure (paper eq:final_control_law).

Every controller here forms a feature-space vision command ``u_s`` (2N,) (1/s in feature units),
a force command ``u_f`` (N/s) and a robust force velocity ``r_f`` (m/s), and composes them the way
eq:final_control_law does:

    V_cam = L^+ ( P u_s + L lambda_1 (k_e_hat^-1 u_f + r_f) ),     q_dot_des = J_t^+ V_cam,

with P = I for the law as printed, or P = I - L lambda_1 Q L^+ for the *projection variant*,
which takes the vision task off the force direction (Q L^+ P = 0). The controllers:

- :class:`CFTSMC`, the proposed law:
  u_s = s_d_dot - Delta_hat_s + Theta(e_s) + k_s sat(e_s/delta_s),
  u_f = f_dn_dot - Delta_hat_f + Theta(e_f), r_f = k_f sat(e_f/delta_f), with the RBF estimates
  adapted online (eq:adaptation_laws, sign derived in :mod:`tdacm.control.adaptive`).
- :class:`PDPI`: PD on the image error, PI on the force.
- :class:`CISMC`: cascaded integral sliding mode (after Ahmadi et al. 2022): integral sliding
  surfaces sigma = e + k_i int(e) on both channels, the force loop cascaded into the vision
  loop through the same decoupling vector.

Controllers are immutable; their state is an explicit :class:`ControllerState`, so
``step(state, inputs)`` is a pure function. Errors follow the paper: e_s = s_d - s,
e_f = f_dn - f_n. The number of lines may change between steps: every per-line quantity
(RBF weights, integrals, previous errors) is stored per line id, for ``n_lines_max`` ids.
Integrators and the force-side adaptation are frozen while out of contact (f_n <= threshold),
for every controller alike (anti-windup during free flight).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from tdacm.control._kernels import adapt_W_hat_f, adapt_W_hat_s, estimates
from tdacm.control.adaptive import AdaptiveParams
from tdacm.control.composition import (
    _empty_state,
    _output,
    _output_compiled,
    _rows,
    compose,
    compose_full,
)
from tdacm.control.fastpath import Last, evolve
from tdacm.control.law_types import (
    ClosingHistory,
    ControlInputs,
    ControllerState,
    ControlOutput,
    HybridController,
    HybridParams,
    Step,
)
from tdacm.control.rbf import RBFBasis
from tdacm.control.shaping import Theta, Theta_scalar, ThetaParams, sat, sat_scalar
from tdacm.errors import ConfigError

Array = NDArray[np.float64]

# the shared types (tdacm.control.law_types) and the composition (tdacm.control.composition)
# are re-exported: `from tdacm.control.laws import X` is the public path
__all__ = [
    "CFTSMC", "CISMC", "PDPI", "CFTSMCGains", "CISMCGains", "ClosingHistory", "ControlInputs",
    "ControlOutput", "ControllerState", "HybridController", "HybridParams", "PDPIGains", "Step",
    "compose", "compose_full",
]


def _errors(p: HybridParams, inp: ControlInputs) -> tuple[NDArray[np.intp], Array, float, bool]:
    """What every law's step starts from: ``inp`` checked against ``p.n_lines_max``, the state
    rows of its lines, e_s (2N,) and e_f = f_dn - f_n (N; eq:final_control_law's errors), and
    whether f_n is above ``p.contact_threshold`` (the integrators and the force-side
    adaptation run only then)."""
    inp.validate(p.n_lines_max)
    return _rows(inp.line_ids), inp.e_s, inp.f_dn - inp.f_n, inp.f_n > p.contact_threshold


class _NoEstimates:
    """``init_state`` of a law without RBF estimates (PD/PI, CISMC): the per-line integrals and
    previous errors only."""

    params: HybridParams

    def init_state(self) -> ControllerState:
        return _empty_state(self.params.n_lines_max)


# --------------------------------------------------------------------------------------------
# Proposed: CFTSMC + RBFNN


def _default_basis() -> RBFBasis:
    return RBFBasis.grid((0.0, -2.0, 0.0), (0.4, 2.0, 5.0), 3, 1.0)


@dataclass(frozen=True)
class CFTSMCGains:
    """Gains of eq:final_control_law and eq:adaptation_laws.

    theta_s, theta_f: shapers for e_s and e_f; k_s (1/s, feature units), delta_s (feature units);
    k_f (m/s), delta_f (N); adaptive: Gamma_s, Gamma_f, lambda_s; basis_s, basis_f: phi_s, phi_f
    over z = [||e_s||, e_f, f_dn] (:func:`tdacm.control.rbf.rbf_inputs`).
    """

    theta_s: ThetaParams = field(
        default_factory=lambda: ThetaParams(C1=1.0, C2=0.5, M=1.5, N=0.6, J=1.0, Qexp=1.0)
    )
    theta_f: ThetaParams = field(
        default_factory=lambda: ThetaParams(C1=1.0, C2=2.0, M=1.2, N=0.7, J=1.0, Qexp=1.0)
    )
    k_s: float = 0.02
    delta_s: float = 0.01
    k_f: float = 2e-5
    delta_f: float = 0.2
    adaptive: AdaptiveParams = field(
        default_factory=lambda: AdaptiveParams(Gamma_s=1e-3, Gamma_f=2.0, lambda_s=1.0)
    )
    basis_s: RBFBasis = field(default_factory=_default_basis)
    basis_f: RBFBasis = field(default_factory=_default_basis)

    def __post_init__(self) -> None:
        if self.k_s < 0.0 or self.k_f < 0.0 or self.delta_s <= 0.0 or self.delta_f <= 0.0:
            raise ConfigError(f"need k_s, k_f >= 0 and delta_s, delta_f > 0, got {self}")

    @cached_property
    def same_bases(self) -> bool:
        """phi_s and phi_f are one basis (equal centres and widths): phi_f = phi_s."""
        return self.basis_s == self.basis_f


@dataclass(frozen=True)
class CFTSMC:
    """The proposed cascaded fast fixed-time sliding-mode controller with RBFNN estimates
    (eq:final_control_law, eq:adaptation_laws)."""

    params: HybridParams = HybridParams()
    gains: CFTSMCGains = CFTSMCGains()
    name: str = "proposed"

    def init_state(self) -> ControllerState:
        g = self.gains
        return _empty_state(self.params.n_lines_max, g.basis_s.n_phi, g.basis_f.n_phi)

    def step(self, state: ControllerState, inp: ControlInputs) -> Step:
        p, g = self.params, self.gains
        rows, e_s, e_f, in_contact = _errors(p, inp)
        # ||e_s||, Theta(e_s) and k_s sat(e_s) while e_s is the same array (fastpath)
        e_norm, Theta_s, sat_s = _CFTSMC_VISION.get((e_s, g), lambda: (
            float(np.linalg.norm(e_s)), Theta(e_s, g.theta_s), g.k_s * sat(e_s, g.delta_s)))
        # phi(z) at z = rbf_inputs(e_norm, e_f, f_dn), bit for bit (RBFBasis.phi3)
        f_dn = float(inp.f_dn)
        phi_s = g.basis_s.phi3(e_norm, e_f, f_dn)
        phi_f = phi_s if g.same_bases else g.basis_f.phi3(e_norm, e_f, f_dn)
        # W_hat^T phi and u_s compiled, numpy's arithmetic (tdacm.control._kernels)
        Delta_hat_s, Delta_hat_f, u_s = estimates(state.W_hat_s, rows, phi_s, state.W_hat_f,
                                                  phi_f, inp.s_d_dot, Theta_s, sat_s)
        if inp.vision_held:
            u_s = inp.s_d_dot
        u_f = inp.f_dn_dot - Delta_hat_f + Theta_scalar(e_f, g.theta_f)
        r_f = g.k_f * sat_scalar(e_f, g.delta_f)
        out, QLp = _output_compiled(p, inp, u_s, u_f, r_f, Delta_hat_s, Delta_hat_f, in_contact)
        # adaptive laws, explicit Euler; the force-side terms act only in contact, W_hat_s
        # (driven by e_s) not while the features are held
        e_f_c = e_f if in_contact else 0.0
        # compiled, the arithmetic of W_hat_s_dot / W_hat_f_dot and the Euler step in numpy's
        # order (tdacm.control._kernels; bit for bit)
        a = g.adaptive
        W_hat_s = state.W_hat_s
        if not inp.vision_held:
            W_hat_s = adapt_W_hat_s(W_hat_s, rows, phi_s, e_s, p.k_e_hat * e_f_c, QLp,
                                    a.cross_coupling, a.lambda_s, a.Gamma_s, a.s, a.leakage,
                                    inp.dt)
        W_hat_f = state.W_hat_f
        if in_contact:
            W_hat_f = adapt_W_hat_f(W_hat_f, phi_f, e_f, a.Gamma_f, a.s, a.leakage, inp.dt)
        return evolve(state, W_hat_s=W_hat_s, W_hat_f=W_hat_f, steps=state.steps + 1), out


_CFTSMC_VISION: Last[tuple[float, Array, Array]] = Last()


# --------------------------------------------------------------------------------------------
# Baseline 1: PD (vision) / PI (force)


@dataclass(frozen=True)
class PDPIGains:
    """K_p (1/s), K_d (1), derivative filter tau_d (s) on e_s; K_pf (1/s), K_if (1/s^2) on e_f."""

    K_p: float = 1.0
    K_d: float = 0.0
    tau_d: float = 0.01
    K_pf: float = 5.0
    K_if: float = 5.0

    def __post_init__(self) -> None:
        if min(self.K_p, self.K_d, self.K_pf, self.K_if) < 0.0 or self.tau_d <= 0.0:
            raise ConfigError(f"PD/PI gains must be >= 0 and tau_d > 0, got {self}")


@dataclass(frozen=True)
class PDPI(_NoEstimates):
    """PD on the image error, PI on the normal force, in the shared hybrid structure
    (eq:final_control_law's)."""

    params: HybridParams = HybridParams()
    gains: PDPIGains = PDPIGains()
    name: str = "pd_pi"

    def step(self, state: ControllerState, inp: ControlInputs) -> Step:
        p, g = self.params, self.gains
        rows, e_s, e_f, in_contact = _errors(p, inp)
        ids = np.asarray(inp.line_ids, dtype=int)
        valid = np.repeat(state.e_s_prev_valid[ids], 2)
        raw = np.where(valid, (e_s - state.e_s_prev[rows]) / inp.dt, 0.0)
        a = inp.dt / (g.tau_d + inp.dt)
        prev = state.e_s_dot_filt[rows]
        e_dot = np.where(valid, prev + a * (raw - prev), 0.0)
        int_e_f = state.int_e_f + (inp.dt * e_f if in_contact else 0.0)
        u_s = inp.s_d_dot if inp.vision_held else inp.s_d_dot + g.K_p * e_s + g.K_d * e_dot
        u_f = inp.f_dn_dot + g.K_pf * e_f + g.K_if * int_e_f
        out, _ = _output(p, inp, u_s, u_f, 0.0, np.zeros_like(e_s), 0.0, in_contact)
        if inp.vision_held:  # the derivative's memory waits for the next image
            return evolve(state, int_e_f=int_e_f, steps=state.steps + 1), out
        e_prev = state.e_s_prev.copy()
        e_prev[rows] = e_s
        filt = state.e_s_dot_filt.copy()
        filt[rows] = e_dot
        seen = np.zeros_like(state.e_s_prev_valid)
        seen[ids] = True
        return evolve(
            state, int_e_f=int_e_f, e_s_prev=e_prev, e_s_prev_valid=seen, e_s_dot_filt=filt,
            steps=state.steps + 1,
        ), out


# --------------------------------------------------------------------------------------------
# Baseline 2: cascaded integral sliding mode


@dataclass(frozen=True)
class CISMCGains:
    """Integral sliding surfaces sigma = e + k_i int(e) with reaching law
    sigma_dot = -k_sigma sigma - eta sat(sigma/phi), on each channel (vision, force)."""

    k_i: float = 0.5
    k_sigma: float = 1.0
    eta: float = 0.01
    phi: float = 0.01
    k_if: float = 2.0
    k_sigmaf: float = 5.0
    eta_f: float = 0.5
    phi_f: float = 0.2

    def __post_init__(self) -> None:
        if min(self.k_i, self.k_sigma, self.eta, self.k_if, self.k_sigmaf, self.eta_f) < 0.0:
            raise ConfigError(f"CISMC gains must be >= 0, got {self}")
        if self.phi <= 0.0 or self.phi_f <= 0.0:
            raise ConfigError(f"CISMC boundary layers must be > 0, got {self}")


@dataclass(frozen=True)
class CISMC(_NoEstimates):
    """Cascaded integral sliding-mode controller (after Ahmadi et al. 2022): the force loop's
    command enters the vision loop through k_e_hat^-1 L lambda_1, as in the proposed law."""

    params: HybridParams = HybridParams()
    gains: CISMCGains = CISMCGains()
    name: str = "cismc"

    def step(self, state: ControllerState, inp: ControlInputs) -> Step:
        p, g = self.params, self.gains
        rows, e_s, e_f, in_contact = _errors(p, inp)
        int_e_s = state.int_e_s
        if not inp.vision_held:
            int_e_s = int_e_s.copy()
            int_e_s[rows] += inp.dt * e_s
        int_e_f = state.int_e_f + (inp.dt * e_f if in_contact else 0.0)
        sigma_s = e_s + g.k_i * int_e_s[rows]
        sigma_f = e_f + g.k_if * int_e_f
        if inp.vision_held:
            u_s = inp.s_d_dot
        else:
            u_s = inp.s_d_dot + g.k_i * e_s + g.k_sigma * sigma_s + g.eta * sat(sigma_s, g.phi)
        u_f = (
            inp.f_dn_dot + g.k_if * e_f + g.k_sigmaf * sigma_f
            + g.eta_f * sat_scalar(sigma_f, g.phi_f)
        )
        out, _ = _output(p, inp, u_s, u_f, 0.0, np.zeros_like(e_s), 0.0, in_contact)
        return evolve(state, int_e_s=int_e_s, int_e_f=int_e_f, steps=state.steps + 1), out
