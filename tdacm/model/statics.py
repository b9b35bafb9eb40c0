"""Static equilibrium of the arm on a fixed base: K q + D*0 = Q_gravity + Q_tendon + J^T W + Q_c.

Newton's method on the generalized force residual (compiled terms, central-difference tangent),
with load continuation for large deflections (the seed rod buckles below the paper's 2.5 N).
Renda et al. (2018) statics; the tip wrench W enters through the Jacobian of eq:jacobian_general.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tdacm import se3
from tdacm.errors import NumericalError, ShapeError
from tdacm.model import _kernels as kn
from tdacm.model import basis as bs
from tdacm.model.system import CoupledSystem
from tdacm.quat import R_to_quat

Array = NDArray[np.float64]
FD_STEP = 1e-7
"""relative central-difference step for the Newton tangent."""


@dataclass(frozen=True)
class StaticResult:
    """Equilibrium. q (n_q,); T_base_tip (4, 4) tip pose in arm_base; residual (N, N m) the
    infinity norm of the generalized force balance; iterations (Newton, all load steps);
    p (m) and f_n (N) of the wall contact; tensions (N) in the tendons."""

    q: Array
    T_base_tip: Array
    T_w_tip: Array
    residual: float
    iterations: int
    p: float
    f_n: float
    tensions: Array


def _residual(S: CoupledSystem, q: Array, p_u: Array, qt_u: Array, tensions: Array,
              W: Array, follower: bool, grav: Array, wall: Array) -> tuple[Array, Array]:
    zero6 = np.zeros(6)
    nq = S.n_q
    Ww = W
    if follower:
        g_tip = kn.arm_pass(kn.pose_matrix(p_u, qt_u), zero6, q, np.zeros(nq), S._g_us,
                            bs.XI_STAR, S.disc.H, S.disc.BZ, False)[0][-1]
        R = g_tip[:3, :3]
        Ww = np.concatenate([R @ W[:3], R @ W[3:]])
    _, F, _, _, _, _, info = kn.assemble(
        p_u, qt_u, zero6, q, np.zeros(nq), zero6, tensions, np.zeros_like(tensions), False, Ww,
        False, S._g_us, bs.XI_STAR, S.disc.H, S.disc.BZ, S.disc.Bn, S.disc.w, S._Ma, S._Mp,
        S._Mu, S._K, S._D, S._td, S.params.arm.tendon_stiffness, S._l0, grav, S._r_c,
        S._wall_o, S._wall_n, wall)
    return F[6:].copy(), info


def solve_statics(S: CoupledSystem, T_w_base: Array | None = None,
                  tensions: object = (0.0, 0.0, 0.0, 0.0), W_tip: object = (0.0,) * 6,
                  wrench_frame: str = "world", gravity: bool = True, contact: bool = True,
                  q0: object | None = None, load_steps: int | None = None, tol: float = 1e-11,
                  max_iter: int = 60) -> StaticResult:
    """Equilibrium q for given tendon tensions (N, >= 0), tip wrench W_tip (6,) [m; f] (N m, N)
    in world axes (wrench_frame='world', dead load) or in the tip frame ('tip', follower),
    gravity and wall contact. T_w_base (4, 4): arm base in world (default identity: the arm
    along world x). Raises NumericalError if Newton does not converge.
    """
    nq = S.n_q
    T_b = np.eye(4) if T_w_base is None else np.asarray(T_w_base, dtype=float)
    if T_b.shape != (4, 4):
        raise ShapeError(f"T_w_base: expected (4, 4), got {T_b.shape}")
    g_u = T_b @ se3.inv(S._g_us)
    p_u, qt_u = g_u[:3, 3].copy(), R_to_quat(g_u[:3, :3])
    ten = np.maximum(np.asarray(tensions, dtype=float), 0.0)
    if ten.shape != (S._td.shape[0],):
        raise ShapeError(f"tensions: expected {S._td.shape[0]} values, got {ten.shape}")
    W = np.asarray(W_tip, dtype=float)
    if W.shape != (6,):
        raise ShapeError(f"W_tip: expected (6,) [m; f], got {W.shape}")
    if wrench_frame not in ("world", "tip"):
        raise ShapeError(f"wrench_frame: expected 'world' or 'tip', got {wrench_frame!r}")
    follower = wrench_frame == "tip"
    grav_full = S._grav.copy() if gravity else np.zeros(3)
    wall = S._wall.copy()
    if not contact:
        wall[0] = 0.0
    q = np.zeros(nq) if q0 is None else np.asarray(q0, dtype=float).copy()
    if load_steps is None:
        EI = S.params.arm.EI
        L = S.params.arm.length
        load = (np.abs(W[3:]).max() * L * L + np.abs(W[:3]).max() * L) / EI
        load += float(np.max(ten, initial=0.0)) * S.params.arm.tendon_radius * L / EI
        load += S.params.arm.mass * np.linalg.norm(grav_full) * L * L / EI
        load_steps = int(np.clip(np.ceil(load / 0.5), 1, 40))
    iters = 0
    r = np.zeros(nq)
    info = np.zeros(1)
    for step in range(1, load_steps + 1):
        lam = step / load_steps
        args = (p_u, qt_u, lam * ten, lam * W, follower, lam * grav_full, wall)
        for _ in range(max_iter):
            r, info = _residual(S, q, *args)
            A = np.zeros((nq, nq))
            for j in range(nq):
                h = FD_STEP * max(1.0, abs(q[j]))
                dq = np.zeros(nq)
                dq[j] = h
                A[:, j] = (_residual(S, q + dq, *args)[0] - _residual(S, q - dq, *args)[0]) / (
                    2 * h)
            try:
                dq = np.asarray(-np.linalg.solve(A, r), dtype=np.float64)
            except np.linalg.LinAlgError as e:
                raise NumericalError(f"singular static tangent at load step {step}") from e
            # damped Newton: halve until the residual does not grow too much
            alpha = 1.0
            nr = np.abs(r).max()
            for _ in range(30):
                r_new = _residual(S, q + alpha * dq, *args)[0]
                if np.abs(r_new).max() <= max(nr, 1e-300) * (1.0 - 1e-4 * alpha) or \
                        np.abs(alpha * dq).max() < 1e-14:
                    break
                alpha *= 0.5
            q = q + alpha * dq
            iters += 1
            if np.abs(alpha * dq).max() < tol * (1.0 + np.abs(q).max()):
                break
        else:
            raise NumericalError(f"statics: Newton did not converge at load step {step}/"
                                 f"{load_steps}, residual {np.abs(r).max():.3e}")
    r, info = _residual(S, q, p_u, qt_u, ten, W, follower, grav_full, wall)
    g = kn.arm_pass(kn.pose_matrix(p_u, qt_u), np.zeros(6), q, np.zeros(nq), S._g_us,
                    bs.XI_STAR, S.disc.H, S.disc.BZ, False)[0]
    nt = S._td.shape[0]
    return StaticResult(q=q, T_base_tip=se3.inv(g[0]) @ g[-1], T_w_tip=g[-1],
                        residual=float(np.abs(r).max()), iterations=iters, p=float(info[0]),
                        f_n=float(info[1]), tensions=info[8:8 + nt].copy())
