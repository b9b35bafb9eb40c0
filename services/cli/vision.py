"""``tdacm vision``: detect lines in an image (JSON, one line per line feature), train the matcher.

    tdacm vision detect IMAGE [--backend lsd|edlines|apriltag|learned] [--reference REF_IMAGE]
                              [--camera CALIB.yaml|.json] [--hfov-deg 60] [--weights FILE]
    tdacm vision train --out FILE.pt [...]      (services.cli.vision_train, see its --help)

``detect`` prints one JSON object per detected line: ``theta`` (rad) and ``rho`` (normalised,
x sin(theta) + y cos(theta) = rho), ``endpoints_px`` ``[[u1, v1], [u2, v2]]``, ``score`` and
``reference_id`` (the id of the matched reference line, or null). Without ``--reference`` no line
is matched. Exit status 0 on success, 2 on a bad argument or unreadable file.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from pathlib import Path

import cv2
import numpy as np

from tdacm.camera import CameraIntrinsics, from_json, from_yaml
from tdacm.errors import TdacmError

log = logging.getLogger("tdacm.vision.cli")


def _read_image(path: Path) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise FileNotFoundError(f"cannot read image {path}")
    if img.dtype != np.uint8:
        img = cv2.convertScaleAbs(img, alpha=255.0 / max(float(img.max()), 1.0))
    return img


def _camera(args: argparse.Namespace, width: int, height: int) -> CameraIntrinsics:
    if args.camera is None:
        return CameraIntrinsics.from_fov(math.radians(args.hfov_deg), width, height)
    text = Path(args.camera).read_text()
    cam = from_json(text) if args.camera.endswith(".json") else from_yaml(text)
    if (cam.width, cam.height) != (width, height):
        raise TdacmError(f"calibration is {cam.width}x{cam.height} but the image is "
                         f"{width}x{height}")
    return cam


def detect(args: argparse.Namespace) -> int:
    from tdacm.vision.pipeline import LinePipeline

    image = _read_image(Path(args.image))
    h, w = image.shape[:2]
    cam = _camera(args, w, h)
    params = {"weights": args.weights} if args.weights and args.backend == "learned" else {}
    pipe = LinePipeline(args.backend, cam, **params)
    det = pipe.detect(image)
    ref_id = [None] * len(det)
    scores = det.scores.tolist()
    lines = det.lines
    if args.reference:
        ref_img = _read_image(Path(args.reference))
        if ref_img.shape[:2] != (h, w):
            raise TdacmError(f"reference is {ref_img.shape[1]}x{ref_img.shape[0]} but the image "
                             f"is {w}x{h}")
        pipe.set_reference_image(ref_img)
        m = pipe.associate(image, det)
        lines = lines.copy()
        for k, j in enumerate(m.det_index):
            ref_id[j] = int(m.ids[k])
            scores[j] = float(m.scores[k])
            lines[j] = m.lines[k]
    out = sys.stdout
    for j in range(len(det)):
        rec = {
            "theta": float(lines[j, 0]),
            "rho": float(lines[j, 1]),
            "endpoints_px": det.segments_px[j].round(4).tolist(),
            "score": round(float(scores[j]), 6),
            "reference_id": ref_id[j],
        }
        out.write(json.dumps(rec) + "\n")
    return 0


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="tdacm vision", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("detect", help="detect (and match) lines in one image, JSON lines out")
    d.add_argument("image")
    d.add_argument("--backend", default="lsd", choices=["lsd", "edlines", "apriltag", "learned"])
    d.add_argument("--reference", default=None, help="reference image: match lines to its lines")
    d.add_argument("--camera", default=None,
                   help="calibration file (OpenCV/ROS YAML, or OpenCV JSON); default: --hfov-deg")
    d.add_argument("--hfov-deg", type=float, default=60.0,
                   help="horizontal field of view without a calibration file (default 60)")
    d.add_argument("--weights", default=None, help="learned backend: weights file")
    sub.add_parser("train", help="train the learned matcher (see: tdacm vision train --help)",
                   add_help=False)
    return ap


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["train"]:
        from services.cli.vision_train import main as train_main

        return int(train_main(argv[1:]) or 0)
    args = _parser().parse_args(argv)
    try:
        return detect(args)
    except (OSError, TdacmError) as e:
        print(f"tdacm vision: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
