"""The one interface every line extractor shares: image in, segments + (theta, rho) + scores out.

An extractor is any object with a ``name`` and ``detect(image, cam) -> LineDetections``
(:class:`LineExtractor`). Backends: ``lsd`` (:mod:`tdacm.vision.lsd`), ``edlines``
(:mod:`tdacm.vision.edlines`, only with OpenCV contrib), ``apriltag``
(:mod:`tdacm.vision.apriltag`) and ``learned`` (:mod:`tdacm.vision.learned`). Build one by name
with :func:`make_extractor`.

Segments are in **pixels of the image as given** (distorted); lines are ``(theta, rho)`` in
**normalised undistorted** coordinates (``tdacm.lines`` convention), computed from the
undistorted endpoints.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from tdacm.camera import CameraIntrinsics, normalize
from tdacm.errors import ConfigError, ShapeError
from tdacm.lines import segment_to_line

Array = NDArray[np.float64]


@dataclass(frozen=True)
class LineDetections:
    """Lines found in one image (no identities yet; see :mod:`tdacm.vision.matching`).

    ``segments_px``: (N, 2, 2) endpoints ``[[u1, v1], [u2, v2]]`` px, distorted image.
    ``lines``: (N, 2) rows ``(theta, rho)``, normalised undistorted, canonical branch.
    ``scores``: (N,) confidence in [0, 1]. ``labels``: (N,) int identity the backend knows by
    itself (AprilTag pair index), or -1 where it knows none. ``backend``: its name.
    ``image_size``: (width, height) px.
    """

    segments_px: Array
    lines: Array
    scores: Array
    backend: str
    image_size: tuple[int, int]
    labels: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def __post_init__(self) -> None:
        n = self.segments_px.shape[0]
        if self.segments_px.shape != (n, 2, 2):
            raise ShapeError(f"segments_px: expected (N, 2, 2), got {self.segments_px.shape}")
        if self.lines.shape != (n, 2) or self.scores.shape != (n,):
            raise ShapeError(
                f"expected lines ({n}, 2) and scores ({n},), got {self.lines.shape} and "
                f"{self.scores.shape}"
            )
        if self.labels.shape == (0,) and n:
            object.__setattr__(self, "labels", np.full(n, -1, dtype=np.int64))
        if self.labels.shape != (n,):
            raise ShapeError(f"labels: expected ({n},), got {self.labels.shape}")

    def __len__(self) -> int:
        return int(self.segments_px.shape[0])

    @property
    def lengths_px(self) -> Array:
        """(N,) segment lengths, px."""
        d = self.segments_px[:, 1] - self.segments_px[:, 0]
        return np.hypot(d[:, 0], d[:, 1])

    def select(self, idx: NDArray[np.intp] | NDArray[np.bool_]) -> LineDetections:
        """A subset, by index array or mask, in that order."""
        return LineDetections(
            self.segments_px[idx], self.lines[idx], self.scores[idx], self.backend,
            self.image_size, self.labels[idx],
        )


def detections_from_segments(
    segments_px: Array,
    scores: Array,
    cam: CameraIntrinsics,
    backend: str,
    labels: NDArray[np.int64] | None = None,
) -> LineDetections:
    """Build :class:`LineDetections` from pixel segments: undistort, normalise, to (theta, rho).

    A segment with an endpoint that has no ray in front of the camera (a fisheye's rim past
    90 deg, or where plumb_bob folds over) is dropped: it has no line.
    """
    seg = np.asarray(segments_px, dtype=np.float64).reshape(-1, 2, 2)
    n = seg.shape[0]
    sc = np.asarray(scores, dtype=np.float64).reshape(n)
    lab = np.full(n, -1, dtype=np.int64) if labels is None else np.asarray(labels, np.int64)
    if n == 0:
        lines = np.zeros((0, 2))
    else:
        xy = normalize(cam, seg.reshape(-1, 2), strict=False).reshape(n, 2, 2)
        ok = np.all(np.isfinite(xy), axis=(1, 2))
        seg, xy, sc, lab = seg[ok], xy[ok], sc[ok], lab[ok]
        lines = segment_to_line(xy).reshape(-1, 2)
    return LineDetections(seg, lines, sc, backend, (cam.width, cam.height), lab)


def as_gray(image: NDArray[Any]) -> NDArray[np.uint8]:
    """uint8 (H, W) or (H, W, 3) BGR/RGB or (H, W, 4) -> uint8 (H, W). Raises ShapeError."""
    a = np.asarray(image)
    if a.dtype != np.uint8:
        raise ShapeError(f"expected a uint8 image, got dtype {a.dtype}")
    if a.ndim == 2:
        return a
    if a.ndim == 3 and a.shape[2] in (3, 4):
        # luminance with equal weights for R and B: independent of the channel order
        f = a[..., :3].astype(np.float32)
        g = 0.5870 * f[..., 1] + 0.2057 * (f[..., 0] + f[..., 2])
        return np.clip(g + 0.5, 0, 255).astype(np.uint8)
    raise ShapeError(f"expected (H, W) or (H, W, 3|4) image, got shape {a.shape}")


@runtime_checkable
class LineExtractor(Protocol):
    """What every backend implements."""

    name: str

    def detect(self, image: NDArray[np.uint8], cam: CameraIntrinsics) -> LineDetections:
        """Lines in ``image`` (uint8, gray or colour, size cam.width x cam.height)."""
        ...


_REGISTRY: dict[str, Callable[..., LineExtractor]] = {}


def register_backend(name: str, factory: Callable[..., LineExtractor]) -> None:
    """Make ``make_extractor(name, **params)`` call ``factory(**params)``."""
    _REGISTRY[name] = factory


def _load_builtin() -> None:
    # Imported here so that each backend module registers itself, without import cycles.
    from tdacm.vision import apriltag, edlines, lsd  # noqa: F401

    with contextlib.suppress(ImportError):  # the learned package is optional at import time
        from tdacm.vision import learned  # noqa: F401


def backend_names() -> list[str]:
    """Names :func:`make_extractor` accepts."""
    _load_builtin()
    return sorted(_REGISTRY)


def make_extractor(name: str, **params: Any) -> LineExtractor:
    """Build a backend by name (``lsd``, ``edlines``, ``apriltag``, ``learned``)."""
    _load_builtin()
    if name not in _REGISTRY:
        raise ConfigError(f"unknown line backend {name!r}; expected one of {sorted(_REGISTRY)}")
    return _REGISTRY[name](**params)


def check_image(image: NDArray[Any], cam: CameraIntrinsics) -> NDArray[np.uint8]:
    """Gray uint8 view of ``image``; raises ShapeError when its size is not the camera's."""
    g = as_gray(image)
    if g.shape != (cam.height, cam.width):
        raise ShapeError(
            f"image is {g.shape[1]}x{g.shape[0]} px but the camera is {cam.width}x{cam.height}"
        )
    return g
