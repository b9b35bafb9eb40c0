"""Capability envelope: the static critical pushing load of the arm and of the whole chain.

The probe tip pushes on the frictionless wall (``WallParams``; the contact point at
``contact_offset`` in the tip frame: the probe lever and its offset from the arm axis). The push
P (N) is a dead force along the wall's inward normal -n, and every other load is the model's
own: gravity, the backbone's elastic and geometric terms, the tendons held by their motors, the
penalty contact and, for the chain, the UAV's inner loop at rest. For each P the static
equilibrium x*(P) is solved (Newton), and the tangent stiffness

    K_T(P) = -dR/dx (x*(P); P)        R: the model's generalized static force (kernels.assemble)

is taken by central differences of that residual. The critical load is the least contact force
f_n at which K_T stops being non-singular with the sign it has at P -> 0 (one real eigenvalue
crosses zero: a bifurcation or a limit point; for a symmetric K_T this is the loss of positive
definiteness). It is found by continuation in P and bisection on sign det K_T.

Two systems:

* ``"arm"``: the arm alone. The UAV is clamped in attitude and in the wall's plane; only its
  translation along the wall normal is free and carries the push P (force control: a limit
  point of f_n(d) counts as well as a bifurcation).
* ``"chain"``: the UAV free in all 6 degrees of freedom, held by its inner loop at rest
  (``_kernels.inner_loop`` at its steady state: the attitude loop with yaw_ref held, so the
  yaw stiffness is k_R = w_yaw^2 J_z; the velocity integrator acts as a position spring of
  m_est k_i). The push is the integrator's set-point: v_int = v_int0 - (p - p0) with
  m_est k_i v_int0 = P along -n.

The tendons are held by their motors (position hold, exact at steady state: the ODrive velocity
integrator): T_i = k_t max(0, pull_i - (l0_i - l_i(q))), with pull_i = T_pre / k_t on the
straight arm (``TendonDriveParams.preload``). Their stiffness k_t G^T G and the geometric term
T_i dG_i/dq enter through the residual (``tendons=False`` leaves them slack: the bare rod).

Tendon-null modes: with one tendon segment the first-order tendon lengths depend on the
integrals of the strains only (l_i ~ int nu_x - kappa_z d_y + kappa_y d_z dX), so every strain
field with those integrals zero (torsion, the S-shaped bends, extension redistributions) leaves
every tendon length unchanged: ``tendon_null_space``. Their critical load is that of K_T
restricted to null(G), Z^T K_T Z: the chain's limit with rigid tendons, which no tendon
stiffness or preload can exceed.

Pure numerics over ``tdacm.model``; deterministic. Units SI; f_n, P in N.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from tdacm.errors import NumericalError
from tdacm.model.params import SimParams
from tdacm.model.static_chain import (
    DEFAULT_PRELOAD,
    Array,
    Equilibrium,
    StaticChain,
    System,
    describe_null_space,
    tendon_null_space,
)

__all__ = ["DEFAULT_BASES", "DEFAULT_PRELOAD", "CriticalLoad", "Equilibrium", "StaticChain",
           "chain_critical_load", "critical_load", "describe_null_space", "tendon_null_space"]

DEFAULT_BASES = ("constant", "sections2", "sections3", "sections4", "sections6", "sections8")
"""Strain bases of the convergence study (N constant-strain sections; ``BasisParams.named``)."""
@dataclass(frozen=True)
class CriticalLoad:
    """Result of :func:`critical_load`. ``f_cr`` (N): contact force at the loss of stability
    (``math.inf`` if none up to ``P_max``); ``P_cr`` (N) the push there; ``kind``: the
    critical mode 'lateral' (off the loading plane: bend_z, torsion, UAV x, roll, yaw) or
    'in-plane', and 'bifurcation' (a real eigenvalue of K_T crosses zero on a path that goes
    on) or 'fold' (the path ends: no equilibrium beyond, a limit point); 'none';
    ``mode``: the critical eigenvector's largest components {coordinate label: share};
    ``f_null`` (N): the critical contact force of the tendon-null modes (K_T on null(G); the
    chain's limit with rigid tendons; ``math.inf`` if not reached before the path ends);
    ``null_share``: the share (0..1) of the critical mode that lies in the tendon-null space
    (1: no tendon stiffness resists it); ``bracket`` (N): the last stable and first unstable
    f_n; ``path``: (P, f_n, least real part of K_T's eigenvalues) along the continuation."""

    system: System
    basis: str
    f_cr: float
    P_cr: float
    kind: str
    mode: dict[str, float]
    f_null: float
    null_share: float
    bracket: tuple[float, float]
    path: tuple[tuple[float, float, float], ...] = field(repr=False)


def _stability(K: Array, Z: Array | None = None) -> tuple[float, float]:
    """(number of negative real eigenvalues, least real part) of K or of Z^T K Z.

    The count changes only where a real eigenvalue crosses zero (K singular: divergence);
    for a symmetric K it is the number of negative eigenvalues (Sylvester's inertia). A
    complex pair (the UAV loop's circulatory terms) does not count: K stays regular."""
    A = K if Z is None else Z.T @ K @ Z
    w = np.linalg.eigvals(A)
    real = np.abs(w.imag) <= 1e-7 * np.maximum(np.abs(w), 1e-300)
    return float(np.sum(real & (w.real < 0.0))), float(np.min(w.real))


def critical_load(params: SimParams, system: System = "chain", *, basis: str | None = None,
                  tendons: bool = True, preload: float = DEFAULT_PRELOAD, gravity: bool = True,
                  P_max: float = 12.0, dP: float = 0.25, rtol: float = 2e-3,
                  null_modes: bool = True) -> CriticalLoad:
    """Static critical pushing load of ``system`` ('arm' or 'chain', module doc).

    ``basis``: a ``BasisParams.named`` strain basis (None: the params' own); continuation in
    the push P from dP to P_max (N) in steps of dP, then bisection to a relative ``rtol``.
    ``null_modes``: also the critical load of K_T restricted to the tendon-null modes.
    """
    p = params.with_basis(basis) if basis else params
    ch = StaticChain(p, system, tendons=tendons, preload=preload, gravity=gravity)
    Z = ch.null_basis() if null_modes else None
    eq = _first(ch, min(dP, P_max) * 0.2)
    sign0, _ = _stability(eq.K)
    signz0 = _stability(eq.K, Z)[0] if Z is not None else 1.0
    if sign0 != 0:
        raise NumericalError(f"the {system} is not stable at P = {eq.P:.3g} N")
    c = _Continuation(ch, Z, eq, sign0, signz0)
    last, crit, P, stable_to_max = c.run(dP, P_max)
    null_lo, null_hi, path = c.null_lo, c.null_hi, c.path
    f_null = math.inf
    if stable_to_max:
        if null_hi is not None:
            f_null = _bisect_null(ch, Z, null_lo, null_hi, signz0, rtol)
        return CriticalLoad(system, basis or "params", math.inf, math.inf, "none", {}, f_null,
                            math.nan, (last.f_n, math.inf), tuple(path))
    # bisection between the last stable equilibrium and the first unstable (or missing) one
    lo, P_hi = last, (crit.P if crit is not None else P)
    hi_eq = crit
    while P_hi - lo.P > rtol * max(lo.P, 1e-3):
        Pm = 0.5 * (lo.P + P_hi)
        try:
            em = ch.solve(Pm, lo)
        except NumericalError:
            P_hi, hi_eq = Pm, None
            continue
        if _stability(em.K)[0] == sign0:
            lo = em
        else:
            P_hi, hi_eq = Pm, em
    K = lo.K if hi_eq is None else 0.5 * (lo.K + hi_eq.K)
    mode, kind, v = _mode(ch, K)
    share = math.nan
    if Z is not None:
        share = float(np.linalg.norm(Z.T @ v) / max(float(np.linalg.norm(v)), 1e-300))
    kind = f"{kind} {'fold' if hi_eq is None else 'bifurcation'}"
    f_hi = hi_eq.f_n if hi_eq is not None else math.nan
    f_cr = lo.f_n if hi_eq is None else 0.5 * (lo.f_n + hi_eq.f_n)
    if Z is not None:
        if null_hi is not None:
            f_null = _bisect_null(ch, Z, null_lo, null_hi, signz0, rtol)
        else:  # beyond the chain's own limit: continue on the null-restricted stiffness
            f_null = _null_beyond(ch, Z, lo, signz0, P_max, dP, rtol)
    if hi_eq is None and not math.isfinite(f_null) and share > 0.99:
        f_null = f_cr  # the fold's own mode is tendon-null: rigid tendons would not lift it
    return CriticalLoad(system, basis or "params", float(f_cr), float(0.5 * (lo.P + P_hi)),
                        kind, mode, float(f_null), share, (float(lo.f_n), float(f_hi)),
                        tuple(path))


class _Continuation:
    """The equilibrium path in P from ``eq`` in steps of dP: where the full tangent changes its
    sign of stability (``crit``), or no equilibrium is found near; on the way, the bracket of
    the null-restricted stability change (``null_lo``, ``null_hi``) and the path's
    (P, f_n, least eigenvalue) samples."""

    def __init__(self, ch: StaticChain, Z: Array | None, eq: Equilibrium, sign0: float,
                 signz0: float) -> None:
        self.ch, self.Z, self.eq, self.sign0, self.signz0 = ch, Z, eq, sign0, signz0
        self.path: list[tuple[float, float, float]] = [(eq.P, eq.f_n, _stability(eq.K)[1])]
        self.null_lo: Equilibrium | None = eq if Z is not None else None
        self.null_hi: Equilibrium | None = None

    def run(self, dP: float, P_max: float) -> tuple[Equilibrium, Equilibrium | None, float,
                                                     bool]:
        """``(last stable, first unstable or None, P reached, stable up to P_max)``."""
        last = self.eq
        P = dP * (math.floor(last.P / dP) + 1)
        while P_max + 1e-12 >= P:
            try:
                eq = self.ch.solve(P, last)
            except NumericalError:
                return last, None, P, False  # no equilibrium near: a limit point before P
            s, lam = _stability(eq.K)
            self.path.append((eq.P, eq.f_n, lam))
            if self.Z is not None and self.null_hi is None:
                if _stability(eq.K, self.Z)[0] == self.signz0:
                    self.null_lo = eq
                else:
                    self.null_hi = eq
            if s != self.sign0:
                return last, eq, P, False
            last = eq
            P += dP
        return last, None, P, True


def _first(ch: StaticChain, P0: float) -> Equilibrium:
    """The first equilibrium of the continuation. The UAV's attitude loop has no integrator,
    so a payload ahead of the CoM leaves a pitch error whose thrust tilt already pushes on the
    wall at P = 0 (about 1 N for ``experiment``); if the light push P0 finds no equilibrium
    from the straight arm, start from a pulling set-point (P < 0) that offsets that trim."""
    try:
        return ch.settle(P0)
    except NumericalError as first:
        for P in (-0.25, -0.5, -0.75, -1.0, -1.5, -2.0):
            try:
                eq = ch.settle(P)
            except NumericalError:
                continue
            if eq.f_n > 0.0:
                return eq
        raise first


def _bisect_null(ch: StaticChain, Z: Array | None, lo: Equilibrium | None,
                 hi: Equilibrium | None, sign0: float, rtol: float) -> float:
    if Z is None or lo is None or hi is None:
        raise ValueError("bisection needs a null basis and a bracket")
    while rtol * max(lo.P, 1e-3) < hi.P - lo.P:
        em = ch.solve(0.5 * (lo.P + hi.P), lo)
        if _stability(em.K, Z)[0] == sign0:
            lo = em
        else:
            hi = em
    return 0.5 * (lo.f_n + hi.f_n)


def _null_beyond(ch: StaticChain, Z: Array, start: Equilibrium, sign0: float, P_max: float,
                 dP: float, rtol: float) -> float:
    """The null-restricted critical load above the full system's own: the equilibrium path
    continues (Newton does not need stability), until the path ends or P_max."""
    lo = start
    P = start.P + dP
    while P_max + 1e-12 >= P:
        try:
            eq = ch.solve(P, lo)
        except NumericalError:
            return math.inf
        if _stability(eq.K, Z)[0] != sign0:
            return _bisect_null(ch, Z, lo, eq, sign0, rtol)
        lo = eq
        P += dP
    return math.inf


def _mode(ch: StaticChain, K: Array) -> tuple[dict[str, float], str, Array]:
    """The critical eigenvector's largest shares, whether it leaves the loading plane
    ('bifurcation') or not ('limit'), and the vector."""
    w, V = np.linalg.eig(K)
    v = np.real(V[:, int(np.argmin(np.abs(w)))])
    v = v / max(float(np.abs(v).max()), 1e-300)
    order = np.argsort(-np.abs(v))
    mode = {ch.labels[i]: round(float(v[i]), 4) for i in order[:6] if abs(v[i]) > 0.02}
    lateral = sum(float(v[i]) ** 2 for i, lab in enumerate(ch.labels)
                  if lab.split("[")[0] in ("bend_z", "torsion", "uav_x", "uav_roll", "uav_yaw"))
    kind = "lateral" if lateral > 0.5 * float(np.dot(v, v)) else "in-plane"
    return mode, kind, v


def chain_critical_load(params: SimParams | str, basis: str | None = "sections8",
                        preload: float = DEFAULT_PRELOAD) -> float:
    """The chain's static critical contact force (N) for a preset name or params, on a strain
    basis (default: the converged one of the envelope; module doc). For the supervisor's
    buckling guard and the force set-points."""
    p = SimParams.preset(params) if isinstance(params, str) else params
    return critical_load(p, "chain", basis=basis, preload=preload, null_modes=False).f_cr
