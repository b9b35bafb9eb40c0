"""Matching detected lines to the reference lines: the classical path.

The desired features ``s_d`` come from a reference image (:meth:`Reference.from_detections`)
or are given (:meth:`Reference.from_features`). Each frame, detections are assigned to
reference lines by the Hungarian algorithm (``scipy.optimize.linear_sum_assignment``) on a cost
of branch-aligned ``(theta, rho)`` distance, segment overlap and length ratio, with gates that
make far pairs impossible. Backends that know identities by themselves (AprilTag pairs, the
learned matcher) set ``LineDetections.labels`` to the reference's label and match by label.

Results are :class:`MatchedLines`: the present lines only, sorted by stable id (the reference
line's id), on their reference's branch, with the presence mask over all reference lines.
Frame-to-frame tracking lives in :mod:`tdacm.vision.tracking`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linear_sum_assignment

from tdacm.errors import ShapeError
from tdacm.lines import _as_lines, align_to_reference, canonical_line, wrap_angle
from tdacm.vision.extractor import LineDetections

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

GATED = 1e6
"""Cost of a gated (impossible) pair."""


@dataclass(frozen=True)
class Reference:
    """Reference lines: ``lines`` (R, 2) normalised, ``ids`` (R,) stable ids, ``segments_px``
    (R, 2, 2) px or NaN where unknown, ``labels`` (R,) backend identities or -1."""

    lines: Array
    ids: IntArray
    segments_px: Array
    labels: IntArray

    def __post_init__(self) -> None:
        r = self.lines.shape[0]
        if self.lines.shape != (r, 2) or self.ids.shape != (r,):
            raise ShapeError(f"reference: expected lines (R, 2) and ids (R,), got "
                             f"{self.lines.shape} and {self.ids.shape}")
        if self.segments_px.shape != (r, 2, 2) or self.labels.shape != (r,):
            raise ShapeError("reference: segments_px must be (R, 2, 2) and labels (R,)")
        if len(set(self.ids.tolist())) != r:
            raise ShapeError(f"reference ids must be unique, got {self.ids.tolist()}")

    def __len__(self) -> int:
        return int(self.lines.shape[0])

    @staticmethod
    def from_detections(det: LineDetections, ids: ArrayLike | None = None) -> Reference:
        """Reference from the lines detected in a reference image (ids 0..N-1 by default)."""
        n = len(det)
        return Reference(det.lines.copy(), _ids(ids, n), det.segments_px.copy(),
                         det.labels.copy())

    @staticmethod
    def from_features(s_d: ArrayLike, ids: ArrayLike | None = None,
                      labels: ArrayLike | None = None) -> Reference:
        """Reference from a given feature vector ``s_d`` (2N,) or (N, 2); no segments."""
        lines, _ = _as_lines(s_d, "s_d")
        n = lines.shape[0]
        lab = np.full(n, -1, np.int64) if labels is None else np.asarray(labels, np.int64)
        return Reference(canonical_line(lines), _ids(ids, n), np.full((n, 2, 2), np.nan), lab)

    @property
    def by_label(self) -> bool:
        """True when every reference line has a label: then detections match by label only
        (a detection labelled -1 matches nothing)."""
        return len(self) > 0 and bool(np.all(self.labels >= 0))

    def index_of(self, ids: ArrayLike) -> NDArray[np.intp]:
        """Row index of each id."""
        pos = {int(i): k for k, i in enumerate(self.ids)}
        return np.array([pos[int(i)] for i in np.asarray(ids).reshape(-1)], dtype=np.intp)

    def s_d(self, ids: ArrayLike | None = None) -> Array:
        """Desired features (2M,) of the given ids (all by default), in that order."""
        rows = np.arange(len(self)) if ids is None else self.index_of(ids)
        return self.lines[rows].reshape(-1)


def _ids(ids: ArrayLike | None, n: int) -> IntArray:
    if ids is None:
        return np.arange(n, dtype=np.int64)
    a = np.asarray(ids, dtype=np.int64).reshape(-1)
    if a.shape != (n,):
        raise ShapeError(f"expected {n} ids, got {a.size}")
    return a


@dataclass(frozen=True)
class MatchedLines:
    """The matched feature vector of one frame.

    ``ids`` (M,) sorted stable ids of the present lines; ``lines`` (M, 2) (theta, rho) on the
    branch of their reference line; ``segments_px`` (M, 2, 2); ``scores`` (M,) in [0, 1];
    ``present`` (R,) bool over the reference lines in reference order; ``backend``;
    ``det_index`` (M,) index of each matched line in the frame's detections.
    """

    ids: IntArray
    lines: Array
    segments_px: Array
    scores: Array
    present: NDArray[np.bool_]
    backend: str
    det_index: NDArray[np.intp]

    @property
    def n_reference(self) -> int:
        return int(self.present.shape[0])

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    @property
    def s(self) -> Array:
        """Stacked features ``[theta_1, rho_1, ...]`` (2M,) of the present lines."""
        return self.lines.reshape(-1)


@dataclass(frozen=True)
class MatchParams:
    """Cost = (dtheta/sigma_theta)^2 + (drho/sigma_rho)^2 + w_overlap (1 - overlap)
    + w_length |log(len ratio)|; pairs with |dtheta| > gate_theta (rad) or |drho| > gate_rho
    (normalised) are impossible, and so are pairs where a detected endpoint lies farther than
    ``gate_dist_px`` from the anchor segment's line. ``w_overlap``, ``w_length`` and
    ``gate_dist_px`` apply where the anchor's segment is known."""

    sigma_theta: float = 0.05
    sigma_rho: float = 0.03
    gate_theta: float = 0.35
    gate_rho: float = 0.2
    w_overlap: float = 1.0
    w_length: float = 0.5
    gate_dist_px: float = np.inf


def aligned_difference(anchor: Array, lines: Array) -> tuple[Array, Array]:
    """Branch-aligned differences of each line (D, 2) to each anchor (A, 2): (A, D) dtheta
    (wrapped) and drho, each pair on its nearest common branch."""
    th_a, rho_a = anchor[:, None, 0], anchor[:, None, 1]
    th, rho = lines[None, :, 0], lines[None, :, 1]
    dt0, dr0 = wrap_angle(th - th_a), rho - rho_a
    dt1, dr1 = wrap_angle(th + np.pi - th_a), -rho - rho_a
    use1 = dt1**2 + dr1**2 < dt0**2 + dr0**2
    return np.where(use1, dt1, dt0), np.where(use1, dr1, dr0)


def _overlap_and_length(seg_a: Array, seg_d: Array) -> tuple[Array, Array]:
    """(A, D) overlap fraction (of the shorter segment, along the anchor) and |log length
    ratio|; NaN where an anchor segment is unknown."""
    da = seg_a[:, 1] - seg_a[:, 0]
    la = np.hypot(da[:, 0], da[:, 1])
    ta = da / np.where(la > 0, la, np.nan)[:, None]
    dd = seg_d[:, 1] - seg_d[:, 0]
    ld = np.hypot(dd[:, 0], dd[:, 1])
    pa0 = np.zeros(seg_a.shape[0])
    pa1 = la
    q0 = np.einsum("adk,ak->ad", seg_d[None, :, 0] - seg_a[:, None, 0], ta)
    q1 = np.einsum("adk,ak->ad", seg_d[None, :, 1] - seg_a[:, None, 0], ta)
    lo = np.maximum(np.minimum(q0, q1), pa0[:, None])
    hi = np.minimum(np.maximum(q0, q1), pa1[:, None])
    ov = np.maximum(hi - lo, 0.0) / np.maximum(np.minimum(la[:, None], ld[None, :]), 1e-9)
    lr = np.abs(np.log(np.maximum(ld[None, :], 1e-9) / np.maximum(la[:, None], 1e-9)))
    return np.clip(ov, 0.0, 1.0), lr


def _endpoint_distance(seg_a: Array, seg_d: Array) -> Array:
    """(A, D) max distance (px) of each detected endpoint to the anchor segment's line; NaN
    (never gated) where the anchor segment is unknown."""
    da = seg_a[:, 1] - seg_a[:, 0]
    la = np.hypot(da[:, 0], da[:, 1])
    na = np.stack([-da[:, 1], da[:, 0]], axis=1) / np.where(la > 0, la, np.nan)[:, None]
    d0 = np.abs(np.einsum("adk,ak->ad", seg_d[None, :, 0] - seg_a[:, None, 0], na))
    d1 = np.abs(np.einsum("adk,ak->ad", seg_d[None, :, 1] - seg_a[:, None, 0], na))
    return np.maximum(d0, d1)


def match_cost(anchor_lines: Array, anchor_segs: Array, det: LineDetections,
               params: MatchParams) -> tuple[Array, Array]:
    """Cost matrix (A, D) and normalised squared distance (A, D); gated pairs cost GATED."""
    dt, dr = aligned_difference(anchor_lines, det.lines)
    d2 = (dt / params.sigma_theta) ** 2 + (dr / params.sigma_rho) ** 2
    ov, lr = _overlap_and_length(anchor_segs, det.segments_px)
    extra = params.w_overlap * (1.0 - ov) + params.w_length * lr
    cost = d2 + np.where(np.isnan(extra), 0.0, extra)
    gated = (np.abs(dt) > params.gate_theta) | (np.abs(dr) > params.gate_rho)
    if np.isfinite(params.gate_dist_px):
        gated |= _endpoint_distance(anchor_segs, det.segments_px) > params.gate_dist_px
    return np.where(gated, GATED, cost), d2


def assign(cost: Array) -> list[tuple[int, int]]:
    """Minimum-cost one-to-one assignment (rows, cols), gated pairs removed."""
    if cost.size == 0:
        return []
    r, c = linear_sum_assignment(cost)
    return [(int(a), int(b)) for a, b in zip(r, c, strict=True) if cost[a, b] < GATED]


def match_to_reference(reference: Reference, det: LineDetections,
                       params: MatchParams = MatchParams()) -> MatchedLines:
    """One-shot match of a frame's detections to the reference (no tracking)."""
    pairs = match_pairs(reference, det, params)
    return build_matched(reference, det, pairs)


def match_pairs(reference: Reference, det: LineDetections,
                params: MatchParams) -> list[tuple[int, int]]:
    """(reference row, detection index) pairs: by label if the reference is labelled
    (:attr:`Reference.by_label`), else by assignment on the cost of :func:`match_cost`."""
    if len(reference) == 0 or len(det) == 0:
        return []
    if reference.by_label:
        pos = {int(lab): k for k, lab in enumerate(reference.labels)}
        best: dict[int, int] = {}
        for j, lab in enumerate(det.labels):
            k = pos.get(int(lab))
            if k is not None and (k not in best or det.scores[j] > det.scores[best[k]]):
                best[k] = j
        return sorted(best.items())
    cost, _ = match_cost(reference.lines, reference.segments_px, det, params)
    return assign(cost)


def build_matched(reference: Reference, det: LineDetections, pairs: list[tuple[int, int]],
                  anchors: Array | None = None, confidence: Array | None = None) -> MatchedLines:
    """MatchedLines from (reference row, detection) pairs; lines put on the branch of
    ``anchors`` (R, 2) (default: the reference lines); scores times ``confidence`` (R,)."""
    anchors = reference.lines if anchors is None else anchors
    pairs = sorted(pairs, key=lambda p: int(reference.ids[p[0]]))
    rows = np.array([p[0] for p in pairs], dtype=np.intp)
    cols = np.array([p[1] for p in pairs], dtype=np.intp)
    present = np.zeros(len(reference), dtype=bool)
    present[rows] = True
    lines = (align_to_reference(det.lines[cols], anchors[rows]) if rows.size
             else np.zeros((0, 2)))
    conf = np.ones(rows.size) if confidence is None else confidence[rows]
    return MatchedLines(reference.ids[rows].copy(), lines.reshape(-1, 2),
                        det.segments_px[cols].reshape(-1, 2, 2), det.scores[cols] * conf,
                        present, det.backend, cols)
