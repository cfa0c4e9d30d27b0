"""The "vanilla transformer" ablation of HAVE (paper App. D.3): no explicit attention.

Actions and results are encoded as in HAVE (E_action, E_obs), then fused per step and fed to
one end-to-end transformer:

    h_i   = [a_i_emb, f_i]              (2d)   history step i
    h_hat = [a_hat_emb, f_hat]          (2d)   the proposal with a learnable "no result" token
    [h_hat', h_1', .., h_K'] = Transformer([h_hat, h_1, .., h_K])   (width 2d)
    s     = D_score(h_hat')            tanh MLP 2d -> 2d -> d -> 1

Losses: final score, and a history score decoded from the result features f_i by a second
MLP ("encoder-decoder manner"); there is no unconditional path (``uncond`` is None and
``w_uncond`` is ignored). The same batched API as HAVE: the history (both point encoders) is
encoded once per decision; only the transformer runs per proposal.
"""

from __future__ import annotations

import torch
import torch.nn as nn

from have.models.configs import VerifierConfig
from have.models.verifier_base import HistoryEncoding, ScoreDecoder, VerifierBase, _scatter
from have.nn.pointnet2 import PointNet2Global
from have.nn.transformer import TransformerEncoder

__all__ = ["VanillaTransformerVerifier"]


class VanillaTransformerVerifier(VerifierBase):
    """App. D.3: concatenated action/result tokens through one transformer of width 2 d."""

    def __init__(self, cfg: VerifierConfig):
        if cfg.variant != "vanilla_transformer":
            raise ValueError(f"VanillaTransformerVerifier needs variant='vanilla_transformer', got {cfg.variant!r}")
        if cfg.result != "flow":
            raise ValueError("the vanilla_transformer ablation uses the observation flow (result='flow')")
        super().__init__(cfg)
        d = cfg.d_model
        self.obs_encoder = PointNet2Global(3, d, cfg.pointnet())
        self.no_result = nn.Parameter(torch.randn(d) * 0.02)  # f_hat: the proposal has no result yet
        self.transformer = TransformerEncoder(2 * d, cfg.heads, cfg.layers, cfg.ffn, cfg.dropout,
                                              pos_scale=cfg.pos_scale)
        self.decoder = ScoreDecoder(2 * d)
        self.hist_decoder = ScoreDecoder(d)  # result features f_i -> history score

    def encode_history(self, points_before, flow, action_point, action_dir, mask, points_after=None) -> HistoryEncoding:
        self.history_encodings += 1
        B, K = mask.shape
        d = self.d
        mask = mask.bool()
        positions = self._positions(mask)
        real = mask.nonzero(as_tuple=True)
        S = int(real[0].numel())
        if S == 0:
            z = points_before.new_zeros(B, K, d)
            return HistoryEncoding(z.new_zeros(B, K, 2 * d), z, z.new_zeros(B, K), mask, positions)
        pb = points_before[real]  # (S, P, 3)
        grouping = self.action_encoder.plan(pb)  # shared by E_action (dense) and E_obs
        cloud = torch.arange(S, device=pb.device)
        a_emb = self.encode_actions(pb, action_point[real], action_dir[real], cloud, grouping)  # (S, d)
        f = self.obs_encoder(pb, self.cfg.flow_scale * flow[real], grouping)  # (S, d)
        tokens = _scatter(torch.cat([a_emb, f], dim=-1), mask)  # (B, K, 2d)
        hs = _scatter(self.hist_decoder(f), mask)  # (B, K)
        return HistoryEncoding(tokens, _scatter(f, mask), hs, mask, positions)

    def score_embeddings(self, a_hat, b_idx, hist: HistoryEncoding):
        R = a_hat.shape[0]
        h_hat = torch.cat([a_hat, self.no_result.to(a_hat.dtype).expand(R, -1)], dim=-1)  # (R, 2d)
        hm = hist.mask[b_idx]
        seq = torch.cat([h_hat.unsqueeze(1), hist.tokens[b_idx]], dim=1)  # (R, 1 + K, 2d)
        kpm = torch.cat([hm.new_zeros(R, 1), ~hm], dim=1)
        pos = torch.cat([hist.positions.new_zeros(R, 1), hist.positions[b_idx]], dim=1)
        out = self.transformer(seq, kpm, pos)[:, 0]  # (R, 2d)
        return {"scores": self.decoder(out), "uncond": None}
