"""A small GlueStick-style line matcher (the paper's Gluestick subsection; Pautrat et al. 2023).

Architecture (written by us from the GlueStick paper's description, sized for a CPU):

1. ``TinyEncoder``: a 5-layer CNN over the grey image at half resolution (320x240 for a 640x480
   camera) giving a stride-4 map (24 ch) and a stride-8 map (48 ch). Descriptors are sampled from
   both maps bilinearly.
2. Nodes per image: ``P`` keypoints (Shi-Tomasi corners) and the two endpoints of each of ``L``
   LSD segments. A keypoint node is its descriptor plus an encoding of its position. An endpoint
   node also carries the line's "body": descriptors pooled along the segment plus its unsigned
   direction (cos 2phi, sin 2phi) and length.
3. ``n_layers`` x [self-attention, line message passing, cross-attention]: self-attention within
   an image, line message passing between the two endpoints of each line (GlueStick's LMP with
   one line per endpoint, as we do not cluster junctions), cross-attention between the reference
   and the current image.
4. A line embedding from both endpoint states, symmetric in their order, similarity
   ``S = <m0_i, m1_j> / sqrt(D)``, and an assignment with a dustbin: ``dual_softmax`` (row
   and column softmax plus a per-line matchability, as LightGlue) or ``sinkhorn`` (log-domain
   optimal transport with a learnt dustbin score, as SuperGlue).

Node layout of a padded batch: ``[P_max keypoints | L_max first endpoints | L_max second
endpoints]``, so the partner of node ``P_max + i`` is ``P_max + L_max + i`` and vice versa.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F  # noqa: N812
from torch import Tensor, nn

from tdacm.errors import ConfigError, ShapeError

NEG_INF = -1.0e4
"""Log-score used for padded entries (finite, so masked rows never produce NaN)."""


@dataclass(frozen=True)
class ModelConfig:
    """Hyper-parameters of :class:`LineMatcherNet` (stored in the weights card)."""

    dim: int = 64
    heads: int = 4
    n_layers: int = 4
    n_line_samples: int = 8
    c4: int = 24
    c8: int = 48
    assignment: str = "dual_softmax"
    sinkhorn_iters: int = 30

    def __post_init__(self) -> None:
        if self.dim % self.heads != 0:
            raise ConfigError(f"dim must be a multiple of heads, got dim={self.dim} heads={self.heads}")
        if self.assignment not in ("dual_softmax", "sinkhorn"):
            raise ConfigError(f"assignment must be dual_softmax or sinkhorn, got {self.assignment!r}")
        if self.n_layers < 1 or self.n_line_samples < 2:
            raise ConfigError("need n_layers >= 1 and n_line_samples >= 2")

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


def _conv(c_in: int, c_out: int, stride: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(c_in, c_out, 3, stride, 1), nn.ReLU(inplace=True))


class TinyEncoder(nn.Module):
    """Grey image (B, 1, h, w) in [0, 1] -> (f4 (B, c4, h/4, w/4), f8 (B, c8, h/8, w/8)).

    Each image is standardised (zero mean, unit std) first, which removes global gain and bias.
    """

    def __init__(self, c4: int, c8: int) -> None:
        super().__init__()
        self.s4 = nn.Sequential(_conv(1, 16, 2), _conv(16, c4, 2), _conv(c4, c4, 1))
        self.s8 = nn.Sequential(_conv(c4, c8, 2), nn.Conv2d(c8, c8, 3, 1, 1))

    def forward(self, img: Tensor) -> tuple[Tensor, Tensor]:
        mu = img.mean(dim=(2, 3), keepdim=True)
        sd = img.std(dim=(2, 3), keepdim=True).clamp_min(1e-3)
        x = (img - mu) / sd
        f4 = self.s4(x)
        f8 = self.s8(f4)
        return f4, f8


def sample_descriptors(f4: Tensor, f8: Tensor, xy: Tensor, size_hw: tuple[int, int]) -> Tensor:
    """Bilinear descriptors at pixel positions.

    f4, f8: (B, C, h, w) maps; xy: (B, N, 2) pixel coordinates (x right, y down) in the image of
    size ``size_hw`` = (H, W) that the detections live in. Returns (B, N, c4 + c8).
    """
    H, W = size_hw
    g = torch.stack((2.0 * (xy[..., 0] + 0.5) / W - 1.0, 2.0 * (xy[..., 1] + 0.5) / H - 1.0), -1)
    g = g.unsqueeze(1)  # (B, 1, N, 2)
    d4 = F.grid_sample(f4, g, mode="bilinear", padding_mode="border", align_corners=False)
    d8 = F.grid_sample(f8, g, mode="bilinear", padding_mode="border", align_corners=False)
    return torch.cat((d4, d8), 1).squeeze(2).transpose(1, 2)


def mlp(dims: list[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(dims) - 1):
        layers.append(nn.Linear(dims[i], dims[i + 1]))
        if i < len(dims) - 2:
            layers.append(nn.LayerNorm(dims[i + 1]))
            layers.append(nn.GELU())
    return nn.Sequential(*layers)


class AttentionalPropagation(nn.Module):
    """h <- h + MLP([h, MHA(h, src)]) (SuperGlue's message passing; used for self and cross)."""

    def __init__(self, dim: int, heads: int) -> None:
        super().__init__()
        self.heads = heads
        self.q = nn.Linear(dim, dim)
        self.kv = nn.Linear(dim, 2 * dim)
        self.merge = nn.Linear(dim, dim)
        self.ffn = mlp([2 * dim, 2 * dim, dim])

    def forward(self, h: Tensor, src: Tensor, key_mask: Tensor) -> Tensor:
        """h: (B, N, D), src: (B, M, D), key_mask: (B, M) bool (True = a real node)."""
        B, N, D = h.shape
        M = src.shape[1]
        k_h = D // self.heads
        q = self.q(h).view(B, N, self.heads, k_h).transpose(1, 2)
        k, v = self.kv(src).view(B, M, 2, self.heads, k_h).permute(2, 0, 3, 1, 4)
        mask = key_mask[:, None, None, :]
        msg = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
        msg = self.merge(msg.transpose(1, 2).reshape(B, N, D))
        return h + self.ffn(torch.cat((h, msg), -1))


class LineMessagePassing(nn.Module):
    """Endpoint a <- a + MLP([a, b]) with b the other endpoint of its line (GlueStick's LMP)."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.ffn = mlp([2 * dim, 2 * dim, dim])

    def forward(self, h: Tensor, n_kp: int, n_lines: int) -> Tensor:
        kp = h[:, :n_kp]
        ends = h[:, n_kp:]
        partner = torch.cat((ends[:, n_lines:], ends[:, :n_lines]), 1)
        ends = ends + self.ffn(torch.cat((ends, partner), -1))
        return torch.cat((kp, ends), 1)


def log_dual_softmax(
    S: Tensor, z0: Tensor, z1: Tensor, mask0: Tensor, mask1: Tensor
) -> Tensor:
    """Log assignment (B, L0+1, L1+1) from similarity S (B, L0, L1) by dual softmax.

    P_ij = softmax_row(S)_ij * softmax_col(S)_ij * sigma(z0_i) * sigma(z1_j); the dustbin column
    holds 1 - sigma(z0_i) and the dustbin row 1 - sigma(z1_j) (LightGlue's matchability). Each
    real row then sums to at most 1, as does each real column. Padded entries are NEG_INF.
    """
    m2 = mask0[:, :, None] & mask1[:, None, :]
    S = S.masked_fill(~m2, NEG_INF)
    lr = F.log_softmax(S, 2)
    lc = F.log_softmax(S, 1)
    B, L0, L1 = S.shape
    out = S.new_full((B, L0 + 1, L1 + 1), NEG_INF)
    core = lr + lc + F.logsigmoid(z0)[:, :, None] + F.logsigmoid(z1)[:, None, :]
    out[:, :L0, :L1] = core.masked_fill(~m2, NEG_INF)
    out[:, :L0, L1] = F.logsigmoid(-z0).masked_fill(~mask0, NEG_INF)
    out[:, L0, :L1] = F.logsigmoid(-z1).masked_fill(~mask1, NEG_INF)
    return out


def log_sinkhorn(
    S: Tensor, alpha: Tensor, mask0: Tensor, mask1: Tensor, iters: int
) -> Tensor:
    """Log assignment (B, L0+1, L1+1) by log-domain Sinkhorn with a dustbin (SuperGlue, sec. 3.2).

    Marginals: each real row and column has mass 1, the dustbin row has mass n1 and the dustbin
    column n0 (n0, n1 = real lines per image); the result is scaled by n0 + n1 so that each real
    row sums to 1 at convergence. Padded rows and columns carry no mass.
    """
    B, L0, L1 = S.shape
    n0 = mask0.sum(1).to(S.dtype)
    n1 = mask1.sum(1).to(S.dtype)
    Z = S.new_full((B, L0 + 1, L1 + 1), 0.0)
    m2 = mask0[:, :, None] & mask1[:, None, :]
    Z[:, :L0, :L1] = S.masked_fill(~m2, NEG_INF)
    Z[:, :L0, L1] = alpha.expand(B, L0).masked_fill(~mask0, NEG_INF)
    Z[:, L0, :L1] = alpha.expand(B, L1).masked_fill(~mask1, NEG_INF)
    Z[:, L0, L1] = alpha.expand(B)
    norm = -torch.log(n0 + n1)
    log_mu = torch.cat((norm[:, None].expand(B, L0), (torch.log(n1) + norm)[:, None]), 1)
    log_nu = torch.cat((norm[:, None].expand(B, L1), (torch.log(n0) + norm)[:, None]), 1)
    log_mu = torch.cat((log_mu[:, :L0].masked_fill(~mask0, NEG_INF), log_mu[:, L0:]), 1)
    log_nu = torch.cat((log_nu[:, :L1].masked_fill(~mask1, NEG_INF), log_nu[:, L1:]), 1)
    u = torch.zeros_like(log_mu)
    v = torch.zeros_like(log_nu)
    for _ in range(iters):
        u = log_mu - torch.logsumexp(Z + v[:, None, :], 2)
        v = log_nu - torch.logsumexp(Z + u[:, :, None], 1)
    out = Z + u[:, :, None] + v[:, None, :] - norm[:, None, None]
    valid = torch.cat((mask0, mask0.new_ones(B, 1)), 1)[:, :, None] & torch.cat(
        (mask1, mask1.new_ones(B, 1)), 1
    )[:, None, :]
    return out.masked_fill(~valid, NEG_INF)


class LineMatcherNet(nn.Module):
    """Encoder + graph network + line assignment. See the module docstring."""

    def __init__(self, cfg: ModelConfig | None = None) -> None:
        super().__init__()
        self.cfg = cfg or ModelConfig()
        c = self.cfg
        D = c.dim
        c_desc = c.c4 + c.c8
        self.encoder = TinyEncoder(c.c4, c.c8)
        self.desc_proj = nn.Linear(c_desc, D)
        self.kp_pos = mlp([2, 32, D])
        self.end_pos = mlp([2, 32, D])
        # line body: pooled descriptors (mean + max) + (cos phi, sin phi, length)
        self.line_body = mlp([2 * c_desc + 3, 2 * D, D])
        self.type_emb = nn.Parameter(torch.zeros(2, D))
        self.self_layers = nn.ModuleList(AttentionalPropagation(D, c.heads) for _ in range(c.n_layers))
        self.line_layers = nn.ModuleList(LineMessagePassing(D) for _ in range(c.n_layers))
        self.cross_layers = nn.ModuleList(
            AttentionalPropagation(D, c.heads) for _ in range(c.n_layers)
        )
        self.line_head = mlp([2 * D, 2 * D, D])
        self.match_head = nn.Linear(D, 1)
        self.bin_score = nn.Parameter(torch.tensor(1.0))

    # -- stage 1: per-image node encoding (cacheable for the reference image) ------------------
    def encode(
        self,
        img: Tensor,
        kp: Tensor,
        kp_mask: Tensor,
        seg: Tensor,
        seg_mask: Tensor,
        size_hw: tuple[int, int],
    ) -> tuple[Tensor, Tensor]:
        """Initial node states of a batch of images.

        img: (B, 1, h, w) in [0, 1] (the CNN input, e.g. half resolution); kp: (B, P, 2) pixels;
        seg: (B, L, 2, 2) pixels [[x1, y1], [x2, y2]] in the detection image of size ``size_hw``;
        masks (B, P) and (B, L) bool. Returns (h0 (B, P + 2L, D), node_mask (B, P + 2L)).
        """
        if img.ndim != 4 or img.shape[1] != 1:
            raise ShapeError(f"expected img (B, 1, h, w), got {tuple(img.shape)}")
        if seg.ndim != 4 or seg.shape[2:] != (2, 2):
            raise ShapeError(f"expected seg (B, L, 2, 2), got {tuple(seg.shape)}")
        B, P = kp.shape[:2]
        L = seg.shape[1]
        H, W = size_hw
        scale = torch.tensor([W, H], dtype=img.dtype)
        f4, f8 = self.encoder(img)
        n = self.cfg.n_line_samples
        t = torch.linspace(0.0, 1.0, n, dtype=img.dtype)
        p1, p2 = seg[:, :, 0], seg[:, :, 1]
        along = p1[:, :, None] + (p2 - p1)[:, :, None] * t[None, None, :, None]  # (B, L, n, 2)
        d = p2 - p1
        length = d.norm(dim=-1).clamp_min(1e-6)
        u = d / length[..., None]
        inset = torch.minimum(length * 0.25, torch.full_like(length, 3.0))[..., None]
        e1 = p1 + u * inset
        e2 = p2 - u * inset
        pts = torch.cat((kp, e1, e2, along.reshape(B, L * n, 2)), 1)
        desc = sample_descriptors(f4, f8, pts, size_hw)
        d_kp = desc[:, :P]
        d_e = desc[:, P : P + 2 * L]
        d_along = desc[:, P + 2 * L :].reshape(B, L, n, -1)
        c2 = u[..., 0] ** 2 - u[..., 1] ** 2
        s2 = 2.0 * u[..., 0] * u[..., 1]
        body = torch.cat(
            (
                d_along.mean(2),
                d_along.amax(2),
                torch.stack((c2, s2, length / max(H, W)), -1),
            ),
            -1,
        )
        body = self.line_body(body)
        h_kp = self.desc_proj(d_kp) + self.kp_pos(kp / scale - 0.5) + self.type_emb[0]
        ends = torch.cat((p1, p2), 1)
        h_e = (
            self.desc_proj(d_e)
            + self.end_pos(ends / scale - 0.5)
            + body.repeat(1, 2, 1)
            + self.type_emb[1]
        )
        h0 = torch.cat((h_kp, h_e), 1)
        node_mask = torch.cat((kp_mask, seg_mask, seg_mask), 1)
        return h0, node_mask

    # -- stage 2: graph network + assignment ---------------------------------------------------
    def match_nodes(
        self,
        h0: Tensor,
        m0: Tensor,
        h1: Tensor,
        m1: Tensor,
        n_kp: tuple[int, int],
        n_lines: tuple[int, int],
    ) -> dict[str, Tensor]:
        """Run the GNN over two node sets and return the log assignment of their lines.

        Returns ``log_assign`` (B, L0+1, L1+1) (last row/column = dustbin) and ``scores``
        (B, L0, L1) similarities.
        """
        B = h0.shape[0]
        P = max(n_kp)
        L = max(n_lines)
        # both images in one (2B, N, D) tensor with a common layout [P | L | L]: half the ops
        h0p, m0p = pad_nodes(h0, m0, n_kp[0], n_lines[0], P, L)
        h1p, m1p = pad_nodes(h1, m1, n_kp[1], n_lines[1], P, L)
        h = torch.cat((h0p, h1p), 0)
        m = torch.cat((m0p, m1p), 0)
        m_other = torch.cat((m1p, m0p), 0)
        for sl, ll, cl in zip(self.self_layers, self.line_layers, self.cross_layers, strict=True):
            h = sl(h, h, m)
            h = ll(h, P, L)
            h = cl(h, torch.cat((h[B:], h[:B]), 0), m_other)
        h0, h1 = h[:B], h[B:]
        line0, lm0 = self._line_embed(h0, m0p, P, L)
        line1, lm1 = self._line_embed(h1, m1p, P, L)
        line0, lm0 = line0[:, : n_lines[0]], lm0[:, : n_lines[0]]
        line1, lm1 = line1[:, : n_lines[1]], lm1[:, : n_lines[1]]
        D = line0.shape[-1]
        S = torch.einsum("bid,bjd->bij", line0, line1) / math.sqrt(D)
        if self.cfg.assignment == "dual_softmax":
            z0 = self.match_head(line0).squeeze(-1)
            z1 = self.match_head(line1).squeeze(-1)
            la = log_dual_softmax(S, z0, z1, lm0, lm1)
        else:
            la = log_sinkhorn(S, self.bin_score, lm0, lm1, self.cfg.sinkhorn_iters)
        return {"log_assign": la, "scores": S}

    def _line_embed(self, h: Tensor, m: Tensor, n_kp: int, L: int) -> tuple[Tensor, Tensor]:
        a = h[:, n_kp : n_kp + L]
        b = h[:, n_kp + L : n_kp + 2 * L]
        emb = self.line_head(torch.cat((a, b), -1)) + self.line_head(torch.cat((b, a), -1))
        return emb, m[:, n_kp : n_kp + L]

    def forward(self, batch: dict[str, Tensor], size_hw: tuple[int, int]) -> dict[str, Tensor]:
        """batch keys: img0, kp0, kp_mask0, seg0, seg_mask0 and the same with 1."""
        h0, m0 = self.encode(
            batch["img0"], batch["kp0"], batch["kp_mask0"], batch["seg0"], batch["seg_mask0"], size_hw
        )
        h1, m1 = self.encode(
            batch["img1"], batch["kp1"], batch["kp_mask1"], batch["seg1"], batch["seg_mask1"], size_hw
        )
        return self.match_nodes(
            h0,
            m0,
            h1,
            m1,
            (batch["kp0"].shape[1], batch["kp1"].shape[1]),
            (batch["seg0"].shape[1], batch["seg1"].shape[1]),
        )


def pad_nodes(
    h: Tensor, m: Tensor, n_kp: int, n_lines: int, P: int, L: int
) -> tuple[Tensor, Tensor]:
    """Pad node states (B, n_kp + 2 n_lines, D) to the layout [P | L | L] (padding masked)."""
    if n_kp == P and n_lines == L:
        return h, m
    B, _, D = h.shape

    def pad(x: Tensor, n: int) -> Tensor:
        if n == 0:
            return x
        shape = (B, n, D) if x.ndim == 3 else (B, n)
        return torch.cat((x, x.new_zeros(shape)), 1)

    parts_h = (h[:, :n_kp], h[:, n_kp : n_kp + n_lines], h[:, n_kp + n_lines :])
    parts_m = (m[:, :n_kp], m[:, n_kp : n_kp + n_lines], m[:, n_kp + n_lines :])
    extra = (P - n_kp, L - n_lines, L - n_lines)
    hp = torch.cat([pad(x, e) for x, e in zip(parts_h, extra, strict=True)], 1)
    mp = torch.cat([pad(x, e) for x, e in zip(parts_m, extra, strict=True)], 1)
    return hp, mp


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def mutual_matches(
    log_assign: Tensor, threshold: float
) -> tuple[Tensor, Tensor]:
    """Mutual-argmax matches of one pair from a log assignment (L0+1, L1+1).

    Returns (matches0 (L0,) long: index in image 1 or -1, conf0 (L0,) probability).
    """
    P = log_assign[:-1, :-1].exp()
    L0, L1 = P.shape
    if L0 == 0 or L1 == 0:
        return torch.full((L0,), -1, dtype=torch.long), torch.zeros(L0)
    c0, j0 = P.max(1)
    _, i1 = P.max(0)
    mutual = i1[j0] == torch.arange(L0)
    ok = mutual & (c0 > threshold)
    return torch.where(ok, j0, torch.full_like(j0, -1)), torch.where(ok, c0, torch.zeros_like(c0))
