"""Unconditional 3DAF diffusion generator (docs/method.md, "Generator", paper App. B.1; FlowBotHD's design).

eps_theta(x_t, t; o) = DiT(PointNet2Dense(o, x_t), t): the PointNet++ dense encoder reads the
point positions o (B, P, 3) and the noisy flow x_t (3 channels per point) and gives per-point
features; the DiT denoiser (adaLN-Zero on the time step, no positional encoding) predicts the
noise (and, with learned variance, the variance interpolation v).

Sampling one decision (N flows on one cloud) plans the PointNet++ grouping (FPS, ball query,
three-NN; positions only) *once* and evaluates the N samples as one batch of N rows in the
``repeat_interleave`` layout at every denoising step (see have.nn.pointnet2).

Training batches are dicts (or :class:`have.data.datasets.GeneratorBatch`) with ``points``
(B, P, 3) and ``flow`` (B, P, 3) (GT 3DAF, max-norm 1); ``mask`` or ``part_mask`` (B, P) (the
moving part) is used by the validation metric only. Clouds with more than ``cfg.points`` points
are randomly subsampled to ``cfg.points`` in training and validation; :meth:`sample` runs on
whatever cloud it is given (a policy subsamples, e.g. with :func:`subsample_clouds`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Mapping

import torch
import torch.nn as nn
from torch import Tensor

from have.models.configs import GeneratorConfig, config_from_dict
from have.nn.diffusion import GaussianDiffusion
from have.nn.dit import DiTDenoiser
from have.nn.pointnet2 import Grouping, PointNet2Dense, repeat_batch
from have.parsing import to_dict
from have.io import read_torch  # the one reader of checkpoints (weights_only=True)

__all__ = ["FlowGenerator", "ConfigModelMixin", "batch_field", "batch_mask", "subsample_clouds",
           "repeat_rows"]


def batch_field(batch: Any, name: str, default: Any = None) -> Any:
    """``batch[name]`` of a dict batch or ``batch.name`` of a dataclass batch (GeneratorBatch)."""
    if isinstance(batch, Mapping):
        return batch.get(name, default)
    return getattr(batch, name, default)


def batch_mask(batch: Any) -> Tensor | None:
    """The moving-part mask of a batch: ``mask`` or ``part_mask`` (have.data's name), or None."""
    m = batch_field(batch, "mask")
    return batch_field(batch, "part_mask") if m is None else m


def subsample_clouds(n: int, *clouds: Tensor | None, generator: torch.Generator | None = None) -> tuple:
    """The same random subset of n points of each cloud: clouds (B, P, ...) -> (B, n, ...);
    unchanged when P <= n. Draws from ``generator`` (or the global RNG, which the trainer seeds
    per epoch). None entries stay None."""
    ref = next(c for c in clouds if c is not None)
    B, P = ref.shape[:2]
    if P <= n:
        return clouds
    idx = torch.rand(B, P, generator=generator, device=ref.device if generator is None else generator.device)
    idx = idx.argsort(dim=1)[:, :n].to(ref.device)  # (B, n)
    out = []
    for c in clouds:
        if c is None:
            out.append(None)
            continue
        ix = idx.view(B, n, *([1] * (c.ndim - 2))).expand(B, n, *c.shape[2:])
        out.append(torch.gather(c, 1, ix))
    return tuple(out)


class ConfigModelMixin:
    """Models built from one config dataclass: plain-dict config for checkpoints, and
    :meth:`from_checkpoint` to rebuild a trained model."""

    config_class: type

    def config_dict(self) -> dict:

        return to_dict(self.cfg)

    @classmethod
    def from_checkpoint(cls, ckpt: str | Path | Mapping, map_location: Any = "cpu"):
        """Rebuild the model from a checkpoint path or its loaded dict (weights_only=True)."""
        if not isinstance(ckpt, Mapping):
            ckpt = read_torch(ckpt, map_location)
        name = ckpt.get("model_class")
        if name is not None and name != cls.__name__:
            raise ValueError(f"checkpoint holds a {name}, not a {cls.__name__}")
        model = cls(config_from_dict(cls.config_class, ckpt["model_config"]))
        model.load_state_dict(ckpt["model"])
        return model.eval()


class FlowGenerator(ConfigModelMixin, nn.Module):
    """PointNet++ + DiT epsilon-prediction diffusion over 3DAFs.

    forward(points (B, P, 3), flow_t (B', P, 3), t (B',), grouping=None, cond=None)
    -> raw network output (B', P, 3 or 6), B' = B * R (R noisy flows per cloud share its
    grouping); ``cond`` (B', hidden) is added to the time-step embedding (the conditional
    subclass uses it).
    """

    config_class = GeneratorConfig

    def __init__(self, cfg: GeneratorConfig | None = None):
        super().__init__()
        self.cfg = cfg = cfg or GeneratorConfig()
        self.encoder = PointNet2Dense(3, cfg.feat_dim, cfg.dense_encoder())  # positions + 3 noisy-flow channels
        out = 6 if cfg.learn_sigma else 3
        self.dit = DiTDenoiser(cfg.feat_dim, cfg.hidden, cfg.depth, cfg.heads, out, cfg.mlp_ratio)
        self.diffusion = GaussianDiffusion(cfg.diffusion_steps, learn_sigma=cfg.learn_sigma)

    # -- network -------------------------------------------------------------------------

    def plan(self, points: Tensor) -> Grouping:
        """Position-only PointNet++ work for points (B, P, 3); reuse it for every noisy flow."""
        return self.encoder.plan(points)

    def forward(self, points: Tensor, flow_t: Tensor, t: Tensor, grouping: Grouping | None = None,
                cond: Tensor | None = None) -> Tensor:
        feats = self.encoder(points, flow_t, grouping)  # (B', P, feat_dim)
        return self.dit(feats, t, cond)  # (B', P, 3 | 6)

    def denoise(self, points: Tensor, flow_t: Tensor, t: Tensor, grouping: Grouping | None = None,
                cond: Tensor | None = None) -> Tensor | tuple[Tensor, Tensor]:
        """eps, or (eps, v) with learned variance (the GaussianDiffusion eps_fn contract)."""
        out = self(points, flow_t, t, grouping, cond)
        if self.cfg.learn_sigma:
            eps, v = out.split(3, dim=-1)
            return eps, v
        return out

    def eps_fn(self, points: Tensor, grouping: Grouping | None, cond: Tensor | None = None) -> Callable:
        """eps_fn(x_t, t) for the diffusion's loss and samplers on fixed points / grouping."""
        return lambda x, t: self.denoise(points, x, t, grouping, cond)

    # -- training ------------------------------------------------------------------------

    def training_condition(self, batch: Any, points: Tensor) -> Tensor | None:
        """The conditioning vector (B, hidden) of a training batch; None here (unconditional)."""
        return None

    def loss(self, batch: Any) -> tuple[Tensor, dict[str, Tensor]]:
        """Diffusion loss of a batch {points (B, P, 3), flow (B, P, 3), ...} (a dict or a
        GeneratorBatch): the epsilon MSE (+ the VLB term with learned variance); clouds with
        more than cfg.points points are randomly subsampled to cfg.points (same points for
        positions and flow); t, noise and the subsets come from the global torch RNG."""
        points, x0 = subsample_clouds(self.cfg.points, batch_field(batch, "points"), batch_field(batch, "flow"))
        grouping = self.plan(points)
        cond = self.training_condition(batch, points)
        out = self.diffusion.training_loss(self.eps_fn(points, grouping, cond), x0)
        return out["loss"], {"mse": out["mse"].detach(), "vlb": out["vlb"].detach()}

    # -- sampling ------------------------------------------------------------------------

    def _run_sampler(self, eps_fn: Callable, shape: tuple[int, ...], steps: int | None,
                     generator: torch.Generator | None, sampler: str | None, eta: float | None,
                     device, x_T: Tensor | None) -> Tensor:
        sampler = sampler or self.cfg.sampler
        if sampler == "ddpm":
            return self.diffusion.p_sample_loop(eps_fn, shape, generator=generator, device=device, x_T=x_T,
                                                clip_x0=self.cfg.clip_x0)
        if sampler == "ddim":
            return self.diffusion.ddim_sample_loop(
                eps_fn, shape, steps=int(steps or self.cfg.sample_steps),
                eta=self.cfg.ddim_eta if eta is None else float(eta), generator=generator, device=device,
                x_T=x_T, clip_x0=self.cfg.clip_x0)
        raise ValueError(f"unknown sampler {sampler!r} (ddim | ddpm)")

    @torch.no_grad()
    def sample(self, points: Tensor, n: int = 1, steps: int | None = None,
               generator: torch.Generator | None = None, sampler: str | None = None,
               eta: float | None = None, x_T: Tensor | None = None) -> Tensor:
        """n flows per cloud: points (B, P, 3) -> flows (B, n, P, 3).

        The grouping is planned once per call (per decision) and shared by all n samples and
        every denoising step. ``steps``: DDIM steps (default cfg.sample_steps); ``sampler``
        "ddim" | "ddpm" (default cfg.sampler); ``generator``: a torch.Generator on the points'
        device makes the result deterministic; ``x_T``: initial noise (B * n, P, 3).
        """
        B, P, _ = points.shape
        grouping = self.plan(points)
        x = self._run_sampler(self.eps_fn(points, grouping), (B * n, P, 3), steps, generator, sampler, eta,
                              points.device, x_T)
        return x.view(B, n, P, 3)

    # -- validation ----------------------------------------------------------------------

    @torch.no_grad()
    def sample_batch(self, batch: Any, points: Tensor, n: int, generator: torch.Generator | None = None) -> Tensor:
        """n samples for every cloud ``points`` (B, P, 3) of a validation batch: (B, n, P, 3)."""
        return self.sample(points, n, generator=generator)

    @torch.no_grad()
    def validation_metrics(self, batch: Any, k: int, generator: torch.Generator | None = None) -> dict[str, Tensor]:
        """Per-example winner-take-all cosine error over k samples, (B,) (see have.models.flow_metrics),
        on clouds subsampled to cfg.points with ``generator`` (deterministic given its seed)."""
        from have.models.flow_metrics import wta_cosine_error_batch

        points, flow, mask = subsample_clouds(self.cfg.points, batch_field(batch, "points"), batch_field(batch, "flow"),
                                              batch_mask(batch), generator=generator)
        samples = self.sample_batch(batch, points, k, generator)
        return {"wta_cos_err": wta_cosine_error_batch(samples, flow, mask)}


def repeat_rows(x: Tensor | None, n: int) -> Tensor | None:
    """(B, ...) -> (B * n, ...) in the repeat_interleave layout (row b * n + r is x[b])."""
    return None if x is None else repeat_batch(x, x.shape[0] * n)
