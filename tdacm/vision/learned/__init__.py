"""``learned`` line backend: a small GlueStick-style deep line matcher (the paper's Gluestick
subsection).

* :mod:`~tdacm.vision.learned.model`: the network (tiny CNN encoder, graph network with self-,
  line- and cross-attention layers, dual-softmax / Sinkhorn assignment with a dustbin).
* :mod:`~tdacm.vision.learned.features`: LSD segments (shared with the classical path),
  keypoints, input tensors.
* :mod:`~tdacm.vision.learned.matcher`: weights loading and matching against a reference.
* :mod:`~tdacm.vision.learned.data` and :mod:`~tdacm.vision.learned.train`: rendered training
  pairs with ground truth from the known 3D lines, and ``tdacm vision train``.

torch is imported only when a learned extractor is built.
"""

from __future__ import annotations

from typing import Any

from tdacm.vision.extractor import LineExtractor, register_backend


def _make(**params: Any) -> LineExtractor:
    from tdacm.vision.learned.extractor import LearnedExtractor

    return LearnedExtractor(**params)


register_backend("learned", _make)
