"""Gaussian diffusion (DDPM) with epsilon prediction, optional learned variance, ancestral and
DDIM samplers, and classifier-free guidance.

Conventions (as in guided-diffusion / DiT, which the authors' generator builds on):

* Steps t = 0 .. T-1; t = 0 is the least noisy. q(x_t | x_0) = N(sqrt(abar_t) x_0,
  (1 - abar_t) I) with abar_t = prod_{s <= t} (1 - beta_s).
* Linear beta schedule. ``beta_start`` / ``beta_end`` are quoted for 1000 steps and, with
  ``scale_betas=True`` (default, guided-diffusion's ``get_named_beta_schedule("linear")``),
  multiplied by 1000 / T: T = 100 gives betas 1e-3 .. 0.2 and abar_{T-1} = 2e-5, so x_{T-1}
  is pure noise. Unscaled 1e-4 .. 0.02 with T = 100 would leave abar_{T-1} = 0.36: the
  sampler would start far from the prior.
* The caller owns the network and its conditioning: training and sampling take a callable
  ``eps_fn(x_t, t) -> eps`` (x_t like x_0, t a long tensor (B,) for the leading batch dim),
  or, with learned variance, ``-> (eps, v)`` where v (like eps) in [-1, 1] interpolates the
  log variance between the posterior variance beta_tilde_t (v = -1) and beta_t (v = +1)
  (Nichol & Dhariwal 2021).
* Any shape (B, ...) works: coefficients indexed by t (shape (B,)) broadcast over the rest.
* Deterministic given a ``torch.Generator`` (it must live on the sampling device).
"""

from __future__ import annotations

import math
from typing import Callable, Sequence, Union

import torch
import torch.nn as nn
from torch import Tensor

__all__ = ["GaussianDiffusion", "cfg_eps", "cfg_eps_fn", "linear_betas", "EpsFn"]

EpsOut = Union[Tensor, tuple[Tensor, Tensor]]
EpsFn = Callable[[Tensor, Tensor], EpsOut]


def linear_betas(num_steps: int, beta_start: float = 1e-4, beta_end: float = 0.02, scale: bool = True) -> Tensor:
    """Linear schedule, float64 (T,). ``scale``: start/end are for 1000 steps, times 1000/T."""
    s = 1000.0 / num_steps if scale else 1.0
    return torch.linspace(beta_start * s, beta_end * s, num_steps, dtype=torch.float64)


def cfg_eps(eps_cond: Tensor, eps_uncond: Tensor, scale: float) -> Tensor:
    """Classifier-free guidance: eps_uncond + scale * (eps_cond - eps_uncond).

    Convention: scale 0 -> the unconditional model, 1 -> the conditional model, > 1
    extrapolates beyond the conditional one (Ho & Salimans' w corresponds to scale = 1 + w).
    With learned variance, guide eps only and take v from the conditional branch.
    """
    return eps_uncond + scale * (eps_cond - eps_uncond)


def cfg_eps_fn(cond_fn: EpsFn, uncond_fn: EpsFn, scale: float) -> EpsFn:
    """Wrap two branches into one guided eps_fn (skips the branch that has weight 0)."""

    def fn(x: Tensor, t: Tensor) -> EpsOut:
        if scale == 0.0:
            return uncond_fn(x, t)
        if scale == 1.0:
            return cond_fn(x, t)
        c, u = cond_fn(x, t), uncond_fn(x, t)
        if isinstance(c, tuple):
            return cfg_eps(c[0], u[0] if isinstance(u, tuple) else u, scale), c[1]
        return cfg_eps(c, u[0] if isinstance(u, tuple) else u, scale)

    return fn


def _normal_kl(mean1: Tensor, logvar1: Tensor, mean2: Tensor, logvar2: Tensor) -> Tensor:
    """KL(N(mean1, exp logvar1) || N(mean2, exp logvar2)), elementwise, nats."""
    return 0.5 * (-1.0 + logvar2 - logvar1 + torch.exp(logvar1 - logvar2) + (mean1 - mean2) ** 2 * torch.exp(-logvar2))


class GaussianDiffusion(nn.Module):
    """DDPM schedule, loss and samplers. A module only so that ``.to(device)`` moves its
    schedule buffers; it has no parameters.

    Args:
        num_steps: T, training diffusion steps (paper: 100).
        beta_start, beta_end: linear schedule ends (quoted for 1000 steps, see ``scale_betas``).
        scale_betas: multiply the ends by 1000 / T (guided-diffusion convention).
        learn_sigma: the model also outputs v (see module docstring) and the loss adds the
            variational bound term with a stop-gradient on the mean (improved DDPM hybrid loss).
        vlb_weight: weight of that term (1.0 with the per-dimension bits scale, as DiT).
    """

    def __init__(
        self,
        num_steps: int = 100,
        beta_start: float = 1e-4,
        beta_end: float = 0.02,
        scale_betas: bool = True,
        learn_sigma: bool = False,
        vlb_weight: float = 1.0,
    ):
        super().__init__()
        self.num_steps, self.learn_sigma, self.vlb_weight = int(num_steps), bool(learn_sigma), float(vlb_weight)
        b = linear_betas(self.num_steps, beta_start, beta_end, scale_betas)  # float64 (T,)
        if not (0 < b.min() and b.max() < 1):
            raise ValueError(f"betas must lie in (0, 1); got {b.min().item()} .. {b.max().item()}")
        ac = torch.cumprod(1.0 - b, 0)
        ac_prev = torch.cat([torch.ones(1, dtype=b.dtype), ac[:-1]])
        post_var = b * (1.0 - ac_prev) / (1.0 - ac)  # beta_tilde_t; 0 at t = 0
        bufs = {
            "betas": b,
            "alphas_cumprod": ac,
            "alphas_cumprod_prev": ac_prev,
            "sqrt_ac": ac.sqrt(),
            "sqrt_1m_ac": (1.0 - ac).sqrt(),
            "posterior_variance": post_var,
            # log beta_tilde with t = 0 clipped to t = 1 (beta_tilde_0 = 0), as guided-diffusion
            "posterior_log_variance_clipped": torch.log(torch.cat([post_var[1:2], post_var[1:]])),
            "log_betas": b.log(),
            "posterior_mean_coef1": b * ac_prev.sqrt() / (1.0 - ac),  # on x_0
            "posterior_mean_coef2": (1.0 - ac_prev) * (1.0 - b).sqrt() / (1.0 - ac),  # on x_t
        }
        for name, v in bufs.items():
            self.register_buffer(name, v.float(), persistent=False)

    # -- helpers -------------------------------------------------------------------------

    @staticmethod
    def _extract(a: Tensor, t: Tensor, x: Tensor) -> Tensor:
        """a[t] reshaped to broadcast against x: t (B,) -> (B, 1, ..., 1)."""
        out = a.to(x.device)[t]
        return out.view(*t.shape, *([1] * (x.ndim - t.ndim))).to(x.dtype)

    def _split(self, out: EpsOut) -> tuple[Tensor, Tensor | None]:
        if isinstance(out, tuple):
            return out[0], out[1]
        if self.learn_sigma:
            raise ValueError("learn_sigma=True: eps_fn must return (eps, v)")
        return out, None

    def _steps(self, t: int, batch: int, device) -> Tensor:
        return torch.full((batch,), int(t), dtype=torch.long, device=device)

    # -- forward process -----------------------------------------------------------------

    def q_sample(self, x0: Tensor, t: Tensor, noise: Tensor) -> Tensor:
        """x_t = sqrt(abar_t) x0 + sqrt(1 - abar_t) noise. x0, noise: (B, ...); t: (B,)."""
        return self._extract(self.sqrt_ac, t, x0) * x0 + self._extract(self.sqrt_1m_ac, t, x0) * noise

    def predict_x0(self, x_t: Tensor, t: Tensor, eps: Tensor) -> Tensor:
        return (x_t - self._extract(self.sqrt_1m_ac, t, x_t) * eps) / self._extract(self.sqrt_ac, t, x_t)

    def eps_from_x0(self, x_t: Tensor, t: Tensor, x0: Tensor) -> Tensor:
        """The noise that maps x0 to x_t (the oracle eps)."""
        return (x_t - self._extract(self.sqrt_ac, t, x_t) * x0) / self._extract(self.sqrt_1m_ac, t, x_t)

    def q_posterior(self, x0: Tensor, x_t: Tensor, t: Tensor) -> tuple[Tensor, Tensor]:
        """Mean and clipped log variance of q(x_{t-1} | x_t, x_0)."""
        mean = self._extract(self.posterior_mean_coef1, t, x_t) * x0 + self._extract(self.posterior_mean_coef2, t, x_t) * x_t
        return mean, self._extract(self.posterior_log_variance_clipped, t, x_t)

    def p_mean_logvar(
        self, x_t: Tensor, t: Tensor, eps: Tensor, v: Tensor | None = None, clip_x0: float | None = None
    ) -> tuple[Tensor, Tensor, Tensor]:
        """Mean, log variance of p(x_{t-1} | x_t) and the x_0 estimate from the model output."""
        x0 = self.predict_x0(x_t, t, eps)
        if clip_x0 is not None:
            x0 = x0.clamp(-clip_x0, clip_x0)
        mean, min_log = self.q_posterior(x0, x_t, t)
        if v is None:
            logvar = min_log  # fixed small variance beta_tilde_t
        else:
            frac = (v + 1.0) / 2.0
            logvar = frac * self._extract(self.log_betas, t, x_t) + (1.0 - frac) * min_log
        return mean, logvar, x0

    # -- training --------------------------------------------------------------------------

    def sample_timesteps(self, batch: int, generator: torch.Generator | None = None, device=None) -> Tensor:
        """Uniform t in [0, T): long (batch,)."""
        return torch.randint(0, self.num_steps, (batch,), generator=generator, device=device)

    def training_loss(
        self,
        eps_fn: EpsFn,
        x0: Tensor,
        t: Tensor | None = None,
        noise: Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> dict[str, Tensor]:
        """Epsilon-prediction loss (plus the VLB term with learned variance).

        x0: (B, ...) clean data; t: (B,) or uniform random; noise: like x0 or standard normal.
        Returns {"loss": scalar, "mse": scalar, "vlb": scalar (0 without learned variance),
        "loss_per_sample": (B,)}.
        """
        B = x0.shape[0]
        if t is None:
            t = self.sample_timesteps(B, generator, x0.device)
        if noise is None:
            noise = torch.randn(x0.shape, generator=generator, device=x0.device, dtype=x0.dtype)
        x_t = self.q_sample(x0, t, noise)
        eps, v = self._split(eps_fn(x_t, t))
        dims = tuple(range(1, x0.ndim))
        mse = (eps - noise).pow(2).mean(dim=dims)  # (B,)
        vlb = torch.zeros_like(mse)
        if v is not None:
            # bound term learns only the variance: the mean uses a frozen eps
            mean, logvar, _ = self.p_mean_logvar(x_t, t, eps.detach(), v)
            true_mean, true_logvar = self.q_posterior(x0, x_t, t)
            kl = _normal_kl(true_mean, true_logvar, mean, logvar).mean(dim=dims) / math.log(2.0)
            nll = 0.5 * (math.log(2 * math.pi) + logvar + (x0 - mean) ** 2 * torch.exp(-logvar))
            nll = nll.mean(dim=dims) / math.log(2.0)  # decoder term at t = 0 (continuous data)
            vlb = torch.where(t == 0, nll, kl)
        per = mse + self.vlb_weight * vlb
        return {"loss": per.mean(), "mse": mse.mean(), "vlb": vlb.mean(), "loss_per_sample": per}

    # -- samplers --------------------------------------------------------------------------

    def _init_noise(self, shape, x_T, generator, device, dtype):
        if x_T is not None:
            return x_T
        if device is None and generator is not None:
            device = generator.device
        return torch.randn(tuple(shape), generator=generator, device=device, dtype=dtype)

    @torch.no_grad()
    def p_sample_loop(
        self,
        eps_fn: EpsFn,
        shape: Sequence[int],
        generator: torch.Generator | None = None,
        device=None,
        x_T: Tensor | None = None,
        clip_x0: float | None = None,
        dtype: torch.dtype = torch.float32,
    ) -> Tensor:
        """Ancestral (DDPM) sampling over all T steps: x_{T-1} ~ N(0, I) (or ``x_T``), then
        x_{t-1} ~ p(x_{t-1} | x_t) with the posterior variance (or the learned one); no noise
        is added at the last step. Returns x_0 of ``shape``."""
        x = self._init_noise(shape, x_T, generator, device, dtype)
        for i in reversed(range(self.num_steps)):
            t = self._steps(i, x.shape[0], x.device)
            eps, v = self._split(eps_fn(x, t))
            mean, logvar, _ = self.p_mean_logvar(x, t, eps, v, clip_x0)
            if i > 0:
                z = torch.randn(x.shape, generator=generator, device=x.device, dtype=x.dtype)
                x = mean + torch.exp(0.5 * logvar) * z
            else:
                x = mean
        return x

    def ddim_timesteps(self, steps: int) -> list[int]:
        """``steps`` training steps evenly spaced from T-1 down to 0 (both included)."""
        if not 1 <= steps <= self.num_steps:
            raise ValueError(f"DDIM steps must lie in [1, {self.num_steps}], got {steps}")
        if steps == 1:
            return [self.num_steps - 1]
        ts = torch.linspace(self.num_steps - 1, 0, steps, dtype=torch.float64).round().long()
        return ts.tolist()

    @torch.no_grad()
    def ddim_sample_loop(
        self,
        eps_fn: EpsFn,
        shape: Sequence[int],
        steps: int = 10,
        eta: float = 0.0,
        generator: torch.Generator | None = None,
        device=None,
        x_T: Tensor | None = None,
        clip_x0: float | None = None,
        dtype: torch.dtype = torch.float32,
    ) -> Tensor:
        """DDIM (Song et al., 2021) over ``steps`` of the T training steps.

        x_s = sqrt(abar_s) x0_hat + sqrt(1 - abar_s - sigma^2) eps + sigma z, with
        sigma = eta sqrt((1 - abar_s) / (1 - abar_t)) sqrt(1 - abar_t / abar_s); abar after the
        last step (t = 0) is 1, so the result is x0_hat. eta = 0: deterministic given x_T;
        eta = 1 and steps = T: the ancestral sampler. A learned variance output is ignored."""
        x = self._init_noise(shape, x_T, generator, device, dtype)
        ts = self.ddim_timesteps(steps)
        for j, i in enumerate(ts):
            t = self._steps(i, x.shape[0], x.device)
            eps, _ = self._split(eps_fn(x, t))
            x0 = self.predict_x0(x, t, eps)
            if clip_x0 is not None:
                x0 = x0.clamp(-clip_x0, clip_x0)
                eps = self.eps_from_x0(x, t, x0)
            ac = self.alphas_cumprod[i].item()
            ac_prev = self.alphas_cumprod[ts[j + 1]].item() if j + 1 < len(ts) else 1.0
            sigma = eta * math.sqrt((1 - ac_prev) / (1 - ac) * (1 - ac / ac_prev))
            x = math.sqrt(ac_prev) * x0 + math.sqrt(max(1 - ac_prev - sigma**2, 0.0)) * eps
            if sigma > 0:
                x = x + sigma * torch.randn(x.shape, generator=generator, device=x.device, dtype=x.dtype)
        return x
