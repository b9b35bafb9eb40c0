"""Held-out matching evaluation: learned matcher versus the classical (theta, rho) matcher.

A *sequence* is one random renderer scene, a reference view and ``n_frames`` current views on a
camera path from the reference pose to a perturbed end pose; every view gets its own per-view
effects (illumination, shadows, occluders, blur, noise) drawn from a :class:`Difficulty`. Both
matchers see the same detections (the shared ``lsd`` lines) and are scored against the same
ground truth (:func:`tdacm.vision.learned.data.label_pair`):

* ``learned``: :class:`~tdacm.vision.learned.matcher.LearnedLineMatcher`, reference -> frame.
* ``classical``: :func:`tdacm.vision.matching.match_to_reference` (Hungarian assignment on
  branch-aligned (theta, rho) distance + overlap + length), reference -> frame.
* ``classical_tracked``: :class:`tdacm.vision.tracking.LineTracker` over the sequence.

Precision = correct matches / reported matches of reference lines that have a defined truth
(IGNORE lines excluded); recall = correct matches / ground-truth matches. ``target`` restricts
both to reference lines on the target triangle's edges.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tdacm.camera import CameraIntrinsics
from tdacm.se3 import exp_so3, log_so3
from tdacm.vision.extractor import detections_from_segments
from tdacm.vision.learned.data import (
    IGNORE,
    Difficulty,
    LabelParams,
    Pair,
    View,
    label_pair,
    perturb_camera,
    sample_camera,
)
from tdacm.vision.learned.features import FrontEndParams, detect_segments
from tdacm.vision.learned.matcher import LearnedLineMatcher
from tdacm.vision.learned.standin import view_sees_target
from tdacm.vision.matching import Reference, match_to_reference
from tdacm.vision.tracking import LineTracker

_CLEAN = Difficulty(
    n_distractors=(0, 2), parallel_distractor_p=0.0, occluder_p=0.0, wall_occluders=(0, 0),
    shadow_p=0.0, gain=(1.0, 1.0), gradient=0.0, offset=0.0, blur_sigma=(0.0, 0.0),
    noise_sigma=(0.0, 2.0),
)
# each condition changes one family of effects from clean; "hard" takes all three, with blur and
# more noise on top
_DISTRACTORS: dict[str, Any] = {"n_distractors": (12, 20), "parallel_distractor_p": 0.7}
_OCCLUSION: dict[str, Any] = {"occluder_p": 1.0, "wall_occluders": (1, 2)}
_ILLUMINATION: dict[str, Any] = {"shadow_p": 0.8, "gain": (0.4, 1.6), "gradient": 0.6, "offset": 30.0}
CONDITIONS: dict[str, Difficulty] = {
    "clean": _CLEAN,
    "distractors": replace(_CLEAN, **_DISTRACTORS),
    "occlusion": replace(_CLEAN, **_OCCLUSION),
    "illumination": replace(_CLEAN, **_ILLUMINATION),
    "hard": replace(_CLEAN, **_DISTRACTORS, **_OCCLUSION, **_ILLUMINATION,
                    blur_sigma=(0.0, 1.5), noise_sigma=(2.0, 8.0)),
}
"""Held-out conditions; all share the viewpoint change of ``Difficulty()`` (up to 12 deg, 6 cm)."""


@dataclass(frozen=True)
class Sequence:
    reference: View
    frames: tuple[View, ...]


def pose_path(T0: NDArray[np.float64], T1: NDArray[np.float64], n: int) -> list[NDArray[np.float64]]:
    """``n`` poses from T0 (excluded) to T1 (included): geodesic rotation, linear translation."""
    w = log_so3(T0[:3, :3].T @ T1[:3, :3])
    out = []
    for k in range(1, n + 1):
        a = k / n
        T = np.eye(4)
        T[:3, :3] = T0[:3, :3] @ exp_so3(a * w)
        T[:3, 3] = (1 - a) * T0[:3, 3] + a * T1[:3, 3]
        out.append(T)
    return out


def make_sequence(rng: np.random.Generator, d: Difficulty, n_frames: int) -> Sequence:
    """A renderer scene seen from a reference pose and ``n_frames`` poses towards an end pose."""
    from tdacm.render import render  # noqa: F401  (the renderer must be importable)
    from tdacm.scene import build_scene
    from tdacm.vision.learned.render_source import random_scene_params, render_view, scene_lines

    cam = CameraIntrinsics()
    scene = build_scene(random_scene_params(rng, d), rng)
    lines = scene_lines(scene)
    tri = np.asarray(scene.triangle_w, float)
    centre = tri.mean(0)
    for _ in range(100):
        aim = centre + np.array([rng.uniform(-0.03, 0.03), 0.0, rng.uniform(-0.03, 0.03)])
        T0 = sample_camera(rng, d, aim)
        T1 = perturb_camera(rng, T0, d)
        path = pose_path(T0, T1, n_frames)
        ref = render_view(rng, scene, cam, T0, replace(d, occluder_p=0.0), lines)
        frames = tuple(render_view(rng, scene, cam, T, d, lines) for T in path)
        if view_sees_target(ref, tri) and all(view_sees_target(f, tri) for f in frames):
            return Sequence(ref, frames)
    return Sequence(ref, frames)


@dataclass
class Counts:
    tp: int = 0
    predicted: int = 0
    truth: int = 0

    def add(self, pred: NDArray[np.int64], labels: NDArray[np.int64], mask: NDArray[np.bool_]) -> None:
        counted = (pred >= 0) & (labels != IGNORE) & mask
        self.tp += int(np.sum(counted & (pred == labels)))
        self.predicted += int(np.sum(counted))
        self.truth += int(np.sum((labels >= 0) & mask))

    def summary(self) -> dict[str, float]:
        return {
            "precision": round(self.tp / max(self.predicted, 1), 4),
            "recall": round(self.tp / max(self.truth, 1), 4),
            "tp": self.tp,
            "predicted": self.predicted,
            "truth": self.truth,
        }


def _target_mask(pair: Pair) -> NDArray[np.bool_]:
    lines = pair.view0.lines
    return np.array([k is not None and lines[k[0]].is_target for k in pair.keys0], bool)


def evaluate_condition(
    matcher: LearnedLineMatcher,
    d: Difficulty,
    seed: int,
    n_sequences: int,
    n_frames: int,
    front: FrontEndParams | None = None,
    label: LabelParams | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, dict[str, dict[str, float]]]:
    """Precision/recall of each method on ``n_sequences`` held-out sequences of condition ``d``.

    Returns ``{method: {"all": summary, "target": summary}}``.
    """
    front = front or matcher.front
    label = label or LabelParams()
    cam = CameraIntrinsics()
    rng = np.random.default_rng(seed)
    methods = ("learned", "classical", "classical_tracked")
    counts = {m: {"all": Counts(), "target": Counts()} for m in methods}
    for s in range(n_sequences):
        seq = make_sequence(rng, d, n_frames)
        seg_ref = detect_segments(seq.reference.image, front)
        det_ref = detections_from_segments(seg_ref, np.ones(len(seg_ref)), cam, "lsd")
        reference = Reference.from_detections(det_ref)
        tracker = LineTracker(reference)
        matcher.set_reference(seq.reference.image, seg_ref)
        for view in seq.frames:
            seg = detect_segments(view.image, front)
            det = detections_from_segments(seg, np.ones(len(seg)), cam, "lsd")
            pair = label_pair(seq.reference, view, seg_ref, seg, label)
            pred = {
                "learned": matcher.match(view.image, seg).ref_to_cur,
                "classical": _ref_to_cur(match_to_reference(reference, det), len(seg_ref)),
                "classical_tracked": _ref_to_cur(tracker.update(det), len(seg_ref)),
            }
            tmask = _target_mask(pair)
            every = np.ones(len(seg_ref), bool)
            for m in methods:
                counts[m]["all"].add(pred[m], pair.labels0, every)
                counts[m]["target"].add(pred[m], pair.labels0, tmask)
        if progress is not None:
            progress(s + 1, n_sequences)
    return {m: {k: c.summary() for k, c in v.items()} for m, v in counts.items()}


def _ref_to_cur(matched: object, n_ref: int) -> NDArray[np.int64]:
    out = np.full(n_ref, -1, np.int64)
    ids = np.asarray(matched.ids, np.int64)  # type: ignore[attr-defined]
    out[ids] = np.asarray(matched.det_index, np.int64)  # type: ignore[attr-defined]
    return out
