"""``apriltag`` backend: AprilTag 36h11 markers with ``cv2.aruco``; lines through tag centres.

The paper's contactless experiment (fig:ContactLess_Exp_First) servos on the triangle whose vertices are three
marker centres. A tag's centre is the intersection of its two diagonals (the image of the
square's centre under any homography, unlike the corner mean). Each line joins the centres of a
pair of tags; its ``label`` is the pair's index in :attr:`AprilTagParams.pairs`, so these
detections carry their identity and match by label.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from tdacm.camera import CameraIntrinsics
from tdacm.errors import ConfigError
from tdacm.vision.extractor import (
    LineDetections,
    check_image,
    detections_from_segments,
    register_backend,
)

Array = NDArray[np.float64]


@dataclass(frozen=True)
class AprilTagParams:
    """``pairs``: tag-id pairs, one line each (default: the triangle 0-1, 1-2, 2-0).
    ``min_tag_px``: smallest tag side (px) scored 1; smaller ones score less."""

    pairs: tuple[tuple[int, int], ...] = ((0, 1), (1, 2), (2, 0))
    min_tag_px: float = 20.0

    def __post_init__(self) -> None:
        for p in self.pairs:
            if len(p) != 2 or p[0] == p[1]:
                raise ConfigError(f"AprilTag pair must name two different tag ids, got {p}")


def tag_centre(corners: Array) -> Array:
    """Centre (2,) px of a tag from its 4 corners (4, 2) in order: diagonals' intersection."""
    a, b, c, d = corners
    # solve a + s (c - a) = b + u (d - b)
    M = np.column_stack([c - a, b - d])
    if abs(np.linalg.det(M)) < 1e-12:
        return corners.mean(axis=0)
    s, _ = np.linalg.solve(M, b - a)
    return a + s * (c - a)


class AprilTagExtractor:
    """Detect AprilTag 36h11, return one segment per configured pair of visible tags."""

    name = "apriltag"
    labels_are_identities = True
    """Labels are tag-pair indices: they identify the line by themselves."""

    def __init__(self, params: AprilTagParams | None = None) -> None:
        self.params = params or AprilTagParams()
        dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
        dp = cv2.aruco.DetectorParameters()
        dp.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        self._det = cv2.aruco.ArucoDetector(dictionary, dp)

    def tags(self, gray: NDArray[np.uint8]) -> dict[int, Array]:
        """Visible tags: id -> corners (4, 2) px."""
        corners, ids, _ = self._det.detectMarkers(gray)
        if ids is None:
            return {}
        return {int(i): np.asarray(c, dtype=np.float64).reshape(4, 2)
                for c, i in zip(corners, ids.reshape(-1), strict=True)}

    def detect(self, image: NDArray[np.uint8], cam: CameraIntrinsics) -> LineDetections:
        gray = check_image(image, cam)
        tags = self.tags(gray)
        segs, scores, labels = [], [], []
        for k, (i, j) in enumerate(self.params.pairs):
            if i not in tags or j not in tags:
                continue
            ci, cj = tag_centre(tags[i]), tag_centre(tags[j])
            if np.hypot(*(cj - ci)) < 1e-6:
                continue
            side = min(np.mean(np.hypot(*np.diff(tags[t], axis=0, append=tags[t][:1]).T))
                       for t in (i, j))
            segs.append(np.stack([ci, cj]))
            scores.append(min(1.0, side / self.params.min_tag_px))
            labels.append(k)
        seg = np.array(segs).reshape(-1, 2, 2)
        return detections_from_segments(seg, np.array(scores), cam, self.name,
                                        np.array(labels, dtype=np.int64))


def _factory(**kw: object) -> AprilTagExtractor:
    if "pairs" in kw:
        kw["pairs"] = tuple(tuple(p) for p in kw["pairs"])  # type: ignore[attr-defined]
    return AprilTagExtractor(AprilTagParams(**kw) if kw else None)  # type: ignore[arg-type]


register_backend("apriltag", _factory)
