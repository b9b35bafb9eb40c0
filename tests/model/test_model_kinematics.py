"""Kinematics of the coupled model against independent computations: finite differences on
the group, the closed-form arc, and a fine ODE integration of g' = g xi^."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from tdacm import se3
from tdacm.errors import ShapeError
from tdacm.model.params import SimParams
from tdacm.model.system import CoupledSystem

FD_STEP = 1e-6
REL_TOL = 1e-8
BASES = ("constant", "sections2", "linear", "quadratic")


def _system(basis: str, strains: tuple[str, ...] | None = None) -> CoupledSystem:
    p = SimParams.preset("seed")
    if strains is not None:
        p = p.updated(arm={"basis": {"strains": strains}})
    return CoupledSystem(p.with_basis(basis))


def _random_state(S: CoupledSystem, rng: np.random.Generator, scale: float = 3.0):
    q = rng.normal(size=S.n_q) * scale
    for i, lab in enumerate(S.labels):
        if lab.startswith(("extension", "shear")):
            q[i] *= 0.01
    quat = Rotation.random(random_state=rng.integers(1 << 30)).as_quat()
    s = S.initial_state(p_w_uav=rng.normal(size=3), quat_w_uav=quat, q=q)
    return S.state_from(s, eta_uav=rng.normal(size=6), q_dot=rng.normal(size=S.n_q))


def _moved(S, s, t):
    """State moved for time t along its velocity: g_u exp(t eta), q + t q_dot."""
    g = S.pose(s, "uav") @ se3.exp_se3(t * np.asarray(s.eta_uav))
    quat = Rotation.from_matrix(g[:3, :3]).as_quat()
    return S.state_from(s, p_w_uav=g[:3, 3], quat_w_uav=quat, q=s.q + t * s.q_dot)


def _rel(a, b):
    return np.abs(a - b).max() / max(np.abs(b).max(), 1e-300)


@pytest.mark.parametrize("basis", BASES)
@pytest.mark.parametrize("frame", ["tip", "camera", "contact"])
def test_jacobian_matches_group_finite_differences(basis, frame):
    S = _system(basis)
    rng = np.random.default_rng(1)
    for _ in range(3):
        s = _random_state(S, rng)
        J = S.jacobian(s, frame)
        g_u = S.pose(s, "uav")
        J_fd = np.zeros_like(J)
        for i in range(S.nv):
            gs = []
            for sgn in (1, -1):
                if i < 6:
                    e = np.zeros(6)
                    e[i] = sgn * FD_STEP
                    g = g_u @ se3.exp_se3(e)
                    si = S.state_from(s, p_w_uav=g[:3, 3],
                                      quat_w_uav=Rotation.from_matrix(g[:3, :3]).as_quat())
                else:
                    dq = np.zeros(S.n_q)
                    dq[i - 6] = sgn * FD_STEP
                    si = S.state_from(s, q=s.q + dq)
                gs.append(S.pose(si, frame))
            J_fd[:, i] = se3.log_se3(se3.inv(gs[1]) @ gs[0]) / (2 * FD_STEP)
        assert _rel(J, J_fd) < REL_TOL, (basis, frame)


@pytest.mark.parametrize("basis", BASES)
def test_jdot_nu_matches_time_finite_differences(basis):
    S = _system(basis)
    rng = np.random.default_rng(2)
    h = 1e-5
    for _ in range(3):
        s = _random_state(S, rng, scale=2.0)
        Jp = S.jacobian(_moved(S, s, h), "tip")
        Jm = S.jacobian(_moved(S, s, -h), "tip")
        nu = s.nu
        ref = (Jp - Jm) @ nu / (2 * h)
        assert _rel(S.jacobian_dot_nu(s, "tip"), ref) < REL_TOL
        assert _rel(S.jacobian_dot(s, "tip"), (Jp - Jm) / (2 * h)) < REL_TOL


def test_twist_is_jacobian_times_velocity():
    S = _system("quadratic")
    rng = np.random.default_rng(3)
    s = _random_state(S, rng)
    h = 1e-6
    gp, gm = S.pose(_moved(S, s, h), "tip"), S.pose(_moved(S, s, -h), "tip")
    V_fd = se3.log_se3(se3.inv(gm) @ gp) / (2 * h)
    assert _rel(S.jacobian(s, "tip") @ s.nu, V_fd) < REL_TOL


def test_camera_jacobian_virtual_camera_rates():
    S = _system("linear")
    rng = np.random.default_rng(4)
    s = _random_state(S, rng)
    T_w_cam, Jt = S.camera_jacobian(s)
    assert np.allclose(T_w_cam, S.pose(s, "camera"))
    h = 1e-6
    g_u = S.pose(s, "uav")
    for i in range(4 + S.n_q):
        poses = []
        for sgn in (1, -1):
            g = g_u.copy()
            qn = np.asarray(s.q).copy()
            if i < 3:
                g[i, 3] += sgn * h
            elif i == 3:
                g[:3, :3] = se3.exp_so3(np.array([0, 0, sgn * h])) @ g[:3, :3]
            else:
                qn[i - 4] += sgn * h
            si = S.state_from(s, p_w_uav=g[:3, 3], quat_w_uav=Rotation.from_matrix(
                g[:3, :3]).as_quat(), q=qn)
            poses.append(S.pose(si, "camera"))
        col = se3.log_se3(se3.inv(poses[1]) @ poses[0]) / (2 * h)
        assert np.abs(Jt[:, i] - col).max() < 1e-7 * max(1.0, np.abs(col).max())


def test_zero_strain_is_straight_and_arc_is_closed_form():
    S = _system("constant", ("torsion", "bend_y", "bend_z", "extension"))
    L = S.params.arm.length
    s = S.initial_state(p_w_uav=(0, 0, 0), yaw=0.0)
    g_b = S.pose(s, "arm_base")
    tip = se3.inv(g_b) @ S.pose(s, "tip")
    ref = np.eye(4)
    ref[0, 3] = L
    assert np.abs(tip - ref).max() < 1e-15
    k = 3.7
    q = np.zeros(S.n_q)
    q[S.labels.index("bend_z[s0,p0]")] = k
    tip = se3.inv(g_b) @ S.pose(S.state_from(s, q=q), "tip")
    ref = np.array([math.sin(k * L) / k, (1 - math.cos(k * L)) / k, 0.0])
    assert np.abs(tip[:3, 3] - ref).max() < 1e-15 * 10
    assert np.abs(tip[:3, :3] - se3.exp_so3(np.array([0, 0, k * L]))).max() < 1e-14


MAGNUS_ORDER_MIN = 3.5
"""observed order of the tip-pose error under halving of the intervals (4th-order Magnus)."""


@pytest.mark.parametrize("basis", ["linear", "quadratic", "quadratic2"])
def test_magnus_converges_to_fine_ode_integration_at_fourth_order(basis):
    """g' = g xi^(X) integrated by DOP853 at tight tolerance vs the Zanna steps."""
    from tdacm.model.basis import XI_STAR, basis_at

    errs = []
    for gp in (6, 12):
        p = SimParams.preset("seed").with_basis(basis)
        p = p.updated(arm={"basis": {**p.arm.basis.model_dump(), "gauss_points": gp}})
        S = CoupledSystem(p)
        q = np.random.default_rng(5).normal(size=S.n_q) * 4.0
        s = S.initial_state(p_w_uav=(0, 0, 0), yaw=0.0, q=q)

        def rhs(X, y, p=p, q=q):
            return (y.reshape(4, 4) @ se3.hat(XI_STAR + basis_at(p.arm, X) @ q)).ravel()

        bounds = S.disc.section_bounds
        y = np.eye(4).ravel()
        for a, b in itertools.pairwise(bounds):
            y = solve_ivp(rhs, (a, b), y, method="DOP853", rtol=1e-13, atol=1e-14).y[:, -1]
        tip = se3.inv(S.pose(s, "arm_base")) @ S.pose(s, "tip")
        errs.append(np.abs(tip - y.reshape(4, 4)).max())
    assert errs[1] < 1e-4  # m and rotation entries, strains of several 1/m
    assert math.log2(errs[0] / errs[1]) > MAGNUS_ORDER_MIN


def test_T_dot_matches_finite_differences_and_is_exact_near_zero():
    rng = np.random.default_rng(6)
    for scale in (0.0, 1e-9, 1e-3, 0.9, 1.2, 1.7, 3.0, 6.0):
        xi = rng.normal(size=6)
        xi[:3] *= scale / max(np.linalg.norm(xi[:3]), 1e-300)
        xd = rng.normal(size=6)
        h = 1e-6
        fd = (se3.T(xi + h * xd) - se3.T(xi - h * xd)) / (2 * h)
        assert _rel(se3.T_dot(xi, xd), fd) < 1e-8
    # at zero rotation T_dot = ad(xi_dot)/2 + (ad xi ad xd + ad xd ad xi)/6 + ... exactly
    xi = np.array([0, 0, 0, 1.0, 2.0, 3.0])
    xd = rng.normal(size=6)
    a, b = se3.ad(xi), se3.ad(xd)
    ref = b / 2 + (a @ b + b @ a) / 6 + (b @ a @ a + a @ b @ a + a @ a @ b) / 24 + (
        b @ a @ a @ a + a @ b @ a @ a + a @ a @ b @ a + a @ a @ a @ b) / 120
    assert np.abs(se3.T_dot(xi, xd) - ref).max() < 1e-15 * 16


def test_camera_jacobian_at_is_the_rest_states_bit_for_bit():
    """The controller's shortcut (no State built) gives camera_jacobian's arrays exactly, on an
    unnormalised quaternion too; bad input is refused as initial_state refuses it."""
    S = _system("quadratic")
    rng = np.random.default_rng(11)
    for _ in range(5):
        p, quat, q = rng.normal(size=3), 1.7 * rng.normal(size=4), 0.3 * rng.normal(size=S.n_q)
        T_ref, J_ref = S.camera_jacobian(S.initial_state(p_w_uav=p, quat_w_uav=quat, q=q,
                                                         hover=False))
        T, J = S.camera_jacobian_at(p, quat, q)
        assert np.array_equal(T, T_ref) and np.array_equal(J, J_ref)
    with pytest.raises(ShapeError, match="q: expected shape"):
        S.camera_jacobian_at(p, quat, q[:-1])
    with pytest.raises(ShapeError, match="finite"):
        S.camera_jacobian_at(np.array([0.0, np.nan, 1.0]), quat, q)
