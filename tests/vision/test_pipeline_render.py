"""Pipeline and CLI on rendered images with ground truth (tdacm.render)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from services.cli import vision as vision_cli
from tdacm.camera import CameraIntrinsics
from tdacm.lines import feature_error
from tdacm.render import line_truth, look_at, render
from tdacm.scene import RenderEffects, SceneParams, build_scene
from tdacm.vision.pipeline import LinePipeline

CAM = CameraIntrinsics()
LINE_TOL = 2e-3
"""(theta rad, rho normalised) agreement with the truth: ~1 px at this focal length."""
T_REF = look_at([0.0, -0.4, 1.0], [0.0, 0.0, 1.0])
T_CUR = look_at([0.03, -0.45, 1.02], [0.01, 0.0, 1.0], [0.05, 0.0, 1.0])


@pytest.mark.parametrize("style", ["filled", "outline"])
def test_lsd_pipeline_matches_truth_with_distractors(style: str) -> None:
    rng = np.random.default_rng(40)
    scene = build_scene(SceneParams(triangle_style=style, distractor_lines=6,
                                    effects=RenderEffects(noise_sigma=3.0)), rng)
    pipe = LinePipeline("lsd", CAM)
    ref_img = render(scene, CAM, T_REF, rng)
    det = pipe.detect(ref_img)
    truth_ref = line_truth(scene, CAM, T_REF)
    # servo on the detections that are the triangle's edges (as a user would pick them)
    keep = [int(np.argmin(np.abs(feature_error(np.repeat(t[None], len(det), 0), det.lines))
                          .sum(axis=1))) for t in truth_ref.lines]
    pipe.set_reference_image(ref_img, keep=keep)
    fr = pipe.process(render(scene, CAM, T_CUR, rng))
    truth = line_truth(scene, CAM, T_CUR)
    assert fr.matched.present.all()
    for k, lid in enumerate(fr.matched.ids):
        i = keep.index(int(lid))
        np.testing.assert_allclose(feature_error(truth.lines[i], fr.matched.lines[k]), 0,
                                   atol=LINE_TOL)


def test_cli_detect_prints_json_lines(tmp_path, capsys) -> None:
    scene = build_scene(SceneParams(tags=True, triangle_style="none"))
    ref = tmp_path / "ref.png"
    cur = tmp_path / "cur.png"
    cv2.imwrite(str(ref), render(scene, CAM, T_REF))
    cv2.imwrite(str(cur), render(scene, CAM, T_CUR))
    rc = vision_cli.main(["detect", str(cur), "--backend", "apriltag", "--reference", str(ref)])
    assert rc == 0
    recs = [json.loads(s) for s in capsys.readouterr().out.splitlines()]
    assert sorted(r["reference_id"] for r in recs) == [0, 1, 2]
    truth = line_truth(scene, CAM, T_CUR)
    for r in recs:
        assert set(r) == {"theta", "rho", "endpoints_px", "score", "reference_id"}
        i = r["reference_id"]
        np.testing.assert_allclose(feature_error(truth.lines[i], [r["theta"], r["rho"]]), 0,
                                   atol=LINE_TOL)
    assert vision_cli.main(["detect", str(tmp_path / "missing.png")]) == 2


def test_learned_backend_plugs_into_the_pipeline(tmp_path) -> None:
    """The learned matcher's interface (set_reference / match -> ref_to_cur) drives the same
    tracker: with untrained weights the matches are arbitrary, but every reported id must be a
    reference id, carry the matched detection's line, and the presence mask must agree."""
    import torch

    from tdacm.vision.learned.features import FrontEndParams
    from tdacm.vision.learned.matcher import weights_payload
    from tdacm.vision.learned.model import LineMatcherNet, ModelConfig

    torch.manual_seed(0)
    net = LineMatcherNet(ModelConfig())
    path = tmp_path / "untrained.pt"
    torch.save(weights_payload(net.state_dict(), ModelConfig(), FrontEndParams()), path)
    rng = np.random.default_rng(41)
    scene = build_scene(SceneParams(distractor_lines=4), rng)
    pipe = LinePipeline("learned", CAM, weights=str(path), threshold=0.0)
    ref = pipe.set_reference_image(render(scene, CAM, T_REF), keep=[0, 1, 2])
    assert ref.ids.tolist() == [0, 1, 2] and ref.by_label
    for _ in range(2):
        fr = pipe.process(render(scene, CAM, T_CUR))
        m = fr.matched
        assert set(m.ids.tolist()) <= {0, 1, 2}
        assert m.present.tolist() == [i in m.ids for i in (0, 1, 2)]
        for k, j in enumerate(m.det_index):
            np.testing.assert_allclose(feature_error(fr.detections.lines[j], m.lines[k]), 0,
                                       atol=1e-12)
