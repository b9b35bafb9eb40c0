"""``tdacm vision train``: train the learned line matcher (:func:`tdacm.vision.learned.train.train`,
pure) and write the weights file and its JSON card; the timing, progress bars and files are here,
in the launcher, and not in the core.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import torch

from tdacm.vision.learned.data import SOURCES
from tdacm.vision.learned.matcher import weights_payload
from tdacm.vision.learned.train import TrainConfig, train


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="tdacm vision train", description="Train the learned line matcher on rendered pairs."
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, required=True,
                    help="weights file (.pt); a .json card is written beside it")
    ap.add_argument("--iterations", type=int, default=None)
    ap.add_argument("--pairs", type=int, default=None, help="training pairs rendered")
    ap.add_argument("--val-pairs", type=int, default=None)
    ap.add_argument("--batch-size", type=int, default=None)
    ap.add_argument("--source", choices=list(SOURCES), default=None)
    ap.add_argument("--threads", type=int, default=1)
    return ap


def main(argv: list[str] | None = None) -> int:
    """``tdacm vision train``: train and write ``--out`` (state dict) and its ``.json`` card."""
    from tqdm import tqdm

    args = _parser().parse_args(argv)
    torch.set_num_threads(args.threads)
    cfg = TrainConfig()
    over: dict[str, Any] = {}
    if args.iterations is not None:
        over["iterations"] = args.iterations
    if args.pairs is not None:
        over["n_train_pairs"] = args.pairs
    if args.val_pairs is not None:
        over["n_val_pairs"] = args.val_pairs
    if args.batch_size is not None:
        over["batch_size"] = args.batch_size
    if args.source is not None:
        over["source"] = args.source
    if over:
        cfg = _replace(cfg, over)
    bars: dict[str, tqdm] = {}

    def progress(stage: str, step: int, total: int, vals: dict[str, float]) -> None:
        if stage not in bars:
            bars[stage] = tqdm(total=total, desc=stage, file=sys.stderr, leave=True)
        bar = bars[stage]
        bar.update(step - bar.n)
        if vals and step % 20 == 0:
            bar.set_postfix(loss=f"{vals['loss']:.3f}")

    t0 = time.perf_counter()
    res = train(cfg, args.seed, progress)
    for bar in bars.values():
        bar.close()
    elapsed = time.perf_counter() - t0
    out: Path = args.out
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.save(weights_payload(res.state_dict, cfg.model, cfg.front), out)
    card = {
        "name": out.stem,
        "architecture": "GlueStick-style line matcher: tiny CNN encoder (stride 4/8 maps at "
        "half resolution) -> keypoint + line-endpoint nodes -> n_layers x [self-attention, line "
        "message passing, cross-attention] -> line embeddings -> dual-softmax/Sinkhorn with "
        "dustbin (tdacm/vision/learned/model.py)",
        "config": res.config.to_dict(),
        "parameters": res.metrics["parameters"],
        "file_bytes": out.stat().st_size,
        "training_data": "rendered view pairs (tdacm/vision/learned/data.py, source="
        f"{res.config.source}): textured planar wall, 0.2 m target triangle, distractor "
        "lines (half parallel to the target edges), occluders, shadows, illumination gain and "
        "gradient, blur, noise, viewpoint change; labels from the known 3D lines",
        "detector": _detector_params(),
        "seed": args.seed,
        "threads": args.threads,
        "training_time_s": round(elapsed, 1),
        "command": "tdacm vision train " + " ".join(argv if argv is not None else sys.argv[1:]),
        "torch": torch.__version__,
        "metrics": res.metrics,
    }
    out.with_suffix(".json").write_text(json.dumps(card, indent=2) + "\n")
    print(json.dumps({"weights": str(out), "training_time_s": card["training_time_s"],
                      "metrics": res.metrics}))
    return 0


def _detector_params() -> dict[str, Any]:
    """The ``lsd`` backend's parameters the data were detected with (the network's input
    distribution depends on them)."""
    from tdacm.vision.lsd import LsdParams

    return asdict(LsdParams())


def _replace(cfg: TrainConfig, over: dict[str, Any]) -> TrainConfig:
    return dataclasses.replace(cfg, **over)


if __name__ == "__main__":
    raise SystemExit(main())
