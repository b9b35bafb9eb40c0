"""(Re-)acquisition of the reference lines from a view far from the reference: a consistent
image similarity, found by hypothesis and verification.

When no line is tracked, per-line gates around the reference (about 0.35 rad) fail as soon as
the camera has rolled or moved far. The reference lines move *together*, though: near a planar
target the image motion is close to a similarity ``p' = k R(beta) p + t`` (normalised
coordinates, rotation about the principal point). Every pair of reference lines that cross at a
good angle, put against every pair of detected lines with the same angle between them, gives a
hypothesis: ``beta`` from the directions, ``k`` from the segment lengths, ``t`` from the two
intersection points. Each hypothesis maps all reference lines into the image, where a tightly
gated assignment counts the lines it explains. The hypothesis that explains the most lines,
then with the smallest rotation (the prior: the view is roughly upright), then with the lowest
cost, wins. Symmetric targets (the equilateral triangle is 3-fold symmetric) stay ambiguous
beyond +-60 deg of roll; the prior picks the smallest rotation. RANSAC-style verification:
Fischler & Bolles (1981).

Line transform: with ``n = (sin theta, cos theta)``, a rotation of the image by ``beta`` maps
theta to ``theta - beta``; ``rho' = k rho + n' . t``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from tdacm.lines import wrap_angle
from tdacm.vision.extractor import LineDetections
from tdacm.vision.matching import MatchParams, Reference, assign, match_cost

Array = NDArray[np.float64]


@dataclass(frozen=True)
class AcquireParams:
    """``min_crossing_rad``: pairs of lines crossing at less are not used for hypotheses.
    ``angle_tol_rad``: tolerance on the angle between the two lines of a pair (perspective
    changes it). ``verify``: gates of the assignment under a hypothesis. ``min_inliers``:
    lines a hypothesis must explain (capped at the reference size). ``max_detections``: only the
    longest detections seed hypotheses. ``rotation_weight``: score penalty per rad of rotation."""

    min_crossing_rad: float = np.deg2rad(20.0)
    angle_tol_rad: float = np.deg2rad(12.0)
    verify: MatchParams = field(default_factory=lambda: MatchParams(
        sigma_theta=0.03, sigma_rho=0.015, gate_theta=0.1, gate_rho=0.04, w_overlap=0.0,
        w_length=0.0))
    min_inliers: int = 3
    max_detections: int = 24
    rotation_weight: float = 0.5


def _intersect(l1: Array, l2: Array) -> Array:
    """Intersection (2,) of two (theta, rho) lines (normalised coordinates)."""
    A = np.array([[np.sin(l1[0]), np.cos(l1[0])], [np.sin(l2[0]), np.cos(l2[0])]])
    return np.linalg.solve(A, np.array([l1[1], l2[1]]))


def transform_lines(lines: Array, beta: float, k: float, t: Array) -> Array:
    """Lines (N, 2) under the similarity ``p' = k R(beta) p + t`` of the image plane."""
    th = lines[:, 0] - beta
    n = np.stack([np.sin(th), np.cos(th)], axis=1)
    return np.stack([th, k * lines[:, 1] + n @ t], axis=1)


def _lengths(seg: Array) -> Array:
    d = seg[:, 1] - seg[:, 0]
    return np.hypot(d[:, 0], d[:, 1])


def acquire(reference: Reference, det: LineDetections,
            params: AcquireParams = AcquireParams()) -> tuple[list[tuple[int, int]], float]:
    """Best consistent (reference row, detection) pairs and the image rotation (rad) found;
    ``([], 0.0)`` when no hypothesis explains ``min_inliers`` lines."""
    r, d = len(reference), len(det)
    need = min(params.min_inliers, r)
    if r < 2 or d < 2:
        return [], 0.0
    L_r, L_d = reference.lines, det.lines
    len_r = _lengths(reference.segments_px)
    len_d = det.lengths_px
    seeds = np.argsort(-len_d, kind="stable")[: params.max_detections]
    best: tuple[float, list[tuple[int, int]], float] = (-np.inf, [], 0.0)
    dummy = reference.segments_px * np.nan  # verification uses lines only
    for a in range(r):
        for b in range(a + 1, r):
            cross_r = wrap_angle(2.0 * (L_r[b, 0] - L_r[a, 0])) / 2.0  # undirected, (-pi/2, pi/2]
            if abs(cross_r) < params.min_crossing_rad:
                continue
            p_r = _intersect(L_r[a], L_r[b])
            for i in seeds:
                for j in seeds:
                    if i == j:
                        continue
                    cross_d = wrap_angle(2.0 * (L_d[j, 0] - L_d[i, 0])) / 2.0
                    if abs(wrap_angle(2.0 * (cross_d - cross_r)) / 2.0) > params.angle_tol_rad:
                        continue
                    p_d = _intersect(L_d[i], L_d[j])
                    ratio = len_d[[i, j]] / len_r[[a, b]]
                    k = float(np.median(ratio)) if np.all(np.isfinite(ratio)) else 1.0
                    for beta0 in (L_r[a, 0] - L_d[i, 0], L_r[a, 0] - L_d[i, 0] + np.pi):
                        beta = float(wrap_angle(beta0))
                        c, s = np.cos(beta), np.sin(beta)
                        # the point rotation that maps theta to theta - beta
                        R = np.array([[c, -s], [s, c]])
                        t = p_d - k * (R @ p_r)
                        mapped = transform_lines(L_r, beta, k, t)
                        cost, _ = match_cost(mapped, dummy, det, params.verify)
                        pairs = assign(cost)
                        if len(pairs) < need:
                            continue
                        total = float(sum(cost[p] for p in pairs))
                        score = len(pairs) - params.rotation_weight * abs(beta) - 1e-3 * total
                        if score > best[0]:
                            best = (score, pairs, beta)
    return best[1], best[2]
