"""PointNet++ primitives against brute-force references, encoder shapes and grouping reuse."""

import pytest
import torch
import torch.nn.functional as F

from have.nn.pointnet2 import (
    Grouping,
    PointNet2Config,
    PointNet2Dense,
    PointNet2Global,
    SetAbstraction,
    ball_query,
    compute_grouping,
    farthest_point_sample,
    index_points,
    repeat_batch,
    square_distance,
    three_interpolate,
    three_nn,
)

TINY = PointNet2Config(
    ratios=(0.25, 0.5), radii=(0.3, 0.6), k=(8, 8), sa_mlps=((16, 32), (32, 32)),
    global_mlp=(32, 64), fp_mlps=((32,), (32,), (16, 16)),
)


def _cloud(B=2, N=200, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.rand(B, N, 3, generator=g) * 2 - 1


def test_square_distance_matches_cdist():
    a, b = _cloud(2, 50, 1), _cloud(2, 70, 2)
    d = square_distance(a, b)
    assert d.shape == (2, 50, 70)
    ref = torch.cdist(a.double(), b.double()).pow(2)
    assert torch.allclose(d.double(), ref, atol=1e-5)
    assert (d >= 0).all()


# -- farthest point sampling --------------------------------------------------------------


@pytest.mark.parametrize("start", [0, 17])
def test_fps_matches_brute_force(start):
    xyz = _cloud(2, 300, 3)
    m = 40
    idx = farthest_point_sample(xyz, m, start=start)
    assert idx.shape == (2, m) and idx.dtype == torch.long
    x = xyz.double()
    for b in range(2):
        assert idx[b, 0] == start
        assert len(set(idx[b].tolist())) == m  # no repeats
        for i in range(1, m):
            chosen = x[b, idx[b, :i]]  # (i, 3)
            min_d = torch.cdist(x[b], chosen).min(dim=1).values  # (N,) distance to the chosen set
            # the i-th sample maximises the distance to the set chosen so far
            assert min_d[idx[b, i]] >= min_d.max() - 1e-6


def test_fps_start_none_is_farthest_from_centroid_and_deterministic():
    xyz = _cloud(3, 100, 4)
    idx = farthest_point_sample(xyz, 10, start=None)
    far = (xyz - xyz.mean(1, keepdim=True)).norm(dim=-1).argmax(1)
    assert torch.equal(idx[:, 0], far)
    assert torch.equal(idx, farthest_point_sample(xyz, 10, start=None))


def test_fps_keep_is_first_sample():
    xyz = _cloud(3, 120, 5)
    keep = torch.tensor([7, 0, 119])
    idx = farthest_point_sample(xyz, 12, keep=keep)
    assert torch.equal(idx[:, 0], keep)
    assert torch.equal(farthest_point_sample(xyz, 12, keep=5)[:, 0], torch.full((3,), 5))
    with pytest.raises(ValueError):
        farthest_point_sample(xyz, 121)


def test_keep_in_first_downsampling_of_both_encoders():
    xyz = _cloud(2, 128, 6)
    keep = torch.tensor([3, 101])
    g = compute_grouping(xyz, TINY, keep=keep)
    assert torch.equal(g.levels[0].centers[:, 0], keep)
    # without keep the contact point 101 is not sampled at all in cloud 1 (so the test bites)
    assert 101 not in compute_grouping(xyz, TINY).levels[0].centers[1].tolist()
    enc = PointNet2Global(3, 8, TINY)
    assert torch.equal(enc.plan(xyz, keep=keep).levels[0].centers[:, 0], keep)
    assert torch.equal(PointNet2Dense(3, 8, TINY).plan(xyz, keep=keep).levels[0].centers[:, 0], keep)


# -- ball query ---------------------------------------------------------------------------


def _ball_query_ref(xyz, centers, r, k):
    """Loop reference: first k in-ball indices in index order, padded with the first; nearest
    point for an empty ball. Returns idx and a flag per centre marking boundary ambiguity."""
    B, M = centers.shape[:2]
    out = torch.empty(B, M, k, dtype=torch.long)
    ambiguous = torch.zeros(B, M, dtype=torch.bool)
    x, c = xyz.double(), centers.double()
    for b in range(B):
        for i in range(M):
            d2 = ((x[b] - c[b, i]) ** 2).sum(-1)
            ambiguous[b, i] = ((d2 - r * r).abs() < 1e-5).any()
            inside = [j for j in range(x.shape[1]) if d2[j] < r * r][:k]
            if not inside:
                inside = [int(d2.argmin())]
            out[b, i] = torch.tensor(inside + [inside[0]] * (k - len(inside)))
    return out, ambiguous


@pytest.mark.parametrize("k", [1, 8, 64])
def test_ball_query_matches_brute_force(k):
    xyz = _cloud(2, 150, 7)
    # centres: some cloud points and some free points (incl. far away ones -> empty balls)
    free = _cloud(2, 20, 8) * 1.2
    free[:, :3] += 5.0
    centers = torch.cat([xyz[:, ::10], free], dim=1)
    r = 0.35
    idx = ball_query(xyz, centers, r, k)
    assert idx.shape == (2, centers.shape[1], k)
    ref, amb = _ball_query_ref(xyz, centers, r, k)
    ok = ~amb
    assert ok.float().mean() > 0.9
    assert torch.equal(idx[ok], ref[ok])
    # every returned index is inside the ball unless the ball is empty
    d2 = ((index_points(xyz, idx) - centers.unsqueeze(2)) ** 2).sum(-1)
    nonempty = (square_distance(centers, xyz) < r * r).any(-1)
    assert (d2[nonempty] < r * r + 1e-5).all()
    # empty balls fall back to the nearest point
    far = ~nonempty
    assert far.any()
    assert torch.equal(idx[far][:, 0], square_distance(centers, xyz).argmin(-1)[far])


def test_ball_query_k_larger_than_n_pads():
    xyz = _cloud(1, 5, 9)
    idx = ball_query(xyz, xyz[:, :2], 10.0, 8)
    assert idx.shape == (1, 2, 8)
    assert idx[0, 0].tolist() == [0, 1, 2, 3, 4, 0, 0, 0]


# -- three-NN interpolation ---------------------------------------------------------------


def test_three_nn_matches_brute_force_and_interpolates():
    unknown, known = _cloud(2, 60, 10), _cloud(2, 25, 11)
    idx, w = three_nn(unknown, known)
    assert idx.shape == w.shape == (2, 60, 3)
    ref = torch.cdist(unknown.double(), known.double()).topk(3, largest=False).indices
    assert torch.equal(idx.sort(-1).values, ref.sort(-1).values)
    assert torch.allclose(w.sum(-1), torch.ones(2, 60))
    d2 = ((index_points(known, idx) - unknown.unsqueeze(2)) ** 2).sum(-1)
    w_ref = 1 / (d2 + 1e-8)
    assert torch.allclose(w, w_ref / w_ref.sum(-1, keepdim=True), atol=1e-6)
    # a constant field interpolates to itself; a known point maps onto itself
    feats = torch.full((2, 25, 4), 3.5)
    assert torch.allclose(three_interpolate(feats, idx, w), torch.full((2, 60, 4), 3.5))
    i2, w2 = three_nn(known, known)
    assert torch.allclose(three_interpolate(known, i2, w2), known, atol=1e-5)
    # fewer than 3 known points: padded with zero weight
    i3, w3 = three_nn(unknown, known[:, :2])
    assert i3.shape == (2, 60, 3) and torch.all(w3[..., 2] == 0)


def test_index_points_broadcasts_grouping_batch():
    pts = torch.randn(6, 10, 4)  # B * R = 2 * 3
    idx = torch.randint(0, 10, (2, 5, 7))
    out = index_points(pts, idx)
    assert out.shape == (6, 5, 7, 4)
    for row in range(6):
        assert torch.equal(out[row], pts[row][idx[row // 3]])
    assert torch.equal(repeat_batch(idx, 6)[4], idx[1])
    with pytest.raises(ValueError):
        repeat_batch(idx, 5)


# -- modules ------------------------------------------------------------------------------


def test_set_abstraction_preprojection_equals_naive_concat():
    torch.manual_seed(0)
    xyz, feats = _cloud(2, 64, 12), torch.randn(2, 64, 5)
    sa = SetAbstraction(0.25, 0.4, 8, (16, 24), in_features=5)
    level = sa.plan(xyz)
    out = sa(xyz, feats, level)
    assert out.shape == (2, 16, 24)
    # naive PointNet++: concat [(p_j - c_i)/r, f_j] per neighbour, then the full MLP
    rel = (index_points(xyz, level.neighbors) - level.xyz.unsqueeze(2)) / 0.4
    x = torch.cat([rel, index_points(feats, level.neighbors)], -1)  # (B, M, k, 8)
    W = torch.cat([sa.lin_xyz.weight, sa.lin_feat.weight], dim=1)
    ref = sa.mlp(sa.post0(F.linear(x, W, sa.lin_feat.bias))).amax(2)
    assert torch.allclose(out, ref, atol=1e-5)


@pytest.mark.parametrize("in_features", [0, 3])
def test_encoder_shapes(in_features):
    xyz = _cloud(2, 96, 13)
    f = torch.randn(2, 96, in_features) if in_features else None
    dense = PointNet2Dense(in_features, 20, TINY)
    glob = PointNet2Global(in_features, 12, TINY)
    assert dense(xyz, f).shape == (2, 96, 20)
    assert glob(xyz, f).shape == (2, 12)
    g = dense.plan(xyz)
    assert isinstance(g, Grouping) and g.batch_size == 2
    assert [lvl.centers.shape for lvl in g.levels] == [(2, 24), (2, 12)]
    assert [lvl.neighbors.shape for lvl in g.levels] == [(2, 24, 8), (2, 12, 8)]
    assert [i[0].shape for i in g.interp] == [(2, 96, 3), (2, 24, 3)]
    assert glob.plan(xyz).interp == ()  # the global encoder needs no interpolation


def test_default_configs_build():
    xyz = _cloud(1, 200, 14)
    f = torch.randn(1, 200, 3)
    assert PointNet2Dense(3, 16)(xyz, f).shape == (1, 200, 16)  # dense_cpu
    assert PointNet2Global(3, 16)(xyz, f).shape == (1, 16)  # docs/method.md, "Verifier"
    assert PointNet2Config.global_encoder().ratios == (0.2, 0.25)
    assert PointNet2Config.global_encoder().radii == (0.2, 0.4)
    # dense without a global level
    cfg = PointNet2Config(ratios=(0.5,), radii=(0.5,), k=(4,), sa_mlps=((8,),), global_mlp=None, fp_mlps=((8,),))
    assert PointNet2Dense(3, 4, cfg)(xyz, f).shape == (1, 200, 4)
    assert PointNet2Global(3, 4, cfg)(xyz, f).shape == (1, 4)


def test_config_validation():
    with pytest.raises(ValueError):
        PointNet2Config(ratios=(0.2,), radii=(0.2, 0.4))
    with pytest.raises(ValueError):
        PointNet2Config(ratios=(0.0,), radii=(0.2,), k=(8,), sa_mlps=((8,),))
    with pytest.raises(ValueError):
        PointNet2Dense(3, 8, PointNet2Config(fp_mlps=((8,),)))  # needs 3 FP stages
    with pytest.raises(ValueError):
        PointNet2Dense(3, 8, TINY)(_cloud(1, 50), torch.randn(1, 50, 4))  # wrong channels


@pytest.mark.parametrize("cls", [PointNet2Dense, PointNet2Global])
def test_grouping_reuse_equals_recompute_and_broadcasts(cls):
    torch.manual_seed(1)
    xyz = _cloud(2, 80, 15)
    enc = cls(3, 16, TINY)
    f = torch.randn(2, 80, 3)
    g = enc.plan(xyz)
    assert torch.equal(enc(xyz, f, grouping=g), enc(xyz, f))
    # one grouping of batch B for features of batch B * R (R samples per cloud)
    R = 3
    fR = torch.randn(2 * R, 80, 3)
    out = enc(xyz, fR, grouping=g)
    ref = enc(xyz.repeat_interleave(R, 0), fR)  # every sample planned on its own
    assert out.shape[0] == 2 * R
    assert torch.allclose(out, ref, atol=1e-5)
    # and the features matter: another sample on the same cloud gives another output
    assert not torch.allclose(out[0], out[1])


def test_encoders_backward_and_channels_last_linear():
    xyz = _cloud(2, 64, 16)
    f = torch.randn(2, 64, 3, requires_grad=True)
    enc = PointNet2Dense(3, 8, TINY)
    enc(xyz, f).pow(2).sum().backward()
    assert f.grad is not None and f.grad.abs().sum() > 0
    for name, p in enc.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all(), name
    assert not any(isinstance(m, torch.nn.Conv1d) for m in enc.modules())
