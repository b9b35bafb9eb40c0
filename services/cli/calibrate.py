"""``tdacm calibrate``: make the calibration files the services load (docs/calibration.md).

    tdacm calibrate camera IMAGE... --board charuco --squares 7x5 --square-m 0.03 \\
        --marker-m 0.022 --dict DICT_5X5_100 [--model pinhole|fisheye] --out camera.yaml
    tdacm calibrate camera IMAGE... --board checker --squares 9x6 --square-m 0.025 --out ...
    tdacm calibrate camera --from-bus --frames 20 [--min-shift-px 40] [--connect EP] --out ...
    tdacm calibrate hand-eye --images DIR --poses poses.json --camera camera.yaml \\
        --board charuco ... [--method park|tsai|daniilidis] --out T_tip_camera.yaml [--json]
    tdacm calibrate hand-eye --log RUN.mcap [--frame tip] --camera camera.yaml ... --out ...
    tdacm calibrate ft --samples samples.json --out ft.yaml [--json]
    tdacm calibrate ft --log RUN.mcap [--frame tip] [--tip-ft-quat X Y Z W] --out ft.yaml
    tdacm calibrate ft --from-bus [--orientations 6] [--hold-s 1] [--connect EP] --out ft.yaml
    tdacm calibrate tendons [--config TENDONS.yaml] [--setting K=V] --out tendons.yaml [--json]

``camera`` finds the board in each image (images without it are skipped and named), solves the
intrinsics with OpenCV (``--model pinhole``: ``cv2.calibrateCamera``; ``fisheye``:
``cv2.fisheye.calibrate``) and writes OpenCV ``FileStorage`` YAML (``distortion_model`` names the
model), the format ``tdacm vision detect --camera`` and the vision service read. ``--json``
prints one object: ``fx, fy, cx, cy`` (px), ``dist`` (k1 k2 p1 p2 k3, or fisheye k1..k4),
``rms_px``, ``n_images`` (views used), ``n_corners``, ``width``, ``height``, plus ``model``,
``view_rms_px``, ``std_px`` (of fx fy cx cy; null for a fisheye) and ``skipped``. ``--from-bus``
takes the views from ``camera/image`` instead, keeping a frame only when its board corners moved
by ``--min-shift-px`` (RMS) from every kept view, until ``--frames`` are kept.

``hand-eye`` reads ``poses.json``, a list of ``{"image": "name.png", "T_world_tip": 4x4}`` (mocap,
the arm held still, any frame fixed across images; the board fixed in it), finds the board in
each image under ``--images`` and writes ``T_tip_camera.yaml`` (``T_tip_cam: {xyz, quat_xyzw}``,
the layout of ``SimParams.T_tip_cam``). ``--json`` keys: ``T_tip_camera`` (4x4),
``rotation_residual_deg``, ``translation_residual_m``, ``n_views``, ``method``, plus ``rms_px``,
``T_world_board`` and ``skipped``. ``--log`` takes instead the ``camera/image`` frames of a
recording taken while the ``mocap/pose`` tip was still (within 0.2 deg and 0.5 mm for 0.1 s
either side), one per hold (``--min-shift-px``).

``ft`` reads ``samples.json``, a list of ``{"R_world_ft": 3x3, "wrench": [tx, ty, tz, fx, fy,
fz]}`` taken at rest in several orientations (or, with ``--log``, finds the spells at rest in a
recording's ``force/wrench``, frame ``ft``, and ``mocap/pose`` of ``--frame``, whose rotation
times ``--tip-ft-quat``, the force service's ``T_tip_ft``, is the sensor's), and writes
``ft.yaml`` (the force service's ``calibration_file``). ``--from-bus`` guides the operator
through ``--orientations`` holds live (progress on stderr) and keeps a hold only when its gravity
direction is ``--min-angle-deg`` from the kept ones. ``--json`` keys: ``bias`` (6,
[angular; linear]), ``mass_kg``, ``com_m`` (sensor frame), ``residual_N``, ``n_samples``, plus
``residual_Nm`` and ``condition``.

``tendons`` winds each tendon on the drives until its tension passes the slack-to-taut knee,
sets the pretension, checks the arm straight from mocap and writes ``tendons.yaml`` (the tendons
service's ``calibration_file``); services/cli/calibrate_tendons.py documents it and its keys.

Exit status 0 on success; 2 on a bad argument, an unreadable file, or data that cannot support a
solution (too few views, no board in view, orientations that do not span gravity). On exit 2
nothing is written.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from schemas import codec
from services.cli import calibrate_tendons
from services.cli.bustools import add_bus_args
from services.cli.calibrate_camera import bus_views
from services.cli.calibrate_ft import bus_samples, log_samples, read_samples
from tdacm import camera as camfmt
from tdacm.calibration import camera as cc
from tdacm.calibration import ft as ftc
from tdacm.calibration import handeye as hec
from tdacm.errors import CalibrationError, TdacmError

log = logging.getLogger("tdacm.calibrate")

MODELS = {"pinhole": "plumb_bob", "fisheye": "fisheye"}
"""--model -> the distortion model of tdacm.camera / tdacm.distortion."""
RMS_WARN_PX = 1.0
"""px: a camera calibration with a larger RMS reprojection error is written, with a warning."""
RESIDUAL_WARN_N = 0.5
"""N: an F/T fit with a larger RMS force residual is written, with a warning."""


def _squares(text: str) -> tuple[int, int]:
    try:
        c, r = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected COLSxROWS such as 7x5, got {text!r}") from None
    return c, r


def _write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file, so a failure leaves no half file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.chmod(tmp, 0o644)   # mkstemp's 0600 would hide it from a service run as another user
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


# ---------------------------------------------------------------------------- camera


def _spec(args: argparse.Namespace) -> cc.BoardSpec:
    return cc.BoardSpec(args.board, args.squares, args.square_m, args.marker_m, args.dict,
                        args.legacy)


def camera(args: argparse.Namespace) -> dict[str, Any]:
    detector = cc.BoardDetector(_spec(args))
    views: list[cc.BoardView] = []
    used: list[str] = []
    skipped: list[dict[str, str]] = []
    size: tuple[int, int] | None = None
    if args.from_bus:
        if args.images:
            raise CalibrationError("give IMAGE files or --from-bus, not both")
        views, size = bus_views(args, detector)
        used = [f"bus{i:02d}" for i in range(len(views))]
    elif not args.images:
        raise CalibrationError("expected IMAGE files or --from-bus")
    for name in args.images:
        img = cv2.imread(name, cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise OSError(f"cannot read image {name}")
        wh = (img.shape[1], img.shape[0])
        if size is None:
            size = wh
        elif wh != size:
            raise CalibrationError(f"{name} is {wh[0]}x{wh[1]} but the first image is "
                                   f"{size[0]}x{size[1]}; calibrate one camera mode at a time")
        try:
            views.append(detector.detect(img))
            used.append(name)
        except CalibrationError as e:
            skipped.append({"image": name, "reason": str(e)})
            log.warning("%s: %s", name, e)
    assert size is not None  # at least one image was read
    if len(views) < cc.MIN_VIEWS:
        reasons = "; ".join(f"{s['image']}: {s['reason']}" for s in skipped[:5])
        raise CalibrationError(f"camera calibration: the board was found in {len(views)} of "
                               f"{len(args.images) or len(views)} images, expected at least "
                               f"{cc.MIN_VIEWS}"
                               + (f" ({reasons})" if reasons else ""))
    fit = cc.calibrate_intrinsics(views, *size, fix_k3=args.fix_k3, model=MODELS[args.model])
    cam = fit.camera
    out = {
        "fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy, "dist": list(cam.dist),
        "rms_px": fit.rms_px, "n_images": len(views), "n_corners": fit.n_corners,
        "width": cam.width, "height": cam.height, "model": args.model,
        "view_rms_px": dict(zip(used, fit.view_rms_px.round(4).tolist(), strict=True)),
        # the fisheye solver gives no covariance: null, not NaN (which is not JSON)
        "std_px": [None if np.isnan(v) else float(v) for v in fit.std_K],
        "skipped": skipped, "out": str(args.out),
    }
    if fit.rms_px > RMS_WARN_PX:
        log.warning("RMS reprojection error %.2f px > %.1f px: check the board dimensions, "
                    "blurred images, or a board that is not flat", fit.rms_px, RMS_WARN_PX)
    _write_atomic(Path(args.out), camfmt.to_opencv_yaml(cam, args.camera_name))
    return out


def _human_camera(r: dict[str, Any]) -> str:
    lines = [f"camera ({r['model']}) {r['width']}x{r['height']} from {r['n_images']} views, "
             f"{r['n_corners']} corners: RMS {r['rms_px']:.3f} px",
             f"  fx {r['fx']:.2f}  fy {r['fy']:.2f}  cx {r['cx']:.2f}  cy {r['cy']:.2f} px "
             f"(std {', '.join('-' if s is None else f'{s:.2f}' for s in r['std_px'])})",
             f"  dist {', '.join(f'{d:.5f}' for d in r['dist'])}"]
    lines += [f"  skipped {s['image']}: {s['reason']}" for s in r["skipped"]]
    lines.append(f"wrote {r['out']}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------- hand-eye


def _read_poses(path: Path) -> list[tuple[str, np.ndarray]]:
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise CalibrationError(f"{path}: not JSON ({e})") from None
    if not isinstance(data, list):
        raise CalibrationError(f"{path}: expected a list of poses, got {type(data).__name__}")
    out = []
    for i, p in enumerate(data):
        if not isinstance(p, dict) or "image" not in p or "T_world_tip" not in p:
            raise CalibrationError(f"{path}: entry {i}: expected keys image and T_world_tip")
        try:
            T = np.asarray(p["T_world_tip"], dtype=np.float64)
        except (TypeError, ValueError):
            T = np.full(0, np.nan)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise CalibrationError(f"{path}: entry {i}: expected a finite 4x4 T_world_tip, got "
                                   f"shape {T.shape}")
        out.append((str(p["image"]), T))
    return out


def _log_images_and_poses(args: argparse.Namespace) -> list[tuple[str, np.ndarray, Any]]:
    """(name, T_world_tip, grey image) of the log's images taken while the tip was still."""
    from services.runtime.logfile import LogFile
    from tdacm.quat import quat_to_R

    lf = LogFile(args.log)
    t_img: list[float] = []
    data: list[bytes] = []
    tp: list[float] = []
    T: list[np.ndarray] = []
    frames: set[str] = set()
    for m in lf.messages([args.image_topic, args.pose_topic]):
        msg = lf.decode(m)
        if m.topic == args.image_topic:
            t_img.append(m.log_time * 1e-9)
            data.append(bytes(msg.data))
            continue
        for tf in msg.transforms:
            frames.add(tf.child_frame_id)
            if tf.child_frame_id == args.frame:
                p, q = codec.decode_transform(tf, finite=False)  # as logged: the solve judges
                g = np.eye(4)
                g[:3, :3], g[:3, 3] = quat_to_R(q), p
                tp.append(m.log_time * 1e-9)
                T.append(g)
    if not t_img or not tp:
        raise CalibrationError(f"{args.log}: expected {args.image_topic} and {args.pose_topic} "
                               f"with frame {args.frame!r}, got {len(t_img)} images and "
                               f"{len(tp)} poses (frames seen: {sorted(frames)})")
    pairs = hec.pair_still(t_img, tp, np.stack(T))
    log.info("%s: %d of %d images taken with the tip still", args.log, len(pairs), len(t_img))
    out = []
    for k, T_k in pairs:
        img = cv2.imdecode(np.frombuffer(data[k], np.uint8), cv2.IMREAD_GRAYSCALE)
        if img is not None:
            out.append((f"{args.image_topic}@{t_img[k]:.3f}s", T_k, img))
    return out


def _file_images_and_poses(args: argparse.Namespace) -> list[tuple[str, np.ndarray, Any]]:
    out = []
    for name, T in _read_poses(Path(args.poses)):
        path = Path(args.images) / name
        img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise OSError(f"cannot read image {path}")
        out.append((name, T, img))
    return out


def hand_eye(args: argparse.Namespace) -> dict[str, Any]:
    if args.log is None and (args.images is None or args.poses is None):
        raise CalibrationError("expected --images DIR and --poses FILE, or --log RUN.mcap")
    cam = camfmt.from_yaml(Path(args.camera).read_text())
    detector = cc.BoardDetector(_spec(args))
    selector = cc.ViewSelector(args.min_shift_px if args.log else 0.0)
    views, T_w_tip, skipped = [], [], []
    inputs = _log_images_and_poses(args) if args.log else _file_images_and_poses(args)
    for name, T, img in inputs:
        if (img.shape[1], img.shape[0]) != cam.size:
            raise CalibrationError(f"{name} is {img.shape[1]}x{img.shape[0]} but {args.camera} "
                                   f"is {cam.width}x{cam.height}")
        try:
            view = detector.detect(img)
        except CalibrationError as e:
            skipped.append({"image": name, "reason": str(e)})
            log.warning("%s: %s", name, e)
            continue
        if selector.offer(view):   # from a log: one view per hold, not every frame of it
            views.append(view)
            T_w_tip.append(T)
    if len(views) < hec.MIN_VIEWS:
        raise CalibrationError(f"hand-eye: the board was found in {len(views)} images, "
                               f"expected at least {hec.MIN_VIEWS}")
    fit = hec.solve_hand_eye(cam, np.stack(T_w_tip), views, args.method)
    out = {
        "T_tip_camera": fit.T_tip_cam.tolist(),
        "rotation_residual_deg": fit.rotation_residual_deg,
        "translation_residual_m": fit.translation_residual_m,
        "n_views": fit.n_views, "method": fit.method, "rms_px": fit.rms_px,
        "T_world_board": fit.T_w_board.tolist(), "skipped": skipped, "out": str(args.out),
    }
    _write_atomic(Path(args.out), hec.to_yaml(fit.T_tip_cam))
    return out


def _human_hand_eye(r: dict[str, Any]) -> str:
    T = np.asarray(r["T_tip_camera"])
    lines = [f"hand-eye ({r['method']}, refined) from {r['n_views']} views: residual "
             f"{r['rotation_residual_deg']:.3f} deg, {1e3 * r['translation_residual_m']:.2f} mm,"
             f" reprojection {r['rms_px']:.3f} px",
             "  T_tip_camera:"] + [f"    {' '.join(f'{v:+.5f}' for v in row)}" for row in T]
    lines += [f"  skipped {s['image']}: {s['reason']}" for s in r["skipped"]]
    lines.append(f"wrote {r['out']}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------- F/T


def ft(args: argparse.Namespace) -> dict[str, Any]:
    if args.samples:
        R, W = read_samples(Path(args.samples))
    elif args.log:
        R, W = log_samples(args)
    else:
        R, W = bus_samples(args)
    fit = ftc.solve_ft(R, W)
    cal = fit.calibration
    out = {
        "bias": cal.bias.tolist(), "mass_kg": cal.mass_kg, "com_m": cal.com_m.tolist(),
        "residual_N": fit.residual_N, "n_samples": fit.n_samples,
        "residual_Nm": fit.residual_Nm, "condition": fit.condition, "out": str(args.out),
    }
    if args.log or args.from_bus:
        out["source"] = str(args.log) if args.log else "bus"
    if fit.residual_N > RESIDUAL_WARN_N:
        log.warning("RMS force residual %.3f N > %.1f N: the arm was not at rest, a cable pulls "
                    "on the tool, or R_world_ft is in another convention", fit.residual_N,
                    RESIDUAL_WARN_N)
    _write_atomic(Path(args.out), ftc.to_yaml(cal))
    return out


def _human_ft(r: dict[str, Any]) -> str:
    b = r["bias"]
    return "\n".join([
        f"F/T from {r['n_samples']} samples (condition {r['condition']:.3g}): "
        f"residual {r['residual_N']:.4f} N, {r['residual_Nm']:.5f} N m",
        f"  bias torque {', '.join(f'{v:.5f}' for v in b[:3])} N m, "
        f"force {', '.join(f'{v:.4f}' for v in b[3:])} N",
        f"  tool mass {r['mass_kg']:.4f} kg, centre of mass "
        f"{', '.join(f'{1e3 * v:.2f}' for v in r['com_m'])} mm (sensor frame)",
        f"wrote {r['out']}"])


# ---------------------------------------------------------------------------- main


def _board_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--board", choices=["charuco", "checker"], default="charuco")
    p.add_argument("--squares", type=_squares, default=(7, 5),
                   help="COLSxROWS squares (not inner corners), default 7x5")
    p.add_argument("--square-m", type=float, default=0.03, help="square side (m)")
    p.add_argument("--marker-m", type=float, default=0.022, help="ChArUco marker side (m)")
    p.add_argument("--dict", default="DICT_5X5_100", help="ArUco dictionary (ChArUco)")
    p.add_argument("--legacy", action="store_true",
                   help="pre-OpenCV-4.6 ChArUco layout (even row counts; calib.io boards)")


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="tdacm calibrate", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="what", required=True)
    c = sub.add_parser("camera", help="camera intrinsics from board images")
    c.add_argument("images", nargs="*", metavar="IMAGE")
    _board_args(c)
    c.add_argument("--model", choices=sorted(MODELS), default="pinhole",
                   help="pinhole (OpenCV plumb_bob k1 k2 p1 p2 k3) or fisheye (k1..k4)")
    c.add_argument("--camera-name", default="camera")
    c.add_argument("--fix-k3", action="store_true",
                   help="hold k3 at 0 (few views or a mild lens: a free k3 over-fits)")
    c.add_argument("--from-bus", action="store_true", help="views from camera/image, live")
    c.add_argument("--frames", type=int, default=20, help="--from-bus: distinct views to keep")
    c.add_argument("--min-shift-px", type=float, default=cc.MIN_SHIFT_PX,
                   help="--from-bus: RMS corner motion that makes a view distinct (px)")
    c.add_argument("--timeout-s", type=float, default=300.0, help="--from-bus: give up after")
    c.add_argument("--image-topic", default="camera/image")
    add_bus_args(c, "observer")
    c.add_argument("--out", required=True, help="camera.yaml to write (OpenCV YAML)")
    c.add_argument("--json", action="store_true", help="print one JSON object")
    h = sub.add_parser("hand-eye", help="camera pose in the tip frame from mocap + board views")
    h.add_argument("--images", help="folder of the images named in --poses")
    h.add_argument("--poses", help="poses.json ([{image, T_world_tip}])")
    h.add_argument("--log", help="an MCAP recording instead: camera/image + mocap/pose, "
                   "images taken with the tip still")
    h.add_argument("--frame", default="tip", help="--log: mocap/pose child frame of the tip")
    h.add_argument("--image-topic", default="camera/image")
    h.add_argument("--pose-topic", default="mocap/pose")
    h.add_argument("--min-shift-px", type=float, default=cc.MIN_SHIFT_PX,
                   help="--log: RMS corner motion that makes a view distinct (px)")
    h.add_argument("--camera", required=True, help="camera.yaml (tdacm calibrate camera)")
    _board_args(h)
    h.add_argument("--method", choices=sorted(hec.METHODS), default="park",
                   help="closed form that starts the least-squares refinement")
    h.add_argument("--out", required=True, help="T_tip_camera.yaml to write")
    h.add_argument("--json", action="store_true", help="print one JSON object")
    f = sub.add_parser("ft", help="F/T sensor bias and tool load from samples at rest")
    src = f.add_mutually_exclusive_group(required=True)
    src.add_argument("--samples", help="samples.json (R_world_ft, wrench)")
    src.add_argument("--log", help="an MCAP recording: spells at rest become the samples")
    src.add_argument("--from-bus", action="store_true",
                     help="guided live capture from force/wrench and mocap/pose")
    f.add_argument("--orientations", type=int, default=6, help="--from-bus: holds to take")
    f.add_argument("--hold-s", type=float, default=1.0, help="--from-bus: hold each (s)")
    f.add_argument("--min-angle-deg", type=float, default=20.0,
                   help="--from-bus: least angle between the tool directions of two holds")
    f.add_argument("--timeout-s", type=float, default=300.0, help="--from-bus: give up after")
    f.add_argument("--frame", default="tip", help="--log: mocap/pose child frame of the tip")
    f.add_argument("--tip-ft-quat", type=float, nargs=4, default=(0.5, 0.5, 0.5, 0.5),
                   metavar=("X", "Y", "Z", "W"),
                   help="--log: rotation of T_tip_ft (the force service's default)")
    f.add_argument("--min-rest-s", type=float, default=ftc.REST_MIN_S,
                   help="--log: shortest spell at rest that makes a sample (s)")
    f.add_argument("--wrench-topic", default="force/wrench")
    f.add_argument("--pose-topic", default="mocap/pose")
    f.add_argument("--out", required=True, help="ft.yaml to write")
    f.add_argument("--json", action="store_true", help="print one JSON object")
    add_bus_args(f, "observer")
    calibrate_tendons.add_parser(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(sys.argv[1:] if argv is None else argv)
    if not logging.getLogger().handlers:
        logging.basicConfig(level=logging.INFO, format="tdacm calibrate: %(message)s")
    run, human = {"camera": (camera, _human_camera), "hand-eye": (hand_eye, _human_hand_eye),
                  "ft": (ft, _human_ft),
                  "tendons": (calibrate_tendons.tendons, calibrate_tendons.human)}[args.what]
    try:
        result = run(args)
    except (OSError, TdacmError) as e:
        print(f"tdacm calibrate {args.what}: {e}", file=sys.stderr)
        return 2
    print(json.dumps(result) if args.json else human(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
