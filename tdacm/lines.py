"""Line features for IBVS: the (theta, rho) convention, its interaction matrix, branches, frames.

Convention (binding for the whole project; paper feature_error_rate, eq:interaction_matrix):

* A line in **normalised** image coordinates ``(x, y) = ((u - cx)/fx, (v - cy)/fy)``
  (camera optical frame: x right, y down, z forward) is the set

      x * sin(theta) + y * cos(theta) = rho.

  The unit normal is ``n = (sin theta, cos theta)``; ``theta`` is the line's angle to the
  horizontal image axis measured counter-clockwise as seen on screen (image y points down);
  ``rho`` is the signed distance of the line from the principal point, in normalised units.
* A feature row is ``(theta, rho)``; N lines stack to ``s = [theta_1, rho_1, ..., theta_N, rho_N]``
  or, equivalently, an ``(N, 2)`` array with rows ``(theta, rho)``.
* ``(theta, rho)`` and ``(theta + pi, -rho)`` are the same line. Functions that build a line
  put it on the canonical branch ``theta in [-pi/2, pi/2)``; before an error is taken each line
  is moved to the branch nearest its reference (:func:`align_to_reference`).
* The camera twist is ``V_cam = [w; v]`` (rad/s; m/s), the body twist of the camera expressed in
  the camera frame: ``T_w_cam(t + dt) = T_w_cam(t) @ exp_se3(V_cam * dt)``. Then
  ``s_dot = L @ V_cam`` with ``L`` the paper's printed matrix, **exactly** (verified against
  central finite differences of the projection under each of the six twist components to ~1e-10,
  ``tests/vision/test_lines.py``). With ViSP's convention (x cos + y sin = rho, s = (rho, theta),
  twist [v; w]) the printed matrix would be wrong.

Everything here is pure numpy on float64 arrays, deterministic, and raises
:class:`tdacm.errors.ShapeError` / :class:`tdacm.errors.NumericalError` at the boundary.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tdacm.errors import NumericalError, ShapeError
from tdacm.se3 import Ad, Ad_inv, check_transform, cross, exp_so3
from tdacm.se3 import yaw_of as yaw_of

Array = NDArray[np.float64]

DEGENERATE_EPS = 1e-12
"""Below this norm a segment, line normal or plane offset is treated as degenerate (raise)."""

R_LEVEL_CAM_FORWARD = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
"""Rotation ``R_level_cam``: optical camera frame -> a level FLU body frame, camera looking
forward along body +x (camera z = body x, camera x = body -y, camera y = body -z)."""


# ----------------------------------------------------------------------------- helpers


def _as_lines(s: ArrayLike, name: str = "s") -> tuple[Array, bool]:
    """Accept (2N,) stacked or (N, 2) rows; return (N, 2) and whether the input was flat."""
    a = np.asarray(s, dtype=np.float64)
    if a.ndim == 1:
        if a.size % 2:
            raise ShapeError(f"{name}: expected stacked (2N,) features, got length {a.size}")
        return a.reshape(-1, 2), True
    if a.ndim == 2 and a.shape[1] == 2:
        return a, False
    raise ShapeError(f"{name}: expected (2N,) or (N, 2) rows (theta, rho), got shape {a.shape}")


def _restore(lines: Array, flat: bool) -> Array:
    return lines.reshape(-1) if flat else lines


def wrap_angle(a: ArrayLike) -> Array:
    """Wrap angles (rad, any shape) into ``[-pi, pi)``; used for every theta difference."""
    a = np.asarray(a, dtype=np.float64)
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def canonical_line(s: ArrayLike) -> Array:
    """Put each line ``(theta, rho)`` on the canonical branch ``theta in [-pi/2, pi/2)``.

    ``s``: (2N,) or (N, 2); the same shape is returned.
    """
    lines, flat = _as_lines(s)
    th = wrap_angle(lines[:, 0])
    rho = lines[:, 1].copy()
    flip = (th >= np.pi / 2) | (th < -np.pi / 2)
    th = np.where(flip, wrap_angle(th + np.pi), th)
    rho = np.where(flip, -rho, rho)
    return _restore(np.stack([th, rho], axis=1), flat)


# ------------------------------------------------------------------- segments <-> lines


def line_from_homogeneous(l: ArrayLike) -> Array:
    """Homogeneous image line ``l = (l0, l1, l2)``, ``l0 x + l1 y + l2 = 0`` -> ``(theta, rho)``.

    ``l``: (3,) or (N, 3). Returns (2,) or (N, 2) on the canonical branch.
    """
    a = np.asarray(l, dtype=np.float64)
    one = a.ndim == 1
    a = np.atleast_2d(a)
    if a.shape[1] != 3:
        raise ShapeError(f"expected homogeneous lines (3,) or (N, 3), got shape {np.shape(l)}")
    n = np.hypot(a[:, 0], a[:, 1])
    if np.any(n < DEGENERATE_EPS):
        raise NumericalError("homogeneous line has no finite image (l0 = l1 = 0: line at infinity)")
    out = canonical_line(np.stack([np.arctan2(a[:, 0], a[:, 1]), -a[:, 2] / n], axis=1))
    return out[0] if one else out


def line_to_homogeneous(s: ArrayLike) -> Array:
    """``(theta, rho)`` rows (N, 2) or (2,) -> homogeneous ``(sin t, cos t, -rho)`` (N, 3)/(3,)."""
    a = np.asarray(s, dtype=np.float64)
    one = a.ndim == 1 and a.size == 2
    lines, _ = _as_lines(a.reshape(-1) if one else a)
    h = np.stack([np.sin(lines[:, 0]), np.cos(lines[:, 0]), -lines[:, 1]], axis=1)
    return h[0] if one else h


def line_from_segment(p1: ArrayLike, p2: ArrayLike) -> Array:
    """Segment endpoints (normalised image coords) -> line ``(theta, rho)``, canonical branch.

    ``p1, p2``: (2,) or (N, 2). Returns (2,) or (N, 2). The endpoint order does not matter.
    Raises NumericalError for a zero-length segment.
    """
    a = np.asarray(p1, dtype=np.float64)
    b = np.asarray(p2, dtype=np.float64)
    if a.shape != b.shape or a.shape[-1:] != (2,) or a.ndim > 2:
        raise ShapeError(f"expected two (2,) or (N, 2) endpoints, got {a.shape} and {b.shape}")
    one = a.ndim == 1
    a2, b2 = np.atleast_2d(a), np.atleast_2d(b)
    d = b2 - a2
    length = np.hypot(d[:, 0], d[:, 1])
    if np.any(length < DEGENERATE_EPS):
        raise NumericalError("zero-length segment has no line")
    # normal (sin t, cos t) = (-dy, dx)/|d|: rotating the direction by -90 deg on screen.
    sin_t, cos_t = -d[:, 1] / length, d[:, 0] / length
    theta = np.arctan2(sin_t, cos_t)
    rho = a2[:, 0] * sin_t + a2[:, 1] * cos_t
    out = canonical_line(np.stack([theta, rho], axis=1))
    return out[0] if one else out


def segment_to_line(segments: ArrayLike) -> Array:
    """Segments (N, 2, 2) or (2, 2) ``[[x1, y1], [x2, y2]]`` -> lines (N, 2) or (2,)."""
    s = np.asarray(segments, dtype=np.float64)
    if s.shape[-2:] != (2, 2) or s.ndim not in (2, 3):
        raise ShapeError(f"expected segments (N, 2, 2) or (2, 2), got shape {s.shape}")
    return line_from_segment(s[..., 0, :], s[..., 1, :])


def point_line_distance(s: ArrayLike, points: ArrayLike) -> Array:
    """Signed distance ``x sin t + y cos t - rho`` of points (M, 2) to each line -> (N, M).

    Same unit as the points (normalised, or pixels if the line was built from pixels).
    """
    lines, _ = _as_lines(s)
    p = np.atleast_2d(np.asarray(points, dtype=np.float64))
    return (
        np.sin(lines[:, :1]) * p[None, :, 0]
        + np.cos(lines[:, :1]) * p[None, :, 1]
        - lines[:, 1:2]
    )


# ------------------------------------------------------------------ branches and errors


def align_to_reference(s: ArrayLike, s_ref: ArrayLike, rho_weight: float = 1.0) -> Array:
    """Put each line of ``s`` on the branch (theta, rho) or (theta + pi, -rho) nearest ``s_ref``.

    Nearest in ``wrap(dtheta)^2 + rho_weight * drho^2``. ``s`` and ``s_ref`` have the same shape,
    (2N,) or (N, 2); the result has it too, with theta within pi of the reference's theta.
    Paper eq:error_main: e_s = s_d - s needs both on one branch.
    """
    lines, flat = _as_lines(s)
    ref, _ = _as_lines(s_ref, "s_ref")
    if lines.shape != ref.shape:
        raise ShapeError(f"s has {lines.shape[0]} lines but s_ref has {ref.shape[0]}")
    th, rho = lines[:, 0], lines[:, 1]
    d0 = wrap_angle(th - ref[:, 0]) ** 2 + rho_weight * (rho - ref[:, 1]) ** 2
    d1 = wrap_angle(th + np.pi - ref[:, 0]) ** 2 + rho_weight * (-rho - ref[:, 1]) ** 2
    flip = d1 < d0
    th_a = np.where(flip, th + np.pi, th)
    rho_a = np.where(flip, -rho, rho)
    th_a = ref[:, 0] + wrap_angle(th_a - ref[:, 0])
    return _restore(np.stack([th_a, rho_a], axis=1), flat)


def feature_error(s_d: ArrayLike, s: ArrayLike) -> Array:
    """IBVS error ``e_s = s_d - s`` (eq:error_main), with s put on s_d's branch and theta wrapped.

    ``s_d, s``: (2N,) or (N, 2), same shape; returns that shape. Never jumps by 2 pi.
    """
    ref, flat = _as_lines(s_d, "s_d")
    al, _ = _as_lines(align_to_reference(s, s_d))
    e = np.stack([wrap_angle(ref[:, 0] - al[:, 0]), ref[:, 1] - al[:, 1]], axis=1)
    return _restore(e, flat)


# ------------------------------------------------------------------- interaction matrix


def interaction_matrix(theta: float, rho: float, plane_cam: ArrayLike) -> Array:
    """2x6 interaction matrix of one line, ``[theta_dot; rho_dot] = L @ [w; v]`` (camera frame).

    Paper eq:interaction_matrix, with its unlabelled lambda_theta, lambda_rho. ``plane_cam`` =
    (a, b, c, d), a plane ``aX + bY + cZ + d = 0`` in the camera frame (metres) that contains
    the 3D line; any such plane gives the same L.
    Raises NumericalError when the plane passes through the optical centre (d = 0).
    """
    p = np.asarray(plane_cam, dtype=np.float64).reshape(-1)
    if p.size != 4:
        raise ShapeError(f"plane_cam: expected (a, b, c, d), got {p.size} values")
    a, b, c, d = p
    if abs(d) < DEGENERATE_EPS * max(1.0, float(np.linalg.norm(p[:3]))):
        raise NumericalError("plane through the optical centre (d = 0): line depth undefined")
    st, ct = np.sin(theta), np.cos(theta)
    lam_t = (-a * ct + b * st) / d
    lam_r = (a * rho * st + b * rho * ct + c) / d
    return np.array(
        [
            [rho * st, rho * ct, 1.0, lam_t * st, lam_t * ct, -rho * lam_t],
            [ct * (1.0 + rho**2), -st * (1.0 + rho**2), 0.0, lam_r * st, lam_r * ct, -lam_r * rho],
        ]
    )


def stack_interaction(lines: ArrayLike, planes_cam: ArrayLike) -> Array:
    """Stack per-line matrices: lines (N, 2) or (2N,), planes (N, 4) camera frame -> L (2N, 6).

    Paper feature_error_rate: L = (L_1^T, ..., L_N^T)^T of eq:interaction_matrix, rows in the
    order of s.
    """
    ls, _ = _as_lines(lines, "lines")
    pl = np.asarray(planes_cam, dtype=np.float64)
    if pl.ndim == 1 and pl.size == 4:
        pl = np.broadcast_to(pl, (ls.shape[0], 4))
    if pl.shape != (ls.shape[0], 4):
        raise ShapeError(f"planes_cam: expected ({ls.shape[0]}, 4) or (4,), got {pl.shape}")
    if ls.shape[0] == 0:
        return np.zeros((0, 6))
    return np.vstack([interaction_matrix(t, r, p) for (t, r), p in zip(ls, pl, strict=True)])


# ----------------------------------------------------------------- projection and frames


def project_line(T_cam_w: ArrayLike, P1_w: ArrayLike, P2_w: ArrayLike) -> Array:
    """Image line ``(theta, rho)`` (normalised, canonical branch) of the 3D line through P1, P2.

    ``T_cam_w``: (4, 4) world -> camera. ``P1_w, P2_w``: (3,) or (N, 3) m in world.
    The image of the infinite 3D line is the trace of the plane through the optical centre and
    the line: normal ``n = P1_c x P2_c``, image line ``n . (x, y, 1) = 0``. Points may lie behind
    the camera. Raises NumericalError if the line passes through the centre or images to a point.
    """
    T = check_transform(T_cam_w, "T_cam_w")
    a = np.asarray(P1_w, dtype=np.float64)
    b = np.asarray(P2_w, dtype=np.float64)
    if a.shape != b.shape or a.shape[-1:] != (3,) or a.ndim > 2:
        raise ShapeError(f"expected (3,) or (N, 3) points, got {a.shape} and {b.shape}")
    one = a.ndim == 1
    a2, b2 = np.atleast_2d(a), np.atleast_2d(b)
    Pa = a2 @ T[:3, :3].T + T[:3, 3]
    Pb = b2 @ T[:3, :3].T + T[:3, 3]
    n = cross(Pa, Pb)
    if np.any(np.linalg.norm(n, axis=1) < DEGENERATE_EPS):
        raise NumericalError("3D line passes through the optical centre: it images to a point")
    out = line_from_homogeneous(n)
    return out[0] if one else out


def plane_in_camera(plane_w: ArrayLike, T_w_cam: ArrayLike) -> Array:
    """Plane ``n_w . X_w + d_w = 0`` (a, b, c, d) in world -> the same plane in the camera frame.

    With ``X_w = R X_c + t``: ``(R^T n_w) . X_c + (n_w . t + d_w) = 0``. Returns (4,): the
    (a_p, b_p, c_p, d_p) of eq:interaction_matrix's lambda_theta, lambda_rho.
    """
    T = check_transform(T_w_cam, "T_w_cam")
    p = np.asarray(plane_w, dtype=np.float64).reshape(-1)
    if p.size != 4:
        raise ShapeError(f"plane_w: expected (a, b, c, d), got {p.size} values")
    n_w = p[:3]
    return np.concatenate([T[:3, :3].T @ n_w, [float(n_w @ T[:3, 3] + p[3])]])


def twist_tip_to_camera(T_tip_cam: ArrayLike) -> Array:
    """6x6 map of a rigid body's twist from the tip frame to the camera frame, [w; v] order.

    ``V_cam = Ad(T_cam_tip) @ V_tip`` with ``T_cam_tip = inv(T_tip_cam)``: the paper's
    ``t_rho_c = Ad_{c_g_t} t_rho_t`` (unlabelled, after eq:interaction_matrix) on the tip twist of
    eq:twist_SE3. ``T_tip_cam``: (4, 4) pose of the camera in the tip frame.
    """
    return Ad_inv(check_transform(T_tip_cam, "T_tip_cam"))


def twist_camera_to_tip(T_tip_cam: ArrayLike) -> Array:
    """Inverse of :func:`twist_tip_to_camera`: ``V_tip = Ad(T_tip_cam) @ V_cam`` (6, 6)."""
    return Ad(check_transform(T_tip_cam, "T_tip_cam"))


def virtual_camera(
    T_w_cam: ArrayLike, yaw: float, R_level_cam: ArrayLike = R_LEVEL_CAM_FORWARD
) -> Array:
    """Pose ``T_w_vc`` of the virtual camera (the paper's subsection "Projection Compensation
    Employing Virtual Camera", the one before ``\\label{s4}``; it has no label of its own).

    The paper: "a virtual camera frame whose origin coincides with that of the actual camera
    frame, while its roll and pitch angles are constrained to zero and its yaw angle is identical
    to that of the aerial platform". Its orientation is thus fixed by the UAV's yaw alone:

        p_w_vc = p_w_cam,       R_w_vc = Rz(yaw_uav) @ R_level_cam,

    where ``R_level_cam`` (3, 3) is the optical frame's orientation in a level body frame at zero
    yaw (default: looking forward along body +x). Neither the UAV's roll and pitch nor the arm's
    bend rotate it (on a camera carried by the arm both tilt the real camera: the arm's bend is
    removed with the UAV's attitude; only where the real camera is level, a straight arm on a
    level UAV, does the virtual camera coincide with it). ``T_w_cam``: (4, 4) real camera in
    world; ``yaw``: rad (use :func:`yaw_of` on R_w_uav). See :func:`virtual_camera_jacobian`
    for its twist.
    """
    T = check_transform(T_w_cam, "T_w_cam")
    out = np.eye(4)
    out[:3, :3] = _R_w_vc(yaw, R_level_cam)
    out[:3, 3] = T[:3, 3]
    return out


def _R_w_vc(yaw: float, R_level_cam: ArrayLike) -> Array:
    """R_w_vc = Rz(yaw) @ R_level_cam (3, 3) (:func:`virtual_camera`)."""
    Rl = np.asarray(R_level_cam, dtype=np.float64)
    if Rl.shape != (3, 3):
        raise ShapeError(f"R_level_cam: expected (3, 3), got shape {Rl.shape}")
    return exp_so3(np.array([0.0, 0.0, float(yaw)])) @ Rl


def virtual_camera_rotation(
    T_w_cam: ArrayLike, R_w_uav: ArrayLike, R_level_cam: ArrayLike = R_LEVEL_CAM_FORWARD
) -> Array:
    """``R_vc_cam`` (3, 3): real camera -> virtual camera (:func:`virtual_camera` at the yaw of
    ``R_w_uav`` (3, 3), the UAV body in world). ``rotate_lines(s_cam, R_vc_cam)`` gives the
    features in the virtual camera; ``(R_vc_cam @ v_cam)`` a real-camera vector there."""
    T = check_transform(T_w_cam, "T_w_cam")
    return _R_w_vc(yaw_of(R_w_uav), R_level_cam).T @ T[:3, :3]


def lines_in_camera(s_vc: ArrayLike, T_w_cam: ArrayLike, R_w_uav: ArrayLike) -> Array:
    """Lines given in the virtual camera (the controller's features and references ``s_d``,
    eq:error_main) re-expressed in the real camera at ``T_w_cam`` (4, 4, world), with the
    UAV body ``R_w_uav`` (3, 3) giving the virtual camera's yaw: what an overlay on the real
    image must draw. The inverse of ``rotate_lines(s_cam, virtual_camera_rotation(...))``."""
    return rotate_lines(s_vc, virtual_camera_rotation(T_w_cam, R_w_uav).T)


def virtual_camera_jacobian(
    J_cam: ArrayLike, R_vc_cam: ArrayLike, yaw_col: int = 3,
    R_level_cam: ArrayLike = R_LEVEL_CAM_FORWARD,
) -> Array:
    """Body twist of the virtual camera [w; v] (its own frame) per controllable rate, (6, n).

    ``J_cam`` (6, n): the real camera's body twist [w; v] (camera frame) per controllable rate,
    column ``yaw_col`` the UAV's yaw rate about world z (``CoupledSystem.camera_jacobian``:
    [v_x, v_y, v_z (world), yaw_rate, q_dot]); ``R_vc_cam`` from :func:`virtual_camera_rotation`.
    With ``T_w_vc = (Rz(yaw) R_level_cam, p_w_cam)`` (:func:`virtual_camera`):

        v_vc = R_vc_w p_dot_w_cam = R_vc_cam v_cam,
        w_vc = R_vc_w (yaw_dot e_z) = R_level_cam^T e_z yaw_dot,

    so the linear rows are the real camera's rotated, every rate moving the camera's origin
    (the arm's bend too, through its lever), and the angular rows carry the yaw rate only: the
    real camera's rotation by the bend (and by roll/pitch) does not turn the virtual camera.
    ``s_dot_vc = L(s_vc, plane in the virtual camera) @ J_vc @ u`` then holds exactly (with the
    true plane; tests/control/test_virtual_camera.py).
    """
    J = np.asarray(J_cam, dtype=np.float64)
    R = np.asarray(R_vc_cam, dtype=np.float64)
    Rl = np.asarray(R_level_cam, dtype=np.float64)
    if J.ndim != 2 or J.shape[0] != 6 or not 0 <= yaw_col < J.shape[1]:
        raise ShapeError(f"J_cam: expected (6, n) with yaw column {yaw_col}, got {J.shape}")
    if R.shape != (3, 3) or Rl.shape != (3, 3):
        raise ShapeError(f"R_vc_cam, R_level_cam: expected (3, 3), got {R.shape}, {Rl.shape}")
    out = np.zeros_like(J)
    out[:3, yaw_col] = Rl.T[:, 2]
    out[3:] = R @ J[3:]
    return out


def rotate_lines(s: ArrayLike, R_b_a: ArrayLike) -> Array:
    """Re-express image lines of a camera frame ``a`` in a frame ``b`` with the same origin.

    ``R_b_a``: (3, 3) rotation a -> b. A ray p_a maps to ``p_b = R_b_a p_a``, so a homogeneous
    line ``l_a`` (``l_a . p_a = 0``) maps to ``l_b = R_b_a l_a``. ``s``: (2N,) or (N, 2) on a's
    branches; the result is put on the branch nearest the input (no spurious flips).
    """
    lines, flat = _as_lines(s)
    R = np.asarray(R_b_a, dtype=np.float64)
    if R.shape != (3, 3):
        raise ShapeError(f"R_b_a: expected (3, 3), got shape {R.shape}")
    if lines.shape[0] == 0:
        return _restore(lines.copy(), flat)
    out = line_from_homogeneous(line_to_homogeneous(lines) @ R.T)
    return _restore(align_to_reference(out, lines), flat)


def lines_in_virtual_camera(
    s_cam: ArrayLike, T_w_cam: ArrayLike, yaw: float, R_level_cam: ArrayLike = R_LEVEL_CAM_FORWARD
) -> Array:
    """Features seen by the real camera re-expressed in the virtual camera (:func:`virtual_camera`).

    ``s_cam``: (2N,) or (N, 2) normalised lines in the real camera. Returns the same shape.
    """
    T = check_transform(T_w_cam, "T_w_cam")
    T_w_vc = virtual_camera(T, yaw, R_level_cam)
    return rotate_lines(s_cam, T_w_vc[:3, :3].T @ T[:3, :3])


# ----------------------------------------------------------------------------- drawing


def line_in_image(
    theta: float, rho: float, K: ArrayLike, width: float, height: float
) -> Array | None:
    """(2, 2) pixel endpoints of the line x sin(theta) + y cos(theta) = rho (normalised image
    coordinates, repo convention) clipped to the image, distortion ignored; None if it misses.
    """
    Km = np.asarray(K, dtype=np.float64)
    fx, fy, cx, cy = Km[0, 0], Km[1, 1], Km[0, 2], Km[1, 2]
    x0, x1 = (0.0 - cx) / fx, (width - cx) / fx
    y0, y1 = (0.0 - cy) / fy, (height - cy) / fy
    s, c = float(np.sin(theta)), float(np.cos(theta))
    pts = []
    if abs(c) > 1e-12:  # solve for y at the left and right borders
        for x in (x0, x1):
            y = (rho - x * s) / c
            if y0 - 1e-12 <= y <= y1 + 1e-12:
                pts.append((x, y))
    if abs(s) > 1e-12:  # solve for x at the top and bottom borders
        for y in (y0, y1):
            x = (rho - y * c) / s
            if x0 - 1e-12 <= x <= x1 + 1e-12:
                pts.append((x, y))
    if len(pts) < 2:
        return None
    pts_a = np.array(pts)
    # the two points farthest apart (corners can give duplicates)
    d = np.linalg.norm(pts_a[:, None] - pts_a[None], axis=-1)
    i, j = np.unravel_index(np.argmax(d), d.shape)
    seg = pts_a[[i, j]]
    return np.column_stack([seg[:, 0] * fx + cx, seg[:, 1] * fy + cy])
