"""Compiled implicit step of the GVS model (:mod:`tdacm.model._kernels` holds its terms): the
linearly-implicit integrator on the coupled UAV + arm, and its packed entry point, which takes
and returns the whole state as one float64 vector so that a step costs one call, one array
out and no Python-side copies (:meth:`tdacm.model.system.CoupledSystem.step`).

Plain numba functions on float64 arrays (``cache=True``); conventions as in
:mod:`tdacm.model._kernels`. The packed layout, n = n_q: [p_w_uav (3), quat_w_uav (4),
eta_uav (6), q (n), q_dot (n), thrust_torque (4), v_int (3), yaw_ref (1)].
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from tdacm.model._kernels import assemble, inner_loop
from tdacm.model._lie_kernels import exp_se3, quat_exp, quat_mul, quat_to_R, spd_solve

jit = njit(cache=True)


@jit
def step_kernel(p, qt, eta_u, q, qd, ctrl, v_cmd, r_cmd, tensions, disp, mode_disp, W_tip_w,
                dt, theta, fixed_base, uav_on, ilp,
                g_us, xi_star, H, BZ, Bn, w, Ma, Mp, Mu, K, D, td, k_t, l0,
                grav, r_c, wall_o, wall_n, wall):
    """One linearly-implicit step (FACTS, GVS integrator):
    (M + theta dt Dt + theta^2 dt^2 Kt) a = F - theta dt Kt nu;  nu_th = nu + theta dt a;
    nu' = nu + dt a; q' = q + dt q_dot_th; g_u' = g_u exp(dt eta_th) (quaternion on the group).
    theta = 1/2 is the linearised implicit midpoint rule; > 1/2 adds high-frequency damping.
    """
    na = q.shape[0]
    nv = 6 + na
    wrench_u = np.zeros(6)
    if uav_on:
        wrench_u[:3] = ctrl[1:4]
        wrench_u[5] = ctrl[0]
    M, F, Kt, Dt, _g, _J, info = assemble(p, qt, eta_u, q, qd, wrench_u, tensions, disp,
                                        mode_disp, W_tip_w, False, g_us, xi_star, H, BZ, Bn,
                                        w, Ma, Mp, Mu, K, D, td, k_t, l0, grav, r_c, wall_o,
                                        wall_n, wall)
    # the array expressions A = M + c1 Dt + c2 Kt, rhs = F - c1 Kt nu, nu_th = nu + c1 acc,
    # nu' = nu + dt acc, q' = q + dt q_dot_th element by element, in their order, into rows
    # of one allocation
    c1 = theta * dt
    c2 = (theta * dt) ** 2
    vec = np.empty((4, nv))
    nu = vec[0]
    rhs = vec[1]
    nu_th = vec[2]
    nu_new = vec[3]
    for i in range(6):
        nu[i] = eta_u[i]
    for i in range(na):
        nu[6 + i] = qd[i]
    A = np.empty((nv, nv))
    for i in range(nv):
        sk = 0.0
        for j in range(nv):
            A[i, j] = M[i, j] + c1 * Dt[i, j] + c2 * Kt[i, j]
            sk += Kt[i, j] * nu[j]
        rhs[i] = F[i] - c1 * sk
    acc = np.zeros(nv)
    if fixed_base:
        acc[6:] = spd_solve(np.ascontiguousarray(A[6:, 6:]), rhs[6:].copy())
    else:
        acc = spd_solve(A, rhs)
    for i in range(nv):
        nu_th[i] = nu[i] + c1 * acc[i]
        nu_new[i] = nu[i] + dt * acc[i]
    q_new = np.empty(na)
    for i in range(na):
        q_new[i] = q[i] + dt * nu_th[6 + i]
    if fixed_base:
        p_new = p.copy()
        qt_new = qt.copy()
        eta_new = np.zeros(6)
    else:
        e = exp_se3(dt * nu_th[:6])
        R = quat_to_R(qt)
        p_new = p + R @ np.ascontiguousarray(e[:3, 3])
        qt_new = quat_mul(qt, quat_exp(dt * nu_th[:3]))
        qt_new /= math.sqrt(np.dot(qt_new, qt_new))
        eta_new = nu_new[:6]
    ctrl_new = inner_loop(p, qt, eta_u, ctrl, v_cmd, r_cmd, ilp, grav, Mu, dt) if uav_on \
        else ctrl.copy()
    return p_new, qt_new, eta_new, q_new, nu_new[6:].copy(), ctrl_new, info


@jit
def step_into(x, out, v_cmd, r_cmd, tensions, disp, mode_disp, W_tip_w, dt, theta, fixed_base,
              uav_on, ilp, g_us, xi_star, H, BZ, Bn, w, Ma, Mp, Mu, K, D, td, k_t, l0, grav,
              r_c, wall_o, wall_n, wall):
    """:func:`step_kernel` from the packed state ``x`` into ``out`` (module doc; the same
    length, not aliased); returns whether its q, p_w_uav and q_dot are all finite."""
    na = (x.shape[0] - 21) // 2
    o = 13 + 2 * na
    p, qt, eta, q, qd, ctrl, _ = step_kernel(
        x[0:3], x[3:7], x[7:13], x[13:13 + na], x[13 + na:o], x[o:o + 8], v_cmd, r_cmd,
        tensions, disp, mode_disp, W_tip_w, dt, theta, fixed_base, uav_on, ilp, g_us, xi_star,
        H, BZ, Bn, w, Ma, Mp, Mu, K, D, td, k_t, l0, grav, r_c, wall_o, wall_n, wall)
    out[0:3] = p
    out[3:7] = qt
    out[7:13] = eta
    out[13:13 + na] = q
    out[13 + na:o] = qd
    out[o:o + 8] = ctrl
    ok = True
    for i in range(o):
        if i < 3 or i >= 13:
            ok = ok and math.isfinite(out[i])
    return ok


@jit
def unpack_consts(c, ofs, dims):
    """The step's constant arrays (ilp ... wall, in :func:`step_kernel`'s order, k_t a float)
    as views of the one vector ``c``: the i-th from c[ofs[i]:ofs[i + 1]], shaped by
    dims = [n_q, N (node steps), n_t, N of Bn]. One array crosses the call instead of twenty
    (a numba call costs about 80 ns an array argument)."""
    na, N, nt, NB = dims[0], dims[1], dims[2], dims[3]
    return (c[ofs[0]:ofs[1]], c[ofs[1]:ofs[2]].reshape((4, 4)), c[ofs[2]:ofs[3]],
            c[ofs[3]:ofs[4]], c[ofs[4]:ofs[5]].reshape((N, 2, 6, na)),
            c[ofs[5]:ofs[6]].reshape((NB, 6, na)), c[ofs[6]:ofs[7]], c[ofs[7]:ofs[8]],
            c[ofs[8]:ofs[9]], c[ofs[9]:ofs[10]], c[ofs[10]:ofs[11]].reshape((na, na)),
            c[ofs[11]:ofs[12]].reshape((na, na)), c[ofs[12]:ofs[13]].reshape((nt, 3)),
            c[ofs[13]], c[ofs[14]:ofs[15]], c[ofs[15]:ofs[16]], c[ofs[16]:ofs[17]],
            c[ofs[17]:ofs[18]], c[ofs[18]:ofs[19]], c[ofs[19]:ofs[20]])


@jit
def step_packed(x, v_cmd, r_cmd, tensions, disp, mode_disp, W_tip_w, dt, theta, fixed_base,
                uav_on, c, ofs, dims):
    """:func:`step_kernel` on the packed state ``x`` (module doc), the constants packed in
    ``c`` (:func:`unpack_consts`): returns (the next packed state, fresh; whether its q,
    p_w_uav and q_dot are all finite)."""
    out = np.empty(x.shape[0])
    ok = step_into(x, out, v_cmd, r_cmd, tensions, disp, mode_disp, W_tip_w, dt, theta,
                   fixed_base, uav_on, *unpack_consts(c, ofs, dims))
    return out, ok
