"""FlowBot3D baseline (Eisner et al., 2022): a PointNet++ segmentation-style network that
regresses the 3D articulation flow directly (no diffusion, one deterministic prediction).

Loss (FlowBot3D's ``artflownet_loss``): the per-point squared L2 error summed over the 3
components, averaged over each cloud's points so that every cloud weighs the same, averaged
over the batch. An optional (1 - cosine) term on the moving points (GT flow non-zero, or the
part mask) is weighted by ``cos_weight`` (0 in FlowBot3D's release); both terms are always
reported.
"""

from __future__ import annotations

from typing import Any

import torch
import torch.nn as nn
import torch.nn.functional as F
from torch import Tensor

from have.models.configs import FlowBot3DConfig
from have.models.generator import ConfigModelMixin, batch_field, batch_mask, subsample_clouds
from have.nn.pointnet2 import PointNet2Dense

__all__ = ["FlowBot3D", "flowbot3d_loss"]


def _moving(flow: Tensor, mask: Tensor | None) -> Tensor:
    moving = flow.norm(dim=-1) > 0
    return moving if mask is None else (mask.bool() & moving)


def flowbot3d_loss(pred: Tensor, gt: Tensor, mask: Tensor | None = None) -> tuple[Tensor, Tensor]:
    """(l2, cos): pred, gt (B, P, 3); mask (B, P) or None. l2 = mean_b mean_p ||pred - gt||^2;
    cos = mean over clouds of mean over moving points of (1 - cos(pred, gt)) (clouds without
    moving points contribute 0)."""
    l2 = (pred - gt).pow(2).sum(-1).mean(-1).mean()
    m = _moving(gt, mask).to(pred.dtype)  # (B, P)
    cos = F.cosine_similarity(pred, gt, dim=-1, eps=1e-8)  # (B, P)
    per = ((1.0 - cos) * m).sum(-1) / m.sum(-1).clamp_min(1.0)
    return l2, per.mean()


class FlowBot3D(ConfigModelMixin, nn.Module):
    """forward(points (B, P, 3), grouping=None) -> flow (B, P, 3)."""

    config_class = FlowBot3DConfig

    def __init__(self, cfg: FlowBot3DConfig | None = None):
        super().__init__()
        self.cfg = cfg = cfg or FlowBot3DConfig()
        self.encoder = PointNet2Dense(0, cfg.feat_dim, cfg.dense_encoder())  # positions only
        self.head = nn.Sequential(nn.ReLU(), nn.Linear(cfg.feat_dim, 3))

    def forward(self, points: Tensor, grouping=None) -> Tensor:
        return self.head(self.encoder(points, None, grouping))

    def loss(self, batch: Any) -> tuple[Tensor, dict[str, Tensor]]:
        """Batch: {points, flow, [mask | part_mask]} (dict or GeneratorBatch); clouds above
        cfg.points points are randomly subsampled to it."""
        points, flow, mask = subsample_clouds(self.cfg.points, batch_field(batch, "points"), batch_field(batch, "flow"),
                                              batch_mask(batch))
        pred = self(points)
        l2, cos = flowbot3d_loss(pred, flow, mask)
        loss = self.cfg.l2_weight * l2 + self.cfg.cos_weight * cos
        return loss, {"l2": l2.detach(), "cos": cos.detach()}

    @torch.no_grad()
    def sample(self, points: Tensor, n: int = 1, **_: Any) -> Tensor:
        """The policy interface of the generators: (B, P, 3) -> (B, n, P, 3); the n "samples"
        are the one deterministic prediction repeated (other sampling arguments are ignored)."""
        pred = self(points)
        return pred.unsqueeze(1).expand(-1, n, -1, -1).contiguous()

    @torch.no_grad()
    def validation_metrics(self, batch: Any, k: int, generator: torch.Generator | None = None) -> dict[str, Tensor]:
        """Cosine error of the single prediction (winner-take-all over k = 1), (B,)."""
        from have.models.flow_metrics import wta_cosine_error_batch

        points, flow, mask = subsample_clouds(self.cfg.points, batch_field(batch, "points"), batch_field(batch, "flow"),
                                              batch_mask(batch), generator=generator)
        return {"wta_cos_err": wta_cosine_error_batch(self.sample(points, 1), flow, mask)}
