"""Gaussian diffusion: schedule, oracle reversals, DDIM vs reference, CFG, loss, overfitting."""

import math

import pytest
import torch
import torch.nn as nn

from have.nn.diffusion import GaussianDiffusion, cfg_eps, cfg_eps_fn, linear_betas
from have.nn.dit import DiTDenoiser
from have.nn.pointnet2 import PointNet2Config, PointNet2Dense


def _gen(seed):
    return torch.Generator().manual_seed(seed)


def _x0(shape=(4, 50, 3), seed=0):
    return torch.randn(shape, generator=_gen(seed)) * 0.7


def _oracle(diff, x0):
    """eps_fn that knows x0: returns the exact noise between x0 and x_t."""
    return lambda x, t: diff.eps_from_x0(x, t, x0)


def _fixed_eps_fn(T, C=3, seed=3):
    """A deterministic, non-trivial 'network': the exact eps of Gaussian data N(0, 0.25 I)
    plus a perturbation 0.1 tanh(x A) (1 + t / T), so samples stay bounded."""
    A = torch.randn(C, C, generator=_gen(seed), dtype=torch.float64) / math.sqrt(C)
    b = linear_betas(T)
    ac = torch.cumprod(1 - b, 0)

    def fn(x, t):
        shape = (-1, *([1] * (x.ndim - 1)))
        a = ac[t].view(shape)
        s = (1 + t.to(torch.float64) / T).view(shape)
        xd = x.double()
        eps = (1 - a).sqrt() * xd / (0.25 * a + 1 - a) + 0.1 * torch.tanh(xd @ A) * s
        return eps.to(x.dtype)

    return fn


def test_schedule():
    d = GaussianDiffusion(num_steps=100)
    assert torch.isclose(d.betas[0], torch.tensor(1e-3)) and torch.isclose(d.betas[-1], torch.tensor(0.2))
    assert d.alphas_cumprod[-1] < 1e-4  # x_{T-1} is (almost) pure noise
    raw = linear_betas(100, scale=False)
    assert math.isclose(raw[0].item(), 1e-4) and math.isclose(raw[-1].item(), 0.02)
    assert torch.prod(1 - raw) > 0.3  # why scaling matters at T = 100
    assert d.posterior_variance[0] == 0
    assert torch.all(d.posterior_variance[1:] <= d.betas[1:])
    d1000 = GaussianDiffusion(num_steps=1000)
    assert torch.isclose(d1000.betas[-1], torch.tensor(0.02))
    with pytest.raises(ValueError):
        GaussianDiffusion(num_steps=10)  # betas 0.01..2 are invalid


def test_q_sample_and_inverse():
    d = GaussianDiffusion()
    x0, noise = _x0(), torch.randn(4, 50, 3, generator=_gen(1))
    t = torch.tensor([0, 10, 50, 99])
    xt = d.q_sample(x0, t, noise)
    ac = d.alphas_cumprod[t].view(4, 1, 1)
    assert torch.allclose(xt, ac.sqrt() * x0 + (1 - ac).sqrt() * noise, atol=1e-5)
    assert torch.allclose(d.eps_from_x0(xt, t, x0), noise, atol=1e-4)
    assert torch.allclose(d.predict_x0(xt, t, noise), x0, atol=1e-4)


@pytest.mark.parametrize("shape", [(4, 50, 3), (2, 3, 10, 3)])  # any leading shape
def test_oracle_recovers_x0_ancestral(shape):
    d = GaussianDiffusion()
    x0 = _x0(shape)
    out = d.p_sample_loop(_oracle(d, x0), shape, generator=_gen(5))
    assert out.shape == shape
    assert torch.allclose(out, x0, atol=1e-4)


@pytest.mark.parametrize("steps,eta", [(10, 0.0), (10, 0.7), (1, 0.0), (100, 0.0)])
def test_oracle_recovers_x0_ddim(steps, eta):
    d = GaussianDiffusion()
    x0 = _x0()
    out = d.ddim_sample_loop(_oracle(d, x0), x0.shape, steps=steps, eta=eta, generator=_gen(6))
    assert torch.allclose(out, x0, atol=1e-4)


def test_ddim_full_steps_eta0_equals_deterministic_reverse():
    T = 100
    d = GaussianDiffusion(num_steps=T)
    eps_fn = _fixed_eps_fn(T)
    xT = torch.randn(3, 20, 3, generator=_gen(7))
    out = d.ddim_sample_loop(eps_fn, xT.shape, steps=T, eta=0.0, x_T=xT)
    # reference: the deterministic (DDIM / probability-flow) reverse written out in float64
    b = torch.linspace(1e-4 * 1000 / T, 0.02 * 1000 / T, T, dtype=torch.float64)
    ac = torch.cumprod(1 - b, 0)
    x = xT.double()
    for i in reversed(range(T)):
        eps = eps_fn(x, torch.full((3,), i))
        x0 = (x - (1 - ac[i]).sqrt() * eps) / ac[i].sqrt()
        ac_prev = ac[i - 1] if i > 0 else torch.tensor(1.0, dtype=torch.float64)
        x = ac_prev.sqrt() * x0 + (1 - ac_prev).sqrt() * eps
    assert torch.allclose(out.double(), x, atol=1e-4)
    # deterministic: no generator needed, same result twice; eta > 0 does differ
    assert torch.equal(out, d.ddim_sample_loop(eps_fn, xT.shape, steps=T, x_T=xT))
    noisy = d.ddim_sample_loop(eps_fn, xT.shape, steps=T, eta=1.0, x_T=xT, generator=_gen(0))
    assert not torch.allclose(noisy, out, atol=1e-2)


def test_ddim_eta1_full_steps_equals_ancestral():
    d = GaussianDiffusion()
    eps_fn = _fixed_eps_fn(100, seed=4)
    a = d.p_sample_loop(eps_fn, (2, 15, 3), generator=_gen(8))
    b = d.ddim_sample_loop(eps_fn, (2, 15, 3), steps=100, eta=1.0, generator=_gen(8))
    assert torch.allclose(a, b, atol=1e-3)


def test_ddim_timesteps():
    d = GaussianDiffusion()
    ts = d.ddim_timesteps(10)
    assert ts[0] == 99 and ts[-1] == 0 and len(set(ts)) == 10 and ts == sorted(ts, reverse=True)
    assert d.ddim_timesteps(100) == list(range(99, -1, -1))
    with pytest.raises(ValueError):
        d.ddim_timesteps(101)


def test_samplers_deterministic_given_generator():
    d = GaussianDiffusion()
    eps_fn = _fixed_eps_fn(100)
    for sample in (d.p_sample_loop, lambda f, s, generator: d.ddim_sample_loop(f, s, eta=0.5, generator=generator)):
        a, b = sample(eps_fn, (2, 8, 3), generator=_gen(1)), sample(eps_fn, (2, 8, 3), generator=_gen(1))
        c = sample(eps_fn, (2, 8, 3), generator=_gen(2))
        assert torch.equal(a, b) and not torch.allclose(a, c)


def test_cfg_convention():
    ec, eu = torch.randn(2, 5, 3), torch.randn(2, 5, 3)
    assert torch.equal(cfg_eps(ec, eu, 0.0), eu)
    assert torch.allclose(cfg_eps(ec, eu, 1.0), ec)
    assert torch.allclose(cfg_eps(ec, eu, 2.0), 2 * ec - eu)
    d = GaussianDiffusion()
    cond, unc = _fixed_eps_fn(100, seed=1), _fixed_eps_fn(100, seed=2)
    run = lambda f: d.ddim_sample_loop(f, (2, 6, 3), steps=5, generator=_gen(3))  # noqa: E731
    assert torch.equal(run(cfg_eps_fn(cond, unc, 0.0)), run(unc))
    assert torch.equal(run(cfg_eps_fn(cond, unc, 1.0)), run(cond))
    assert not torch.allclose(run(cfg_eps_fn(cond, unc, 0.5)), run(cond))
    # the guided branch: eps_u + s (eps_c - eps_u), v from the conditional branch
    x, t = torch.randn(2, 6, 3), torch.tensor([3, 3])
    g = cfg_eps_fn(lambda x, t: (cond(x, t), torch.ones_like(x)), lambda x, t: (unc(x, t), -torch.ones_like(x)), 0.5)
    eps, v = g(x, t)
    assert torch.allclose(eps, cfg_eps(cond(x, t), unc(x, t), 0.5)) and torch.equal(v, torch.ones_like(x))


def test_training_loss_oracle_and_zero_model():
    d = GaussianDiffusion()
    x0 = _x0((8, 30, 3))
    noise = torch.randn(x0.shape, generator=_gen(2))
    t = torch.randint(0, 100, (8,), generator=_gen(3))
    out = d.training_loss(_oracle(d, x0), x0, t=t, noise=noise)
    assert out["loss"] < 1e-6 and out["vlb"] == 0
    zero = d.training_loss(lambda x, t: torch.zeros_like(x), x0, t=t, noise=noise)
    assert torch.allclose(zero["loss"], noise.pow(2).mean())
    assert zero["loss_per_sample"].shape == (8,)


def test_learned_variance():
    d = GaussianDiffusion(learn_sigma=True)
    x0 = _x0((6, 20, 3))
    t = torch.tensor([0, 1, 10, 40, 80, 99])
    noise = torch.randn(x0.shape, generator=_gen(4))
    with pytest.raises(ValueError):
        d.training_loss(lambda x, t: torch.zeros_like(x), x0, t=t, noise=noise)
    # oracle mean and v = -1 (the true posterior variance): the KL terms vanish for t > 0
    orc = _oracle(d, x0)
    out = d.training_loss(lambda x, t: (orc(x, t), -torch.ones_like(x)), x0, t=t, noise=noise)
    per = out["loss_per_sample"]
    assert torch.all(per[1:].abs() < 1e-4)
    # a wrong variance costs bound, and its gradient reaches v but not the mean (stop-grad)
    eps = torch.zeros_like(x0, requires_grad=True)
    v = torch.zeros_like(x0, requires_grad=True)
    t1 = t.clamp_min(1)  # KL terms only (the t = 0 decoder NLL of continuous data can be < 0)
    out = d.training_loss(lambda x, t: (eps, v), x0, t=t1, noise=noise)
    assert out["vlb"] > 0
    out["loss"].backward()
    assert v.grad.abs().sum() > 0
    assert torch.allclose(eps.grad, 2 * (eps - noise).detach() / noise.numel())  # MSE gradient only
    # sampling with v = -1 equals the fixed-variance sampler
    fixed = GaussianDiffusion()
    f = _fixed_eps_fn(100)
    a = d.p_sample_loop(lambda x, t: (f(x, t), -torch.ones_like(x)), (2, 5, 3), generator=_gen(9))
    b = fixed.p_sample_loop(f, (2, 5, 3), generator=_gen(9))
    assert torch.allclose(a, b, atol=1e-5)


# -- end to end: a tiny PointNet2Dense + DiT denoiser overfits two examples ---------------


class _TinyDenoiser(nn.Module):
    def __init__(self):
        super().__init__()
        cfg = PointNet2Config(
            ratios=(0.25,), radii=(0.5,), k=(8,), sa_mlps=((32, 32),), global_mlp=(32, 64), fp_mlps=((32,), (32,))
        )
        self.enc = PointNet2Dense(3, 32, cfg)
        self.dit = DiTDenoiser(32, 32, 2, 2, 3)

    def forward(self, xyz, x, t, grouping):
        return self.dit(self.enc(xyz, x, grouping), t)


def test_tiny_denoiser_overfits_two_examples(one_thread):
    torch.manual_seed(0)
    P = 48
    xyz = torch.rand(2, P, 3, generator=_gen(0)) * 2 - 1  # two different clouds
    axis = torch.tensor([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    flow = torch.cross(axis[:, None].expand(2, P, 3), xyz, dim=-1)  # rotational 3DAF-like fields
    x0 = flow / flow.norm(dim=-1).amax(dim=1, keepdim=True).unsqueeze(-1)
    model, d = _TinyDenoiser(), GaussianDiffusion()
    R = 8  # samples of each example per step
    xyz_b, x0_b = xyz, x0.repeat_interleave(R, 0)
    g = model.enc.plan(xyz_b)  # reused for every step and every sample
    fn = lambda x, t: model(xyz_b, x, t, g)  # noqa: E731

    # fixed evaluation set: 8 time steps spread over [0, T) per example, fixed noise
    t_eval = torch.linspace(0, 99, R).round().long().repeat(2)
    n_eval = torch.randn(x0_b.shape, generator=_gen(1))

    def eval_loss():
        with torch.no_grad():
            return d.training_loss(fn, x0_b, t=t_eval, noise=n_eval)["loss"].item()

    start = eval_loss()
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3, weight_decay=0.0)
    gen = _gen(2)
    for _ in range(300):
        loss = d.training_loss(fn, x0_b, generator=gen)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    end = eval_loss()
    assert abs(start - 1.0) < 0.2  # zero-initialised output: loss = E[eps^2]
    print(f"overfit: eval loss {start:.3f} -> {end:.3f}")
    assert end < 0.2 * start, (start, end)
