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

from tdacm import scene_draw as dr
from tdacm.errors import ConfigError
from tdacm.scene_draw import TAG_CELLS as TAG_CELLS
from tdacm.scene_draw import Color

Array = NDArray[np.float64]

MAX_TEXELS = 64_000_000
"""Largest texture (texels per channel) build_scene accepts (about 64 MB grey, level 0)."""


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
            dr.gray(getattr(self, name))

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
        return dr.gray(self.params.background)

    @property
    def wall_color(self) -> Color:
        return dr.gray(self.params.wall_color)


class _Canvas:
    """The wall texture being drawn, with its texel <-> wall <-> world maps (module docstring)."""

    def __init__(self, p: SceneParams, T_w_wall: Array) -> None:
        self.p, self.T_w_wall = p, T_w_wall
        u0, u1, v0, v1 = (float(x) for x in p.extent_m)
        self.lo, self.hi = (u0, v0), (u1, v1)
        self.s = s = float(p.px_per_m)
        self.W, self.H = round((u1 - u0) * s), round((v1 - v0) * s)
        self.A = np.array([[s, 0.0, -u0 * s - 0.5], [0.0, -s, v1 * s - 0.5], [0.0, 0.0, 1.0]])
        nch = 3 if p.color else 1
        wall = np.asarray(dr.gray(p.wall_color), np.float32)
        self.tex = np.empty((self.H, self.W, nch) if nch == 3 else (self.H, self.W), np.float32)
        self.tex[...] = wall if nch == 3 else wall[0]

    @property
    def shape(self) -> tuple[int, int]:
        return (self.H, self.W)

    def to_tex(self, uv: Array) -> Array:
        """Wall (u, v) m (n, 2) -> texel (column, row) (n, 2)."""
        uv = np.atleast_2d(uv)
        return uv @ self.A[:2, :2].T + self.A[:2, 2]

    def to_world(self, uv: Array) -> Array:
        """Wall (u, v) m (n, 2) -> world points (n, 3) m."""
        T = self.T_w_wall
        uv = np.atleast_2d(np.asarray(uv, float))
        return uv[:, :1] * T[:3, 0] + uv[:, 1:2] * T[:3, 1] + T[:3, 3]

    def fill(self, cov: tuple[NDArray, int, int] | None, color: Color) -> None:
        if cov is not None:
            dr.blend(self.tex, *cov, color)


def _paint_texture(cv: _Canvas, rng: np.random.Generator) -> None:
    """Three octaves of value noise at ``texture_amplitude`` std (tinted when in colour)."""
    p = cv.p
    cell = max(2.0, p.texture_scale_m * cv.s)
    noise = np.zeros(cv.shape, np.float32)
    for octave, weight in enumerate((1.0, 0.5, 0.25)):
        c = cell / 2**octave
        if c < 2.0:
            break
        noise += weight * dr.value_noise(rng, cv.shape, c)
    noise *= p.texture_amplitude / max(float(noise.std()), 1e-6)
    if p.color:
        tint = rng.uniform(0.6, 1.0, 3).astype(np.float32)
        cv.tex += noise[:, :, None] * tint
    else:
        cv.tex += noise


def _paint_clutter(cv: _Canvas, tri_uv: Array, rng: np.random.Generator) -> list[Array]:
    """Distractor strokes and rectangles around the target; their segments (2, 3) in world."""
    p, s = cv.p, cv.s
    m = p.clutter_margin_m
    lo = np.maximum(tri_uv.min(axis=0) - m, cv.lo)
    span = np.minimum(tri_uv.max(axis=0) + m, cv.hi) - lo
    segments: list[Array] = []
    for _ in range(p.distractor_lines):
        a = lo + rng.uniform(0, 1, 2) * span
        ang = rng.uniform(0, math.pi)
        L = rng.uniform(*p.distractor_length_m)
        b = a + L * np.array([math.cos(ang), math.sin(ang)])
        wid = rng.uniform(*p.distractor_width_m) * s
        col = dr.random_color(rng, p.color, 0.0, 255.0)
        cv.fill(dr.stroke_coverage(cv.to_tex(a)[0], cv.to_tex(b)[0], wid, cv.shape), col)
        segments.append(cv.to_world(np.stack([a, b])))
    for _ in range(p.distractor_rects):
        c = lo + rng.uniform(0, 1, 2) * span
        wh = rng.uniform(*p.distractor_length_m, size=2) / 2
        ang = rng.uniform(0, math.pi)
        R = np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
        corners = c + (np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * wh) @ R.T
        col = dr.random_color(rng, p.color, 0.0, 255.0)
        tc = cv.to_tex(corners)
        if rng.uniform() < 0.5:
            cv.fill(dr.polygon_coverage(tc, cv.shape), col)
        else:
            wid = rng.uniform(*p.distractor_width_m) * s
            for i in range(4):
                cv.fill(dr.stroke_coverage(tc[i], tc[(i + 1) % 4], wid, cv.shape), col)
        for i in range(4):
            segments.append(cv.to_world(np.stack([corners[i], corners[(i + 1) % 4]])))
    return segments


def _paint_triangle(cv: _Canvas, tri_uv: Array) -> None:
    p = cv.p
    col = dr.gray(p.triangle_color)
    tri_tex = cv.to_tex(tri_uv)
    if p.triangle_style == "filled":
        cv.fill(dr.polygon_coverage(tri_tex, cv.shape), col)
    elif p.triangle_style == "outline":
        for i in range(3):
            cv.fill(dr.stroke_coverage(tri_tex[i], tri_tex[(i + 1) % 3], p.stroke_m * cv.s, cv.shape),
                    col)


def _paint_tags(cv: _Canvas, tri_uv: Array) -> Array:
    """A tag on each vertex; their corners (3, 4, 3) in world, aruco order."""
    p = cv.p
    half = p.tag_size_m / 2
    c, si = math.cos(p.triangle_rotation), math.sin(p.triangle_rotation)
    R = np.array([[c, -si], [si, c]])
    # aruco corner order as seen from the front: TL, TR, BR, BL (v up on the wall)
    local = np.array([[-half, half], [half, half], [half, -half], [-half, -half]])
    corners_w: list[Array] = []
    for tid, v in zip(p.tag_ids, tri_uv, strict=True):
        dr.draw_tag(cv.tex, int(tid), cv.to_tex(v)[0], p.tag_size_m * cv.s, p.triangle_rotation,
                    dr.gray(255.0), dr.gray(0.0))
        corners_w.append(cv.to_world(v + local @ R.T))
    return np.stack(corners_w)


def _paint_occluders(cv: _Canvas, tri_uv: Array, rng: np.random.Generator) -> None:
    p = cv.p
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
        hull = cv2.convexHull(cv.to_tex(poly).astype(np.float32)).reshape(-1, 2)
        col = dr.random_color(rng, p.color, 60.0, 255.0)
        cv.fill(dr.polygon_coverage(hull.astype(np.float64), cv.shape), col)


def _pyramid(tex: NDArray[np.float32]) -> tuple[NDArray[np.uint8], ...]:
    """8-bit levels, halving down to 64 texels (at most 8), read-only."""
    levels = [np.clip(tex + 0.5, 0, 255).astype(np.uint8)]
    while min(levels[-1].shape[:2]) >= 64 and len(levels) < 8:
        levels.append(cv2.pyrDown(levels[-1]))
    for lv in levels:
        lv.setflags(write=False)
    return tuple(levels)


def build_scene(params: SceneParams, rng: np.random.Generator | None = None) -> Scene:
    """Build the wall texture and ground truth of ``params``; deterministic given ``rng``.

    ``rng`` is required when the params ask for random clutter (``params.needs_rng``).
    Cost: about 0.1 to 1 s for the default 2 m x 2 m wall at 1500 px/m (one-off per scene).
    The draws come in a fixed order (texture, clutter, occluders), so a seed is one scene.
    """
    if params.needs_rng and rng is None:
        raise ConfigError("build_scene: these SceneParams draw random clutter; pass an rng")
    p = params
    T_w_wall = wall_frame(p)
    n_w = T_w_wall[:3, 2]
    plane_w = np.concatenate([n_w, [-float(n_w @ T_w_wall[:3, 3]) + 0.0]])
    cv = _Canvas(p, T_w_wall)
    if p.texture_amplitude > 0:
        assert rng is not None
        _paint_texture(cv, rng)
    tri_uv = triangle_vertices_wall(p)
    tri_w = cv.to_world(tri_uv)
    dist_w: list[Array] = []
    if p.distractor_lines or p.distractor_rects:
        assert rng is not None
        dist_w = _paint_clutter(cv, tri_uv, rng)
    _paint_triangle(cv, tri_uv)
    tag_corners = _paint_tags(cv, tri_uv) if p.tags else np.zeros((0, 4, 3))
    if p.occluders:
        assert rng is not None
        _paint_occluders(cv, tri_uv, rng)
    levels = _pyramid(cv.tex)
    dist_arr = np.stack(dist_w) if dist_w else np.zeros((0, 2, 3))
    for a in (T_w_wall, plane_w, tri_w, tag_corners, dist_arr, cv.A):
        a.setflags(write=False)
    return Scene(p, T_w_wall, plane_w, tri_w, tag_corners, dist_arr, levels, cv.A)
