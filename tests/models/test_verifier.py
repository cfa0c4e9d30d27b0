"""HAVE verifier: padding, permutation, history-once, mu_qk, empty history, fitting, variants."""

import dataclasses

import pytest
import torch
import torch.nn.functional as F

from have.config import parse
from have.models.batch import VerifierBatch
from have.models.action_field import dense_action_field, field_summary, nearest_point_index, sparse_action_field
from have.models.verifier import (
    PRESETS,
    History,
    HAVEVerifier,
    VerifierConfig,
    build_verifier,
    load_verifier,
    save_verifier,
    variant_config,
)
from have.models.verifier_vanilla import VanillaTransformerVerifier

# small sizes for speed (the presets small / big are tested at their real sizes)
TINY = VerifierConfig(
    d_model=32, heads=2, layers=2, ffn=64, pn_k=(8, 8), pn_sa_mlps=((16, 32), (32, 32)), pn_global_mlp=(32, 64)
)
P = 64


pytestmark = pytest.mark.usefixtures("one_thread")  # tests/conftest.py


def _gen(seed):
    return torch.Generator().manual_seed(seed)


def _model(name="have", base=TINY, seed=0):
    torch.manual_seed(seed)
    return build_verifier(variant_config(name, base))


def _batch(B=3, K=4, M=5, seed=0, hist_lengths=(4, 2, 0), prop_counts=(5, 3, 4)) -> VerifierBatch:
    """Random clouds (~1 m), left-aligned history of the given lengths, proposals on the
    current cloud; padded entries hold garbage on purpose (they must never matter)."""
    g = _gen(seed)
    pts = torch.rand(B, P, 3, generator=g) - 0.5
    hb = torch.rand(B, K, P, 3, generator=g) - 0.5
    flow = torch.randn(B, K, P, 3, generator=g) * 0.05
    hm = torch.zeros(B, K, dtype=torch.bool)
    pm = torch.zeros(B, M, dtype=torch.bool)
    for b in range(B):
        hm[b, : hist_lengths[b]] = True
        pm[b, : prop_counts[b]] = True
    pidx = torch.randint(0, P, (B, M), generator=g)
    return VerifierBatch(
        points=pts,
        hist_points_before=hb,
        hist_points_after=hb + flow,
        hist_flow=flow,
        hist_action_point=hb[:, :, 0],
        hist_action_dir=F.normalize(torch.randn(B, K, 3, generator=g), dim=-1),
        hist_mask=hm,
        prop_action_point=torch.gather(pts, 1, pidx[..., None].expand(B, M, 3)),
        prop_action_dir=F.normalize(torch.randn(B, M, 3, generator=g), dim=-1),
        prop_mask=pm,
        prop_target=torch.rand(B, M, generator=g) * 1.6 - 0.8,
        hist_target=torch.rand(B, K, generator=g) * 1.6 - 0.8,
    )


def _history(batch: VerifierBatch, b: int) -> History:
    k = int(batch.hist_mask[b].sum())
    return History(
        points_before=batch.hist_points_before[b, :k],
        flow=batch.hist_flow[b, :k],
        action_point=batch.hist_action_point[b, :k],
        action_dir=batch.hist_action_dir[b, :k],
        points_after=batch.hist_points_after[b, :k],
    )


def _score(model, batch, b, order=None):
    m = int(batch.prop_mask[b].sum())
    idx = torch.arange(m) if order is None else order
    return model.score(batch.points[b], batch.prop_action_point[b, idx], batch.prop_action_dir[b, idx], _history(batch, b))


def _insert_padding(batch: VerifierBatch, seed=1) -> VerifierBatch:
    """Interleave a garbage padded step before every history step and append two garbage
    padded proposals (with garbage targets)."""
    g = _gen(seed)
    B, K, M, _ = batch.sizes

    def interleave(x):  # (B, K, ...) -> (B, 2K, ...) with garbage at even slots
        junk = torch.randn(x.shape, generator=g).to(x.dtype) * 3
        return torch.stack([junk, x], dim=2).reshape(B, 2 * K, *x.shape[2:])

    def append(x):  # (B, M, ...) -> (B, M + 2, ...)
        junk = (torch.randn((B, 2, *x.shape[2:]), generator=g) * 3).to(x.dtype)
        return torch.cat([x, junk], dim=1)

    hm = torch.stack([torch.zeros_like(batch.hist_mask), batch.hist_mask], 2).reshape(B, 2 * K)
    pm = torch.cat([batch.prop_mask, torch.zeros(B, 2, dtype=torch.bool)], 1)
    return VerifierBatch(
        points=batch.points,
        hist_points_before=interleave(batch.hist_points_before),
        hist_points_after=interleave(batch.hist_points_after),
        hist_flow=interleave(batch.hist_flow),
        hist_action_point=interleave(batch.hist_action_point),
        hist_action_dir=interleave(batch.hist_action_dir),
        hist_mask=hm,
        prop_action_point=append(batch.prop_action_point),
        prop_action_dir=append(batch.prop_action_dir),
        prop_mask=pm,
        prop_target=append(batch.prop_target),
        hist_target=interleave(batch.hist_target),
    )


# -- action fields ---------------------------------------------------------------------------


def test_dense_and_sparse_action_fields():
    g = _gen(0)
    pts = torch.rand(2, 50, 3, generator=g)
    gp, d = pts[:, 7] + 0.01, F.normalize(torch.randn(2, 3, generator=g), dim=-1)
    f = dense_action_field(pts, gp, d, c=5.0)
    ref = d[:, None] * torch.exp(-5.0 * ((pts - gp[:, None]) ** 2).sum(-1, keepdim=True))
    assert f.shape == (2, 50, 3) and torch.allclose(f, ref)
    assert torch.allclose(f.norm(dim=-1).argmax(1), torch.tensor([7, 7]))  # peak at the contact
    s, idx = sparse_action_field(pts, gp, d)
    assert torch.equal(idx, torch.tensor([7, 7])) and torch.equal(idx, nearest_point_index(pts, gp))
    assert torch.equal(s[:, 7], d) and (s.abs().sum(-1) > 0).sum() == 2  # one point per cloud
    # leading batch dims
    assert dense_action_field(pts[None], gp[None], d[None]).shape == (1, 2, 50, 3)


def test_field_summary_finds_where_and_which_way_a_field_acts():
    g = _gen(1)
    pts = torch.rand(3, 200, 3, generator=g) - 0.5
    gp, d = pts[:, 11], F.normalize(torch.randn(3, 3, generator=g), dim=-1)
    sharp = field_summary(pts, dense_action_field(pts, gp, d, c=5.0), sharpen=10.0)  # (3, 6)
    blunt = field_summary(pts, dense_action_field(pts, gp, d, c=5.0), sharpen=1.0)
    assert sharp.shape == (3, 6)
    assert torch.allclose(sharp[:, 3:], d, atol=1e-5)  # one direction everywhere on a dense field
    # sharpening pulls the centroid from the cloud's middle onto the contact point
    err_sharp, err_blunt = (sharp[:, :3] - gp).norm(dim=-1), (blunt[:, :3] - gp).norm(dim=-1)
    assert (err_sharp < 0.1).all() and (err_sharp < err_blunt).all()
    sparse, _ = sparse_action_field(pts, gp, d)
    assert torch.allclose(field_summary(pts, sparse, 10.0), torch.cat([gp, d], -1), atol=1e-5)


def test_action_summary_is_a_term_of_e_action():
    model = _model("have", dataclasses.replace(TINY, action_summary=10.0)).eval()
    plain = _model("have").eval()
    assert hasattr(model.action_encoder, "summary_mlp") and not hasattr(plain.action_encoder, "summary_mlp")
    b = _batch()
    pts, g, d = b.points[0], b.prop_action_point[0], b.prop_action_dir[0]
    # the summary is a term of E_action: zeroing its MLP's output layer leaves the plain encoder
    a = model.encode_actions(pts[None], g, d, torch.zeros(5, dtype=torch.long))
    with torch.no_grad():
        model.action_encoder.summary_mlp[-1].weight.zero_()
        model.action_encoder.summary_mlp[-1].bias.zero_()
    a0 = model.encode_actions(pts[None], g, d, torch.zeros(5, dtype=torch.long))
    assert not torch.allclose(a, a0, atol=1e-4)
    # old checkpoints (no action_summary key) load as the paper's encoder
    assert VerifierConfig.from_dict({k: v for k, v in TINY.to_dict().items() if k != "action_summary"}).action_summary == 0
    with pytest.raises(ValueError, match="action_summary"):
        VerifierConfig(action_summary=-1.0)


# -- padding, permutation, batch vs single decision ------------------------------------------------


@pytest.mark.parametrize("name", ["have", "pcd_as_result", "vanilla_transformer", "sparse_action"])
def test_padding_never_changes_a_score(name):
    model = _model(name).eval()
    batch = _batch()
    padded = _insert_padding(batch)
    with torch.no_grad():
        out, out_p = model(batch), model(padded)
    pm, hm = batch.prop_mask, batch.hist_mask
    assert torch.allclose(out["scores"][pm], out_p["scores"][:, :-2][pm], atol=1e-5)
    assert (out_p["scores"][:, -2:] == 0).all()  # padded proposals score 0, never garbage
    assert torch.allclose(out["hist_scores"][hm], out_p["hist_scores"][:, 1::2][hm], atol=1e-5)
    if out["uncond"] is not None:
        assert torch.allclose(out["uncond"][pm], out_p["uncond"][:, :-2][pm], atol=1e-5)
    # the loss ignores padding too (garbage targets included)
    assert torch.allclose(model.loss(batch)[0], model.loss(padded)[0], atol=1e-5)
    # and the one-decision API agrees with the batch (sample b alone == sample b in the batch:
    # nothing is indexed by the batch position)
    for b in range(batch.sizes[0]):
        m = int(pm[b].sum())
        assert torch.allclose(_score(model, batch, b), out["scores"][b, :m], atol=1e-5)


def test_history_matters_and_its_order_matters():
    model = _model("have")
    model.attention.mu_qk.fill_(-5.0)  # make the history visible against the unconditional slot
    model.eval()
    batch = _batch(hist_lengths=(4, 2, 0))
    s = _score(model, batch, 0)
    h = _history(batch, 0)
    flip = History(*(getattr(h, f.name).flip(0) for f in dataclasses.fields(History)))
    s_flip = model.score(batch.points[0], batch.prop_action_point[0, :5], batch.prop_action_dir[0, :5], flip)
    s_none = model.score(batch.points[0], batch.prop_action_point[0, :5], batch.prop_action_dir[0, :5], None)
    assert (s - s_none).abs().max() > 1e-4  # the history is used
    assert (s - s_flip).abs().max() > 1e-6  # positional encoding over the sequence index


@pytest.mark.parametrize("name", ["have", "vanilla_transformer"])
def test_permuting_proposals_permutes_scores(name):
    model = _model(name).eval()
    batch = _batch()
    perm = torch.tensor([3, 0, 4, 1, 2])
    s, s_perm = _score(model, batch, 0), _score(model, batch, 0, order=perm)
    assert s.shape == (5,)
    assert torch.allclose(s[perm], s_perm, atol=1e-5)
    assert (s.max() - s.min()) > 0  # distinct proposals get distinct scores (not a constant)


# -- the history is encoded once per decision ---------------------------------------------------


@pytest.mark.parametrize("name", ["have", "vanilla_transformer", "pcd_as_result"])
def test_history_encoded_once_per_decision(name):
    model = _model(name).eval()
    batch = _batch(M=5, prop_counts=(5, 3, 4))
    calls = {"obs": [], "action": []}
    model.obs_encoder.register_forward_hook(lambda m, a, o: calls["obs"].append(o.shape[0]))
    model.action_encoder.register_forward_hook(lambda m, a, o: calls["action"].append(o.shape[0]))
    for N in (1, 5):
        calls["obs"].clear(), calls["action"].clear()
        before = model.history_encodings
        idx = torch.arange(N)
        s = model.score(batch.points[0], batch.prop_action_point[0, idx], batch.prop_action_dir[0, idx], _history(batch, 0))
        assert s.shape == (N,)
        assert model.history_encodings - before == 1
        # E_obs ran once, over the K = 4 history steps only (pcd: the 5 clouds o_0..o_4)
        assert calls["obs"] == [4 if name != "pcd_as_result" else 5]
        # E_action ran twice: once over the 4 history actions, once over the N proposals
        assert calls["action"] == [4, N]
    # scoring N proposals at once equals scoring them one at a time
    one = torch.cat([_score(model, batch, 0, order=torch.tensor([i])) for i in range(5)])
    assert torch.allclose(_score(model, batch, 0), one, atol=1e-5)


def test_dense_proposals_share_one_grouping():
    model = _model("have").eval()
    batch = _batch()
    plans = []
    orig = model.action_encoder.plan
    model.action_encoder.plan = lambda xyz, keep=None: plans.append(xyz.shape[0]) or orig(xyz, keep)
    _score(model, batch, 0)  # 4 history steps, 5 proposals
    assert plans == [4, 1]  # one plan of the 4 history clouds, one of the current cloud


# -- mu_qk -------------------------------------------------------------------------------------


def _capture_logits(model):
    seen = []

    def hook(mod, args):
        q, k, _, _, mask = args
        lg = torch.einsum("rd,rkd->rk", q, k).detach()
        seen.append(lg[mask])

    model.attention.register_forward_pre_hook(hook)
    return seen


def test_mu_qk_running_mean_in_training_frozen_in_eval_and_saved(tmp_path):
    model = _model("have")
    att = model.attention
    assert not bool(att.mu_initialised) and float(att.mu_qk) == 0.0
    seen = _capture_logits(model)
    model.train()
    model(_batch(seed=0))
    first = 0.5 * (seen[-1].max() + seen[-1].min())
    # initialised from the first training batch (real logits only), not from 0
    assert bool(att.mu_initialised) and torch.allclose(att.mu_qk, first, atol=1e-5)
    model(_batch(seed=1))
    new = 0.5 * (seen[-1].max() + seen[-1].min())
    assert torch.allclose(att.mu_qk, 0.99 * first + 0.01 * new, atol=1e-5)
    assert abs(float(att.mu_qk) - float(first)) > 0
    # eval mode: frozen, in forward and in score
    mu = att.mu_qk.clone()
    model.eval()
    model(_batch(seed=2))
    _score(model, _batch(seed=3), 0)
    assert torch.equal(att.mu_qk, mu)
    # score() restores the mode it found
    model.train()
    _score(model, _batch(seed=3), 0)
    assert model.training and torch.equal(att.mu_qk, mu)
    # a batch without any history leaves it alone even in training
    model(_batch(hist_lengths=(0, 0, 0)))
    assert torch.equal(att.mu_qk, mu)
    # save / load: a plain weights_only checkpoint with mu_qk and the flag inside
    path = tmp_path / "verifier.pt"
    save_verifier(model, model.cfg, path)
    raw = torch.load(path, weights_only=True)
    assert raw["config"] == model.cfg.to_dict()
    assert torch.equal(raw["state_dict"]["attention.mu_qk"], mu)
    assert bool(raw["state_dict"]["attention.mu_initialised"])
    loaded = load_verifier(path)
    assert isinstance(loaded, HAVEVerifier) and not loaded.training
    assert torch.equal(loaded.attention.mu_qk, mu) and bool(loaded.attention.mu_initialised)
    save_verifier(loaded, loaded.cfg, tmp_path / "again.pt")  # the same weights, the same bytes
    assert (tmp_path / "again.pt").read_bytes() == path.read_bytes()
    model.eval()
    b = _batch(seed=4)
    assert torch.equal(_score(model, b, 0), _score(loaded, b, 0))


# -- empty history ---------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["have", "vanilla_transformer", "pcd_as_result", "sparse_action"])
def test_empty_history_gives_finite_scores(name):
    model = _model(name)
    model.train()
    model(_batch(seed=5))  # initialise mu_qk
    model.eval()
    b = _batch()
    pts, pp, pd = b.points[0], b.prop_action_point[0], b.prop_action_dir[0]
    s_none = model.score(pts, pp, pd, None)
    s_empty = model.score(pts, pp, pd, History.empty(P))
    s_dict = model.score(pts, pp, pd, {k: getattr(History.empty(P), k) for k in ("points_before", "flow", "action_point", "action_dir")})
    assert s_none.shape == (5,) and torch.isfinite(s_none).all() and (s_none.abs() <= 1).all()
    assert torch.equal(s_none, s_empty) and torch.equal(s_none, s_dict)
    if name != "vanilla_transformer":
        # with no history the explicit attention attends to mu_qk only: score = unconditional score
        nohist = dataclasses.replace(b, hist_mask=torch.zeros_like(b.hist_mask))
        with torch.no_grad():
            out = model(nohist)
        assert torch.allclose(out["scores"][0], out["uncond"][0], atol=1e-6)
        assert torch.allclose(out["scores"][0], s_none, atol=1e-5)


def test_batch_with_a_history_free_sample_trains_finitely():
    model = _model("have").train()
    b = _batch(hist_lengths=(4, 0, 0))  # two samples with no history at all
    total, parts = model.loss(b)
    total.backward()
    assert torch.isfinite(total)
    assert all(torch.isfinite(p.grad).all() for p in model.parameters() if p.grad is not None)
    none = _batch(hist_lengths=(0, 0, 0))
    model.zero_grad()
    total, parts = model.loss(none)
    total.backward()
    assert torch.isfinite(total) and float(parts["hist"]) == 0.0


# -- fitting -------------------------------------------------------------------------------------


def _fit(model, batch, steps, lr=3e-3):
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    model.train()
    for _ in range(steps):
        total, _ = model.loss(batch)
        opt.zero_grad()
        total.backward()
        opt.step()
    model.eval()
    with torch.no_grad():
        return model.loss(batch)


def test_fits_a_tiny_dataset_to_near_zero_loss():
    batch = _batch(B=4, K=3, M=3, hist_lengths=(3, 2, 3, 0), prop_counts=(3, 2, 3, 3), seed=7)
    total, parts = _fit(_model("have"), batch, steps=80)
    assert float(total) < 0.01, parts
    assert all(float(v) < 0.01 for v in parts.values()), parts


def test_fits_history_dependent_targets():
    """Two samples with the same cloud and proposals but different histories and opposite
    targets: only the history can tell them apart (the unconditional path cannot)."""
    batch = _batch(B=2, K=3, M=3, hist_lengths=(3, 2), prop_counts=(3, 3), seed=8)
    batch.points[1] = batch.points[0]
    batch.prop_action_point[1] = batch.prop_action_point[0]
    batch.prop_action_dir[1] = batch.prop_action_dir[0]
    batch.prop_target[1] = -batch.prop_target[0]
    model = _model("no_uncond_loss")
    total, parts = _fit(model, batch, steps=100)
    assert float(parts["final"]) < 0.01, parts
    with torch.no_grad():
        out = model(batch)
    # the unconditional path cannot tell the two samples apart; the final score can
    assert torch.allclose(out["uncond"][0], out["uncond"][1], atol=1e-5)
    assert (out["scores"][0] * out["scores"][1] < 0).all()


# -- every variant trains a step and scores ------------------------------------------------------------


@pytest.mark.parametrize("name", PRESETS)
def test_each_variant_trains_a_step_and_scores(name, tmp_path):
    # the capacity presets at their real sizes; the others on the tiny base
    base = VerifierConfig() if name in ("small", "big") else TINY
    model = _model(name, base)
    cfg = model.cfg
    batch = _batch(B=2, K=3, M=3, hist_lengths=(3, 2), prop_counts=(3, 2))
    model.train()
    total, parts = model.loss(batch)
    assert torch.isfinite(total)
    total.backward()
    # gradients reach every parameter that should get one
    exempt = {"hist_head"} if cfg.w_hist == 0 else set()
    missing = [n for n, p in model.named_parameters() if p.grad is None and n.split(".")[0] not in exempt]
    assert missing == []
    assert all(torch.isfinite(p.grad).all() for p in model.parameters() if p.grad is not None)
    zero = [n for n, p in model.named_parameters() if p.grad is not None and p.grad.abs().sum() == 0]
    assert len(zero) <= 2, zero  # at most a few exactly-zero (e.g. dead-ReLU) gradients
    before = [p.detach().clone() for p in model.parameters()]
    torch.optim.Adam(model.parameters(), lr=1e-3).step()
    assert any(not torch.equal(a, p) for a, p in zip(before, model.parameters()))
    # the loss parts follow the weights
    assert float(parts["total"]) == pytest.approx(
        cfg.w_final * float(parts["final"])
        + (cfg.w_uncond * float(parts["uncond"]) if "uncond" in parts else 0.0)
        + cfg.w_hist * float(parts["hist"]),
        rel=1e-5,
    )
    s = _score(model, batch, 0)
    assert s.shape == (3,) and torch.isfinite(s).all() and (s.abs() <= 1).all()
    # loadable through the same API
    path = tmp_path / f"{name}.pt"
    save_verifier(model, cfg, path)
    loaded = load_verifier(path)
    assert loaded.cfg == cfg
    assert torch.equal(_score(loaded, batch, 0), _score(model.eval(), batch, 0))


def test_variant_presets_change_what_they_should():
    base = VerifierConfig()
    assert variant_config("have") == base
    assert variant_config("no_history_loss").w_hist == 0 and variant_config("no_uncond_loss").w_uncond == 0
    assert variant_config("sparse_action").action == "sparse"
    assert variant_config("pcd_as_result").result == "pcd"
    small, big = variant_config("small"), variant_config("big")
    assert (small.heads, small.layers) == (2, 2) and (big.heads, big.layers, big.ffn) == (8, 6, 512)
    m = build_verifier(variant_config("vanilla_transformer", TINY))
    assert isinstance(m, VanillaTransformerVerifier) and not hasattr(m, "attention")
    big_m = build_verifier(variant_config("big", TINY))
    assert len(big_m.action_transformer.layers) == 6 and big_m.action_transformer.layers[0].heads == 8
    with pytest.raises(ValueError, match="unknown verifier variant"):
        variant_config("nope")
    with pytest.raises(ValueError):
        VerifierConfig(d_model=30, heads=4)
    with pytest.raises(ValueError):
        VerifierConfig(variant="vanilla_transformer", result="pcd")


def test_config_parses_from_params_yaml_data():
    data = VerifierConfig().to_dict()
    assert isinstance(data["pn_sa_mlps"][0], list)
    cfg = parse(VerifierConfig, data, "verifier.model")
    assert cfg == VerifierConfig()
    assert VerifierConfig.from_dict(data) == VerifierConfig()
    with pytest.raises(Exception, match="action"):
        parse(VerifierConfig, {**data, "action": "dense_field"}, "verifier.model")


# -- sparse action -----------------------------------------------------------------------------------


def test_sparse_action_keeps_the_contact_point():
    model = _model("sparse_action").eval()
    batch = _batch()
    seen = []
    model.action_encoder.register_forward_pre_hook(lambda m, a: seen.append(a))
    _score(model, batch, 0)
    xyz, feats, grouping = seen[-1]  # the 5 proposals
    g = batch.prop_action_point[0, :5]
    lvl = grouping.levels[0]
    for r in range(5):
        # the contact point (nearest to g) carries the only non-zero channels ...
        nz = (feats[r].abs().sum(-1) > 0).nonzero().flatten().tolist()
        assert nz == [0]
        assert torch.allclose(xyz[r, 0], g[r], atol=1e-6)
        # ... is the first centre of the first down-sampling, and in its own ball
        assert int(lvl.centers[r, 0]) == 0 and 0 in lvl.neighbors[r, 0].tolist()
    # the sparse direction reaches the score
    flipped = model.score(batch.points[0], g, -batch.prop_action_dir[0, :5], _history(batch, 0))
    assert (flipped - _score(model, batch, 0)).abs().max() > 1e-6


def test_linear_history_head_option():
    cfg = dataclasses.replace(TINY, hist_head="linear")
    torch.manual_seed(0)
    model = build_verifier(cfg).train()
    total, parts = model.loss(_batch())
    total.backward()
    assert model.hist_head[0].weight.grad is not None and model.hist_head[0].weight.grad.abs().sum() > 0
    # with the history loss off, that head is unused (the only parameters without a gradient)
    model = build_verifier(dataclasses.replace(cfg, w_hist=0.0)).train()
    model.loss(_batch())[0].backward()
    assert [n for n, p in model.named_parameters() if p.grad is None] == ["hist_head.0.weight", "hist_head.0.bias"]


@pytest.mark.parametrize("name, summary", [("have", 0.0), ("vanilla_transformer", 0.0), ("have", 10.0)])
def test_score_action_fields_matches_score_and_is_differentiable(name, summary):
    model = _model(name, dataclasses.replace(TINY, action_summary=summary)).eval()
    b = _batch()
    pts, g, d = b.points[0], b.prop_action_point[0], b.prop_action_dir[0]
    fields = dense_action_field(pts.expand(5, P, 3), g, d, model.cfg.c).requires_grad_(True)
    s = model.score_action_fields(pts, fields, _history(b, 0))
    assert torch.allclose(s, model.score(pts, g, d, _history(b, 0)), atol=1e-5)
    (grad,) = torch.autograd.grad(s.sum(), fields)
    assert grad.shape == fields.shape and torch.isfinite(grad).all() and grad.abs().sum() > 0


@pytest.mark.parametrize("name", ["have", "vanilla_transformer"])
def test_flow_scale_multiplies_the_flow_that_e_obs_sees(name):
    scaled = _model(name, dataclasses.replace(TINY, flow_scale=10.0)).eval()
    raw = _model(name).eval()  # the same weights (same seed), flow_scale 1
    batch = _batch()
    ten_x = dataclasses.replace(batch, hist_flow=10.0 * batch.hist_flow)
    assert torch.allclose(scaled.score_batch(batch), raw.score_batch(ten_x), atol=1e-6)
    assert not torch.allclose(scaled.score_batch(batch), raw.score_batch(batch), atol=1e-4)


def test_pos_scale_zero_makes_the_history_order_irrelevant():
    model = _model("have", dataclasses.replace(TINY, pos_scale=0.0))
    model.attention.mu_qk.fill_(-5.0)
    model.eval()
    batch = _batch(hist_lengths=(4, 2, 0))
    h = _history(batch, 0)
    flip = History(*(getattr(h, f.name).flip(0) for f in dataclasses.fields(History)))
    args = batch.points[0], batch.prop_action_point[0, :5], batch.prop_action_dir[0, :5]
    # no position signal: the transformers and the explicit attention are permutation-equivariant
    assert torch.allclose(model.score(*args, h), model.score(*args, flip), atol=1e-5)
    assert (model.score(*args, h) - model.score(*args, None)).abs().max() > 1e-4
