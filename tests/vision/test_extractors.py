"""Extractors on synthetic images drawn here with OpenCV (independent ground truth)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from tdacm.camera import CameraIntrinsics, normalize
from tdacm.errors import ConfigError, ShapeError
from tdacm.lines import line_from_segment, wrap_angle
from tdacm.vision import LineDetections, LineExtractor, backend_names, make_extractor
from tdacm.vision import edlines as edlines_mod
from tdacm.vision.apriltag import tag_centre

SHIFT = 4
"""Fractional bits for cv2 drawing (coordinates x 16)."""
CLEAN_TOL_PX = 0.15
"""Max endpoint-to-true-line distance on clean anti-aliased edges."""
NOISY_TOL_PX = 0.5
"""Median endpoint-to-true-line distance with noise sigma 8."""
TAG_TOL_PX = 0.5

CAM = CameraIntrinsics()


def _pt(p: np.ndarray) -> tuple[int, int]:
    return (round(p[0] * (1 << SHIFT)), round(p[1] * (1 << SHIFT)))


def _coverage(verts: np.ndarray, k: int = 8) -> np.ndarray:
    """Exact-to-1/k^2 area coverage (H, W) of a convex polygon (counter-clockwise or not),
    pixel centres at integers, by k x k supersampling: an independent anti-aliased renderer."""
    cov = np.zeros((CAM.height, CAM.width))
    x0, y0 = np.floor(verts.min(axis=0)).astype(int) - 1
    x1, y1 = np.ceil(verts.max(axis=0)).astype(int) + 2
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, CAM.width), min(y1, CAM.height)
    sub = (np.arange(k) + 0.5) / k - 0.5
    xs = (np.arange(x0, x1)[:, None] + sub[None, :]).reshape(-1)
    ys = (np.arange(y0, y1)[:, None] + sub[None, :]).reshape(-1)
    X, Y = np.meshgrid(xs, ys)
    inside = np.ones(X.shape, bool)
    e1, e2 = verts[1] - verts[0], verts[2] - verts[0]
    area = e1[0] * e2[1] - e1[1] * e2[0]
    for a, b in zip(verts, np.roll(verts, -1, axis=0), strict=True):
        side = (b[0] - a[0]) * (Y - a[1]) - (b[1] - a[1]) * (X - a[0])
        inside &= side * np.sign(area) >= 0
    cov[y0:y1, x0:x1] = inside.reshape(y1 - y0, k, x1 - x0, k).mean(axis=(1, 3))
    return cov


def _paint(img: np.ndarray, cov: np.ndarray, level: float) -> np.ndarray:
    return img * (1.0 - cov) + level * cov


def _to_u8(img: np.ndarray) -> np.ndarray:
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def _polygon_image(verts: np.ndarray, fg: int = 40, bg: int = 200) -> np.ndarray:
    return _to_u8(_paint(np.full((CAM.height, CAM.width), float(bg)), _coverage(verts), fg))


def _stripe(a: np.ndarray, b: np.ndarray, width: float) -> np.ndarray:
    d = (b - a) / np.hypot(*(b - a))
    n = np.array([-d[1], d[0]]) * width / 2
    return np.array([a + n, b + n, b - n, a - n])


TRIANGLE = np.array([[320.3, 100.7], [470.9, 361.2], [170.2, 360.6]])


def _edges(verts: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    return [(verts[i], verts[(i + 1) % len(verts)]) for i in range(len(verts))]


def _dist_to_line(pts: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = b - a
    n = np.array([-d[1], d[0]]) / np.hypot(*d)
    return np.abs((pts - a) @ n)


def _best_errors(det: LineDetections, truth: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """For each true edge, the max endpoint distance (px) of the closest detected segment."""
    out = []
    for a, b in truth:
        dist = np.array([_dist_to_line(s, a, b).max() for s in det.segments_px])
        out.append(dist.min() if dist.size else np.inf)
    return np.array(out)


def test_registry_and_interface() -> None:
    names = backend_names()
    assert {"lsd", "apriltag", "edlines"} <= set(names)
    ex = make_extractor("lsd")
    assert isinstance(ex, LineExtractor)
    with pytest.raises(ConfigError):
        make_extractor("hough")
    with pytest.raises(ShapeError):
        ex.detect(np.zeros((10, 10), np.uint8), CAM)
    with pytest.raises(ShapeError):
        ex.detect(np.zeros((CAM.height, CAM.width), np.float32), CAM)  # type: ignore[arg-type]


def test_lsd_subpixel_on_filled_triangle() -> None:
    img = _polygon_image(TRIANGLE)
    det = make_extractor("lsd").detect(img, CAM)
    err = _best_errors(det, _edges(TRIANGLE))
    assert np.all(err < NOISY_TOL_PX), err  # a bogus centre line would be ~5 px off
    assert len(det) == 3  # one segment per edge: no fragments, no duplicates
    # (theta, rho) agree with the truth computed from the normalised vertices
    for a, b in _edges(TRIANGLE):
        s_true = line_from_segment(*normalize(CAM, np.stack([a, b])))
        d = np.abs(wrap_angle(det.lines[:, 0] - s_true[0])) + np.abs(det.lines[:, 1] - s_true[1])
        assert d.min() < 1e-3
    assert np.all((det.scores > 0.5) & (det.scores <= 1.0))


def test_lsd_stripes_give_centre_lines_and_merge_fragments() -> None:
    img = np.full((CAM.height, CAM.width), 210.0)
    truth = [(np.array([60.2, 80.4]), np.array([580.7, 130.1])),
             (np.array([100.5, 420.3]), np.array([300.2, 150.8]))]
    for a, b in truth:
        img = _paint(img, _coverage(_stripe(a, b, 3.0)), 50)
    # a third stripe broken by two small gaps: must come back as one segment
    a3, b3 = np.array([350.0, 300.0]), np.array([600.0, 440.0])
    for f0, f1 in ((0.0, 0.33), (0.36, 0.68), (0.71, 1.0)):
        img = _paint(img, _coverage(_stripe(a3 + f0 * (b3 - a3), a3 + f1 * (b3 - a3), 3.0)), 50)
    img = _to_u8(img)
    det = make_extractor("lsd").detect(img, CAM)
    err = _best_errors(det, [*truth, (a3, b3)])
    assert np.all(err < CLEAN_TOL_PX), err
    assert len(det) == 3, det.segments_px
    longest = det.lengths_px.max()
    assert longest > 0.95 * np.hypot(*(b3 - a3)) or longest > 0.95 * np.hypot(*(truth[0][1]
                                                                                - truth[0][0]))


def test_lsd_noisy_and_blurred() -> None:
    rng = np.random.default_rng(11)
    img = _polygon_image(TRIANGLE).astype(np.float64)
    img = cv2.GaussianBlur(img, (0, 0), 1.2)
    img = np.clip(img + rng.normal(0, 8.0, img.shape), 0, 255).astype(np.uint8)
    det = make_extractor("lsd").detect(img, CAM)
    err = _best_errors(det, _edges(TRIANGLE))
    assert np.median(err) < NOISY_TOL_PX and np.all(err < 1.0), err


def test_lsd_empty_image() -> None:
    det = make_extractor("lsd").detect(np.full((CAM.height, CAM.width), 128, np.uint8), CAM)
    assert len(det) == 0 and det.lines.shape == (0, 2)


def test_edlines_without_contrib_says_what_to_install() -> None:
    if edlines_mod.AVAILABLE:
        det = make_extractor("edlines").detect(_polygon_image(TRIANGLE), CAM)
        assert np.all(_best_errors(det, _edges(TRIANGLE)) < CLEAN_TOL_PX)
    else:
        with pytest.raises(ConfigError, match="opencv-contrib-python-headless"):
            make_extractor("edlines")


def _tag_image(centres: np.ndarray, ids: tuple[int, ...], side: int = 60) -> np.ndarray:
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    img = np.full((CAM.height, CAM.width), 255, np.uint8)
    for c, i in zip(centres, ids, strict=True):
        tag = cv2.aruco.generateImageMarker(dictionary, i, side)
        x0, y0 = int(c[0] - side / 2), int(c[1] - side / 2)
        img[y0:y0 + side, x0:x0 + side] = tag
    return img


def test_apriltag_triangle_through_centres() -> None:
    side = 60
    corners = np.array([[320, 90], [470, 350], [170, 350]], float)  # top-left corners
    # a tag covering pixels x0..x0+side-1 has its centre at x0 + (side - 1) / 2
    centres = corners + side / 2
    img = _tag_image(centres, (0, 1, 2), side)
    true_c = corners + (side - 1) / 2.0
    det = make_extractor("apriltag").detect(img, CAM)
    assert sorted(det.labels.tolist()) == [0, 1, 2]
    for lab, seg in zip(det.labels, det.segments_px, strict=True):
        i, j = ((0, 1), (1, 2), (2, 0))[lab]
        np.testing.assert_allclose(seg, np.stack([true_c[i], true_c[j]]), atol=TAG_TOL_PX)
    # hide tag 2: only the line 0-1 remains
    img2 = img.copy()
    img2[int(corners[2, 1]) - 5:int(corners[2, 1]) + side + 5,
         int(corners[2, 0]) - 5:int(corners[2, 0]) + side + 5] = 255
    det2 = make_extractor("apriltag").detect(img2, CAM)
    assert det2.labels.tolist() == [0]


def test_tag_centre_is_projective_centre() -> None:
    # a square seen in perspective: the diagonals meet at the image of the centre
    H = np.array([[1.0, 0.2, 5.0], [0.1, 0.9, 3.0], [1e-3, 2e-3, 1.0]])
    sq = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    def warp(p: np.ndarray) -> np.ndarray:
        q = np.c_[p, np.ones(len(p))] @ H.T
        return q[:, :2] / q[:, 2:]
    np.testing.assert_allclose(tag_centre(warp(sq)), warp(np.array([[5.0, 5.0]]))[0], atol=1e-9)


def test_edge_beside_a_faint_band_is_not_taken_for_a_stripe() -> None:
    """A dark triangle with a slightly darker band along one edge (a shadow, a patch): the band's
    inner edge is faint and must not pair with the strong outer edge into a bogus centre line."""
    img = _paint(np.full((CAM.height, CAM.width), 200.0), _coverage(TRIANGLE), 40)
    a, b = TRIANGLE[0], TRIANGLE[1]
    inward = TRIANGLE.mean(axis=0) - (a + b) / 2
    inward = inward / np.hypot(*inward) * 10.0
    band = np.array([a + 0.2 * (b - a), b - 0.2 * (b - a), b - 0.2 * (b - a) + inward,
                     a + 0.2 * (b - a) + inward])
    img = _to_u8(_paint(img, _coverage(band), 8))
    det = make_extractor("lsd").detect(img, CAM)
    err = _best_errors(det, _edges(TRIANGLE))
    assert np.all(err < NOISY_TOL_PX), err  # a bogus centre line would be ~5 px off


def test_refine_handles_busy_frames_beyond_remap_limits() -> None:
    """More than 1023 raw segments (32 samples each) exceed cv2.remap's SHRT_MAX map rows."""
    from tdacm.vision.segments import refine_segments

    rng = np.random.default_rng(7)
    img = np.zeros((480, 640), np.uint8)
    for _ in range(400):
        p = rng.integers(0, [640, 480], size=(2, 2))
        cv2.line(img, (int(p[0, 0]), int(p[0, 1])), (int(p[1, 0]), int(p[1, 1])), 255, 1)
    gx = cv2.Sobel(img.astype(np.float32), cv2.CV_32F, 1, 0)
    gy = cv2.Sobel(img.astype(np.float32), cv2.CV_32F, 0, 1)
    segs = rng.uniform([0, 0], [640, 480], size=(1500, 2, 2))
    _, mask = refine_segments(segs, gx, gy)
    assert mask.shape == (1500,)
    # chunking changes nothing: each segment is judged as it is on its own
    assert np.array_equal(mask[:100], refine_segments(segs[:100], gx, gy)[1])
    assert np.array_equal(mask[-100:], refine_segments(segs[-100:], gx, gy)[1])
