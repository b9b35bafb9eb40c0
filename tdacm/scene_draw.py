"""Drawing on the wall texture of :mod:`tdacm.scene`: analytic coverage of polygons and strokes,
AprilTag markers, smooth value noise and alpha blending, in texel coordinates (column, row;
centres at integers) on float32 intensity images (0..255; BGR when colour).

Pure and deterministic: everything random is drawn from the ``np.random.Generator`` passed in.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from tdacm.errors import ConfigError

Array = NDArray[np.float64]
Color = tuple[float, float, float]

TAG_CELLS = 8
"""AprilTag 36h11: 6x6 data bits + a one-cell black border = 8 cells across (cv2.aruco)."""


def gray(c: float | Color) -> Color:
    if isinstance(c, int | float):
        return (float(c), float(c), float(c))
    t = tuple(float(x) for x in c)
    if len(t) != 3:
        raise ConfigError(f"colour: expected a grey level or (b, g, r), got {c!r}")
    return (t[0], t[1], t[2])




def value_noise(rng: np.random.Generator, shape: tuple[int, int], cell_px: float) -> NDArray:
    """Smooth noise with unit std and features of about ``cell_px`` texels (bicubic lattice)."""
    h, w = shape
    gh, gw = max(2, int(h / cell_px) + 2), max(2, int(w / cell_px) + 2)
    lattice = rng.standard_normal((gh, gw)).astype(np.float32)
    up = cv2.resize(lattice, (int(gw * cell_px), int(gh * cell_px)), interpolation=cv2.INTER_CUBIC)
    out = up[:h, :w]
    s = float(out.std())
    return out / s if s > 0 else out


def blend(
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


def polygon_coverage(verts_tex: Array, shape: tuple[int, int]) -> tuple[NDArray, int, int] | None:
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


def stroke_coverage(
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


def tag_bitmap(tag_id: int, cell_px: int) -> NDArray[np.float32]:
    """AprilTag 36h11 marker with a one-cell white quiet zone, 10 cells across, 0..1 float."""
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    s = TAG_CELLS * cell_px
    m = cv2.aruco.generateImageMarker(d, int(tag_id), s, borderBits=1)
    out = np.ones((s + 2 * cell_px, s + 2 * cell_px), np.float32)
    out[cell_px:-cell_px, cell_px:-cell_px] = m / 255.0
    return out


def draw_tag(tex: NDArray[np.float32], tag_id: int, center_tex: Array, size_tex: float,
              rot: float, white: Color, black: Color) -> None:
    # The bitmap is never finer than the texture (cells of floor(texels per cell) px), so the
    # bilinear warp magnifies: every edge becomes a ramp centred where it belongs. (Minifying
    # a hard-edged bitmap would alias edges by up to half a texel.)
    cell_px = max(1, int(size_tex / TAG_CELLS))
    bm = tag_bitmap(tag_id, cell_px)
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


def random_color(rng: np.random.Generator, color: bool, lo: float, hi: float) -> Color:
    if color:
        c = rng.uniform(lo, hi, 3)
        return (float(c[0]), float(c[1]), float(c[2]))
    return gray(float(rng.uniform(lo, hi)))
