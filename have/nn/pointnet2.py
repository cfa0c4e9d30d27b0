"""PointNet++ (Qi et al., 2017) in pure PyTorch: runs unchanged on CPU and GPU.

Two ideas organise this file:

1. *Sampling and grouping depend only on point positions.*  Farthest point sampling, ball
   query and the three-nearest-neighbour interpolation weights are computed once per point
   cloud by :func:`compute_grouping` (or ``encoder.plan(xyz)``) into a :class:`Grouping`, and
   the feature computation ``encoder(xyz, features, grouping)`` reuses it. The diffusion
   generator evaluates the same cloud with T (or DDIM ``steps``) different noisy flows and N
   samples; the verifier scores N action fields on one cloud. Both plan once per decision.

2. *Batch broadcasting.*  A grouping of batch B serves features of batch B * R: row
   ``b * R + r`` of the features uses cloud ``b``. This is exactly the layout produced by
   ``x.repeat_interleave(R, dim=0)`` or ``x[:, None].expand(B, R, ...).reshape(B * R, ...)``,
   so "N samples of cloud b" are contiguous. Position tensors (``xyz``) may likewise be given
   at batch B while features are at batch B * R.

MLPs are channels-last ``nn.Linear`` + ``LayerNorm`` + ``ReLU`` (faster than 1x1 convolutions
on CPU, and LayerNorm keeps every sample independent of the batch it is in, so the B vs B * R
layouts give identical numbers). The first linear layer of every set abstraction is applied
*before* grouping, which is exact (see :class:`SetAbstraction`) and saves a factor
``k * M / N`` of its cost.

Shapes: B batch of clouds, R samples per cloud, N points, M centres, k neighbours, C channels.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import torch
import torch.nn as nn
from torch import Tensor

from have.nn.config import PointNet2Config

__all__ = [
    "square_distance",
    "index_points",
    "repeat_batch",
    "farthest_point_sample",
    "ball_query",
    "three_nn",
    "three_interpolate",
    "SALevel",
    "Grouping",
    "PointNet2Config",
    "compute_grouping",
    "SetAbstraction",
    "GlobalSetAbstraction",
    "FeaturePropagation",
    "PointNet2Dense",
    "PointNet2Global",
]


# -----------------------------------------------------------------------------
# geometric primitives (no learnable parameters)


def square_distance(a: Tensor, b: Tensor) -> Tensor:
    """Pairwise squared Euclidean distances.

    a: (B, N, C), b: (B, M, C) -> (B, N, M). Uses |a|^2 + |b|^2 - 2 a.b (one batched matmul,
    O(B N M) memory instead of O(B N M C)); clamped at 0 against round-off.
    """
    d = -2.0 * torch.bmm(a, b.transpose(1, 2))  # (B, N, M)
    d += a.pow(2).sum(-1, keepdim=True)  # (B, N, 1)
    d += b.pow(2).sum(-1).unsqueeze(1)  # (B, 1, M)
    return d.clamp_min_(0.0)


def repeat_batch(x: Tensor, batch: int) -> Tensor:
    """Broadcast a per-cloud tensor x (B, ...) to (batch, ...) with batch = B * R.

    Row b * R + r of the result is x[b] (the ``repeat_interleave`` layout). Returns x itself
    when batch == B.
    """
    B = x.shape[0]
    if B == batch:
        return x
    if batch % B != 0:
        raise ValueError(f"batch {batch} is not a multiple of the grouping batch {B}")
    return x.repeat_interleave(batch // B, dim=0)


def index_points(points: Tensor, idx: Tensor) -> Tensor:
    """Gather rows of ``points`` by per-batch indices.

    points: (B', N, C); idx: (B, *S) long with values in [0, N), where B' = B * R (idx is
    broadcast with :func:`repeat_batch`). Returns (B', *S, C).
    """
    Bp, N, C = points.shape
    idx = repeat_batch(idx, Bp)
    # One flat index_select is the fastest gather on CPU (and fine on GPU).
    offset = torch.arange(Bp, device=idx.device).view(Bp, *([1] * (idx.ndim - 1))) * N
    flat = (idx + offset).reshape(-1)
    return points.reshape(Bp * N, C).index_select(0, flat).view(*idx.shape, C)


@torch.no_grad()
def farthest_point_sample(
    xyz: Tensor, m: int, start: int | None = 0, keep: Tensor | int | None = None
) -> Tensor:
    """Iterative farthest point sampling.

    xyz: (B, N, 3); m: number of samples (m <= N). Returns idx (B, m) long.
    The first sample is ``keep`` if given (a long tensor (B,) or an int: e.g. the contact point
    of an action, so the sparse-action ablation never loses it), else ``start`` (an index), or
    when ``start`` is None the point farthest from the centroid (deterministic and independent
    of the point order up to ties). Each further sample is the point with the largest distance
    to the already chosen set (ties: the lowest index).
    """
    B, N, _ = xyz.shape
    if not 0 < m <= N:
        raise ValueError(f"farthest_point_sample: need 0 < m <= N, got m={m}, N={N}")
    dev = xyz.device
    if keep is not None:
        first = torch.as_tensor(keep, device=dev, dtype=torch.long).expand(B).clone()
    elif start is None:
        centroid = xyz.mean(dim=1, keepdim=True)  # (B, 1, 3)
        first = (xyz - centroid).pow(2).sum(-1).argmax(dim=1)  # (B,)
    else:
        first = torch.full((B,), int(start), device=dev, dtype=torch.long)
    idx = torch.empty(B, m, dtype=torch.long, device=dev)
    min_d2 = torch.full((B, N), float("inf"), device=dev, dtype=xyz.dtype)  # (B, N)
    batch = torch.arange(B, device=dev)
    far = first
    for i in range(m):
        idx[:, i] = far
        c = xyz[batch, far].unsqueeze(1)  # (B, 1, 3)
        # exact (a - b)^2 here, not the matmul identity: argmax ties must not depend on round-off
        torch.minimum(min_d2, (xyz - c).pow(2).sum(-1), out=min_d2)
        far = min_d2.argmax(dim=1)  # (B,); chosen points have min_d2 = 0
    return idx


@torch.no_grad()
def ball_query(xyz: Tensor, centers: Tensor, radius: float, k: int) -> Tensor:
    """Up to k neighbours of each centre within ``radius``, as in the reference CUDA op.

    xyz: (B, N, 3); centers: (B, M, 3). Returns idx (B, M, k) long.
    Order: the first k points *in index order* with squared distance < radius^2; when fewer
    than k are found the rest is padded with the first found index. A centre with no point
    inside the ball (impossible when centres are points of xyz) gets its nearest point.
    """
    B, N, _ = xyz.shape
    d2 = square_distance(centers, xyz)  # (B, M, N)
    kk = min(k, N)
    # key = point index inside the ball, +inf outside; the kk smallest keys, sorted, are the
    # first kk in-ball points in index order (float keys are exact for N < 2^24).
    ar = torch.arange(N, device=xyz.device, dtype=d2.dtype)
    key = torch.where(d2 < radius * radius, ar, torch.full_like(ar, float("inf")))
    keyk = key.topk(kk, dim=-1, largest=False, sorted=True).values  # (B, M, kk)
    found = torch.isfinite(keyk)
    idx = torch.where(found, keyk, torch.zeros_like(keyk)).long()
    empty = ~found[..., 0]  # (B, M)
    if empty.any():
        idx[..., 0] = torch.where(empty, d2.argmin(-1), idx[..., 0])
        found[..., 0] = True
    idx = torch.where(found, idx, idx[..., :1])  # pad with the first found neighbour
    if kk < k:
        idx = torch.cat([idx, idx[..., :1].expand(B, idx.shape[1], k - kk)], dim=-1)
    return idx


@torch.no_grad()
def three_nn(unknown: Tensor, known: Tensor) -> tuple[Tensor, Tensor]:
    """Three nearest ``known`` points of every ``unknown`` point, with interpolation weights.

    unknown: (B, N, 3), known: (B, S, 3). Returns idx (B, N, 3) long and weights (B, N, 3)
    (inverse squared distance, normalised to sum 1, as PointNet++ p = 2, k = 3). With S < 3 the
    available points are used and padded with zero weight.
    """
    d2 = square_distance(unknown, known)  # (B, N, S)
    kk = min(3, known.shape[1])
    d2k, idx = d2.topk(kk, dim=-1, largest=False, sorted=True)  # (B, N, kk)
    w = 1.0 / (d2k + 1e-8)
    w = w / w.sum(-1, keepdim=True)
    if kk < 3:
        pad = 3 - kk
        idx = torch.cat([idx, idx[..., :1].expand(*idx.shape[:2], pad)], dim=-1)
        w = torch.cat([w, torch.zeros(*w.shape[:2], pad, dtype=w.dtype, device=w.device)], -1)
    return idx, w


def three_interpolate(features: Tensor, idx: Tensor, weight: Tensor) -> Tensor:
    """Inverse-distance interpolation. features: (B', S, C); idx, weight: (B, N, 3) with
    B' = B * R. Returns (B', N, C)."""
    g = index_points(features, idx)  # (B', N, 3, C)
    w = repeat_batch(weight, features.shape[0]).to(features.dtype)  # (B', N, 3)
    return (g * w.unsqueeze(-1)).sum(dim=2)


# -----------------------------------------------------------------------------
# the grouping: everything that depends on positions only


class SALevel(NamedTuple):
    """Sampling and grouping of one set-abstraction level."""

    centers: Tensor  # (B, M) long: FPS indices into the previous level's points
    xyz: Tensor  # (B, M, 3): centre positions (this level's points)
    neighbors: Tensor  # (B, M, k) long: ball-query indices into the previous level's points


class Grouping(NamedTuple):
    """All position-only index work of one encoder for a batch of B clouds.

    ``levels[l]`` is set-abstraction level l (level 0 groups the input points).
    ``interp[l]`` = (idx, weight), each (B, N_l, 3): three-NN of the points of level l
    (level 0 = the input points) among the points of level l + 1, used by feature
    propagation. Empty for encoders without feature propagation.
    """

    levels: tuple[SALevel, ...]
    interp: tuple[tuple[Tensor, Tensor], ...] = ()

    @property
    def batch_size(self) -> int:
        return self.levels[0].centers.shape[0]


def _num_samples(n: int, ratio: float) -> int:
    return max(1, min(n, int(math.ceil(n * ratio))))


@torch.no_grad()
def compute_grouping(
    xyz: Tensor, cfg: PointNet2Config, keep: Tensor | int | None = None, with_interp: bool = True
) -> Grouping:
    """Plan every SA level (FPS + ball query) and the FP interpolation for xyz (B, N, 3).

    ``keep`` (B,) long or int: a point index forced to be the first FPS sample of level 0
    (the sparse-action ablation's contact point). ``with_interp``: also the three-NN weights
    for feature propagation (dense encoders). The result is valid for any features on the same
    points, at batch B or B * R (see the module docstring).
    """
    levels: list[SALevel] = []
    interp: list[tuple[Tensor, Tensor]] = []
    pts = xyz  # (B, N_l, 3)
    for l, (ratio, radius, k) in enumerate(zip(cfg.ratios, cfg.radii, cfg.k)):
        m = _num_samples(pts.shape[1], ratio)
        centers = farthest_point_sample(pts, m, start=cfg.fps_start, keep=keep if l == 0 else None)
        cxyz = index_points(pts, centers)  # (B, M, 3)
        neighbors = ball_query(pts, cxyz, radius, k)  # (B, M, k)
        levels.append(SALevel(centers, cxyz, neighbors))
        if with_interp:
            interp.append(three_nn(pts, cxyz))  # (B, N_l, 3) x 2
        pts = cxyz
    return Grouping(tuple(levels), tuple(interp))


# -----------------------------------------------------------------------------
# learnable modules


def mlp(in_dim: int, widths: Sequence[int]) -> nn.Sequential:
    """Channels-last shared MLP: (..., in_dim) -> (..., widths[-1]); Linear, LayerNorm, ReLU."""
    layers: list[nn.Module] = []
    for w in widths:
        layers += [nn.Linear(in_dim, w), nn.LayerNorm(w), nn.ReLU(inplace=True)]
        in_dim = w
    return nn.Sequential(*layers)


class SetAbstraction(nn.Module):
    """One PointNet++ set-abstraction level (single-scale grouping).

    For each centre c_i (FPS) and each neighbour j in its ball, h_ij = MLP([(p_j - c_i) / r,
    f_j]); the output is max_j h_ij. The first linear layer is split as
    ``W [(p_j - c_i)/r, f_j] + b = (W_x p_j / r + W_f f_j + b) - W_x c_i / r``: the bracket is
    evaluated on the N points *before* grouping and the centre term is subtracted after it,
    which is exact and costs N instead of M * k rows.
    """

    def __init__(
        self,
        ratio: float,
        radius: float,
        k: int,
        mlp_widths: Sequence[int],
        in_features: int = 0,
        normalize_xyz: bool = True,
    ):
        super().__init__()
        self.ratio, self.radius, self.k = float(ratio), float(radius), int(k)
        self.in_features = int(in_features)
        self.out_features = int(mlp_widths[-1])
        self.xyz_scale = 1.0 / self.radius if normalize_xyz else 1.0
        h0 = int(mlp_widths[0])
        self.lin_xyz = nn.Linear(3, h0, bias=False)  # W_x
        self.lin_feat = nn.Linear(self.in_features, h0) if self.in_features > 0 else None  # W_f, b
        self.bias = None if self.lin_feat is not None else nn.Parameter(torch.zeros(h0))
        self.post0 = nn.Sequential(nn.LayerNorm(h0), nn.ReLU(inplace=True))
        self.mlp = mlp(h0, mlp_widths[1:])

    @torch.no_grad()
    def plan(self, xyz: Tensor, keep: Tensor | int | None = None, start: int | None = 0) -> SALevel:
        """FPS + ball query for xyz (B, N, 3) -> SALevel with M = ceil(ratio N) centres."""
        centers = farthest_point_sample(xyz, _num_samples(xyz.shape[1], self.ratio), start, keep)
        cxyz = index_points(xyz, centers)
        return SALevel(centers, cxyz, ball_query(xyz, cxyz, self.radius, self.k))

    def forward(self, xyz: Tensor, features: Tensor | None, level: SALevel) -> Tensor:
        """xyz: (B, N, 3) positions (B may be the grouping batch); features: (B', N, C) with
        B' = B * R, or None when in_features == 0; level: the plan of xyz.
        Returns (B', M, mlp_widths[-1])."""
        Bp = features.shape[0] if features is not None else xyz.shape[0]
        s = self.xyz_scale
        h = self.lin_xyz(xyz * s)  # (B, N, H0)  W_x p_j / r
        hc = self.lin_xyz(level.xyz * s)  # (B, M, H0)  W_x c_i / r
        if self.lin_feat is not None:
            h = repeat_batch(h, Bp) + self.lin_feat(features)  # (B', N, H0)
        else:
            h = repeat_batch(h + self.bias, Bp)
        g = index_points(h, level.neighbors)  # (B', M, k, H0)
        g = g - repeat_batch(hc, Bp).unsqueeze(2)  # relative offsets (p_j - c_i) / r
        g = self.mlp(self.post0(g))  # (B', M, k, H)
        return g.amax(dim=2)  # (B', M, H): symmetric function over the neighbours


class GlobalSetAbstraction(nn.Module):
    """Group all points into one: max over points of MLP([p_j, f_j]).

    forward(xyz (B, N, 3), features (B', N, C)) -> (B', mlp_widths[-1]), B' = B * R."""

    def __init__(self, mlp_widths: Sequence[int], in_features: int):
        super().__init__()
        self.out_features = int(mlp_widths[-1])
        self.mlp = mlp(3 + int(in_features), mlp_widths)

    def forward(self, xyz: Tensor, features: Tensor) -> Tensor:
        x = torch.cat([repeat_batch(xyz, features.shape[0]).to(features.dtype), features], -1)
        return self.mlp(x).amax(dim=1)  # (B', H)


class FeaturePropagation(nn.Module):
    """Upsample coarse features to fine points (three-NN inverse-distance interpolation, or
    broadcast of a global vector), concatenate the fine level's skip features, apply an MLP.

    forward(coarse (B', S, C_c) or (B', C_c), skip (B', N, C_s) or None, interp
    ((B, N, 3), (B, N, 3)) or None for a global coarse vector, n_fine) -> (B', N, widths[-1])."""

    def __init__(self, in_coarse: int, in_skip: int, mlp_widths: Sequence[int]):
        super().__init__()
        self.out_features = int(mlp_widths[-1])
        self.mlp = mlp(int(in_coarse) + int(in_skip), mlp_widths)

    def forward(
        self,
        coarse: Tensor,
        skip: Tensor | None,
        interp: tuple[Tensor, Tensor] | None,
        n_fine: int | None = None,
    ) -> Tensor:
        if interp is None:  # global vector: same feature for every fine point
            n = skip.shape[1] if skip is not None else int(n_fine)
            up = coarse.unsqueeze(1).expand(-1, n, -1)  # (B', N, C_c)
        else:
            up = three_interpolate(coarse, *interp)  # (B', N, C_c)
        x = up if skip is None else torch.cat([up, skip], dim=-1)
        return self.mlp(x)


class _PointNet2Base(nn.Module):
    """Shared SA stack and planning for the two encoders."""

    _with_interp = False

    def __init__(self, in_features: int, cfg: PointNet2Config):
        super().__init__()
        self.cfg, self.in_features = cfg, int(in_features)
        self.sa = nn.ModuleList()
        c = self.in_features
        for ratio, radius, k, widths in zip(cfg.ratios, cfg.radii, cfg.k, cfg.sa_mlps):
            self.sa.append(SetAbstraction(ratio, radius, k, widths, c, cfg.normalize_xyz))
            c = widths[-1]
        self.global_sa = GlobalSetAbstraction(cfg.global_mlp, c) if cfg.global_mlp else None

    def plan(self, xyz: Tensor, keep: Tensor | int | None = None) -> Grouping:
        """Position-only work for xyz (B, N, 3), to reuse across forward calls (see
        :func:`compute_grouping`)."""
        return compute_grouping(xyz, self.cfg, keep=keep, with_interp=self._with_interp)

    def _encode(self, xyz: Tensor, features: Tensor | None, grouping: Grouping | None):
        """Run the SA stack. Returns per-level (xyz, features) lists (level 0 = input) and the
        global vector (B', C) or None."""
        if features is not None and features.shape[-1] != self.in_features:
            raise ValueError(f"expected {self.in_features} feature channels, got {features.shape[-1]}")
        if grouping is None:
            grouping = self.plan(xyz)
        if grouping.batch_size != xyz.shape[0]:
            raise ValueError("grouping batch differs from the xyz batch")
        xyzs, feats = [xyz], [features]
        for sa, level in zip(self.sa, grouping.levels):
            feats.append(sa(xyzs[-1], feats[-1], level))  # (B', M_l, C_l)
            xyzs.append(level.xyz)
        g = self.global_sa(xyzs[-1], feats[-1]) if self.global_sa is not None else None
        return grouping, xyzs, feats, g


class PointNet2Global(_PointNet2Base):
    """PointNet++ encoder to one vector per cloud (verifier's E_action / E_obs).

    forward(xyz (B, N, 3), features (B', N, in_features) or None, grouping=None)
    -> (B', out_dim), B' = B * R (R samples per cloud share the cloud's grouping).
    Default config: SA(0.2, r 0.2) -> SA(0.25, r 0.4) -> global (docs/method.md, "Verifier").
    Without a global level, the last SA level is max-pooled.
    """

    def __init__(self, in_features: int, out_dim: int, cfg: PointNet2Config | None = None):
        cfg = cfg or PointNet2Config.global_encoder()
        super().__init__(in_features, cfg)
        c = cfg.global_mlp[-1] if cfg.global_mlp else cfg.sa_mlps[-1][-1]
        self.head = nn.Linear(c, int(out_dim))

    def forward(self, xyz: Tensor, features: Tensor | None = None, grouping: Grouping | None = None) -> Tensor:
        _, _, feats, g = self._encode(xyz, features, grouping)
        if g is None:
            g = feats[-1].amax(dim=1)
        return self.head(g)  # (B', out_dim)


class PointNet2Dense(_PointNet2Base):
    """Segmentation-style PointNet++: per-point features (generator encoder, FlowBot3D).

    forward(xyz (B, N, 3), features (B', N, in_features) or None, grouping=None)
    -> (B', N, out_dim), B' = B * R. SA levels down, then feature propagation back up to every
    input point; the finest FP stage takes [xyz, features] of the input points as skip
    features, so per-point inputs (e.g. the noisy flow) reach the output directly.
    """

    _with_interp = True

    def __init__(self, in_features: int, out_dim: int, cfg: PointNet2Config | None = None):
        cfg = cfg or PointNet2Config.dense_cpu()
        super().__init__(in_features, cfg)
        if len(cfg.fp_mlps) != cfg.num_fp:
            raise ValueError(f"dense encoder needs {cfg.num_fp} fp_mlps, got {len(cfg.fp_mlps)}")
        skips = [3 + self.in_features] + [w[-1] for w in cfg.sa_mlps]  # per level, fine -> coarse
        c = cfg.global_mlp[-1] if cfg.global_mlp else cfg.sa_mlps[-1][-1]
        # FP stages coarsest first; with a global level the first stage broadcasts it onto the
        # last SA level.
        levels = list(range(len(cfg.sa_mlps) + (cfg.global_mlp is not None)))[::-1]
        self.fp = nn.ModuleList()
        for widths, lvl in zip(cfg.fp_mlps, levels):
            self.fp.append(FeaturePropagation(c, skips[lvl], widths))
            c = widths[-1]
        self.fp_levels = levels  # target level of each FP stage
        self.head = nn.Linear(c, int(out_dim))

    def forward(self, xyz: Tensor, features: Tensor | None = None, grouping: Grouping | None = None) -> Tensor:
        grouping, xyzs, feats, g = self._encode(xyz, features, grouping)
        Bp = features.shape[0] if features is not None else xyz.shape[0]
        # level-0 skip: absolute positions and the input features
        x0 = repeat_batch(xyz, Bp)
        feats[0] = x0 if features is None else torch.cat([x0.to(features.dtype), features], -1)
        n_sa = len(self.sa)
        x = g if g is not None else feats[-1]
        for fp, lvl in zip(self.fp, self.fp_levels):
            if lvl == n_sa:  # global vector onto the last SA level
                x = fp(x, feats[lvl], None)
            else:  # level lvl + 1 -> level lvl
                x = fp(x, feats[lvl], grouping.interp[lvl])
        return self.head(x)  # (B', N, out_dim)
