"""`tdacm calibrate camera --model fisheye` on ChArUco views that tdacm.render draws through a
known fisheye (OpenCV's equidistant model, tdacm.distortion), and the camera.yaml it writes
read and used by `tdacm vision detect --camera` and the vision service."""

from __future__ import annotations

import json
import time

import cv2
import numpy as np
import pytest
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

from schemas import vision_pb2
from services.cli import vision as vision_cli
from services.cli.calibrate import main
from tdacm.calibration import camera as cc
from tdacm.calibration import handeye as he
from tdacm.camera import CameraIntrinsics, from_yaml, normalize, project_points, to_opencv_yaml
from tdacm.errors import CalibrationError, NumericalError
from tdacm.lines import feature_error
from tdacm.render import line_truth, look_at, render
from tdacm.scene import SceneParams, build_scene
from tdacm.se3 import log_so3
from tdacm.vision.pipeline import LinePipeline
from tests.support.calib_synth import T_W_BOARD, render_views, view_poses

F_REL_TOL = 0.005
"""The issue's bar: focal lengths within 0.5 %."""
C_TOL_PX = 5.0
"""The issue's bar: principal point within 5 px."""
RMS_MAX_PX = 0.5
"""The issue's bar: reprojection RMS at most 0.5 px."""
FIELD_TOL_PX = 0.5
"""px: the fitted and the true lens project every ray of the field the corners covered within
this (the k1..k4 trade off against each other, so they are not compared one by one)."""
LINE_TOL = 1e-2
"""(theta rad, rho normalised): lines from the fisheye calibration against the truth. About
3 px at f = 286 px: the extractor fits each edge in pixels, where a fisheye bends it, so a
line is off by a part of the edge's sagitta (docs/calibration.md)."""
POSE_TOL_M = 1e-3
POSE_TOL_DEG = 0.2
"""Board poses from the true fisheye against the rendered ones (the hand-eye bars)."""
PINHOLE_ERR_MIN = 2.5e-2
"""The same images read through a pinhole file of the same K: at least one line this far off
(the fisheye file is what made the lines right)."""

CAM = CameraIntrinsics(286.4, 285.1, 322.6, 241.3, 640, 480, (0.041, -0.013, 0.0032, -0.0005), "fisheye")
"""A fisheye of about 150 deg diagonal (rays up to 76 deg off the axis at the image corners)."""
CHARUCO = cc.BoardSpec("charuco", (7, 5), 0.03, 0.022, "DICT_5X5_100")
N_VIEWS = 14
# views of the triangle scene, the wall 0.6 m away, off the axis where the lens bends most
T_SCENE = [
    look_at([0.0, -0.6, 1.0], [0.0, 0.0, 1.0]),
    look_at([0.15, -0.6, 1.1], [0.25, 0.0, 0.85]),
    look_at([-0.2, -0.5, 1.0], [-0.2, 0.0, 0.8], [0.1, 0.0, 1.0]),
]


@pytest.fixture(scope="module")
def fisheye_views() -> tuple[list[np.ndarray], list[np.ndarray]]:
    rng = np.random.default_rng(3)
    # close (0.14-0.24 m) and aimed up to 0.2 m off the board: the board reaches the image's
    # rim, where the fisheye departs most from a pinhole
    poses = view_poses(
        CHARUCO, N_VIEWS, rng, distance_m=(0.14, 0.24), tilt_deg=(10.0, 45.0), aim_m=(0.2, 0.15)
    )
    return poses, render_views(CHARUCO, CAM, poses, rng)


def _check_bars(cam: CameraIntrinsics, rms: float) -> None:
    assert cam.model == "fisheye" and len(cam.dist) == 4
    assert abs(cam.fx / CAM.fx - 1.0) < F_REL_TOL and abs(cam.fy / CAM.fy - 1.0) < F_REL_TOL
    assert abs(cam.cx - CAM.cx) < C_TOL_PX and abs(cam.cy - CAM.cy) < C_TOL_PX
    assert rms <= RMS_MAX_PX


def test_fisheye_views_meet_the_issue_bars(fisheye_views) -> None:
    _, fisheye_images = fisheye_views
    views = _views(fisheye_images)
    assert len(views) >= N_VIEWS - 1  # a view may show too little of the board
    fit = cc.calibrate_intrinsics(views, CAM.width, CAM.height, model="fisheye")
    _check_bars(fit.camera, fit.rms_px)
    assert np.all(np.isnan(fit.std_K))
    # our RMS (through tdacm.camera.project_points) against OpenCV's own projection of its fit
    err = []
    for v, T in zip(views, fit.T_cam_board, strict=True):
        rvec = cv2.Rodrigues(T[:3, :3])[0]
        uv, _ = cv2.fisheye.projectPoints(
            v.P_board.reshape(-1, 1, 3), rvec, T[:3, 3], fit.camera.K, fit.camera.D
        )
        err.append(uv.reshape(-1, 2) - v.uv)
    assert fit.rms_px == pytest.approx(
        float(np.sqrt(np.mean(np.sum(np.concatenate(err) ** 2, axis=1)))), rel=1e-6
    )
    # the lens over the field the corners covered: the true rays through the fitted camera
    xy = normalize(CAM, np.concatenate([v.uv for v in views]))
    P = np.column_stack([xy, np.ones(len(xy))])
    assert np.degrees(np.arctan(np.hypot(xy[:, 0], xy[:, 1])).max()) > 65.0
    d = project_points(fit.camera, np.eye(4), P) - project_points(CAM, np.eye(4), P)
    assert np.max(np.hypot(d[:, 0], d[:, 1])) < FIELD_TOL_PX
    # the pinhole model cannot hold this lens: OpenCV's plumb_bob fit misses the bars
    pin = cc.calibrate_intrinsics(views, CAM.width, CAM.height)
    assert pin.rms_px > RMS_MAX_PX or abs(pin.camera.fx / CAM.fx - 1.0) > F_REL_TOL


def _views(images: list[np.ndarray]) -> list[cc.BoardView]:
    det = cc.BoardDetector(CHARUCO)
    out = []
    for im in images:
        try:
            out.append(det.detect(im))
        except CalibrationError:
            continue
    return out


def test_hand_eye_board_poses_through_a_fisheye(fisheye_views) -> None:
    # solvePnP knows only plumb_bob: board_pose undistorts a fisheye's corners first
    poses, images = fisheye_views
    det = cc.BoardDetector(CHARUCO)
    n = 0
    for T_w_cam, im in zip(poses, images, strict=True):
        try:
            view = det.detect(im)
        except CalibrationError:
            continue
        T = he.board_pose(CAM, view)
        T_true = np.linalg.inv(T_w_cam) @ T_W_BOARD
        assert np.linalg.norm(T[:3, 3] - T_true[:3, 3]) < POSE_TOL_M
        assert np.degrees(np.linalg.norm(log_so3(T[:3, :3].T @ T_true[:3, :3]))) < POSE_TOL_DEG
        n += 1
    assert n >= N_VIEWS - 1


def _line_errors(image_path, camera_file, scene, T: np.ndarray, capsys) -> np.ndarray:
    """Worst |error| (theta, rho) per true line over the lines `vision detect` printed."""
    assert vision_cli.main(["detect", str(image_path), "--camera", str(camera_file)]) == 0
    recs = [json.loads(s) for s in capsys.readouterr().out.splitlines()]
    got = np.array([[r["theta"], r["rho"]] for r in recs])
    truth = line_truth(scene, CAM, T)
    out = []
    for t in truth.lines:
        e = np.abs(feature_error(np.repeat(t[None], len(got), 0), got))
        out.append(e[int(np.argmin(e.sum(axis=1)))])
    return np.array(out)


def test_camera_yaml_is_what_vision_detect_undistorts_with(tmp_path, capsys, fisheye_views) -> None:
    _, fisheye_images = fisheye_views
    names = []
    for i, im in enumerate(fisheye_images):
        names.append(str(tmp_path / f"board{i:02d}.png"))
        cv2.imwrite(names[-1], im)
    camera = tmp_path / "camera.yaml"
    assert main(["camera", *names, "--model", "fisheye", "--out", str(camera), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["model"] == "fisheye" and len(r["dist"]) == 4 and r["std_px"] == [None] * 4
    assert r["n_images"] == len(_views(fisheye_images)) == N_VIEWS - len(r["skipped"])
    cam = from_yaml(camera.read_text())
    assert "distortion_model: fisheye" in camera.read_text()
    _check_bars(cam, r["rms_px"])
    pinhole = tmp_path / "pinhole.yaml"
    pinhole.write_text(to_opencv_yaml(CameraIntrinsics.from_K(cam.K, cam.width, cam.height)))
    scene = build_scene(SceneParams(triangle_style="outline"))
    worst_pinhole = 0.0
    for k, T in enumerate(T_SCENE):
        img = tmp_path / f"scene{k}.png"
        cv2.imwrite(str(img), render(scene, CAM, T))
        assert np.all(_line_errors(img, camera, scene, T, capsys) < LINE_TOL)
        worst_pinhole = max(worst_pinhole, float(_line_errors(img, pinhole, scene, T, capsys).max()))
    assert worst_pinhole > PINHOLE_ERR_MIN


def test_the_vision_service_undistorts_with_a_fisheye_camera_file(run_service, bus, tmp_path) -> None:
    scene = build_scene(SceneParams(triangle_style="outline"))
    cam_file = tmp_path / "camera.yaml"
    cam_file.write_text(to_opencv_yaml(CAM))
    T = T_SCENE[1]
    s_d = line_truth(scene, CAM, T).lines.reshape(-1)
    proc = run_service(
        "vision",
        "source=topic",
        "reference=features",
        f"s_d={[float(v) for v in s_d]}",
        f"camera_file={cam_file}",
    )
    lines_q = bus.subscribe("vision/lines", vision_pb2.LineFeatures)
    png = cv2.imencode(".png", render(scene, CAM, T))[1].tobytes()
    got = None
    deadline = time.monotonic() + 20.0
    while got is None and time.monotonic() < deadline:
        bus.publish("camera/image", CompressedImage(format="png", data=png))
        time.sleep(0.15)
        while not lines_q.empty():
            m = lines_q.get()
            got = m if len(m.lines) == 3 else got
    assert got is not None, proc.output()
    truth = line_truth(scene, CAM, T).lines
    for ln in got.lines:
        assert np.all(np.abs(feature_error(truth[ln.id], [ln.theta, ln.rho])) < LINE_TOL), ln
    assert proc.alive(), proc.output()


WIDE = CameraIntrinsics(150.0, 150.0, 319.5, 239.5, 640, 480, (0.02, -0.004, 0.0, 0.0), "fisheye")
"""A lens of more than 180 deg diagonal: the image corners see rays past 90 deg, which have no
normalised coordinates (X/Z)."""


def test_a_lens_past_180_deg_renders_and_detects_without_the_rim() -> None:
    from tdacm.vision.extractor import detections_from_segments

    corner = np.array([[0.0, 0.0], [639.0, 479.0]])
    with pytest.raises(NumericalError, match="not invertible"):
        normalize(WIDE, corner)
    assert np.all(np.isnan(normalize(WIDE, corner, strict=False)))
    centre = normalize(WIDE, [[319.5, 239.5], [400.0, 239.5]], strict=False)
    assert np.all(np.isfinite(centre)) and centre[0] == pytest.approx([0.0, 0.0], abs=1e-15)
    # a segment reaching the rim has no line and is dropped; the others keep their order
    seg = np.array(
        [[[300.0, 200.0], [340.0, 260.0]], [[5.0, 5.0], [60.0, 40.0]], [[250.0, 240.0], [390.0, 230.0]]]
    )
    det = detections_from_segments(seg, np.array([0.9, 0.8, 0.7]), WIDE, "test", np.array([4, 5, 6]))
    assert det.labels.tolist() == [4, 6] and det.scores.tolist() == [0.9, 0.7]
    assert np.array_equal(det.segments_px, seg[[0, 2]])
    # the renderer draws the rim as background, and the pipeline finds the triangle inside it
    scene = build_scene(SceneParams(triangle_style="outline"))
    T = look_at([0.0, -0.6, 1.0], [0.0, 0.0, 1.0])
    img = render(scene, WIDE, T)
    assert img[0, 0] == img[-1, -1] == round(float(scene.background_color[0]))
    truth = line_truth(scene, WIDE, T).lines
    got = LinePipeline("lsd", WIDE).detect(img)
    for t in truth:
        e = np.abs(feature_error(np.repeat(t[None], len(got), 0), got.lines))
        assert np.all(e[int(np.argmin(e.sum(axis=1)))] < LINE_TOL)
