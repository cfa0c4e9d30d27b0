"""A small pre-norm transformer encoder over *sequences* (history steps), with sinusoidal
positional encoding over the sequence index.

Used by the verifier's action / observation transformers and the history encoder of the
conditional-diffusion baseline (docs/method.md, "Verifier": 4 layers, 4 heads, d 128, FFN 256). Two defects
of the authors' release are avoided on purpose: the positional encoding is indexed by the
position in the sequence (never by the batch index), and each layer has its own LayerNorm
for each of its two sub-blocks.
"""

from __future__ import annotations

import math

import torch
import torch.nn as nn
import torch.nn.functional as F
from torch import Tensor

__all__ = ["sinusoidal_positions", "TransformerLayer", "TransformerEncoder"]


def sinusoidal_positions(pos: Tensor, dim: int) -> Tensor:
    """Vaswani et al. encoding. pos: (..., L) integer or float positions -> (..., L, dim)."""
    half = dim // 2
    freqs = torch.exp(-math.log(10000.0) * torch.arange(half, device=pos.device, dtype=torch.float32) / half)
    args = pos.float().unsqueeze(-1) * freqs  # (..., L, half)
    pe = torch.stack([torch.sin(args), torch.cos(args)], dim=-1).flatten(-2)  # interleaved sin/cos
    if dim % 2:
        pe = torch.cat([pe, torch.zeros_like(pe[..., :1])], dim=-1)
    return pe


class TransformerLayer(nn.Module):
    """Pre-norm layer: x + SA(LN1(x)), then x + FFN(LN2(x)).

    forward(x (B, L, d), key_padding_mask (B, L) bool or None, True = padding) -> (B, L, d)."""

    def __init__(self, d_model: int, heads: int, dim_ff: int, dropout: float = 0.0):
        super().__init__()
        if d_model % heads:
            raise ValueError(f"d_model {d_model} is not divisible by heads {heads}")
        self.heads, self.dropout = heads, dropout
        self.norm1 = nn.LayerNorm(d_model)  # one LayerNorm per sub-block (not shared)
        self.qkv = nn.Linear(d_model, 3 * d_model)
        self.proj = nn.Linear(d_model, d_model)
        self.norm2 = nn.LayerNorm(d_model)
        self.ffn = nn.Sequential(nn.Linear(d_model, dim_ff), nn.GELU(), nn.Dropout(dropout), nn.Linear(dim_ff, d_model))
        self.drop = nn.Dropout(dropout)

    def attend(self, x: Tensor, key_padding_mask: Tensor | None = None) -> Tensor:
        B, L, D = x.shape
        q, k, v = self.qkv(x).view(B, L, 3, self.heads, D // self.heads).permute(2, 0, 3, 1, 4).unbind(0)
        mask = None if key_padding_mask is None else (~key_padding_mask).view(B, 1, 1, L)
        y = F.scaled_dot_product_attention(q, k, v, attn_mask=mask, dropout_p=self.dropout if self.training else 0.0)
        return self.proj(y.transpose(1, 2).reshape(B, L, D))

    def forward(self, x: Tensor, key_padding_mask: Tensor | None = None) -> Tensor:
        x = x + self.drop(self.attend(self.norm1(x), key_padding_mask))
        return x + self.drop(self.ffn(self.norm2(x)))


class TransformerEncoder(nn.Module):
    """Stack of :class:`TransformerLayer` with positional encoding over the sequence index.

    forward(x (B, L, d), key_padding_mask (B, L) bool | None (True = padding),
    positions (B, L) or (L,) | None) -> (B, L, d). ``positions`` defaults to 0 .. L-1 (the
    index in the sequence); pass explicit ones e.g. to give a proposal token its own slot.
    ``pos_encoding=False`` skips the encoding (set-like inputs); ``pos_scale`` multiplies it.
    The encoding has amplitude 1 per channel (norm sqrt(d / 2)), as large as the tokens it is
    added to, so at scale 1 attention at initialisation follows position rather than content;
    the verifier uses a small scale (docs/design.md, "The verifier's inputs"). A final
    LayerNorm is applied (pre-norm stacks need one).
    """

    def __init__(
        self,
        d_model: int = 128,
        heads: int = 4,
        layers: int = 4,
        dim_ff: int = 256,
        dropout: float = 0.0,
        pos_encoding: bool = True,
        pos_scale: float = 1.0,
    ):
        super().__init__()
        self.d_model, self.pos_encoding, self.pos_scale = d_model, pos_encoding, float(pos_scale)
        self.layers = nn.ModuleList([TransformerLayer(d_model, heads, dim_ff, dropout) for _ in range(layers)])
        self.norm = nn.LayerNorm(d_model)

    def forward(self, x: Tensor, key_padding_mask: Tensor | None = None, positions: Tensor | None = None) -> Tensor:
        B, L, D = x.shape
        if self.pos_encoding:
            if positions is None:
                positions = torch.arange(L, device=x.device)  # sequence index, never batch index
            x = x + self.pos_scale * sinusoidal_positions(positions, D).to(x.dtype).expand(B, L, D)
        for layer in self.layers:
            x = layer(x, key_padding_mask)
        return self.norm(x)
