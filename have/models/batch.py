"""The tensor contract between verifier datasets, policies and verifier models.

A :class:`VerifierBatch` is what ``have.data`` collates from HDF5 samples and what a policy builds
at test time from its live history; every verifier variant consumes it. Shapes use

    B  samples in the batch          P  points per cloud
    K  history steps (padded)        M  proposals per sample (padded)

Padded entries have ``*_mask == False`` and must never change a score.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import torch


@dataclass
class VerifierBatch:
    """One batch of verifier inputs (and, for training, targets)."""

    points: torch.Tensor  # (B, P, 3) current observation o_t, world frame
    hist_points_before: torch.Tensor  # (B, K, P, 3) o_{i-1}, the cloud each history action was chosen on
    hist_points_after: torch.Tensor  # (B, K, P, 3) o_i, the cloud after it (the pcd_as_result ablation)
    hist_flow: torch.Tensor  # (B, K, P, 3) observation flow of o_{i-1}'s points (GT or estimated)
    hist_action_point: torch.Tensor  # (B, K, 3) contact point g of history action i, on o_{i-1}
    hist_action_dir: torch.Tensor  # (B, K, 3) unit pull direction d of history action i
    hist_mask: torch.Tensor  # (B, K) bool, True for real history steps
    prop_action_point: torch.Tensor  # (B, M, 3) proposal contact points, on o_t
    prop_action_dir: torch.Tensor  # (B, M, 3) unit proposal directions
    prop_mask: torch.Tensor  # (B, M) bool, True for real proposals
    prop_target: torch.Tensor | None = None  # (B, M) proposal targets in [-1, 1] (training only)
    hist_target: torch.Tensor | None = None  # (B, K) history targets in [-1, 1] (training only)

    def to(self, device: torch.device | str) -> "VerifierBatch":
        """The same batch on `device` (None fields stay None)."""
        return VerifierBatch(**{f.name: _to(getattr(self, f.name), device) for f in fields(self)})

    @property
    def sizes(self) -> tuple[int, int, int, int]:
        """(B, K, M, P)."""
        b, k = self.hist_mask.shape
        return b, k, self.prop_mask.shape[1], self.points.shape[1]


def _to(t: torch.Tensor | None, device) -> torch.Tensor | None:
    return None if t is None else t.to(device)
