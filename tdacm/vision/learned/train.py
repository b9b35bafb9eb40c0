"""Training of the learned line matcher on rendered view pairs (the paper's Gluestick subsection).

``train(config, seed, progress_callback)`` is pure: it renders its own data from ``seed``, trains
on one thread and returns the weights and metrics; it writes nothing, prints nothing and reads no
clock. ``tdacm vision train`` (:mod:`services.cli.vision_train`) calls it and writes the weights
file and its JSON card. The shipped ``weights/line_matcher_v1.pt`` was made with::

    tdacm vision train --seed 0 --out tdacm/vision/learned/weights/line_matcher_v1.pt

(the defaults of :class:`TrainConfig`).

Loss: negative log-likelihood of the ground-truth assignment, the mean over matched pairs plus
``neg_weight`` times the mean over unmatched lines (dustbin), as SuperGlue/GlueStick. Lines
labelled IGNORE are left out (``tdacm.vision.learned.data``).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch

from tdacm.errors import ConfigError
from tdacm.vision.learned.data import (
    IGNORE,
    UNMATCHED,
    Difficulty,
    LabelParams,
    Pair,
    make_pairs,
)
from tdacm.vision.learned.features import FrontEndParams, ImageInputs, collate, prepare
from tdacm.vision.learned.model import LineMatcherNet, ModelConfig, count_parameters, mutual_matches

log = logging.getLogger(__name__)

ProgressCallback = Callable[[str, int, int, dict[str, float]], None]
"""Called as progress(stage, step, total, values); stage is "data", "train" or "val"."""


@dataclass(frozen=True)
class TrainConfig:
    """Everything that defines a training run (stored in the weights card)."""

    model: ModelConfig = field(default_factory=ModelConfig)
    front: FrontEndParams = field(default_factory=FrontEndParams)
    difficulty: Difficulty = field(default_factory=Difficulty)
    label: LabelParams = field(default_factory=LabelParams)
    source: str = "mixed"
    pairs_per_scene: int = 3
    n_train_pairs: int = 720
    n_val_pairs: int = 60
    iterations: int = 700
    batch_size: int = 8
    lr: float = 2e-3
    weight_decay: float = 1e-4
    neg_weight: float = 0.5
    match_threshold: float = 0.2
    min_lines: int = 2

    def __post_init__(self) -> None:
        if self.iterations < 1 or self.batch_size < 1 or self.n_train_pairs < 1:
            raise ConfigError("iterations, batch_size and n_train_pairs must be >= 1")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class TrainResult:
    state_dict: dict[str, torch.Tensor]
    metrics: dict[str, Any]
    config: TrainConfig


def assignment_loss(
    log_assign: torch.Tensor, labels0: torch.Tensor, labels1: torch.Tensor, neg_weight: float
) -> tuple[torch.Tensor, dict[str, float]]:
    """NLL of the ground truth: mean over matches + neg_weight * mean over dustbin lines.

    log_assign: (B, L0+1, L1+1); labels0 (B, L0), labels1 (B, L1): match index, UNMATCHED or
    IGNORE.
    """
    L0p1, L1p1 = log_assign.shape[1:]
    L0, L1 = L0p1 - 1, L1p1 - 1
    pos = labels0 >= 0
    b_idx, i_idx = torch.nonzero(pos, as_tuple=True)
    lp = log_assign[b_idx, i_idx, labels0[b_idx, i_idx]]
    neg0 = log_assign[:, :L0, L1][labels0 == UNMATCHED]
    neg1 = log_assign[:, L0, :L1][labels1 == UNMATCHED]
    neg = torch.cat((neg0, neg1))
    zero = log_assign.sum() * 0.0
    l_pos = -lp.mean() if lp.numel() else zero
    l_neg = -neg.mean() if neg.numel() else zero
    loss = l_pos + neg_weight * l_neg
    vals = {"loss": float(loss.detach()), "loss_pos": float(l_pos.detach()),
            "loss_neg": float(l_neg.detach())}
    return loss, vals


def match_counts(
    matches0: np.ndarray, labels0: np.ndarray
) -> tuple[int, int, int]:
    """(true positives, predicted matches counted, ground-truth matches) of one pair.

    A predicted match of a line labelled IGNORE is not counted (neither right nor wrong).
    """
    counted = (matches0 >= 0) & (labels0 != IGNORE)
    tp = int(np.sum(counted & (matches0 == labels0)))
    return tp, int(np.sum(counted)), int(np.sum(labels0 >= 0))


@torch.inference_mode()
def evaluate_samples(
    model: LineMatcherNet, samples: list[Sample], threshold: float
) -> dict[str, float]:
    """Precision and recall of mutual-argmax matches over labelled samples, and their loss."""
    model.eval()
    tp = npred = ngt = 0
    losses = []
    for q in samples:
        batch = _sample_batch([q])
        out = model(batch, q.inp0.size_hw)
        loss, _ = assignment_loss(out["log_assign"], batch["labels0"], batch["labels1"], 0.5)
        losses.append(float(loss))
        m0, _ = mutual_matches(out["log_assign"][0], threshold)
        a, b, c = match_counts(m0.numpy()[: len(q.labels0)], q.labels0)
        tp, npred, ngt = tp + a, npred + b, ngt + c
    return {
        "precision": tp / max(npred, 1),
        "recall": tp / max(ngt, 1),
        "n_gt_matches": ngt,
        "n_predicted": npred,
        "val_loss": float(np.mean(losses)) if losses else float("nan"),
    }


@dataclass(frozen=True)
class Sample:
    """What training keeps of a pair: both images' network inputs and the labels."""

    inp0: ImageInputs
    inp1: ImageInputs
    labels0: np.ndarray
    labels1: np.ndarray


def render_pairs(
    config: TrainConfig, rng: np.random.Generator, n: int, stage: str,
    progress: ProgressCallback | None, keep_views: bool = False,
) -> list[Pair] | list[Sample]:
    """``n`` labelled pairs with at least ``min_lines`` lines per view, ``pairs_per_scene`` per
    scene; as compact :class:`Sample` unless ``keep_views``."""
    out: list = []
    tries = 0
    while len(out) < n:
        tries += 1
        k = min(config.pairs_per_scene, n - len(out))
        for p in make_pairs(rng, config.difficulty, config.front, config.label, config.source, k):
            if len(p.seg0) < config.min_lines or len(p.seg1) < config.min_lines:
                continue
            if keep_views:
                out.append(p)
            else:
                out.append(Sample(prepare(p.view0.image, p.seg0, config.front),
                                  prepare(p.view1.image, p.seg1, config.front),
                                  p.labels0, p.labels1))
        if progress is not None:
            progress(stage, min(len(out), n), n, {})
        if tries > 10 * n:
            raise ConfigError(f"could not render {n} usable pairs in {tries} scenes")
    return out[:n]


def _sample_batch(samples: list[Sample]) -> dict[str, torch.Tensor]:
    a = collate([q.inp0 for q in samples])
    b = collate([q.inp1 for q in samples])
    batch = {k + "0": v for k, v in a.items()} | {k + "1": v for k, v in b.items()}
    L0, L1 = batch["seg0"].shape[1], batch["seg1"].shape[1]
    lab0 = torch.full((len(samples), L0), IGNORE, dtype=torch.long)
    lab1 = torch.full((len(samples), L1), IGNORE, dtype=torch.long)
    for i, q in enumerate(samples):
        lab0[i, : len(q.labels0)] = torch.from_numpy(q.labels0)
        lab1[i, : len(q.labels1)] = torch.from_numpy(q.labels1)
    batch["labels0"] = lab0
    batch["labels1"] = lab1
    return batch


def train(
    config: TrainConfig, seed: int = 0, progress_callback: ProgressCallback | None = None
) -> TrainResult:
    """Render data from ``seed``, train, validate on held-out pairs; returns weights + metrics."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    val_rng = np.random.default_rng([seed, 7919])
    train_set = render_pairs(config, rng, config.n_train_pairs, "data", progress_callback)
    val_set = render_pairs(config, val_rng, config.n_val_pairs, "data_val", progress_callback)
    model = LineMatcherNet(config.model)
    opt = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    sched = torch.optim.lr_scheduler.OneCycleLR(
        opt, max_lr=config.lr, total_steps=config.iterations, pct_start=0.1
    )
    history: list[dict[str, float]] = []
    n = len(train_set)
    order = rng.permutation(n)
    pos = 0
    model.train()
    for it in range(config.iterations):
        if pos + config.batch_size > n:
            order = rng.permutation(n)
            pos = 0
        idx = order[pos : pos + config.batch_size]
        pos += config.batch_size
        chosen: list[Sample] = [train_set[i] for i in idx]  # type: ignore[misc]
        # augmentation: either view may be the reference
        chosen = [
            Sample(q.inp1, q.inp0, q.labels1, q.labels0) if rng.random() < 0.5 else q
            for q in chosen
        ]
        batch = _sample_batch(chosen)
        out = model(batch, chosen[0].inp0.size_hw)
        loss, vals = assignment_loss(
            out["log_assign"], batch["labels0"], batch["labels1"], config.neg_weight
        )
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        sched.step()
        history.append(vals)
        if progress_callback is not None:
            progress_callback("train", it + 1, config.iterations, vals)
    val = evaluate_samples(model, val_set, config.match_threshold)  # type: ignore[arg-type]
    k = max(1, min(50, len(history) // 10))
    metrics: dict[str, Any] = {
        "seed": seed,
        "parameters": count_parameters(model),
        "train_loss_first": float(np.mean([h["loss"] for h in history[:k]])),
        "train_loss_last": float(np.mean([h["loss"] for h in history[-k:]])),
        "val": val,
        "n_train_pairs": len(train_set),
        "n_val_pairs": len(val_set),
    }
    model.eval()
    state = {k2: v.detach().clone() for k2, v in model.state_dict().items()}
    return TrainResult(state, metrics, config)
