"""Learned line matcher: speed on one CPU thread and held-out matching precision/recall.

Prints one JSON object. Timing (640x480 frames, the network sees 320x240; wall time and this
process's CPU time, with the load average): the shared LSD detection, the learned matcher per
frame (encoder + graph network + assignment; the reference is encoded once) and the classical
(theta, rho) matcher, with the ratio learned / classical.
Accuracy: precision and recall on held-out rendered sequences (seeds not used in training) for
each condition of :data:`tdacm.vision.learned.evaluate.CONDITIONS`, for the learned matcher,
the classical one-shot matcher and the classical matcher with tracking.

    .venv/bin/python benchmarks/learned_matcher.py [--sequences 12] [--frames 6] [--weights W]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np
import torch

from tdacm.camera import CameraIntrinsics
from tdacm.vision.extractor import detections_from_segments
from tdacm.vision.learned.evaluate import CONDITIONS, evaluate_condition, make_sequence
from tdacm.vision.learned.features import detect_segments
from tdacm.vision.learned.matcher import SHIPPED_WEIGHTS, LearnedLineMatcher
from tdacm.vision.matching import Reference, match_to_reference

EVAL_SEED = 20_261_214
"""Base seed of the held-out sequences (training draws from seed 0)."""


def _median_ms(fn, n: int) -> tuple[float, float]:
    """Median wall time and median CPU time of this process (ms) over ``n`` calls. On a
    machine shared with other jobs the CPU time is the better estimate of the unloaded time."""
    wall, cpu = [], []
    for _ in range(n):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return 1000.0 * float(np.median(wall)), 1000.0 * float(np.median(cpu))


def timing(matcher: LearnedLineMatcher, n_frames: int) -> dict[str, float]:
    rng = np.random.default_rng(EVAL_SEED - 1)
    seq = make_sequence(rng, CONDITIONS["hard"], n_frames)
    cam = CameraIntrinsics()
    seg_ref = detect_segments(seq.reference.image, matcher.front)
    matcher.set_reference(seq.reference.image, seg_ref)
    ref = Reference.from_detections(
        detections_from_segments(seg_ref, np.ones(len(seg_ref)), cam, "lsd")
    )
    frames = [(v.image, detect_segments(v.image, matcher.front)) for v in seq.frames]
    dets = [detections_from_segments(s, np.ones(len(s)), cam, "lsd") for _, s in frames]
    k = [0]

    def nxt() -> int:
        k[0] = (k[0] + 1) % len(frames)
        return k[0]

    for img, seg in frames:  # warm-up
        matcher.match(img, seg)
    t_det, c_det = _median_ms(lambda: detect_segments(frames[nxt()][0], matcher.front), 3 * n_frames)
    t_learn, c_learn = _median_ms(lambda: matcher.match(*frames[nxt()]), 3 * n_frames)
    t_class, c_class = _median_ms(lambda: match_to_reference(ref, dets[nxt()]), 3 * n_frames)
    n_lines = float(np.mean([len(s) for _, s in frames]))
    return {
        "wall_detect_lsd_ms": round(t_det, 2),
        "wall_match_learned_ms": round(t_learn, 2),
        "wall_match_classical_ms": round(t_class, 3),
        "cpu_detect_lsd_ms": round(c_det, 2),
        "cpu_match_learned_ms": round(c_learn, 2),
        "cpu_match_classical_ms": round(c_class, 3),
        "cpu_learned_total_ms": round(c_det + c_learn, 2),
        "cpu_learned_fps": round(1000.0 / max(c_det + c_learn, 1e-6), 1),
        "wall_learned_fps": round(1000.0 / max(t_det + t_learn, 1e-6), 1),
        "ratio_learned_to_classical_match_cpu": round(c_learn / max(c_class, 1e-6), 1),
        "lines_per_frame": round(n_lines, 1),
        "reference_lines": len(seg_ref),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "cpu_count": os.cpu_count() or 0,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", default=None, help=f"default: {SHIPPED_WEIGHTS}")
    ap.add_argument("--sequences", type=int, default=12)
    ap.add_argument("--frames", type=int, default=6)
    ap.add_argument("--conditions", nargs="*", default=list(CONDITIONS))
    ap.add_argument("--timing-only", action="store_true")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    matcher = LearnedLineMatcher(args.weights)
    out: dict[str, object] = {
        "benchmark": "learned_matcher",
        "threads": torch.get_num_threads(),
        "input": "640x480 grey (network image 320x240)",
        "weights": str(args.weights or SHIPPED_WEIGHTS),
        "timing": timing(matcher, args.frames),
        "sequences_per_condition": args.sequences,
        "frames_per_sequence": args.frames,
        "matching": {},
    }
    for i, name in enumerate([] if args.timing_only else args.conditions):
        res = evaluate_condition(
            matcher, CONDITIONS[name], EVAL_SEED + i, args.sequences, args.frames
        )
        out["matching"][name] = res  # type: ignore[index]
        print(f"{name}: " + ", ".join(
            f"{m} P={r['all']['precision']:.3f} R={r['all']['recall']:.3f}"
            for m, r in res.items()), file=sys.stderr)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
