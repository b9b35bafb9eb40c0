"""Stand-in scenes for the learned line matcher's data (:mod:`tdacm.vision.learned.data`): a
planar wall with a texture, the 0.2 m equilateral target triangle on the world XZ plane,
distractor lines, and per-view illumination, shadows, occluders, blur and noise, warped into the
camera by the wall's homography. Deterministic given the ``np.random.Generator`` passed in.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from tdacm.vision.learned.data import (
    WALL_PLANE_W,
    Array,
    Difficulty,
    Line3D,
    View,
    default_K,
    perturb_camera,
    project,
    sample_camera,
    triangle_vertices_w,
    wall_homography,
)


@dataclass(frozen=True)
class StandinScene:
    """A wall texture (wall coordinates x in [-half, half], z in [-half, half]) and its lines."""

    texture: NDArray[np.uint8]
    half_m: float
    lines: tuple[Line3D, ...]


def _smooth_noise(rng: np.random.Generator, n: int) -> Array:
    out = np.zeros((n, n))
    for octave, amp in ((8, 1.0), (32, 0.5), (128, 0.25)):
        small = rng.normal(size=(octave, octave))
        out += amp * cv2.resize(small, (n, n), interpolation=cv2.INTER_CUBIC)
    return (out - out.min()) / (np.ptp(out) + 1e-9)


def make_standin_scene(rng: np.random.Generator, d: Difficulty, tex_px: int = 1200) -> StandinScene:
    half = 0.4
    s = 2 * half / tex_px  # m per texture pixel

    def to_px(P_w: Array) -> tuple[float, float]:
        return ((P_w[0] + half) / s, (half - P_w[2]) / s)

    base = rng.uniform(120, 210)
    contrast = rng.uniform(10, 60)
    tex = base + contrast * (_smooth_noise(rng, tex_px) - 0.5)
    # low-contrast blobs and rectangles (wallpaper-like clutter)
    for _ in range(rng.integers(0, 12)):
        c = (int(rng.uniform(0, tex_px)), int(rng.uniform(0, tex_px)))
        val = float(base + rng.uniform(-40, 40))
        if rng.random() < 0.5:
            ax = (int(rng.uniform(10, 120)), int(rng.uniform(10, 120)))
            cv2.ellipse(tex, c, ax, rng.uniform(0, 180), 0, 360, val, -1, cv2.LINE_AA)
        else:
            cv2.circle(tex, c, int(rng.uniform(5, 60)), val, -1, cv2.LINE_AA)
    lines: list[Line3D] = []
    SH = 4  # cv2 fixed-point shift for sub-pixel drawing

    def stroke(P1: Array, P2: Array, width_m: float, val: float, target: bool) -> None:
        a, b = to_px(P1), to_px(P2)
        th = max(1, round(width_m / s))
        cv2.line(
            tex,
            (round(a[0] * 2**SH), round(a[1] * 2**SH)),
            (round(b[0] * 2**SH), round(b[1] * 2**SH)),
            val,
            th,
            cv2.LINE_AA,
            SH,
        )
        lines.append(Line3D(P1, P2, th * s, target))

    V = triangle_vertices_w()
    dark = rng.random() < 0.75
    tval = float(np.clip(base - rng.uniform(60, 110) if dark else base + rng.uniform(40, 90), 0, 255))
    if rng.random() < 0.5:
        pts = np.array([to_px(v) for v in V]) * 2**SH
        cv2.fillPoly(tex, [np.round(pts).astype(np.int32)], tval, cv2.LINE_AA, SH)
        for i in range(3):
            lines.append(Line3D(V[i], V[(i + 1) % 3], 0.0, True))
    else:
        w = rng.uniform(0.004, 0.012)
        for i in range(3):
            stroke(V[i], V[(i + 1) % 3], w, tval, True)
    for _ in range(rng.integers(d.n_distractors[0], d.n_distractors[1] + 1)):
        if rng.random() < d.parallel_distractor_p:
            i = int(rng.integers(3))
            e = V[(i + 1) % 3] - V[i]
            nrm = np.cross(e, [0.0, 1.0, 0.0])
            nrm /= np.linalg.norm(nrm)
            off = rng.choice([-1, 1]) * rng.uniform(0.012, 0.05)
            t0, t1 = np.sort(rng.uniform(-0.2, 1.2, 2))
            if t1 - t0 < 0.2:
                t1 = t0 + 0.2
            P1 = V[i] + e * t0 + nrm * off
            P2 = V[i] + e * t1 + nrm * off
        else:
            mid = np.array([rng.uniform(-0.3, 0.3), 0.0, rng.uniform(-0.3, 0.3)])
            ang = rng.uniform(0, np.pi)
            ln = rng.uniform(0.04, 0.3)
            u = np.array([np.cos(ang), 0.0, np.sin(ang)]) * ln / 2
            P1, P2 = mid - u, mid + u
        val = float(np.clip(base + rng.choice([-1, 1]) * rng.uniform(30, 100), 0, 255))
        stroke(P1, P2, rng.uniform(0.001, 0.01), val, False)
    return StandinScene(np.clip(tex, 0, 255).astype(np.uint8), half, tuple(lines))


def photometric(
    rng: np.random.Generator, img: NDArray[np.floating], d: Difficulty, occ: NDArray[np.bool_]
) -> tuple[NDArray[np.uint8], NDArray[np.bool_]]:
    """Per-view effects on a grey image, in the order of the physics: occluders in front of the
    wall (returned in the mask), illumination (gain, gradient, shadow), blur, noise, 8 bits."""
    H, W = img.shape
    img = img.astype(np.float32, copy=True)
    occ = occ.copy()
    if rng.random() < d.occluder_p:
        for _ in range(int(rng.integers(1, 3))):
            m = np.zeros((H, W), np.uint8)
            c = rng.uniform([0, 0], [W, H])
            r = rng.uniform(30, 140)
            k = int(rng.integers(3, 8))
            ang = np.sort(rng.uniform(0, 2 * np.pi, k))
            pts = c + np.stack([np.cos(ang), np.sin(ang)], 1) * r * rng.uniform(0.5, 1.0, (k, 1))
            cv2.fillPoly(m, [pts.astype(np.int32)], 1)
            mb = m.astype(bool)
            n_px = int(mb.sum())
            img[mb] = rng.uniform(0, 255) + rng.uniform(0, 40) * (
                rng.random(n_px, dtype=np.float32) - 0.5
            )
            occ |= mb
    yy = (np.arange(H, dtype=np.float32) / H - 0.5)[:, None]
    xx = (np.arange(W, dtype=np.float32) / W - 0.5)[None, :]
    g = rng.normal(size=2) * d.gradient
    ramp = np.clip(1.0 + np.float32(g[0]) * xx + np.float32(g[1]) * yy, 0.3, 2.0)
    img = img * (np.float32(rng.uniform(*d.gain)) * ramp) + np.float32(
        rng.uniform(-d.offset, d.offset)
    )
    if rng.random() < d.shadow_p:
        m = np.zeros((H, W), np.float32)
        pts = rng.uniform([0, 0], [W, H], size=(int(rng.integers(3, 6)), 2)).astype(np.int32)
        cv2.fillPoly(m, [cv2.convexHull(pts)], 1.0)
        soft = np.asarray(cv2.GaussianBlur(m, (0, 0), rng.uniform(3, 20)), np.float32)
        img *= 1.0 - np.float32(rng.uniform(0.3, 0.6)) * soft
    sigma = rng.uniform(*d.blur_sigma)
    if sigma > 0.3:
        img = np.asarray(cv2.GaussianBlur(img, (0, 0), sigma), np.float32)
    img += np.float32(rng.uniform(*d.noise_sigma)) * rng.standard_normal((H, W), dtype=np.float32)
    return np.clip(img + 0.5, 0, 255).astype(np.uint8), occ


def render_standin(
    rng: np.random.Generator, scene: StandinScene, K: Array, T_w_cam: Array, d: Difficulty,
    size_wh: tuple[int, int] = (640, 480),
) -> View:
    s = 2 * scene.half_m / scene.texture.shape[0]
    A = np.array([[s, 0.0, -scene.half_m], [0.0, -s, scene.half_m], [0.0, 0.0, 1.0]])
    H = wall_homography(K, T_w_cam) @ A
    img = cv2.warpPerspective(
        scene.texture.astype(np.float32), H, size_wh, flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    ).astype(np.float64)
    occ0 = np.zeros((size_wh[1], size_wh[0]), bool)
    img8, occ = photometric(rng, img, d, occ0)
    return View(img8, K, T_w_cam, scene.lines, occ, WALL_PLANE_W)


def view_sees_target(view: View, triangle_w: Array) -> bool:
    """At least two target vertices (3, 3) world inside the image, in front of the camera."""
    uv, z = project(view.K, view.T_w_cam, triangle_w)
    H, W = view.image.shape[:2]
    inside = (z > 0) & (uv[:, 0] > 0) & (uv[:, 0] < W) & (uv[:, 1] > 0) & (uv[:, 1] < H)
    return bool(inside.sum() >= 2)


def standin_pairs(rng: np.random.Generator, d: Difficulty, n_pairs: int = 1) -> list[tuple[View, View]]:
    """``n_pairs`` view pairs of one stand-in scene, each view seeing >= 2 target vertices."""
    K = default_K()
    scene = make_standin_scene(rng, d)
    tri = triangle_vertices_w()
    out: list[tuple[View, View]] = []
    for _ in range(50 * n_pairs):
        aim = np.array([rng.uniform(-0.05, 0.05), 0.0, rng.uniform(-0.05, 0.05)])
        T0 = sample_camera(rng, d, aim)
        T1 = perturb_camera(rng, T0, d)
        v0 = render_standin(rng, scene, K, T0, d)
        v1 = render_standin(rng, scene, K, T1, d)
        if view_sees_target(v0, tri) and view_sees_target(v1, tri):
            out.append((v0, v1))
            if len(out) == n_pairs:
                break
    return out
