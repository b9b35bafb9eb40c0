"""Render camera images of a :class:`tdacm.scene.Scene`, and their ground truth.

Method: the wall is a plane, so the map from wall coordinates to the (undistorted) image is the
plane-induced homography ``H = K [r1 r2 t]`` of ``T_cam_wall`` (Hartley & Zisserman 2004,
sec. 13.1). The scene's high-resolution wall texture is resampled through it with bilinear
interpolation (``cv2.warpPerspective``), from the pyramid level whose texels are closest to, and
not smaller than, the image pixels (mip-mapping, so far views do not alias). With lens distortion
the per-pixel map goes through the undistorted rays of each pixel (``cv2.remap``). Pixels whose
ray does not hit the front of the wall (beyond its horizon, or a camera behind the wall) show
the scene's background. Per-frame effects (:class:`tdacm.scene.RenderEffects`) follow in the
order of the physics: occluding objects, illumination, defocus blur, sensor noise, 8-bit
quantisation.

Anti-aliasing: the target's edges are drawn into the texture with analytic box-filter coverage,
so after the bilinear resampling an edge sits where the projection puts it to a few hundredths
of a pixel (``tests/render/test_render.py`` measures it).

Cost (640x480, CPU time measured on the shared dev machine): about 0.7 ms grey without effects,
1.2 ms colour, 1.3 ms with noise, 1.8 ms with noise and blur, 2.6 ms with every effect, 2.8 ms
with lens distortion (the remap path). ``build_scene`` costs 0.1-0.5 s once per scene.

>>> import numpy as np
>>> from tdacm.camera import CameraIntrinsics
>>> from tdacm.scene import SceneParams, build_scene
>>> sc = build_scene(SceneParams())
>>> T_w_cam = look_at([0.0, -0.4, 1.0], [0.0, 0.0, 1.0])
>>> img = render(sc, CameraIntrinsics(), T_w_cam)
>>> img.shape, img.dtype.name, int(img[240, 320]) < 100   # the triangle is in the centre
((480, 640), 'uint8', True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from tdacm.camera import (
    CameraIntrinsics,
    normalize,
    project_points,
    project_segment,
)
from tdacm.errors import ConfigError, NumericalError, ShapeError
from tdacm.lines import project_line
from tdacm.scene import RenderEffects, Scene

Array = NDArray[np.float64]

Z_MIN = 1e-3
"""m: segments are clipped to this depth before projection (ground truth endpoints)."""
VISIBILITY_SAMPLES = 65
"""Points per 3D line sampled to decide whether (part of) it is inside the image."""


def look_at(eye_w: ArrayLike, target_w: ArrayLike, up_w: ArrayLike = (0.0, 0.0, 1.0)) -> Array:
    """``T_w_cam`` (4, 4) of an optical camera at ``eye_w`` looking at ``target_w`` (m, world).

    Camera z points at the target, x to the right, y down (image up ~ ``up_w``).
    """
    eye = np.asarray(eye_w, float)
    z = np.asarray(target_w, float) - eye
    nz = np.linalg.norm(z)
    if nz < 1e-12:
        raise NumericalError("look_at: eye and target coincide")
    z /= nz
    x = np.cross(z, np.asarray(up_w, float))
    nx = np.linalg.norm(x)
    if nx < 1e-9:
        raise NumericalError("look_at: viewing direction is parallel to up")
    x /= nx
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


def _check_pose(T: ArrayLike) -> Array:
    M = np.asarray(T, dtype=np.float64)
    if M.shape != (4, 4):
        raise ShapeError(f"T_w_cam: expected a (4, 4) homogeneous transform, got {M.shape}")
    if not np.all(np.isfinite(M)):
        raise NumericalError("T_w_cam: non-finite entries")
    return M


def _inv(T: Array) -> Array:
    R, t = T[:3, :3], T[:3, 3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ t
    return out


@lru_cache(maxsize=8)
def _pixel_rays(cam: CameraIntrinsics) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Undistorted normalised (x, y) of every pixel centre, (H, W) float32 each (cached per K);
    NaN where a pixel has no ray in front of the camera (a fisheye's rim past 90 deg), which
    the remap then draws as background."""
    u, v = np.meshgrid(np.arange(cam.width, dtype=np.float64), np.arange(cam.height,
                                                                          dtype=np.float64))
    xy = normalize(cam, np.column_stack([u.ravel(), v.ravel()]), strict=False)
    x = xy[:, 0].reshape(cam.height, cam.width).astype(np.float32)
    y = xy[:, 1].reshape(cam.height, cam.width).astype(np.float32)
    x.setflags(write=False)
    y.setflags(write=False)
    return x, y


def _level_matrix(level: int) -> Array:
    """Level-0 texel -> level-k texel: cv2.pyrDown centres its output pixel i on input 2 i."""
    f = 2.0**-level
    return np.array([[f, 0.0, 0.0], [0.0, f, 0.0], [0.0, 0.0, 1.0]])


def _texel_scale(G: Array, x: float, y: float) -> float:
    """sqrt |det| of the Jacobian of the homography G ((x, y) -> texel) at (x, y)."""
    q = G @ np.array([x, y, 1.0])
    if q[2] <= 0:
        return math.inf
    J = (G[:2, :2] * q[2] - np.outer(q[:2], G[2, :2])) / q[2] ** 2
    return math.sqrt(abs(float(np.linalg.det(J))))


def _fill(img: NDArray, mask: NDArray[np.bool_], color: tuple[float, float, float]) -> None:
    if img.ndim == 3:
        img[mask] = np.clip(np.round(color), 0, 255).astype(np.uint8)
    else:
        img[mask] = np.uint8(np.clip(round(color[0]), 0, 255))


def render(
    scene: Scene,
    cam: CameraIntrinsics,
    T_w_cam: ArrayLike,
    rng: np.random.Generator | None = None,
    *,
    effects: RenderEffects | None = None,
) -> NDArray[np.uint8]:
    """Draw the image the camera sees: uint8 (H, W) grey or (H, W, 3) BGR (``scene.params.color``).

    ``cam``: intrinsics (distortion honoured); ``T_w_cam`` (4, 4): camera (optical) pose in
    world; ``rng``: drives the random per-frame effects (required if they are random);
    ``effects``: overrides ``scene.params.effects`` for this frame. Deterministic given the rng.
    """
    fx = scene.params.effects if effects is None else effects
    if fx.needs_rng and rng is None:
        raise ConfigError("render: these RenderEffects are random; pass an rng")
    T_w_cam = _check_pose(T_w_cam)
    T_wall_cam = _inv(scene.T_w_wall) @ T_w_cam
    H, W = cam.height, cam.width
    shape = (H, W, 3) if scene.params.color else (H, W)

    # camera behind (or in) the wall plane: it sees only the back, drawn as background
    if T_wall_cam[2, 3] <= 0.0:
        back = np.empty(shape, np.uint8)
        _fill(back, np.ones((H, W), bool), scene.background_color)
        return _apply_effects(back, fx, rng, cam)

    T_cam_wall = _inv(T_wall_cam)
    M = T_cam_wall[:3, [0, 1, 3]]  # wall (u, v, 1) -> camera point (X, Y, Z)
    Minv = np.linalg.inv(M)  # normalised (x, y, 1) -> (u, v, 1) / Z
    G0 = scene.A_tex_wall @ Minv  # normalised -> level-0 texel (homogeneous; q[2] = 1/Z)
    Kinv = np.linalg.inv(cam.K)

    # visibility: q[2] = Minv[2] . (x, y, 1) > 0 is a half plane in undistorted coordinates
    corners, centre = _view_samples(cam, Kinv)
    hz = Minv[2]
    vis = [hz[0] * x + hz[1] * y + hz[2] > 0 for x, y in corners]

    level = _mip_level(scene, cam, G0 @ Kinv, [centre] + [
        c for c, ok in zip(corners, vis, strict=True) if ok])
    Gl = _level_matrix(level) @ G0
    if cam.has_distortion:
        img = _warp_distorted(scene, scene.texture[level], Gl, cam)
    else:
        img = _warp_pinhole(scene, scene.texture[level], Gl, Kinv, hz, vis, cam)
    return _apply_effects(img, fx, rng, cam)


def _view_samples(
    cam: CameraIntrinsics, Kinv: Array
) -> tuple[list[tuple[float, float]], tuple[float, float]]:
    """The image's four corner pixels and its centre as undistorted normalised (x, y) (1)."""
    H, W = cam.height, cam.width
    if cam.has_distortion:
        xs, ys = _pixel_rays(cam)
        corners = [(float(xs[r, c]), float(ys[r, c])) for r, c in
                   ((0, 0), (0, W - 1), (H - 1, 0), (H - 1, W - 1))]
        return corners, (float(xs[H // 2, W // 2]), float(ys[H // 2, W // 2]))
    pc = np.array([[0, 0, 1], [W - 1, 0, 1], [0, H - 1, 1], [W - 1, H - 1, 1]], float) @ Kinv.T
    corners = [(float(a), float(b)) for a, b, _ in pc]
    cc = Kinv @ np.array([(W - 1) / 2, (H - 1) / 2, 1.0])
    return corners, (float(cc[0]), float(cc[1]))


def _mip_level(
    scene: Scene, cam: CameraIntrinsics, G_px: Array, samples: list[tuple[float, float]]
) -> int:
    """The pyramid level from the texel footprint of one pixel at the first of ``samples``
    (normalised (x, y): the centre, then the visible corners) where it is finite; ``G_px``
    (3, 3) maps an undistorted pixel to a level-0 texel."""
    scale = math.inf
    for x, y in samples:
        p = cam.K @ np.array([x, y, 1.0])
        scale = _texel_scale(G_px, float(p[0]), float(p[1]))
        if math.isfinite(scale):
            break
    n_lv = len(scene.texture)
    return 0 if not math.isfinite(scale) or scale <= 1.0 else min(n_lv - 1, int(math.log2(scale)))


def _border(scene: Scene) -> float | tuple[float, ...]:
    """The wall's colour as OpenCV's borderValue (outside the textured extent)."""
    wall = scene.wall_color
    return tuple(float(c) for c in wall) if scene.params.color else float(wall[0])


def _warp_pinhole(
    scene: Scene, tex: NDArray[np.uint8], Gl: Array, Kinv: Array, hz: Array, vis: list[bool],
    cam: CameraIntrinsics,
) -> NDArray[Any]:
    """The texture level ``tex`` through the homography of ``Gl`` (3, 3; normalised -> level
    texel), background beyond the horizon ``hz`` (3,; ``vis``: which corners see the wall)."""
    H, W = cam.height, cam.width
    H_px = np.linalg.inv(Gl @ Kinv)  # level texel -> pixel
    img: NDArray[Any] = cv2.warpPerspective(tex, H_px, (W, H), flags=cv2.INTER_LINEAR,
                                            borderMode=cv2.BORDER_CONSTANT,
                                            borderValue=_border(scene))
    if not all(vis):
        hp = hz @ Kinv  # half plane in pixel coordinates
        if any(vis):
            u = np.arange(W, dtype=np.float32)[None, :]
            v = np.arange(H, dtype=np.float32)[:, None]
            mask = (hp[0] * u + hp[1] * v + hp[2]) <= 0
        else:
            mask = np.ones((H, W), bool)
        _fill(img, mask, scene.background_color)
    return img


def _warp_distorted(
    scene: Scene, tex: NDArray[np.uint8], Gl: Array, cam: CameraIntrinsics
) -> NDArray[Any]:
    """:func:`_warp_pinhole` with lens distortion: a per-pixel map through each pixel's
    undistorted ray (``cv2.remap``)."""
    xs, ys = _pixel_rays(cam)
    g = Gl.astype(np.float32)
    qz = g[2, 0] * xs + g[2, 1] * ys + g[2, 2]
    visible = qz > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_z = np.where(visible, 1.0 / qz, np.float32(0.0)).astype(np.float32)
    mapx = (g[0, 0] * xs + g[0, 1] * ys + g[0, 2]) * inv_z
    mapy = (g[1, 0] * xs + g[1, 1] * ys + g[1, 2]) * inv_z
    mapx[~visible] = -1e6
    img: NDArray[Any] = cv2.remap(tex, mapx, mapy, cv2.INTER_LINEAR,
                                  borderMode=cv2.BORDER_CONSTANT, borderValue=_border(scene))
    if not bool(visible.all()):
        _fill(img, ~visible, scene.background_color)
    return img


NOISE_POOL_SIZE = 1 << 21
"""Samples in the pool of unit Gaussian noise that frames draw windows from (2M float32)."""


@lru_cache(maxsize=1)
def _noise_pool() -> NDArray[np.float32]:
    """Unit Gaussian samples (fixed seed). A frame takes a window at an offset drawn from its
    rng: i.i.d. within a frame, seeded across frames, and ~10x cheaper than fresh draws."""
    pool = np.random.default_rng(0x7DAC).standard_normal(NOISE_POOL_SIZE, dtype=np.float32)
    pool.setflags(write=False)
    return pool


def _unit_noise(rng: np.random.Generator, shape: tuple[int, ...]) -> NDArray[np.float32]:
    n = int(np.prod(shape))
    pool = _noise_pool()
    if n > pool.size // 2:
        return rng.standard_normal(shape, dtype=np.float32)
    start = int(rng.integers(0, pool.size - n))
    return pool[start:start + n].reshape(shape)


@lru_cache(maxsize=4)
def _centred_grid(H: int, W: int) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    u = (np.arange(W, dtype=np.float32) - (W - 1) / 2)[None, :]
    v = (np.arange(H, dtype=np.float32) - (H - 1) / 2)[:, None]
    return u, v


def _apply_effects(
    img: NDArray[np.uint8], fx: RenderEffects, rng: np.random.Generator | None,
    cam: CameraIntrinsics,
) -> NDArray[np.uint8]:
    """Occluders, defocus, illumination (gain, offset, gradient), sensor noise, quantisation.

    Blur is applied before the (smooth, nearly commuting) illumination so that it runs on
    8-bit data; the order is otherwise the physical one.
    """
    if fx.is_identity:
        return img
    H, W = img.shape[:2]

    def draw(r: tuple[float, float]) -> float:
        if r[0] == r[1]:
            return r[0]
        assert rng is not None  # needs_rng was checked by render
        return float(rng.uniform(r[0], r[1]))

    if fx.occlusion_patches:
        assert rng is not None
        for _ in range(fx.occlusion_patches):
            c = rng.uniform((0, 0), (W, H))
            size = rng.uniform(*fx.occlusion_size_px)
            k = int(rng.integers(3, 8))
            ang = np.sort(rng.uniform(0, 2 * math.pi, k))
            rad = size / 2 * rng.uniform(0.5, 1.0, k)
            pts = c + np.column_stack([np.cos(ang), np.sin(ang)]) * rad[:, None]
            col = rng.uniform(0, 255, 3 if img.ndim == 3 else 1)
            cv2.fillPoly(img, [np.round(pts * 16).astype(np.int32)],
                         tuple(float(v) for v in col), lineType=cv2.LINE_AA, shift=4)

    gain = draw(fx.gain)
    offset = draw(fx.offset)
    sigma_blur = draw(fx.blur_sigma_px)
    if sigma_blur > 0:
        img = np.asarray(cv2.GaussianBlur(img, (0, 0), sigma_blur), dtype=np.uint8)
    photometric = fx.gradient > 0 or gain != 1.0 or offset != 0.0
    noisy = fx.noise_sigma > 0 or fx.shot_noise > 0
    if not (photometric or noisy):
        return img
    f = img.astype(np.float32)
    if fx.gradient > 0:
        assert rng is not None
        phi = float(rng.uniform(0, 2 * math.pi))
        slope = rng.uniform(0, fx.gradient) / W
        u, v = _centred_grid(H, W)
        gmap = (1.0 + slope * math.cos(phi) * u) + slope * math.sin(phi) * v
        gmap *= gain
        f *= gmap[:, :, None] if f.ndim == 3 else gmap
    elif gain != 1.0:
        f *= gain
    if offset:
        f += offset
    if noisy:
        assert rng is not None
        n = _unit_noise(rng, f.shape)
        if fx.shot_noise > 0:
            f += n * np.sqrt(fx.noise_sigma**2 + fx.shot_noise * np.maximum(f, 0.0))
        else:
            f += n * np.float32(fx.noise_sigma)
    np.add(f, 0.5, out=f)
    np.clip(f, 0, 255, out=f)
    return f.astype(np.uint8)


# ------------------------------------------------------------------------- ground truth


@dataclass(frozen=True)
class LineTruth:
    """Ground truth of the scene's target lines in one view.

    ``lines`` (N, 2): ``(theta, rho)`` in normalised coordinates, canonical branch of
    ``tdacm.lines`` (``x sin theta + y cos theta = rho``); ``segments_px`` (N, 2, 2): endpoints
    (px, distortion applied) of each 3D segment clipped to depth ``Z_MIN`` (NaN if fully
    behind); ``segments_w`` (N, 2, 3) the 3D endpoints; ``in_view`` (N,): some part of the
    segment projects inside the image at positive depth; ``plane_cam`` (4,) the wall plane
    ``(a, b, c, d)`` in the camera frame (for the interaction matrix).
    """

    lines: Array
    segments_px: Array
    segments_w: Array
    in_view: NDArray[np.bool_]
    plane_cam: Array


def _plane_in_cam(plane_w: Array, T_w_cam: Array) -> Array:
    n_c = T_w_cam[:3, :3].T @ plane_w[:3]
    d_c = float(plane_w[:3] @ T_w_cam[:3, 3] + plane_w[3])
    return np.concatenate([n_c, [d_c]])


def line_truth(scene: Scene, cam: CameraIntrinsics, T_w_cam: ArrayLike,
               segments_w: ArrayLike | None = None) -> LineTruth:
    """Ground truth ``(theta, rho)`` and pixel endpoints of the target lines (or ``segments_w``,
    (N, 2, 3) world) seen by ``cam`` at ``T_w_cam``. Raises NumericalError for a line that
    passes through the camera centre."""
    T_w_cam = _check_pose(T_w_cam)
    T_cam_w = _inv(T_w_cam)
    segs = scene.lines_3d() if segments_w is None else np.asarray(segments_w, float)
    if segs.ndim != 3 or segs.shape[1:] != (2, 3):
        raise ShapeError(f"segments_w: expected (N, 2, 3), got {segs.shape}")
    lines = np.empty((len(segs), 2))
    px = np.full((len(segs), 2, 2), np.nan)
    in_view = np.zeros(len(segs), bool)
    t = np.linspace(0.0, 1.0, VISIBILITY_SAMPLES)[:, None]
    for i, (a, b) in enumerate(segs):
        lines[i] = project_line(T_cam_w, a, b)
        seg = project_segment(cam, T_cam_w, a, b, z_min=Z_MIN)
        if seg is not None:
            px[i] = seg
        pts = a + t * (b - a)
        Pc = pts @ T_cam_w[:3, :3].T + T_cam_w[:3, 3]
        front = Pc[:, 2] > Z_MIN
        if front.any():
            uv = project_points(cam, T_cam_w, pts[front])
            inside = ((uv[:, 0] >= -0.5) & (uv[:, 0] <= cam.width - 0.5)
                      & (uv[:, 1] >= -0.5) & (uv[:, 1] <= cam.height - 0.5))
            in_view[i] = bool(inside.any())
    for a in (lines, px, in_view):
        a.setflags(write=False)
    return LineTruth(lines, px, segs, in_view, _plane_in_cam(scene.plane_w, T_w_cam))


def tag_truth(scene: Scene, cam: CameraIntrinsics, T_w_cam: ArrayLike) -> Array:
    """(n, 4, 2) pixel corners of the scene's tags, cv2.aruco order; NaN behind the camera."""
    T_cam_w = _inv(_check_pose(T_w_cam))
    c = scene.tag_corners_w
    if c.shape[0] == 0:
        return np.zeros((0, 4, 2))
    return project_points(cam, T_cam_w, c.reshape(-1, 3)).reshape(-1, 4, 2)
