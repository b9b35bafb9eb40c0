"""tdacm.camera against OpenCV (the independent reference) and round trips of its formats."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration

from tdacm import camera as cm
from tdacm.errors import ConfigError, NumericalError, ShapeError
from tdacm.lines import project_line
from tdacm.se3 import exp_se3

PX_TOL = 1e-9
"""px: agreement with cv2.projectPoints (both are double precision closed forms)."""
NORM_TOL = 1e-9
"""normalised units: agreement with cv2.undistortPoints run to convergence."""
ROUNDTRIP_TOL = 1e-10

# A C615-like calibration with visible barrel distortion.
CAM_D = cm.CameraIntrinsics(
    612.3, 609.8, 321.7, 236.4, 640, 480, (-0.12, 0.08, 1.1e-3, -7e-4, -0.02)
)
CAMS = [cm.CameraIntrinsics(), CAM_D]


def _random_pose(rng: np.random.Generator) -> np.ndarray:
    xi = np.concatenate([rng.normal(0, 0.3, 3), rng.normal(0, 0.2, 3)])
    return exp_se3(xi)


@pytest.mark.parametrize("cam", CAMS)
def test_project_points_matches_opencv(cam: cm.CameraIntrinsics) -> None:
    rng = np.random.default_rng(1)
    for _ in range(5):
        T_cam_w = _random_pose(rng)
        # points in front of the camera, inside roughly the field of view
        Pc = np.column_stack([rng.uniform(-0.4, 0.4, 50), rng.uniform(-0.3, 0.3, 50),
                              rng.uniform(0.5, 2.0, 50)])
        T_w_cam = np.linalg.inv(T_cam_w)
        P_w = Pc @ T_w_cam[:3, :3].T + T_w_cam[:3, 3]
        uv = cm.project_points(cam, T_cam_w, P_w)
        rvec, _ = cv2.Rodrigues(T_cam_w[:3, :3])
        ref, _ = cv2.projectPoints(P_w, rvec, T_cam_w[:3, 3], cam.K, cam.D)
        np.testing.assert_allclose(uv, ref.reshape(-1, 2), atol=PX_TOL, rtol=0)


def test_points_behind_camera_are_nan() -> None:
    cam = cm.CameraIntrinsics()
    uv = cm.project_points(cam, np.eye(4), np.array([[0.1, 0.0, 1.0], [0.1, 0.0, -1.0],
                                                     [0.0, 0.0, 0.0]]))
    assert np.all(np.isfinite(uv[0]))
    assert np.all(np.isnan(uv[1:]))


@pytest.mark.parametrize("cam", CAMS)
def test_normalize_matches_opencv_undistort(cam: cm.CameraIntrinsics) -> None:
    rng = np.random.default_rng(2)
    uv = np.column_stack([rng.uniform(0, 639, 200), rng.uniform(0, 479, 200)])
    xy = cm.normalize(cam, uv)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-15)
    ref = cv2.undistortPoints(uv.reshape(-1, 1, 2), cam.K, cam.D, None, None, None, crit)
    np.testing.assert_allclose(xy, ref.reshape(-1, 2), atol=NORM_TOL, rtol=0)
    # and denormalize inverts it
    np.testing.assert_allclose(cm.denormalize(cam, xy), uv, atol=1e-8, rtol=0)


def test_distort_matches_written_formula() -> None:
    k1, k2, p1, p2, k3 = CAM_D.dist
    x, y = 0.31, -0.22
    r2 = x * x + y * y
    rad = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    ref = (x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x), y * rad + p1 * (r2 + 2 * y * y)
           + 2 * p2 * x * y)
    np.testing.assert_allclose(cm.distort(CAM_D, np.array([x, y])), ref, atol=1e-15)


def test_undistort_raises_where_not_invertible() -> None:
    wild = cm.CameraIntrinsics(dist=(-2.0, 0.0, 0.0, 0.0, 0.0))
    with pytest.raises(NumericalError):
        cm.undistort(wild, np.array([[2.0, 2.0]]))


def test_segment_clipping_and_homogeneous_line() -> None:
    cam = cm.CameraIntrinsics()
    P1, P2 = np.array([0.1, 0.05, 1.0]), np.array([0.1, 0.05, -1.0])
    seg = cm.project_segment(cam, np.eye(4), P1, P2, z_min=0.5)
    assert seg is not None
    # the kept part runs from depth 1.0 to depth 0.5
    np.testing.assert_allclose(seg[0], cm.project_points(cam, np.eye(4), P1))
    np.testing.assert_allclose(seg[1], cm.project_points(cam, np.eye(4), [0.1, 0.05, 0.5]))
    assert cm.project_segment(cam, np.eye(4), P2, [0, 0, -2.0]) is None
    # the one line projector (tdacm.lines.project_line): the horizontal line y = 0.1, as
    # (theta, rho) with x sin(theta) + y cos(theta) = rho; every point (x, 0.1) lies on it
    theta, rho = project_line(np.eye(4), [0.0, 0.1, 1.0], [1.0, 0.1, 1.0])
    for x in (-1.0, 0.0, 2.5):
        assert abs(x * np.sin(theta) + 0.1 * np.cos(theta) - rho) < 1e-15
    assert abs(rho) == pytest.approx(0.1)
    with pytest.raises(NumericalError):
        project_line(np.eye(4), [0, 0, 1.0], [0, 0, 2.0])


@pytest.mark.parametrize("cam", CAMS)
def test_opencv_yaml_roundtrip_through_filestorage(cam: cm.CameraIntrinsics) -> None:
    text = cm.to_opencv_yaml(cam)
    fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
    np.testing.assert_allclose(fs.getNode("camera_matrix").mat(), cam.K, atol=ROUNDTRIP_TOL)
    np.testing.assert_allclose(fs.getNode("distortion_coefficients").mat().ravel(), cam.D,
                               atol=ROUNDTRIP_TOL)
    assert int(fs.getNode("image_width").real()) == cam.width
    assert cm.from_yaml(text) == cam

    # and the other direction: OpenCV writes, we read (YAML and JSON)
    for ext in (".yaml", ".json"):
        w = cv2.FileStorage(ext, cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY)
        w.write("image_width", cam.width)
        w.write("image_height", cam.height)
        w.write("camera_matrix", cam.K)
        w.write("distortion_coefficients", cam.D.reshape(1, 5))
        out = w.releaseAndGetString()
        back = cm.from_yaml(out) if ext == ".yaml" else cm.from_json(out)
        np.testing.assert_allclose(back.K, cam.K, atol=ROUNDTRIP_TOL)
        np.testing.assert_allclose(back.D, cam.D, atol=ROUNDTRIP_TOL)
    fs2 = cv2.FileStorage(cm.to_json(cam), cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
    np.testing.assert_allclose(fs2.getNode("camera_matrix").mat(), cam.K, atol=ROUNDTRIP_TOL)


def test_ros_camera_info_yaml() -> None:
    text = """image_width: 640
image_height: 480
camera_name: c615
camera_matrix:
  rows: 3
  cols: 3
  data: [600.0, 0.0, 320.0, 0.0, 601.0, 240.0, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.1, -0.2, 0.001, 0.002, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
"""
    cam = cm.from_yaml(text)
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (600.0, 601.0, 320.0, 240.0)
    assert cam.dist == (0.1, -0.2, 0.001, 0.002, 0.0)


def test_camera_info_fields_fill_foxglove_message() -> None:
    fields = cm.to_camera_info(CAM_D)
    msg = CameraCalibration(frame_id="camera", **fields)
    back = cm.from_camera_info(CameraCalibration.FromString(msg.SerializeToString()))
    assert back == CAM_D
    np.testing.assert_allclose(np.reshape(msg.P, (3, 4))[:, :3], CAM_D.K)


def test_bad_inputs_raise_with_what_was_got() -> None:
    with pytest.raises(ConfigError, match="focal"):
        cm.CameraIntrinsics(fx=-1.0)
    with pytest.raises(ShapeError, match="got 3"):
        cm.CameraIntrinsics(dist=(0.0, 0.0, 0.0))
    with pytest.raises(ConfigError, match="missing key"):
        cm.from_dict({"image_width": 640})
    with pytest.raises(ConfigError, match="plumb_bob"):
        cm.from_dict({**cm.to_dict(CAM_D), "distortion_model": "division"})
    with pytest.raises(ShapeError, match="4 fisheye"):  # plumb_bob's 5 under a fisheye name
        cm.from_dict({**cm.to_dict(CAM_D), "distortion_model": "equidistant"})
    with pytest.raises(ShapeError):
        cm.project_points(CAM_D, np.eye(4), np.zeros((3, 2)))


# A fisheye of about 150 deg diagonal (OpenCV's fisheye model, Kannala-Brandt).
CAM_F = cm.CameraIntrinsics(286.4, 285.1, 322.6, 241.3, 640, 480,
                            (0.041, -0.013, 0.0032, -0.0005), "fisheye")


def _fisheye_points(rng: np.random.Generator, n: int) -> np.ndarray:
    """Camera-frame points up to 75 deg off the axis (a fisheye sees them; a pinhole cannot)."""
    th = rng.uniform(0.0, np.radians(75.0), n)
    ph = rng.uniform(-np.pi, np.pi, n)
    d = rng.uniform(0.3, 2.0, n)
    return np.column_stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)]) * d[:, None]


def test_fisheye_projection_and_undistortion_match_opencv() -> None:
    rng = np.random.default_rng(4)
    Pc = _fisheye_points(rng, 200)
    uv = cm.project_points(CAM_F, np.eye(4), Pc)
    ref, _ = cv2.fisheye.projectPoints(Pc.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), CAM_F.K,
                                       CAM_F.D)
    assert np.max(np.abs(uv - ref.reshape(-1, 2))) < PX_TOL
    xy = cm.normalize(CAM_F, uv)
    assert np.max(np.abs(xy - Pc[:, :2] / Pc[:, 2:])) < NORM_TOL * 100  # tan(75 deg) ~ 3.7
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-14)
    ref_xy = cv2.fisheye.undistortPoints(uv.reshape(-1, 1, 2), CAM_F.K, CAM_F.D, criteria=crit)
    assert np.max(np.abs(xy - ref_xy.reshape(-1, 2))) < 1e-6
    # the centre is the axis; a pixel whose ray would be past 90 deg has no normalised point
    assert cm.normalize(CAM_F, [CAM_F.cx, CAM_F.cy]) == pytest.approx([0.0, 0.0], abs=1e-15)
    with pytest.raises(NumericalError, match="not invertible"):
        cm.normalize(CAM_F, [CAM_F.cx + 2.0 * CAM_F.fx, CAM_F.cy])
    assert CAM_F.has_distortion  # even with k = 0: the equidistant map is not the pinhole's
    assert cm.CameraIntrinsics(model="fisheye").has_distortion


def test_fisheye_formats_round_trip() -> None:
    for back in (cm.from_yaml(cm.to_opencv_yaml(CAM_F)), cm.from_json(cm.to_json(CAM_F)),
                 cm.from_camera_info(cm.to_camera_info(CAM_F))):
        assert back == CAM_F
    text = cm.to_opencv_yaml(CAM_F)
    assert "distortion_model: fisheye" in text
    assert cm.to_camera_info(CAM_F)["distortion_model"] == "equidistant"
    # OpenCV's FileStorage reads the coefficients as written
    fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
    assert fs.getNode("distortion_coefficients").mat().reshape(-1).tolist() == list(CAM_F.dist)
