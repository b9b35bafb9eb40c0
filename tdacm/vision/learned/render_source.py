"""View pairs drawn by the project's renderer (:mod:`tdacm.scene`, :mod:`tdacm.render`).

Each pair is one random :class:`~tdacm.scene.SceneParams` (filled or outlined target, optional
AprilTags, value-noise texture, distractor lines and rectangles, occluders stuck on the wall,
grey or colour) seen from two random poses. ``render`` draws the geometry without per-frame
effects; the per-view effects (illumination gain and gradient, shadows, occluders in front of the
wall with their mask, blur, noise) are then applied by
:func:`tdacm.vision.learned.standin.photometric`, which knows where the occluders are, so that their
edges can be labelled.
"""

from __future__ import annotations

import numpy as np

from tdacm.camera import CameraIntrinsics
from tdacm.render import render
from tdacm.scene import RenderEffects, Scene, SceneParams, build_scene
from tdacm.vision.learned.data import Difficulty, Line3D, View, perturb_camera, sample_camera

_NO_EFFECTS = RenderEffects()

TEXTURE_HALF_M = 0.45
"""Half side of the textured square around the target (m); the wall is plain beyond it."""


def random_scene_params(rng: np.random.Generator, d: Difficulty) -> SceneParams:
    """A random scene in the ranges of ``d`` (target centred at world (0, 0, 1))."""
    wall = float(rng.uniform(110, 230))
    dark = rng.random() < 0.75
    tri = float(np.clip(wall - rng.uniform(60, 110) if dark else wall + rng.uniform(40, 90), 0, 255))
    return SceneParams(
        extent_m=(-TEXTURE_HALF_M, TEXTURE_HALF_M, 1.0 - TEXTURE_HALF_M, 1.0 + TEXTURE_HALF_M),
        px_per_m=1200.0,
        wall_color=wall,
        triangle_rotation=float(rng.uniform(-0.5, 0.5)),
        triangle_style="filled" if rng.random() < 0.5 else "outline",
        stroke_m=float(rng.uniform(0.004, 0.012)),
        triangle_color=tri,
        tags=bool(rng.random() < 0.2),
        texture_amplitude=float(rng.uniform(2.0, 25.0)),
        texture_scale_m=float(rng.uniform(0.01, 0.08)),
        distractor_lines=int(rng.integers(d.n_distractors[0], d.n_distractors[1] + 1)),
        distractor_rects=int(rng.integers(0, 4)) if d.n_distractors[1] > 0 else 0,
        distractor_length_m=(0.04, 0.3),
        distractor_width_m=(0.002, 0.01),
        occluders=int(rng.integers(d.wall_occluders[0], d.wall_occluders[1] + 1)),
        color=bool(rng.random() < 0.3),
        effects=_NO_EFFECTS,
    )


def scene_lines(scene: Scene) -> tuple[Line3D, ...]:
    """The scene's known 3D lines: target edges (exact width) and distractors (widest width)."""
    p = scene.params
    w_t = p.stroke_m if p.triangle_style == "outline" else 0.0
    out = [Line3D(a, b, w_t, True) for a, b in scene.lines_3d()] if p.triangle_style != "none" else []
    w_d = float(p.distractor_width_m[1])
    out += [Line3D(a, b, w_d, False) for a, b in scene.distractors_w]
    return tuple(out)


def render_view(
    rng: np.random.Generator, scene: Scene, cam: CameraIntrinsics, T_w_cam: np.ndarray,
    d: Difficulty, lines: tuple[Line3D, ...],
) -> View:
    from tdacm.vision.learned.standin import photometric

    img = render(scene, cam, T_w_cam, effects=_NO_EFFECTS)
    if img.ndim == 3:
        img = (0.299 * img[..., 2] + 0.587 * img[..., 1] + 0.114 * img[..., 0]).astype(np.uint8)
    occ0 = np.zeros(img.shape, bool)
    img8, occ = photometric(rng, img.astype(np.float64), d, occ0)
    return View(img8, cam.K, T_w_cam, lines, occ, np.asarray(scene.plane_w, float))


def renderer_pairs(
    rng: np.random.Generator, d: Difficulty, n_pairs: int = 1
) -> list[tuple[View, View]]:
    """``n_pairs`` view pairs of one random scene, each view seeing >= 2 target vertices."""
    from tdacm.vision.learned.standin import view_sees_target

    cam = CameraIntrinsics()
    scene = build_scene(random_scene_params(rng, d), rng)
    lines = scene_lines(scene)
    tri = np.asarray(scene.triangle_w, float)
    centre = tri.mean(0)
    out: list[tuple[View, View]] = []
    for _ in range(50 * n_pairs):
        aim = centre + np.array([rng.uniform(-0.05, 0.05), 0.0, rng.uniform(-0.05, 0.05)])
        T0 = sample_camera(rng, d, aim)
        T1 = perturb_camera(rng, T0, d)
        v0 = render_view(rng, scene, cam, T0, d, lines)
        v1 = render_view(rng, scene, cam, T1, d, lines)
        if view_sees_target(v0, tri) and view_sees_target(v1, tri):
            out.append((v0, v1))
            if len(out) == n_pairs:
                break
    return out
