"""The camera's world: a textured wall carrying the paper's triangle target, tags and clutter.

Paper s4 (Simulation Studies): "The target is an equilateral triangle with a side of 0.2 m lying in the XZ
plane of the inertial frame"; the contactless experiment puts AprilTag markers at its vertices
and servos the lines through the tag centres. :func:`build_scene` turns :class:`SceneParams`
(immutable, validated) into a :class:`Scene`: the wall's pose and plane, the 3D ground truth
(triangle edges, tag corners, distractor segments) and a high-resolution **wall texture**
(an image pyramid in wall coordinates) that :func:`tdacm.render.render` warps into the camera.

Frames and units:

* ``wall``: origin on the wall, z = the wall normal pointing to the free side (where the robot
  is), x along the wall, y = "up" projected on the wall. A wall point is ``(u, v)`` m in wall x, y.
  Default: the world XZ plane (``y_w = 0``), robot on the ``y_w < 0`` side looking along +y_w,
  so wall x = world x and wall y = world z.
* Texture texel ``(i, j)`` (column, row; centres at integers, OpenCV convention) shows the wall
  as seen from the front: ``i = (u - u_min) px_per_m - 0.5``, ``j = (v_max - v) px_per_m - 0.5``.
* Intensities are 8-bit levels (0 black .. 255 white); colours are BGR (OpenCV order).

Everything random (texture, distractors, occluders) is drawn from the ``np.random.Generator``
passed in, so a seed gives a bit-identical scene. Drawing uses analytic coverage for the target
(exact sub-texel edges) and OpenCV's anti-aliased primitives with 4 fractional bits for clutter.

>>> sc = build_scene(SceneParams())
>>> sc.lines_3d().shape
(3, 2, 3)
>>> [round(float(x), 12) for x in sc.plane_w]   # the plane y = 0, normal toward -y
[0.0, -1.0, 0.0, 0.0]
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from tdacm.errors import ConfigError

Array = NDArray[np.float64]
Color = tuple[float, float, float]

TAG_CELLS = 8
"""AprilTag 36h11: 6x6 data bits + a one-cell black border = 8 cells across (cv2.aruco)."""
MAX_TEXELS = 64_000_000
"""Largest texture (texels per channel) build_scene accepts (about 64 MB grey, level 0)."""


def _gray(c: float | Color) -> Color:
    if isinstance(c, int | float):
        return (float(c), float(c), float(c))
    t = tuple(float(x) for x in c)
    if len(t) != 3:
        raise ConfigError(f"colour: expected a grey level or (b, g, r), got {c!r}")
    return (t[0], t[1], t[2])


@dataclass(frozen=True)
class RenderEffects:
    """Per-frame, image-space effects of :func:`tdacm.render.render` (camera and lighting).

    Ranges ``(lo, hi)`` are drawn uniformly per frame from the render's ``rng``; a degenerate
    range (lo == hi) is a fixed value and needs no rng.

    * ``gain``: multiplicative exposure (1); ``offset``: additive level (DN).
    * ``gradient``: max illumination slope, fraction of the mean per image width (1); the
      direction is random. 0 = uniform lighting.
    * ``occlusion_patches``: number of opaque blobs (polygons) in front of the wall, each covering
      ``occlusion_size_px`` (lo, hi) px across, random grey.
    * ``blur_sigma_px``: Gaussian defocus sigma (px); 0 = off.
    * ``noise_sigma``: additive Gaussian sensor noise (DN, std); ``shot_noise``: extra variance
      per DN of signal (DN), a simple Poisson-like term. 0 = off.
    """

    gain: tuple[float, float] = (1.0, 1.0)
    offset: tuple[float, float] = (0.0, 0.0)
    gradient: float = 0.0
    occlusion_patches: int = 0
    occlusion_size_px: tuple[float, float] = (40.0, 120.0)
    blur_sigma_px: tuple[float, float] = (0.0, 0.0)
    noise_sigma: float = 0.0
    shot_noise: float = 0.0

    def __post_init__(self) -> None:
        for name in ("gain", "offset", "occlusion_size_px", "blur_sigma_px"):
            lo, hi = (float(x) for x in getattr(self, name))
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ConfigError(f"RenderEffects.{name}: expected finite (lo, hi), lo <= hi; "
                                  f"got {getattr(self, name)!r}")
            object.__setattr__(self, name, (lo, hi))
        if self.gain[0] < 0 or self.blur_sigma_px[0] < 0 or self.occlusion_size_px[0] <= 0:
            raise ConfigError("RenderEffects: gain, blur and occlusion sizes must be positive")
        for name in ("gradient", "noise_sigma", "shot_noise"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"RenderEffects.{name}: expected a finite value >= 0, got {v}")
            object.__setattr__(self, name, v)
        if int(self.occlusion_patches) != self.occlusion_patches or self.occlusion_patches < 0:
            raise ConfigError(f"RenderEffects.occlusion_patches: expected an int >= 0, "
                              f"got {self.occlusion_patches!r}")

    @property
    def needs_rng(self) -> bool:
        """True when a frame draws random numbers (so render must be given an rng)."""
        return (
            self.gain[0] != self.gain[1]
            or self.offset[0] != self.offset[1]
            or self.blur_sigma_px[0] != self.blur_sigma_px[1]
            or self.gradient > 0
            or self.occlusion_patches > 0
            or self.noise_sigma > 0
            or self.shot_noise > 0
        )

    @property
    def is_identity(self) -> bool:
        return (not self.needs_rng and self.gain[0] == 1.0 and self.offset[0] == 0.0
                and self.blur_sigma_px[0] == 0.0)


@dataclass(frozen=True)
class SceneParams:
    """Everything that defines a scene; immutable. Lengths m, angles rad, levels 0..255.

    Wall: ``wall_origin_w`` (3,) a point of the wall in world, ``wall_normal_w`` (3,) its normal
    toward the robot, ``wall_up_w`` (3,) the direction that is "up" on the wall. ``extent_m`` is
    the textured part ``(u_min, u_max, v_min, v_max)`` in wall coordinates; outside it the wall is
    plain ``wall_color``. ``px_per_m``: texture resolution (level 0).

    Target: ``triangle_side_m`` (paper: 0.2), ``triangle_center`` (u, v) of its centroid,
    ``triangle_rotation`` (rad, counter-clockwise on the wall; 0 = apex up, base horizontal),
    ``triangle_style`` "filled" (edges are the boundary), "outline" (edges are stroke centres,
    ``stroke_m`` wide) or "none" (only tags), ``triangle_color``.

    Tags: ``tags`` puts AprilTag 36h11 markers (``tag_ids``) centred on the vertices, black
    border ``tag_size_m`` across, with a white quiet zone of one cell.

    Clutter (needs an rng): ``texture_amplitude`` (levels, std of a multi-octave value-noise
    texture with features of ``texture_scale_m``), ``distractor_lines`` (random straight
    segments, ``distractor_length_m`` (lo, hi), ``distractor_width_m`` (lo, hi)),
    ``distractor_rects`` (rectangle outlines or fills), both placed within ``clutter_margin_m``
    of the triangle (where the camera looks), ``occluders`` (opaque patches stuck on
    the wall over the triangle's edges, covering ``occluder_size_m`` (lo, hi)). ``color`` makes
    the texture BGR (random hues for clutter) instead of grey. ``background``: level seen where
    there is no wall (beyond its horizon or from behind). ``effects``: per-frame defaults.
    """

    wall_origin_w: tuple[float, float, float] = (0.0, 0.0, 0.0)
    wall_normal_w: tuple[float, float, float] = (0.0, -1.0, 0.0)
    wall_up_w: tuple[float, float, float] = (0.0, 0.0, 1.0)
    extent_m: tuple[float, float, float, float] = (-1.0, 1.0, 0.0, 2.0)
    px_per_m: float = 1500.0
    wall_color: float | Color = 200.0
    background: float | Color = 40.0
    triangle_side_m: float = 0.2
    triangle_center: tuple[float, float] = (0.0, 1.0)
    triangle_rotation: float = 0.0
    triangle_style: Literal["filled", "outline", "none"] = "filled"
    stroke_m: float = 0.01
    triangle_color: float | Color = 30.0
    tags: bool = False
    tag_ids: tuple[int, int, int] = (0, 1, 2)
    tag_size_m: float = 0.04
    texture_amplitude: float = 0.0
    texture_scale_m: float = 0.05
    distractor_lines: int = 0
    distractor_rects: int = 0
    distractor_length_m: tuple[float, float] = (0.05, 0.4)
    distractor_width_m: tuple[float, float] = (0.002, 0.01)
    clutter_margin_m: float = 0.3
    occluders: int = 0
    occluder_size_m: tuple[float, float] = (0.02, 0.06)
    color: bool = False
    effects: RenderEffects = field(default_factory=RenderEffects)

    def __post_init__(self) -> None:
        u0, u1, v0, v1 = (float(x) for x in self.extent_m)
        if not (u0 < u1 and v0 < v1):
            raise ConfigError(f"SceneParams.extent_m: expected u_min < u_max, v_min < v_max, "
                              f"got {self.extent_m!r}")
        if not self.px_per_m > 0:
            raise ConfigError(f"SceneParams.px_per_m: expected > 0, got {self.px_per_m}")
        n_tex = (u1 - u0) * (v1 - v0) * self.px_per_m**2
        if n_tex > MAX_TEXELS:
            raise ConfigError(f"SceneParams: texture of {n_tex:.3g} texels exceeds {MAX_TEXELS}; "
                              "shrink extent_m or px_per_m")
        if not self.triangle_side_m > 0:
            raise ConfigError(
                f"SceneParams.triangle_side_m: expected > 0, got {self.triangle_side_m}")
        if self.triangle_style not in ("filled", "outline", "none"):
            raise ConfigError(f"SceneParams.triangle_style: expected filled|outline|none, "
                              f"got {self.triangle_style!r}")
        if self.triangle_style == "none" and not self.tags:
            raise ConfigError("SceneParams: triangle_style 'none' without tags shows no target")
        if self.tags and not self.tag_size_m > 0:
            raise ConfigError(f"SceneParams.tag_size_m: expected > 0, got {self.tag_size_m}")
        if self.tags and (
            len(self.tag_ids) != 3 or any(not 0 <= int(i) < 587 for i in self.tag_ids)
        ):
                raise ConfigError(f"SceneParams.tag_ids: expected 3 ids in 0..586 (36h11), "
                                  f"got {self.tag_ids!r}")
        for name in ("distractor_lines", "distractor_rects", "occluders"):
            v = getattr(self, name)
            if int(v) != v or v < 0:
                raise ConfigError(f"SceneParams.{name}: expected an int >= 0, got {v!r}")
        for name in ("distractor_length_m", "distractor_width_m", "occluder_size_m"):
            lo, hi = getattr(self, name)
            if not 0 < lo <= hi:
                raise ConfigError(f"SceneParams.{name}: expected 0 < lo <= hi, got {(lo, hi)!r}")
        if not self.clutter_margin_m >= 0:
            raise ConfigError(
                f"SceneParams.clutter_margin_m: expected >= 0, got {self.clutter_margin_m}")
        if self.texture_amplitude < 0 or not self.texture_scale_m > 0:
            raise ConfigError("SceneParams: texture_amplitude >= 0 and texture_scale_m > 0 needed")
        n = np.asarray(self.wall_normal_w, float)
        up = np.asarray(self.wall_up_w, float)
        if n.shape != (3,) or up.shape != (3,) or np.linalg.norm(n) < 1e-9:
            raise ConfigError(f"SceneParams.wall_normal_w: expected a non-zero (3,), got {n}")
        if np.linalg.norm(np.cross(n, up)) < 1e-6 * np.linalg.norm(n) * np.linalg.norm(up):
            raise ConfigError("SceneParams.wall_up_w must not be parallel to wall_normal_w")
        for name in ("wall_color", "background", "triangle_color"):
            _gray(getattr(self, name))

    @property
    def needs_rng(self) -> bool:
        """True when building the scene draws random numbers."""
        return (self.texture_amplitude > 0 or self.distractor_lines > 0
                or self.distractor_rects > 0 or self.occluders > 0)


def wall_frame(params: SceneParams) -> Array:
    """``T_w_wall`` (4, 4): wall z = unit normal, x = up x normal, y = z x x (m, world)."""
    z = np.asarray(params.wall_normal_w, float)
    z = z / np.linalg.norm(z)
    x = np.cross(np.asarray(params.wall_up_w, float), z)
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2] = x, y, z
    T[:3, 3] = np.asarray(params.wall_origin_w, float)
    return T


def triangle_vertices_wall(params: SceneParams) -> Array:
    """(3, 2) vertices (u, v) m of the equilateral target, counter-clockwise, apex first."""
    r = params.triangle_side_m / math.sqrt(3.0)  # circumradius
    ang = params.triangle_rotation + math.pi / 2 + np.array([0.0, 2.0, 4.0]) * math.pi / 3
    c = np.asarray(params.triangle_center, float)
    return c + r * np.column_stack([np.cos(ang), np.sin(ang)])


@dataclass(frozen=True, eq=False)
class Scene:
    """A built scene: geometry in world and wall frames plus the wall texture pyramid.

    ``T_w_wall`` (4, 4); ``plane_w`` (4,) ``(a, b, c, d)`` with ``a x + b y + c z + d = 0`` in
    world and ``(a, b, c)`` the unit normal toward the robot; ``triangle_w`` (3, 3) vertices in
    world; ``tag_corners_w`` (n, 4, 3) in cv2.aruco order (top-left, top-right, bottom-right,
    bottom-left as seen from the front); ``distractors_w`` (m, 2, 3) segment endpoints (rectangle
    edges included); ``texture`` tuple of pyramid levels (uint8, (h, w) or (h, w, 3), read-only,
    level k has 2^-k the resolution); ``A_tex_wall`` (3, 3) wall (u, v, 1) -> level-0 texel.
    """

    params: SceneParams
    T_w_wall: Array
    plane_w: Array
    triangle_w: Array
    tag_corners_w: Array
    distractors_w: Array
    texture: tuple[NDArray[np.uint8], ...]
    A_tex_wall: Array

    def lines_3d(self) -> Array:
        """(3, 2, 3) endpoints (world, m) of the target's lines: edges v0v1, v1v2, v2v0.

        With tags, these are the lines through the tag centres (= the vertices).
        """
        v = self.triangle_w
        return np.stack([np.stack([v[i], v[(i + 1) % 3]]) for i in range(3)])

    @property
    def tag_centers_w(self) -> Array:
        """(n, 3) tag centres in world (the triangle's vertices when ``tags`` is on)."""
        if self.tag_corners_w.shape[0] == 0:
            return np.zeros((0, 3))
        return self.tag_corners_w.mean(axis=1)

    def wall_to_world(self, uv: Array) -> Array:
        """(N, 2) wall coordinates (m) -> (N, 3) world points (m)."""
        uv = np.atleast_2d(np.asarray(uv, float))
        T = self.T_w_wall
        return uv[:, :1] * T[:3, 0] + uv[:, 1:2] * T[:3, 1] + T[:3, 3]

    @property
    def background_color(self) -> Color:
        return _gray(self.params.background)

    @property
    def wall_color(self) -> Color:
        return _gray(self.params.wall_color)


# ------------------------------------------------------------------------------ drawing


def _value_noise(rng: np.random.Generator, shape: tuple[int, int], cell_px: float) -> NDArray:
    """Smooth noise with unit std and features of about ``cell_px`` texels (bicubic lattice)."""
    h, w = shape
    gh, gw = max(2, int(h / cell_px) + 2), max(2, int(w / cell_px) + 2)
    lattice = rng.standard_normal((gh, gw)).astype(np.float32)
    up = cv2.resize(lattice, (int(gw * cell_px), int(gh * cell_px)), interpolation=cv2.INTER_CUBIC)
    out = up[:h, :w]
    s = float(out.std())
    return out / s if s > 0 else out


def _blend(
    tex: NDArray[np.float32], cov: NDArray[np.float32], y0: int, x0: int, color: Color
) -> None:
    """tex[roi] = tex (1 - cov) + color cov, in place, for the ROI at (y0, x0)."""
    h, w = cov.shape
    roi = tex[y0 : y0 + h, x0 : x0 + w]
    if roi.ndim == 3:
        c = cov[:, :, None]
        roi *= 1.0 - c
        roi += c * np.asarray(color, np.float32)
    else:
        roi *= 1.0 - cov
        roi += cov * np.float32(color[0])


def _polygon_coverage(verts_tex: Array, shape: tuple[int, int]) -> tuple[NDArray, int, int] | None:
    """Analytic anti-aliased coverage of a convex polygon (texel coords, any orientation).

    Coverage = clip(0.5 + min_i d_i, 0, 1) with d_i the signed distance (texels) to edge i,
    exact for a straight edge (box filter of 1 texel), approximate only at the corners.
    """
    h, w = shape
    x0 = max(0, math.floor(verts_tex[:, 0].min()) - 2)
    x1 = min(w, math.ceil(verts_tex[:, 0].max()) + 3)
    y0 = max(0, math.floor(verts_tex[:, 1].min()) - 2)
    y1 = min(h, math.ceil(verts_tex[:, 1].max()) + 3)
    if x1 <= x0 or y1 <= y0:
        return None
    xs = np.arange(x0, x1, dtype=np.float64)[None, :]
    ys = np.arange(y0, y1, dtype=np.float64)[:, None]
    n = len(verts_tex)
    area2 = sum(verts_tex[i, 0] * verts_tex[(i + 1) % n, 1] - verts_tex[(i + 1) % n, 0]
                * verts_tex[i, 1] for i in range(n))
    sgn = 1.0 if area2 > 0 else -1.0
    dmin = np.full((y1 - y0, x1 - x0), np.inf)
    for i in range(n):
        a, b = verts_tex[i], verts_tex[(i + 1) % n]
        e = b - a
        L = math.hypot(e[0], e[1])
        # inside is to the left of a->b for positive (counter-clockwise in x-right/y-down) area
        d = sgn * (e[0] * (ys - a[1]) - e[1] * (xs - a[0])) / L
        dmin = np.minimum(dmin, d)
    return np.clip(0.5 + dmin, 0.0, 1.0).astype(np.float32), y0, x0


def _stroke_coverage(
    a: Array, b: Array, width: float, shape: tuple[int, int]
) -> tuple[NDArray, int, int] | None:
    """Analytic coverage of a straight stroke (capsule) of ``width`` texels from a to b."""
    h, w = shape
    r = width / 2.0 + 2.0
    x0 = max(0, math.floor(min(a[0], b[0]) - r))
    x1 = min(w, math.ceil(max(a[0], b[0]) + r) + 1)
    y0 = max(0, math.floor(min(a[1], b[1]) - r))
    y1 = min(h, math.ceil(max(a[1], b[1]) + r) + 1)
    if x1 <= x0 or y1 <= y0:
        return None
    xs = np.arange(x0, x1, dtype=np.float64)[None, :]
    ys = np.arange(y0, y1, dtype=np.float64)[:, None]
    e = b - a
    L2 = float(e @ e)
    t = np.clip(((xs - a[0]) * e[0] + (ys - a[1]) * e[1]) / L2, 0.0, 1.0)
    dist = np.hypot(xs - a[0] - t * e[0], ys - a[1] - t * e[1])
    return np.clip(0.5 + width / 2.0 - dist, 0.0, 1.0).astype(np.float32), y0, x0


def _tag_bitmap(tag_id: int, cell_px: int) -> NDArray[np.float32]:
    """AprilTag 36h11 marker with a one-cell white quiet zone, 10 cells across, 0..1 float."""
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    s = TAG_CELLS * cell_px
    m = cv2.aruco.generateImageMarker(d, int(tag_id), s, borderBits=1)
    out = np.ones((s + 2 * cell_px, s + 2 * cell_px), np.float32)
    out[cell_px:-cell_px, cell_px:-cell_px] = m / 255.0
    return out


def _draw_tag(tex: NDArray[np.float32], tag_id: int, center_tex: Array, size_tex: float,
              rot: float, white: Color, black: Color) -> None:
    # The bitmap is never finer than the texture (cells of floor(texels per cell) px), so the
    # bilinear warp magnifies: every edge becomes a ramp centred where it belongs. (Minifying
    # a hard-edged bitmap would alias edges by up to half a texel.)
    cell_px = max(1, int(size_tex / TAG_CELLS))
    bm = _tag_bitmap(tag_id, cell_px)
    n = bm.shape[0]
    # bitmap pixel centre coordinates q (0..n-1) -> texel: p = c + s R (q - (n-1)/2)
    s = size_tex / (TAG_CELLS * cell_px)
    # texel y points down the wall; a counter-clockwise wall rotation is clockwise in texels
    c, si = math.cos(rot), math.sin(rot)
    R = np.array([[c, si], [-si, c]])
    half = (n - 1) / 2.0
    A = np.zeros((2, 3))
    A[:, :2] = s * R
    A[:, 2] = center_tex - s * R @ np.array([half, half])
    ext = s * n * 0.75 + 2
    x0 = max(0, int(center_tex[0] - ext))
    y0 = max(0, int(center_tex[1] - ext))
    x1 = min(tex.shape[1], int(center_tex[0] + ext) + 1)
    y1 = min(tex.shape[0], int(center_tex[1] + ext) + 1)
    if x1 <= x0 or y1 <= y0:
        return
    A[:, 2] -= (x0, y0)
    size = (x1 - x0, y1 - y0)
    cov = cv2.warpAffine(np.ones_like(bm), A, size, flags=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
    lum = cv2.warpAffine(bm, A, size, flags=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
    # premultiplied: the marker's colour is white * lum + black * (cov - lum), over alpha cov
    roi = tex[y0:y1, x0:x1]
    wh, bl = np.asarray(white, np.float32), np.asarray(black, np.float32)
    if roi.ndim == 3:
        roi *= 1.0 - cov[:, :, None]
        roi += lum[:, :, None] * wh + (cov - lum)[:, :, None] * bl
    else:
        roi *= 1.0 - cov
        roi += lum * wh[0] + (cov - lum) * bl[0]


def _random_color(rng: np.random.Generator, color: bool, lo: float, hi: float) -> Color:
    if color:
        c = rng.uniform(lo, hi, 3)
        return (float(c[0]), float(c[1]), float(c[2]))
    return _gray(float(rng.uniform(lo, hi)))


def build_scene(params: SceneParams, rng: np.random.Generator | None = None) -> Scene:
    """Build the wall texture and ground truth of ``params``; deterministic given ``rng``.

    ``rng`` is required when the params ask for random clutter (``params.needs_rng``).
    Cost: about 0.1 to 1 s for the default 2 m x 2 m wall at 1500 px/m (one-off per scene).
    """
    if params.needs_rng and rng is None:
        raise ConfigError("build_scene: these SceneParams draw random clutter; pass an rng")
    p = params
    T_w_wall = wall_frame(p)
    n_w = T_w_wall[:3, 2]
    plane_w = np.concatenate([n_w, [-float(n_w @ T_w_wall[:3, 3]) + 0.0]])
    u0, u1, v0, v1 = (float(x) for x in p.extent_m)
    s = float(p.px_per_m)
    W = round((u1 - u0) * s)
    H = round((v1 - v0) * s)
    A = np.array([[s, 0.0, -u0 * s - 0.5], [0.0, -s, v1 * s - 0.5], [0.0, 0.0, 1.0]])

    def to_tex(uv: Array) -> Array:
        uv = np.atleast_2d(uv)
        return uv @ A[:2, :2].T + A[:2, 2]

    def to_world(uv: Array) -> Array:
        uv = np.atleast_2d(np.asarray(uv, float))
        return uv[:, :1] * T_w_wall[:3, 0] + uv[:, 1:2] * T_w_wall[:3, 1] + T_w_wall[:3, 3]

    nch = 3 if p.color else 1
    wall = np.asarray(_gray(p.wall_color), np.float32)
    tex = np.empty((H, W, nch) if nch == 3 else (H, W), np.float32)
    tex[...] = wall if nch == 3 else wall[0]
    if p.texture_amplitude > 0:
        assert rng is not None
        cell = max(2.0, p.texture_scale_m * s)
        noise = np.zeros((H, W), np.float32)
        for octave, weight in enumerate((1.0, 0.5, 0.25)):
            c = cell / 2**octave
            if c < 2.0:
                break
            noise += weight * _value_noise(rng, (H, W), c)
        noise *= p.texture_amplitude / max(float(noise.std()), 1e-6)
        if nch == 3:
            tint = rng.uniform(0.6, 1.0, 3).astype(np.float32)
            tex += noise[:, :, None] * tint
        else:
            tex += noise

    tri_uv = triangle_vertices_wall(p)
    tri_w = to_world(tri_uv)
    dist_w: list[Array] = []
    if p.distractor_lines or p.distractor_rects:
        assert rng is not None
        m = p.clutter_margin_m
        lo = np.maximum(tri_uv.min(axis=0) - m, (u0, v0))
        span = np.minimum(tri_uv.max(axis=0) + m, (u1, v1)) - lo
        for _ in range(p.distractor_lines):
            a = lo + rng.uniform(0, 1, 2) * span
            ang = rng.uniform(0, math.pi)
            L = rng.uniform(*p.distractor_length_m)
            b = a + L * np.array([math.cos(ang), math.sin(ang)])
            wid = rng.uniform(*p.distractor_width_m) * s
            col = _random_color(rng, p.color, 0.0, 255.0)
            ta, tb = to_tex(a)[0], to_tex(b)[0]
            cov = _stroke_coverage(ta, tb, wid, (H, W))
            if cov is not None:
                _blend(tex, *cov, col)
            dist_w.append(to_world(np.stack([a, b])))
        for _ in range(p.distractor_rects):
            c = lo + rng.uniform(0, 1, 2) * span
            wh = rng.uniform(*p.distractor_length_m, size=2) / 2
            ang = rng.uniform(0, math.pi)
            R = np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
            corners = c + (np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * wh) @ R.T
            col = _random_color(rng, p.color, 0.0, 255.0)
            tc = to_tex(corners)
            if rng.uniform() < 0.5:
                cov = _polygon_coverage(tc, (H, W))
                if cov is not None:
                    _blend(tex, *cov, col)
            else:
                wid = rng.uniform(*p.distractor_width_m) * s
                for i in range(4):
                    cov = _stroke_coverage(tc[i], tc[(i + 1) % 4], wid, (H, W))
                    if cov is not None:
                        _blend(tex, *cov, col)
            for i in range(4):
                dist_w.append(to_world(np.stack([corners[i], corners[(i + 1) % 4]])))

    tri_col = _gray(p.triangle_color)
    tri_tex = to_tex(tri_uv)
    if p.triangle_style == "filled":
        cov = _polygon_coverage(tri_tex, (H, W))
        if cov is not None:
            _blend(tex, *cov, tri_col)
    elif p.triangle_style == "outline":
        for i in range(3):
            cov = _stroke_coverage(tri_tex[i], tri_tex[(i + 1) % 3], p.stroke_m * s, (H, W))
            if cov is not None:
                _blend(tex, *cov, tri_col)

    tag_corners = np.zeros((0, 4, 3))
    if p.tags:
        half = p.tag_size_m / 2
        c, si = math.cos(p.triangle_rotation), math.sin(p.triangle_rotation)
        R = np.array([[c, -si], [si, c]])
        # aruco corner order as seen from the front: TL, TR, BR, BL (v up on the wall)
        local = np.array([[-half, half], [half, half], [half, -half], [-half, -half]])
        corners_w: list[Array] = []
        for tid, v in zip(p.tag_ids, tri_uv, strict=True):
            _draw_tag(tex, int(tid), to_tex(v)[0], p.tag_size_m * s, p.triangle_rotation,
                      _gray(255.0), _gray(0.0))
            corners_w.append(to_world(v + local @ R.T))
        tag_corners = np.stack(corners_w)

    if p.occluders:
        assert rng is not None
        for _ in range(p.occluders):
            # centred near a random point of a random edge, so that it hides part of a line
            i = int(rng.integers(0, 3))
            frac = rng.uniform(0.15, 0.85)
            cen = tri_uv[i] + frac * (tri_uv[(i + 1) % 3] - tri_uv[i])
            size = rng.uniform(*p.occluder_size_m)
            k = int(rng.integers(4, 8))
            angles = np.sort(rng.uniform(0, 2 * math.pi, k))
            rad = size / 2 * rng.uniform(0.6, 1.0, k)
            poly = cen + np.column_stack([np.cos(angles), np.sin(angles)]) * rad[:, None]
            hull = cv2.convexHull(to_tex(poly).astype(np.float32)).reshape(-1, 2)
            col = _random_color(rng, p.color, 60.0, 255.0)
            cov = _polygon_coverage(hull.astype(np.float64), (H, W))
            if cov is not None:
                _blend(tex, *cov, col)

    lvl0 = np.clip(tex + 0.5, 0, 255).astype(np.uint8)
    levels = [lvl0]
    while min(levels[-1].shape[:2]) >= 64 and len(levels) < 8:
        levels.append(cv2.pyrDown(levels[-1]))
    for lv in levels:
        lv.setflags(write=False)
    dist_arr = np.stack(dist_w) if dist_w else np.zeros((0, 2, 3))
    for a in (T_w_wall, plane_w, tri_w, tag_corners, dist_arr, A):
        a.setflags(write=False)
    return Scene(p, T_w_wall, plane_w, tri_w, tag_corners, dist_arr, tuple(levels), A)
