"""Milliseconds per 640x480 frame for each line backend on one core, detection and matching apart.

Prints one JSON object. One core: ``cv2.setNumThreads(1)`` and ``torch.set_num_threads(1)``.
Frames are rendered views of the paper's triangle on a textured wall with distractor lines and
noise, on a smooth camera path (so tracking sees realistic motion). The baseline, measured in the
same run, is OpenCV's LSD with its default settings on the same frames (``baseline_ms``); every
backend also reports ``ratio_to_baseline`` (detection + matching over the baseline).

    .venv/bin/python benchmarks/vision_fps.py [--frames 60] [--repeats 3] [--cpu-time]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from typing import Any

import cv2
import numpy as np

from tdacm.camera import CameraIntrinsics
from tdacm.errors import TdacmError
from tdacm.render import look_at, render
from tdacm.scene import RenderEffects, SceneParams, build_scene
from tdacm.se3 import exp_se3
from tdacm.vision import backend_names
from tdacm.vision.pipeline import LinePipeline

CAM = CameraIntrinsics()
SEED = 123


def frames(n: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """n frames of a cluttered scene (filled triangle) and n of the AprilTag scene."""
    rng = np.random.default_rng(SEED)
    fx = RenderEffects(noise_sigma=3.0)
    scene = build_scene(SceneParams(distractor_lines=8, distractor_rects=2,
                                    texture_amplitude=8.0, effects=fx), rng)
    tags = build_scene(SceneParams(triangle_style="none", tags=True, effects=fx), rng)
    T0 = look_at([0.02, -0.42, 1.01], [0.0, 0.0, 1.0])
    out, out_tags = [], []
    v = np.zeros(6)
    T = T0.copy()
    for _ in range(n):
        v = 0.9 * v + 0.1 * np.concatenate([rng.normal(0, 0.01, 3), rng.normal(0, 0.004, 3)])
        T = T @ exp_se3(v)
        out.append(render(scene, CAM, T, rng))
        out_tags.append(render(tags, CAM, T, rng))
    return out, out_tags


CPU = {"on": False}
"""When on, time with the thread's CPU clock (``time.thread_time``) instead of the wall clock."""


def _clock() -> float:
    return time.thread_time() if CPU["on"] else time.perf_counter()


def _time(fn: Any, items: list[Any], repeats: int) -> list[float]:
    """Per-item ms over ``repeats`` passes (the best pass per item: least disturbed)."""
    best = np.full(len(items), np.inf)
    for _ in range(repeats):
        for i, it in enumerate(items):
            t0 = _clock()
            fn(it)
            best[i] = min(best[i], 1e3 * (_clock() - t0))
    return best.tolist()


def _summary(ms: list[float]) -> dict[str, float]:
    a = np.asarray(ms)
    return {"median": float(np.median(a)), "p90": float(np.quantile(a, 0.9)),
            "mean": float(a.mean())}


def bench_backend(name: str, imgs: list[np.ndarray], ref_img: np.ndarray,
                  repeats: int) -> dict[str, Any]:
    pipe = LinePipeline(name, CAM)
    pipe.set_reference_image(ref_img)
    dets = [pipe.detect(im) for im in imgs]  # warm-up and the inputs of the matching timing
    det_ms = _time(pipe.detect, imgs, repeats)
    match_ms = []
    for _ in range(repeats):  # matching has state (tracks): replay the sequence each pass
        pipe.reset_tracks()
        pass_ms = []
        for im, d in zip(imgs, dets, strict=True):
            t0 = _clock()
            pipe.associate(im, d)
            pass_ms.append(1e3 * (_clock() - t0))
        match_ms = pass_ms if not match_ms else np.minimum(match_ms, pass_ms).tolist()
    det_s, match_s = _summary(det_ms), _summary(match_ms)
    total = det_s["median"] + match_s["median"]
    return {
        "detect_ms": det_s,
        "match_ms": match_s,
        "total_ms_median": total,
        "fps_median": 1e3 / total,
        "lines_per_frame": float(np.mean([len(d) for d in dets])),
        "reference_lines": len(pipe.reference or ()),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--backends", default="lsd,edlines,apriltag,learned")
    ap.add_argument("--cpu-time", action="store_true",
                    help="time with the thread CPU clock: robust to a machine shared with other "
                         "processes (wall time is then inflated by waiting for a core)")
    args = ap.parse_args(argv)
    CPU["on"] = args.cpu_time
    cv2.setNumThreads(1)
    try:
        import torch

        torch.set_num_threads(1)
        torch_version = torch.__version__
    except ImportError:
        torch_version = None
    imgs, tag_imgs = frames(args.frames)
    lsd = cv2.createLineSegmentDetector()
    base_ms = _summary(_time(lsd.detect, imgs, args.repeats))
    result: dict[str, Any] = {
        "benchmark": "vision_fps",
        "image": {"width": CAM.width, "height": CAM.height, "frames": args.frames},
        "threads": {"cv2": cv2.getNumThreads(), "torch": 1 if torch_version else None},
        "clock": "thread CPU time" if args.cpu_time else "wall (perf_counter)",
        "machine": {"cpu_count": os.cpu_count(), "python": platform.python_version(),
                    "opencv": cv2.__version__, "torch": torch_version,
                    "load_avg_1m": os.getloadavg()[0]},
        "baseline": "cv2.createLineSegmentDetector() defaults, detect only",
        "baseline_ms": base_ms,
        "backends": {},
        "skipped": {},
    }
    for name in args.backends.split(","):
        if name not in backend_names():
            result["skipped"][name] = "unknown backend"
            continue
        try:
            im = tag_imgs if name == "apriltag" else imgs
            r = bench_backend(name, im, im[0], args.repeats)
        except TdacmError as e:
            result["skipped"][name] = str(e)
            continue
        r["ratio_to_baseline"] = r["total_ms_median"] / base_ms["median"]
        if name == "learned":
            r["input"] = "640x480 gray; the network's own input size is set by its FrontEndParams"
        result["backends"][name] = r
        print(f"{name}: {r['total_ms_median']:.2f} ms", file=sys.stderr)
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
