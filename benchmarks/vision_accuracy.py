"""Line-extraction accuracy and matching precision/recall on rendered images with ground truth.

Prints one JSON object. Two parts:

* ``accuracy``: per condition (clean, noisy, blurred, tilted, occluded; triangle filled and
  outlined; AprilTag triangle) and backend, the distance (px) of each detected endpoint to the
  true image line, and the (theta, rho) errors, over random views. A true line counts as found
  when a detection lies within ``FOUND_PX`` of it along its length.
* ``matching``: held-out rendered sequences (seeds never used for training) with distractor
  lines and rectangles, occluders, illumination change and noise; per backend, precision
  (matched ids that are the right line) and recall (visible target lines matched with the right
  id) over all frames, with tracking. ``reacquire_hard`` makes every frame an independent view
  10-35 deg off the wall normal, far from the reference, with tracks reset (re-acquisition in
  clutter), where (theta, rho) proximity alone is ambiguous.

    .venv/bin/python benchmarks/vision_accuracy.py [--views 24] [--frames 40] [--quick]
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from typing import Any

import cv2
import numpy as np

from tdacm.camera import CameraIntrinsics
from tdacm.errors import TdacmError
from tdacm.lines import wrap_angle
from tdacm.render import line_truth, look_at, render
from tdacm.scene import RenderEffects, SceneParams, build_scene
from tdacm.vision import LineDetections, backend_names, make_extractor
from tdacm.vision.pipeline import LinePipeline

log = logging.getLogger("vision_accuracy")

FOUND_PX = 2.0
"""A detection is on a true line when both endpoints are within this distance (px)."""
MATCH_OK_PX = 2.0
"""A matched id is correct when the matched segment lies within this distance of its true line."""
MIN_VISIBLE_PX = 40.0
"""A target line counts for recall when at least this much of it is inside the image."""
SEED_BASE = 900_000
"""Held-out seeds (training uses small seeds)."""

CAM = CameraIntrinsics()
CENTRE = np.array([0.0, 0.0, 1.0])  # triangle centroid (world), wall y = 0


def _view(rng: np.random.Generator, tilt_deg: tuple[float, float] = (0.0, 20.0),
          dist: tuple[float, float] = (0.3, 0.55)) -> np.ndarray:
    """A camera looking at the triangle from a random direction within a tilt cone."""
    tilt = math.radians(rng.uniform(*tilt_deg))
    az = rng.uniform(0, 2 * math.pi)
    d = rng.uniform(*dist)
    direction = np.array([math.sin(tilt) * math.cos(az), -math.cos(tilt),
                          math.sin(tilt) * math.sin(az)])
    eye = CENTRE + d * direction
    target = CENTRE + np.array([rng.uniform(-0.02, 0.02), 0.0, rng.uniform(-0.02, 0.02)])
    roll = rng.uniform(-0.5, 0.5)
    up = np.array([math.sin(roll), 0.0, math.cos(roll)])
    return look_at(eye, target, up)


def _px_line(seg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = seg[1] - seg[0]
    n = np.array([-d[1], d[0]]) / np.hypot(*d)
    return seg[0], n


def _visible_length(seg: np.ndarray) -> float:
    """Length (px) of a pixel segment clipped to the image."""
    ok, p1, p2 = cv2.clipLine((0, 0, CAM.width, CAM.height),
                              tuple(round(float(v)) for v in seg[0]),
                              tuple(round(float(v)) for v in seg[1]))
    return float(np.hypot(p2[0] - p1[0], p2[1] - p1[1])) if ok else 0.0


def _on_line(det: LineDetections, seg_true: np.ndarray, tol: float) -> tuple[int, float]:
    """Index of the longest detection within ``tol`` px of the true line and overlapping it."""
    a, n = _px_line(seg_true)
    t = (seg_true[1] - seg_true[0]) / np.hypot(*(seg_true[1] - seg_true[0]))
    lo, hi = sorted(((seg_true - a) @ t).tolist())
    best, best_len = -1, 0.0
    for j, s in enumerate(det.segments_px):
        dist = np.abs((s - a) @ n)
        if dist.max() > tol:
            continue
        q = np.sort((s - a) @ t)
        ov = min(q[1], hi) - max(q[0], lo)
        if ov > 0.5 * (q[1] - q[0]) and ov > best_len:
            best, best_len = j, ov
    return best, best_len


TAG_MARGIN_PX = 30.0
"""A tag line counts for recall only when both tag centres are this far inside the image."""


def _countable(in_view: bool, seg: np.ndarray, style: str) -> bool:
    """Whether a target line is visible enough to be expected from this backend."""
    if not in_view or np.isnan(seg).any() or _visible_length(seg) < MIN_VISIBLE_PX:
        return False
    if style == "tags":
        m = TAG_MARGIN_PX
        return bool(np.all((seg[:, 0] >= m) & (seg[:, 0] <= CAM.width - 1 - m)
                           & (seg[:, 1] >= m) & (seg[:, 1] <= CAM.height - 1 - m)))
    return True


def _stats(x: list[float]) -> dict[str, float | int]:
    if not x:
        return {"n": 0}
    a = np.asarray(x)
    return {"n": int(a.size), "median": float(np.median(a)), "p90": float(np.quantile(a, 0.9)),
            "max": float(a.max()), "mean": float(a.mean())}


ACCURACY_CONDITIONS: dict[str, tuple[dict[str, Any], RenderEffects, tuple[float, float]]] = {
    "clean": ({}, RenderEffects(), (0, 20)),
    "noisy": ({}, RenderEffects(noise_sigma=6.0, shot_noise=0.5), (0, 20)),
    "blurred": ({}, RenderEffects(blur_sigma_px=(1.5, 2.5), noise_sigma=2.0), (0, 20)),
    "tilted": ({}, RenderEffects(noise_sigma=2.0), (35, 55)),
    "occluded": ({"occluders": 3}, RenderEffects(noise_sigma=2.0, occlusion_patches=1,
                                                 occlusion_size_px=(40, 80)), (0, 25)),
}


def accuracy(backends: list[str], n_views: int) -> dict[str, Any]:
    out: dict[str, Any] = {}
    styles = {"filled": {"triangle_style": "filled"}, "outline": {"triangle_style": "outline"}}
    jobs: list[tuple[str, dict[str, Any], list[str]]] = []
    classical = [b for b in backends if b in ("lsd", "edlines")]
    for cond in ACCURACY_CONDITIONS:
        for style, sp in styles.items():
            jobs.append((f"{cond}/{style}", sp, classical))
        if "apriltag" in backends:
            jobs.append((f"{cond}/tags", {"triangle_style": "none", "tags": True}, ["apriltag"]))
    extractors = {b: make_extractor(b) for b in backends if b != "learned"}
    for k, (name, sp, bks) in enumerate(jobs):
        cond = name.split("/")[0]
        extra, fx, tilt = ACCURACY_CONDITIONS[cond]
        rng = np.random.default_rng(SEED_BASE + 17 * k)
        res = {b: {"endpoint_px": [], "theta_rad": [], "rho": [], "found": 0, "lines": 0,
                   "ms": []} for b in bks}
        for _ in range(n_views):
            scene = build_scene(SceneParams(**sp, **extra, effects=fx), rng)
            T = _view(rng, tilt)
            img = render(scene, CAM, T, rng)
            truth = line_truth(scene, CAM, T)
            for b in bks:
                t0 = time.perf_counter()
                det = extractors[b].detect(img, CAM)
                res[b]["ms"].append(1e3 * (time.perf_counter() - t0))
                for i in range(len(truth.lines)):
                    seg = truth.segments_px[i]
                    if not _countable(truth.in_view[i], seg, name.split("/")[1]):
                        continue
                    res[b]["lines"] += 1
                    j, _ = _on_line(det, seg, FOUND_PX)
                    if j < 0:
                        continue
                    res[b]["found"] += 1
                    a, n = _px_line(seg)
                    res[b]["endpoint_px"] += np.abs((det.segments_px[j] - a) @ n).tolist()
                    dt = wrap_angle(det.lines[j, 0] - truth.lines[i, 0])
                    dr = det.lines[j, 1] - truth.lines[i, 1]
                    if abs(dt) > math.pi / 2:
                        dt, dr = wrap_angle(dt + math.pi), -det.lines[j, 1] - truth.lines[i, 1]
                    res[b]["theta_rad"].append(abs(float(dt)))
                    res[b]["rho"].append(abs(float(dr)))
        for b in bks:
            r = res[b]
            out.setdefault(name, {})[b] = {
                "endpoint_to_true_line_px": _stats(r["endpoint_px"]),
                "theta_err_rad": _stats(r["theta_rad"]),
                "rho_err": _stats(r["rho"]),
                "found_rate": r["found"] / max(r["lines"], 1),
                "true_lines": r["lines"],
                "detect_ms_median": float(np.median(r["ms"])),
            }
        log.info("accuracy %s done", name)
    return out


MATCH_SCENARIOS: dict[str, tuple[dict[str, Any], RenderEffects]] = {
    "easy": ({}, RenderEffects(noise_sigma=2.0)),
    # re-acquisition: every frame is an independent view far from the reference (tracks reset),
    # with clutter: the regime where geometry alone is ambiguous
    "reacquire_hard": ({"distractor_lines": 12, "distractor_rects": 3, "texture_amplitude": 10.0,
                        "occluders": 1},
                       RenderEffects(noise_sigma=3.0, gain=(0.7, 1.2), gradient=0.3)),
    "distractors": ({"distractor_lines": 10, "distractor_rects": 3, "texture_amplitude": 10.0},
                    RenderEffects(noise_sigma=3.0)),
    "occlusion": ({"distractor_lines": 4, "occluders": 3},
                  RenderEffects(noise_sigma=3.0, occlusion_patches=1, occlusion_size_px=(60, 140))),
    "illumination": ({"distractor_lines": 6, "texture_amplitude": 8.0},
                     RenderEffects(gain=(0.5, 1.4), offset=(-20, 20), gradient=0.6,
                                   noise_sigma=4.0)),
}


def _walk(rng: np.random.Generator, T0: np.ndarray, n: int, step_m: float = 0.004,
          step_rad: float = 0.01) -> list[np.ndarray]:
    """A smooth random camera path starting near T0 (velocity random walk)."""
    from tdacm.se3 import exp_se3

    v = np.zeros(6)
    T = T0.copy()
    out = []
    for _ in range(n):
        v = 0.9 * v + 0.1 * np.concatenate([rng.normal(0, step_rad * 3, 3),
                                            rng.normal(0, step_m * 3, 3)])
        T = T @ exp_se3(v)
        out.append(T.copy())
    return out


def matching(backends: list[str], n_seq: int, n_frames: int) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for s_idx, (scen, (extra, fx)) in enumerate(MATCH_SCENARIOS.items()):
        for style in ("filled", "tags"):
            sp = {"triangle_style": "filled"} if style == "filled" else \
                {"triangle_style": "none", "tags": True}
            bks = [b for b in backends if (b == "apriltag") == (style == "tags")]
            counts = {b: {"reported": 0, "correct": 0, "visible": 0, "ms": []} for b in bks}
            for q in range(n_seq):
                rng = np.random.default_rng(SEED_BASE + 1000 * s_idx + 10 * q
                                            + (5 if style == "tags" else 0))
                scene = build_scene(SceneParams(**sp, **extra, effects=fx), rng)
                T_ref = _view(rng, (0, 15), (0.35, 0.5))
                ref_img = render(scene, CAM, T_ref, rng, effects=RenderEffects(noise_sigma=1.0))
                ref_truth = line_truth(scene, CAM, T_ref)
                independent = scen == "reacquire_hard"
                path = ([_view(rng, (10, 35), (0.3, 0.6)) for _ in range(n_frames)]
                        if independent else _walk(rng, T_ref, n_frames))
                for b in bks:
                    try:
                        pipe = LinePipeline(b, CAM)
                    except TdacmError as e:
                        counts[b]["error"] = str(e)
                        continue
                    det_ref = pipe.detect(ref_img)
                    keep, true_of = [], {}
                    for i in range(3):
                        j, _ = _on_line(det_ref, ref_truth.segments_px[i], FOUND_PX)
                        if j >= 0 and j not in keep:
                            true_of[len(keep)] = i
                            keep.append(j)
                    pipe.set_reference_image(ref_img, keep=keep)
                    assert pipe.reference is not None
                    id_to_true = {int(pipe.reference.ids[k]): true_of[k] for k in true_of}
                    frng = np.random.default_rng(SEED_BASE + 77 + q)
                    for T in path:
                        img = render(scene, CAM, T, frng)
                        truth = line_truth(scene, CAM, T)
                        if independent:
                            pipe.reset_tracks()
                        t0 = time.perf_counter()
                        fr = pipe.process(img)
                        counts[b]["ms"].append(1e3 * (time.perf_counter() - t0))
                        vis = {i for i in id_to_true.values()
                               if _countable(truth.in_view[i], truth.segments_px[i], style)}
                        counts[b]["visible"] += len(vis)
                        for k, lid in enumerate(fr.matched.ids):
                            counts[b]["reported"] += 1
                            i = id_to_true[int(lid)]
                            seg = fr.matched.segments_px[k]
                            a, n = _px_line(truth.segments_px[i])
                            if np.abs((seg - a) @ n).max() <= MATCH_OK_PX and i in vis:
                                counts[b]["correct"] += 1
            for b in bks:
                c = counts[b]
                key = f"{scen}/{style}"
                out.setdefault(key, {})[b] = {
                    "precision": c["correct"] / max(c["reported"], 1),
                    "recall": c["correct"] / max(c["visible"], 1),
                    "reported": c["reported"], "visible": c["visible"],
                    "ms_per_frame_median": float(np.median(c["ms"])) if c["ms"] else None,
                    **({"error": c["error"]} if "error" in c else {}),
                }
            log.info("matching %s done", scen)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--views", type=int, default=24)
    ap.add_argument("--sequences", type=int, default=3)
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--quick", action="store_true", help="4 views, 1 sequence of 10 frames")
    ap.add_argument("--backends", default=",".join(["lsd", "edlines", "apriltag", "learned"]))
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, stream=sys.stderr)
    cv2.setNumThreads(1)
    if args.quick:
        args = replace_args(args, views=4, sequences=1, frames=10)
    want = [b for b in args.backends.split(",") if b in backend_names()]
    usable = []
    skipped = {}
    for b in want:
        try:
            if b != "learned":
                make_extractor(b)
            else:
                LinePipeline(b, CAM)
            usable.append(b)
        except TdacmError as e:
            skipped[b] = str(e)
    t0 = time.perf_counter()
    result = {
        "benchmark": "vision_accuracy",
        "camera": {"width": CAM.width, "height": CAM.height, "fx": CAM.fx},
        "backends": usable,
        "skipped": skipped,
        "accuracy": accuracy(usable, args.views),
        "matching": matching(usable, args.sequences, args.frames),
    }
    result["wall_s"] = time.perf_counter() - t0
    print(json.dumps(result, indent=1))
    return 0


def replace_args(ns: argparse.Namespace, **kw: Any) -> argparse.Namespace:
    d = vars(ns).copy()
    d.update(kw)
    return argparse.Namespace(**d)



if __name__ == "__main__":
    raise SystemExit(main())
