"""Torch datasets (have.data.datasets): lazy reads, padding with masks into VerifierBatch, bad shards."""

from __future__ import annotations

import dataclasses

import shutil

import h5py
import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from have.data import generator_data as gd
from have.data import verifier_data as vd
from have.models.batch import VerifierBatch
from have.data.config import GeneratorDataConfig, VerifierDataConfig
from have.data.datasets import (GeneratorBatch, GeneratorDataset, VerifierDataset, collate_generator,
                                collate_verifier)
from have.data.shards import CorruptShardError, ShardStore
from have.executor import ExecutorConfig
from have.sim.articulated import EnvConfig
from have.sim.fixtures import write_cabinet

P = 96
ENV = EnvConfig(points=P, image_size=96)
VCFG = VerifierDataConfig(
    seed=1, trajectories_per_joint=3, trajectories_per_shard=3, long_history_prob=0.5, long_history_max=6,
    short_history_max=2, random_prob_closed=0.8, random_prob_open=0.2, open_threshold=0.1, gt_last_prob=1.0, curated_fraction=0.5,
    curated_proposals=3, uniform_proposals=2, score_scale=0.1, min_best_score=0.1, target_reference="gt",
    truncate_at_success=False, viewpoint="random")
GCFG = GeneratorDataConfig(seed=1, samples_per_joint=4, closed_fraction=0.5, extra_closed=1, samples_per_shard=5,
                           viewpoint="random", flow_joints="target")
SERIAL = ExecutorConfig(workers=1)


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    cab = write_cabinet(tmp_path_factory.mktemp("cab"))
    other = dataclasses.replace(cab, id="cabinet_b")  # a second object in the test split
    objects = [(cab, "train"), (other, "test")]
    root = tmp_path_factory.mktemp("data")
    v, g = ShardStore(root / "verifier"), ShardStore(root / "generator")
    vd.build(v, objects, VCFG, ENV, SERIAL, {"task": "t"}, progress=False)
    gd.build(g, objects, GCFG, ENV, SERIAL, {"task": "t"}, progress=False)
    return v, g


def test_verifier_dataset_splits_and_items(stores):
    v, _ = stores
    train, test, both = (VerifierDataset(v.root, split=s) for s in ("train", "test", None))
    assert len(train) == len(test) == 6 and len(both) == 12  # 2 joints x 3 trajectories per object
    assert set(train.categories()) == {"storage"}
    assert {it["object_id"] for it in (test[i] for i in range(len(test)))} == {"cabinet_b"}
    it = train[0]
    k, m = it["hist_action_point"].shape[0], it["prop_action_point"].shape[0]
    assert it["points"].shape == (P, 3) and it["hist_points_before"].shape == (k, P, 3)
    assert it["hist_flow"].shape == (k, P, 3) and it["prop_target"].shape == (m,) and m == k + 1 + 3 + 2
    # consecutive history steps share clouds; the current cloud is the last "after"
    torch.testing.assert_close(it["hist_points_after"][:-1], it["hist_points_before"][1:])
    torch.testing.assert_close(it["hist_points_after"][-1], it["points"])


def test_items_match_the_hdf5_content(stores):
    v, _ = stores
    ds = VerifierDataset(v.root, split="train")
    name, key = ds.index[1]
    it = ds[1]
    with h5py.File(v.path(name), "r") as f:
        g = f["data"][key]
        np.testing.assert_array_equal(it["hist_flow"].numpy(), g["hist/flow"][()])
        np.testing.assert_array_equal(it["prop_target"].numpy(), g["prop/target"][()])
        np.testing.assert_array_equal(it["points"].numpy(), g["obs/points"][-1])
        np.testing.assert_array_equal(it["flow"].numpy(), g["obs/flow"][-1])


def test_collate_pads_with_masks_into_a_verifier_batch(stores):
    v, _ = stores
    ds = VerifierDataset(v.root, split=None)
    items = [ds[i] for i in range(len(ds))]
    lengths = [it["hist_action_point"].shape[0] for it in items]
    assert len(set(lengths)) > 1  # the test needs uneven histories
    b = collate_verifier(items)
    assert isinstance(b, VerifierBatch)
    B, K, M, PP = b.sizes
    assert (B, K, PP) == (len(items), max(lengths), P) and M == max(it["prop_action_point"].shape[0] for it in items)
    assert b.hist_mask.dtype == torch.bool and b.hist_mask.sum(1).tolist() == lengths
    assert b.hist_points_before.shape == (B, K, P, 3) and b.hist_flow.shape == (B, K, P, 3)
    assert b.prop_action_dir.shape == (B, M, 3) and b.prop_target.shape == (B, M) and b.hist_target.shape == (B, K)
    for i, it in enumerate(items):
        n = lengths[i]
        torch.testing.assert_close(b.hist_action_point[i, :n], it["hist_action_point"])
        assert (b.hist_points_before[i, n:] == 0).all() and (b.hist_target[i, n:] == 0).all()
    unit = b.prop_action_dir[b.prop_mask].norm(dim=-1)
    torch.testing.assert_close(unit, torch.ones_like(unit), atol=1e-5, rtol=0)
    assert b.to("cpu").points.shape == (B, P, 3)


def test_max_history_keeps_the_most_recent_steps(stores):
    v, _ = stores
    full, short = VerifierDataset(v.root, split=None), VerifierDataset(v.root, split=None, max_history=1)
    for i in range(len(full)):
        a, s = full[i], short[i]
        assert s["hist_action_point"].shape[0] == 1
        torch.testing.assert_close(s["hist_action_point"][0], a["hist_action_point"][-1])
        torch.testing.assert_close(s["hist_points_before"][0], a["hist_points_before"][-1])
    none = VerifierDataset(v.root, split=None, max_history=0)
    b = collate_verifier([none[0], none[1]])
    assert b.hist_mask.shape == (2, 0) and b.hist_points_before.shape == (2, 0, P, 3)


def test_dataloader_with_workers(stores):
    v, _ = stores
    ds = VerifierDataset(v.root, split="train")
    assert ds.collate_fn is collate_verifier and GeneratorDataset.collate_fn is collate_generator
    loader = DataLoader(ds, batch_size=4, shuffle=False, num_workers=2, collate_fn=ds.collate_fn)
    batches = list(loader)
    assert sum(b.sizes[0] for b in batches) == 6


def test_generator_dataset_and_collate(stores):
    _, g = stores
    ds = GeneratorDataset(g.root, split="train")
    assert len(ds) == 2 * 5
    b = collate_generator([ds[i] for i in range(len(ds))])
    assert isinstance(b, GeneratorBatch)
    assert b.points.shape == b.flow.shape == (10, P, 3) and b.part_mask.shape == (10, P)
    norms = b.flow.norm(dim=-1)
    assert (norms[~b.part_mask] == 0).all()
    assert (b.opened_fraction >= 0).all() and (b.opened_fraction <= 1).all()


def test_a_corrupt_shard_is_named_when_a_dataset_opens(stores, tmp_path):
    v, _ = stores
    copy = ShardStore(tmp_path / "copy")
    copy.root.mkdir()
    for n in v.names():
        copy.path(n).write_bytes(v.path(n).read_bytes())
    victim = copy.names()[-1]
    raw = bytearray(copy.path(victim).read_bytes())
    copy.path(victim).write_bytes(bytes(raw[:-4096]))
    with pytest.raises(CorruptShardError, match=victim.replace(".", r"\.")):
        VerifierDataset(copy.root, split=None)
    # the default (deep) verification catches flipped data bytes that leave the file readable
    copy.path(victim).write_bytes(v.path(victim).read_bytes())
    VerifierDataset(copy.root, split=None)
    with h5py.File(copy.path(victim), "r") as f:
        offset = f["data/traj_0000/obs/points"].id.get_offset()
    raw = bytearray(copy.path(victim).read_bytes())
    raw[offset + 8] ^= 0xFF
    copy.path(victim).write_bytes(bytes(raw))
    VerifierDataset(copy.root, split=None, deep_verify=False)  # the structure alone looks fine...
    with pytest.raises(CorruptShardError, match="checksum mismatch.*delete it and rebuild"):
        VerifierDataset(copy.root, split=None)
    # in the pipeline's layout the message names the stage that rebuilds it
    staged = tmp_path / "data" / "datasets" / "verifier" / "doors"
    shutil.copytree(copy.root, staged)
    with pytest.raises(CorruptShardError, match=r"`dvc repro dataset_verifier@doors`"):
        VerifierDataset(staged, split=None)


def test_wrong_kind_is_rejected(stores):
    _, g = stores
    with pytest.raises(CorruptShardError, match="generator"):
        VerifierDataset(g.root, split=None)
