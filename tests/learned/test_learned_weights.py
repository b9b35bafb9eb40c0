"""The shipped weights: file, card, determinism, and matching on held-out rendered sequences."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from tdacm.camera import CameraIntrinsics
from tdacm.errors import ConfigError
from tdacm.vision.extractor import make_extractor
from tdacm.vision.learned.evaluate import CONDITIONS, evaluate_condition, make_sequence
from tdacm.vision.learned.features import detect_segments
from tdacm.vision.learned.matcher import SHIPPED_WEIGHTS, LearnedLineMatcher, load_weights
from tdacm.vision.learned.model import count_parameters
from tdacm.vision.pipeline import LinePipeline

MAX_WEIGHTS_BYTES = 4 * 1024 * 1024
"""'A few MB at most'."""
HELD_OUT_SEED = 777_001
"""Seed of the held-out sequences of this test (training draws from seed 0)."""
MIN_PRECISION = 0.55
MIN_RECALL = 0.8
"""Thresholds on this test's 6 frames of the 'hard' condition (distractors, occlusion,
illumination change, blur, noise), where the shipped weights give P 0.63, R 0.96 and the
classical one-shot matcher less; benchmarks/learned_matcher.py measures 40 frames per condition."""


@pytest.fixture(scope="module")
def matcher() -> LearnedLineMatcher:
    torch.set_num_threads(1)
    return LearnedLineMatcher()


def test_weights_file_and_card() -> None:
    assert SHIPPED_WEIGHTS.stat().st_size < MAX_WEIGHTS_BYTES
    payload = load_weights()
    card = json.loads(SHIPPED_WEIGHTS.with_suffix(".json").read_text())
    m = LearnedLineMatcher(payload)
    assert card["parameters"] == count_parameters(m.net)
    assert card["config"]["model"] == payload["model_config"]
    assert card["seed"] == 0
    for key in ("architecture", "training_data", "training_time_s", "metrics", "command"):
        assert key in card


def test_other_weights_path_and_bad_file(tmp_path) -> None:
    with pytest.raises(ConfigError):
        LearnedLineMatcher(tmp_path / "missing.pt")
    bad = tmp_path / "bad.pt"
    torch.save({"format": "something-else"}, bad)
    with pytest.raises(ConfigError):
        LearnedLineMatcher(bad)


def test_deterministic_matches(matcher: LearnedLineMatcher) -> None:
    seq = make_sequence(np.random.default_rng(HELD_OUT_SEED + 1), CONDITIONS["hard"], 1)
    seg_ref = detect_segments(seq.reference.image, matcher.front)
    seg = detect_segments(seq.frames[0].image, matcher.front)
    a = matcher.match_pair(seq.reference.image, seg_ref, seq.frames[0].image, seg)
    b = matcher.match_pair(seq.reference.image, seg_ref, seq.frames[0].image, seg)
    np.testing.assert_array_equal(a.ref_to_cur, b.ref_to_cur)
    np.testing.assert_array_equal(a.scores, b.scores)


def test_held_out_hard_sequences(matcher: LearnedLineMatcher) -> None:
    res = evaluate_condition(matcher, CONDITIONS["hard"], HELD_OUT_SEED, n_sequences=3,
                             n_frames=2)
    learned = res["learned"]["all"]
    classical = res["classical"]["all"]
    assert learned["truth"] >= 10
    assert learned["precision"] >= MIN_PRECISION, res
    assert learned["recall"] >= MIN_RECALL, res

    def f1(r: dict[str, float]) -> float:
        return 2 * r["precision"] * r["recall"] / max(r["precision"] + r["recall"], 1e-9)

    assert f1(learned) > f1(classical), res


def test_learned_backend_in_the_pipeline() -> None:
    """The ``learned`` backend through the shared LinePipeline: a frame of the reference's own
    scene gets the reference's target lines back, with their ids."""
    cam = CameraIntrinsics()
    seq = make_sequence(np.random.default_rng(HELD_OUT_SEED + 2), CONDITIONS["clean"], 1)
    pipe = LinePipeline("learned", cam)
    assert pipe.learned
    ref = pipe.set_reference_image(seq.reference.image)
    assert len(ref) >= 3
    out = pipe.process(seq.frames[0].image)
    assert len(out.matched) >= 3
    assert out.matched.backend == "learned"
    assert make_extractor("learned").name == "learned"
