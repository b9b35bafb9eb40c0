"""Compiled core of the GVS model: kinematics pass, generalized terms, one implicit step.

Everything here is a plain function over float64 arrays, compiled by numba (``cache=True``).
With ``NUMBA_DISABLE_JIT=1`` the very same source runs as pure numpy; the tests run that path in a
subprocess and compare it with the compiled one.

Conventions: twists/wrenches [angular; linear]; the backbone runs along the local x axis; body
(local) Jacobians; generalized velocity nu = [eta_u (UAV body twist, 6); q_dot (n_a)].
Sources: Renda et al. (2018) "Discrete Cosserat approach" / GVS; SoRoSim (Mathew et al. 2022);
paper eq:twist_SE3 and eq:jacobian_general; Magnus 4th order (Zanna) between nodes.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from tdacm.model._lie_kernels import (
    SQRT3_12,
    Adinv_apply,
    T_apply,
    Tdot_apply,
    _dtcoef,
    _tcoef,
    ad_apply,
    exp_se3_Rp_into,
    mtv,
    mv,
    pose_matrix,
    quat_to_R,
)
from tdacm.model._terms_kernels import contact_terms, mass_and_bias, tendon_terms

jit = njit(cache=True)



@jit
def arm_pass(g_w_u: np.ndarray, eta_u: np.ndarray, q: np.ndarray, qd: np.ndarray,
             g_us: np.ndarray, xi_star: np.ndarray, H: np.ndarray, BZ: np.ndarray,
             with_jdot: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                       np.ndarray]:
    """Forward recursion over the N+1 nodes (node 0 = arm base): paper eq:twist_SE3,
    eq:jacobian_general, with the Zanna step Omega = H/2 (xi1 + xi2) + sqrt3 H^2/12 ad_xi1 xi2:
    g_k = g_{k-1} exp(Omega), J_k = Ad_exp(Omega)^-1 J_{k-1} + [0, T(-Omega) dOmega/dq],
    J_dot nu by the same recursion on vectors. Returns g (N+1, 4, 4) world, J (N+1, 6, nv) body
    Jacobians w.r.t. nu, Jd (N+1, 6, nv) their time derivatives (zeros unless with_jdot),
    eta (N+1, 6) body twists and Jdnu (N+1, 6) = J_dot nu.

    Size rule: one function on purpose. It is the innermost loop of every model evaluation (N
    node steps per call, several calls per simulation step): the sixteen scratch vectors are
    allocated once and reused across the nodes, and each node's step reads and writes most of
    them. Split into per-node helpers, they would travel through every call or be reallocated
    per node; the recursion's parts are marked by comments instead.
    """
    na = q.shape[0]
    nv = 6 + na
    N = H.shape[0]
    nu = np.zeros(nv)
    for i in range(6):
        nu[i] = eta_u[i]
    for i in range(na):
        nu[6 + i] = qd[i]
    g = np.zeros((N + 1, 4, 4))
    J = np.zeros((N + 1, 6, nv))
    Jd = np.zeros((N + 1, 6, nv))
    eta = np.zeros((N + 1, 6))
    Jdnu = np.zeros((N + 1, 6))
    g[0] = g_w_u @ g_us
    Rs = np.ascontiguousarray(g_us[:3, :3])
    ps = g_us[:3, 3].copy()
    col = np.empty(6)
    out = np.empty(6)
    for j in range(6):
        col[:] = 0.0
        col[j] = 1.0
        Adinv_apply(Rs, ps, col, out)
        J[0, :, j] = out
    for i in range(6):
        s = 0.0
        for j in range(nv):
            s += J[0, i, j] * nu[j]
        eta[0, i] = s
    # the scratch vectors: rows of one allocation (numba allocates per array, not per view)
    scr = np.empty((24, 6))
    sc = scr[0:8]
    xi1 = scr[8]
    cb1 = scr[9]
    cb2 = scr[10]
    xi2 = scr[11]
    xi1d = scr[12]
    xi2d = scr[13]
    Om = scr[14]
    nOm = scr[15]
    nOmd = scr[16]
    tmp = scr[17]
    tmp2 = scr[18]
    cT = scr[19, 0:4]
    dT = scr[20, 0:4]
    Aeta = scr[21]
    delta = scr[22]
    dOm = np.empty((6, na))
    m3 = np.empty((4, 3, 3))  # exp's W, W^2, R, V
    R = m3[2]
    pv = scr[23, 0:3]
    gk = np.eye(4)
    for k in range(1, N + 1):
        h = H[k - 1]
        B1 = BZ[k - 1, 0]
        B2 = BZ[k - 1, 1]
        for i in range(6):
            s1 = xi_star[i]
            s2 = xi_star[i]
            d1 = 0.0
            d2 = 0.0
            for j in range(na):
                s1 += B1[i, j] * q[j]
                s2 += B2[i, j] * q[j]
                d1 += B1[i, j] * qd[j]
                d2 += B2[i, j] * qd[j]
            xi1[i] = s1
            xi2[i] = s2
            xi1d[i] = d1
            xi2d[i] = d2
        c = SQRT3_12 * h * h
        ad_apply(xi1, xi2, tmp)
        for i in range(6):
            Om[i] = 0.5 * h * (xi1[i] + xi2[i]) + c * tmp[i]
            nOm[i] = -Om[i]
        for j in range(na):
            for i in range(6):
                cb1[i] = B1[i, j]
                cb2[i] = B2[i, j]
            ad_apply(xi1, cb2, tmp)
            ad_apply(xi2, cb1, tmp2)
            for i in range(6):
                dOm[i, j] = 0.5 * h * (B1[i, j] + B2[i, j]) + c * (tmp[i] - tmp2[i])
        for i in range(6):
            s = 0.0
            for j in range(na):
                s += dOm[i, j] * qd[j]
            nOmd[i] = -s
        exp_se3_Rp_into(Om, m3[0], m3[1], R, m3[3], pv)
        gk[:3, :3] = R
        gk[:3, 3] = pv
        np.dot(g[k - 1], gk, g[k])  # the product g[k - 1] @ gk, BLAS, into g[k]
        t = math.sqrt(Om[0] ** 2 + Om[1] ** 2 + Om[2] ** 2)
        c1, c2, c3, c4 = _tcoef(t)
        cT[0] = c1
        cT[1] = c2
        cT[2] = c3
        cT[3] = c4
        # J_k = Ad^-1 J_{k-1} + [0, T(-Om) dOm]
        for j in range(nv):
            for i in range(6):
                col[i] = J[k - 1, i, j]
            Adinv_apply(R, pv, col, out)
            for i in range(6):
                J[k, i, j] = out[i]
        Adinv_apply(R, pv, eta[k - 1], Aeta)
        for j in range(na):
            for i in range(6):
                col[i] = dOm[i, j]
            T_apply(cT, nOm, col, out, sc)
            for i in range(6):
                J[k, i, 6 + j] += out[i]
        # delta = T(-Om) Om_dot: relative body twist of node k w.r.t. node k-1
        for i in range(6):
            tmp[i] = -nOmd[i]
        T_apply(cT, nOm, tmp, delta, sc)
        for i in range(6):
            eta[k, i] = Aeta[i] + delta[i]
        # J_dot nu: Ad^-1 Jdnu_{k-1} + ad_eta_k delta + Tdot(-Om) Om_dot + T(-Om) dOm_dot q_dot
        d1_, d2_, d3_, d4_ = _dtcoef(t)
        wd = nOm[0] * nOmd[0] + nOm[1] * nOmd[1] + nOm[2] * nOmd[2]
        dT[0] = wd * d1_
        dT[1] = wd * d2_
        dT[2] = wd * d3_
        dT[3] = wd * d4_
        Adinv_apply(R, pv, Jdnu[k - 1], out)
        ad_apply(eta[k], delta, tmp)
        for i in range(6):
            Jdnu[k, i] = out[i] + tmp[i]
        for i in range(6):
            tmp2[i] = -nOmd[i]
        Tdot_apply(cT, dT, nOm, nOmd, tmp2, out, sc)
        for i in range(6):
            Jdnu[k, i] += out[i]
        ad_apply(xi1d, xi2d, tmp)
        for i in range(6):
            tmp[i] *= 2.0 * c
        T_apply(cT, nOm, tmp, out, sc)
        for i in range(6):
            Jdnu[k, i] += out[i]
        if with_jdot:
            # Jd_k = Ad^-1 Jd_{k-1} - ad_delta Ad^-1 J_{k-1} + [0, Tdot dOm + T dOm_dot]
            for j in range(nv):
                for i in range(6):
                    col[i] = Jd[k - 1, i, j]
                    cb1[i] = J[k - 1, i, j]
                Adinv_apply(R, pv, col, out)
                Adinv_apply(R, pv, cb1, tmp)
                ad_apply(delta, tmp, tmp2)
                for i in range(6):
                    Jd[k, i, j] = out[i] - tmp2[i]
            for j in range(na):
                for i in range(6):
                    col[i] = dOm[i, j]
                    cb1[i] = B1[i, j]
                    cb2[i] = B2[i, j]
                Tdot_apply(cT, dT, nOm, nOmd, col, out, sc)
                ad_apply(xi1d, cb2, tmp)
                ad_apply(xi2d, cb1, tmp2)
                for i in range(6):
                    tmp[i] = c * (tmp[i] - tmp2[i])
                T_apply(cT, nOm, tmp, tmp2, sc)
                for i in range(6):
                    Jd[k, i, 6 + j] += out[i] + tmp2[i]
    return g, J, Jd, eta, Jdnu


@jit
def _tendon_forces(q: np.ndarray, xi_star: np.ndarray, Bn: np.ndarray, w: np.ndarray,
                   td: np.ndarray, tensions: np.ndarray, disp: np.ndarray, mode_disp: bool,
                   k_t: float, l0: np.ndarray, F: np.ndarray,
                   Kt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The tendons' generalized force, subtracted from F (in place), and in displacement mode
    their stiffness added to Kt; returns (lengths, tensions) (nt,) m, N. A tendon pulls only:
    in displacement mode its tension is k_t times its stretch, zero when slack."""
    na = q.shape[0]
    nt = td.shape[0]
    lens, G = tendon_terms(q, xi_star, Bn, w, td)
    T = np.zeros(nt)
    for i in range(nt):
        if mode_disp:
            stretch = disp[i] + lens[i] - l0[i]
            if stretch > 0.0:
                T[i] = k_t * stretch
                for a in range(na):
                    for b in range(na):
                        Kt[6 + a, 6 + b] += k_t * G[i, a] * G[i, b]
        else:
            T[i] = max(tensions[i], 0.0)
    Qt = mtv(G, T)
    for i in range(na):
        F[6 + i] -= Qt[i]
    return lens, T


@jit
def _wall_forces(g: np.ndarray, J: np.ndarray, nu: np.ndarray, r_c: np.ndarray,
                 wall_o: np.ndarray, wall_n: np.ndarray, wall: np.ndarray, F: np.ndarray,
                 Kt: np.ndarray, Dt: np.ndarray, info: np.ndarray) -> None:
    """The wall's contact at the tip point r_c (and, with wall[5] > 0.5, at every backbone node
    inside the wall) added to F, Kt, Dt in place; info[0:5] = [p, f_n, f_w] of the tip contact
    (what the F/T sensor sees) and info[7] the contact energy."""
    Qc, Kc, Dc, pc, f_n, f_w = contact_terms(g[-1], J[-1], nu, r_c, wall_o, wall_n,
                                             wall[1], wall[2], wall[3], wall[4])
    F += Qc
    Kt += Kc
    Dt += Dc
    info[0] = pc
    info[1] = f_n
    info[2:5] = f_w
    if pc > 0.0:
        info[7] = 0.5 * wall[1] * pc * pc
    if wall[5] > 0.5:
        zero3 = np.zeros(3)
        for k in range(1, J.shape[0] - 1):  # the tip is the contact point above
            xk = g[k, :3, 3]
            pk = (wall_n[0] * (wall_o[0] - xk[0]) + wall_n[1] * (wall_o[1] - xk[1])
                  + wall_n[2] * (wall_o[2] - xk[2]))
            if pk <= 0.0:
                continue
            Qc, Kc, Dc, pk, _, _ = contact_terms(g[k], J[k], nu, zero3, wall_o, wall_n,
                                                 wall[1], wall[2], wall[3], wall[4])
            F += Qc
            Kt += Kc
            Dt += Dc
            info[7] += 0.5 * wall[1] * pk * pk


@jit
def assemble(p: np.ndarray, qt: np.ndarray, eta_u: np.ndarray, q: np.ndarray,
             qd: np.ndarray, wrench_u: np.ndarray, tensions: np.ndarray, disp: np.ndarray,
             mode_disp: bool, W_tip_w: np.ndarray, with_jdot: bool,
             g_us: np.ndarray, xi_star: np.ndarray, H: np.ndarray, BZ: np.ndarray,
             Bn: np.ndarray, w: np.ndarray, Ma: np.ndarray, Mp: np.ndarray, Mu: np.ndarray,
             K: np.ndarray, D: np.ndarray, td: np.ndarray, k_t: float, l0: np.ndarray,
             grav: np.ndarray, r_c: np.ndarray, wall_o: np.ndarray, wall_n: np.ndarray,
             wall: np.ndarray):
    """All generalized terms at one state. Returns (M, F, Kt, Dt, g, J, info) with F the
    total generalized force (gravity, -C nu, -K q, -D q_dot, tendons, UAV wrench, tip wrench,
    contact), Kt / Dt the stiffness / damping for the implicit matrix, info (8 + 2 nt,) =
    [p, f_n, f_w (3), U_grav, U_elastic, U_contact, tensions (nt), tendon lengths (nt)].
    wall = [enabled, k_e, c_e, mu, v_slip, backbone]: with backbone > 0.5 every node of the
    backbone (not only the tip's contact point) is also kept out of the wall; those forces
    enter the dynamics but not info (the F/T sensor sees the tip contact only).
    """
    na = q.shape[0]
    nv = 6 + na
    nt = td.shape[0]
    g_w_u = pose_matrix(p, qt)
    g, J, _Jd, eta, Jdnu = arm_pass(g_w_u, eta_u, q, qd, g_us, xi_star, H, BZ, with_jdot)
    M, F, Ug = mass_and_bias(g, J, eta, Jdnu, w, Ma, Mp, Mu, eta_u, grav, g_w_u)
    Kt = np.zeros((nv, nv))
    Dt = np.zeros((nv, nv))
    Kq = mv(K, q)
    Dqd = mv(D, qd)
    for i in range(na):
        F[6 + i] -= Kq[i] + Dqd[i]
        for j in range(na):
            Kt[6 + i, 6 + j] = K[i, j]
            Dt[6 + i, 6 + j] = D[i, j]
    Ue = 0.5 * np.dot(q, Kq)
    # UAV thrust and torques (body frame, at the CoM)
    for i in range(3):
        F[i] += wrench_u[i]
        F[3 + i] += wrench_u[3 + i]
    lens, T = _tendon_forces(q, xi_star, Bn, w, td, tensions, disp, mode_disp, k_t, l0, F, Kt)
    # external tip wrench given at the tip point in world-aligned axes [m; f]
    if np.any(W_tip_w != 0.0):
        Rt = g[-1, :3, :3]
        Wb = np.zeros(6)
        RtT = np.ascontiguousarray(Rt.T)
        Wb[:3] = RtT @ np.ascontiguousarray(W_tip_w[:3])
        Wb[3:] = RtT @ np.ascontiguousarray(W_tip_w[3:])
        F += mtv(J[-1], Wb)
    else:  # a zero wrench: mtv skips every zero and adds zeros (+0.0 turns a -0.0 into 0.0)
        for i in range(nv):
            F[i] += 0.0
    info = np.zeros(8 + 2 * nt)
    info[0] = -np.inf
    if wall[0] > 0.5:
        nu = np.zeros(nv)
        nu[:6] = eta_u
        nu[6:] = qd
        _wall_forces(g, J, nu, r_c, wall_o, wall_n, wall, F, Kt, Dt, info)
    info[5] = Ug
    info[6] = Ue
    info[8:8 + nt] = T
    info[8 + nt:] = lens
    return M, F, Kt, Dt, g, J, info


@jit
def _cross3(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """out = a x b, numba's np.cross on scalars."""
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@jit
def inner_loop(p: np.ndarray, qt: np.ndarray, eta_u: np.ndarray, ctrl: np.ndarray,
               v_cmd: np.ndarray, r_cmd: float, ilp: np.ndarray, grav: np.ndarray,
               Mu: np.ndarray, dt: float) -> np.ndarray:
    """Multirotor cascade: velocity PI -> thrust vector (tilt and thrust limits) -> geometric
    attitude control (Lee et al. 2010) with yaw reference integrated from the yaw-rate set-point
    -> first-order motor lag. ctrl = [thrust, tau (3), v_int (3), yaw_ref]; returns the next ctrl.
    ilp = [m_est, k_v, k_i, w_att, zeta_att, w_yaw, max_tilt, T_min, T_max, tau_max (3),
    tau_motor, v_max, r_max].
    """
    R = quat_to_R(qt)
    m_est = ilp[0]
    vc = v_cmd.copy()
    sp = math.sqrt(np.dot(vc, vc))
    if sp > ilp[13]:
        vc = vc * (ilp[13] / sp)
    r = min(max(r_cmd, -ilp[14]), ilp[14])
    v_w = R @ eta_u[3:]
    # the 3-vectors: rows of one allocation, the array expressions element by element
    s3 = np.empty((8, 3))
    e_v, v_int, F_des, z_d, y_d, x_d, e_w, x_c = s3[0], s3[1], s3[2], s3[3], s3[4], s3[5], \
        s3[6], s3[7]
    for i in range(3):
        e_v[i] = vc[i] - v_w[i]
        v_int[i] = ctrl[4 + i]
        F_des[i] = m_est * ((ilp[1] * e_v[i] + ilp[2] * v_int[i]) - grav[i])
    if F_des[2] < 1e-3 * m_est:
        F_des[2] = 1e-3 * m_est
    h = math.sqrt(F_des[0] ** 2 + F_des[1] ** 2)
    hmax = F_des[2] * math.tan(ilp[6])
    if h > hmax:
        F_des[0] *= hmax / h
        F_des[1] *= hmax / h
    T_cmd = F_des[0] * R[0, 2] + F_des[1] * R[1, 2] + F_des[2] * R[2, 2]
    T_cmd = min(max(T_cmd, ilp[7]), ilp[8])
    nF = math.sqrt(np.dot(F_des, F_des))
    for i in range(3):
        z_d[i] = F_des[i] / nF
    psi = ctrl[7]
    x_c[0] = math.cos(psi)
    x_c[1] = math.sin(psi)
    x_c[2] = 0.0
    _cross3(z_d, x_c, y_d)
    ny = math.sqrt(np.dot(y_d, y_d))
    for i in range(3):
        y_d[i] /= ny
    _cross3(y_d, z_d, x_d)
    Rd = np.empty((3, 3))
    Rd[:, 0] = x_d
    Rd[:, 1] = y_d
    Rd[:, 2] = z_d
    E = Rd.T @ R - R.T @ Rd
    om = eta_u[:3]
    om_d = R.T @ np.array([0.0, 0.0, r])
    tau = np.zeros(3)
    for i in range(3):
        e_w[i] = om[i] - om_d[i]
        e_Ri = 0.5 * (E[2, 1] if i == 0 else (E[0, 2] if i == 1 else E[1, 0]))
        wb = ilp[3] if i < 2 else ilp[5]
        kR = wb * wb
        kw = 2.0 * ilp[4] * wb
        tau[i] = Mu[i] * (-kR * e_Ri - kw * e_w[i])
    # tau += om x (Mu[:3] om)
    i0, i1, i2 = Mu[0] * om[0], Mu[1] * om[1], Mu[2] * om[2]
    tau[0] += om[1] * i2 - om[2] * i1
    tau[1] += om[2] * i0 - om[0] * i2
    tau[2] += om[0] * i1 - om[1] * i0
    for i in range(3):
        tau[i] = min(max(tau[i], -ilp[9 + i]), ilp[9 + i])
    a = 1.0 - math.exp(-dt / ilp[12])
    out = ctrl.copy()
    out[0] += a * (T_cmd - ctrl[0])
    for i in range(3):
        out[1 + i] += a * (tau[i] - ctrl[1 + i])
    vlim = 2.0 * 9.81 / max(ilp[2], 1e-9)
    for i in range(3):
        out[4 + i] = min(max(v_int[i] + dt * e_v[i], -vlim), vlim)
    out[7] = psi + dt * r
    return out
