"""DiT blocks (adaLN-Zero, masks, no positional encoding) and the sequence transformer."""

import pytest
import torch

from have.nn.dit import DiTBlock, DiTDenoiser, FinalLayer, TimestepEmbedder, timestep_embedding
from have.nn.transformer import TransformerEncoder, sinusoidal_positions


def _randomize(module: torch.nn.Module, seed: int = 0) -> torch.nn.Module:
    """Give every parameter (incl. the zero-initialised ones) random values."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            p.copy_(torch.randn(p.shape, generator=g) * 0.2)
    return module


def test_timestep_embedding():
    t = torch.tensor([0, 1, 50, 99])
    e = timestep_embedding(t, 256)
    assert e.shape == (4, 256)
    assert torch.allclose(e[0, :128], torch.ones(128))  # cos(0) = 1
    assert torch.cdist(e, e).fill_diagonal_(1.0).min() > 0.1  # distinct steps, distinct codes
    assert timestep_embedding(t, 7).shape == (4, 7)
    assert TimestepEmbedder(32)(t).shape == (4, 32)


def test_adaln_zero_blocks_are_identity_at_init():
    torch.manual_seed(0)
    blk = DiTBlock(32, 4)
    x, c = torch.randn(3, 10, 32), torch.randn(3, 32)
    assert torch.equal(blk(x, c), x)
    # the untrained denoiser predicts exactly zero (zero final projection)
    model = DiTDenoiser(6, 32, 3, 4, 3)
    out = model(torch.randn(2, 10, 6), torch.tensor([3, 70]), cond=torch.randn(2, 32))
    assert out.shape == (2, 10, 3) and torch.equal(out, torch.zeros_like(out))
    for b in model.blocks:
        assert torch.equal(b(x, c), x)
    # once the modulation is non-zero the block is no longer the identity (the test can fail)
    _randomize(blk)
    assert not torch.allclose(blk(x, c), x)


def test_final_layer_shape_and_zero_init():
    fl = FinalLayer(16, 5)
    y = fl(torch.randn(2, 7, 16), torch.randn(2, 16))
    assert y.shape == (2, 7, 5) and torch.equal(y, torch.zeros_like(y))


def test_denoiser_shapes_cond_and_timestep_forms():
    model = _randomize(DiTDenoiser(5, 32, 2, 4, 6))
    tok = torch.randn(3, 11, 5)
    t = torch.tensor([0, 5, 99])
    y = model(tok, t)
    assert y.shape == (3, 11, 6)
    assert torch.equal(model(tok, t, cond=torch.zeros(3, 32)), y)  # None == zero condition
    assert not torch.allclose(model(tok, t, cond=torch.randn(3, 32)), y)  # cond acts
    assert not torch.allclose(model(tok, torch.tensor([1, 6, 98])), y)  # t acts
    # a scalar t is broadcast over the batch
    assert torch.allclose(model(tok, torch.tensor(5)), model(tok, torch.tensor([5, 5, 5])))
    with pytest.raises(ValueError):
        DiTDenoiser(5, 30, 2, 4, 3)  # hidden not divisible by heads


def test_denoiser_is_permutation_equivariant():
    """No positional encoding: permuting the points permutes the prediction."""
    model = _randomize(DiTDenoiser(4, 32, 2, 4, 3), seed=1)
    tok, t = torch.randn(2, 13, 4), torch.tensor([10, 40])
    perm = torch.randperm(13)
    assert torch.allclose(model(tok[:, perm], t), model(tok, t)[:, perm], atol=1e-5)


def test_key_padding_mask():
    model = _randomize(DiTDenoiser(4, 32, 2, 4, 3), seed=2)
    t = torch.tensor([7, 7])
    real = torch.randn(2, 9, 4)
    pad_a, pad_b = torch.randn(2, 5, 4), torch.randn(2, 5, 4) * 10
    mask = torch.zeros(2, 14, dtype=torch.bool)
    mask[:, 9:] = True  # True = padding
    ya = model(torch.cat([real, pad_a], 1), t, key_padding_mask=mask)
    yb = model(torch.cat([real, pad_b], 1), t, key_padding_mask=mask)
    assert ya.shape == (2, 14, 3)
    # the real tokens neither see the padding nor differ from the unpadded run
    assert torch.allclose(ya[:, :9], yb[:, :9], atol=1e-5)
    assert torch.allclose(ya[:, :9], model(real, t), atol=1e-5)
    # without the mask the padding does leak in (so the check above is meaningful)
    yc = model(torch.cat([real, pad_b], 1), t)
    assert not torch.allclose(yc[:, :9], ya[:, :9], atol=1e-3)


# -- sequence transformer ------------------------------------------------------------------


def test_sinusoidal_positions():
    pe = sinusoidal_positions(torch.arange(6), 16)
    assert pe.shape == (6, 16)
    assert torch.allclose(pe[0, 0::2], torch.zeros(8)) and torch.allclose(pe[0, 1::2], torch.ones(8))
    assert sinusoidal_positions(torch.arange(6).expand(2, 6), 16).shape == (2, 6, 16)


def test_transformer_encoder_positions_are_sequence_indices():
    torch.manual_seed(0)
    enc = TransformerEncoder(d_model=32, heads=4, layers=2, dim_ff=64).eval()
    x = torch.randn(3, 5, 32)
    y = enc(x)
    assert y.shape == (3, 5, 32)
    # encoding by sequence index, not by batch index: an item's output does not depend on its
    # place in the batch
    assert torch.allclose(enc(x[[2, 0, 1]]), y[[2, 0, 1]], atol=1e-5)
    # order matters with the encoding, not without it
    perm = torch.tensor([4, 3, 2, 1, 0])
    assert not torch.allclose(enc(x[:, perm]), y[:, perm], atol=1e-3)
    enc_set = TransformerEncoder(d_model=32, heads=4, layers=2, dim_ff=64, pos_encoding=False).eval()
    assert torch.allclose(enc_set(x[:, perm]), enc_set(x)[:, perm], atol=1e-5)
    # explicit positions equal the default ones when they are 0..L-1
    assert torch.allclose(enc(x, positions=torch.arange(5)), y)
    # separate LayerNorms per sub-block
    layer = enc.layers[0]
    assert layer.norm1 is not layer.norm2


def test_transformer_encoder_padding_mask():
    torch.manual_seed(1)
    enc = TransformerEncoder(d_model=16, heads=2, layers=2, dim_ff=32).eval()
    x = torch.randn(2, 6, 16)
    mask = torch.tensor([[False] * 4 + [True] * 2, [False] * 6])
    x2 = x.clone()
    x2[0, 4:] = 100.0
    y1, y2 = enc(x, key_padding_mask=mask), enc(x2, key_padding_mask=mask)
    assert torch.allclose(y1[0, :4], y2[0, :4], atol=1e-5)
    assert torch.allclose(y1[0, :4], enc(x[:1, :4])[0], atol=1e-5)
    assert not torch.allclose(enc(x2)[0, :4], y1[0, :4], atol=1e-3)
