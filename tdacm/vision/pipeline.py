"""One frame in, matched line features out: extractor + reference + matcher/tracker.

:class:`LinePipeline` is what the CLI, the service and the benchmarks run. The reference comes
from a reference image or a given ``s_d``. Association per backend:

* ``lsd`` / ``edlines``: assignment on (theta, rho) with tracking (:mod:`tdacm.vision.tracking`);
* ``apriltag``: by tag-pair label (the detections know their identity);
* ``learned``: the network matches each frame to the reference image
  (``extractor.set_reference`` / ``extractor.match``, owned by ``tdacm.vision.learned``); its
  matches become labels, then the same tracker keeps the branches continuous.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tdacm.camera import CameraIntrinsics
from tdacm.errors import ConfigError
from tdacm.vision.extractor import LineDetections, LineExtractor, make_extractor
from tdacm.vision.matching import MatchedLines, Reference
from tdacm.vision.tracking import LineTracker, TrackParams


@runtime_checkable
class ReferenceMatcher(Protocol):
    """An extractor that matches frames to a reference image itself (the learned backend).

    ``match`` returns an object with ``ref_to_cur`` (R,) int (-1 = none) and ``scores`` (R,).
    """

    def set_reference(self, image: NDArray[np.uint8], det: LineDetections) -> None: ...

    def match(self, image: NDArray[np.uint8], det: LineDetections) -> Any: ...


@dataclass(frozen=True)
class FrameLines:
    """Result of one frame: all ``detections`` and the ``matched`` reference lines."""

    detections: LineDetections
    matched: MatchedLines


def labels_from_matches(det: LineDetections, ref_to_cur: NDArray[np.int64],
                        scores: NDArray[np.float64]) -> LineDetections:
    """Detections whose label is the reference row matched to them (-1 if none); the score
    becomes detection score times match probability for matched lines."""
    labels = np.full(len(det), -1, dtype=np.int64)
    sc = det.scores.copy()
    for r, j in enumerate(np.asarray(ref_to_cur).reshape(-1)):
        if 0 <= j < len(det):
            labels[j] = r
            sc[j] = sc[j] * float(scores[r])
    return LineDetections(det.segments_px, det.lines, sc, det.backend, det.image_size, labels)


class LinePipeline:
    """Extractor + reference + association. Not thread-safe (one per thread)."""

    def __init__(self, extractor: LineExtractor | str, cam: CameraIntrinsics,
                 track_params: TrackParams | None = None, **backend_params: Any) -> None:
        self.extractor = (make_extractor(extractor, **backend_params)
                          if isinstance(extractor, str) else extractor)
        self.cam = cam
        self.track_params = track_params or TrackParams()
        self.reference: Reference | None = None
        self._tracker: LineTracker | None = None

    @property
    def backend(self) -> str:
        return self.extractor.name

    @property
    def learned(self) -> bool:
        return isinstance(self.extractor, ReferenceMatcher)

    def set_reference_image(self, image: NDArray[np.uint8],
                            keep: ArrayLike | None = None) -> Reference:
        """Detect the reference lines in ``image``; ``keep``: indices of the detections to
        servo on (default all). Ids are the detection indices kept."""
        full = self.extractor.detect(image, self.cam)
        idx = np.arange(len(full)) if keep is None else np.asarray(keep, dtype=np.intp)
        det = full.select(idx)
        if self.learned:
            # the network sees every reference line (context); we servo on the kept ones,
            # labelled by their index in the full list, which is what its matches refer to
            self.extractor.set_reference(image, full)  # type: ignore[attr-defined]
            ref = Reference(det.lines.copy(), idx.astype(np.int64), det.segments_px.copy(),
                            idx.astype(np.int64))
        else:
            ref = Reference.from_detections(det, ids=idx)
        self._set(ref)
        return ref

    def set_reference_features(self, s_d: ArrayLike, ids: ArrayLike | None = None) -> Reference:
        """Use a given ``s_d`` (2N,) as the reference. For ``apriltag`` the rows are in the order
        of its tag pairs. The learned backend needs a reference image instead."""
        if self.learned:
            raise ConfigError("backend 'learned' matches images: give a reference image, not s_d")
        labels = None
        if getattr(self.extractor, "labels_are_identities", False):
            labels = np.arange(np.asarray(s_d).reshape(-1, 2).shape[0])
        ref = Reference.from_features(s_d, ids=ids, labels=labels)
        self._set(ref)
        return ref

    def _set(self, ref: Reference) -> None:
        self.reference = ref
        self._tracker = LineTracker(ref, self.track_params)

    def reset_tracks(self) -> None:
        if self._tracker is not None:
            self._tracker.reset()

    def detect(self, image: NDArray[np.uint8]) -> LineDetections:
        return self.extractor.detect(image, self.cam)

    def associate(self, image: NDArray[np.uint8], det: LineDetections) -> MatchedLines:
        """Match ``det`` (lines of ``image``) to the reference, with tracking."""
        if self._tracker is None or self.reference is None:
            raise ConfigError("no reference: call set_reference_image or set_reference_features")
        if self.learned:
            m = self.extractor.match(image, det)  # type: ignore[attr-defined]
            det = labels_from_matches(det, np.asarray(m.ref_to_cur), np.asarray(m.scores))
        return self._tracker.update(det)

    def process(self, image: NDArray[np.uint8]) -> FrameLines:
        det = self.detect(image)
        return FrameLines(det, self.associate(image, det))
