"""Camera intrinsics (tdacm.calibration.camera) on views drawn by tdacm.render, and
`tdacm calibrate camera` end to end."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from services.cli.calibrate import main
from tdacm.calibration import camera as cc
from tdacm.camera import CameraIntrinsics, from_yaml
from tdacm.errors import CalibrationError, ConfigError
from tests.support.calib_synth import T_W_BOARD, render_views, view_poses

F_REL_TOL = 0.005
"""The issue's bar: focal lengths within 0.5 %."""
C_TOL_PX = 5.0
"""The issue's bar: principal point within 5 px."""
RMS_MAX_PX = 0.5
"""The issue's bar: reprojection RMS at most 0.5 px."""
POSE_TOL_M = 3e-3
POSE_TOL_DEG = 0.5
"""Board poses from the solve against the rendered ones (they check the board frame)."""

CAM = CameraIntrinsics(602.0, 598.5, 322.3, 238.1, 640, 480, (-0.18, 0.06, 1e-3, -8e-4, 0.0))
"""A webcam-like camera with visible barrel distortion (about 9 px at the image corners)."""
CHARUCO = cc.BoardSpec("charuco", (7, 5), 0.03, 0.022, "DICT_5X5_100")
CHECKER = cc.BoardSpec("checker", (9, 6), 0.025)
N_VIEWS = 12


@pytest.fixture(scope="module")
def charuco_views() -> tuple[list[np.ndarray], list[np.ndarray]]:
    rng = np.random.default_rng(3)
    poses = view_poses(CHARUCO, N_VIEWS, rng)
    return poses, render_views(CHARUCO, CAM, poses, rng)


def _check_bars(cam: CameraIntrinsics, rms: float) -> None:
    assert abs(cam.fx / CAM.fx - 1.0) < F_REL_TOL and abs(cam.fy / CAM.fy - 1.0) < F_REL_TOL
    assert abs(cam.cx - CAM.cx) < C_TOL_PX and abs(cam.cy - CAM.cy) < C_TOL_PX
    assert rms <= RMS_MAX_PX


def test_charuco_views_meet_the_issue_bars(charuco_views) -> None:
    poses, images = charuco_views
    det = cc.BoardDetector(CHARUCO)
    views = [det.detect(im) for im in images]
    assert all(len(v.ids) >= 0.8 * CHARUCO.n_corners for v in views)
    fit = cc.calibrate_intrinsics(views, CAM.width, CAM.height)
    _check_bars(fit.camera, fit.rms_px)
    assert fit.n_corners == sum(len(v.ids) for v in views)
    # the true k3 is 0: holding it there meets the bars too
    fixed = cc.calibrate_intrinsics(views, CAM.width, CAM.height, fix_k3=True)
    assert fixed.camera.dist[4] == 0.0
    _check_bars(fixed.camera, fixed.rms_px)
    # the solved board poses are the rendered ones: the board frame is OpenCV's
    for T_w_cam, T_cam_board in zip(poses, fit.T_cam_board, strict=True):
        T_true = np.linalg.inv(T_w_cam) @ T_W_BOARD
        assert np.linalg.norm(T_cam_board[:3, 3] - T_true[:3, 3]) < POSE_TOL_M
        dR = T_cam_board[:3, :3].T @ T_true[:3, :3]
        ang = np.degrees(np.arccos(np.clip((np.trace(dR) - 1) / 2, -1, 1)))
        assert ang < POSE_TOL_DEG


def test_checkerboard_views_meet_the_issue_bars() -> None:
    rng = np.random.default_rng(5)
    poses = view_poses(CHECKER, N_VIEWS, rng, distance_m=(0.33, 0.45), tilt_deg=(10.0, 35.0))
    det = cc.BoardDetector(CHECKER)
    views = [det.detect(im) for im in render_views(CHECKER, CAM, poses, rng)]
    assert all(len(v.ids) == 8 * 5 for v in views)
    fit = cc.calibrate_intrinsics(views, CAM.width, CAM.height)
    _check_bars(fit.camera, fit.rms_px)


def test_no_board_and_too_few_views_raise() -> None:
    det = cc.BoardDetector(CHARUCO)
    with pytest.raises(CalibrationError, match="board not found"):
        det.detect(np.full((480, 640), 200, np.uint8))
    with pytest.raises(CalibrationError, match="board not found"):
        cc.BoardDetector(CHECKER).detect(np.full((480, 640), 200, np.uint8))
    with pytest.raises(CalibrationError, match="at least 4 views"):
        cc.calibrate_intrinsics([], 640, 480)
    with pytest.raises(ConfigError, match="dictionary"):
        cc.BoardSpec(dictionary="DICT_NOPE")
    with pytest.raises(ConfigError, match="marker side"):
        cc.BoardSpec(marker_m=0.04)


def _write(tmp_path, images: list[np.ndarray]) -> list[str]:
    names = []
    for i, im in enumerate(images):
        p = tmp_path / f"view{i:02d}.png"
        cv2.imwrite(str(p), im)
        names.append(str(p))
    return names


def test_cli_writes_the_camera_yaml_the_vision_cli_reads(tmp_path, capsys, charuco_views) -> None:
    _, images = charuco_views
    blank = np.full((480, 640), 180, np.uint8)
    names = _write(tmp_path, [*images, blank])
    out = tmp_path / "camera.yaml"
    rc = main(["camera", *names, "--board", "charuco", "--squares", "7x5", "--square-m", "0.03",
               "--marker-m", "0.022", "--dict", "DICT_5X5_100", "--out", str(out), "--json"])
    assert rc == 0
    r = json.loads(capsys.readouterr().out)
    assert {"fx", "fy", "cx", "cy", "dist", "rms_px", "n_images", "n_corners", "width",
            "height"} <= set(r)
    assert r["n_images"] == N_VIEWS and (r["width"], r["height"]) == (640, 480)
    assert [s["image"] for s in r["skipped"]] == [names[-1]]
    cam = from_yaml(out.read_text())
    assert (cam.fx, cam.fy, cam.cx, cam.cy, list(cam.dist)) == (r["fx"], r["fy"], r["cx"],
                                                                 r["cy"], r["dist"])
    _check_bars(cam, r["rms_px"])
    # the same file through OpenCV's own reader
    fs = cv2.FileStorage(str(out), cv2.FILE_STORAGE_READ)
    assert np.allclose(fs.getNode("camera_matrix").mat(), cam.K, rtol=0, atol=1e-9)
    fs.release()


@pytest.mark.parametrize("case", ["no board", "too few views"])
def test_cli_exits_2_and_writes_nothing(tmp_path, capsys, charuco_views, case: str) -> None:
    _, images = charuco_views
    imgs = [np.full((480, 640), 180, np.uint8)] * 5 if case == "no board" else images[:3]
    names = _write(tmp_path, imgs)
    out = tmp_path / "camera.yaml"
    assert main(["camera", *names, "--out", str(out), "--json"]) == 2
    err = capsys.readouterr().err
    assert "expected at least 4" in err
    if case == "no board":
        assert "board not found" in err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == sorted(
        p.rsplit("/", 1)[1] for p in names)


def test_view_selector_keeps_moved_views_only(charuco_views) -> None:
    _, images = charuco_views
    det = cc.BoardDetector(CHARUCO)
    v = det.detect(images[0])
    sel = cc.ViewSelector(min_shift_px=40.0)
    assert sel.offer(v) and not sel.offer(v)
    nudged = cc.BoardView(v.ids, v.P_board, v.uv + np.array([10.0, 0.0]))
    assert sel.shift_px(nudged) == pytest.approx(10.0) and not sel.offer(nudged)
    assert sel.offer(cc.BoardView(v.ids, v.P_board, v.uv + np.array([50.0, 0.0])))


def test_cli_from_the_bus_keeps_distinct_views(charuco_views, bus, zenoh_router, tmp_path
                                               ) -> None:
    import subprocess
    import sys
    import threading

    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

    _, images = charuco_views
    # each view sent 3 times in a row: the repeats must not be kept
    frames = [cv2.imencode(".png", im)[1].tobytes() for im in images for _ in range(3)]
    done = threading.Event()

    def publish() -> None:
        k = 0
        while not done.wait(1 / 30):
            m = CompressedImage(format="png", data=frames[k % len(frames)])
            bus.publish("camera/image", m)
            k += 1

    th = threading.Thread(target=publish, daemon=True)
    th.start()
    out = tmp_path / "camera.yaml"
    try:
        r = subprocess.run([sys.executable, "-m", "services.cli.main", "calibrate", "camera",
                            "--from-bus", "--connect", zenoh_router, "--frames", "10",
                            "--timeout-s", "60", "--out", str(out), "--json"],
                           capture_output=True, text=True, timeout=120)
    finally:
        done.set()
        th.join(5)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    assert res["n_images"] == 10 and "view 10/10 kept" in r.stderr
    _check_bars(from_yaml(out.read_text()), res["rms_px"])
