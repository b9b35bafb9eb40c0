"""Training and evaluation data for the learned line matcher: rendered view pairs + ground truth.

A *view* is a rendered grey image with the known 3D lines of its scene; a *pair* is two views of
one scene (reference and current) with a viewpoint change, each view with its own illumination,
blur, noise and occluders. Ground-truth line correspondences between the LSD detections of the
two views come from the known 3D lines:

* A detection belongs to 3D line ``k`` if both endpoints lie within the projected stroke
  (half-width + ``tol_px``) of line ``k``, its angle is within ``tol_deg``, and it lies inside the
  projected extent. Its endpoints are back-projected onto the wall plane, which gives its signed
  offset on the wall from the line's centre (the centre line of a stroke or a filled shape's
  boundary: 0; the two edges of a wide stroke: -w/2 and +w/2) and its extent along the line.
* Detections of the same 3D line in the two views whose offsets agree (within
  ``offset_tol_px`` of each view, expressed on the wall) and whose extents overlap by at least
  ``min_overlap`` of the shorter one are candidates; a 1-1 assignment maximises the total
  overlap.
* Labels per detection: the index of its match in the other view (>= 0), ``UNMATCHED`` (-1: a
  known-line detection with no counterpart, or an occluder edge) or ``IGNORE`` (-2: not on any
  known line and not an occluder edge, e.g. texture; such detections are left out of the loss
  and of precision/recall).

The scenes come from the renderer (:mod:`tdacm.vision.learned.render_source`) or from the
stand-in generator (:mod:`tdacm.vision.learned.standin`: a textured wall, the 0.2 m target
triangle, distractors, per-view illumination, shadows, occluders, blur and noise).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from tdacm.errors import ConfigError
from tdacm.vision.learned.features import FrontEndParams, detect_segments

SOURCES = ("renderer", "standin", "mixed")
"""``renderer``: tdacm.render scenes; ``standin``: the cv2-drawn scenes below; ``mixed``: 3:1."""

UNMATCHED = -1
IGNORE = -2

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Line3D:
    """A painted straight stroke on the wall: endpoints (3,) m in world, stroke width m."""

    P1_w: Array
    P2_w: Array
    width_m: float
    is_target: bool


@dataclass(frozen=True)
class View:
    """One rendered view.

    image: (H, W) uint8; K: (3, 3); T_w_cam: (4, 4) camera pose in world; lines: the scene's
    3D lines; occluder_mask: (H, W) bool, pixels covered by occluders (True = occluded);
    plane_w: (4,) wall plane (n, d) with n . P + d = 0 in world.
    """

    image: NDArray[np.uint8]
    K: Array
    T_w_cam: Array
    lines: tuple[Line3D, ...]
    occluder_mask: NDArray[np.bool_]
    plane_w: Array


@dataclass(frozen=True)
class LabelParams:
    """Ground-truth tolerances (see the module docstring); pixels of the 640x480 image."""

    tol_px: float = 2.0
    offset_tol_px: float = 1.0
    tol_deg: float = 4.0
    extent_margin_px: float = 4.0
    min_overlap: float = 0.3
    occluder_dist_px: float = 3.0


@dataclass(frozen=True)
class Difficulty:
    """Ranges of the scene generator. Each is sampled uniformly per scene or per view.

    Scene: ``n_distractors`` lines (a fraction ``parallel_distractor_p`` parallel to and near a
    target edge in the stand-in). Views: ``distance_m``, ``tilt_deg`` and ``roll_deg`` of the
    first camera; the second is turned by up to ``rel_rot_deg`` and moved by up to
    ``rel_trans_m``. ``wall_occluders``: patches stuck on the wall over the target's edges
    (renderer scenes). Per view: ``occluder_p`` (1-2 occluders in front of the wall), ``shadow_p``,
    exposure ``gain``, illumination ``gradient`` (std of the slope per image width), level
    ``offset`` (+-), Gaussian ``blur_sigma`` (px) and ``noise_sigma`` (grey levels).
    """

    n_distractors: tuple[int, int] = (2, 14)
    parallel_distractor_p: float = 0.5
    distance_m: tuple[float, float] = (0.22, 0.55)
    tilt_deg: float = 25.0
    roll_deg: float = 20.0
    rel_rot_deg: float = 12.0
    rel_trans_m: float = 0.06
    occluder_p: float = 0.6
    wall_occluders: tuple[int, int] = (0, 2)
    shadow_p: float = 0.4
    gain: tuple[float, float] = (0.45, 1.5)
    gradient: float = 0.4
    offset: float = 25.0
    blur_sigma: tuple[float, float] = (0.0, 1.6)
    noise_sigma: tuple[float, float] = (0.0, 8.0)


@dataclass(frozen=True)
class Pair:
    """Two views, their selected detections (L, 2, 2) px and labels (L,) (see module doc)."""

    view0: View
    view1: View
    seg0: Array
    seg1: Array
    labels0: NDArray[np.int64]
    labels1: NDArray[np.int64]
    keys0: list[tuple[int, int] | None] = field(default_factory=list)
    keys1: list[tuple[int, int] | None] = field(default_factory=list)


# ----------------------------------------------------------------------------- geometry

WALL_PLANE_W = np.array([0.0, 1.0, 0.0, 0.0])
"""The wall: the world XZ plane (y = 0); the camera looks at it from y < 0."""

TRIANGLE_SIDE_M = 0.2


def triangle_vertices_w(side: float = TRIANGLE_SIDE_M) -> Array:
    """(3, 3) vertices in world of an equilateral triangle centred at the origin on the XZ plane."""
    r = side / np.sqrt(3.0)
    ang = np.deg2rad([90.0, 210.0, 330.0])
    return np.stack([r * np.cos(ang), np.zeros(3), r * np.sin(ang)], 1)


def default_K(width: int = 640, height: int = 480, fx: float = 525.0) -> Array:
    return np.array([[fx, 0.0, (width - 1) / 2.0], [0.0, fx, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def _rot(axis: Array, angle: float) -> Array:
    return np.asarray(cv2.Rodrigues((np.asarray(axis, float) * angle).reshape(3, 1))[0], float)


R_W_CAM_FACING = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
"""Camera facing the wall: optical z = world +y, x = world +x, y = world -z."""


def sample_camera(rng: np.random.Generator, d: Difficulty, aim_w: Array) -> Array:
    """A camera pose T_w_cam looking at ``aim_w`` from a random distance, tilt and roll."""
    dist = rng.uniform(*d.distance_m)
    tilt = np.deg2rad(rng.uniform(0, d.tilt_deg))
    az = rng.uniform(0, 2 * np.pi)
    # viewing direction (world), tilted away from the wall normal
    n = np.array([0.0, 1.0, 0.0])
    perp = np.array([np.cos(az), 0.0, np.sin(az)])
    z_c = np.cos(tilt) * n + np.sin(tilt) * perp
    C = aim_w - dist * z_c
    y_c = np.array([0.0, 0.0, -1.0])
    y_c = y_c - z_c * (y_c @ z_c)
    y_c /= np.linalg.norm(y_c)
    x_c = np.cross(y_c, z_c)
    R = np.stack([x_c, y_c, z_c], 1)
    R = R @ _rot(np.array([0.0, 0.0, 1.0]), np.deg2rad(rng.uniform(-d.roll_deg, d.roll_deg)))
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = C
    return T


def perturb_camera(rng: np.random.Generator, T_w_cam: Array, d: Difficulty) -> Array:
    """A second pose near ``T_w_cam``: rotation up to rel_rot_deg, translation up to rel_trans_m."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    R = T_w_cam[:3, :3] @ _rot(axis, np.deg2rad(rng.uniform(0, d.rel_rot_deg)))
    t = T_w_cam[:3, 3] + rng.uniform(-1, 1, 3) * d.rel_trans_m
    t[1] = min(t[1], -0.12)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def wall_homography(K: Array, T_w_cam: Array) -> Array:
    """H mapping wall coordinates (x, z, 1) (m, world) to pixels: u ~ K [r_x r_z t] (x, z, 1)."""
    T_cam_w = np.linalg.inv(T_w_cam)
    R, t = T_cam_w[:3, :3], T_cam_w[:3, 3]
    return K @ np.stack([R[:, 0], R[:, 2], t], 1)


def backproject_to_plane(K: Array, T_w_cam: Array, uv: Array, plane_w: Array) -> Array:
    """Pixels (N, 2) -> points (N, 3) in world on the plane n . P + d = 0 (ray intersection)."""
    rays_c = np.linalg.solve(K, np.vstack([uv.T, np.ones(len(uv))]))
    R, C = T_w_cam[:3, :3], T_w_cam[:3, 3]
    rays_w = R @ rays_c
    n, dd = plane_w[:3], plane_w[3]
    s = -(n @ C + dd) / (n @ rays_w)
    return (C[:, None] + rays_w * s).T


def project(K: Array, T_w_cam: Array, P_w: Array) -> tuple[Array, Array]:
    """World points (N, 3) -> pixels (N, 2) and depths (N,)."""
    T_cam_w = np.linalg.inv(T_w_cam)
    Pc = P_w @ T_cam_w[:3, :3].T + T_cam_w[:3, 3]
    return (Pc[:, :2] / Pc[:, 2:3]) @ K[:2, :2].T + K[:2, 2], Pc[:, 2]


# ----------------------------------------------------------------------------- ground truth


@dataclass(frozen=True)
class Association:
    """Per detection of one view: ``line`` (N,) index of its 3D line or -1, ``offset_m`` (N,)
    signed distance on the wall from the 3D line's centre (m), ``tol_m`` (N,) the pixel
    tolerance expressed on the wall (m), ``extent`` (N, 2) sorted parameters along the 3D
    segment (0 = P1, 1 = P2), ``occluder_edge`` (N,) bool."""

    line: NDArray[np.int64]
    offset_m: Array
    tol_m: Array
    extent: Array
    occluder_edge: NDArray[np.bool_]


def associate(view: View, seg: Array, p: LabelParams) -> Association:
    """Assign each detection to the known 3D line it lies on (see the module docstring)."""
    n = len(seg)
    line = np.full(n, -1, np.int64)
    off_m = np.full(n, np.nan)
    tol_m = np.full(n, np.nan)
    ext = np.full((n, 2), np.nan)
    if n == 0:
        return Association(line, off_m, tol_m, ext, np.zeros(0, bool))
    H, W = view.image.shape[:2]
    f = view.K[0, 0]
    k_occ = 2 * round(p.occluder_dist_px) + 1
    occ_near = cv2.dilate(view.occluder_mask.astype(np.uint8), np.ones((k_occ, k_occ), np.uint8))
    t_s = np.linspace(0.0, 1.0, 9)
    pts = seg[:, 0, None] + (seg[:, 1] - seg[:, 0])[:, None] * t_s[None, :, None]
    ix = np.clip(np.round(pts[..., 0]).astype(int), 0, W - 1)
    iy = np.clip(np.round(pts[..., 1]).astype(int), 0, H - 1)
    occ_edge = occ_near.astype(bool)[iy, ix].mean(1) > 0.5
    d_seg = seg[:, 1] - seg[:, 0]
    u_seg = d_seg / np.maximum(np.linalg.norm(d_seg, axis=1), 1e-9)[:, None]
    Pw = backproject_to_plane(view.K, view.T_w_cam, seg.reshape(-1, 2), view.plane_w).reshape(
        n, 2, 3
    )
    depth = np.linalg.norm(Pw - view.T_w_cam[:3, 3], axis=2).mean(1)
    best = np.full(n, np.inf)
    n_plane = view.plane_w[:3] / np.linalg.norm(view.plane_w[:3])
    for k, ln in enumerate(view.lines):
        uv, z = project(view.K, view.T_w_cam, np.stack([ln.P1_w, ln.P2_w]))
        if np.any(z <= 0):
            continue
        e = uv[1] - uv[0]
        le = np.linalg.norm(e)
        if le < 1.0:
            continue
        ue = e / le
        nrm = np.array([-ue[1], ue[0]])
        half_w = 0.5 * ln.width_m * f / float(np.mean(z))
        dist = np.abs((seg - uv[0]) @ nrm)  # (n, 2) px from the stroke centre line
        along = (seg - uv[0]) @ ue
        cosang = np.abs(u_seg @ ue)
        ok = (
            (dist.max(1) <= half_w + p.tol_px)
            & (cosang >= np.cos(np.deg2rad(p.tol_deg)))
            & (along.min(1) >= -p.extent_margin_px)
            & (along.max(1) <= le + p.extent_margin_px)
        )
        D = ln.P2_w - ln.P1_w
        side = np.cross(n_plane, D / np.linalg.norm(D))  # in-plane normal of the 3D line
        o = ((Pw - ln.P1_w) @ side).mean(1)
        score = dist.mean(1)
        for i in np.flatnonzero(ok & (score < best)):
            best[i] = score[i]
            line[i] = k
            off_m[i] = o[i]
            tol_m[i] = p.offset_tol_px * depth[i] / f
            t = (Pw[i] - ln.P1_w) @ D / (D @ D)
            ext[i] = np.sort(t)
    return Association(line, off_m, tol_m, ext, occ_edge & (line < 0))


def label_pair(view0: View, view1: View, seg0: Array, seg1: Array, p: LabelParams) -> Pair:
    """Labels of both views' detections (see the module docstring)."""
    a0 = associate(view0, seg0, p)
    a1 = associate(view1, seg1, p)
    lab0 = np.where(a0.occluder_edge | (a0.line >= 0), UNMATCHED, IGNORE).astype(np.int64)
    lab1 = np.where(a1.occluder_edge | (a1.line >= 0), UNMATCHED, IGNORE).astype(np.int64)
    n0, n1 = len(seg0), len(seg1)
    if n0 and n1:
        same = (a0.line[:, None] == a1.line[None, :]) & (a0.line[:, None] >= 0)
        close = np.abs(a0.offset_m[:, None] - a1.offset_m[None, :]) <= (
            a0.tol_m[:, None] + a1.tol_m[None, :]
        )
        e0, e1 = a0.extent, a1.extent
        inter = np.minimum(e0[:, None, 1], e1[None, :, 1]) - np.maximum(e0[:, None, 0], e1[None, :, 0])
        shorter = np.minimum((e0[:, 1] - e0[:, 0])[:, None], (e1[:, 1] - e1[:, 0])[None, :])
        with np.errstate(invalid="ignore", divide="ignore"):
            frac = np.where(same & close & (shorter > 0), inter / shorter, 0.0)
        ov = np.where(frac >= p.min_overlap, frac, 0.0)
        if ov.any():
            r, c = linear_sum_assignment(-ov)
            for i, j in zip(r, c, strict=True):
                if ov[i, j] > 0:
                    lab0[i] = j
                    lab1[j] = i
            # a candidate that lost the assignment to another piece is ambiguous: ignore it
            lab0[(lab0 == UNMATCHED) & ov.any(1)] = IGNORE
            lab1[(lab1 == UNMATCHED) & ov.any(0)] = IGNORE
    keys0 = [None if k < 0 else (int(k), 0) for k in a0.line]
    keys1 = [None if k < 0 else (int(k), 0) for k in a1.line]
    return Pair(view0, view1, seg0, seg1, lab0, lab1, keys0, keys1)


def make_pairs(
    rng: np.random.Generator,
    d: Difficulty,
    front: FrontEndParams,
    label: LabelParams,
    source: str = "renderer",
    n_pairs: int = 1,
) -> list[Pair]:
    """Render up to ``n_pairs`` pairs of one scene from ``source`` (one of :data:`SOURCES`)
    and label their detections."""
    if source == "mixed":
        source = "renderer" if rng.random() < 0.75 else "standin"
    if source == "standin":
        from tdacm.vision.learned.standin import standin_pairs

        views = standin_pairs(rng, d, n_pairs)
    elif source == "renderer":
        from tdacm.vision.learned.render_source import renderer_pairs

        views = renderer_pairs(rng, d, n_pairs)
    else:
        raise ConfigError(f"unknown scene source {source!r}; expected one of {SOURCES}")
    out = []
    for v0, v1 in views:
        s0 = detect_segments(v0.image, front)
        s1 = detect_segments(v1.image, front)
        out.append(label_pair(v0, v1, s0, s1, label))
    return out
