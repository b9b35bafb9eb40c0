"""Matching detections to the reference and tracking ids across frames (synthetic detections)."""

from __future__ import annotations

import numpy as np

from tdacm.camera import CameraIntrinsics
from tdacm.lines import feature_error
from tdacm.vision import detections_from_segments
from tdacm.vision.matching import Reference, match_to_reference
from tdacm.vision.tracking import LineTracker

CAM = CameraIntrinsics()
TRI_PX = np.array([[320.0, 100.0], [470.0, 360.0], [170.0, 360.0]])
LINE_TOL = 1e-9


def _tri_segments(verts: np.ndarray) -> np.ndarray:
    return np.stack([np.stack([verts[i], verts[(i + 1) % 3]]) for i in range(3)])


def _similarity(seg: np.ndarray, angle: float, shift: np.ndarray, scale: float = 1.0) -> np.ndarray:
    centre = np.array([320.0, 240.0])
    c, s = np.cos(angle), np.sin(angle)
    R = np.array([[c, -s], [s, c]]) * scale
    return (seg - centre) @ R.T + centre + shift


def _det(seg: np.ndarray, labels: np.ndarray | None = None):
    return detections_from_segments(seg, np.ones(len(seg)), CAM, "test", labels)


def test_one_shot_match_with_distractors_shuffle_and_flipped_endpoints() -> None:
    rng = np.random.default_rng(1)
    ref = Reference.from_detections(_det(_tri_segments(TRI_PX)))
    cur = _similarity(_tri_segments(TRI_PX), 0.08, np.array([12.0, -9.0]), 1.05)
    cur[1] = cur[1][::-1]  # endpoints in the other order
    distract = np.array([[[30.0, 40.0], [90.0, 400.0]], [[500.0, 20.0], [630.0, 60.0]],
                         [[200.0, 450.0], [260.0, 452.0]]])
    allseg = np.concatenate([cur, distract])
    order = rng.permutation(len(allseg))
    m = match_to_reference(ref, _det(allseg[order]))
    assert m.ids.tolist() == [0, 1, 2]
    assert m.present.all() and m.n_reference == 3
    truth = _det(cur).lines
    np.testing.assert_allclose(feature_error(truth, m.lines), 0, atol=LINE_TOL)
    # on the reference branch: error to s_d is small, no pi jumps
    assert np.max(np.abs(feature_error(ref.s_d(), m.s))) < 0.2


def test_lost_line_changes_n_and_presence() -> None:
    ref = Reference.from_detections(_det(_tri_segments(TRI_PX)))
    cur = _tri_segments(TRI_PX)[[0, 2]]
    m = match_to_reference(ref, _det(cur))
    assert m.ids.tolist() == [0, 2]
    assert m.present.tolist() == [True, False, True]
    assert m.s.shape == (4,)
    np.testing.assert_allclose(m.s, ref.s_d([0, 2]), atol=LINE_TOL)


def test_reference_from_given_features() -> None:
    s_d = _det(_tri_segments(TRI_PX)).lines.reshape(-1)
    ref = Reference.from_features(s_d, ids=[10, 11, 12])
    m = match_to_reference(ref, _det(_similarity(_tri_segments(TRI_PX), 0.05, np.zeros(2))))
    assert m.ids.tolist() == [10, 11, 12]


def test_labels_match_by_identity() -> None:
    ref = Reference.from_detections(_det(_tri_segments(TRI_PX), np.array([0, 1, 2])))
    # far from the reference geometrically, but the labels say which is which
    cur = _similarity(_tri_segments(TRI_PX), 2.0, np.array([40.0, 10.0]))
    m = match_to_reference(ref, _det(cur[[2, 0]], np.array([2, 0])))
    assert m.ids.tolist() == [0, 2]


def test_tracking_keeps_ids_through_large_motion_dropouts_and_distractors() -> None:
    rng = np.random.default_rng(2)
    base = _tri_segments(TRI_PX)
    ref = Reference.from_detections(_det(base))
    tracker = LineTracker(ref)
    n_frames = 60
    wrong = 0
    for k in range(n_frames):
        # rotates by 1.8 rad in total: far beyond the reference gate (0.35 rad)
        seg = _similarity(base, 0.03 * k, np.array([1.5 * k, -0.5 * k]) * 0.5, 1 + 0.004 * k)
        seg = seg + rng.normal(0, 0.3, seg.shape)
        keep = np.ones(3, bool)
        if 20 <= k < 24:
            keep[1] = False  # line 1 lost for 4 frames
        if k % 7 == 3:
            keep[0] = False
        ids_true = np.flatnonzero(keep)
        distract = rng.uniform(0, 640, (2, 2, 2)) * [1.0, 0.75]
        allseg = np.concatenate([seg[keep], distract])
        perm = rng.permutation(len(allseg))
        m = tracker.update(_det(allseg[perm]))
        truth = _det(seg[keep]).lines
        present_ids = m.ids.tolist()
        if present_ids != ids_true.tolist():
            wrong += 1
            continue
        np.testing.assert_allclose(feature_error(truth, m.lines), 0, atol=LINE_TOL)
        np.testing.assert_array_equal(m.present, keep)
    assert wrong == 0
    # continuity: theta followed the image rotation (-1.77 rad on screen) without pi jumps
    row = int(np.flatnonzero(m.ids == 2)[0])
    assert abs(m.lines[row, 0] - (ref.lines[2, 0] - 0.03 * (n_frames - 1))) < 0.01


def test_one_shot_fails_where_tracking_is_needed() -> None:
    """Control: the same large rotation defeats the gated one-shot match (so the tracking test
    above tests the tracker, not the gates)."""
    base = _tri_segments(TRI_PX)
    ref = Reference.from_detections(_det(base))
    m = match_to_reference(ref, _det(_similarity(base, 0.03 * 59, np.zeros(2))))
    assert len(m) < 3 or m.ids.tolist() != [0, 1, 2] or not np.allclose(
        feature_error(_det(_similarity(base, 0.03 * 59, np.zeros(2))).lines, m.lines), 0)


def test_acquisition_finds_a_rotated_scaled_reference_among_distractors() -> None:
    from tdacm.vision.acquisition import acquire

    rng = np.random.default_rng(3)
    base = _tri_segments(TRI_PX)
    ref = Reference.from_detections(_det(base))
    for angle in (0.5, -0.9):
        cur = _similarity(base, angle, np.array([25.0, -15.0]), 0.8)
        distract = rng.uniform(0, 640, (6, 2, 2)) * [1.0, 0.75]
        allseg = np.concatenate([cur, distract])
        perm = rng.permutation(len(allseg))
        pairs, beta = acquire(ref, _det(allseg[perm]))
        got = {a: int(perm[b]) for a, b in pairs}
        assert got == {0: 0, 1: 1, 2: 2}
        # image rotation by +angle (y down) turns theta by -angle: beta = angle
        assert abs(beta - angle) < 0.05
        # the per-line gated match alone cannot do this (control)
        m = match_to_reference(ref, _det(allseg[perm]))
        assert {int(i): int(perm[j]) for i, j in zip(m.ids, m.det_index, strict=True)} != got
        # and the tracker acquires with it on its first frame
        mt = LineTracker(ref).update(_det(allseg[perm]))
        assert {int(i): int(perm[j]) for i, j in zip(mt.ids, mt.det_index, strict=True)} == got
