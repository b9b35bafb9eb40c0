"""One virtual camera (the paper's unlabelled subsection "Projection Compensation Employing
Virtual Camera") on a bent arm carried by a rolled and pitched UAV.

The reference construction here is written from the paper's words alone, from world poses of
the model: origin at the real camera, optical axis the UAV's heading projected on the
horizontal, image y straight down (zero roll and pitch, the UAV's yaw). The library's
``lines.virtual_camera``, its features and its twist (``virtual_camera_jacobian``, checked by
finite differences of that hand-built pose and of the features), and the controller core's
geometry must all agree with it; the controller's former construction (the real camera with
the UAV's roll and pitch taken off, so the arm's bend kept) differs from it by the bend.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tdacm import lines, se3
from tdacm import trajectories as trj
from tdacm.control import core as cc

MS = 1_000_000
BEND = (0.5, -0.8)  # bend_y, bend_z (1/m): a visibly bent arm, the camera still on the wall
YPR = (np.pi / 2 + 0.1, -0.06, 0.08)  # UAV yaw, pitch, roll (rad, ZYX): facing the wall, tilted
PLANE_W = np.array([0.0, 1.0, 0.0, 0.0])  # the target's wall y = 0


def _core() -> cc.ControllerCore:
    from services.controller.service import ControllerSettings, build_core

    return build_core(ControllerSettings(model_preset="seed_probe", auto_start=True,
                                         arm_strains=["bend_y", "bend_z"]))


def _state(S, p_w_uav=(0.0, -0.86, 1.0), ypr=YPR, q=None):  # type: ignore[no-untyped-def]
    if q is None:
        q = np.zeros(S.n_q)
        q[list(S.strain_coords(("bend_y", "bend_z")))] = BEND
    quat = Rotation.from_euler("ZYX", ypr).as_quat()  # xyzw
    return S.initial_state(p_w_uav=p_w_uav, quat_w_uav=quat, q=q, hover=False)


def _hand_vc(S, st) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The paper's virtual camera from world poses: level, looking along the UAV's heading."""
    T_w_cam = S.pose(st, "camera")
    x_uav = S.pose(st, "uav")[:3, 0]
    z = np.array([x_uav[0], x_uav[1], 0.0]) / np.hypot(x_uav[0], x_uav[1])  # heading
    y = np.array([0.0, 0.0, -1.0])  # image down = world down: zero roll and pitch
    T = np.eye(4)
    T[:3, :3] = np.stack([np.cross(y, z), y, z], axis=1)
    T[:3, 3] = T_w_cam[:3, 3]
    return T


def _old_R_vc_cam(T_w_cam: np.ndarray, R_w_uav: np.ndarray) -> np.ndarray:
    """The controller's construction before: R_w_cam^T R_w_uav Rz(yaw)^T R_w_cam."""
    yaw = float(np.arctan2(R_w_uav[1, 0], R_w_uav[0, 0]))
    Rz = se3.exp_so3(np.array([0.0, 0.0, yaw]))
    return T_w_cam[:3, :3].T @ R_w_uav @ Rz.T @ T_w_cam[:3, :3]


def _angle(R: np.ndarray) -> float:
    return float(np.linalg.norm(se3.log_so3(R)))


def test_virtual_camera_on_a_bent_arm_is_the_papers() -> None:
    S = _core().params.system
    st = _state(S)
    T_w_cam, R_w_uav = S.pose(st, "camera"), S.pose(st, "uav")[:3, :3]
    T_hand = _hand_vc(S, st)
    T_vc = lines.virtual_camera(T_w_cam, lines.yaw_of(R_w_uav))
    np.testing.assert_allclose(T_vc, T_hand, atol=1e-12)
    R_vc_cam = lines.virtual_camera_rotation(T_w_cam, R_w_uav)
    np.testing.assert_allclose(R_vc_cam, T_hand[:3, :3].T @ T_w_cam[:3, :3], atol=1e-12)
    # the features: the real camera's image moved there = an image taken by the hand-built one
    tgt = trj.triangle_target()
    s_cam = trj.project_target(T_w_cam, tgt)
    s_vc = lines.lines_in_virtual_camera(s_cam, T_w_cam, lines.yaw_of(R_w_uav))
    np.testing.assert_allclose(lines.feature_error(trj.project_target(T_hand, tgt), s_vc), 0.0,
                               atol=1e-11)
    # this is a bent arm: the real camera is tilted by more than the UAV, and the former
    # construction (the arm's bend kept) is off the paper's by the bend
    tilt_cam = _angle(T_hand[:3, :3].T @ T_w_cam[:3, :3])
    assert tilt_cam > 0.2
    off = _angle(R_vc_cam @ _old_R_vc_cam(T_w_cam, R_w_uav).T)
    st0 = _state(S, q=np.zeros(S.n_q))
    T0 = S.pose(st0, "camera")
    bend = _angle(T0[:3, :3].T @ T_w_cam[:3, :3])  # the camera's rotation by the arm alone
    assert off == pytest.approx(bend, rel=1e-9)
    # ... and on a straight arm the two agree (the UAV's roll and pitch alone are removed)
    np.testing.assert_allclose(lines.virtual_camera_rotation(T0, R_w_uav),
                               _old_R_vc_cam(T0, R_w_uav), atol=1e-12)


def test_virtual_camera_twist_and_feature_rates_by_finite_differences() -> None:
    """J_vc's columns are the hand-built virtual camera's body twist per controllable rate
    [v_x, v_y, v_z (world), yaw rate (world z), strain rates], and L(s_vc) J_vc the rate of
    the features in it: on the bent arm and the tilted UAV, every column."""
    S = _core().params.system
    st = _state(S)
    T_w_cam, J = S.camera_jacobian(st)
    R_w_uav = S.pose(st, "uav")[:3, :3]
    J_vc = lines.virtual_camera_jacobian(J, lines.virtual_camera_rotation(T_w_cam, R_w_uav))
    T_hand = _hand_vc(S, st)
    tgt = trj.triangle_target()
    s0 = trj.project_target(T_hand, tgt)
    L = lines.stack_interaction(s0, np.tile(lines.plane_in_camera(PLANE_W, T_hand), (3, 1)))
    h = 1e-6
    for i in range(4 + S.n_q):
        poses, feats = [], []
        for sgn in (1.0, -1.0):
            p, R, q = np.array(st.p_w_uav), R_w_uav.copy(), np.array(st.q)
            if i < 3:
                p[i] += sgn * h
            elif i == 3:
                R = se3.exp_so3(np.array([0.0, 0.0, sgn * h])) @ R
            else:
                q[i - 4] += sgn * h
            si = S.state_from(st, p_w_uav=p, quat_w_uav=Rotation.from_matrix(R).as_quat(), q=q)
            T = _hand_vc(S, si)
            poses.append(T)
            feats.append(lines.align_to_reference(trj.project_target(T, tgt).reshape(-1, 2),
                                                  s0.reshape(-1, 2)).ravel())
        col = se3.log_se3(se3.inv(poses[1]) @ poses[0]) / (2 * h)
        np.testing.assert_allclose(J_vc[:, i], col, atol=1e-8 * max(1.0, np.abs(col).max()))
        s_dot = (feats[0] - feats[1]) / (2 * h)
        np.testing.assert_allclose(L @ J_vc[:, i], s_dot, atol=1e-6 * max(1.0, np.abs(s_dot).max()))
    # the virtual camera neither rolls nor pitches: its rotation is the yaw rate's alone
    assert np.all(J_vc[[0, 2]] == 0.0) and np.all(J_vc[1, [0, 1, 2, *range(4, 4 + S.n_q)]] == 0.0)


def test_controller_core_uses_the_same_virtual_camera() -> None:
    """The core's e_s and J_t on the bent arm and tilted UAV are those of the hand-built virtual
    camera, and its damped pseudo-inverse does not take the two rows the virtual camera lacks
    (roll, pitch) for a singularity."""
    core = _core()
    S = core.params.system
    st = _state(S)
    T_hand = _hand_vc(S, st)
    T_w_cam = S.pose(st, "camera")
    tgt = trj.triangle_target()
    s_cam = trj.project_target(T_w_cam, tgt).reshape(-1, 2)
    ref = trj.square_reference(np.array([0.0]))
    core.step(cc.ReferenceEvent(0, (0, 1, 2), ref.s_d[0], np.zeros(6), 0.5, 0.0))
    core.step(cc.VehicleEvent(MS, np.array(st.p_w_uav), np.array(st.quat_w_uav)))
    core.step(cc.ArmEvent(MS, np.array(st.q), np.zeros(S.n_q)))
    core.step(cc.LinesEvent(MS, (0, 1, 2), s_cam))
    core.step(cc.WrenchEvent(MS, np.zeros(6)))
    outs = core.step(cc.WrenchEvent(2 * MS, np.zeros(6)))
    geo = core.state.geometry
    assert geo is not None and geo.J_t is not None
    e_hand = lines.feature_error(ref.s_d[0], trj.project_target(T_hand, tgt))
    np.testing.assert_allclose(geo.e_s, e_hand, atol=1e-11)
    cols = [0, 1, 2, 3, *(4 + i for i in S.strain_coords(("bend_y", "bend_z")))]
    h = 1e-6
    for k, i in enumerate(cols):  # the hand-built camera's twist per commanded rate
        poses = []
        for sgn in (1.0, -1.0):
            p, q = np.array(st.p_w_uav), np.array(st.q)
            R = S.pose(st, "uav")[:3, :3]
            if i < 3:
                p[i] += sgn * h
            elif i == 3:
                R = se3.exp_so3(np.array([0.0, 0.0, sgn * h])) @ R
            else:
                q[i - 4] += sgn * h
            si = S.state_from(st, p_w_uav=p, quat_w_uav=Rotation.from_matrix(R).as_quat(), q=q)
            poses.append(_hand_vc(S, si))
        col = se3.log_se3(se3.inv(poses[1]) @ poses[0]) / (2 * h)
        np.testing.assert_allclose(geo.J_t[:, k], col, atol=1e-8 * max(1.0, np.abs(col).max()))
    status = next(o for o in outs if isinstance(o, cc.Status))
    sv = np.linalg.svd(geo.J_t[[1, 3, 4, 5]], compute_uv=False)  # the four rows it has
    sv_L = np.linalg.svd(geo.L, compute_uv=False)
    assert sv[-1] > 0.5  # well conditioned without damping: no roll about the arm axis to lose
    assert status.sigma_min == pytest.approx(min(sv[-1], sv_L[-1]), rel=1e-9)
    assert not status.damped_pinv


def test_lines_in_camera_undo_the_virtual_camera() -> None:
    """The target seen by a tilted camera on a bent arm, taken into the virtual camera (as the
    controller does) and back with lines_in_camera, is what the real camera projects."""
    from tdacm import trajectories as tr
    from tdacm.se3 import exp_so3

    target = tr.triangle_target()
    R_w_uav = exp_so3(np.array([0.0, 0.0, 1.4])) @ exp_so3(np.array([0.12, -0.08, 0.0]))
    T_w_cam = np.eye(4)
    # the camera pitched and rolled further by the arm's bend, 0.35 m in front of the wall
    T_w_cam[:3, :3] = R_w_uav @ exp_so3(np.array([0.0, 0.2, 0.05])) @ lines.R_LEVEL_CAM_FORWARD
    T_w_cam[:3, 3] = [0.02, -0.35, 1.03]
    s_cam = tr.project_target(T_w_cam, target)
    s_vc = lines.rotate_lines(s_cam, lines.virtual_camera_rotation(T_w_cam, R_w_uav))
    assert np.max(np.abs(lines.feature_error(s_vc, s_cam))) > 0.05  # the two cameras differ
    back = lines.lines_in_camera(s_vc, T_w_cam, R_w_uav)
    np.testing.assert_allclose(lines.feature_error(back, s_cam), 0.0, atol=1e-12)
