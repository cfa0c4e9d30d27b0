"""HAVE: the History-Aware VErifier (paper Sec. 5.2-5.3, App. D; docs/method.md, "Verifier") and its ablations.

One decision: the current cloud o_t, N action proposals on it, and a history of K steps
(o_{i-1}, a_i, o_i). The verifier scores every proposal in [-1, 1]:

    a_emb = E_action(dense action field of a on its cloud)      PointNet++ -> (d,)
            (+ MLP(Fourier(field summary)) with cfg.action_summary > 0: where and which way the
             field acts, docs/design.md "Where the action acts")
    f_i   = E_obs(o_{i-1} points, observation flow of step i)   PointNet++ -> (d,)
    [a_hat', a_1', .., a_K'] = ActionTransformer([a_hat_emb, a_1_emb, .., a_K_emb])
    [f_1', .., f_K']         = ObservationTransformer([f_1, .., f_K])
    v_u   = W_u a_hat_emb                                        unconditional value
    v     = softmax([a_hat' . a_i' (i = 1..K), mu_qk] / sqrt(d)) [W_v f_1', .., W_v f_K', v_u]
    s     = D_score(v) = tanh(MLP(d -> d -> d/2 -> 1))

``mu_qk`` is the logit of the unconditional slot: a running mean (EMA, momentum 0.99) of
(max + min) / 2 of each training batch's real Q K^T logits, initialised from the first
training batch (not from 0, a defect of the authors' release), updated only in training
mode, stored in the state dict and frozen in evaluation. With an empty history the softmax
has the single entry mu_qk, so v = v_u and the score is the unconditional score.

Losses (MSE, masked): final score s vs the proposal target, unconditional score D_score(v_u)
vs the same target, history score (D_score(W_v f_i') by default, the paper's shared decoder;
or a linear + tanh head on f_i', the authors' release) vs the history targets.

Efficiency (the history is shared by the N proposals of a decision):

* PointNet++ grouping depends on positions only: the N proposal fields on o_t are encoded
  against one grouping of o_t; E_action and E_obs of a history step share the grouping of
  o_{i-1}; padded steps / proposals are never encoded.
* :meth:`encode_history` runs the point encoders and the observation transformer once per
  decision; only the action transformer (whose output depends on the proposal) runs per
  proposal, over [proposal token, the K shared history-action tokens].

Inputs arrive as a :class:`have.models.batch.VerifierBatch` (training, batched evaluation) or
through :meth:`score` (one decision, what a policy calls). Padding anywhere in the history
(``hist_mask``) never changes a score: positions are the rank among the real steps.

The inputs, building blocks and :class:`VerifierBase` shared with the vanilla ablation live in
:mod:`have.models.verifier_base` (re-exported here). Variants (``VerifierConfig`` / :func:`variant_config`): ``action="sparse"`` (App. D.2),
``result="pcd"`` (App. D.4, the raw point-cloud sequence o_0 .. o_K instead of the flow),
``variant="vanilla_transformer"`` (App. D.3, in :mod:`have.models.verifier_vanilla`), loss
weights 0 for the loss ablations, and the capacity presets.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import torch
import torch.nn as nn
from torch import Tensor

from have.models.configs import _PRESET_OVERRIDES, PRESETS, VerifierConfig, variant_config  # noqa: F401 (re-exported)
from have.models.verifier_base import (ActionEncoder, ExplicitAttention, History, HistoryEncoding,  # noqa: F401 (re-exported)
                                       ScoreDecoder, VerifierBase, _scatter)
from have.models.verifier_vanilla import VanillaTransformerVerifier
from have.nn.pointnet2 import PointNet2Global
from have.nn.transformer import TransformerEncoder

__all__ = [
    "VerifierConfig",
    "PRESETS",
    "variant_config",
    "History",
    "HistoryEncoding",
    "ExplicitAttention",
    "ScoreDecoder",
    "VerifierBase",
    "HAVEVerifier",
    "build_verifier",
    "save_verifier",
    "load_verifier",
    "CHECKPOINT_FORMAT",
]

CHECKPOINT_FORMAT = "have.verifier/1"


# -----------------------------------------------------------------------------
# HAVE


class HAVEVerifier(VerifierBase):
    """The history-aware verifier with explicit attention (paper Sec. 5.2-5.3)."""

    def __init__(self, cfg: VerifierConfig):
        if cfg.variant != "have":
            raise ValueError(f"HAVEVerifier needs variant='have', got {cfg.variant!r} (use build_verifier)")
        super().__init__(cfg)
        d = cfg.d_model
        # E_obs: (o_{i-1} points, flow) -> (d,); "pcd": the raw cloud o_i, no extra channels
        self.obs_encoder = PointNet2Global(3 if cfg.result == "flow" else 0, d, cfg.pointnet())
        self.action_transformer = TransformerEncoder(d, cfg.heads, cfg.layers, cfg.ffn, cfg.dropout,
                                                     pos_scale=cfg.pos_scale)
        self.obs_transformer = TransformerEncoder(d, cfg.heads, cfg.layers, cfg.ffn, cfg.dropout,
                                                  pos_scale=cfg.pos_scale)
        self.value_proj = nn.Linear(d, d)  # W_v: history-result tokens -> values
        self.uncond_proj = nn.Linear(d, d)  # W_u: proposal embedding -> v_u
        self.attention = ExplicitAttention(d, cfg.mu_momentum)
        self.decoder = ScoreDecoder(d)
        self.hist_head = nn.Sequential(nn.Linear(d, 1), nn.Tanh()) if cfg.hist_head == "linear" else None

    def encode_history(self, points_before, flow, action_point, action_dir, mask, points_after=None) -> HistoryEncoding:
        self.history_encodings += 1
        B, K = mask.shape
        d = self.d
        mask = mask.bool()
        positions = self._positions(mask)  # (B, K)
        real = mask.nonzero(as_tuple=True)  # the S real steps
        S = int(real[0].numel())
        if S == 0:
            z = points_before.new_zeros(B, K, d)
            return HistoryEncoding(z, z, points_before.new_zeros(B, K), mask, positions)
        pb = points_before[real]  # (S, P, 3)
        # E_action and E_obs (flow) encode the same clouds: one grouping for both
        grouping = self.action_encoder.plan(pb) if self.cfg.action == "dense" else None
        cloud = torch.arange(S, device=pb.device)
        a_emb = self.encode_actions(pb, action_point[real], action_dir[real], cloud, grouping)  # (S, d)
        tokens = _scatter(a_emb, mask)  # (B, K, d)
        if self.cfg.result == "flow":
            if grouping is None:
                grouping = self.obs_encoder.plan(pb)
            f = _scatter(self.obs_encoder(pb, self.cfg.flow_scale * flow[real], grouping), mask)  # (B, K, d)
            f = self.obs_transformer(f, self._safe_kpm(mask), positions)  # (B, K, d)
        else:
            f = self._encode_pcd_sequence(points_before, points_after, mask, positions)
        values = self.value_proj(f).masked_fill(~mask.unsqueeze(-1), 0.0)  # (B, K, d)
        if self.hist_head is not None:
            hs = self.hist_head(f).squeeze(-1)
        else:
            hs = self.decoder(values)
        return HistoryEncoding(tokens, values, hs.masked_fill(~mask, 0.0), mask, positions)

    def _encode_pcd_sequence(self, points_before, points_after, mask, positions) -> Tensor:
        """App. D.4: the observation sequence o_0, o_1, .., o_K (o_0 = the first real step's
        cloud before, o_i = the cloud after step i) through E_obs (positions only) and the
        observation transformer; the token of o_i is step i's result. Returns (B, K, d)."""
        if points_after is None:
            raise ValueError("result='pcd' needs hist_points_after")
        B, K = mask.shape
        has = mask.any(1)  # (B,)
        first = mask.float().argmax(1)  # (B,) index of the first real step
        b = torch.arange(B, device=mask.device)
        o0 = points_before[b, first]  # (B, P, 3)
        seq_mask = torch.cat([has.unsqueeze(1), mask], dim=1)  # (B, 1 + K)
        clouds = torch.cat([o0.unsqueeze(1), points_after], dim=1)  # (B, 1 + K, P, 3)
        real = seq_mask.nonzero(as_tuple=True)
        emb = _scatter(self.obs_encoder(clouds[real]), seq_mask)  # (B, 1 + K, d)
        pos = torch.cat([positions.new_zeros(B, 1), positions], dim=1)  # o_0 at 0
        out = self.obs_transformer(emb, self._safe_kpm(seq_mask), pos)
        return out[:, 1:]

    def score_embeddings(self, a_hat: Tensor, b_idx: Tensor, hist: HistoryEncoding) -> dict[str, Tensor]:
        """Scores of R proposals from their E_action embeddings a_hat (R, d); b_idx (R,) the
        history (batch row of ``hist``) of each. Returns dict(scores, uncond) (R,)."""
        R = a_hat.shape[0]
        # action transformer over [proposal, history actions], history tokens shared per sample
        hm = hist.mask[b_idx]  # (R, K)
        seq = torch.cat([a_hat.unsqueeze(1), hist.tokens[b_idx]], dim=1)  # (R, 1 + K, d)
        kpm = torch.cat([hm.new_zeros(R, 1), ~hm], dim=1)  # proposal always real
        pos = torch.cat([hist.positions.new_zeros(R, 1), hist.positions[b_idx]], dim=1)
        upd = self.action_transformer(seq, kpm, pos)  # (R, 1 + K, d)
        v_u = self.uncond_proj(a_hat)  # (R, d)
        v = self.attention(upd[:, 0], upd[:, 1:], hist.values[b_idx], v_u, hm)  # (R, d)
        return {"scores": self.decoder(v), "uncond": self.decoder(v_u)}


# -----------------------------------------------------------------------------
# construction and checkpoints


def build_verifier(cfg: VerifierConfig) -> VerifierBase:
    """The model of ``cfg.variant`` (HAVEVerifier or VanillaTransformerVerifier)."""
    if cfg.variant == "have":
        return HAVEVerifier(cfg)
    return VanillaTransformerVerifier(cfg)


def save_verifier(model: VerifierBase, cfg: VerifierConfig | None, path: str | Path, extra: Mapping[str, Any] | None = None) -> None:
    """Atomically write {format, config (plain dict), state_dict, extra} to ``path``; it loads
    with ``torch.load(path, weights_only=True)``. ``extra``: plain data (e.g. epoch, metrics)."""
    from have.io import write_torch

    cfg = cfg or model.cfg
    state = {
        "format": CHECKPOINT_FORMAT,
        "config": cfg.to_dict(),
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "extra": dict(extra or {}),
    }
    write_torch(path, state)


def load_verifier(path: str | Path, map_location: str | torch.device = "cpu") -> VerifierBase:
    """Rebuild the model of a :func:`save_verifier` file (weights_only load), in eval mode."""
    from have.io import read_torch

    state = read_torch(path, map_location)
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path}: not a {CHECKPOINT_FORMAT} checkpoint")
    model = build_verifier(VerifierConfig.from_dict(state["config"]))
    model.load_state_dict(state["state_dict"])
    return model.to(map_location).eval()
