"""The renderer draws the target where the analytic projection puts it, to sub-pixel accuracy.

The references are independent of tdacm.render: the triangle's vertices are recomputed here from
the scene's parameters, projected with cv2.projectPoints, and the edges are located in the image
by an area (first-moment) estimate on intensity profiles across each edge. Tags are found with
cv2.aruco.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from scipy.ndimage import map_coordinates

from tdacm import lines as ln
from tdacm.camera import CameraIntrinsics
from tdacm.errors import ConfigError
from tdacm.render import line_truth, look_at, render, tag_truth
from tdacm.scene import RenderEffects, SceneParams, build_scene
from tdacm.se3 import exp_se3

EDGE_MEDIAN_PX = 0.05
"""px: median |edge offset| on clean images (measured about 0.02)."""
EDGE_MAX_PX = 0.25
"""px: worst single profile on clean images (measured about 0.12)."""
EDGE_NOISY_MEDIAN_PX = 0.15
"""px: median |edge offset| with noise sigma 3 DN and blur sigma 0.8 px."""
TAG_CORNER_PX = 1.0
"""px: cv2.aruco sub-pixel corners versus the projected tag corners (the detector's corner
refinement is itself biased by the data cells next to a corner: up to ~0.9 px measured)."""
TAG_CENTER_PX = 0.3
"""px: mean of the four detected corners versus the projected mean (biases mostly cancel)."""
PROFILE_HALF_PX = 5.0

SMALL_EXTENT = (-0.4, 0.4, 0.6, 1.4)
"""m: a smaller textured wall for the tests that build several scenes."""

CAM = CameraIntrinsics()
CAM_D = CameraIntrinsics(612.3, 609.8, 321.7, 236.4, 640, 480, (-0.12, 0.08, 1.1e-3, -7e-4, -0.02))


@pytest.fixture(scope="module")
def plain_scene():
    return build_scene(SceneParams())


def _triangle_world(p: SceneParams) -> np.ndarray:
    """Vertices from the paper's description, written independently: XZ plane, apex up."""
    r = p.triangle_side_m / math.sqrt(3.0)
    cu, cv = p.triangle_center
    ang = [math.pi / 2, math.pi / 2 + 2 * math.pi / 3, math.pi / 2 + 4 * math.pi / 3]
    return np.array([[cu + r * math.cos(a), 0.0, cv + r * math.sin(a)] for a in ang])


def _poses(rng: np.random.Generator, n: int) -> list[np.ndarray]:
    out = []
    while len(out) < n:
        eye = [rng.uniform(-0.1, 0.1), -rng.uniform(0.25, 0.8), 1.0 + rng.uniform(-0.1, 0.1)]
        tgt = [rng.uniform(-0.03, 0.03), 0.0, 1.0 + rng.uniform(-0.03, 0.03)]
        T = look_at(eye, tgt) @ exp_se3(np.r_[rng.normal(0, 0.12, 3), 0, 0, 0])
        out.append(T)
    return out


def _project(cam: CameraIntrinsics, T_w_cam: np.ndarray, P_w: np.ndarray) -> np.ndarray:
    T_cam_w = np.linalg.inv(T_w_cam)
    rvec, _ = cv2.Rodrigues(T_cam_w[:3, :3])
    uv, _ = cv2.projectPoints(P_w.reshape(-1, 1, 3), rvec, T_cam_w[:3, 3], cam.K, cam.D)
    return uv.reshape(-1, 2)


def _edge_offsets(img: np.ndarray, cam: CameraIntrinsics, T_w_cam: np.ndarray,
                  a_w: np.ndarray, b_w: np.ndarray, n: int = 40) -> np.ndarray:
    """Signed offsets (px) of the image edge from the projected 3D edge a_w b_w, along its
    local normal; one per sample away from the vertices and inside the image."""
    ts = np.linspace(0.15, 0.85, n)
    eps = 1e-4
    P = np.concatenate([a_w + t * (b_w - a_w) for t in np.r_[ts, ts + eps]]).reshape(-1, 3)
    uv = _project(cam, T_w_cam, P)
    p, q = uv[:n], uv[n:]
    offs = np.arange(-PROFILE_HALF_PX, PROFILE_HALF_PX + 0.025, 0.05)
    out = []
    f = img.astype(np.float64)
    for pi, qi in zip(p, q, strict=True):
        d = (qi - pi) / np.linalg.norm(qi - pi)
        nrm = np.array([-d[1], d[0]])
        pts = pi[None, :] + offs[:, None] * nrm[None, :]
        if pts.min() < 1 or pts[:, 0].max() > cam.width - 2 or pts[:, 1].max() > cam.height - 2:
            continue
        prof = map_coordinates(f, [pts[:, 1], pts[:, 0]], order=1)
        lo, hi = prof[:10].mean(), prof[-10:].mean()
        frac = (prof - lo) / (hi - lo)
        # first moment of the step: x_edge = R - integral of the normalised profile
        out.append(PROFILE_HALF_PX - np.trapezoid(frac, offs))
    return np.array(out)


def _all_offsets(img, cam, T, tri):
    return np.concatenate([_edge_offsets(img, cam, T, tri[i], tri[(i + 1) % 3]) for i in range(3)])


@pytest.mark.parametrize("cam", [CAM, CAM_D], ids=["pinhole", "distorted"])
def test_edges_at_analytic_projection(plain_scene, cam: CameraIntrinsics) -> None:
    tri = _triangle_world(plain_scene.params)
    np.testing.assert_allclose(plain_scene.triangle_w, tri, atol=1e-12)
    rng = np.random.default_rng(3)
    all_e = []
    for T in _poses(rng, 5):
        img = render(plain_scene, cam, T)
        all_e.append(_all_offsets(img, cam, T, tri))
    e = np.abs(np.concatenate(all_e))
    assert e.size > 300
    assert np.median(e) < EDGE_MEDIAN_PX, np.median(e)
    assert e.max() < EDGE_MAX_PX, e.max()


def test_edges_in_far_views_from_the_pyramid(plain_scene) -> None:
    # far views sample coarser pyramid levels; their texel centres must stay registered
    tri = _triangle_world(plain_scene.params)
    e = []
    for dist, roll in ((0.8, 0.3), (1.5, -0.7), (2.5, 1.1)):
        T = look_at([0.02, -dist, 1.01], [0.0, 0.0, 1.0]) @ exp_se3(np.r_[0, 0, roll, 0, 0, 0])
        e.append(_all_offsets(render(plain_scene, CAM, T), CAM, T, tri))
    e = np.abs(np.concatenate(e))
    assert np.median(e) < EDGE_MEDIAN_PX, np.median(e)
    assert e.max() < EDGE_MAX_PX, e.max()


def test_edges_under_noise_and_blur(plain_scene) -> None:
    tri = _triangle_world(plain_scene.params)
    fx = RenderEffects(noise_sigma=3.0, blur_sigma_px=(0.8, 0.8), gain=(0.8, 1.1), gradient=0.3)
    rng = np.random.default_rng(4)
    e = []
    for T in _poses(rng, 3):
        img = render(plain_scene, CAM, T, rng, effects=fx)
        e.append(_all_offsets(img, CAM, T, tri))
    e = np.abs(np.concatenate(e))
    assert np.median(e) < EDGE_NOISY_MEDIAN_PX, np.median(e)


def test_truth_lines_match_the_projection(plain_scene) -> None:
    rng = np.random.default_rng(5)
    tri = _triangle_world(plain_scene.params)
    for T in _poses(rng, 4):
        lt = line_truth(plain_scene, CAM_D, T)
        assert lt.in_view.all()
        uv = _project(CAM_D, T, tri)
        xy = cv2.undistortPoints(uv.reshape(-1, 1, 2), CAM_D.K, CAM_D.D, None, None, None,
                                 (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14))
        xy = xy.reshape(-1, 2)
        for i in range(3):
            th, rho = lt.lines[i]
            for j in (i, (i + 1) % 3):
                assert abs(xy[j, 0] * math.sin(th) + xy[j, 1] * math.cos(th) - rho) < 1e-9
            np.testing.assert_allclose(lt.segments_px[i], uv[[i, (i + 1) % 3]], atol=1e-6)
        # the VISION module's own projection agrees (up to the branch)
        ref = np.stack([ln.project_line(np.linalg.inv(T), *seg) for seg in tri[[[0, 1], [1, 2],
                                                                                 [2, 0]]]])
        np.testing.assert_allclose(ln.align_to_reference(lt.lines, ref), ref, atol=1e-12)
        # the plane passes through the vertices in the camera frame
        Pc = (np.linalg.inv(T) @ np.c_[tri, np.ones(3)].T)[:3].T
        np.testing.assert_allclose(Pc @ lt.plane_cam[:3] + lt.plane_cam[3], 0, atol=1e-12)


def test_tags_detected_at_their_corners() -> None:
    sc = build_scene(SceneParams(tags=True, triangle_style="none", tag_size_m=0.05))
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(
        cv2.aruco.DICT_APRILTAG_36h11), params)
    eyes = ([0.0, -0.5, 1.0], [0.12, -0.45, 1.05], [-0.2, -0.6, 0.9])
    for eye in eyes:
        T = look_at(eye, [0.0, 0.0, 1.0])
        img = render(sc, CAM, T)
        corners, ids, _ = det.detectMarkers(img)
        assert ids is not None and sorted(ids.ravel().tolist()) == [0, 1, 2]
        truth = tag_truth(sc, CAM, T)
        for c, i in zip(corners, ids.ravel(), strict=True):
            assert np.abs(c[0] - truth[i]).max() < TAG_CORNER_PX
            assert np.linalg.norm(c[0].mean(axis=0) - truth[i].mean(axis=0)) < TAG_CENTER_PX
        # the tag centres are the triangle's vertices, so the target lines run through them
        np.testing.assert_allclose(sc.tag_centers_w, _triangle_world(sc.params), atol=1e-12)


def test_horizon_and_back_of_wall(plain_scene) -> None:
    bg = plain_scene.params.background
    wall = plain_scene.params.wall_color
    # looking along the wall (+x), pitched a little toward it: the horizon crosses the image
    T = look_at([0.0, -0.3, 1.0], [1.0, -0.25, 1.0])
    R = T[:3, :3]
    for cam in (CAM, CAM_D):
        img = render(plain_scene, cam, T)
        # analytic: a pixel sees the wall iff its ray r (world) has r_y > 0 (the wall is y = 0)
        for u in (5, 200, 320, 440, 634):
            xy = cv2.undistortPoints(np.array([[[u, 240.0]]]), cam.K, cam.D).ravel()
            r = R @ [xy[0], xy[1], 1.0]
            assert (img[240, u] == bg) == (r[1] <= 0), (cam, u)
        assert (img == bg).any() and (img == wall).any()
    # facing away from the wall, and from behind it: nothing but background
    assert (render(plain_scene, CAM, look_at([0, -0.3, 1], [0, -1, 1])) == bg).all()
    assert (render(plain_scene, CAM, look_at([0, 0.3, 1], [0, 1, 1])) == bg).all()


def test_remap_path_agrees_with_homography_path(plain_scene) -> None:
    T = _poses(np.random.default_rng(7), 1)[0]
    tiny = CameraIntrinsics(CAM.fx, CAM.fy, CAM.cx, CAM.cy, 640, 480, (1e-12, 0, 0, 0, 0))
    a = render(plain_scene, CAM, T).astype(int)
    b = render(plain_scene, tiny, T).astype(int)
    assert np.abs(a - b).max() <= 2


def test_deterministic_and_seeded() -> None:
    p = SceneParams(texture_amplitude=10.0, distractor_lines=10, distractor_rects=4, occluders=2,
                    extent_m=SMALL_EXTENT, px_per_m=1000.0,
                    effects=RenderEffects(noise_sigma=2.0, occlusion_patches=1))
    T = look_at([0.0, -0.4, 1.0], [0.0, 0.0, 1.0])
    img1 = render(build_scene(p, np.random.default_rng(1)), CAM, T, np.random.default_rng(2))
    img2 = render(build_scene(p, np.random.default_rng(1)), CAM, T, np.random.default_rng(2))
    img3 = render(build_scene(p, np.random.default_rng(9)), CAM, T, np.random.default_rng(2))
    assert np.array_equal(img1, img2)
    assert not np.array_equal(img1, img3)
    with pytest.raises(ConfigError, match="rng"):
        build_scene(p)
    with pytest.raises(ConfigError, match="rng"):
        render(build_scene(SceneParams()), CAM, T, effects=RenderEffects(noise_sigma=1.0))


def test_noise_level_and_colour(plain_scene) -> None:
    T = look_at([0.0, -0.4, 1.0], [0.0, 0.0, 1.0])
    img = render(plain_scene, CAM, T, np.random.default_rng(0),
                 effects=RenderEffects(noise_sigma=4.0)).astype(float)
    flat = img[5:60, 5:120]  # plain wall, away from the triangle
    assert abs(flat.std() - 4.0) < 0.4
    assert abs(flat.mean() - plain_scene.params.wall_color) < 0.5
    sc = build_scene(SceneParams(color=True, wall_color=(200, 180, 160),
                                 triangle_color=(20, 40, 200), extent_m=SMALL_EXTENT))
    c = render(sc, CAM, T)
    assert c.shape == (480, 640, 3)
    lt = line_truth(sc, CAM, T)
    centroid = lt.segments_px[:, 0].mean(axis=0).round().astype(int)
    np.testing.assert_array_equal(c[centroid[1], centroid[0]], (20, 40, 200))
    np.testing.assert_array_equal(c[10, 10], (200, 180, 160))


def test_far_view_does_not_alias() -> None:
    # a fine texture seen from far: the mip-mapped image is close to its own area average
    sc = build_scene(SceneParams(texture_amplitude=40.0, texture_scale_m=0.004, px_per_m=2000.0,
                                 extent_m=(-0.8, 0.8, 0.4, 1.6)), np.random.default_rng(0))
    T = look_at([0.0, -3.0, 1.0], [0.0, 0.0, 1.0])
    img = render(sc, CAM, T).astype(float)
    wall = img[260:330, 360:440]  # textured wall right of and below the small triangle
    assert wall.std() < 25.0  # measured 15; sampling only the level-0 texture gives 37
    near = render(sc, CAM, look_at([0.3, -0.3, 0.7], [0.3, 0.0, 0.7])).astype(float)
    assert near.std() > 25.0  # the texture is there when seen from close up


def test_scene_params_validation() -> None:
    with pytest.raises(ConfigError, match="extent_m"):
        SceneParams(extent_m=(1.0, -1.0, 0.0, 2.0))
    with pytest.raises(ConfigError, match="tag_ids"):
        SceneParams(tags=True, tag_ids=(0, 1, 900))
    with pytest.raises(ConfigError, match="parallel"):
        SceneParams(wall_up_w=(0.0, -1.0, 0.0))
    with pytest.raises(ConfigError, match="gain"):
        RenderEffects(gain=(2.0, 1.0))
