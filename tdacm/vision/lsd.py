"""``lsd`` backend: OpenCV's Line Segment Detector + sub-pixel refit, merging and filters.

LSD (von Gioi et al., "LSD: a fast line segment detector with a false detection control",
IPOL 2012; ``cv2.createLineSegmentDetector``, present in the plain wheel of OpenCV >= 4.5.4)
finds line-support regions; :mod:`tdacm.vision.segments` then re-locates each edge to
sub-pixel accuracy, drops weak or ragged edges, joins collinear fragments, and replaces the two
edges of a thin painted stripe by its centre line. Refinement inside LSD is off: it is cleaner
under noise (FACTS.md) and the refit below is more accurate.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, Protocol

import cv2
import numpy as np
from numpy.typing import NDArray

from tdacm.camera import CameraIntrinsics
from tdacm.vision.extractor import (
    LineDetections,
    check_image,
    detections_from_segments,
    register_backend,
)
from tdacm.vision.segments import (
    EdgeSegments,
    MergeParams,
    RefineParams,
    StripeParams,
    gradient_images,
    merge_collinear,
    pair_stripes,
    refine_segments,
)

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ClassicalParams:
    """Post-processing common to the classical detectors.

    ``min_length_px``: shortest segment reported. ``min_raw_length_px``: shortest raw fragment
    kept for merging. ``full_score_strength``: edge strength (grey/px) that scores 1.
    ``max_lines``: keep at most this many (longest first).
    """

    min_length_px: float = 25.0
    min_raw_length_px: float = 8.0
    full_score_strength: float = 40.0
    max_lines: int = 64
    refine: RefineParams = field(default_factory=RefineParams)
    merge: MergeParams = field(default_factory=MergeParams)
    stripes: StripeParams = field(default_factory=StripeParams)


def postprocess(
    gray: NDArray[np.uint8], raw_seg: Array, params: ClassicalParams
) -> EdgeSegments:
    """Raw detector segments (N, 2, 2) px -> refined, filtered, merged edges/centre lines."""
    raw = np.asarray(raw_seg, dtype=np.float64).reshape(-1, 2, 2)
    d = raw[:, 1] - raw[:, 0]
    raw = raw[np.hypot(d[:, 0], d[:, 1]) >= params.min_raw_length_px]
    if raw.shape[0] == 0:
        return EdgeSegments.empty()
    gx, gy = gradient_images(gray, params.refine.sigma_px)
    edges, keep = refine_segments(raw, gx, gy, params.refine)
    edges = merge_collinear(edges.take(keep), params.merge)
    # refit merged segments on the image: the support of a long edge pins it better
    edges2, keep2 = refine_segments(edges.seg, gx, gy, params.refine)
    edges = EdgeSegments(np.where(keep2[:, None, None], edges2.seg, edges.seg), edges.normal,
                         np.where(keep2, edges2.strength, edges.strength),
                         np.where(keep2, edges2.support, edges.support))
    edges = pair_stripes(edges, params.stripes)
    d = edges.seg[:, 1] - edges.seg[:, 0]
    length = np.hypot(d[:, 0], d[:, 1])
    order = np.argsort(-length, kind="stable")
    order = order[length[order] >= params.min_length_px][: params.max_lines]
    return edges.take(order)


def edge_scores(edges: EdgeSegments, params: ClassicalParams) -> Array:
    """(N,) in [0, 1]: edge strength relative to ``full_score_strength`` times support."""
    return np.clip(edges.strength / params.full_score_strength, 0.0, 1.0) * edges.support


class _HasClassical(Protocol):
    @property
    def classical(self) -> ClassicalParams: ...


class ClassicalExtractor(ABC):
    """A classical detector (LSD, EDLines) + :func:`postprocess` + :func:`edge_scores`: a
    subclass sets ``name`` and ``params`` (with its ``classical``) and runs its detector in
    :meth:`_lines`."""

    name: str
    params: _HasClassical

    @abstractmethod
    def _lines(self, gray: NDArray[np.uint8]) -> Any:
        """The detector's own output (anything that reshapes to (N, 2, 2) px), None if none."""

    def raw_segments(self, gray: NDArray[np.uint8]) -> Array:
        """The detector's own segments (N, 2, 2) px, before post-processing."""
        lines = self._lines(gray)
        if lines is None:
            return np.zeros((0, 2, 2))
        return np.asarray(lines, dtype=np.float64).reshape(-1, 2, 2)

    def detect(self, image: NDArray[np.uint8], cam: CameraIntrinsics) -> LineDetections:
        gray = check_image(image, cam)
        edges = postprocess(gray, self.raw_segments(gray), self.params.classical)
        return detections_from_segments(
            edges.seg, edge_scores(edges, self.params.classical), cam, self.name
        )


@dataclass(frozen=True)
class LsdParams:
    """``scale``, ``sigma_scale``, ``quant``, ``ang_th``, ``density_th``: LSD's own (IPOL
    defaults); ``classical``: post-processing."""

    scale: float = 0.5
    sigma_scale: float = 0.6
    quant: float = 2.0
    ang_th: float = 22.5
    density_th: float = 0.7
    classical: ClassicalParams = field(default_factory=ClassicalParams)


class LsdExtractor(ClassicalExtractor):
    """OpenCV LSD + :func:`postprocess`. One instance per thread (the detector has state)."""

    name = "lsd"
    params: LsdParams

    def __init__(self, params: LsdParams | None = None) -> None:
        self.params = params or LsdParams()
        p = self.params
        self._lsd = cv2.createLineSegmentDetector(
            cv2.LSD_REFINE_NONE, p.scale, p.sigma_scale, p.quant, p.ang_th, 0.0, p.density_th
        )

    def _lines(self, gray: NDArray[np.uint8]) -> Any:
        return self._lsd.detect(gray)[0]


register_backend("lsd", lambda **kw: LsdExtractor(LsdParams(**kw) if kw else None))
