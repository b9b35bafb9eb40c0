"""tdacm.lines: convention, branches, interaction matrix vs finite differences, closed-loop IBVS."""

from __future__ import annotations

import numpy as np
import pytest

from tdacm import lines as ln
from tdacm.errors import NumericalError, ShapeError
from tdacm.se3 import Ad, exp_se3, exp_so3, inv, log_se3

FD_STEP = 1e-6
"""Central-difference step on the group (rad, m)."""
FD_TOL = 1e-6
"""Max |L - L_fd| per entry (issue 4: 1e-6)."""
EXACT_TOL = 1e-12
IBVS_TOL_S = 1e-8
"""Feature error norm after convergence."""
IBVS_TOL_POSE = 1e-5
"""Pose error (rad, m) after convergence."""


def _rand_rotation(rng: np.random.Generator, scale: float = np.pi) -> np.ndarray:
    return exp_so3(rng.uniform(-scale, scale, 3))


def _look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    """T_w_cam of an optical camera at eye looking at target (image y along -up)."""
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = eye
    return T


def _random_case(rng: np.random.Generator):
    """A camera pose, a plane and a 3D line on it, visible in front of the camera."""
    while True:
        T_w_cam = np.eye(4)
        T_w_cam[:3, :3] = _rand_rotation(rng)
        T_w_cam[:3, 3] = rng.uniform(-2, 2, 3)
        # plane through a point in front of the camera with a normal not edge-on
        depth = rng.uniform(0.3, 3.0)
        Q_c = np.array([*rng.uniform(-0.5, 0.5, 2) * depth, depth])
        n_c = rng.normal(size=3)
        n_c /= np.linalg.norm(n_c)
        if abs(n_c[2]) < 0.3:
            continue
        # two points on the plane near Q
        u = np.cross(n_c, rng.normal(size=3))
        u /= np.linalg.norm(u)
        A_c = Q_c + 0.2 * u
        B_c = Q_c - 0.2 * u
        if min(A_c[2], B_c[2]) < 0.1:
            continue
        R, t = T_w_cam[:3, :3], T_w_cam[:3, 3]
        A_w, B_w = R @ A_c + t, R @ B_c + t
        n_w = R @ n_c
        plane_w = np.concatenate([n_w, [-n_w @ (R @ Q_c + t)]])
        return T_w_cam, plane_w, A_w, B_w


def _fd_interaction(T_w_cam, A_w, B_w):
    s0 = ln.project_line(inv(T_w_cam), A_w, B_w)
    L = np.zeros((2, 6))
    for k in range(6):
        e = np.zeros(6)
        e[k] = FD_STEP
        sp = ln.project_line(inv(T_w_cam @ exp_se3(e)), A_w, B_w)
        sm = ln.project_line(inv(T_w_cam @ exp_se3(-e)), A_w, B_w)
        sp = ln.align_to_reference(sp, s0)
        sm = ln.align_to_reference(sm, s0)
        L[:, k] = (sp - sm) / (2 * FD_STEP)
    return s0, L


def test_interaction_matrix_matches_finite_differences() -> None:
    rng = np.random.default_rng(4)
    worst = 0.0
    for _ in range(200):
        T_w_cam, plane_w, A_w, B_w = _random_case(rng)
        s0, L_fd = _fd_interaction(T_w_cam, A_w, B_w)
        plane_c = ln.plane_in_camera(plane_w, T_w_cam)
        L = ln.interaction_matrix(s0[0], s0[1], plane_c)
        worst = max(worst, float(np.max(np.abs(L - L_fd))))
        # the other branch of the same line gives the matrix of the other branch
        L_b = ln.interaction_matrix(s0[0] + np.pi, -s0[1], plane_c)
        np.testing.assert_allclose(L_b, np.vstack([L[0], -L[1]]), atol=EXACT_TOL)
    assert worst < FD_TOL, worst


def test_interaction_matrix_independent_of_plane_choice() -> None:
    rng = np.random.default_rng(5)
    T_w_cam, plane_w, A_w, B_w = _random_case(rng)
    s0 = ln.project_line(inv(T_w_cam), A_w, B_w)
    # another plane through the same line: rotate the normal about the line direction
    d = (B_w - A_w) / np.linalg.norm(B_w - A_w)
    n2 = exp_so3(0.7 * d) @ plane_w[:3]
    plane2 = np.concatenate([n2, [-n2 @ A_w]])
    L1 = ln.interaction_matrix(*s0, ln.plane_in_camera(plane_w, T_w_cam))
    L2 = ln.interaction_matrix(*s0, ln.plane_in_camera(plane2, T_w_cam))
    np.testing.assert_allclose(L1, L2, atol=1e-9)


def test_visp_convention_would_not_match() -> None:
    """Negative control: reading the paper's matrix with x cos + y sin = rho is wrong."""
    rng = np.random.default_rng(6)
    T_w_cam, plane_w, A_w, B_w = _random_case(rng)
    s0, L_fd = _fd_interaction(T_w_cam, A_w, B_w)
    th_visp = np.pi / 2 - s0[0]  # the same line in the cos/sin convention
    L_wrong = ln.interaction_matrix(th_visp, s0[1], ln.plane_in_camera(plane_w, T_w_cam))
    L_wrong[0] *= -1.0  # d theta_visp = -d theta
    assert np.max(np.abs(L_wrong - L_fd)) > 1e-2


def test_segment_line_roundtrip_and_order() -> None:
    rng = np.random.default_rng(7)
    p1, p2 = rng.uniform(-1, 1, (50, 2)), rng.uniform(-1, 1, (50, 2))
    s12 = ln.line_from_segment(p1, p2)
    s21 = ln.line_from_segment(p2, p1)
    np.testing.assert_allclose(s12, s21, atol=EXACT_TOL)
    assert np.all(s12[:, 0] >= -np.pi / 2) and np.all(s12[:, 0] < np.pi / 2)
    np.testing.assert_allclose(ln.point_line_distance(s12, p1).diagonal(), 0, atol=EXACT_TOL)
    np.testing.assert_allclose(ln.point_line_distance(s12, p2).diagonal(), 0, atol=EXACT_TOL)
    segs = np.stack([p1, p2], axis=1)
    np.testing.assert_allclose(ln.segment_to_line(segs), s12, atol=EXACT_TOL)
    # horizontal line y = 0.3 (on screen): theta = 0, rho = 0.3
    np.testing.assert_allclose(ln.line_from_segment([-1, 0.3], [1, 0.3]), [0.0, 0.3], atol=1e-15)
    # a line rising to the right on screen (y decreasing with x) has positive theta
    assert ln.line_from_segment([0, 0], [1, -1])[0] == pytest.approx(np.pi / 4)
    with pytest.raises(NumericalError):
        ln.line_from_segment([0.1, 0.1], [0.1, 0.1])
    with pytest.raises(ShapeError):
        ln.line_from_segment([0.1, 0.1, 0.0], [0.1, 0.1, 1.0])


def test_branches_and_wrapped_errors() -> None:
    s_ref = np.array([[np.pi / 2 - 0.01, 0.2], [-np.pi + 0.02, -0.1]])
    # the same lines given on the other branch and off by a small amount
    s = np.array([[-np.pi / 2 + 0.01, -0.21], [0.03, 0.11]])
    a = ln.align_to_reference(s, s_ref)
    np.testing.assert_allclose(a, [[np.pi / 2 + 0.01, 0.21], [-np.pi + 0.03, -0.11]], atol=1e-12)
    e = ln.feature_error(s_ref.reshape(-1), s.reshape(-1))
    np.testing.assert_allclose(e, [-0.02, -0.01, -0.01, 0.01], atol=1e-12)
    # wrapped: angles across +-pi never give a 2 pi error
    np.testing.assert_allclose(ln.wrap_angle([np.pi + 0.1, -np.pi - 0.1, 3 * np.pi]),
                               [-np.pi + 0.1, np.pi - 0.1, -np.pi], atol=1e-12)
    with pytest.raises(ShapeError):
        ln.feature_error(np.zeros(4), np.zeros(6))
    with pytest.raises(ShapeError):
        ln.feature_error(np.zeros(3), np.zeros(3))


def test_stack_and_plane_errors() -> None:
    L = ln.stack_interaction([[0.1, 0.2], [0.4, -0.1]], [[0, 0, 1, -1], [0, 0, 1, -2]])
    assert L.shape == (4, 6)
    np.testing.assert_allclose(L[2:], ln.interaction_matrix(0.4, -0.1, [0, 0, 1, -2]))
    with pytest.raises(NumericalError):
        ln.interaction_matrix(0.1, 0.2, [1.0, 0.0, 0.0, 0.0])
    with pytest.raises(ShapeError):
        ln.stack_interaction([[0.1, 0.2]], [[0, 0, 1, -1], [0, 0, 1, -2]])


def test_twist_transform_tip_camera() -> None:
    """A rigid body moving with V_tip: the camera frame moves with V_cam = Ad(T_cam_tip) V_tip."""
    rng = np.random.default_rng(8)
    T_tip_cam = exp_se3(rng.normal(size=6) * 0.5)
    T_w_tip = exp_se3(rng.normal(size=6))
    V_tip = rng.normal(size=6)
    h = 1e-6
    T_w_cam_p = T_w_tip @ exp_se3(V_tip * h) @ T_tip_cam
    T_w_cam_m = T_w_tip @ exp_se3(-V_tip * h) @ T_tip_cam
    T_w_cam = T_w_tip @ T_tip_cam
    V_fd = (log_se3(inv(T_w_cam) @ T_w_cam_p) - log_se3(inv(T_w_cam) @ T_w_cam_m)) / (2 * h)
    np.testing.assert_allclose(ln.twist_tip_to_camera(T_tip_cam) @ V_tip, V_fd, atol=1e-7)
    np.testing.assert_allclose(ln.twist_camera_to_tip(T_tip_cam), Ad(T_tip_cam), atol=EXACT_TOL)
    np.testing.assert_allclose(
        ln.twist_camera_to_tip(T_tip_cam) @ ln.twist_tip_to_camera(T_tip_cam), np.eye(6),
        atol=1e-12)


def test_virtual_camera_removes_roll_and_pitch() -> None:
    """Lines seen by a tilted camera, moved to the virtual camera, equal those a level camera
    at the same origin with the UAV's yaw would see (independent projection)."""
    rng = np.random.default_rng(9)
    yaw = 0.4
    R_w_level = exp_so3(np.array([0, 0, yaw])) @ ln.R_LEVEL_CAM_FORWARD
    eye = np.array([0.1, -0.2, 1.0])
    # world lines on a wall ahead of the level camera (along its optical axis)
    ahead = eye + 1.5 * R_w_level[:, 2]
    P1 = ahead + rng.uniform(-0.3, 0.3, (5, 3))
    P2 = ahead + rng.uniform(-0.3, 0.3, (5, 3))
    T_w_cam = np.eye(4)
    R_w_uav = (exp_so3(np.array([0, 0, yaw])) @ exp_so3(np.array([0, -0.1, 0]))
               @ exp_so3(np.array([0.15, 0, 0])))  # ZYX yaw, pitch, roll
    T_w_cam[:3, :3] = R_w_uav @ ln.R_LEVEL_CAM_FORWARD
    T_w_cam[:3, 3] = eye
    s_cam = ln.project_line(inv(T_w_cam), P1, P2)
    s_vc = ln.lines_in_virtual_camera(s_cam, T_w_cam, yaw)
    T_w_vc = ln.virtual_camera(T_w_cam, yaw)
    np.testing.assert_allclose(T_w_vc[:3, :3], R_w_level, atol=EXACT_TOL)
    np.testing.assert_allclose(T_w_vc[:3, 3], eye, atol=EXACT_TOL)
    s_true = ln.project_line(inv(T_w_vc), P1, P2)
    np.testing.assert_allclose(ln.feature_error(s_true, s_vc), 0, atol=1e-12)
    assert ln.yaw_of(T_w_cam[:3, :3] @ ln.R_LEVEL_CAM_FORWARD.T) == pytest.approx(yaw)


# ------------------------------------------------------------------ closed-loop pure IBVS

WALL_W = np.array([0.0, -1.0, 0.0, 1.0])  # plane y = 1 (world), facing the camera at y < 1


def _scene_lines(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Triangle of 0.2 m on the wall y = 1 (XZ plane) plus up to 3 extra lines."""
    side = 0.2
    h = side * np.sqrt(3) / 2
    V = np.array([[-side / 2, 1.0, -h / 3], [side / 2, 1.0, -h / 3], [0.0, 1.0, 2 * h / 3]])
    P1 = [V[0], V[1], V[2]]
    P2 = [V[1], V[2], V[0]]
    extra = [([-0.15, 1.0, 0.12], [0.15, 1.0, 0.14]), ([-0.12, 1.0, -0.15], [-0.11, 1.0, 0.1]),
             ([0.05, 1.0, -0.14], [0.16, 1.0, 0.02])]
    for a, b in extra[: n - 3]:
        P1.append(np.array(a))
        P2.append(np.array(b))
    return np.array(P1), np.array(P2)


@pytest.mark.parametrize("n_lines", [3, 4, 6])
def test_closed_loop_ibvs_converges_from_perturbed_poses(n_lines: int) -> None:
    rng = np.random.default_rng(100 + n_lines)
    P1, P2 = _scene_lines(n_lines)
    T_d = _look_at(np.array([0.0, 0.5, 0.0]), np.array([0.0, 1.0, 0.0]), np.array([0, 0, 1.0]))
    s_d = ln.project_line(inv(T_d), P1, P2)
    gain, dt, steps = 2.0, 0.02, 600
    for _ in range(5):
        xi = np.concatenate([rng.uniform(-0.15, 0.15, 3), rng.uniform(-0.08, 0.08, 3)])
        T = T_d @ exp_se3(xi)
        s_prev = s_d
        for _k in range(steps):
            s = ln.align_to_reference(ln.project_line(inv(T), P1, P2), s_prev)
            s_prev = s
            plane_c = ln.plane_in_camera(WALL_W, T)
            L = ln.stack_interaction(s, np.broadcast_to(plane_c, (n_lines, 4)))
            e = ln.feature_error(s_d.reshape(-1), s.reshape(-1))
            V = gain * np.linalg.pinv(L) @ e  # s_dot = L V  =>  e_dot = -gain e
            T = T @ exp_se3(V * dt)
        s = ln.project_line(inv(T), P1, P2)
        assert np.linalg.norm(ln.feature_error(s_d, s)) < IBVS_TOL_S
        assert np.linalg.norm(log_se3(inv(T_d) @ T)) < IBVS_TOL_POSE
