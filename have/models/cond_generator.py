"""History-conditioned 3DAF generator: the "Conditional Diffusion" baseline (paper App. D.6) and
the FlowBotHD diffuser (``history_len: 1``: conditioned on the previous step).

History encoder (the vanilla transformer of App. D.3, with the current observation in the
proposal's slot, since there is no proposal to score here):

* history step i: a_i = E_action(o_{i-1}, dense action field d_i exp(-c ||p - g_i||^2)),
  f_i = E_obs(o_{i-1}, observation flow), h_i = [a_i, f_i];
* current token: h_hat = [E_cur(o_t), f_hat] with f_hat a learnable result slot;
* a transformer (positional encoding over the sequence index: 0 for h_hat, 1..h for the kept
  history steps in order) over [h_hat, h_1 .. h_h]; the history embedding is a linear map of
  the output at h_hat, and is *added to the time-step embedding* of the DiT (adaLN-Zero).

Classifier-free guidance: in training each sample's history is replaced by a learnable
``null_token`` with probability ``p_drop_history``; a sample with no history step at all always
gets the null token. At sampling eps = eps_null + s (eps_hist - eps_null) (``guidance_scale`` s:
0 = unconditional branch, 1 = conditional branch, both computed in one batched forward
otherwise).

The history input reuses the field names of :class:`have.models.batch.VerifierBatch`:
``hist_points_before`` (B, K, P, 3), ``hist_flow`` (B, K, P, 3), ``hist_action_point``
(B, K, 3), ``hist_action_dir`` (B, K, 3), ``hist_mask`` (B, K) bool (True = real step, steps in
chronological order) - given as a VerifierBatch, any object with those attributes, or a dict
(a training batch carries them next to ``points`` / ``flow``).
"""

from __future__ import annotations

from typing import Any, Callable, Mapping, Sequence

import torch
import torch.nn as nn
from torch import Tensor
from torch.utils.data import default_collate

from have.models.action_field import dense_action_field
from have.models.configs import CondGeneratorConfig
from have.models.generator import FlowGenerator, repeat_rows, subsample_clouds
from have.nn.diffusion import cfg_eps
from have.nn.pointnet2 import Grouping, PointNet2Global
from have.nn.transformer import TransformerEncoder

__all__ = ["HISTORY_FIELDS", "CondFlowGenerator", "HistoryEncoder", "collate_history",
           "has_history"]

HISTORY_FIELDS = ("hist_points_before", "hist_flow", "hist_action_point", "hist_action_dir", "hist_mask")


def _field(history: Any, name: str) -> Tensor:
    return history[name] if isinstance(history, Mapping) else getattr(history, name)


def has_history(batch: Any) -> bool:
    """Whether a batch / history object carries the history fields."""
    if isinstance(batch, Mapping):
        return all(k in batch for k in HISTORY_FIELDS)
    return all(hasattr(batch, k) for k in HISTORY_FIELDS)


class HistoryEncoder(nn.Module):
    """forward(points (B, P, 3), history, active (B,) bool | None) -> (emb (B, hidden), has (B,) bool).

    ``active`` False skips a sample's history (it is about to be replaced by the null token,
    so it is not encoded at all); ``has`` is True where at least one history step was used.
    """

    def __init__(self, cfg: CondGeneratorConfig):
        super().__init__()
        self.cfg = cfg
        pn, d = cfg.history_encoder(), cfg.hist_dim
        self.e_action = PointNet2Global(3, d, pn)  # o_{i-1} + dense action field
        self.e_obs = PointNet2Global(3, d, pn)  # o_{i-1} + observation flow
        self.e_cur = PointNet2Global(0, d, pn)  # the current cloud o_t, positions only
        self.f_hat = nn.Parameter(torch.randn(d) * 0.02)  # learnable result slot of the current token
        self.transformer = TransformerEncoder(2 * d, cfg.hist_heads, cfg.hist_layers, cfg.hist_ff)
        self.out = nn.Linear(2 * d, cfg.hidden)

    def select(self, mask: Tensor) -> Tensor:
        """The kept steps (B, K) bool: the last ``history_len`` real steps (all with 0)."""
        mask = mask.bool()
        L = self.cfg.history_len
        if L <= 0:
            return mask
        from_end = mask.sum(1, keepdim=True) - mask.long().cumsum(1)  # 0 at the last real step
        return mask & (from_end < L)

    def reduce(self, pts: Tensor, flow: Tensor) -> tuple[Tensor, Tensor]:
        """History clouds above cfg.points points: a random subset in training, an evenly
        strided (deterministic) one in eval. (H, P, 3) x 2 -> (H, n, 3) x 2."""
        n, P = self.cfg.points, pts.shape[1]
        if P <= n:
            return pts, flow
        if self.training:
            return subsample_clouds(n, pts, flow)
        idx = torch.linspace(0, P - 1, n, device=pts.device).round().long()
        return pts[:, idx], flow[:, idx]

    def forward(self, points: Tensor, history: Any, active: Tensor | None = None) -> tuple[Tensor, Tensor]:
        B = points.shape[0]
        d = self.cfg.hist_dim
        keep = self.select(_field(history, "hist_mask").to(points.device))  # (B, K)
        if active is not None:
            keep = keep & active.view(B, 1)
        K = keep.shape[1]
        tokens = points.new_zeros(B, K, 2 * d)
        if keep.any():
            pts = _field(history, "hist_points_before")[keep]  # (H, P, 3): only the kept steps are encoded
            g = _field(history, "hist_action_point")[keep]  # (H, 3)
            dd = _field(history, "hist_action_dir")[keep]  # (H, 3)
            flow = _field(history, "hist_flow")[keep]  # (H, P, 3)
            pts, flow = self.reduce(pts, flow)
            grouping = self.e_action.plan(pts)  # one plan for both encoders: same points, same config
            a = self.e_action(pts, dense_action_field(pts, g, dd, self.cfg.action_field_c), grouping)
            f = self.e_obs(pts, flow, grouping)
            tokens = tokens.index_put((keep,), torch.cat([a, f], -1))
        cur = torch.cat([self.e_cur(points), self.f_hat.expand(B, d)], -1)  # (B, 2d)
        seq = torch.cat([cur.unsqueeze(1), tokens], 1)  # (B, 1 + K, 2d)
        pad = torch.cat([keep.new_zeros(B, 1), ~keep], 1)  # the current token is never padding
        pos = torch.cat([keep.new_zeros(B, 1, dtype=torch.long), keep.long().cumsum(1)], 1)  # 0, then 1..h
        h = self.transformer(seq, key_padding_mask=pad, positions=pos)
        return self.out(h[:, 0]), keep.any(1)


class CondFlowGenerator(FlowGenerator):
    """FlowGenerator whose DiT conditioning is time step + history embedding (or the null token).

    Training batches: {points, flow, [mask], hist_* fields}; a batch without history fields
    trains the null-token branch only.
    """

    config_class = CondGeneratorConfig

    def __init__(self, cfg: CondGeneratorConfig | None = None):
        cfg = cfg or CondGeneratorConfig()
        super().__init__(cfg)
        self.history_encoder = HistoryEncoder(cfg)
        self.null_token = nn.Parameter(torch.randn(cfg.hidden) * 0.02)  # "no history" embedding

    def null_condition(self, batch: int) -> Tensor:
        return self.null_token.expand(batch, -1)

    def condition(self, points: Tensor, history: Any | None, drop: Tensor | None = None) -> Tensor:
        """Conditioning vectors (B, hidden): the history embedding, or the null token where the
        history is missing, empty or dropped (``drop`` (B,) bool)."""
        B = points.shape[0]
        null = self.null_condition(B)
        if history is None:
            return null
        active = None if drop is None else ~drop
        if active is not None and not active.any():
            return null
        emb, has = self.history_encoder(points, history, active)
        return torch.where(has.unsqueeze(1), emb, null)

    def training_condition(self, batch: Any, points: Tensor) -> Tensor:
        if not has_history(batch):
            return self.null_condition(points.shape[0])
        drop = torch.rand(points.shape[0], device=points.device) < self.cfg.p_drop_history
        return self.condition(points, batch, drop)

    def guided_eps_fn(self, points: Tensor, grouping: Grouping, cond: Tensor, n: int, scale: float) -> Callable:
        """CFG eps_fn for B clouds x n samples: cond (B, hidden) against the null token; scale 0
        / 1 evaluate one branch only, else both branches in one forward of batch B * 2n."""
        B = points.shape[0]
        null = self.null_condition(B)
        if scale == 0.0:
            return self.eps_fn(points, grouping, repeat_rows(null, n))
        if scale == 1.0:
            return self.eps_fn(points, grouping, repeat_rows(cond, n))
        c2 = torch.stack([cond, null], 1).unsqueeze(2).expand(B, 2, n, cond.shape[-1]).reshape(B * 2 * n, -1)

        def fn(x: Tensor, t: Tensor):
            P = x.shape[1]
            x2 = x.view(B, 1, n, P, 3).expand(B, 2, n, P, 3).reshape(B * 2 * n, P, 3)
            t2 = t.view(B, 1, n).expand(B, 2, n).reshape(-1)
            out = self.denoise(points, x2, t2, grouping, c2)
            eps = out[0] if isinstance(out, tuple) else out
            eps = eps.view(B, 2, n, P, 3)
            guided = cfg_eps(eps[:, 0], eps[:, 1], scale).reshape(B * n, P, 3)
            if isinstance(out, tuple):  # learned variance: take v from the conditional branch
                return guided, out[1].view(B, 2, n, P, 3)[:, 0].reshape(B * n, P, 3)
            return guided

        return fn

    @torch.no_grad()
    def sample(self, points: Tensor, n: int = 1, steps: int | None = None,
               generator: torch.Generator | None = None, history: Any | None = None,
               guidance_scale: float | None = None, sampler: str | None = None,
               eta: float | None = None, x_T: Tensor | None = None) -> Tensor:
        """n flows per cloud given its history: points (B, P, 3) -> (B, n, P, 3).

        ``history``: the hist_* fields for the B clouds (None = no history: the unconditional
        branch); ``guidance_scale`` default cfg.guidance_scale. The point grouping and the
        history embedding are computed once per call and shared by every sample and step.
        """
        B, P, _ = points.shape
        s = self.cfg.guidance_scale if guidance_scale is None else float(guidance_scale)
        grouping = self.plan(points)
        cond = self.condition(points, history) if (history is not None and s != 0.0) else self.null_condition(B)
        fn = self.guided_eps_fn(points, grouping, cond, n, s)
        x = self._run_sampler(fn, (B * n, P, 3), steps, generator, sampler, eta, points.device, x_T)
        return x.view(B, n, P, 3)

    @torch.no_grad()
    def sample_batch(self, batch: Any, points: Tensor, n: int, generator: torch.Generator | None = None) -> Tensor:
        history = batch if has_history(batch) else None
        return self.sample(points, n, generator=generator, history=history)


def collate_history(samples: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Collate dict samples whose history lengths K_i differ: every ``hist_*`` field is padded
    to max(K_i, 1) steps with hist_mask False on the padding (a missing hist_mask means all K_i
    steps are real); other keys use default_collate (samples without history: hist_* dropped).
    Per-sample history shapes: hist_points_before / hist_flow (K_i, P, 3), hist_action_point /
    hist_action_dir (K_i, 3), hist_mask (K_i,)."""
    if not all("hist_action_point" in s for s in samples):
        return default_collate([{k: v for k, v in s.items() if not k.startswith("hist_")} for s in samples])
    samples = [dict(s) for s in samples]
    for s in samples:  # have.data's VerifierDataset items carry no mask: every step is real
        s.setdefault("hist_mask", torch.ones(len(s["hist_action_point"]), dtype=torch.bool))
    names = [k for k in samples[0] if k.startswith("hist_")]
    out = default_collate([{k: v for k, v in s.items() if not k.startswith("hist_")} for s in samples])
    K = max(1, max(int(torch.as_tensor(s["hist_mask"]).shape[0]) for s in samples))
    for name in names:
        rows = []
        for s in samples:
            v = torch.as_tensor(s[name])
            pad = K - v.shape[0]
            if name == "hist_mask":
                v = v.bool()
            if pad:
                v = torch.cat([v, v.new_zeros((pad, *v.shape[1:]))], 0)
            rows.append(v)
        out[name] = torch.stack(rows, 0)
    return out
