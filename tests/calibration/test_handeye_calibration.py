"""Camera-to-tip (tdacm.calibration.handeye) on views drawn by tdacm.render at known tip poses,
and `tdacm calibrate hand-eye` end to end."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from services.cli.calibrate import main
from tdacm.calibration import camera as cc
from tdacm.calibration import handeye as he
from tdacm.camera import CameraIntrinsics, to_opencv_yaml
from tdacm.errors import CalibrationError
from tests.support.calib_synth import T_W_BOARD, board_centre_w, render_views, view_poses

ROT_TOL_DEG = 0.2
"""The issue's bar: T_tip_camera's rotation within 0.2 deg."""
TRANS_TOL_M = 1e-3
"""The issue's bar: its translation within 1 mm."""
IMAGE_NOISE_PX = 0.3
"""The issue's image noise, added to the detected corners (1 sigma, each coordinate)."""

CAM = CameraIntrinsics(602.0, 598.5, 322.3, 238.1, 640, 480, (-0.18, 0.06, 1e-3, -8e-4, 0.0))
CHARUCO = cc.BoardSpec()
X_TRUE = np.eye(4)
X_TRUE[:3, :3] = Rotation.from_euler("xyz", [100.0, 5.0, 80.0], degrees=True).as_matrix()
X_TRUE[:3, 3] = [0.03, -0.012, 0.045]
N_VIEWS = 12


def _angle_deg(R: np.ndarray) -> float:
    return float(np.degrees(np.linalg.norm(Rotation.from_matrix(R).as_rotvec())))


@pytest.fixture(scope="module")
def scene() -> tuple[np.ndarray, list[np.ndarray]]:
    """Tip poses T_w_tip (n, 4, 4) and the images the camera takes there."""
    rng = np.random.default_rng(8)
    T_w_cam = view_poses(CHARUCO, N_VIEWS, rng, tilt_deg=(15.0, 40.0))
    T_w_tip = np.stack([T @ np.linalg.inv(X_TRUE) for T in T_w_cam])
    return T_w_tip, render_views(CHARUCO, CAM, T_w_cam, rng)


@pytest.mark.parametrize("method", sorted(he.METHODS))
def test_known_T_tip_camera_within_the_issue_bars(scene, method: str) -> None:
    T_w_tip, images = scene
    rng = np.random.default_rng(1)
    det = cc.BoardDetector(CHARUCO)
    views = []
    for im in images:
        v = det.detect(im)
        views.append(cc.BoardView(v.ids, v.P_board,
                                  v.uv + rng.normal(0.0, IMAGE_NOISE_PX, v.uv.shape)))
    fit = he.solve_hand_eye(CAM, T_w_tip, views, method)
    assert _angle_deg(fit.T_tip_cam[:3, :3].T @ X_TRUE[:3, :3]) < ROT_TOL_DEG
    assert np.linalg.norm(fit.T_tip_cam[:3, 3] - X_TRUE[:3, 3]) < TRANS_TOL_M
    assert _angle_deg(fit.T_w_board[:3, :3].T @ T_W_BOARD[:3, :3]) < ROT_TOL_DEG
    assert np.linalg.norm(fit.T_w_board[:3, 3] - T_W_BOARD[:3, 3]) < TRANS_TOL_M
    # the reprojection RMS is the added noise (plus the detector's few hundredths of a px)
    assert 0.8 * IMAGE_NOISE_PX < fit.rms_px < 1.2 * IMAGE_NOISE_PX
    assert fit.n_views == N_VIEWS and fit.method == method


def _planar_tip_poses(n: int) -> np.ndarray:
    """The camera looking straight down at the board, yawing and sliding: rotations all about
    world z (coplanar motion)."""
    c = board_centre_w(CHARUCO)
    R_down = np.diag([1.0, -1.0, -1.0])
    T = []
    for k in range(n):
        a = 2 * math.pi * k / n
        T_w_cam = np.eye(4)
        T_w_cam[:3, :3] = Rotation.from_euler("z", a).as_matrix() @ R_down
        T_w_cam[:3, 3] = c + np.array([0.03 * math.cos(3 * a), 0.02 * math.sin(2 * a), 0.35])
        T.append(T_w_cam)
    return np.stack(T)


def test_coplanar_motion_is_refused() -> None:
    T_w_cam = _planar_tip_poses(8)
    T_w_tip = np.stack([T @ np.linalg.inv(X_TRUE) for T in T_w_cam])
    images = render_views(CHARUCO, CAM, list(T_w_cam), np.random.default_rng(0))
    det = cc.BoardDetector(CHARUCO)
    views = [det.detect(im) for im in images]
    with pytest.raises(CalibrationError, match="all about one axis"):
        he.solve_hand_eye(CAM, T_w_tip, views)
    with pytest.raises(CalibrationError, match="at least 4 views"):
        he.solve_hand_eye(CAM, T_w_tip[:3], views[:3])


def test_yaml_round_trip() -> None:
    T = he.from_yaml(he.to_yaml(X_TRUE))
    assert np.allclose(T, X_TRUE, atol=1e-12)


def _write_inputs(tmp_path, T_w_tip: np.ndarray, images: list[np.ndarray]):
    names = []
    for i, im in enumerate(images):
        names.append(f"he{i:02d}.png")
        cv2.imwrite(str(tmp_path / names[-1]), im)
    poses = tmp_path / "poses.json"
    poses.write_text(json.dumps([{"image": n, "T_world_tip": T.tolist()}
                                 for n, T in zip(names, T_w_tip, strict=True)]))
    camera = tmp_path / "camera.yaml"
    camera.write_text(to_opencv_yaml(CAM))
    return poses, camera


def test_cli_writes_T_tip_camera(tmp_path, capsys, scene) -> None:
    T_w_tip, images = scene
    poses, camera = _write_inputs(tmp_path, T_w_tip, images)
    out = tmp_path / "T_tip_camera.yaml"
    assert main(["hand-eye", "--images", str(tmp_path), "--poses", str(poses), "--camera",
                 str(camera), "--board", "charuco", "--squares", "7x5", "--square-m", "0.03",
                 "--marker-m", "0.022", "--dict", "DICT_5X5_100", "--method", "tsai",
                 "--out", str(out), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert {"T_tip_camera", "rotation_residual_deg", "translation_residual_m", "n_views",
            "method"} <= set(r)
    assert r["n_views"] == N_VIEWS and r["method"] == "tsai"
    T = he.from_yaml(out.read_text())
    assert np.allclose(T, r["T_tip_camera"], atol=1e-12)
    assert _angle_deg(T[:3, :3].T @ X_TRUE[:3, :3]) < ROT_TOL_DEG
    assert np.linalg.norm(T[:3, 3] - X_TRUE[:3, 3]) < TRANS_TOL_M


def test_cli_refuses_coplanar_motion_and_writes_nothing(tmp_path, capsys) -> None:
    T_w_cam = _planar_tip_poses(6)
    T_w_tip = np.stack([T @ np.linalg.inv(X_TRUE) for T in T_w_cam])
    images = render_views(CHARUCO, CAM, list(T_w_cam), np.random.default_rng(0))
    poses, camera = _write_inputs(tmp_path, T_w_tip, images)
    out = tmp_path / "T_tip_camera.yaml"
    assert main(["hand-eye", "--images", str(tmp_path), "--poses", str(poses), "--camera",
                 str(camera), "--out", str(out)]) == 2
    assert "all about one axis" in capsys.readouterr().err
    assert not out.exists()


# ---------------------------------------------------------------------------- from a recording

POSE_HZ, IMAGE_HZ = 100.0, 10.0
HOLD_S, MOVE_S = 0.6, 0.3


def _interp(Ta: np.ndarray, Tb: np.ndarray, u: float) -> np.ndarray:
    rel = Rotation.from_matrix(Ta[:3, :3].T @ Tb[:3, :3]).as_rotvec()
    T = np.eye(4)
    T[:3, :3] = Ta[:3, :3] @ Rotation.from_rotvec(u * rel).as_matrix()
    T[:3, 3] = (1 - u) * Ta[:3, 3] + u * Tb[:3, 3]
    return T


def _timeline(T_holds: np.ndarray):
    """Pose stream (t, T_w_tip) holding each of T_holds for HOLD_S, moving MOVE_S between, and
    image times with the index of the hold whose image the camera shows (the last one reached:
    during a move the camera lags, so those frames must not pair)."""
    seg = HOLD_S + MOVE_S
    end = len(T_holds) * seg - MOVE_S
    tp = np.arange(0.0, end, 1 / POSE_HZ)
    T = []
    for t in tp:
        k = min(int(t // seg), len(T_holds) - 1)
        u = (t - k * seg - HOLD_S) / MOVE_S
        T.append(T_holds[k] if u <= 0 or k == len(T_holds) - 1 else
                 _interp(T_holds[k], T_holds[k + 1], u))
    ti = np.arange(0.5 / IMAGE_HZ, end, 1 / IMAGE_HZ)
    shown = np.minimum((ti // seg).astype(int), len(T_holds) - 1)
    return tp, np.stack(T), ti, shown


def test_pair_still_takes_images_of_holds_only(scene) -> None:
    T_w_tip, _ = scene
    tp, T, ti, shown = _timeline(T_w_tip)
    pairs = he.pair_still(ti, tp, T)
    seg = HOLD_S + MOVE_S
    assert pairs
    for k, T_k in pairs:
        # within a hold, a window away from the moves on either side, with that hold's pose
        phase = ti[k] % seg
        last = shown[k] == len(T_w_tip) - 1   # the log ends in a hold
        assert phase <= HOLD_S - he.STILL_WINDOW_S + 1e-9 or last
        assert phase >= he.STILL_WINDOW_S - 1e-9 or ti[k] < seg   # the log starts in a hold
        assert np.allclose(T_k, T_w_tip[shown[k]])
    assert {shown[k] for k, _ in pairs} == set(range(len(T_w_tip)))


def test_cli_hand_eye_from_a_recording(tmp_path, capsys, scene) -> None:
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

    from services.recorder.writer import McapFileSink, Recorder

    T_w_tip, images = scene
    tp, T, ti, shown = _timeline(T_w_tip)
    png = [cv2.imencode(".png", im)[1].tobytes() for im in images]
    items = sorted([(t, "p", i) for i, t in enumerate(tp)] + [(t, "i", i) for i, t in
                                                             enumerate(ti)])
    path = tmp_path / "he.mcap"
    rec = Recorder(McapFileSink(path))
    for n, (t, kind, i) in enumerate(items, start=1):
        ns = 1_000_000_000 + round(t * 1e9)
        if kind == "p":
            m = FrameTransforms()
            tf = m.transforms.add(parent_frame_id="world", child_frame_id="tip")
            tf.translation.x, tf.translation.y, tf.translation.z = T[i][:3, 3]
            q = Rotation.from_matrix(T[i][:3, :3]).as_quat()
            tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = q
            rec.offer("tdacm/acm1/mocap/pose", "mocap/pose", "foxglove.FrameTransforms",
                      m.SerializeToString(), ns, n)
        else:
            c = CompressedImage(format="png", data=png[shown[i]])
            rec.offer("tdacm/acm1/camera/image", "camera/image", "foxglove.CompressedImage",
                      c.SerializeToString(), ns, n)
    rec.close()
    camera = tmp_path / "camera.yaml"
    camera.write_text(to_opencv_yaml(CAM))
    out = tmp_path / "T_tip_camera.yaml"
    assert main(["hand-eye", "--log", str(path), "--camera", str(camera), "--out", str(out),
                 "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["n_views"] == N_VIEWS   # one per hold, however many frames each hold has
    T_fit = he.from_yaml(out.read_text())
    assert _angle_deg(T_fit[:3, :3].T @ X_TRUE[:3, :3]) < ROT_TOL_DEG
    assert np.linalg.norm(T_fit[:3, 3] - X_TRUE[:3, 3]) < TRANS_TOL_M


def test_the_controller_loads_T_tip_camera(tmp_path) -> None:
    from services.controller.service import ControllerSettings, build_core
    from tdacm.errors import ConfigError

    path = tmp_path / "T_tip_camera.yaml"
    path.write_text(he.to_yaml(X_TRUE))
    core = build_core(ControllerSettings(model_preset="seed_probe", T_tip_cam_file=str(path)))
    T = core.params.system.params.T_tip_cam.matrix()  # type: ignore[union-attr]
    assert np.allclose(T, X_TRUE, atol=1e-12)
    with pytest.raises(ConfigError, match="jacobian='model'"):
        build_core(ControllerSettings(jacobian="camera", T_tip_cam_file=str(path)))
    with pytest.raises(ConfigError, match="T_tip_cam_file"):
        build_core(ControllerSettings(T_tip_cam_file=str(tmp_path / "missing.yaml")))
