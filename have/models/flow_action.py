"""The one rule that turns a 3D articulation flow (3DAF) into actions (paper App. B.1).

The action of a 3DAF is the point of largest flow magnitude (largest articulation leverage,
FlowBot3D) with the unit flow direction there. Contact attempts try the top-k points in order
(``env.top_k``). The uneven-object pick-up task selects the *smallest* "pick-up flow" instead
(``largest=False``). Every policy (generator-only, HAVE, FlowBot3D, FlowBotHD, conditional
diffusion) goes through these two functions.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["flow_to_actions", "flow_to_action"]

_EPS = 1e-12


def flow_to_actions(points: Tensor, flow: Tensor, k: int = 1, largest: bool = True,
                    direction: tuple[float, float, float] | None = None) -> tuple[Tensor, Tensor]:
    """Top-k contact points of a 3DAF and their unit pull directions.

    points, flow: (..., P, 3) (leading batch dims allowed, e.g. (N, P, 3) for N sampled flows;
    points broadcast to flow's shape, so one cloud (P, 3) serves N flows).
    Returns (points (..., k', 3), dirs (..., k', 3)) with k' = min(k, P), ordered by flow
    magnitude (descending; ascending with ``largest=False``); ties go to the lower point index
    (stable sort), so the result does not depend on round-off in the sort. A direction is the
    flow divided by its norm; a point with exactly zero flow gets a zero direction (there is no
    direction to pull in), which only happens when fewer than k' points move. ``direction``: every
    action's direction instead (the pick-up task lifts straight up, and near the CoM, where its
    flow is smallest, the flow's own direction is noise).
    """
    if flow.shape[-1] != 3 or points.shape[-2:] != flow.shape[-2:]:
        raise ValueError(f"points and flow must both be (..., P, 3), got {tuple(points.shape)} and {tuple(flow.shape)}")
    if points.shape != flow.shape:  # e.g. one cloud (P, 3) for n sampled flows (n, P, 3)
        points = points.expand(flow.shape)
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    kk = min(int(k), points.shape[-2])
    mag = flow.norm(dim=-1)  # (..., P)
    order = torch.sort(mag, dim=-1, descending=largest, stable=True).indices[..., :kk]  # (..., k')
    idx = order.unsqueeze(-1).expand(*order.shape, 3)
    sel_pts = torch.gather(points, -2, idx)
    sel_flow = torch.gather(flow, -2, idx)
    sel_mag = torch.gather(mag, -1, order).unsqueeze(-1)
    if direction is not None:
        return sel_pts, torch.as_tensor(direction, dtype=sel_flow.dtype, device=sel_flow.device).expand_as(sel_flow)
    dirs = torch.where(sel_mag > _EPS, sel_flow / sel_mag.clamp_min(_EPS), torch.zeros_like(sel_flow))
    return sel_pts, dirs


def flow_to_action(points: Tensor, flow: Tensor, largest: bool = True,
                   direction: tuple[float, float, float] | None = None) -> tuple[Tensor, Tensor]:
    """The single action of a 3DAF: (point (..., 3), unit direction (..., 3))."""
    p, d = flow_to_actions(points, flow, 1, largest, direction)
    return p[..., 0, :], d[..., 0, :]
