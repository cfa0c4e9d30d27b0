"""DP3-like low-level policy of the hierarchical tasks (docs/hierarchical.md, "Learned low level").

A point-cloud encoder and a conditional diffusion model over action chunks, as 3D Diffusion Policy,
conditioned on the sub-goal the high level chose:

    clouds = [scene_{t-k+1..t}; gripper_{t-k+1..t}; goal]   k = obs_steps, centred on scene_t's centroid
    z      = PointNet2Global(clouds, one-hot of the 2k + 1 clouds)                     (B, 2W)
    x_t    = noisy action chunk                                                        (B, H, A)
    x0_hat = ResMLP(x_t, t; adaLN from [TimestepEmbedder(t), z])                       (B, H, A)
    sample: DDIM from noise, every step's x0 clamped to [-1, 1] (robosuite's action range)

Deviations, documented: one PointNet++ over the union of the clouds with a one-hot label per cloud
(as the sub-goal verifier) instead of the paper's cross-attention between scene, current and
sub-goal gripper points with rotary embeddings; a residual MLP over the flattened chunk instead of
DP3's 1-D convolutional U-Net (a chunk is 16 x 7 numbers); x0 rather than epsilon prediction (as the
sub-goal generator: at CPU training lengths an epsilon model's x0 estimate at high noise is far off).
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F
from torch import Tensor

from have.models.configs import ChunkPolicyConfig
from have.nn.diffusion import GaussianDiffusion
from have.nn.dit import TimestepEmbedder
from have.nn.pointnet2 import PointNet2Global

__all__ = ["ChunkPolicy"]


class _Block(nn.Module):
    """h + MLP(adaLN(h; c)): the condition c scales and shifts the normalised h."""

    def __init__(self, hidden: int, cond: int):
        super().__init__()
        self.norm = nn.LayerNorm(hidden, elementwise_affine=False)
        self.mod = nn.Linear(cond, 2 * hidden)
        self.mlp = nn.Sequential(nn.Linear(hidden, hidden), nn.SiLU(), nn.Linear(hidden, hidden))

    def forward(self, h: Tensor, c: Tensor) -> Tensor:
        scale, shift = self.mod(c).chunk(2, dim=-1)
        return h + self.mlp(self.norm(h) * (1 + scale) + shift)


class ChunkPolicy(nn.Module):
    def __init__(self, cfg: ChunkPolicyConfig):
        super().__init__()
        self.cfg = cfg
        self.n_clouds = 2 * cfg.obs_steps + 1
        self.encoder = PointNet2Global(self.n_clouds, 2 * cfg.width, cfg.encoder())
        self.t_embed = TimestepEmbedder(cfg.hidden)
        self.cond = nn.Linear(cfg.hidden + 2 * cfg.width, cfg.hidden)
        flat = cfg.horizon * cfg.action_dim
        self.inp = nn.Linear(flat, cfg.hidden)
        self.blocks = nn.ModuleList(_Block(cfg.hidden, cfg.hidden) for _ in range(cfg.depth))
        self.out = nn.Linear(cfg.hidden, flat)
        self.diffusion = GaussianDiffusion(cfg.diffusion_steps, learn_sigma=False)

    def encode(self, scene: Tensor, gripper: Tensor, goal: Tensor) -> Tensor:
        """z (B, 2W) of scene (B, k, Ps, 3), gripper (B, k, Pg, 3) (oldest frame first), goal (B, Pg, 3)."""
        c = scene[:, -1].mean(dim=1, keepdim=True)[:, None]  # (B, 1, 1, 3): the current scene's centroid
        clouds = [*(scene - c).unbind(1), *(gripper - c).unbind(1), goal - c[:, 0]]
        xyz = torch.cat(clouds, dim=1)  # (B, sum of sizes, 3)
        label = torch.cat([torch.full((x.shape[1],), i, device=xyz.device) for i, x in enumerate(clouds)])
        feats = F.one_hot(label, self.n_clouds).to(xyz.dtype).expand(xyz.shape[0], -1, -1)
        return self.encoder(xyz, feats)

    def _x0(self, x: Tensor, t: Tensor, z: Tensor) -> Tensor:
        """x0_hat (B, H, A) of a noisy chunk x (B, H, A) at steps t (B,) given z (B, 2W)."""
        c = F.silu(self.cond(torch.cat([self.t_embed(t), z], dim=-1)))
        h = self.inp(x.flatten(1))
        for block in self.blocks:
            h = block(h, c)
        return self.out(h).view_as(x)

    def loss(self, batch: dict) -> tuple[Tensor, dict[str, Tensor]]:
        """batch: scene (B, k, Ps, 3), gripper (B, k, Pg, 3), goal (B, Pg, 3), actions (B, H, A) in
        [-1, 1]; the MSE of the x0 prediction, uniform over the diffusion steps."""
        x0 = batch["actions"]
        z = self.encode(batch["scene"], batch["gripper"], batch["goal"])
        t = self.diffusion.sample_timesteps(x0.shape[0], device=x0.device)
        x_t = self.diffusion.q_sample(x0, t, torch.randn_like(x0))
        mse = ((self._x0(x_t, t, z) - x0) ** 2).mean()
        return mse, {"mse": mse.detach()}

    @torch.no_grad()
    def sample(self, scene: Tensor, gripper: Tensor, goal: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """An action chunk (B, H, A) in [-1, 1] for each observation (shapes as :meth:`encode`)."""
        cfg = self.cfg
        z = self.encode(scene, gripper, goal)
        eps_fn = lambda x, t: self.diffusion.eps_from_x0(x, t, self._x0(x, t, z).clamp(-1, 1))  # noqa: E731
        return self.diffusion.ddim_sample_loop(eps_fn, (z.shape[0], cfg.horizon, cfg.action_dim), steps=cfg.sample_steps,
                                               eta=0.0, generator=generator, device=z.device, clip_x0=1.0)
