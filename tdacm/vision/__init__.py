"""Line-feature vision: extractors (lsd, edlines, apriltag, learned), matching and tracking.

Paper feature_error_rate (the features s) and its unlabelled "Gluestick Line Feature
Extraction" subsection. ``make_extractor(name)`` builds a backend;
:class:`~tdacm.vision.tracking.LineTracker` turns its detections into the matched feature vector
with stable ids (:class:`~tdacm.vision.matching.MatchedLines`). See ``docs/vision.md``.
"""

from tdacm.vision.extractor import (
    LineDetections,
    LineExtractor,
    backend_names,
    detections_from_segments,
    make_extractor,
)

__all__ = [
    "LineDetections",
    "LineExtractor",
    "backend_names",
    "detections_from_segments",
    "make_extractor",
]
