"""What every verifier variant shares (paper Sec. 5.2-5.3): one decision's inputs, the building
blocks, and :class:`VerifierBase` (action encoding, padding, the batched scoring API, the losses).

The variants themselves: :class:`have.models.verifier.HAVEVerifier` (explicit attention) and
:class:`have.models.verifier_vanilla.VanillaTransformerVerifier` (App. D.3); their construction
and checkpoints in :mod:`have.models.verifier`. Shapes: B decisions, K history steps, M (or R)
proposals, P points, d = ``cfg.d_model``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping, NamedTuple

import torch
import torch.nn as nn
from torch import Tensor

from have.models.batch import VerifierBatch
from have.models.action_field import dense_action_field, field_summary, sparse_action_field
from have.models.configs import VerifierConfig
from have.nn.pointnet2 import Grouping, PointNet2Config, PointNet2Global, SALevel, repeat_batch

__all__ = ["History", "HistoryEncoding", "ScoreDecoder", "ExplicitAttention", "ActionEncoder", "VerifierBase"]


# -----------------------------------------------------------------------------
# inputs of one decision


@dataclass
class History:
    """The K past steps of one decision (K may be 0). Shapes (K, P, 3) / (K, 3)."""

    points_before: Tensor  # (K, P, 3) o_{i-1}: the cloud action i was chosen on
    flow: Tensor  # (K, P, 3) observation flow of o_{i-1}'s points (GT or estimated)
    action_point: Tensor  # (K, 3) contact point g_i on o_{i-1}
    action_dir: Tensor  # (K, 3) unit direction d_i
    points_after: Tensor | None = None  # (K, P, 3) o_i; needed by result="pcd" only

    @classmethod
    def empty(cls, num_points: int, device=None, dtype=torch.float32) -> "History":
        z3 = torch.zeros(0, num_points, 3, device=device, dtype=dtype)
        z1 = torch.zeros(0, 3, device=device, dtype=dtype)
        return cls(z3, z3.clone(), z1, z1.clone(), z3.clone())

    @classmethod
    def from_mapping(cls, m: Mapping[str, Any]) -> "History":
        keys = ("points_before", "flow", "action_point", "action_dir", "points_after")
        unknown = sorted(set(m) - set(keys))
        if unknown:
            raise ValueError(f"unknown history keys {unknown}; valid: {list(keys)}")
        return cls(**{k: m[k] for k in keys if k in m})

    def __len__(self) -> int:
        return int(self.points_before.shape[0])


class HistoryEncoding(NamedTuple):
    """What :meth:`VerifierBase.encode_history` computes once per decision (batch B)."""

    tokens: Tensor  # (B, K, d) history-action embeddings a_i_emb (HAVE) / fused tokens (vanilla)
    values: Tensor  # (B, K, d) values W_v f_i' (HAVE) / result features f_i (vanilla, informative only)
    hist_scores: Tensor  # (B, K) history-score predictions (0 at padding)
    mask: Tensor  # (B, K) bool, True = real step
    positions: Tensor  # (B, K) long, 1-based rank among the real steps (sequence index)


def _as(x, ref: Tensor) -> Tensor:
    return torch.as_tensor(x, device=ref.device, dtype=ref.dtype)


# -----------------------------------------------------------------------------
# building blocks


class ScoreDecoder(nn.Module):
    """D_score: MLP d -> d -> d/2 -> 1 with ReLU, tanh on the output. (..., d) -> (...)."""

    def __init__(self, d: int):
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(d, d), nn.ReLU(), nn.Linear(d, d // 2), nn.ReLU(), nn.Linear(d // 2, 1), nn.Tanh()
        )

    def forward(self, x: Tensor) -> Tensor:
        return self.net(x).squeeze(-1)


class ExplicitAttention(nn.Module):
    """v = softmax([q . k_i (i real), mu_qk] / sqrt(d)) [v_i, v_u] (single head, paper Sec. 5.2).

    ``mu_qk`` (buffer, in Q K^T units) is the logit of the unconditional slot. In training mode
    every call with at least one real logit updates it: the first such call sets it to
    (max + min) / 2 of that batch's real logits, later calls take an EMA with ``momentum``.
    In eval mode it is frozen. ``mu_initialised`` (bool buffer) records the first update.
    """

    def __init__(self, d: int, momentum: float = 0.99):
        super().__init__()
        self.d, self.momentum = int(d), float(momentum)
        self.register_buffer("mu_qk", torch.zeros(()))
        self.register_buffer("mu_initialised", torch.zeros((), dtype=torch.bool))

    @torch.no_grad()
    def _update(self, logits: Tensor, mask: Tensor) -> None:
        # branch-free (no host sync on GPU): a batch without real logits changes nothing
        lg = logits.detach().float()
        hi = lg.masked_fill(~mask, float("-inf")).amax() if lg.numel() else lg.new_tensor(float("-inf"))
        lo = lg.masked_fill(~mask, float("inf")).amin() if lg.numel() else lg.new_tensor(float("inf"))
        has = mask.any()
        new = torch.where(has, 0.5 * (hi + lo), self.mu_qk)
        ema = self.momentum * self.mu_qk + (1.0 - self.momentum) * new
        self.mu_qk.copy_(torch.where(self.mu_initialised, ema, new))
        self.mu_initialised.logical_or_(has)

    def forward(self, q: Tensor, k: Tensor, v: Tensor, v_u: Tensor, mask: Tensor) -> Tensor:
        """q (R, d), k (R, K, d), v (R, K, d), v_u (R, d), mask (R, K) True = real -> (R, d)."""
        logits = torch.einsum("rd,rkd->rk", q, k)  # (R, K) raw Q K^T
        if self.training:
            self._update(logits, mask)
        logits = logits.masked_fill(~mask, float("-inf"))
        mu = self.mu_qk.to(logits.dtype).expand(logits.shape[0], 1)  # (R, 1)
        w = torch.softmax(torch.cat([logits, mu], dim=1) / math.sqrt(self.d), dim=1)  # (R, K+1)
        vals = torch.cat([v.masked_fill(~mask.unsqueeze(-1), 0.0), v_u.unsqueeze(1)], dim=1)  # (R, K+1, d)
        return torch.einsum("rk,rkd->rd", w, vals)


class ActionEncoder(PointNet2Global):
    """E_action: PointNet++ over a cloud with the 3 action channels -> (d,), plus (when
    ``summary`` > 0) an MLP of the field's Fourier-encoded centroid and mean direction.

    forward(xyz (B, P, 3), field (B', P, 3), grouping=None) -> (B', d), B' = B * R as in
    :class:`PointNet2Global`. Without the summary its parameters are exactly PointNet2Global's.
    """

    FREQS = (1.0, 2.0, 4.0, 8.0)  # x pi rad / m: wavelengths 2 m (object scale) to 0.25 m (a handle's)

    def __init__(self, out_dim: int, cfg: PointNet2Config, summary: float = 0.0):
        super().__init__(3, out_dim, cfg)
        self.summary = float(summary)
        if self.summary > 0:
            n_in = 6 + 2 * 3 * len(self.FREQS)
            self.summary_mlp = nn.Sequential(nn.Linear(n_in, out_dim), nn.ReLU(), nn.Linear(out_dim, out_dim))

    def forward(self, xyz: Tensor, features: Tensor | None = None, grouping: Grouping | None = None) -> Tensor:
        out = super().forward(xyz, features, grouping)
        if self.summary <= 0:
            return out
        s = field_summary(repeat_batch(xyz, features.shape[0]), features, self.summary)  # (B', 6)
        ang = s[:, None, :3] * (math.pi * s.new_tensor(self.FREQS))[:, None]  # (B', F, 3)
        return out + self.summary_mlp(torch.cat([s, ang.sin().flatten(1), ang.cos().flatten(1)], dim=1))


def _index_grouping(g: Grouping, idx: Tensor) -> Grouping:
    """The grouping of clouds ``idx`` (R,) of ``g``: batch R (one row per encoded sample)."""
    levels = tuple(SALevel(l.centers[idx], l.xyz[idx], l.neighbors[idx]) for l in g.levels)
    interp = tuple((i[idx], w[idx]) for i, w in g.interp)
    return Grouping(levels, interp)


def _swap_to_front(x: Tensor, idx: Tensor) -> Tensor:
    """Swap point idx[r] with point 0 in every row r of x (R, P, C)."""
    r = torch.arange(x.shape[0], device=x.device)
    out = x.clone()
    first = x[:, 0].clone()
    out[:, 0] = x[r, idx]
    out[r, idx] = first
    return out


# -----------------------------------------------------------------------------
# the shared plumbing of every variant


class VerifierBase(nn.Module):
    """What every verifier variant shares: action encoding, padding handling, the batched
    scoring API, the losses. Subclasses implement :meth:`encode_history` and
    :meth:`score_proposals`.

    Counters (plain ints, not state): ``history_encodings`` counts :meth:`encode_history`
    calls (a decision must encode its history once, whatever N).
    """

    def __init__(self, cfg: VerifierConfig):
        super().__init__()
        self.cfg = cfg
        self.d = cfg.d_model
        self.history_encodings = 0
        # E_action: cloud + 3 action channels -> (d,)
        self.action_encoder = ActionEncoder(cfg.d_model, cfg.pointnet(), cfg.action_summary)

    # -- action encoding -----------------------------------------------------------------

    def encode_actions(self, points: Tensor, g: Tensor, d: Tensor, cloud: Tensor, grouping: Grouping | None = None) -> Tensor:
        """E_action of R actions. points (C, P, 3) clouds; g, d (R, 3); cloud (R,) long: the
        cloud of each action; grouping: a plan of ``points`` (computed here if None).
        Returns (R, d). Dense fields of actions on one cloud share its grouping; the sparse
        ablation plans each action separately with its contact point forced into the first
        down-sampling (and moved to index 0, so every ball that contains it lists it)."""
        R = g.shape[0]
        if R == 0:
            return points.new_zeros(0, self.d)
        pts = points[cloud]  # (R, P, 3)
        if self.cfg.action == "dense":
            field = dense_action_field(pts, g, d, self.cfg.c)  # (R, P, 3)
            if grouping is None:
                grouping = self.action_encoder.plan(points)
            C = points.shape[0]
            if R % C == 0 and torch.equal(cloud, torch.arange(C, device=cloud.device).repeat_interleave(R // C)):
                # R // C actions per cloud, contiguous: the repeat_interleave layout, no copies
                return self.action_encoder(points, field, grouping)
            return self.action_encoder(pts, field, _index_grouping(grouping, cloud))
        field, idx = sparse_action_field(pts, g, d)  # (R, P, 3), (R,)
        pts, field = _swap_to_front(pts, idx), _swap_to_front(field, idx)
        plan = self.action_encoder.plan(pts, keep=torch.zeros(R, dtype=torch.long, device=pts.device))
        return self.action_encoder(pts, field, plan)

    # -- to implement ----------------------------------------------------------------------

    def encode_history(
        self,
        points_before: Tensor,
        flow: Tensor,
        action_point: Tensor,
        action_dir: Tensor,
        mask: Tensor,
        points_after: Tensor | None = None,
    ) -> HistoryEncoding:
        """Encode the (B, K) history once (shapes as in VerifierBatch)."""
        raise NotImplementedError

    def score_embeddings(self, a_hat: Tensor, b_idx: Tensor, hist: HistoryEncoding) -> dict[str, Tensor | None]:
        """Scores of R proposals from their E_action embeddings a_hat (R, d); b_idx (R,) the
        history (batch row of ``hist``) of each. Returns dict(scores (R,), uncond (R,) or None)."""
        raise NotImplementedError

    def score_proposals(
        self, points: Tensor, prop_point: Tensor, prop_dir: Tensor, prop_mask: Tensor, hist: HistoryEncoding
    ) -> dict[str, Tensor | None]:
        """Score (B, M) proposals on the clouds points (B, P, 3) against an encoded history:
        dict(scores, uncond) (B, M), 0 at padding (uncond None for vanilla_transformer).
        Padded proposals are never encoded."""
        B, M = prop_mask.shape
        prop_mask = prop_mask.bool()
        b_idx, _ = real = prop_mask.nonzero(as_tuple=True)  # the R real proposals
        if b_idx.numel() == 0:
            z = points.new_zeros(B, M)
            return {"scores": z, "uncond": None if self.cfg.variant != "have" else z.clone()}
        # E_action of the R proposal fields against one grouping per current cloud
        a_hat = self.encode_actions(points, prop_point[real], prop_dir[real], b_idx)  # (R, d)
        out = self.score_embeddings(a_hat, b_idx, hist)
        return {k: None if v is None else _scatter(v, prop_mask) for k, v in out.items()}

    # -- the API -----------------------------------------------------------------------------

    def forward(self, batch: VerifierBatch) -> dict[str, Tensor | None]:
        """dict(scores (B, M), uncond (B, M) or None (vanilla), hist_scores (B, K)); 0 at padding."""
        hist = self.encode_history(
            batch.hist_points_before,
            batch.hist_flow,
            batch.hist_action_point,
            batch.hist_action_dir,
            batch.hist_mask.bool(),
            batch.hist_points_after,
        )
        out = self.score_proposals(batch.points, batch.prop_action_point, batch.prop_action_dir, batch.prop_mask.bool(), hist)
        out["hist_scores"] = hist.hist_scores
        return out

    def loss(self, batch: VerifierBatch, out: dict | None = None) -> tuple[Tensor, dict[str, Tensor]]:
        """Weighted sum of the masked MSEs: final, unconditional, history. Returns (total,
        parts) with parts = dict(final, uncond, hist, total), detached. A loss with no real
        entries (e.g. no history in the batch) is 0."""
        if batch.prop_target is None or batch.hist_target is None:
            raise ValueError("loss needs prop_target and hist_target")
        out = self(batch) if out is None else out
        pm, hm = batch.prop_mask.bool(), batch.hist_mask.bool()
        final = _masked_mse(out["scores"], batch.prop_target, pm)
        parts = {"final": final}
        total = self.cfg.w_final * final
        if out.get("uncond") is not None:
            uncond = _masked_mse(out["uncond"], batch.prop_target, pm)
            parts["uncond"] = uncond
            if self.cfg.w_uncond > 0:
                total = total + self.cfg.w_uncond * uncond
        hist = _masked_mse(out["hist_scores"], batch.hist_target, hm)
        parts["hist"] = hist
        if self.cfg.w_hist > 0:
            total = total + self.cfg.w_hist * hist
        parts["total"] = total
        return total, {k: v.detach() for k, v in parts.items()}

    @property
    def device(self) -> torch.device:
        return next(self.parameters()).device

    @torch.no_grad()
    def score(
        self,
        points: Tensor,
        proposals_point: Tensor,
        proposals_dir: Tensor,
        history: History | Mapping[str, Any] | None = None,
    ) -> Tensor:
        """Scores (N,) in [-1, 1] of the N proposals of one decision, in eval mode, no grad.

        points (P, 3) the current cloud o_t; proposals_point / proposals_dir (N, 3);
        history: a :class:`History` (or a dict with its field names) of K >= 0 steps, or None
        for no history. The history is encoded once and shared by all N proposals.
        Inputs are moved to the model's device; the result lives there too.
        """
        ref = next(self.parameters())
        was_training = self.training
        self.eval()
        try:
            pts = _as(points, ref)
            hist = self._encode_one_history(history, pts.shape[0], ref)
            pp = _as(proposals_point, ref).reshape(1, -1, 3)
            pd = _as(proposals_dir, ref).reshape(1, -1, 3)
            pm = torch.ones(pp.shape[:2], dtype=torch.bool, device=ref.device)
            return self.score_proposals(pts.unsqueeze(0), pp, pd, pm, hist)["scores"][0]
        finally:
            self.train(was_training)

    def score_action_fields(
        self, points: Tensor, fields: Tensor, history: History | Mapping[str, Any] | None = None
    ) -> Tensor:
        """Scores (N,) of N dense action fields (N, P, 3) given directly as the 3 action
        channels on points (P, 3), differentiable with respect to ``fields`` (e.g. a predicted
        3DAF, for classifier guidance with the verifier's gradient, paper App. E.5): take
        ``torch.autograd.grad(scores.sum(), fields)``. Eval mode; the history is encoded once,
        without grad. Dense action representation only. With fields =
        ``dense_action_field(points, g, d, cfg.c)`` this equals ``score(points, g, d, history)``.
        To score many field batches on one decision, use :meth:`action_field_scorer`.
        """
        was_training = self.training
        try:
            return self.action_field_scorer(points, history)(fields)
        finally:
            self.train(was_training)

    def action_field_scorer(
        self, points: Tensor, history: History | Mapping[str, Any] | None = None
    ) -> Callable[[Tensor], Tensor]:
        """``fields (N, P, 3) -> scores (N,)`` of :meth:`score_action_fields` on one decision, with
        the history encoded and the cloud's PointNet++ grouping planned once, not at every call
        (classifier guidance calls it at every denoising step; at K = 30 history steps the history
        encoding is ~90 % of a score call, measured on CPU). Puts the model in eval mode."""
        if self.cfg.action != "dense":
            raise ValueError("score_action_fields needs action='dense'")
        ref = next(self.parameters())
        self.eval()
        pts = _as(points, ref)
        with torch.no_grad():
            hist = self._encode_one_history(history, pts.shape[0], ref)
            grouping = self.action_encoder.plan(pts[None])

        def scores(fields: Tensor) -> Tensor:
            f = fields.to(device=ref.device, dtype=ref.dtype)
            a_hat = self.action_encoder(pts[None], f, grouping)  # (N, d), repeat layout
            b_idx = torch.zeros(f.shape[0], dtype=torch.long, device=ref.device)
            return self.score_embeddings(a_hat, b_idx, hist)["scores"]

        return scores

    def _encode_one_history(self, history, num_points: int, ref: Tensor) -> HistoryEncoding:
        """encode_history of one decision's History / dict / None at batch 1."""
        if history is None:
            history = History.empty(num_points, ref.device, ref.dtype)
        elif not isinstance(history, History):
            history = History.from_mapping(history)
        K = len(history)
        pb = _as(history.points_before, ref)[None]  # (1, K, P_h, 3)
        if pb.ndim != 4 or pb.shape[-1] != 3:
            raise ValueError(f"history.points_before must be (K, P, 3), got {tuple(pb.shape[1:])}")
        fl = _as(history.flow, ref).reshape(pb.shape)
        after = history.points_after
        pa = _as(after, ref).reshape(pb.shape) if after is not None else None
        if self.cfg.result == "pcd" and pa is None and K > 0:
            raise ValueError("result='pcd' needs history.points_after")
        return self.encode_history(
            pb,
            fl,
            _as(history.action_point, ref).reshape(1, K, 3),
            _as(history.action_dir, ref).reshape(1, K, 3),
            torch.ones(1, K, dtype=torch.bool, device=ref.device),
            pa,
        )

    @torch.no_grad()
    def score_batch(self, batch: VerifierBatch) -> Tensor:
        """Eval-mode, no-grad scores (B, M) of a whole VerifierBatch (0 at padded proposals)."""
        was_training = self.training
        self.eval()
        try:
            return self(batch)["scores"]
        finally:
            self.train(was_training)

    # -- helpers for subclasses ------------------------------------------------------------

    @staticmethod
    def _positions(mask: Tensor) -> Tensor:
        """1-based rank of each step among the real steps (B, K) long (padding-invariant)."""
        return mask.long().cumsum(1)

    @staticmethod
    def _safe_kpm(mask: Tensor) -> Tensor:
        """Key-padding mask (True = padding) for mask (B, L) True = real; rows without any
        real entry are left unmasked (their outputs are discarded) so attention never sees a
        fully masked row (NaN)."""
        empty = ~mask.any(1, keepdim=True)
        return ~(mask | empty)


def _masked_mse(pred: Tensor, target: Tensor, mask: Tensor) -> Tensor:
    """Mean of (pred - target)^2 over the True entries of mask; 0 when there are none."""
    diff = torch.where(mask, pred - target.to(pred.dtype), torch.zeros_like(pred))
    return diff.pow(2).sum() / mask.sum().clamp_min(1)


def _scatter(rows: Tensor, mask: Tensor) -> Tensor:
    """Place rows (S, ...) at the True entries of mask (B, K) -> (B, K, ...) with zeros elsewhere."""
    out = rows.new_zeros(*mask.shape, *rows.shape[1:])
    out[mask] = rows
    return out
