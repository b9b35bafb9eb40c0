"""Frame-to-frame tracking of reference lines with stable ids.

Each reference line has a track: its last matched ``(theta, rho)`` (on a continuous branch), a
per-frame velocity from an alpha-beta filter, its last segment and the frames since it was seen.
Every frame one assignment decides all ids at once. An id seen within ``max_coast`` frames is
matched to its predicted position, with tight gates that widen while it coasts; any other id
(never seen, or lost for longer) is matched to its reference line with the reference gates, so
a line lost for long is found again where the reference expects it. Lines that vanish drop out
(N shrinks) and the presence mask says which are there; lines that return keep their id.

:func:`track_step` is pure (state in, state out); :class:`LineTracker` holds the state.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from tdacm.lines import align_to_reference
from tdacm.vision.acquisition import AcquireParams, acquire
from tdacm.vision.extractor import LineDetections
from tdacm.vision.matching import (
    GATED,
    MatchedLines,
    MatchParams,
    Reference,
    assign,
    build_matched,
    match_cost,
    match_pairs,
)

Array = NDArray[np.float64]

NEVER = np.iinfo(np.int64).max // 2
"""``since_seen`` of a track never matched."""


@dataclass(frozen=True)
class TrackParams:
    """``reference``: gates/costs against the reference lines. ``track``: against a track's
    prediction (tighter), widened by ``1 + coast_growth * frames_unseen``. A track older than
    ``max_coast`` frames is matched against its reference only. ``alpha``/``beta``: the
    alpha-beta filter of position and per-frame velocity. ``acquire``: when no id is tracked,
    find the reference as a whole first (:mod:`tdacm.vision.acquisition`); None turns it off."""

    reference: MatchParams = field(default_factory=MatchParams)
    track: MatchParams = field(default_factory=lambda: MatchParams(
        sigma_theta=0.02, sigma_rho=0.01, gate_theta=0.1, gate_rho=0.05, w_overlap=0.5,
        w_length=0.25))
    acquire: AcquireParams | None = field(default_factory=AcquireParams)
    max_coast: int = 15
    coast_growth: float = 0.5
    alpha: float = 0.85
    beta: float = 0.3


@dataclass(frozen=True)
class TrackState:
    """Per reference row: ``lines`` (R, 2), ``velocity`` (R, 2) per frame, ``segments_px``
    (R, 2, 2), ``since_seen`` (R,) frames (NEVER if never seen), ``frame`` count."""

    lines: Array
    velocity: Array
    segments_px: Array
    since_seen: NDArray[np.int64]
    frame: int

    @staticmethod
    def initial(reference: Reference) -> TrackState:
        r = len(reference)
        return TrackState(reference.lines.copy(), np.zeros((r, 2)),
                          reference.segments_px.copy(), np.full(r, NEVER, np.int64), 0)


def track_step(reference: Reference, state: TrackState, det: LineDetections,
               params: TrackParams = TrackParams()) -> tuple[TrackState, MatchedLines]:
    """Match one frame's detections to the tracked reference lines; returns the new state and
    the matched lines (ids = reference ids, lines on each track's continuous branch)."""
    r = len(reference)
    seen = state.since_seen < NEVER
    if len(det) and reference.by_label:
        pairs = match_pairs(reference, det, params.reference)
    elif len(det) and r:
        # ids tracked recently match their prediction only; the others match their reference
        cost, _ = match_cost(reference.lines, reference.segments_px, det, params.reference)
        tracked = seen & (state.since_seen <= params.max_coast)
        if params.acquire is not None and not np.any(tracked):
            # nothing tracked: find the reference as a whole (consistent similarity)
            acquired, _beta = acquire(reference, det, params.acquire)
            if acquired:
                cost = np.full_like(cost, GATED)
                for a, b in acquired:
                    cost[a, b] = 0.0
        p = params.track
        for kk in np.flatnonzero(tracked):
            age = float(state.since_seen[kk])
            pred = state.lines[kk:kk + 1] + state.velocity[kk:kk + 1] * (age + 1.0)
            g = 1.0 + params.coast_growth * age
            # the last segment only pins a track seen in the previous frame
            pw = MatchParams(p.sigma_theta * g, p.sigma_rho * g, p.gate_theta * g,
                             p.gate_rho * g, p.w_overlap, p.w_length,
                             p.gate_dist_px if age == 0 else np.inf)
            cost[kk] = match_cost(pred, state.segments_px[kk:kk + 1], det, pw)[0][0]
        pairs = assign(cost)
    else:
        pairs = []
    # continuity: put each match on its track's branch (or the reference's if never seen)
    anchors = np.where(seen[:, None], state.lines, reference.lines)
    matched = build_matched(reference, det, pairs, anchors)
    lines = state.lines.copy()
    vel = state.velocity.copy()
    segs = state.segments_px.copy()
    since = np.where(seen, state.since_seen + 1, NEVER)
    rows = reference.index_of(matched.ids)
    for row, z, seg in zip(rows, matched.lines, matched.segments_px, strict=True):
        if since[row] >= NEVER or state.since_seen[row] > params.max_coast:
            lines[row], vel[row] = z, 0.0
        else:
            dtf = float(state.since_seen[row] + 1)
            pred = state.lines[row] + state.velocity[row] * dtf
            z = align_to_reference(z, pred)
            resid = z - pred
            lines[row] = pred + params.alpha * resid
            vel[row] = state.velocity[row] + params.beta * resid / dtf
            matched_row = np.flatnonzero(matched.ids == reference.ids[row])[0]
            matched.lines[matched_row] = z
        segs[row] = seg
        since[row] = 0
    return TrackState(lines, vel, segs, since, state.frame + 1), matched


class LineTracker:
    """Stateful wrapper of :func:`track_step`: ``update(det) -> MatchedLines``."""

    def __init__(self, reference: Reference, params: TrackParams | None = None) -> None:
        self.reference = reference
        self.params = params or TrackParams()
        self.state = TrackState.initial(reference)

    def reset(self) -> None:
        """Forget all tracks (e.g. after a jump in the video)."""
        self.state = TrackState.initial(self.reference)

    def update(self, det: LineDetections) -> MatchedLines:
        self.state, out = track_step(self.reference, self.state, det, self.params)
        return out
