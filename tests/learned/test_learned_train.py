"""Training: the ground truth is geometrically right, and a few iterations reduce the loss."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import torch

from services.cli.vision_train import main
from tdacm.vision.learned.data import (
    IGNORE,
    UNMATCHED,
    Difficulty,
    LabelParams,
    backproject_to_plane,
    make_pairs,
    project,
)
from tdacm.vision.learned.features import FrontEndParams
from tdacm.vision.learned.model import ModelConfig
from tdacm.vision.learned.train import TrainConfig, assignment_loss, train

LINE_TOL_PX = 2.5
"""A matched detection mapped into the other view lies this close to its partner's line (px):
the offset tolerance of the labels (1 px per view) plus the angle tolerance over the segment."""


def test_labels_agree_with_the_wall_homography() -> None:
    """Independent check of label_pair: map each matched detection of view 0 through the wall
    plane into view 1; it must lie on the partner's line, and every label is in range."""
    rng = np.random.default_rng(11)
    pairs = make_pairs(rng, Difficulty(), FrontEndParams(), LabelParams(), "renderer", 3)
    n_checked = 0
    for p in pairs:
        assert np.all((p.labels0 >= IGNORE) & (p.labels0 < len(p.seg1)))
        for i, j in enumerate(p.labels0):
            if j < 0:
                continue
            assert p.labels1[j] == i
            Pw = backproject_to_plane(p.view0.K, p.view0.T_w_cam, p.seg0[i], p.view0.plane_w)
            uv, _ = project(p.view1.K, p.view1.T_w_cam, Pw)
            a, b = p.seg1[j]
            n = np.array([-(b - a)[1], (b - a)[0]]) / np.linalg.norm(b - a)
            assert np.all(np.abs((uv - a) @ n) < LINE_TOL_PX)
            n_checked += 1
        assert np.sum(p.labels0 == UNMATCHED) + np.sum(p.labels0 >= 0) > 0
    assert n_checked >= 5


def _tiny_config() -> TrainConfig:
    return TrainConfig(
        model=ModelConfig(dim=16, heads=2, n_layers=1, n_line_samples=4, c4=8, c8=16),
        n_train_pairs=4, n_val_pairs=1, iterations=30, batch_size=2, lr=5e-3,
        source="standin", pairs_per_scene=3,
    )


def test_tiny_training_reduces_the_loss() -> None:
    torch.set_num_threads(1)
    res = train(_tiny_config(), seed=3)
    m = res.metrics
    assert m["train_loss_last"] < 0.8 * m["train_loss_first"]
    assert set(res.state_dict) and all(torch.isfinite(v).all() for v in res.state_dict.values())


def test_training_is_deterministic() -> None:
    """Same config and seed, same weights, bit for bit (what makes the shipped recipe
    reproducible with ``tdacm vision train --seed 0``)."""
    torch.set_num_threads(1)
    cfg = dataclasses.replace(_tiny_config(), iterations=4, n_train_pairs=2)
    a = train(cfg, seed=5).state_dict
    b = train(cfg, seed=5).state_dict
    assert a.keys() == b.keys()
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_assignment_loss_is_zero_for_the_true_assignment() -> None:
    la = torch.full((1, 3, 3), -50.0)
    la[0, 0, 1] = 0.0  # line 0 -> line 1
    la[0, 1, 2] = 0.0  # line 1 -> dustbin
    la[0, 2, 0] = 0.0  # dustbin row -> line 0 of image 1
    loss, _ = assignment_loss(la, torch.tensor([[1, UNMATCHED]]),
                              torch.tensor([[UNMATCHED, 0]]), 0.5)
    assert abs(float(loss)) < 1e-6
    loss2, _ = assignment_loss(la, torch.tensor([[0, UNMATCHED]]),
                               torch.tensor([[0, IGNORE]]), 0.5)
    assert float(loss2) > 10.0


def test_cli_writes_weights_and_card(tmp_path) -> None:
    out = tmp_path / "w.pt"
    rc = main(["--seed", "1", "--out", str(out), "--iterations", "2", "--pairs", "2",
               "--val-pairs", "1", "--batch-size", "1", "--source", "standin"])
    assert rc == 0
    payload = torch.load(out, weights_only=True)
    card = json.loads(out.with_suffix(".json").read_text())
    assert card["seed"] == 1 and card["config"]["iterations"] == 2
    n = sum(v.numel() for v in payload["state_dict"].values())
    assert card["parameters"] == n
