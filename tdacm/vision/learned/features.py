"""Front end of the learned matcher: LSD segments, keypoints and the network's input tensors.

Segments come from the classical ``lsd`` backend (OpenCV's LSD + the shared post-processing of
:mod:`tdacm.vision.segments`), so both paths see the same lines; keypoints are Shi-Tomasi corners
on the half-resolution image. The network is invariant to the endpoint order of a segment.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch
from numpy.typing import NDArray

from tdacm.errors import ShapeError
from tdacm.vision.lsd import LsdExtractor, edge_scores, postprocess
from tdacm.vision.segments import EdgeSegments


@dataclass(frozen=True)
class FrontEndParams:
    """Detection and input-size parameters (stored in the weights card).

    min_length_px: shortest segment kept, pixels of the full-size image.
    max_lines: the longest ``max_lines`` segments are kept.
    max_keypoints: Shi-Tomasi corners on the network image.
    net_scale: the CNN sees the image resized by this factor (0.5: 640x480 -> 320x240).
    """

    min_length_px: float = 25.0
    max_lines: int = 48
    max_keypoints: int = 32
    net_scale: float = 0.5


_LSD: LsdExtractor | None = None
MAX_RAW_SEGMENTS = 1000
"""Raw LSD segments passed to the post-processing, longest first. Very busy images give more,
and the shared refit (one cv2.remap of 32 rows per segment) fails beyond 1023 segments."""


def _default_lsd() -> LsdExtractor:
    global _LSD
    if _LSD is None:
        _LSD = LsdExtractor()
    return _LSD


def lsd_edges(gray: NDArray[np.uint8], lsd: LsdExtractor | None = None) -> EdgeSegments:
    """Edges of the classical ``lsd`` backend (LSD + refit, merging, stripes), longest first.

    The same detections as :class:`tdacm.vision.lsd.LsdExtractor` with its default parameters
    (at most :data:`MAX_RAW_SEGMENTS` raw segments, longest first), so that the learned and the
    classical matchers see the same lines. ``lsd``: the detector to use (one per thread; default
    a module-wide one).
    """
    lsd = lsd or _default_lsd()
    raw = lsd.raw_segments(gray)
    if len(raw) > MAX_RAW_SEGMENTS:
        d = raw[:, 1] - raw[:, 0]
        order = np.argsort(-np.hypot(d[:, 0], d[:, 1]), kind="stable")
        raw = raw[order[:MAX_RAW_SEGMENTS]]
    return postprocess(gray, raw, lsd.params.classical)


def lsd_scores(edges: EdgeSegments) -> NDArray[np.float64]:
    """(N,) the ``lsd`` backend's scores of ``edges``."""
    return edge_scores(edges, _default_lsd().params.classical)


def select_edges(edges: EdgeSegments, params: FrontEndParams) -> EdgeSegments:
    """Edges at least ``min_length_px`` long, the ``max_lines`` longest, longest first."""
    length = np.linalg.norm(edges.seg[:, 1] - edges.seg[:, 0], axis=1)
    keep = np.flatnonzero(length >= params.min_length_px)
    return edges.take(keep[np.argsort(-length[keep], kind="stable")][: params.max_lines])


def detect_segments(gray: NDArray[np.uint8], params: FrontEndParams) -> NDArray[np.float64]:
    """:func:`lsd_edges` + :func:`select_edges`: segments (L, 2, 2) px."""
    return select_edges(lsd_edges(gray), params).seg


def net_image(gray: NDArray[np.uint8], params: FrontEndParams) -> NDArray[np.uint8]:
    """The CNN's input: the grey image resized by ``net_scale`` (area interpolation)."""
    if params.net_scale == 1.0:
        return gray
    h, w = gray.shape
    size = (round(w * params.net_scale), round(h * params.net_scale))
    return np.asarray(cv2.resize(gray, size, interpolation=cv2.INTER_AREA), dtype=np.uint8)


def keypoints(small: NDArray[np.uint8], params: FrontEndParams) -> NDArray[np.float64]:
    """Shi-Tomasi corners of the network image, returned in full-size pixels (P, 2)."""
    if params.max_keypoints <= 0:
        return np.zeros((0, 2))
    pts = cv2.goodFeaturesToTrack(small, params.max_keypoints, 0.01, 6)
    if pts is None:
        return np.zeros((0, 2))
    return pts.reshape(-1, 2).astype(np.float64) / params.net_scale


@dataclass(frozen=True)
class ImageInputs:
    """What the network needs of one image: the CNN image, keypoints and segments (full px)."""

    small: NDArray[np.uint8]
    kp: NDArray[np.float64]
    seg: NDArray[np.float64]
    size_hw: tuple[int, int]


def prepare(
    gray: NDArray[np.uint8], segments: NDArray[np.float64], params: FrontEndParams
) -> ImageInputs:
    """Build :class:`ImageInputs` from a grey image and its (already selected) segments."""
    small = net_image(gray, params)
    return ImageInputs(small, keypoints(small, params), segments, (gray.shape[0], gray.shape[1]))


def collate(items: list[ImageInputs]) -> dict[str, torch.Tensor]:
    """Pad a list of images into tensors: img (B,1,h,w), kp (B,P,2), kp_mask, seg (B,L,2,2), seg_mask.

    Every item must share the image size. Padded keypoints/segments are zeros with mask False
    (a padded segment is given a non-zero length so that no division by zero occurs).
    """
    sizes = {it.small.shape for it in items}
    if len(sizes) != 1:
        raise ShapeError(f"all images of a batch must share one size, got {sizes}")
    B = len(items)
    P = max(1, max(len(it.kp) for it in items))
    L = max(1, max(len(it.seg) for it in items))
    img = torch.from_numpy(np.stack([it.small for it in items])[:, None].astype(np.float32) / 255.0)
    kp = torch.zeros(B, P, 2)
    kp_mask = torch.zeros(B, P, dtype=torch.bool)
    seg = torch.zeros(B, L, 2, 2)
    seg[:, :, 1, 0] = 1.0
    seg_mask = torch.zeros(B, L, dtype=torch.bool)
    for b, it in enumerate(items):
        kp[b, : len(it.kp)] = torch.from_numpy(it.kp.astype(np.float32))
        kp_mask[b, : len(it.kp)] = True
        seg[b, : len(it.seg)] = torch.from_numpy(it.seg.astype(np.float32))
        seg_mask[b, : len(it.seg)] = True
    return {"img": img, "kp": kp, "kp_mask": kp_mask, "seg": seg, "seg_mask": seg_mask}
