"""Generator models: shapes, sampling determinism and layout, grouping reuse, CFG, history
dropout, overfitting, FlowBot3D, the 3DAF-to-action rule and the WTA metric."""

import math

import pytest
import torch

import have.nn.pointnet2 as pn2
from have.models.action_field import dense_action_field
from have.models.cond_generator import CondFlowGenerator, HistoryEncoder, collate_history
from have.models.configs import CondGeneratorConfig, FlowBot3DConfig, GeneratorConfig, config_from_dict
from have.models.flow_action import flow_to_action, flow_to_actions
from have.models.flowbot3d import FlowBot3D
from have.models.generator import FlowGenerator, repeat_rows
from have.nn.diffusion import cfg_eps
from have.models.flow_metrics import cosine_error, wta_cosine_error, wta_cosine_error_batch
from have.train.toy import ToyFlowDataset, toy_flow

P = 32


pytestmark = pytest.mark.usefixtures("one_thread")  # tests/conftest.py


def gen_cfg(**kw):
    base = dict(points=P, encoder="tiny", feat_dim=16, hidden=16, depth=1, heads=2, learn_sigma=False, sample_steps=4)
    base.update(kw)
    return GeneratorConfig(**base)


def cond_cfg(**kw):
    base = dict(points=P, encoder="tiny", feat_dim=16, hidden=16, depth=1, heads=2, learn_sigma=False, sample_steps=3,
                hist_encoder="tiny", hist_dim=8, hist_layers=1, hist_heads=2, hist_ff=16, history_len=0)
    base.update(kw)
    return CondGeneratorConfig(**base)


def batch(n=4, max_history=0, seed=0, points=P):
    ds = ToyFlowDataset(n, points, seed, max_history)
    return ds.collate_fn([ds[i] for i in range(n)])


def randomize(model, std=0.3, seed=0):
    """Untrained DiTs are zero-initialised (eps = 0 whatever the condition): give every parameter
    random values so that conditioning differences show."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.parameters():
            p.copy_(torch.randn(p.shape, generator=g) * std)
    return model


# -- flow_to_actions -------------------------------------------------------------------------


def test_flow_to_actions_picks_largest_in_order_with_unit_dirs():
    g = torch.Generator().manual_seed(0)
    pts = torch.randn(50, 3, generator=g)
    flow = torch.randn(50, 3, generator=g) * torch.rand(50, 1, generator=g)
    p, d = flow_to_actions(pts, flow, k=5)
    order = flow.norm(dim=-1).argsort(descending=True)[:5]
    assert torch.equal(p, pts[order])
    assert torch.allclose(d.norm(dim=-1), torch.ones(5), atol=1e-6)
    assert torch.allclose(d, flow[order] / flow[order].norm(dim=-1, keepdim=True))
    # single action = the first of the top-k; smallest magnitude with largest=False
    p1, d1 = flow_to_action(pts, flow)
    assert torch.equal(p1, p[0]) and torch.equal(d1, d[0])
    ps, _ = flow_to_actions(pts, flow, k=2, largest=False)
    assert torch.equal(ps, pts[flow.norm(dim=-1).argsort()[:2]])


def test_flow_to_actions_batched_ties_and_limits():
    pts = torch.arange(12.0).view(4, 3)
    flow = torch.tensor([[0.0, 0, 0], [0, 2, 0], [2, 0, 0], [0, 0, 1]])  # tie between 1 and 2
    p, d = flow_to_actions(pts, flow, k=10)  # k > P: all points
    assert p.shape == (4, 3)
    assert torch.equal(p[:2], pts[[1, 2]])  # tie broken by the lower index
    assert torch.equal(d[3], torch.zeros(3))  # zero flow: no direction
    flow2 = flow.clone()
    flow2[2] *= 3
    pb, db = flow_to_actions(pts, torch.stack([flow, flow2, flow]), k=2)  # one cloud, 3 flows
    assert pb.shape == (3, 2, 3) and torch.equal(pb[2], pts[[1, 2]]) and torch.equal(pb[1], pts[[2, 1]])
    assert torch.equal(db[1, 0], torch.tensor([1.0, 0.0, 0.0]))
    with pytest.raises(ValueError):
        flow_to_actions(pts, flow[:3], k=1)


# -- metrics ---------------------------------------------------------------------------------


def test_wta_cosine_error_values():
    b = batch(2)
    gt, mask = b["flow"][0], b["mask"][0]
    samples = torch.stack([-gt, gt * 3.0, torch.zeros_like(gt)])
    assert wta_cosine_error(samples, gt, mask) == pytest.approx(0.0, abs=1e-6)  # the scaled copy wins
    assert wta_cosine_error(samples[[0]], gt, mask) == pytest.approx(2.0, abs=1e-6)
    assert wta_cosine_error(samples[[2]], gt, mask) == pytest.approx(1.0, abs=1e-6)
    # only moving masked points count: corrupt the fixed half, nothing changes
    bad = gt.clone()
    bad[~mask] = torch.randn(int((~mask).sum()), 3)
    assert wta_cosine_error(bad[None], gt, mask) == pytest.approx(0.0, abs=1e-6)
    assert math.isnan(wta_cosine_error(samples, torch.zeros_like(gt), mask))
    e = wta_cosine_error_batch(samples[None].expand(2, 3, P, 3), gt.expand(2, P, 3), mask.expand(2, P))
    assert e.shape == (2,) and torch.allclose(e, torch.zeros(2), atol=1e-6)
    assert cosine_error(samples, gt, mask).shape == (3,)


# -- unconditional generator -----------------------------------------------------------------


@pytest.mark.parametrize("learn_sigma", [False, True])
def test_generator_shapes_and_loss(learn_sigma):
    torch.manual_seed(0)
    m = FlowGenerator(gen_cfg(learn_sigma=learn_sigma))
    b = batch(3)
    t = torch.tensor([0, 50, 99])
    out = m(b["points"], b["flow"], t)
    assert out.shape == (3, P, 6 if learn_sigma else 3)
    eps = m.denoise(b["points"], b["flow"], t)
    assert isinstance(eps, tuple) == learn_sigma
    loss, parts = m.loss(b)
    assert loss.ndim == 0 and torch.isfinite(loss)
    assert (parts["vlb"] > 0) == learn_sigma
    loss.backward()
    # adaLN-Zero: at init only the zero-initialised output projection gets a gradient
    assert m.dit.final_layer.linear.weight.grad.abs().sum() > 0


def test_sampling_shape_determinism_and_layout():
    torch.manual_seed(0)
    m = randomize(FlowGenerator(gen_cfg()), std=0.2)
    pts = batch(2)["points"]
    a = m.sample(pts, 3, generator=torch.Generator().manual_seed(7))
    b = m.sample(pts, 3, generator=torch.Generator().manual_seed(7))
    c = m.sample(pts, 3, generator=torch.Generator().manual_seed(8))
    assert a.shape == (2, 3, P, 3)
    assert torch.equal(a, b) and not torch.allclose(a, c)
    # batching clouds x samples in one call equals sampling each cloud alone (layout b * n + r)
    xT = torch.randn(6, P, 3, generator=torch.Generator().manual_seed(1))
    both = m.sample(pts, 3, x_T=xT)
    one = m.sample(pts[1:2], 3, x_T=xT[3:])
    assert torch.allclose(both[1], one[0], atol=1e-5)
    # clip_x0 bounds the samples; ddpm runs too
    assert a.abs().max() <= 1.0 + 1e-5
    m20 = FlowGenerator(gen_cfg(diffusion_steps=30))
    d = m20.sample(pts[:1], 2, sampler="ddpm", generator=torch.Generator().manual_seed(0))
    assert d.shape == (1, 2, P, 3) and torch.isfinite(d).all()


class CountPlans:
    def __init__(self, monkeypatch):
        self.n = 0
        orig = pn2.compute_grouping

        def counted(*a, **k):
            self.n += 1
            return orig(*a, **k)

        monkeypatch.setattr(pn2, "compute_grouping", counted)


def test_grouping_planned_once_per_decision(monkeypatch):
    torch.manual_seed(0)
    m = FlowGenerator(gen_cfg())
    pts = batch(1)["points"]
    c = CountPlans(monkeypatch)
    m.sample(pts, 5, steps=4)
    assert c.n == 1
    FlowGenerator(gen_cfg(diffusion_steps=40)).sample(pts, 2, sampler="ddpm")  # 40 denoising steps, still one plan
    assert c.n == 2
    mc = CondFlowGenerator(cond_cfg())
    hb = batch(2, max_history=3)
    h = {k: v[1:2] for k, v in hb.items()}  # sample 1 has one history step
    c.n = 0
    mc.sample(h["points"], 2, steps=2, history=h, guidance_scale=0.5)
    first = c.n
    c.n = 0
    mc.sample(h["points"], 6, steps=5, history=h, guidance_scale=0.5)
    assert c.n == first == 3  # dense encoder, current-cloud encoder, history clouds: once each


def test_generator_overfits_two_examples():
    torch.manual_seed(0)
    m = FlowGenerator(gen_cfg(feat_dim=24, hidden=24, depth=2, sample_steps=10))
    b2 = batch(2)
    b = {k: v.repeat(4, *[1] * (v.ndim - 1)) for k, v in b2.items()}

    def fixed_loss():
        g = torch.Generator().manual_seed(5)
        t = torch.randint(0, 100, (8,), generator=g)
        noise = torch.randn(b["flow"].shape, generator=g)
        with torch.no_grad():
            return m.diffusion.training_loss(m.eps_fn(b["points"], m.plan(b["points"])), b["flow"], t, noise)["loss"].item()

    l0 = fixed_loss()
    opt = torch.optim.AdamW(m.parameters(), lr=4e-3, weight_decay=0.0)
    for _ in range(120):
        loss, _ = m.loss(b)
        opt.zero_grad()
        loss.backward()
        opt.step()
    l1 = fixed_loss()
    assert l0 > 0.8 and l1 < 0.2 * l0, (l0, l1)
    s = m.sample(b2["points"], 4, generator=torch.Generator().manual_seed(0))
    err = wta_cosine_error_batch(s, b2["flow"], b2["mask"])
    assert err.max() < 0.5 and err.mean() < 0.35, err  # untrained: ~0.9


def test_have_data_batches_part_mask_and_subsampling():
    """have.data's GeneratorBatch (attributes, ``part_mask``) with more points than cfg.points."""
    from dataclasses import dataclass

    @dataclass
    class GB:
        points: torch.Tensor
        flow: torch.Tensor
        part_mask: torch.Tensor

    torch.manual_seed(0)
    b = batch(2, points=3 * P)
    gb = GB(b["points"], b["flow"], b["mask"])
    m = FlowGenerator(gen_cfg())
    seen = []
    orig = m.plan
    m.plan = lambda pts: (seen.append(pts.shape), orig(pts))[1]
    loss, _ = m.loss(gb)
    assert torch.isfinite(loss) and seen[-1] == (2, P, 3)  # trained on cfg.points points
    v = m.validation_metrics(gb, 2, torch.Generator().manual_seed(0))["wta_cos_err"]
    assert v.shape == (2,) and torch.equal(v, m.validation_metrics(gb, 2, torch.Generator().manual_seed(0))["wta_cos_err"])
    fb = FlowBot3D(FlowBot3DConfig(points=P, encoder="tiny", feat_dim=16))
    assert torch.isfinite(fb.loss(gb)[0])
    # the subset is the same for positions and flow
    from have.models.generator import subsample_clouds

    pts, fl = subsample_clouds(P, b["points"], b["flow"])
    for i in range(2):
        j = (b["points"][i][:, None] == pts[i][None]).all(-1).float().argmax(0)  # index of each kept point
        assert torch.equal(b["flow"][i][j], fl[i])


def test_config_roundtrip_and_validation():
    c = cond_cfg(guidance_scale=0.5)
    from have.config import to_dict

    assert config_from_dict(CondGeneratorConfig, to_dict(c)) == c
    with pytest.raises(ValueError):
        GeneratorConfig(hidden=30, heads=4)
    with pytest.raises(ValueError):
        cond_cfg(p_drop_history=1.5)
    with pytest.raises(ValueError):
        GeneratorConfig(encoder="big")


# -- conditional generator -------------------------------------------------------------------


def test_cond_generator_cfg_scales():
    torch.manual_seed(0)
    m = randomize(CondFlowGenerator(cond_cfg()), std=0.2)
    hb = batch(3, max_history=2)
    hist = {k: v[1:3] for k, v in hb.items()}  # samples 1, 2: one and two history steps
    pts = hist["points"]
    n = 2

    def run(**kw):
        return m.sample(pts, n, generator=torch.Generator().manual_seed(3), **kw)

    s0, s1, sh = run(history=hist, guidance_scale=0.0), run(history=hist, guidance_scale=1.0), run(history=hist, guidance_scale=0.5)
    assert torch.equal(s0, run(history=None))  # scale 0 = the unconditional branch exactly
    assert not torch.allclose(s0, s1, atol=1e-3)  # the history changes the samples
    # scale 1 = the conditional branch; 0.5 = eps_u + 0.5 (eps_c - eps_u), batched in one forward
    grouping = m.plan(pts)
    cond = repeat_rows(m.condition(pts, hist), n)
    null = repeat_rows(m.null_condition(2), n)
    fc, fu = m.eps_fn(pts, grouping, cond), m.eps_fn(pts, grouping, null)

    def manual(fn):
        return m._run_sampler(fn, (2 * n, P, 3), None, torch.Generator().manual_seed(3), None, None, pts.device,
                              None).view(2, n, P, 3)

    assert torch.equal(s1, manual(fc))
    assert torch.allclose(sh, manual(lambda x, t: cfg_eps(fc(x, t), fu(x, t), 0.5)), atol=1e-5)
    # any object with the VerifierBatch history attributes works like the dict
    from types import SimpleNamespace

    assert torch.equal(s1, run(history=SimpleNamespace(**hist), guidance_scale=1.0))
    # default scale comes from the config
    m.cfg.guidance_scale = 0.0
    assert torch.equal(run(history=hist), s0)


def test_history_dropout_uses_null_token(monkeypatch):
    torch.manual_seed(0)
    m = randomize(CondFlowGenerator(cond_cfg()), std=0.2)
    b = batch(4, max_history=2)  # sample 0 and 3 have no history
    seen = []
    orig = m.dit.forward

    def spy(tokens, t, cond=None, key_padding_mask=None):
        seen.append(cond.detach().clone())
        return orig(tokens, t, cond, key_padding_mask)

    monkeypatch.setattr(m.dit, "forward", spy)
    null = m.null_token.detach()
    m.cfg.p_drop_history = 1.0
    loss, _ = m.loss(b)
    loss.backward()
    assert torch.equal(seen[-1], null.expand(4, -1))
    assert m.null_token.grad is not None and m.null_token.grad.abs().sum() > 0
    assert all(p.grad is None for p in m.history_encoder.parameters())  # dropped histories are not encoded
    m.zero_grad(set_to_none=True)
    m.cfg.p_drop_history = 0.0
    m.loss(b)[0].backward()
    c = seen[-1]
    has = b["hist_mask"].any(1)
    assert torch.equal(has, torch.tensor([False, True, True, False]))
    assert torch.equal(c[~has], null.expand(2, -1))  # no history -> null token
    assert not torch.allclose(c[has], null.expand(2, -1))
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in m.history_encoder.parameters())
    # a batch without any history fields trains the null branch
    plain = {k: b[k] for k in ("points", "flow", "mask")}
    m.loss(plain)
    assert torch.equal(seen[-1], null.expand(4, -1))


def test_history_encoder_selects_recent_steps_and_pads():
    enc = HistoryEncoder(cond_cfg(history_len=2))
    mask = torch.tensor([[True, True, True, False], [True, False, False, False], [False] * 4])
    assert torch.equal(enc.select(mask), torch.tensor([[False, True, True, False], [True, False, False, False], [False] * 4]))
    assert torch.equal(HistoryEncoder(cond_cfg(history_len=0)).select(mask), mask)
    # padding steps never change the embedding
    torch.manual_seed(0)
    randomize(enc, 0.2)
    h = batch(3, max_history=2)  # K = 2
    emb, has = enc(h["points"], h)
    padded = {k: (torch.cat([v, torch.randn_like(v[:, :1])], 1) if k.startswith("hist_") and k != "hist_mask" else v)
              for k, v in h.items()}
    padded["hist_mask"] = torch.cat([h["hist_mask"], torch.zeros(3, 1, dtype=torch.bool)], 1)
    emb2, _ = enc(h["points"], padded)
    assert torch.allclose(emb, emb2, atol=1e-5)
    assert torch.equal(has, torch.tensor([False, True, True]))
    # history clouds above cfg.points: strided (deterministic) in eval, random in training
    big = batch(3, max_history=2, points=3 * P)
    enc.eval()
    assert torch.equal(enc(big["points"], big)[0], enc(big["points"], big)[0])
    enc.train()
    assert not torch.allclose(enc(big["points"], big)[0], enc(big["points"], big)[0])


def test_collate_history_pads_and_action_field():
    ds = ToyFlowDataset(4, P, 0, max_history=3)
    b = collate_history([ds[0], ds[2]])  # 0 and 2 steps
    assert b["hist_points_before"].shape == (2, 2, P, 3) and b["hist_mask"].dtype == torch.bool
    assert torch.equal(b["hist_mask"], torch.tensor([[False, False], [True, True]]))
    assert collate_history([ds[0]])["hist_mask"].shape == (1, 1)
    # have.data's VerifierDataset items carry no hist_mask (every step real) and extra hist_* keys
    items = [{k: v for k, v in ds[i].items() if k != "hist_mask"} | {"hist_target": torch.ones(i % 4)} for i in (1, 3)]
    vb = collate_history(items)
    assert torch.equal(vb["hist_mask"], torch.tensor([[True, False, False], [True, True, True]]))
    assert vb["hist_target"].shape == (2, 3) and vb["hist_target"][0, 1] == 0
    pts = torch.zeros(2, 3)
    pts[1, 0] = 1.0
    f = dense_action_field(pts, torch.zeros(3), torch.tensor([0.0, 0.0, 1.0]), c=2.0)
    assert torch.allclose(f[:, 2], torch.tensor([1.0, math.exp(-2.0)]))


# -- FlowBot3D -------------------------------------------------------------------------------


def test_flowbot3d_overfits_and_samples():
    torch.manual_seed(0)
    m = FlowBot3D(FlowBot3DConfig(points=P, encoder="tiny", feat_dim=32, cos_weight=0.1))
    b = batch(2)
    l0, _ = m.loss(b)
    opt = torch.optim.AdamW(m.parameters(), lr=3e-3, weight_decay=0.0)
    for _ in range(100):
        loss, parts = m.loss(b)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert parts["l2"] < 0.02 and parts["l2"] < 0.05 * l0, (float(l0), parts)
    s = m.sample(b["points"], 3)
    assert s.shape == (2, 3, P, 3) and torch.equal(s[:, 0], s[:, 2])
    assert (m.validation_metrics(b, 5)["wta_cos_err"] < 0.1).all()


def test_toy_flow_is_normalised_3daf():
    pts = torch.rand(100, 3) - 0.5
    f, mask = toy_flow(pts, 0)
    assert f.norm(dim=-1).max() == pytest.approx(1.0)
    assert torch.equal(f[~mask], torch.zeros(int((~mask).sum()), 3))
    assert torch.allclose(f[:, 2], torch.zeros(100))
