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

import math
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from tdacm.control._kernels import (
    adapt_W_hat_f,
    adapt_W_hat_s,
    compose_compliant,
    compose_printed,
    estimates,
)
from tdacm.control.adaptive import AdaptiveParams
from tdacm.control.compliant import CompliantParams, force_speed, split_rates
from tdacm.control.fastpath import Last, evolve
from tdacm.control.linalg import (
    Q_NORMAL,
    DampingParams,
    PinvReport,
    damped_pinv,
    force_projector,
    lambda_1,
    pinv,
)
from tdacm.control.rbf import RBFBasis
from tdacm.control.shaping import Theta, Theta_scalar, ThetaParams, sat, sat_scalar
from tdacm.errors import ConfigError, NumericalError, ShapeError

Array = NDArray[np.float64]


@dataclass(frozen=True)
class HybridParams:
    """What every controller shares: k_e_hat (N/m), Q (6,) of eq:force_rate (camera), pseudo-inverse
    damping, the projection variant switch, the number of line ids, the contact threshold (N),
    and ``closing_speed_max`` (m/s; 0: the law as printed): a commanded camera twist that would
    close on the wall faster (Q V_cam, the rate of penetration) is scaled down to it, direction
    kept. It bounds the force overshoot a loop delay causes to k_e v_max delay (5 mm/s and
    50 ms: 2.5 N at 1e4 N/m), for the first impact and for every re-contact.
    ``compliant``: the composition for the compliant plant (force through the UAV's
    translation, approach cap, rate action on the chain; :mod:`tdacm.control.compliant`);
    None: the law as printed."""

    k_e_hat: float = 1e4
    Q: tuple[float, ...] = tuple(Q_NORMAL)
    damping: DampingParams = field(default_factory=DampingParams)
    vision_projection: bool = False
    n_lines_max: int = 8
    contact_threshold: float = 0.0
    closing_speed_max: float = 0.0
    compliant: CompliantParams | None = None

    def __post_init__(self) -> None:
        if not self.k_e_hat > 0.0:
            raise ConfigError(f"k_e_hat must be > 0 N/m, got {self.k_e_hat}")
        if len(self.Q) != 6:
            raise ShapeError(f"expected Q of 6 entries, got {len(self.Q)}")
        if self.n_lines_max < 1:
            raise ConfigError(f"n_lines_max must be >= 1, got {self.n_lines_max}")
        if not self.closing_speed_max >= 0.0:
            raise ConfigError(f"closing_speed_max must be >= 0 m/s, got {self.closing_speed_max}")


@dataclass(frozen=True)
class ControlInputs:
    """One controller step, everything from message stamps.

    dt: s since the previous step; e_s: (2N,) = s_d - s wrapped (rows theta, rho per line);
    s_d_dot: (2N,); L: (2N, 6) stacked interaction matrix at s, camera twist [w; v] in `camera`;
    J_t: (6, n_u) camera twist per controllable rate, or None when the controllable rates are
    the camera twist itself (the ideal camera plant); f_n, f_dn (N), f_dn_dot (N/s);
    line_ids: (N,) ids in [0, n_lines_max) of the lines in e_s, in order; vision_held: the
    features stopped updating (older than the core's ``vision_hold_s``), so every controller
    drops its e_s feedback (u_s = s_d_dot, the feed-forward only) and freezes its vision-side
    memory, while the force channel goes on: servoing on an image that no longer moves with
    the camera would integrate a stale error into the motion. rates_meas: (n_u,) the measured
    controllable rates in J_t's column order ([v_w m/s, yaw rate rad/s about world z, strain
    rates] for the model Jacobian), or None; only the rate action of
    ``HybridParams.compliant`` reads it.

    The arrays are read, never written: a step reuses what it derived from the very array
    objects it saw before (pseudo-inverses, sums, shaped errors; :mod:`tdacm.control.fastpath`),
    so an array must not be changed in place between steps (the core's are read-only).
    """

    dt: float
    e_s: Array
    s_d_dot: Array
    L: Array
    J_t: Array | None
    f_n: float
    f_dn: float
    f_dn_dot: float
    line_ids: tuple[int, ...]
    vision_held: bool = False
    rates_meas: Array | None = None

    def validate(self, n_lines_max: int) -> None:
        # the arrays' checks and sums are kept while they are the same objects (the core's
        # force loop passes the same ones between lines/state events; fastpath)
        a, j, r = _ARRAY_SUMS.get(
            (self.e_s, self.s_d_dot, self.L, self.J_t, self.rates_meas, self.line_ids,
             n_lines_max), lambda: self._array_sums(n_lines_max))
        if not self.dt > 0.0:
            raise ShapeError(f"expected dt > 0 s, got {self.dt}")
        total = a
        total += self.f_n + self.f_dn + self.f_dn_dot
        if j is not None:
            total += j
        if r is not None:
            total += r
        if not math.isfinite(total):
            raise NumericalError("controller inputs contain NaN or inf")

    def _array_sums(self, n_lines_max: int) -> tuple[float, float | None, float | None]:
        """The shape and id checks of :meth:`validate`, and the sums of (e_s, s_d_dot, L),
        J_t and rates_meas its finiteness test adds up (in its order)."""
        n = len(self.line_ids)
        if n == 0:
            raise ShapeError("expected at least one line, got none")
        if self.e_s.shape != (2 * n,) or self.s_d_dot.shape != (2 * n,):
            raise ShapeError(
                f"expected e_s and s_d_dot of shape ({2 * n},) for {n} lines, got "
                f"{self.e_s.shape} and {self.s_d_dot.shape}"
            )
        if self.L.shape != (2 * n, 6):
            raise ShapeError(f"expected L of shape ({2 * n}, 6), got {self.L.shape}")
        if self.J_t is not None and (self.J_t.ndim != 2 or self.J_t.shape[0] != 6):
            raise ShapeError(f"expected J_t of shape (6, n_u), got {self.J_t.shape}")
        ids = self.line_ids
        if len(set(ids)) != n or min(ids) < 0 or max(ids) >= n_lines_max:
            raise ShapeError(f"expected distinct line ids in [0, {n_lines_max}), got {ids}")
        a = float(np.sum(self.e_s) + np.sum(self.s_d_dot) + np.sum(self.L))
        j = None if self.J_t is None else float(np.sum(self.J_t))
        r = None if self.rates_meas is None else float(np.sum(self.rates_meas))
        return a, j, r


_ARRAY_SUMS: Last[tuple[float, float | None, float | None]] = Last()


@dataclass(frozen=True)
class ClosingHistory:
    """The commanded penetration of :mod:`tdacm.control.delay`: t (s, the sum of the steps'
    dt), X (m, the integral of Q V_cam), v (m/s, the last Q V_cam, held until the next step),
    past ((t, X) of earlier steps, oldest first, as far back as the loop delay)."""

    t: float = 0.0
    X: float = 0.0
    v: float = 0.0
    past: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class ControllerState:
    """Explicit controller memory, per line id where per line (2 rows per id).

    W_hat_s (n_phi_s, 2 n_lines_max), W_hat_f (n_phi_f,), int_e_s (2 n_lines_max,),
    int_e_f (N s), e_s_prev (2 n_lines_max,), e_s_prev_valid (n_lines_max,) bool,
    e_s_dot_filt (2 n_lines_max,), steps (count); closing: the loop-delay compensation's memory
    (untouched by the laws themselves).
    """

    W_hat_s: Array
    W_hat_f: Array
    int_e_s: Array
    int_e_f: float
    e_s_prev: Array
    e_s_prev_valid: Array
    e_s_dot_filt: Array
    steps: int = 0
    closing: ClosingHistory = field(default_factory=ClosingHistory)


@dataclass(frozen=True)
class ControlOutput:
    """q_dot_des (n_u,) controllable rates; V_cam_cmd (6,) [w; v] in `camera`; the errors, the
    estimates, lambda_1 (6,), the pseudo-inverse reports, the command parts and whether the
    controller saw contact; v_f (m/s): the force speed along Q the command carries
    (k_e_hat^-1 u_f + r_f, after the compliant option's approach cap)."""

    q_dot_des: Array
    V_cam_cmd: Array
    e_s: Array
    e_f: float
    Delta_hat_s: Array
    Delta_hat_f: float
    lambda_1: Array
    L_report: PinvReport
    J_report: PinvReport
    u_s: Array
    u_f: float
    r_f: float
    in_contact: bool
    v_f: float = 0.0

    @property
    def damped(self) -> bool:
        """Whether a damped pseudo-inverse applied to L or J_t in this step."""
        return self.L_report.damped or self.J_report.damped


@lru_cache(maxsize=256)
def _rows(line_ids: tuple[int, ...]) -> NDArray[np.intp]:
    """The rows (2N,) of the lines ``line_ids`` in the per-id state (read-only, shared)."""
    ids = np.asarray(line_ids, dtype=int)
    rows = np.stack([2 * ids, 2 * ids + 1], axis=1).ravel()
    rows.flags.writeable = False
    return rows


def compose(
    p: HybridParams, inp: ControlInputs, u_s: Array, u_f: float, r_f: float
) -> tuple[Array, Array, Array, PinvReport, PinvReport, Array]:
    """The shared structure of eq:final_control_law.

    Returns (q_dot_des, V_cam, lambda_1, L report, J_t report, Q L^+). With
    ``p.compliant``: the composition of :mod:`tdacm.control.compliant`. :func:`compose_full`
    also returns the force speed.
    """
    return compose_full(p, inp, u_s, u_f, r_f)[:6]


def compose_full(
    p: HybridParams, inp: ControlInputs, u_s: Array, u_f: float, r_f: float
) -> tuple[Array, Array, Array, PinvReport, PinvReport, Array, float]:
    """:func:`compose` plus the force speed v_f (m/s along Q) the command carries."""
    lt = _l_terms(p, inp.L)
    jt = _j_terms(p, inp.J_t)
    u_vis = lt.P @ u_s if p.vision_projection else u_s
    if p.compliant is not None:
        return _compose_compliant(p, p.compliant, inp, u_vis, u_f, r_f, lt, jt)
    Q, L_pinv = lt.Q, lt.L_pinv
    v_f = u_f / p.k_e_hat + r_f
    w = u_vis + lt.L_lam1 * v_f
    V_cam = L_pinv @ w
    if p.closing_speed_max > 0.0:
        closing = float(Q @ V_cam)  # m/s into the wall
        if closing > p.closing_speed_max:
            V_cam = V_cam * (p.closing_speed_max / closing)
    q_dot = V_cam if jt.J_pinv is None else jt.J_pinv @ V_cam
    return q_dot, V_cam, lt.lam1, lt.rep_L, jt.rep_J, lt.QLp, v_f


def _compose_compliant(
    p: HybridParams, c: CompliantParams, inp: ControlInputs, u_vis: Array, u_f: float, r_f: float,
    lt: _LTerms, jt: _JTerms,
) -> tuple[Array, Array, Array, PinvReport, PinvReport, Array, float]:
    """:func:`compose` with ``HybridParams.compliant`` (:mod:`tdacm.control.compliant`)."""
    Q, L_pinv, lam1, rep_L, J_pinv, rep_J = lt.Q, lt.L_pinv, lt.lam1, lt.rep_L, jt.J_pinv, jt.rep_J
    v_f = force_speed(c, u_f / p.k_e_hat + r_f, inp.f_n, p.contact_threshold)
    V_vis = L_pinv @ u_vis
    V_f = lt.Lp_L_lam1 * v_f
    V_cam = V_vis + V_f
    if p.closing_speed_max > 0.0:
        closing = float(Q @ V_cam)
        if closing > p.closing_speed_max:
            k = p.closing_speed_max / closing
            V_vis, V_f, V_cam = V_vis * k, V_f * k, V_cam * k
    if J_pinv is None or inp.J_t is None:  # the camera twist is the command: nothing to split
        return V_cam, V_cam, lam1, rep_L, rep_J, lt.QLp, v_f
    q_dot = split_rates(c, inp.J_t, J_pinv, V_vis, V_f, inp.rates_meas, jt.J_f_pinv)
    return q_dot, V_cam, lam1, rep_L, rep_J, lt.QLp, v_f


_IDENTITY_REPORT = PinvReport(sigma_min=1.0, sigma_max=1.0, damped=False, mu=0.0)

@dataclass(frozen=True)
class _LTerms:
    """What the composition needs of L (2N, 6) alone: Q (6,), L^+ (6, 2N), its report,
    lambda_1 (6,), the force projector P (2N, 2N), L lambda_1 (2N,), Q L^+ (2N,) and
    L^+ L lambda_1 (6,)."""

    Q: Array
    L_pinv: Array
    rep_L: PinvReport
    lam1: Array
    P: Array
    L_lam1: Array
    QLp: Array
    Lp_L_lam1: Array


@dataclass(frozen=True)
class _JTerms:
    """What it needs of J_t (6, n_u) alone: J_t^+ (or None for the camera twist), its report,
    and the compliant option's J_f^+ (J_t's force columns; None without the option)."""

    J_pinv: Array | None
    rep_J: PinvReport
    J_f_pinv: Array | None


# the service's force loop steps at 1 kHz on the same L and J_t arrays between lines or state
# updates (tdacm.control.core.Geometry), and L changes with the lines (30 Hz), J_t with the
# vehicle and arm state (100 Hz): one memo each (tdacm.control.fastpath)
_L_TERMS: Last[_LTerms] = Last()
_J_TERMS: Last[_JTerms] = Last()


def _l_terms(p: HybridParams, L: Array) -> _LTerms:
    def make() -> _LTerms:
        Q = np.asarray(p.Q, dtype=float)
        L_pinv, rep_L = damped_pinv(L, p.damping)
        lam1 = lambda_1(L, L_pinv, Q)
        P = force_projector(L, L_pinv, lam1, Q)
        L_lam1 = L @ lam1
        return _LTerms(Q, L_pinv, rep_L, lam1, P, L_lam1, Q @ L_pinv, L_pinv @ L_lam1)

    return _L_TERMS.get((L, p), make)


def _j_terms(p: HybridParams, J_t: Array | None) -> _JTerms:
    def make() -> _JTerms:
        if J_t is None:
            return _JTerms(None, _IDENTITY_REPORT, None)
        J_pinv, rep_J = damped_pinv(J_t, p.damping)
        J_f_pinv = None
        c = p.compliant
        if c is not None and J_t.ndim == 2 and max(c.force_cols) < J_t.shape[1]:
            J_f_pinv = pinv(J_t[:, list(c.force_cols)])  # np.linalg.pinv's, bit for bit
        return _JTerms(J_pinv, rep_J, J_f_pinv)

    return _J_TERMS.get((J_t, p), make)


Step = tuple[ControllerState, ControlOutput]


class HybridController(Protocol):
    """The interface every controller shares."""

    @property
    def params(self) -> HybridParams: ...

    def init_state(self) -> ControllerState: ...

    def step(self, state: ControllerState, inp: ControlInputs) -> Step: ...


def _empty_state(n_lines_max: int, n_phi_s: int = 1, n_phi_f: int = 1) -> ControllerState:
    m = 2 * n_lines_max
    return ControllerState(
        W_hat_s=np.zeros((n_phi_s, m)),
        W_hat_f=np.zeros(n_phi_f),
        int_e_s=np.zeros(m),
        int_e_f=0.0,
        e_s_prev=np.zeros(m),
        e_s_prev_valid=np.zeros(n_lines_max, dtype=bool),
        e_s_dot_filt=np.zeros(m),
    )


def _output(
    p: HybridParams, inp: ControlInputs, u_s: Array, u_f: float, r_f: float,
    D_s: Array, D_f: float, in_contact: bool,
) -> tuple[ControlOutput, Array]:
    q_dot, V_cam, lam1, rep_L, rep_J, QLp, v_f = compose_full(p, inp, u_s, u_f, r_f)
    out = ControlOutput(
        q_dot_des=q_dot, V_cam_cmd=V_cam, e_s=inp.e_s, e_f=inp.f_dn - inp.f_n, Delta_hat_s=D_s,
        Delta_hat_f=D_f, lambda_1=lam1, L_report=rep_L, J_report=rep_J, u_s=u_s, u_f=u_f,
        r_f=r_f, in_contact=in_contact, v_f=v_f,
    )
    return out, QLp


def _compose_compiled(
    p: HybridParams, inp: ControlInputs, u_s: Array, u_f: float, r_f: float
) -> tuple[Array, Array, Array, PinvReport, PinvReport, Array, float]:
    """:func:`compose_full` with its array arithmetic in one compiled call
    (``tdacm.control._kernels.compose_printed`` / ``compose_compliant``, bit for bit); the
    compliant option's rate action, the camera-twist plant with it and a J_f out of range take
    :func:`compose_full` itself."""
    lt = _l_terms(p, inp.L)
    jt = _j_terms(p, inp.J_t)
    c = p.compliant
    if c is None:
        v_f = u_f / p.k_e_hat + r_f
        V_cam = compose_printed(u_s, lt.P, p.vision_projection, lt.L_pinv, lt.L_lam1, v_f, lt.Q,
                                p.closing_speed_max)
        q_dot = V_cam if jt.J_pinv is None else jt.J_pinv @ V_cam
        return q_dot, V_cam, lt.lam1, lt.rep_L, jt.rep_J, lt.QLp, v_f
    if c.rate_gains or jt.J_pinv is None or jt.J_f_pinv is None or inp.J_t is None:
        return compose_full(p, inp, u_s, u_f, r_f)
    v_f = force_speed(c, u_f / p.k_e_hat + r_f, inp.f_n, p.contact_threshold)
    q_dot, V_cam = compose_compliant(u_s, lt.P, p.vision_projection, lt.L_pinv, lt.Lp_L_lam1, v_f,
                                     lt.Q, p.closing_speed_max, jt.J_pinv, jt.J_f_pinv,
                                     c.force_cols_array)
    return q_dot, V_cam, lt.lam1, lt.rep_L, jt.rep_J, lt.QLp, v_f


def _output_compiled(
    p: HybridParams, inp: ControlInputs, u_s: Array, u_f: float, r_f: float,
    D_s: Array, D_f: float, in_contact: bool,
) -> tuple[ControlOutput, Array]:
    """:func:`_output` through :func:`_compose_compiled`."""
    q_dot, V_cam, lam1, rep_L, rep_J, QLp, v_f = _compose_compiled(p, inp, u_s, u_f, r_f)
    out = ControlOutput(q_dot, V_cam, inp.e_s, inp.f_dn - inp.f_n, D_s, D_f, lam1, rep_L, rep_J,
                        u_s, u_f, r_f, in_contact, v_f)
    return out, QLp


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
        inp.validate(p.n_lines_max)
        rows = _rows(inp.line_ids)
        e_s = inp.e_s
        e_f = inp.f_dn - inp.f_n
        in_contact = inp.f_n > p.contact_threshold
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
class PDPI:
    """PD on the image error, PI on the normal force, in the shared hybrid structure
    (eq:final_control_law's)."""

    params: HybridParams = HybridParams()
    gains: PDPIGains = PDPIGains()
    name: str = "pd_pi"

    def init_state(self) -> ControllerState:
        return _empty_state(self.params.n_lines_max)

    def step(self, state: ControllerState, inp: ControlInputs) -> Step:
        p, g = self.params, self.gains
        inp.validate(p.n_lines_max)
        ids = np.asarray(inp.line_ids, dtype=int)
        rows = _rows(inp.line_ids)
        e_s = inp.e_s
        e_f = inp.f_dn - inp.f_n
        in_contact = inp.f_n > p.contact_threshold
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
class CISMC:
    """Cascaded integral sliding-mode controller (after Ahmadi et al. 2022): the force loop's
    command enters the vision loop through k_e_hat^-1 L lambda_1, as in the proposed law."""

    params: HybridParams = HybridParams()
    gains: CISMCGains = CISMCGains()
    name: str = "cismc"

    def init_state(self) -> ControllerState:
        return _empty_state(self.params.n_lines_max)

    def step(self, state: ControllerState, inp: ControlInputs) -> Step:
        p, g = self.params, self.gains
        inp.validate(p.n_lines_max)
        rows = _rows(inp.line_ids)
        e_s = inp.e_s
        e_f = inp.f_dn - inp.f_n
        in_contact = inp.f_n > p.contact_threshold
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
