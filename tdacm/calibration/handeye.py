"""Camera-to-tip transform (hand-eye) from tip poses (mocap) and views of a board fixed in world.

Unknowns: ``X = T_tip_cam`` (the camera's pose in the tip frame) and ``T_w_board``. Each view
``i`` gives ``T_w_tip_i`` (mocap) and ``T_cam_board_i`` (``cv2.solvePnP`` on the board corners),
and ``T_w_board = T_w_tip_i X T_cam_board_i`` for every ``i``: the AX = XB problem with
``A = T_w_tip_i^-1 T_w_tip_j`` and ``B = T_cam_board_i T_cam_board_j^-1``.

1. Closed form: ``cv2.calibrateHandEye`` (Tsai & Lenz 1989, Park & Martin 1994, Daniilidis
   1999; ``gripper`` = tip, ``base`` = world, ``target`` = board).
2. Refinement: ``scipy.optimize.least_squares`` over ``(X, T_w_board)`` (12 parameters, local
   ``exp_se3`` perturbations) of every corner's reprojection error, through the camera's
   distortion (``tdacm.camera.project_points``), mocap poses held fixed.

Degenerate motion: the translation along a rotation axis is unobservable when every relative
rotation is about the same axis (planar motion of the tip, e.g. yaw only); the set is refused
with :class:`CalibrationError` when the rotation vectors of the motions do not span 2 directions
by :data:`MIN_AXIS_SPREAD_DEG`.

Residuals: ``rotation_residual_deg`` and ``translation_residual_m`` are the RMS over views of
the angle and distance between ``T_w_tip_i X T_cam_board_i`` and the fitted ``T_w_board``; they
include mocap error, PnP error and any flex of the mount.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

from tdacm.calibration.camera import MIN_CORNERS, BoardView, pose_from_rvec
from tdacm.camera import CameraIntrinsics, normalize, project_points
from tdacm.errors import CalibrationError, ConfigError, ShapeError
from tdacm.quat import R_to_quat, quat_to_R
from tdacm.se3 import exp_se3, inv, log_so3

Array = NDArray[np.float64]

Method = Literal["tsai", "park", "daniilidis"]
METHODS: dict[str, int] = {
    "tsai": cv2.CALIB_HAND_EYE_TSAI,
    "park": cv2.CALIB_HAND_EYE_PARK,
    "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
}
MIN_VIEWS = 4
"""Views needed at the least (3 relative motions); 10 to 20 are better."""
MIN_AXIS_SPREAD_DEG = 5.0
"""deg: second singular value (RMS sense) of the stacked rotation vectors of the motions
relative to their mean view; below it the rotation axes are (nearly) parallel."""


@dataclass(frozen=True)
class HandEyeFit:
    """Result of :func:`solve_hand_eye`.

    ``T_tip_cam`` (4, 4) and ``T_w_board`` (4, 4) (m); ``T_tip_cam_closed_form`` (4, 4): before
    refinement; ``rotation_residual_deg``, ``translation_residual_m``: RMS over views (module
    docstring); ``rms_px``: RMS reprojection error after refinement; ``n_views``; ``method``.
    """

    T_tip_cam: Array
    T_w_board: Array
    T_tip_cam_closed_form: Array
    rotation_residual_deg: float
    translation_residual_m: float
    rms_px: float
    n_views: int
    method: str


def board_pose(cam: CameraIntrinsics, view: BoardView) -> Array:
    """``T_cam_board`` (4, 4) of one view by ``cv2.solvePnP`` (iterative, through distortion).

    A fisheye's corners are undistorted first by :func:`tdacm.camera.normalize` (the code the
    vision pipeline undistorts with) and solved on normalised coordinates: ``solvePnP`` knows
    only the plumb_bob model.
    """
    if len(view.ids) < MIN_CORNERS:
        raise CalibrationError(f"board pose: expected at least {MIN_CORNERS} corners, got "
                               f"{len(view.ids)}")
    if cam.model == "fisheye":
        uv, K, D = normalize(cam, view.uv), np.eye(3), np.zeros(5)
    else:
        uv, K, D = view.uv, cam.K, cam.D
    ok, rvec, tvec = cv2.solvePnP(view.P_board, uv, K, D, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise CalibrationError("board pose: solvePnP failed")
    return pose_from_rvec(rvec, tvec)


def axis_spread_deg(T_w_tip: Array) -> float:
    """deg: how well the tip's rotations span two axes (see :data:`MIN_AXIS_SPREAD_DEG`)."""
    R = T_w_tip[:, :3, :3]
    # rotation vectors of every view relative to the first, then centred: parallel axes give
    # vectors on one line through their mean
    w = np.stack([log_so3(R[0].T @ Ri) for Ri in R])
    s = np.linalg.svd(w - w.mean(0), compute_uv=False)
    return float(np.degrees(s[1] / np.sqrt(len(w))))


def _angle_deg(R: Array) -> float:
    return float(np.degrees(np.linalg.norm(log_so3(R))))


def _spread(T_w_tip: Array, X: Array, T_cam_board: Array, T_w_board: Array
            ) -> tuple[float, float]:
    Tb = np.einsum("nij,jk,nkl->nil", T_w_tip, X, T_cam_board)
    rot = [_angle_deg(T_w_board[:3, :3].T @ T[:3, :3]) for T in Tb]
    tr = np.linalg.norm(Tb[:, :3, 3] - T_w_board[:3, 3], axis=1)
    return float(np.sqrt(np.mean(np.square(rot)))), float(np.sqrt(np.mean(tr ** 2)))


def _mean_pose(Ts: Array) -> Array:
    """Chordal mean of rotations (SVD projection) and mean of translations."""
    U, _, Vt = np.linalg.svd(Ts[:, :3, :3].sum(0))
    R = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, Ts[:, :3, 3].mean(0)
    return T


def solve_hand_eye(cam: CameraIntrinsics, T_w_tip: ArrayLike, views: list[BoardView],
                   method: Method = "park") -> HandEyeFit:
    """``T_tip_cam`` from tip poses and board views (module docstring).

    ``cam``: calibrated intrinsics; ``T_w_tip``: (n, 4, 4) tip poses in any frame fixed across
    views (m); ``views``: the board's corners in the image taken at each pose; ``method``:
    closed form used to start the refinement. Raises :class:`CalibrationError` for fewer than
    :data:`MIN_VIEWS` views or rotations about (nearly) parallel axes.
    """
    if method not in METHODS:
        raise CalibrationError(f"hand-eye: method must be one of {sorted(METHODS)}, got "
                               f"{method!r}")
    T_wt = np.asarray(T_w_tip, dtype=np.float64)
    if T_wt.ndim != 3 or T_wt.shape[1:] != (4, 4):
        raise ShapeError(f"T_w_tip: expected (n, 4, 4), got {T_wt.shape}")
    if len(views) != len(T_wt):
        raise ShapeError(f"expected one view per tip pose, got {len(views)} views and "
                         f"{len(T_wt)} poses")
    n = len(views)
    if n < MIN_VIEWS:
        raise CalibrationError(f"hand-eye: expected at least {MIN_VIEWS} views, got {n}")
    spread = axis_spread_deg(T_wt)
    if spread < MIN_AXIS_SPREAD_DEG:
        raise CalibrationError(
            f"hand-eye: the tip's rotations are all about one axis (spread of the rotation "
            f"axes {spread:.2f} deg < {MIN_AXIS_SPREAD_DEG} deg; coplanar motion leaves the "
            f"camera's offset along that axis unobservable); tilt the tip about two different "
            f"axes, by 15 deg or more")
    T_cb = np.stack([board_pose(cam, v) for v in views])
    R_c, t_c = cv2.calibrateHandEye(
        list(T_wt[:, :3, :3]), list(T_wt[:, :3, 3].reshape(n, 3, 1)),
        list(T_cb[:, :3, :3]), list(T_cb[:, :3, 3].reshape(n, 3, 1)), method=METHODS[method])
    X0 = np.eye(4)
    X0[:3, :3], X0[:3, 3] = R_c, np.asarray(t_c).reshape(3)
    if not np.all(np.isfinite(X0)):
        raise CalibrationError("hand-eye: the closed form gave non-finite values")
    B0 = _mean_pose(np.einsum("nij,jk,nkl->nil", T_wt, X0, T_cb))

    T_tip_w = np.stack([inv(T) for T in T_wt])
    P = [v.P_board for v in views]
    uv = np.concatenate([v.uv for v in views])

    def params_to_poses(p: Array) -> tuple[Array, Array]:
        return X0 @ exp_se3(p[:6]), B0 @ exp_se3(p[6:])

    def residual(p: Array) -> Array:
        X, B = params_to_poses(p)
        X_inv = inv(X)
        pred = [project_points(cam, X_inv @ T_tip_w[i] @ B, P[i]) for i in range(n)]
        return (np.concatenate(pred) - uv).reshape(-1)

    sol = least_squares(residual, np.zeros(12), method="lm", x_scale="jac")
    if not sol.success or not np.all(np.isfinite(sol.x)):
        raise CalibrationError(f"hand-eye: refinement failed ({sol.message})")
    X, B = params_to_poses(sol.x)
    rot, tr = _spread(T_wt, X, T_cb, B)
    return HandEyeFit(
        T_tip_cam=X, T_w_board=B, T_tip_cam_closed_form=X0, rotation_residual_deg=rot,
        translation_residual_m=tr, rms_px=float(np.sqrt(np.mean(sol.fun ** 2))), n_views=n,
        method=method)


STILL_WINDOW_S = 0.1
"""s: the tip must be still this long on either side of an image's time to pair it with mocap."""
STILL_ROT_DEG = 0.2
STILL_TRANS_M = 0.5e-3
"""deg, m: largest motion of the tip within the window that still counts as still."""


def pair_still(t_image_s: ArrayLike, t_pose_s: ArrayLike, T_w_tip: ArrayLike,
               window_s: float = STILL_WINDOW_S, max_rot_deg: float = STILL_ROT_DEG,
               max_trans_m: float = STILL_TRANS_M) -> list[tuple[int, Array]]:
    """Images taken while the tip was still, each with its tip pose: ``[(image index,
    T_w_tip (4, 4))]``.

    ``t_image_s``: (k,) s; ``t_pose_s``: (m,) s and ``T_w_tip``: (m, 4, 4), on one clock. An
    image pairs when at least two poses lie within ``window_s`` of it on each side and they
    move by at most ``max_rot_deg`` / ``max_trans_m`` from the one nearest in time, which it
    takes: a still tip makes mocap and camera timing errors harmless.
    """
    ti = np.asarray(t_image_s, dtype=np.float64).reshape(-1)
    tp = np.asarray(t_pose_s, dtype=np.float64).reshape(-1)
    T = np.asarray(T_w_tip, dtype=np.float64)
    if T.shape != (len(tp), 4, 4):
        raise ShapeError(f"T_w_tip: expected ({len(tp)}, 4, 4), got {T.shape}")
    order = np.argsort(tp, kind="stable")
    tp, T = tp[order], T[order]
    out = []
    for k, t in enumerate(ti):
        lo, hi = np.searchsorted(tp, [t - window_s, t + window_s])
        before = np.count_nonzero(tp[lo:hi] <= t)
        if before < 2 or hi - lo - before < 2:
            continue
        j = lo + int(np.argmin(np.abs(tp[lo:hi] - t)))
        rot = max(_angle_deg(T[j, :3, :3].T @ T[i, :3, :3]) for i in range(lo, hi))
        trans = float(np.linalg.norm(T[lo:hi, :3, 3] - T[j, :3, 3], axis=1).max())
        if rot <= max_rot_deg and trans <= max_trans_m:
            out.append((k, T[j]))
    return out


def to_yaml(T_tip_cam: ArrayLike) -> str:
    """``T_tip_camera.yaml`` text: ``T_tip_cam`` as ``SimParams.T_tip_cam`` takes it (``xyz``
    m, ``quat_xyzw``), and the same as a 4x4 ``matrix`` for reading by eye."""
    T = np.asarray(T_tip_cam, dtype=np.float64)
    if T.shape != (4, 4):
        raise ShapeError(f"T_tip_cam: expected (4, 4), got {T.shape}")
    q = R_to_quat(T[:3, :3])
    rows = "\n".join(f"  - {[float(v) for v in r]}" for r in T)
    return (
        "# camera pose in the tip frame (tdacm calibrate hand-eye); optical camera frame\n"
        "T_tip_cam:\n"
        f"  xyz: {[float(v) for v in T[:3, 3]]}\n"
        f"  quat_xyzw: {[float(v) for v in q]}\n"
        f"matrix:\n{rows}\n"
    )


def from_yaml(text: str) -> Array:
    """(4, 4) ``T_tip_cam`` from :func:`to_yaml` text (its ``T_tip_cam`` entry)."""
    try:
        d = yaml.safe_load(text)
        p = d["T_tip_cam"]
        q = np.asarray(p["quat_xyzw"], dtype=np.float64)
        t = np.asarray(p["xyz"], dtype=np.float64)
    except (yaml.YAMLError, KeyError, TypeError, ValueError) as e:
        raise ConfigError(f"T_tip_camera YAML: expected T_tip_cam: {{xyz, quat_xyzw}} ({e})"
                          ) from None
    if q.shape != (4,) or t.shape != (3,) or not np.all(np.isfinite(t)) \
            or not 0.999 < np.linalg.norm(q) < 1.001:
        raise ConfigError("T_tip_camera YAML: expected xyz (3) and a unit quat_xyzw (4)")
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = quat_to_R(q), t
    return T
