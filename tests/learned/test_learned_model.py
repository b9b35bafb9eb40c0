"""Properties of the learned line matcher's network and assignment layers (random weights)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tdacm.errors import ConfigError, ShapeError
from tdacm.vision.learned.features import FrontEndParams, ImageInputs, collate
from tdacm.vision.learned.model import (
    LineMatcherNet,
    ModelConfig,
    log_dual_softmax,
    log_sinkhorn,
    mutual_matches,
)

ATOL = 1e-5
"""Float32 agreement of two computations of the same quantity."""
SINKHORN_ATOL = 1e-4
"""Marginal error of log-domain Sinkhorn after SINKHORN_ITERS iterations on small problems."""
SINKHORN_ITERS = 200

SIZE_HW = (480, 640)
FRONT = FrontEndParams()


def _net(assignment: str = "dual_softmax", seed: int = 0) -> LineMatcherNet:
    torch.manual_seed(seed)
    return LineMatcherNet(ModelConfig(dim=32, heads=4, n_layers=2, assignment=assignment)).eval()


def _image_inputs(rng: np.random.Generator, n_lines: int, n_kp: int) -> ImageInputs:
    small = (rng.random((240, 320)) * 255).astype(np.uint8)
    p1 = rng.uniform([0, 0], [640, 480], (n_lines, 2))
    ang = rng.uniform(0, np.pi, n_lines)
    p2 = p1 + rng.uniform(30, 200, (n_lines, 1)) * np.stack([np.cos(ang), np.sin(ang)], 1)
    seg = np.stack([p1, p2], 1)
    kp = rng.uniform([0, 0], [640, 480], (n_kp, 2))
    return ImageInputs(small, kp, seg, SIZE_HW)


def _batch(a: list[ImageInputs], b: list[ImageInputs]) -> dict[str, torch.Tensor]:
    x, y = collate(a), collate(b)
    return {k + "0": v for k, v in x.items()} | {k + "1": v for k, v in y.items()}


def _forward(net: LineMatcherNet, a: ImageInputs, b: ImageInputs) -> torch.Tensor:
    with torch.inference_mode():
        return net(_batch([a], [b]), SIZE_HW)["log_assign"][0]


@pytest.mark.parametrize("assignment", ["dual_softmax", "sinkhorn"])
def test_shapes_and_probabilities(assignment: str) -> None:
    rng = np.random.default_rng(1)
    net = _net(assignment)
    la = _forward(net, _image_inputs(rng, 7, 5), _image_inputs(rng, 9, 4))
    assert la.shape == (8, 10)
    P = la.exp()
    assert torch.all(torch.isfinite(la))
    # every real row and column (dustbin included) carries at most unit mass
    assert torch.all(P[:-1].sum(1) <= 1.0 + SINKHORN_ATOL)
    assert torch.all(P[:, :-1].sum(0) <= 1.0 + SINKHORN_ATOL)


@pytest.mark.parametrize("assignment", ["dual_softmax", "sinkhorn"])
def test_permutation_equivariance_and_endpoint_order(assignment: str) -> None:
    """Permuting lines permutes the assignment; keypoint order and endpoint order do not matter."""
    rng = np.random.default_rng(2)
    net = _net(assignment)
    a, b = _image_inputs(rng, 6, 5), _image_inputs(rng, 8, 6)
    la = _forward(net, a, b)
    p0, p1 = rng.permutation(6), rng.permutation(8)
    flip = rng.random(8) < 0.5
    seg_b = b.seg[p1].copy()
    seg_b[flip] = seg_b[flip][:, ::-1]
    a2 = ImageInputs(a.small, a.kp[rng.permutation(5)], a.seg[p0], SIZE_HW)
    b2 = ImageInputs(b.small, b.kp[::-1].copy(), seg_b, SIZE_HW)
    la2 = _forward(net, a2, b2)
    expect = la[:-1, :-1][p0][:, p1]
    torch.testing.assert_close(la2[:-1, :-1], expect, atol=ATOL, rtol=0)
    torch.testing.assert_close(la2[:-1, -1], la[:-1, -1][p0], atol=ATOL, rtol=0)
    torch.testing.assert_close(la2[-1, :-1], la[-1, :-1][p1], atol=ATOL, rtol=0)


def test_padded_batch_equals_single_pairs() -> None:
    """Masks make padding invisible: a padded batch gives each pair's own result."""
    rng = np.random.default_rng(3)
    net = _net()
    pairs = [(_image_inputs(rng, 3, 2), _image_inputs(rng, 5, 7)),
             (_image_inputs(rng, 9, 6), _image_inputs(rng, 2, 1))]
    with torch.inference_mode():
        out = net(_batch([p[0] for p in pairs], [p[1] for p in pairs]), SIZE_HW)["log_assign"]
    for k, (a, b) in enumerate(pairs):
        single = _forward(net, a, b)
        L0, L1 = len(a.seg), len(b.seg)
        got = out[k]
        torch.testing.assert_close(got[:L0, :L1], single[:-1, :-1], atol=ATOL, rtol=0)
        torch.testing.assert_close(got[:L0, -1], single[:-1, -1], atol=ATOL, rtol=0)
        torch.testing.assert_close(got[-1, :L1], single[-1, :-1], atol=ATOL, rtol=0)


def _sinkhorn_reference(S: np.ndarray, alpha: float, iters: int) -> np.ndarray:
    """Plain (not log-domain) Sinkhorn with a dustbin, in float64 (SuperGlue, sec. 3.2)."""
    n0, n1 = S.shape
    Z = np.full((n0 + 1, n1 + 1), alpha)
    Z[:n0, :n1] = S
    K = np.exp(Z)
    mu = np.r_[np.ones(n0), n1]
    nu = np.r_[np.ones(n1), n0]
    u = np.ones(n0 + 1)
    v = np.ones(n1 + 1)
    for _ in range(iters):
        u = mu / (K @ v)
        v = nu / (K.T @ u)
    return u[:, None] * K * v[None, :]


def test_sinkhorn_marginals_and_reference() -> None:
    rng = np.random.default_rng(4)
    S = rng.normal(size=(5, 7))
    alpha = 0.7
    la = log_sinkhorn(
        torch.tensor(S[None]), torch.tensor(alpha, dtype=torch.float64),
        torch.ones(1, 5, dtype=torch.bool), torch.ones(1, 7, dtype=torch.bool), SINKHORN_ITERS,
    )[0]
    P = la.exp().numpy()
    np.testing.assert_allclose(P[:-1].sum(1), 1.0, atol=SINKHORN_ATOL)
    np.testing.assert_allclose(P[:, :-1].sum(0), 1.0, atol=SINKHORN_ATOL)
    np.testing.assert_allclose(P[-1].sum(), 7.0, atol=10 * SINKHORN_ATOL)
    np.testing.assert_allclose(P, _sinkhorn_reference(S, alpha, SINKHORN_ITERS), atol=SINKHORN_ATOL)


def test_sinkhorn_masked_equals_unpadded() -> None:
    rng = np.random.default_rng(5)
    S = torch.tensor(rng.normal(size=(1, 6, 8)))
    m0 = torch.tensor([[True] * 4 + [False] * 2])
    m1 = torch.tensor([[True] * 5 + [False] * 3])
    a = torch.tensor(0.3, dtype=torch.float64)
    full = log_sinkhorn(S, a, m0, m1, SINKHORN_ITERS)[0]
    small = log_sinkhorn(
        S[:, :4, :5], a, torch.ones(1, 4, dtype=torch.bool), torch.ones(1, 5, dtype=torch.bool),
        SINKHORN_ITERS,
    )[0]
    torch.testing.assert_close(full[:4, :5], small[:-1, :-1])
    torch.testing.assert_close(full[:4, -1], small[:-1, -1])
    assert torch.all(full[4:6].exp() < 1e-30)


def test_dual_softmax_rows_sum_to_one_with_dustbin() -> None:
    """P_ij = row_softmax * col_softmax * sigma(z0_i) sigma(z1_j), the dustbins 1 - sigma(z):
    checked against the closed form; rows carry at most unit mass, exactly 1 when sharp."""
    rng = np.random.default_rng(6)
    S = torch.tensor(rng.normal(size=(1, 4, 6)))
    z0 = torch.tensor(rng.normal(size=(1, 4)))
    z1 = torch.tensor(rng.normal(size=(1, 6)))
    m0 = torch.ones(1, 4, dtype=torch.bool)
    m1 = torch.ones(1, 6, dtype=torch.bool)
    P = log_dual_softmax(S, z0, z1, m0, m1)[0].exp()
    r = torch.softmax(S[0], 1)
    c = torch.softmax(S[0], 0)
    s0, s1 = torch.sigmoid(z0[0]), torch.sigmoid(z1[0])
    expect = r * c * s0[:, None] * s1[None, :]
    torch.testing.assert_close(P[:-1, :-1], expect)
    torch.testing.assert_close(P[:-1, -1], 1 - s0)
    torch.testing.assert_close(P[-1, :-1], 1 - s1)
    assert torch.all(P[:-1].sum(1) <= 1.0 + 1e-12)
    # a sharp one-to-one score matrix: matchable lines (z >> 0) have rows that sum to 1, and
    # unmatchable ones (z << 0) put all their mass in the dustbin
    S2 = torch.full((1, 3, 3), -50.0, dtype=torch.float64) + 100.0 * torch.eye(3)[None]
    z = torch.tensor([[40.0, 40.0, -40.0]], dtype=torch.float64)
    P2 = log_dual_softmax(S2, z, z, m0[:, :3], m1[:, :3])[0].exp()
    torch.testing.assert_close(P2[:-1].sum(1), torch.ones(3, dtype=torch.float64))
    torch.testing.assert_close(P2[:-1, :-1].diagonal(), torch.tensor([1.0, 1.0, 0.0],
                                                                     dtype=torch.float64))


def test_mutual_matches() -> None:
    # 2 x 2 lines, the last row and column are the dustbins
    P = torch.tensor([[0.8, 0.1, 0.05], [0.6, 0.3, 0.05], [0.0, 0.0, 0.0]])
    la = torch.log(P + 1e-12)
    m, c = mutual_matches(la, 0.2)
    assert m.tolist() == [0, -1]  # row 1 prefers column 0, which prefers row 0
    assert abs(float(c[0]) - 0.8) < 1e-6


def test_bad_inputs_raise() -> None:
    with pytest.raises(ConfigError):
        ModelConfig(dim=30, heads=4)
    with pytest.raises(ConfigError):
        ModelConfig(assignment="hungarian")
    net = _net()
    with pytest.raises(ShapeError):
        net.encode(torch.zeros(1, 3, 8, 8), torch.zeros(1, 1, 2), torch.ones(1, 1, dtype=torch.bool),
                   torch.zeros(1, 1, 2, 2), torch.ones(1, 1, dtype=torch.bool), (16, 16))
