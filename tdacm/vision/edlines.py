"""``edlines`` backend: EDLines (Akinlar & Topal 2011) via OpenCV contrib's EdgeDrawing.

Available only when the ``opencv-contrib-python-headless`` wheel provides ``cv2.ximgproc``
(it replaces ``opencv-python-headless``; never install both in one environment, as they ship the
same ``cv2``). :data:`AVAILABLE` tells; building the extractor without it raises ConfigError
naming the wheel. The same post-processing as ``lsd`` follows (:func:`tdacm.vision.lsd.postprocess`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from tdacm.errors import ConfigError
from tdacm.vision.extractor import register_backend
from tdacm.vision.lsd import ClassicalExtractor, ClassicalParams

AVAILABLE: bool = hasattr(cv2, "ximgproc") and hasattr(cv2.ximgproc, "createEdgeDrawing")
"""True when OpenCV contrib's EdgeDrawing (EDLines) is importable."""


@dataclass(frozen=True)
class EdlinesParams:
    """``gradient_threshold``, ``anchor_threshold``, ``min_line_length``, ``line_fit_error``:
    EdgeDrawing's parameters (OpenCV names); ``classical``: post-processing."""

    gradient_threshold: int = 24
    anchor_threshold: int = 8
    min_line_length: int = 12
    line_fit_error: float = 1.0
    sigma: float = 1.0
    classical: ClassicalParams = field(default_factory=ClassicalParams)


class EdlinesExtractor(ClassicalExtractor):
    """EDLines + :func:`tdacm.vision.lsd.postprocess`. One instance per thread."""

    name = "edlines"
    params: EdlinesParams

    def __init__(self, params: EdlinesParams | None = None) -> None:
        if not AVAILABLE:
            raise ConfigError(
                "backend 'edlines' needs OpenCV contrib (cv2.ximgproc): pip install "
                "'tdacm[edlines]', then make opencv-contrib-python-headless the only owner of "
                "cv2 (README, EDLines), or use 'lsd'"
            )
        self.params = params or EdlinesParams()
        p = self.params
        ximgproc: Any = cv2.ximgproc  # type: ignore[attr-defined]
        self._ed: Any = ximgproc.createEdgeDrawing()
        ep = ximgproc.EdgeDrawing.Params()
        ep.GradientThresholdValue = p.gradient_threshold
        ep.AnchorThresholdValue = p.anchor_threshold
        ep.MinLineLength = p.min_line_length
        ep.LineFitErrorThreshold = p.line_fit_error
        ep.Sigma = p.sigma
        self._ed.setParams(ep)

    def _lines(self, gray: NDArray[np.uint8]) -> Any:
        self._ed.detectEdges(gray)
        return self._ed.detectLines()


register_backend("edlines", lambda **kw: EdlinesExtractor(EdlinesParams(**kw) if kw else None))
