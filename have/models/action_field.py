"""Action fields: an action (contact point g, unit direction d) as 3 extra channels on a cloud.

Paper Sec. 5.3 (dense) and App. D.2 (sparse ablation). Both accept any leading batch shape:

    points (..., P, 3), g (..., 3), d (..., 3)

* dense:  channel_i = d * exp(-c ||p_i - g||^2)   -> (..., P, 3)
* sparse: channel_i = d at the point nearest to g, 0 elsewhere -> (..., P, 3) and that point's
  index (...,); the verifier keeps that point in the first down-sampling of its PointNet++.

``c`` is in 1 / (unit of the cloud)^2; with clouds in metres the authors' release uses
c = 5 m^-2 (the field falls to 1/e at 0.45 m from the contact point, to 0.5 at 0.37 m).
The direction is used as given (callers pass unit vectors).
"""

from __future__ import annotations

import torch
from torch import Tensor

from have.models.configs import DEFAULT_C

__all__ = ["DEFAULT_C", "dense_action_field", "sparse_action_field", "nearest_point_index", "field_summary"]


def dense_action_field(points: Tensor, g: Tensor, d: Tensor, c: float = DEFAULT_C) -> Tensor:
    """d * exp(-c ||p_i - g||^2) for every point: (..., P, 3)."""
    d2 = (points - g.unsqueeze(-2)).pow(2).sum(-1, keepdim=True)  # (..., P, 1)
    return d.unsqueeze(-2).to(points.dtype) * torch.exp(-float(c) * d2)


def nearest_point_index(points: Tensor, g: Tensor) -> Tensor:
    """Index of the point of ``points`` (..., P, 3) nearest to ``g`` (..., 3): (...,) long."""
    return (points - g.unsqueeze(-2)).pow(2).sum(-1).argmin(-1)


def sparse_action_field(points: Tensor, g: Tensor, d: Tensor) -> tuple[Tensor, Tensor]:
    """d at the point nearest to g only. Returns (field (..., P, 3), index (...,) long)."""
    idx = nearest_point_index(points, g)  # (...,)
    onehot = torch.zeros(points.shape[:-1], dtype=points.dtype, device=points.device)  # (..., P)
    onehot.scatter_(-1, idx.unsqueeze(-1), 1.0)
    return onehot.unsqueeze(-1) * d.unsqueeze(-2).to(points.dtype), idx


def field_summary(points: Tensor, field: Tensor, sharpen: float) -> Tensor:
    """Where an action field acts and in which direction, read back from the field alone.

    points (..., P, 3), field (..., P, 3) -> (..., 6): the centroid of the points weighted by
    ``|field| ** sharpen`` and the mean field direction under the same weights. On a dense field
    |field| = exp(-c r^2), so the weights are exp(-sharpen c r^2): with sharpen 10 and c 5 they fall
    to 1/e at 0.14 m, and the centroid lands on the contact point's neighbourhood of the cloud. On
    a sparse field the centroid is the contact point. A function of the field only, so it is
    defined (and differentiable) for any field a caller scores, e.g. a predicted 3DAF.
    """
    mag = field.norm(dim=-1)  # (..., P)
    # normalise before the power: exp(sharpen * log(m / max m)) without underflow at large sharpen
    w = torch.exp(float(sharpen) * (torch.log(mag.clamp_min(1e-30)) - torch.log(mag.amax(-1, keepdim=True).clamp_min(1e-30))))
    w = w / w.sum(-1, keepdim=True).clamp_min(1e-12)
    centroid = (w.unsqueeze(-1) * points).sum(-2)  # (..., 3)
    direction = (w.unsqueeze(-1) * field / mag.clamp_min(1e-12).unsqueeze(-1)).sum(-2)  # (..., 3)
    return torch.cat([centroid, direction], dim=-1)
