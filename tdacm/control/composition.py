"""The shared composition of eq:final_control_law, V_cam = L^+ (P u_s + L lambda_1 (k_e_hat^-1 u_f
+ r_f)), q_dot_des = J_t^+ V_cam (module doc of :mod:`tdacm.control.laws`), in numpy
(:func:`compose_full`) and compiled (:func:`_compose_compiled`, bit for bit), with the terms of L
and J_t it keeps between steps on the same arrays (:mod:`tdacm.control.fastpath`) and the
helpers the laws build their state and output with.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from tdacm.control._kernels import compose_compliant, compose_printed
from tdacm.control.compliant import CompliantParams, force_speed, split_rates
from tdacm.control.fastpath import Last
from tdacm.control.law_types import ControlInputs, ControllerState, ControlOutput, HybridParams
from tdacm.control.linalg import (
    PinvReport,
    damped_pinv,
    force_projector,
    lambda_1,
    pinv,
)

Array = NDArray[np.float64]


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
