"""Inference of the learned line matcher: weights loading, reference caching, line matches.

:class:`LearnedLineMatcher` matches the lines of a current image to those of a reference image
(the paper's Gluestick subsection: GlueStick-style matching of lines between the reference and
current image).
The reference's node encoding is computed once by :meth:`LearnedLineMatcher.set_reference`;
each :meth:`~LearnedLineMatcher.match` then encodes the current image and runs the graph
network and the assignment. Inference is deterministic (``torch.inference_mode``, no dropout,
no randomness); set ``torch.set_num_threads`` in the caller.

Weights: a ``.pt`` file holding ``{"format", "model_config", "front", "state_dict"}``, loaded
with ``torch.load(..., weights_only=True)``. The shipped file is
``tdacm/vision/learned/weights/line_matcher_v1.pt``; pass another path to use other weights.
Nothing is ever downloaded.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from tdacm.errors import ConfigError, ShapeError
from tdacm.vision.extractor import as_gray
from tdacm.vision.learned.features import FrontEndParams, ImageInputs, collate, prepare
from tdacm.vision.learned.model import LineMatcherNet, ModelConfig, mutual_matches

WEIGHTS_FORMAT = "tdacm-line-matcher-v1"
SHIPPED_WEIGHTS = Path(__file__).parent / "weights" / "line_matcher_v1.pt"
DEFAULT_THRESHOLD = 0.2
"""Smallest assignment probability of a reported match."""


@dataclass(frozen=True)
class LineMatches:
    """Matches from the reference lines to the current lines.

    ``ref_to_cur``: (L_ref,) int, index into the current segments or -1 (no match).
    ``scores``: (L_ref,) assignment probability in [0, 1] (0 where unmatched).
    """

    ref_to_cur: NDArray[np.int64]
    scores: NDArray[np.float64]

    def pairs(self) -> NDArray[np.int64]:
        """(M, 2) rows (reference index, current index) of the matched lines."""
        i = np.flatnonzero(self.ref_to_cur >= 0)
        return np.stack([i, self.ref_to_cur[i]], 1).astype(np.int64)


def weights_payload(
    state_dict: dict[str, torch.Tensor], model: ModelConfig, front: FrontEndParams
) -> dict[str, Any]:
    """What a weights file holds (see the module docstring)."""
    return {
        "format": WEIGHTS_FORMAT,
        "model_config": model.to_dict(),
        "front": {f.name: getattr(front, f.name) for f in fields(front)},
        "state_dict": state_dict,
    }


def load_weights(path: str | Path | None = None) -> dict[str, Any]:
    """Read a weights file (``None``: the shipped one) with ``weights_only=True``."""
    p = Path(path) if path is not None else SHIPPED_WEIGHTS
    if not p.is_file():
        raise ConfigError(f"learned matcher weights: no file at {p}")
    payload = torch.load(p, map_location="cpu", weights_only=True)
    if not isinstance(payload, dict) or payload.get("format") != WEIGHTS_FORMAT:
        raise ConfigError(f"{p}: expected a {WEIGHTS_FORMAT} weights file")
    return payload


class LearnedLineMatcher:
    """Match lines of a current image to a reference image with :class:`LineMatcherNet`."""

    def __init__(
        self,
        weights: str | Path | dict[str, Any] | None = None,
        threshold: float = DEFAULT_THRESHOLD,
    ) -> None:
        payload = weights if isinstance(weights, dict) else load_weights(weights)
        self.model_config = ModelConfig(**payload["model_config"])
        self.front = FrontEndParams(**payload["front"])
        self.net = LineMatcherNet(self.model_config)
        self.net.load_state_dict(payload["state_dict"])
        self.net.eval()
        if not 0.0 <= threshold < 1.0:
            raise ConfigError(f"threshold: expected in [0, 1), got {threshold}")
        self.threshold = threshold
        self._ref: tuple[torch.Tensor, torch.Tensor, int, int] | None = None
        self._ref_size: tuple[int, int] | None = None

    # -- encoding ------------------------------------------------------------------------------
    def _encode(self, inp: ImageInputs) -> tuple[torch.Tensor, torch.Tensor, int, int]:
        b = collate([inp])
        h, m = self.net.encode(b["img"], b["kp"], b["kp_mask"], b["seg"], b["seg_mask"], inp.size_hw)
        return h, m, int(b["kp"].shape[1]), int(b["seg"].shape[1])

    def prepare(self, image: NDArray[np.uint8], segments_px: NDArray[np.float64]) -> ImageInputs:
        seg = np.asarray(segments_px, dtype=np.float64).reshape(-1, 2, 2)
        return prepare(as_gray(image), seg, self.front)

    @torch.inference_mode()
    def set_reference(self, image: NDArray[np.uint8], segments_px: NDArray[np.float64]) -> None:
        """Cache the reference image's node encoding; segments (L_ref, 2, 2) px."""
        inp = self.prepare(image, segments_px)
        self._n_ref = len(inp.seg)
        self._ref = self._encode(inp) if self._n_ref else None
        self._ref_size = inp.size_hw

    @property
    def has_reference(self) -> bool:
        return self._ref_size is not None

    @torch.inference_mode()
    def match(self, image: NDArray[np.uint8], segments_px: NDArray[np.float64]) -> LineMatches:
        """Match the current segments (L, 2, 2) px to the reference set by ``set_reference``."""
        if self._ref_size is None:
            raise ConfigError("LearnedLineMatcher.match: call set_reference first")
        inp = self.prepare(image, segments_px)
        if inp.size_hw != self._ref_size:
            raise ShapeError(f"image is {inp.size_hw} but the reference was {self._ref_size}")
        n_cur = len(inp.seg)
        if self._ref is None or n_cur == 0:
            return LineMatches(np.full(self._n_ref, -1, np.int64), np.zeros(self._n_ref))
        h0, m0, p0, l0 = self._ref
        h1, m1, p1, l1 = self._encode(inp)
        out = self.net.match_nodes(h0, m0, h1, m1, (p0, p1), (l0, l1))
        la = out["log_assign"][0]
        la = torch.cat((la[: self._n_ref, :n_cur], la[: self._n_ref, -1:]), 1)
        la = torch.cat((la, torch.zeros(1, n_cur + 1)), 0)
        j, c = mutual_matches(la, self.threshold)
        return LineMatches(j.numpy().astype(np.int64), c.numpy().astype(np.float64))

    def match_pair(
        self,
        ref_image: NDArray[np.uint8],
        ref_segments_px: NDArray[np.float64],
        image: NDArray[np.uint8],
        segments_px: NDArray[np.float64],
    ) -> LineMatches:
        """:meth:`set_reference` then :meth:`match`."""
        self.set_reference(ref_image, ref_segments_px)
        return self.match(image, segments_px)
