"""Validation metrics of flow generators.

Cosine error of a predicted 3DAF against the ground truth: the mean over the *moving* points
(part mask, and GT flow non-zero, as FlowBot3D's ``flow_metrics``) of 1 - cos(pred_i, gt_i),
in [0, 2] (0 = every direction right; a zero prediction scores 1). A multimodal generator is
judged winner-take-all over K samples: the smallest cosine error among the K (FlowBotHD's
protocol: some sample should find the true mode). A cloud without moving points has no defined
error: NaN, which aggregations skip.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor

__all__ = ["cosine_error", "wta_cosine_error", "wta_cosine_error_batch", "nan_mean"]


def cosine_error(pred: Tensor, gt: Tensor, mask: Tensor | None = None) -> Tensor:
    """pred (..., P, 3), gt and mask broadcastable to it ((..., P, 3) / (..., P)) -> (...)."""
    gt = gt.expand_as(pred)
    moving = gt.norm(dim=-1) > 0
    if mask is not None:
        moving = moving & mask.bool().expand(moving.shape)
    m = moving.to(pred.dtype)
    err = 1.0 - F.cosine_similarity(pred, gt, dim=-1, eps=1e-8)  # (..., P)
    n = m.sum(-1)
    out = (err * m).sum(-1) / n.clamp_min(1.0)
    return torch.where(n > 0, out, torch.full_like(out, float("nan")))


def wta_cosine_error_batch(samples: Tensor, gt: Tensor, mask: Tensor | None = None) -> Tensor:
    """samples (B, K, P, 3), gt (B, P, 3), mask (B, P) | None -> (B,) min over K of the cosine error."""
    m = None if mask is None else mask.unsqueeze(1)
    return cosine_error(samples, gt.unsqueeze(1), m).amin(dim=1)


def wta_cosine_error(samples: Tensor, gt: Tensor, mask: Tensor | None = None) -> float:
    """samples (K, P, 3), gt (P, 3), mask (P,) | None -> the smallest cosine error among the K."""
    if samples.ndim != 3 or gt.shape != samples.shape[1:]:
        raise ValueError(f"expected samples (K, P, 3) and gt (P, 3), got {tuple(samples.shape)}, {tuple(gt.shape)}")
    m = None if mask is None else mask[None]
    return float(wta_cosine_error_batch(samples[None], gt[None], m)[0])


def nan_mean(values: list[float]) -> float:
    """Mean of the finite values (NaN if none)."""
    v = [x for x in values if math.isfinite(x)]
    return sum(v) / len(v) if v else float("nan")
