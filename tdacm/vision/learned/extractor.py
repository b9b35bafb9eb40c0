"""``learned`` backend: the shared LSD lines, matched to a reference by the learned matcher.

Detection is the classical ``lsd`` backend's (same segments, same scores), so the two paths
differ only in how lines are associated with the reference: the classical path by assignment on
(theta, rho), this one by :class:`~tdacm.vision.learned.matcher.LearnedLineMatcher` (the
paper's Gluestick subsection). ``detect`` keeps the longest ``max_lines`` segments that the network sees.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from tdacm.camera import CameraIntrinsics
from tdacm.vision.extractor import LineDetections, check_image, detections_from_segments
from tdacm.vision.learned.features import lsd_edges, lsd_scores, select_edges
from tdacm.vision.learned.matcher import DEFAULT_THRESHOLD, LearnedLineMatcher, LineMatches
from tdacm.vision.lsd import LsdExtractor


class LearnedExtractor:
    """One instance per thread (it holds an LSD detector and the cached reference).

    ``detect(image, cam)`` -> LSD lines; ``match(ref_det, ref_image, det, image)`` -> matches.

    ``weights``: a weights file (default: the shipped ``line_matcher_v1.pt``).
    ``threshold``: smallest match probability reported.
    """

    name = "learned"

    def __init__(
        self, weights: str | Path | None = None, threshold: float = DEFAULT_THRESHOLD
    ) -> None:
        self.matcher = LearnedLineMatcher(weights, threshold)
        self._lsd = LsdExtractor()

    def detect(self, image: NDArray[np.uint8], cam: CameraIntrinsics) -> LineDetections:
        """The ``lsd`` backend's lines and scores, the ``max_lines`` longest of at least
        ``min_length_px`` (exactly what the network was trained on)."""
        edges = select_edges(lsd_edges(check_image(image, cam), self._lsd), self.matcher.front)
        return detections_from_segments(edges.seg, lsd_scores(edges), cam, self.name)

    def set_reference(self, image: NDArray[np.uint8], det: LineDetections) -> None:
        """Cache the reference image and its lines (the encoder runs once)."""
        self.matcher.set_reference(image, det.segments_px)

    def match(self, image: NDArray[np.uint8], det: LineDetections) -> LineMatches:
        """Match ``det`` (lines of ``image``) to the cached reference."""
        return self.matcher.match(image, det.segments_px)
