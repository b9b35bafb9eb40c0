"""The static chain: the generalized static force R(x; P) of the arm or the whole chain pushing
on the wall, its equilibria x*(P) (Newton) and the tangent stiffness K_T = -dR/dx.

The model, the two systems ("arm", "chain"), the tendons held by their motors and the
tendon-null modes are described in :mod:`tdacm.model.envelope`, which searches these equilibria
for the critical load. Pure numerics over ``tdacm.model``; deterministic. Units SI.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from tdacm.errors import ConfigError, NumericalError
from tdacm.model import _kernels as kn
from tdacm.model import _lie_kernels as lk
from tdacm.model import basis as bs
from tdacm.model.params import SimParams
from tdacm.model.system import CoupledSystem

Array = NDArray[np.float64]
System = Literal["arm", "chain"]

DEFAULT_PRELOAD = 0.5
"""N: ``tdacm.actuators.TendonDriveParams().preload``, the sim's tendon drive (not imported:
tdacm.actuators imports the model)."""
FD_STEP = 1e-6
"""central-difference step of the tangent (rad, m, basis units)."""
SLACK_WIDTH = 2e-6
"""m: smoothing of the tendon slack, k_t max(0, e) -> k_t w log(1 + exp(e / w)) (at most
k_t w ln 2 = 3 mN off at k_t = 2000 N/m)."""
_RES_TOL = 1e-10
"""N, N m: the equilibrium's residual (the FD tangent limits Newton's rate below it)."""
_UAV_LOOP_DT = 1.0
"""s: a step long enough that the inner loop's motor lag has settled (exp(-dt/tau) = 0)."""


@dataclass(frozen=True)
class Equilibrium:
    """A static equilibrium under the push ``P`` (N): UAV position ``p`` (3,) m world and
    quaternion ``quat`` (4,) xyzw, strains ``q``, contact force ``f_n`` (N) and depth ``p_c`` (m),
    tendon tensions (N), the tangent stiffness ``K`` (n, n) over the free coordinates (SI per
    coordinate), and ``sign``, ``logdet`` of det K."""

    P: float
    p: Array
    quat: Array
    q: Array
    f_n: float
    p_c: float
    tensions: Array
    K: Array
    sign: float
    logdet: float


class StaticChain:
    """The static residual R(x; P) and its tangent for one system (module doc).

    ``x`` = [dp (3, m, world), dtheta (3, rad, body), q] for the chain and [d (m, along -n), q]
    for the arm; poses are updated on the group, p <- p + dp, R <- R exp(dtheta).
    """

    def __init__(self, params: SimParams, system: System = "chain", *, tendons: bool = True,
                 preload: float = DEFAULT_PRELOAD, gravity: bool = True) -> None:
        if system not in ("arm", "chain"):
            raise ConfigError(f"expected system 'arm' or 'chain', got {system!r}")
        if not params.wall.enabled:
            raise ConfigError("the envelope needs the wall: params.wall.enabled is false")
        if params.wall.mu != 0.0:
            raise ConfigError(f"the envelope assumes a frictionless wall, got mu = "
                              f"{params.wall.mu}")
        if tendons and not preload > 0.0:
            raise ConfigError(f"expected a tendon preload > 0 N, got {preload}")
        self.params = params
        self.system = system
        self.S = CoupledSystem(params)
        S = self.S
        self.n_q = S.n_q
        self.tendons = tendons
        self.preload = preload
        self._n = np.asarray(params.wall.normal, dtype=float)
        self._grav = S._grav.copy() if gravity else np.zeros(3)
        self._no_wall = S._wall.copy()
        self._no_wall[0] = 0.0
        self._k_e = params.wall.k_e
        nt = S._td.shape[0]
        self._pull = np.full(nt, preload / params.arm.tendon_stiffness)
        il = params.uav.inner_loop
        self.m_est = il.mass_estimate if il.mass_estimate is not None else (
            params.uav.mass + params.arm.mass)
        self.k_i = il.vel_integral
        if system == "chain" and not self.k_i > 0.0:
            raise ConfigError("the chain's push is the velocity integrator's set-point: "
                              "expected inner_loop.vel_integral > 0")
        # start: straight arm, UAV level facing the wall, contact point on the wall
        s0 = S.initial_state(p_w_uav=(0.0, 0.0, 0.0), yaw=self._yaw_facing())
        x_c = S.pose(s0, "contact")[:3, 3]
        gap = float(np.dot(self._n, x_c - np.asarray(params.wall.point)))
        self.p0 = -gap * self._n  # the UAV position that puts the contact point on the wall
        self.quat0 = np.array(s0.quat_w_uav)
        self.yaw_ref = float(s0.yaw_ref)
        self.labels: tuple[str, ...] = (
            ("uav_x", "uav_y", "uav_z", "uav_roll", "uav_pitch", "uav_yaw")
            if system == "chain" else ("uav_push",)) + tuple(S.labels)
        self.n_base = 6 if system == "chain" else 1

    def _yaw_facing(self) -> float:
        """Yaw (rad) that points the uav x axis (the arm) along -n, into the wall."""
        d = -self._n
        if math.hypot(d[0], d[1]) < 1e-9:
            raise ConfigError("the envelope expects a wall normal with a horizontal component")
        return math.atan2(d[1], d[0])

    # ------------------------------------------------------------------ residual
    def pose(self, x: Array, p_base: Array, quat_base: Array) -> tuple[Array, Array]:
        """UAV (position, quaternion) of the coordinates x about a base pose."""
        if self.system == "arm":
            return p_base - x[0] * self._n, quat_base
        qt = lk.quat_mul(quat_base, lk.quat_exp(x[3:6]))
        return p_base + x[0:3], qt / np.linalg.norm(qt)

    def residual(self, x: Array, P: float, p_base: Array, quat_base: Array) -> tuple[Array,
                                                                                     Array]:
        """(R (n,), info) at coordinates x: the generalized static force on the free
        coordinates (N, N m, basis units), the model's ``assemble`` info vector."""
        S = self.S
        nq = self.n_q
        p, qt = self.pose(x, p_base, quat_base)
        q = x[self.n_base:]
        wrench = np.zeros(6)
        if self.system == "chain":
            v_int = (P / (self.m_est * self.k_i)) * (-self._n) - (p - self.p0)
            ctrl = np.concatenate([np.zeros(4), v_int, [self.yaw_ref]])
            out = kn.inner_loop(p, qt, np.zeros(6), ctrl, np.zeros(3), 0.0, S._ilp, self._grav,
                                S._Mu, _UAV_LOOP_DT)
            wrench[:3] = out[1:4]
            wrench[5] = out[0]
        # tendons held by their motors: T = k_t max(0, pull - (l0 - l(q))), the max smoothed
        # over SLACK_WIDTH so that Newton and the FD tangent see no kink where one goes slack
        T = np.zeros_like(self._pull)
        if self.tendons:
            lens, _ = kn.tendon_terms(q, bs.XI_STAR, S.disc.Bn, S.disc.w, S._td)
            e = (self._pull - (S._l0 - lens)) / SLACK_WIDTH
            T = self.params.arm.tendon_stiffness * SLACK_WIDTH * np.logaddexp(0.0, e)
        _, F, _, _, g, J, info = kn.assemble(
            p, qt, np.zeros(6), q, np.zeros(nq), wrench, T, np.zeros_like(T),
            False, np.zeros(6), False, S._g_us, bs.XI_STAR, S.disc.H, S.disc.BZ, S.disc.Bn,
            S.disc.w, S._Ma, S._Mp, S._Mu, S._K, S._D, S._td, self.params.arm.tendon_stiffness,
            S._l0, self._grav, S._r_c, S._wall_o, S._wall_n, self._no_wall)
        # the wall: the model's penalty k_e p along n at the contact point, kept bilateral so
        # that Newton may cross p = 0 (the envelope follows the compressive branch, f_n > 0)
        Rt = g[-1][:3, :3]
        x_c = g[-1][:3, 3] + Rt @ S._r_c
        depth = float(np.dot(self._n, S._wall_o - x_c))
        Jl = J[-1][3:] + np.cross(J[-1][:3].T, S._r_c).T  # contact point velocity, tip axes
        F = F + (self._k_e * depth) * (Jl.T @ (Rt.T @ self._n))
        info[0], info[1] = depth, self._k_e * depth
        if self.system == "chain":
            R = np.empty(6 + nq)
            R[0:3] = kn.quat_to_R(qt) @ F[3:6]  # body force -> world, per dp (world)
            R[3:6] = F[0:3]
            R[6:] = F[6:]
            return R, info
        R = np.empty(1 + nq)
        # the push along -n, and the generalized force along that translation (world -n)
        R[0] = P + float(np.dot(kn.quat_to_R(qt) @ F[3:6], -self._n))
        R[1:] = F[6:]
        return R, info

    def tangent(self, x: Array, P: float, p_base: Array, quat_base: Array) -> Array:
        """K_T = -dR/dx (n, n) by central differences."""
        n = x.size
        K = np.empty((n, n))
        for j in range(n):
            h = FD_STEP * max(1.0, abs(float(x[j])))
            e = np.zeros(n)
            e[j] = h
            K[:, j] = -(self.residual(x + e, P, p_base, quat_base)[0]
                        - self.residual(x - e, P, p_base, quat_base)[0]) / (2.0 * h)
        return K

    # ----------------------------------------------------------------- equilibrium
    def initial(self) -> Equilibrium:
        """The unloaded state: straight arm touching the wall, P = 0 (K not evaluated)."""
        nt = self.S._td.shape[0]
        return Equilibrium(0.0, self.p0.copy(), self.quat0.copy(), np.zeros(self.n_q), 0.0,
                           0.0, np.zeros(nt), np.zeros((0, 0)), 1.0, 0.0)

    def settle(self, P: float) -> Equilibrium:
        """The equilibrium under a small push P from the straight arm, with the weight
        applied in steps when one step is too much for Newton (a heavy tip payload)."""
        try:
            return self.solve(P, self.initial())
        except NumericalError:
            pass
        grav = self._grav.copy()
        eq = self.initial()
        try:
            for s in np.linspace(0.1, 1.0, 10):
                self._grav = grav * s
                eq = self.solve(P, eq)
        finally:
            self._grav = grav
        return self.solve(P, eq)

    def solve(self, P: float, start: Equilibrium, tol: float = 1e-10,
              max_iter: int = 40, growth: float = 30.0) -> Equilibrium:
        """Static equilibrium under the push P (N) by Newton from ``start``. Raises
        NumericalError when it does not converge (past a limit point there is none nearby)."""
        p_b, qt_b = np.array(start.p), np.array(start.quat)
        x = np.zeros(self.n_base + self.n_q)
        x[self.n_base:] = start.q
        for _ in range(max_iter):
            r, _ = self.residual(x, P, p_b, qt_b)
            K = self.tangent(x, P, p_b, qt_b)
            try:
                dx = np.linalg.solve(K, r)
            except np.linalg.LinAlgError as e:
                raise NumericalError(f"singular tangent at P = {P:.4g} N") from e
            alpha, nr = 1.0, float(np.abs(r).max())
            for _ in range(8):  # damped Newton: no step that multiplies the residual by > growth
                if float(np.abs(self.residual(x + alpha * dx, P, p_b, qt_b)[0]).max()) <= \
                        growth * max(nr, 1e-9):
                    break
                alpha *= 0.5
            x = x + alpha * dx
            # re-centre the pose on the group so x stays small
            p_b, qt_b = self.pose(x, p_b, qt_b)
            x[: self.n_base] = 0.0
            if float(np.abs(alpha * dx).max()) < tol * (1.0 + float(np.abs(x).max())) or \
                    float(np.abs(self.residual(x, P, p_b, qt_b)[0]).max()) < _RES_TOL * (1.0 + P):
                break
        else:
            raise NumericalError(f"envelope statics: Newton did not converge at P = {P:.4g} N")
        r, info = self.residual(x, P, p_b, qt_b)
        if float(np.abs(r).max()) > 1e3 * _RES_TOL * (1.0 + P):
            raise NumericalError(f"envelope statics: residual {np.abs(r).max():.3e} at "
                                 f"P = {P:.4g} N")
        K = self.tangent(x, P, p_b, qt_b)
        sign, logdet = np.linalg.slogdet(K)
        nt = self.S._td.shape[0]
        return Equilibrium(P, p_b, qt_b, x[self.n_base:].copy(), float(info[1]),
                           float(info[0]), info[8:8 + nt].copy(), K, float(sign), float(logdet))

    # ------------------------------------------------------------------ null space
    def null_basis(self) -> Array:
        """(n, m) orthonormal basis of the free coordinates whose first-order tendon lengths
        do not change: the base coordinates and null(G) of the strains."""
        Zq = tendon_null_space(self.S)
        n = self.n_base + self.n_q
        Z = np.zeros((n, self.n_base + Zq.shape[1]))
        Z[: self.n_base, : self.n_base] = np.eye(self.n_base)
        Z[self.n_base:, self.n_base:] = Zq
        return Z


def tendon_null_space(S: CoupledSystem, q: object | None = None, rtol: float = 1e-9) -> Array:
    """(n_q, m) orthonormal basis of null(G), G = dl/dq (n_t, n_q) the tendon-length Jacobian
    at q (default: the straight arm): the strain modes no tendon can resist."""
    G = S.tendon_jacobian(np.zeros(S.n_q) if q is None else q)
    _, sv, Vt = np.linalg.svd(G)
    rank = int(np.sum(sv > rtol * max(float(sv.max(initial=0.0)), 1e-300)))
    return np.ascontiguousarray(Vt[rank:].T)


def describe_null_space(S: CoupledSystem) -> dict[str, int]:
    """How many independent tendon-null modes live on each strain (``STRAIN_NAMES``)."""
    out: dict[str, int] = {}
    for strain in dict.fromkeys(lab.split("[")[0] for lab in S.labels):
        idx = [i for i, lab in enumerate(S.labels) if lab.split("[")[0] == strain]
        # modes that live on this strain alone: dim null(G restricted to its coordinates)
        Gs = S.tendon_jacobian(np.zeros(S.n_q))[:, idx]
        sv = np.linalg.svd(Gs, compute_uv=False)
        rank = int(np.sum(sv > 1e-9 * max(float(sv.max(initial=0.0)), 1e-300)))
        out[strain] = len(idx) - rank
    return out
