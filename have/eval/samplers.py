"""The proposal generators of the evaluation's policies: the trained generator-type models behind
the :class:`have.eval.interface.ProposalGenerator` interface.

:class:`DiffusionSampler` (the unconditional FlowGenerator: N flows in one batched ``sample``
call), :class:`CondSampler` (the history-conditioned CondFlowGenerator) and
:class:`FlowBot3DSampler` (one deterministic regression). Each subsamples the observation to its
model's ``cfg.points`` with a torch generator seeded by the decision seed (the rule of
have.train.generator_eval.model_policy), and turns each sampled flow into one proposal with
:func:`have.models.flow_action.flow_to_actions`: its top-1 point / direction is what a verifier
scores, its top-k points are the contact candidates the env tries in order.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch

from have.eval.interface import Proposals, Step
from have.eval.scoring import _as_np, history_fields
from have.models.flow_action import flow_to_actions
from have.models.generator import subsample_clouds

__all__ = ["DiffusionSampler", "CondSampler", "FlowBot3DSampler"]


class _FlowSampler:
    """Base of the model adapters: ``sample_flows`` -> (cloud (P', 3), flows (n, P', 3)) tensors;
    ``propose`` -> :class:`Proposals` of those flows."""

    def __init__(self, model, top_k: int, device: torch.device | str | None = None, rule: dict | None = None):
        self.model = model
        self.top_k = int(top_k)
        self.rule = rule or {}  # flow_to_actions keywords (PolicyConfig.rule)
        self.device = torch.device(device) if device is not None else next(model.parameters()).device

    def _cloud(self, points: np.ndarray, seed: int) -> tuple[torch.Tensor, torch.Generator]:
        gen = torch.Generator(device=self.device).manual_seed(int(seed))
        pts = torch.as_tensor(np.asarray(points), dtype=torch.float32, device=self.device)[None]
        (pts,) = subsample_clouds(self.model.cfg.points, pts, generator=gen)
        return pts, gen

    def sample_flows(self, points: np.ndarray, n: int, history: Sequence[Step],
                     seed: int) -> tuple[torch.Tensor, torch.Tensor]:
        raise NotImplementedError

    def proposals_of(self, cloud: torch.Tensor, flows: torch.Tensor) -> Proposals:
        """One proposal per flow: cloud (P', 3), flows (n, P', 3)."""
        cand, cdir = flow_to_actions(cloud, flows, k=self.top_k, **self.rule)  # (n, k, 3)
        cand, cdir = _as_np(cand), _as_np(cdir)
        return Proposals(cand[:, 0].copy(), cdir[:, 0].copy(), cand, cdir, _as_np(cloud))

    @torch.no_grad()
    def propose(self, points: np.ndarray, n: int, history: Sequence[Step], seed: int) -> Proposals:
        cloud, flows = self.sample_flows(points, n, history, seed)
        return self.proposals_of(cloud, flows)


class DiffusionSampler(_FlowSampler):
    """The unconditional FlowGenerator: n flows in one batched ``sample`` call (history unused)."""

    @torch.no_grad()
    def sample_flows(self, points, n, history, seed):
        pts, gen = self._cloud(points, seed)
        return pts[0], self.model.sample(pts, int(n), generator=gen)[0]


class FlowBot3DSampler(_FlowSampler):
    """FlowBot3D: one deterministic prediction, repeated n times (history unused)."""

    @torch.no_grad()
    def sample_flows(self, points, n, history, seed):
        pts, _ = self._cloud(points, seed)
        return pts[0], self.model.sample(pts, int(n))[0]


class CondSampler(_FlowSampler):
    """The history-conditioned CondFlowGenerator given the last ``history_len`` steps (None: the
    checkpoint's ``history_len``; 0: all), guidance scale ``cfg_scale`` (None: the checkpoint's).
    An empty history samples the unconditional (null-token) branch."""

    def __init__(self, model, top_k: int, device=None, history_len: int | None = None,
                 cfg_scale: float | None = None, rule: dict | None = None):
        super().__init__(model, top_k, device, rule)
        self.history_len = model.cfg.history_len if history_len is None else int(history_len)
        self.cfg_scale = cfg_scale

    def kept(self, history: Sequence[Step]) -> list[Step]:
        h = list(history)
        return h[-self.history_len:] if self.history_len > 0 else h

    @torch.no_grad()
    def sample_flows(self, points, n, history, seed):
        pts, gen = self._cloud(points, seed)
        hist = history_fields(self.kept(history), self.device)
        flows = self.model.sample(pts, int(n), generator=gen, history=hist, guidance_scale=self.cfg_scale)
        return pts[0], flows[0]
