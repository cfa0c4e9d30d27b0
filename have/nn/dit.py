"""Diffusion Transformer (Peebles & Xie, 2023) over point tokens, adaLN-Zero conditioning.

Follows the reference DiT code (facebookresearch/DiT models.py) with two changes for point
clouds: tokens come from a linear embedding of per-point features instead of image patches,
and there is *no positional encoding* (points are unordered, so the denoiser must be
permutation-equivariant). An optional key padding mask allows ragged clouds in one batch.

Conditioning c (B, hidden) = timestep embedding + optional extra condition (e.g. the history
embedding of the conditional-diffusion baseline). Every block regresses shift / scale / gate
for both sub-blocks from c; the regressors are zero-initialised so each block is the identity
at initialisation (adaLN-Zero), and the final projection is zero-initialised so the untrained
denoiser predicts eps = 0.
"""

from __future__ import annotations

import math

import torch
import torch.nn as nn
import torch.nn.functional as F
from torch import Tensor

__all__ = [
    "modulate",
    "timestep_embedding",
    "TimestepEmbedder",
    "Attention",
    "DiTBlock",
    "FinalLayer",
    "DiTDenoiser",
]


def modulate(x: Tensor, shift: Tensor, scale: Tensor) -> Tensor:
    """x: (B, N, D); shift, scale: (B, D) -> x * (1 + scale) + shift, broadcast over N."""
    return x * (1 + scale.unsqueeze(1)) + shift.unsqueeze(1)


def timestep_embedding(t: Tensor, dim: int, max_period: float = 10000.0) -> Tensor:
    """Sinusoidal embedding of (possibly fractional) time steps. t: (B,) -> (B, dim)."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, device=t.device, dtype=torch.float32) / half)
    args = t.float()[:, None] * freqs[None]  # (B, half)
    emb = torch.cat([torch.cos(args), torch.sin(args)], dim=-1)
    if dim % 2:
        emb = torch.cat([emb, torch.zeros_like(emb[:, :1])], dim=-1)
    return emb


class TimestepEmbedder(nn.Module):
    """Sinusoidal frequencies -> MLP. forward(t (B,)) -> (B, hidden)."""

    def __init__(self, hidden: int, freq_dim: int = 256):
        super().__init__()
        self.freq_dim = freq_dim
        self.mlp = nn.Sequential(nn.Linear(freq_dim, hidden), nn.SiLU(), nn.Linear(hidden, hidden))

    def forward(self, t: Tensor) -> Tensor:
        return self.mlp(timestep_embedding(t, self.freq_dim))


class Attention(nn.Module):
    """Multi-head self-attention (no positional encoding). forward(x (B, N, D),
    key_padding_mask (B, N) bool or None, True = padding, ignored as a key) -> (B, N, D)."""

    def __init__(self, dim: int, heads: int):
        super().__init__()
        if dim % heads:
            raise ValueError(f"hidden {dim} is not divisible by heads {heads}")
        self.heads = heads
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: Tensor, key_padding_mask: Tensor | None = None) -> Tensor:
        B, N, D = x.shape
        qkv = self.qkv(x).view(B, N, 3, self.heads, D // self.heads).permute(2, 0, 3, 1, 4)
        q, k, v = qkv.unbind(0)  # (B, H, N, Dh) each
        mask = None
        if key_padding_mask is not None:
            mask = (~key_padding_mask).view(B, 1, 1, N)  # SDPA: True = may attend
        y = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)  # (B, H, N, Dh)
        return self.proj(y.transpose(1, 2).reshape(B, N, D))


class DiTBlock(nn.Module):
    """x + gate_msa * Attn(modulate(LN(x))) then x + gate_mlp * MLP(modulate(LN(x))).

    forward(x (B, N, D), c (B, D), key_padding_mask (B, N) | None) -> (B, N, D)."""

    def __init__(self, hidden: int, heads: int, mlp_ratio: float = 4.0):
        super().__init__()
        self.norm1 = nn.LayerNorm(hidden, elementwise_affine=False, eps=1e-6)
        self.attn = Attention(hidden, heads)
        self.norm2 = nn.LayerNorm(hidden, elementwise_affine=False, eps=1e-6)
        h = int(hidden * mlp_ratio)
        self.mlp = nn.Sequential(nn.Linear(hidden, h), nn.GELU(approximate="none"), nn.Linear(h, hidden))
        self.adaLN_modulation = nn.Sequential(nn.SiLU(), nn.Linear(hidden, 6 * hidden))
        nn.init.zeros_(self.adaLN_modulation[-1].weight)  # adaLN-Zero: identity at init
        nn.init.zeros_(self.adaLN_modulation[-1].bias)

    def forward(self, x: Tensor, c: Tensor, key_padding_mask: Tensor | None = None) -> Tensor:
        shift_msa, scale_msa, gate_msa, shift_mlp, scale_mlp, gate_mlp = self.adaLN_modulation(c).chunk(6, dim=-1)
        x = x + gate_msa.unsqueeze(1) * self.attn(modulate(self.norm1(x), shift_msa, scale_msa), key_padding_mask)
        x = x + gate_mlp.unsqueeze(1) * self.mlp(modulate(self.norm2(x), shift_mlp, scale_mlp))
        return x


class FinalLayer(nn.Module):
    """adaLN (shift, scale) + zero-initialised linear projection.
    forward(x (B, N, D), c (B, D)) -> (B, N, out_dim)."""

    def __init__(self, hidden: int, out_dim: int):
        super().__init__()
        self.norm = nn.LayerNorm(hidden, elementwise_affine=False, eps=1e-6)
        self.linear = nn.Linear(hidden, out_dim)
        self.adaLN_modulation = nn.Sequential(nn.SiLU(), nn.Linear(hidden, 2 * hidden))
        for lin in (self.linear, self.adaLN_modulation[-1]):
            nn.init.zeros_(lin.weight)
            nn.init.zeros_(lin.bias)

    def forward(self, x: Tensor, c: Tensor) -> Tensor:
        shift, scale = self.adaLN_modulation(c).chunk(2, dim=-1)
        return self.linear(modulate(self.norm(x), shift, scale))


class DiTDenoiser(nn.Module):
    """DiT over unordered point tokens.

    forward(tokens (B, N, in_dim), t (B,) diffusion step (int or float), cond (B, hidden) or
    None, key_padding_mask (B, N) bool or None with True = padding) -> (B, N, out_dim).
    ``cond`` is added to the timestep embedding (adaLN-Zero conditioning); padded tokens'
    outputs are computed but meaningless, they never influence the real tokens.
    With learned variance use out_dim = 2 * C (eps and the variance interpolation v).
    """

    def __init__(self, in_dim: int, hidden: int, depth: int, heads: int, out_dim: int, mlp_ratio: float = 4.0):
        super().__init__()
        self.hidden = hidden
        self.x_embedder = nn.Linear(in_dim, hidden)
        self.t_embedder = TimestepEmbedder(hidden)
        self.blocks = nn.ModuleList([DiTBlock(hidden, heads, mlp_ratio) for _ in range(depth)])
        self.final_layer = FinalLayer(hidden, out_dim)
        self._init_weights()

    def _init_weights(self) -> None:
        # As DiT: xavier for the linear layers, normal(0.02) for the time MLP, then re-zero the
        # adaLN modulation and the output projection.
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.xavier_uniform_(m.weight)
                nn.init.zeros_(m.bias)
        nn.init.normal_(self.t_embedder.mlp[0].weight, std=0.02)
        nn.init.normal_(self.t_embedder.mlp[2].weight, std=0.02)
        for blk in self.blocks:
            nn.init.zeros_(blk.adaLN_modulation[-1].weight)
            nn.init.zeros_(blk.adaLN_modulation[-1].bias)
        fl = self.final_layer
        for lin in (fl.linear, fl.adaLN_modulation[-1]):
            nn.init.zeros_(lin.weight)
            nn.init.zeros_(lin.bias)

    def forward(
        self,
        tokens: Tensor,
        t: Tensor,
        cond: Tensor | None = None,
        key_padding_mask: Tensor | None = None,
    ) -> Tensor:
        x = self.x_embedder(tokens)  # (B, N, D)
        c = self.t_embedder(t.reshape(-1).expand(x.shape[0]) if t.numel() == 1 else t)  # (B, D)
        if cond is not None:
            c = c + cond
        for blk in self.blocks:
            x = blk(x, c, key_padding_mask)
        return self.final_layer(x, c)  # (B, N, out_dim)
