"""Segment post-processing shared by the classical detectors: sub-pixel refit, edge filter,
collinear merging and stripe (painted line) centring.

Pixel convention: OpenCV's, the centre of pixel (0, 0) is at (0, 0). All functions are pure.

* :func:`refine_segments` re-locates each edge to sub-pixel accuracy: the image is smoothed by a
  Gaussian, its gradient is sampled across the segment at points along it, the gradient peak of
  the segment's polarity is found by a parabola through three samples, and a line is fitted to
  those edge points by total least squares with one round of outlier rejection (Canny 1986 /
  Devernay 1995 style sub-pixel edge location).
* :func:`merge_collinear` joins fragments of one edge (same polarity, nearly the same line, a
  gap below a bound) into one segment.
* :func:`pair_stripes` replaces the two opposite-polarity edges of a thin stripe by its centre
  line.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class EdgeSegments:
    """Segments with edge attributes. ``seg`` (N, 2, 2) px; ``normal`` (N, 2) unit, pointing
    from dark to bright (zero for a stripe centre line); ``strength`` (N,) mean gradient peak
    over the inlier samples, grey levels per px; ``support`` (N,) fraction of samples on the
    fitted edge."""

    seg: Array
    normal: Array
    strength: Array
    support: Array

    def __len__(self) -> int:
        return int(self.seg.shape[0])

    def take(self, idx: NDArray[np.intp] | NDArray[np.bool_]) -> EdgeSegments:
        return EdgeSegments(self.seg[idx], self.normal[idx], self.strength[idx], self.support[idx])

    @staticmethod
    def empty() -> EdgeSegments:
        return EdgeSegments(np.zeros((0, 2, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0))


@dataclass(frozen=True)
class RefineParams:
    """``sigma_px``: Gaussian smoothing before the gradient. ``half_width_px``: search range
    across the segment. ``step_px``: sampling step across. ``n_along``: samples along each
    segment (its ends trimmed by ``trim``). ``min_strength``: weakest edge kept, grey/px.
    ``min_support``: fraction of samples that must find the edge. ``outlier_px``: residual
    beyond which a sample is dropped before the final fit."""

    sigma_px: float = 1.0
    half_width_px: float = 2.5
    step_px: float = 0.5
    n_along: int = 32
    trim: float = 0.08
    min_strength: float = 6.0
    min_support: float = 0.6
    outlier_px: float = 0.75


def gradient_images(gray: NDArray[np.uint8], sigma_px: float) -> tuple[Any, Any]:
    """(gx, gy) float32 grey/px of the Gaussian-smoothed image (central differences)."""
    f: Any = gray.astype(np.float32)
    if sigma_px > 0:
        f = cv2.GaussianBlur(f, (0, 0), sigmaX=sigma_px, sigmaY=sigma_px,
                             borderType=cv2.BORDER_REPLICATE)
    gx = cv2.Sobel(f, cv2.CV_32F, 1, 0, ksize=1, scale=0.5, borderType=cv2.BORDER_REPLICATE)
    gy = cv2.Sobel(f, cv2.CV_32F, 0, 1, ksize=1, scale=0.5, borderType=cv2.BORDER_REPLICATE)
    return gx, gy


def _tls_fit(pts: Array, w: Array) -> tuple[Array, Array, Array]:
    """Weighted total least squares line per row: pts (N, K, 2), w (N, K) -> centroid (N, 2),
    unit direction (N, 2), unit normal (N, 2)."""
    sw = np.maximum(w.sum(axis=1, keepdims=True), 1e-12)
    c = (w[..., None] * pts).sum(axis=1) / sw
    d = pts - c[:, None, :]
    sxx = (w * d[..., 0] ** 2).sum(axis=1)
    syy = (w * d[..., 1] ** 2).sum(axis=1)
    sxy = (w * d[..., 0] * d[..., 1]).sum(axis=1)
    ang = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
    t = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    n = np.stack([-t[:, 1], t[:, 0]], axis=1)
    return c, t, n


_REMAP_MAX_ROWS = 32000
"""cv2.remap takes maps of at most SHRT_MAX rows; busy frames (> 1000 segments) exceed it."""


def _remap_rows(img: Any, mx: NDArray[np.float32], my: NDArray[np.float32]) -> NDArray[np.float32]:
    """Bilinear samples of ``img`` at (mx, my), row-chunked to stay within cv2.remap's limit."""
    out = [cv2.remap(img, mx[i:i + _REMAP_MAX_ROWS], my[i:i + _REMAP_MAX_ROWS], cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE) for i in range(0, mx.shape[0], _REMAP_MAX_ROWS)]
    return np.asarray(np.concatenate(out, axis=0) if len(out) > 1 else out[0], dtype=np.float32)


def refine_segments(
    seg: Array, gx: Any, gy: Any, params: RefineParams = RefineParams()
) -> tuple[EdgeSegments, NDArray[np.bool_]]:
    """Sub-pixel refit of segments (N, 2, 2) px on gradient images; returns the refined edges
    and a mask (N,) of those that passed the edge filter (strength and support)."""
    seg = np.asarray(seg, dtype=np.float64).reshape(-1, 2, 2)
    n_seg = seg.shape[0]
    if n_seg == 0:
        return EdgeSegments.empty(), np.zeros(0, dtype=bool)
    p1, p2 = seg[:, 0], seg[:, 1]
    dvec = p2 - p1
    length = np.maximum(np.hypot(dvec[:, 0], dvec[:, 1]), 1e-9)
    t = dvec / length[:, None]
    nrm = np.stack([-t[:, 1], t[:, 0]], axis=1)
    f = np.linspace(params.trim, 1.0 - params.trim, params.n_along)
    o = np.arange(-params.half_width_px, params.half_width_px + 1e-9, params.step_px)
    base = p1[:, None, :] + f[None, :, None] * dvec[:, None, :]  # (N, K, 2)
    pos = base[:, :, None, :] + o[None, None, :, None] * nrm[:, None, None, :]  # (N, K, O, 2)
    mx = pos[..., 0].astype(np.float32).reshape(n_seg * params.n_along, -1)
    my = pos[..., 1].astype(np.float32).reshape(n_seg * params.n_along, -1)
    sx, sy = _remap_rows(gx, mx, my), _remap_rows(gy, mx, my)
    g = (sx.reshape(n_seg, params.n_along, -1) * nrm[:, None, None, 0]
         + sy.reshape(n_seg, params.n_along, -1) * nrm[:, None, None, 1]).astype(np.float64)
    # polarity: sign of the strongest mean response across the segment
    mean_prof = g.mean(axis=1)
    pol = np.sign(mean_prof[np.arange(n_seg), np.argmax(np.abs(mean_prof), axis=1)])
    pol[pol == 0] = 1.0
    gp = g * pol[:, None, None]
    i = np.argmax(gp, axis=2)  # (N, K)
    n_o = o.size
    inner = (i > 0) & (i < n_o - 1)
    ic = np.clip(i, 1, n_o - 2)
    gm = np.take_along_axis(gp, (ic - 1)[..., None], axis=2)[..., 0]
    g0 = np.take_along_axis(gp, ic[..., None], axis=2)[..., 0]
    gq = np.take_along_axis(gp, (ic + 1)[..., None], axis=2)[..., 0]
    den = gm - 2.0 * g0 + gq
    delta = np.where(den < 0, 0.5 * (gm - gq) / np.where(den < 0, den, -1.0), 0.0)
    delta = np.clip(delta, -0.5, 0.5)
    off = o[ic] + delta * params.step_px
    ok = inner & (g0 >= params.min_strength) & (den < 0)
    pts = base + off[..., None] * nrm[:, None, :]
    w = ok.astype(np.float64)
    c, tt, nn = _tls_fit(pts, w)
    r = np.abs(((pts - c[:, None, :]) * nn[:, None, :]).sum(axis=2))
    w = w * (r <= params.outlier_px)
    c, tt, nn = _tls_fit(pts, w)
    support = w.mean(axis=1)
    strength = (w * g0).sum(axis=1) / np.maximum(w.sum(axis=1), 1.0)
    keep = (support >= params.min_support) & (strength >= params.min_strength)
    # endpoints: projections of the input endpoints on the fitted line
    e1 = c + ((p1 - c) * tt).sum(axis=1, keepdims=True) * tt
    e2 = c + ((p2 - c) * tt).sum(axis=1, keepdims=True) * tt
    new = np.stack([e1, e2], axis=1)
    # the normal pointing from dark to bright
    grad_n = nrm * pol[:, None]
    nn = np.where(((nn * grad_n).sum(axis=1) < 0)[:, None], -nn, nn)
    fallback = support < 2.0 / params.n_along
    new[fallback] = seg[fallback]
    return EdgeSegments(new, nn, strength, support), keep


def _overlap_gap(seg_a: Array, seg_b: Array, c: Array, t: Array) -> tuple[float, float, float]:
    """Project both segments on the line (c, t): (overlap length, gap, union length)."""
    a = np.sort((seg_a - c) @ t)
    b = np.sort((seg_b - c) @ t)
    lo, hi = max(a[0], b[0]), min(a[1], b[1])
    return max(0.0, hi - lo), max(0.0, lo - hi), max(a[1], b[1]) - min(a[0], b[0])


def _line_dist(seg: Array, pts: Array) -> Array:
    """Perpendicular distances (px) of pts (M, 2) to the infinite line of seg (2, 2)."""
    d = seg[1] - seg[0]
    n = np.array([-d[1], d[0]]) / max(np.hypot(*d), 1e-12)
    return np.abs((pts - seg[0]) @ n)


@dataclass(frozen=True)
class MergeParams:
    """Fragments merge when their directions differ by under ``max_angle_rad``, every endpoint
    lies within ``max_dist_px`` of the other's line, the polarity agrees and the gap between
    them is under ``max_gap_px`` (or ``max_gap_frac`` of the shorter one, whichever is larger)."""

    max_angle_rad: float = np.deg2rad(2.0)
    max_dist_px: float = 1.5
    max_gap_px: float = 12.0
    max_gap_frac: float = 0.5


def merge_collinear(edges: EdgeSegments, params: MergeParams = MergeParams()) -> EdgeSegments:
    """Join collinear fragments of one edge (union-find over all qualifying pairs); merged
    segments are fitted through the members' endpoints and span their union."""
    n = len(edges)
    if n < 2:
        return edges
    seg = edges.seg
    d = seg[:, 1] - seg[:, 0]
    length = np.hypot(d[:, 0], d[:, 1])
    ang = np.arctan2(d[:, 1], d[:, 0])
    parent = list(range(n))

    def find(k: int) -> int:
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    da = np.abs(((ang[:, None] - ang[None, :]) + np.pi / 2) % np.pi - np.pi / 2)
    same_pol = (edges.normal @ edges.normal.T) > 0.5
    cand = np.argwhere(np.triu((da < params.max_angle_rad) & same_pol, 1))
    for a, b in cand:
        if max(_line_dist(seg[a], seg[b]).max(), _line_dist(seg[b], seg[a]).max()) \
                > params.max_dist_px:
            continue
        t = d[a] / length[a]
        _, gap, _ = _overlap_gap(seg[a], seg[b], seg[a, 0], t)
        if gap > max(params.max_gap_px, params.max_gap_frac * min(length[a], length[b])):
            continue
        parent[find(a)] = find(b)
    groups: dict[int, list[int]] = {}
    for k in range(n):
        groups.setdefault(find(k), []).append(k)
    out_seg, out_n, out_s, out_sup = [], [], [], []
    for members in groups.values():
        if len(members) == 1:
            k = members[0]
            out_seg.append(seg[k])
            out_n.append(edges.normal[k])
            out_s.append(edges.strength[k])
            out_sup.append(edges.support[k])
            continue
        m = np.array(members)
        pts = seg[m].reshape(-1, 2)
        w = np.repeat(length[m], 2)
        c, t, nn = _tls_fit(pts[None], w[None])
        c, t, nn = c[0], t[0], nn[0]
        proj = (pts - c) @ t
        out_seg.append(np.stack([c + proj.min() * t, c + proj.max() * t]))
        nref = edges.normal[m[np.argmax(length[m])]]
        out_n.append(nn if nn @ nref >= 0 else -nn)
        out_s.append(float(np.average(edges.strength[m], weights=length[m])))
        out_sup.append(float(np.average(edges.support[m], weights=length[m])))
    return EdgeSegments(np.array(out_seg), np.array(out_n), np.array(out_s), np.array(out_sup))


@dataclass(frozen=True)
class StripeParams:
    """Two opposite-polarity edges form a stripe when nearly parallel (``max_angle_rad``),
    ``min_width_px`` to ``max_width_px`` apart and overlapping by ``min_overlap`` of the
    shorter one, with edge strengths within ``min_strength_ratio`` of each other (a painted
    stripe has the same background on both sides; an edge next to a faint shadow or patch does
    not). ``max_width_px = 0`` turns pairing off."""

    max_angle_rad: float = np.deg2rad(3.0)
    min_width_px: float = 0.5
    max_width_px: float = 24.0
    min_overlap: float = 0.6
    min_strength_ratio: float = 0.5


def pair_stripes(edges: EdgeSegments, params: StripeParams = StripeParams()) -> EdgeSegments:
    """Replace each stripe's two edges by its centre line (greedy, widest overlap first)."""
    n = len(edges)
    if n < 2 or params.max_width_px <= 0:
        return edges
    seg = edges.seg
    d = seg[:, 1] - seg[:, 0]
    length = np.hypot(d[:, 0], d[:, 1])
    ang = np.arctan2(d[:, 1], d[:, 0])
    da = np.abs(((ang[:, None] - ang[None, :]) + np.pi / 2) % np.pi - np.pi / 2)
    opposite = (edges.normal @ edges.normal.T) < -0.9
    cand = []
    for a, b in np.argwhere(np.triu((da < params.max_angle_rad) & opposite, 1)):
        width = float(np.mean(_line_dist(seg[a], seg[b])))
        if not params.min_width_px <= width <= params.max_width_px:
            continue
        sa, sb = edges.strength[a], edges.strength[b]
        if min(sa, sb) < params.min_strength_ratio * max(sa, sb):
            continue
        t = d[a] / length[a]
        ov, _, _ = _overlap_gap(seg[a], seg[b], seg[a, 0], t)
        frac = ov / min(length[a], length[b])
        if frac >= params.min_overlap:
            cand.append((ov, a, b))
    used = np.zeros(n, dtype=bool)
    out_seg, out_n, out_s, out_sup = [], [], [], []
    for _ov, a, b in sorted(cand, reverse=True):
        if used[a] or used[b]:
            continue
        used[a] = used[b] = True
        pts = np.concatenate([seg[a], seg[b]])
        # centre line: mean normal of the two edges (same orientation), through the mean of
        # their mid-points; it spans the union of both edges
        na, nb = edges.normal[a], -edges.normal[b]
        nm = (na + nb) / np.linalg.norm(na + nb)
        off = 0.5 * (seg[a].mean(axis=0) + seg[b].mean(axis=0)) @ nm
        tm = np.array([-nm[1], nm[0]])
        c = nm * off
        proj = (pts - c) @ tm
        lo, hi = proj.min(), proj.max()
        out_seg.append(np.stack([c + lo * tm, c + hi * tm]))
        out_n.append(np.zeros(2))
        out_s.append(float(min(edges.strength[a], edges.strength[b])))
        out_sup.append(float(min(edges.support[a], edges.support[b])))
    for k in np.flatnonzero(~used):
        out_seg.append(seg[k])
        out_n.append(edges.normal[k])
        out_s.append(edges.strength[k])
        out_sup.append(edges.support[k])
    return EdgeSegments(np.array(out_seg), np.array(out_n), np.array(out_s), np.array(out_sup))
