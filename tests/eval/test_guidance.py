"""Classifier guidance with the verifier's gradient (have.eval.guidance, paper App. E.5)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from have.eval.guidance import (
    ClassifierGuidancePolicy,
    guided_eps_fn,
    guided_sample,
    weighted_action,
    weighted_action_field,
)
from have.eval.interface import Decision, Step
from have.models.action_field import dense_action_field
from have.models.configs import GeneratorConfig
from have.models.generator import FlowGenerator
from have.models.verifier import HAVEVerifier, VerifierConfig

C = 5.0  # the verifier's field constant (its default)


def _generator(seed=0, learn_sigma=True) -> FlowGenerator:
    torch.manual_seed(seed)
    cfg = GeneratorConfig(points=64, encoder="tiny", feat_dim=16, hidden=16, depth=1, heads=2,
                          diffusion_steps=30, sample_steps=5, learn_sigma=learn_sigma)
    gen = FlowGenerator(cfg).eval()
    with torch.no_grad():  # adaLN-Zero makes a fresh DiT predict eps = 0 everywhere: perturb it
        for p in gen.parameters():
            p.add_(0.1 * torch.randn_like(p))
    return gen


def _verifier(seed=0) -> HAVEVerifier:
    torch.manual_seed(seed)
    cfg = VerifierConfig(d_model=16, heads=2, layers=1, ffn=32, pn_ratios=(0.25,), pn_radii=(0.3,), pn_k=(8,),
                         pn_sa_mlps=((8, 16),), pn_global_mlp=(16, 32), c=C)
    return HAVEVerifier(cfg).eval()


def _spread(ver: HAVEVerifier, points: torch.Tensor, vpoints: torch.Tensor) -> HAVEVerifier:
    """A random verifier whose scores vary across fields: the default init scores every field
    ~0.02 +- 0.005, too flat to tell guidance from noise. Rescale the last decoder layer so the
    pre-tanh score of the weighted fields of random flows on ``points`` has mean 0 and std 0.5
    (still a random, untrained verifier)."""
    noise = torch.randn(256, len(points), 3, generator=torch.Generator().manual_seed(5))
    with torch.no_grad():
        pre = torch.atanh(ver.score_action_fields(vpoints, weighted_action_field(noise, points, vpoints, C), None))
        lin = ver.decoder.net[4]
        k = 0.5 / pre.std().item()
        lin.bias.copy_(-k * (pre.mean() - lin.bias))
        lin.weight.mul_(k)
    return ver


def _cloud(n=64, seed=0) -> torch.Tensor:
    return torch.rand(n, 3, generator=torch.Generator().manual_seed(seed))


def test_weighted_field_of_a_one_point_flow_is_the_verifiers_field():
    pts = _cloud(40)
    flow = torch.zeros(1, 40, 3)
    flow[0, 7] = torch.tensor([0.0, 0.6, 0.8])  # only point 7 moves: p_bar = p_7, d_hat = its direction
    p_bar, d_hat = weighted_action(flow, pts)
    assert torch.allclose(p_bar[0], pts[7], atol=1e-5) and torch.allclose(d_hat[0], flow[0, 7], atol=1e-5)
    vp = pts[::2]
    field = weighted_action_field(flow, pts, vp, C)  # (1, 20, 3) on the verifier's (other) cloud
    assert field.shape == (1, 20, 3)
    assert torch.allclose(field[0], dense_action_field(vp, pts[7], flow[0, 7], C), atol=1e-4)
    # magnitudes weight: a second, weaker point pulls the centre only a little towards itself
    flow[0, 3] = torch.tensor([0.0, 0.06, 0.08])
    p2, _ = weighted_action(flow, pts)
    assert torch.allclose(p2[0], (pts[7] * 1.0 + pts[3] * 0.1) / 1.1, atol=1e-5)


def test_action_field_scorer_equals_score_action_fields_and_its_gradient():
    from have.models.verifier import History

    pts, ver = _cloud(), _spread(_verifier(3), _cloud(), _cloud()[:32])
    vp = pts[:32]
    g = torch.Generator().manual_seed(4)
    hist = History(torch.rand(3, 32, 3, generator=g), torch.randn(3, 32, 3, generator=g) * 0.1,
                   torch.rand(3, 3, generator=g), torch.nn.functional.normalize(torch.randn(3, 3, generator=g), dim=-1))
    scorer = ver.action_field_scorer(vp, hist)
    x = torch.randn(5, 64, 3, generator=g, requires_grad=True)
    a = scorer(weighted_action_field(x, pts, vp, C))
    b = ver.score_action_fields(vp, weighted_action_field(x, pts, vp, C), hist)
    assert torch.allclose(a, b, atol=1e-6) and a.std() > 1e-4  # distinct scores, not a constant
    (ga,) = torch.autograd.grad(a.sum(), x)
    (gb,) = torch.autograd.grad(b.sum(), x)
    assert torch.allclose(ga, gb, atol=1e-6)
    empty = ver.action_field_scorer(vp, History.empty(32))(weighted_action_field(x, pts, vp, C))
    assert torch.allclose(empty, ver.score_action_fields(vp, weighted_action_field(x, pts, vp, C), None), atol=1e-6)


def test_gradient_reaches_the_flow_finite_and_nonzero():
    pts, ver = _cloud(), _verifier()
    vp = pts[:32]
    hist = {"points_before": torch.rand(2, 32, 3), "flow": torch.randn(2, 32, 3) * 0.1,
            "action_point": torch.rand(2, 3), "action_dir": torch.nn.functional.normalize(torch.randn(2, 3), dim=-1)}
    for flow in (torch.randn(3, 64, 3), torch.zeros(3, 64, 3)):  # an all-zero flow too (norm at 0)
        x = flow.requires_grad_(True)
        s = ver.score_action_fields(vp, weighted_action_field(x, pts, vp, C), hist)
        (g,) = torch.autograd.grad(s.sum(), x)
        assert torch.isfinite(g).all()
        if flow.abs().sum() > 0:
            assert g.abs().sum() > 0
            # rows are independent: the gradient of row 0 ignores rows 1, 2
            s0 = ver.score_action_fields(vp, weighted_action_field(x[:1], pts, vp, C), hist)
            (g0,) = torch.autograd.grad(s0.sum(), x)
            assert torch.allclose(g0[0], g[0], atol=1e-6) and g0[1:].abs().sum() == 0


@pytest.mark.parametrize("guide_on", ["x0", "x_t"])
def test_guided_eps_wrapper_guides_eps_and_keeps_v(guide_on):
    gen, pts = _generator(), _cloud()
    vp = pts[:32]
    ver = _spread(_verifier(), pts, vp)
    grouping = gen.plan(pts[None])
    base = gen.eps_fn(pts[None], grouping)
    score = lambda x: ver.score_action_fields(vp, weighted_action_field(x, pts, vp, C), None)
    x, t = torch.randn(4, 64, 3, generator=torch.Generator().manual_seed(2)), torch.full((4,), 20, dtype=torch.long)
    with torch.no_grad():  # as inside the samplers
        eps, v = base(x, t)
        stats: dict = {}
        geps, gv = guided_eps_fn(base, score, gen.diffusion, 2.0, guide_on, stats=stats)(x, t)
        zeps, zv = guided_eps_fn(base, score, gen.diffusion, 0.0, guide_on)(x, t)
    assert torch.equal(gv, v) and torch.equal(zeps, eps) and torch.equal(zv, v)
    with torch.enable_grad():  # the gradient by hand
        xg = x.clone().requires_grad_(True)
        y = gen.diffusion.predict_x0(xg, t, base(xg, t)[0]) if guide_on == "x0" else xg
        (grad,) = torch.autograd.grad(score(y).sum(), xg)
    coef = gen.diffusion.sqrt_1m_ac[20]
    assert torch.allclose(geps, eps - 2.0 * coef * grad, atol=1e-5)
    assert (geps - eps).abs().max() > 1e-4
    assert stats["guidance_s"] > 0 and len(stats["scores"]) == 1 and len(stats["scores"][0][1]) == 4


@pytest.mark.parametrize("learn_sigma", [True, False])
def test_scale_zero_is_exactly_the_unguided_sampler(learn_sigma):
    gen, pts = _generator(learn_sigma=learn_sigma), _cloud()
    vp = pts[:32]
    ver = _verifier()
    score = lambda x: ver.score_action_fields(vp, weighted_action_field(x, pts, vp, C), None)
    ref = gen.sample(pts[None], 6, generator=torch.Generator().manual_seed(3))[0]
    out = guided_sample(gen, pts, score, 0.0, 6, torch.Generator().manual_seed(3))
    stats: dict = {}  # the verifier is called (scores recorded) and still nothing changes
    out2 = guided_sample(gen, pts, score, 0.0, 6, torch.Generator().manual_seed(3), stats=stats)
    assert torch.equal(out, ref) and torch.equal(out2, ref)
    assert len(stats["scores"]) == gen.cfg.sample_steps
    guided = guided_sample(gen, pts, score, 5.0, 6, torch.Generator().manual_seed(3))
    assert not torch.equal(guided, ref)


@pytest.mark.parametrize("verifier_seed", [0, 1, 2])
def test_guidance_on_the_x0_estimate_raises_the_verifier_score(verifier_seed):
    gen, pts = _generator(), _cloud()
    vp = pts[:32]
    ver = _spread(_verifier(verifier_seed), pts, vp)
    score = lambda x: ver.score_action_fields(vp, weighted_action_field(x, pts, vp, C), None)
    n = 128
    with torch.no_grad():
        s0 = score(guided_sample(gen, pts, score, 0.0, n, torch.Generator().manual_seed(1), "x0"))
        s1 = score(guided_sample(gen, pts, score, 10.0, n, torch.Generator().manual_seed(1), "x0"))
    d = s1 - s0  # paired: the same initial noise per sample
    stderr = d.std().item() / np.sqrt(n)
    assert d.mean().item() > max(0.05, 3 * stderr), (d.mean().item(), stderr)


def test_guidance_on_x_t_moves_the_samples():
    # the sign of both modes is checked exactly above (eps - s * sqrt(1 - alpha_bar) * grad);
    # guiding the noisy x_t (the classical recipe) changes the samples but does not reliably
    # raise the final score for a verifier trained on clean flows (measured: lower for one of
    # four random verifiers), which is why the policy guides the x0 estimate
    gen, pts = _generator(), _cloud()
    vp = pts[:32]
    ver = _spread(_verifier(1), pts, vp)
    score = lambda x: ver.score_action_fields(vp, weighted_action_field(x, pts, vp, C), None)
    a = guided_sample(gen, pts, score, 0.0, 16, torch.Generator().manual_seed(1), "x_t")
    b = guided_sample(gen, pts, score, 10.0, 16, torch.Generator().manual_seed(1), "x_t")
    assert torch.isfinite(b).all() and (a - b).abs().mean() > 1e-3


# -- the policy ---------------------------------------------------------------------------------


def _policy_cfg(cg_scale=1.0, max_history=0, top_k=3):
    from have.eval.policies import PolicyConfig, PolicyParams

    return PolicyConfig(samples=5, top_k=top_k,
                        params=PolicyParams(cg_scale=cg_scale, max_history=max_history))


def test_policy_acts_on_a_tiny_object(cabinet):
    from have.eval.rollout import run_episode
    from have.sim.articulated import ArticulatedEnv, EnvConfig

    gen, ver = _generator(), _verifier()
    policy = ClassifierGuidancePolicy("classifier_guidance", gen, ver, _policy_cfg(max_history=2), 32)
    with ArticulatedEnv(EnvConfig(points=256, image_size=64)) as env:
        obs = env.reset(cabinet, "door_hinge", seed=4)
        policy.reset(env, 4)
        a = policy.act(obs, [])
        policy.reset(env, 4)
        b = policy.act(obs, [])
        assert isinstance(a, Decision) and a.points.shape == (3, 3) and a.dirs.shape == (3, 3)
        assert np.array_equal(a.points, b.points) and np.array_equal(a.dirs, b.dirs)  # seeded
        assert np.allclose(np.linalg.norm(a.dirs, axis=1), 1.0, atol=1e-4)
        assert a.generator_s > a.info["guidance_s"] > 0 and a.verifier_s == 0.0
        assert -1.0 <= a.info["score"] <= 1.0 and a.info["history"] == 0
        res = env.step(a.points, a.dirs)
        c = policy.act(res.obs, [Step.from_result(obs, a, res)])
        assert c.info["history"] == 1
        record = run_episode(env, policy, cabinet, "door_hinge", steps=2, seed=4)
    assert record["policy"] == "classifier_guidance" and 1 <= record["steps"] <= 2
    assert record["generator_s"] > 0


def test_scale_zero_acts_exactly_like_generator_only(cabinet):
    from have.eval.policies import DiffusionSampler, GeneratorPolicy
    from have.sim.articulated import ArticulatedEnv, EnvConfig

    gen, ver = _generator(), _verifier()
    cfg = _policy_cfg(cg_scale=0.0)
    cg = ClassifierGuidancePolicy("classifier_guidance", gen, ver, cfg, 32)
    only = GeneratorPolicy("generator_only", DiffusionSampler(gen, cfg.top_k), cfg)
    guided = ClassifierGuidancePolicy("classifier_guidance", gen, ver, _policy_cfg(cg_scale=10.0), 32)
    with ArticulatedEnv(EnvConfig(points=256, image_size=64)) as env:
        obs = env.reset(cabinet, "drawer_slide", seed=7)
        for p in (cg, only, guided):
            p.reset(env, 7)
        a, b, g = cg.act(obs, []), only.act(obs, []), guided.act(obs, [])
    assert np.array_equal(a.points, b.points) and np.array_equal(a.dirs, b.dirs)
    # a random generator saturates its flows at clip_x0 (every point has magnitude sqrt(3)), so
    # the guided top-k may coincide: compare the flow itself through its verifier score
    assert g.info["score"] != a.info["score"]


def test_policy_rejects_a_sparse_verifier():
    cfg = VerifierConfig(d_model=16, heads=2, layers=1, ffn=32, pn_ratios=(0.25,), pn_radii=(0.3,), pn_k=(8,),
                         pn_sa_mlps=((8, 16),), pn_global_mlp=(16, 32), action="sparse")
    with pytest.raises(ValueError, match="dense"):
        ClassifierGuidancePolicy("cg", _generator(), HAVEVerifier(cfg), _policy_cfg(), 32)
