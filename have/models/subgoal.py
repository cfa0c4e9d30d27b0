"""Sub-goal models of the hierarchical tasks (docs/hierarchical.md, "High level", "Sub-goal verifier").

Both read the scene cloud (the task objects) and the gripper cloud, world frame, centred on the
scene's centroid (displacements do not depend on where the table is):

    SubgoalGenerator (TAX3D-like):
        x_t    = noisy (goal - gripper) / disp_scale                      (B, Pg, 3)
        feats  = PointNet2Dense([gripper; scene], [x_t, 1; 0, 0])        (B, Pg + Ps, F)
        x0_hat = DiT(feats, t)[:, :Pg]                                   x0 prediction (loss: its MSE)
        sample: DDIM from noise -> goal = gripper + disp_scale * x_0     (B, n, Pg, 3)

    SubgoalVerifier:
        logit  = MLP(PointNet2Global([scene; gripper; goal], one-hot of the three))   (B,)

The one-hot / flag channels tell the point encoders which cloud a point belongs to; the DiT's
self-attention lets every gripper point see the scene (a documented simpler fusion than TAX3D's
cross-attention).
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F
from torch import Tensor

from have.models.configs import SubgoalConfig, SubgoalVerifierConfig
from have.nn.diffusion import GaussianDiffusion
from have.nn.dit import DiTDenoiser
from have.nn.pointnet2 import PointNet2Dense, PointNet2Global

__all__ = ["SubgoalGenerator", "SubgoalVerifier", "centre"]


def centre(scene: Tensor, *clouds: Tensor) -> tuple[Tensor, ...]:
    """Every cloud minus the scene's centroid: scene (B, Ps, 3), clouds (B, ., 3)."""
    c = scene.mean(dim=1, keepdim=True)
    return (scene - c,) + tuple(x - c for x in clouds)


class SubgoalGenerator(nn.Module):
    def __init__(self, cfg: SubgoalConfig):
        super().__init__()
        self.cfg = cfg
        self.encoder = PointNet2Dense(4, cfg.feat_dim, cfg.encoder())  # 3 noisy displacement channels + gripper flag
        self.dit = DiTDenoiser(cfg.feat_dim, cfg.hidden, cfg.depth, cfg.heads, 3, cfg.mlp_ratio)
        self.diffusion = GaussianDiffusion(cfg.diffusion_steps, learn_sigma=False)

    def _x0_fn(self, scene: Tensor, gripper: Tensor):
        """x0_hat(x_t (B', Pg, 3), t (B',)) on fixed clouds; B' = B * R rows share cloud b (repeat_interleave)."""
        xyz = torch.cat([gripper, scene], dim=1)  # (B, Pg + Ps, 3)
        grouping = self.encoder.plan(xyz)
        Pg, Ps = gripper.shape[1], scene.shape[1]

        def x0(x: Tensor, t: Tensor) -> Tensor:
            flag = x.new_ones(x.shape[0], Pg, 1)
            feats = torch.cat([torch.cat([x, flag], -1), x.new_zeros(x.shape[0], Ps, 4)], dim=1)
            return self.dit(self.encoder(xyz, feats, grouping), t)[:, :Pg]

        return x0

    def loss(self, batch: dict) -> tuple[Tensor, dict[str, Tensor]]:
        """batch: scene (B, Ps, 3), gripper (B, Pg, 3), goal (B, Pg, 3); the MSE of the x0 prediction,
        uniform over the diffusion steps. The network predicts x0 rather than epsilon: at a few
        hundred CPU steps an epsilon model's x0 estimate at high noise (eps error x 1 / sqrt(alpha_bar),
        ~100 at the last steps) is metres off, and DDIM from noise starts there."""
        scene, gripper, goal = centre(batch["scene"], batch["gripper"], batch["goal"])
        x0 = (goal - gripper) / self.cfg.disp_scale
        t = self.diffusion.sample_timesteps(x0.shape[0], device=x0.device)
        x_t = self.diffusion.q_sample(x0, t, torch.randn_like(x0))
        mse = ((self._x0_fn(scene, gripper)(x_t, t) - x0) ** 2).mean()
        return mse, {"mse": mse.detach()}

    @torch.no_grad()
    def sample(self, scene: Tensor, gripper: Tensor, n: int = 1, generator: torch.Generator | None = None) -> Tensor:
        """n sub-goal gripper clouds per input: scene (B, Ps, 3), gripper (B, Pg, 3) -> (B, n, Pg, 3), world frame."""
        B, Pg, _ = gripper.shape
        c = scene.mean(dim=1, keepdim=True)
        s, g = scene - c, gripper - c
        x0_fn, clip = self._x0_fn(s, g), self.cfg.clip_x0
        eps_fn = lambda x, t: self.diffusion.eps_from_x0(x, t, x0_fn(x, t).clamp(-clip, clip))  # noqa: E731
        x = self.diffusion.ddim_sample_loop(eps_fn, (B * n, Pg, 3), steps=self.cfg.sample_steps, eta=0.0,
                                            generator=generator, device=scene.device, clip_x0=clip)
        disp = self.cfg.disp_scale * x.view(B, n, Pg, 3)
        return gripper[:, None] + disp


class SubgoalVerifier(nn.Module):
    def __init__(self, cfg: SubgoalVerifierConfig):
        super().__init__()
        self.cfg = cfg
        self.encoder = PointNet2Global(3, cfg.hidden, cfg.encoder())  # one-hot: scene, gripper, candidate
        self.head = nn.Sequential(nn.ReLU(), nn.Linear(cfg.hidden, cfg.hidden), nn.ReLU(), nn.Linear(cfg.hidden, 1))

    def forward(self, scene: Tensor, gripper: Tensor, goal: Tensor) -> Tensor:
        """Logits (B,) of scene (B, Ps, 3), current gripper (B, Pg, 3), candidate goal (B, Pg, 3)."""
        scene, gripper, goal = centre(scene, gripper, goal)
        xyz = torch.cat([scene, gripper, goal], dim=1)
        sizes = (scene.shape[1], gripper.shape[1], goal.shape[1])
        onehot = torch.cat([F.one_hot(torch.full((n,), i, device=xyz.device), 3) for i, n in enumerate(sizes)])
        feats = onehot.to(xyz.dtype).expand(xyz.shape[0], -1, -1)
        return self.head(self.encoder(xyz, feats)).squeeze(-1)

    def loss(self, batch: dict) -> tuple[Tensor, dict[str, Tensor]]:
        """batch: scene, gripper, goal as forward, label (B,) 1 = the demo's sub-goal, 0 = a perturbed one."""
        logits = self(batch["scene"], batch["gripper"], batch["goal"])
        loss = F.binary_cross_entropy_with_logits(logits, batch["label"].to(logits.dtype))
        acc = ((logits > 0) == (batch["label"] > 0.5)).float().mean()
        return loss, {"bce": loss.detach(), "accuracy": acc.detach()}
