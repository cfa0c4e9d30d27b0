"""Generator training data (have.data.generator_data): joint-state mix, 3DAF, masks, determinism."""

from __future__ import annotations

import dataclasses

import h5py
import numpy as np
import pytest

from have.data import generator_data as gd
from have.data.config import GeneratorDataConfig
from have.data.schema import STATE_CLOSED, STATE_EXTRA_CLOSED, STATE_RANDOM
from have.data.shards import ShardStore
from have.executor import ExecutorConfig
from have.sim.articulated import EnvConfig
from have.sim.fixtures import write_cabinet

ENV = EnvConfig(points=128, image_size=96)
CFG = GeneratorDataConfig(seed=5, samples_per_joint=12, closed_fraction=0.5, extra_closed=3, samples_per_shard=6,
                          viewpoint="random", flow_joints="target")
SERIAL = ExecutorConfig(workers=1)
ATTRS = {"task": "test", "params": {"cfg": dataclasses.asdict(CFG)}}


@pytest.fixture(scope="module")
def objects(tmp_path_factory):
    return [(write_cabinet(tmp_path_factory.mktemp("cabinet")), "train")]


@pytest.fixture(scope="module")
def store(tmp_path_factory, objects):
    s = ShardStore(tmp_path_factory.mktemp("generator"))
    gd.build(s, objects, CFG, ENV, SERIAL, ATTRS, progress=False)
    return s


def load(store: ShardStore) -> dict[str, dict[str, np.ndarray]]:
    """joint -> arrays concatenated over its shards (in sample order)."""
    out: dict[str, dict[str, list]] = {}
    for name in store.names():
        with h5py.File(store.path(name), "r") as f:
            d = out.setdefault(f.attrs["joint"], {})
            for k in f["data"]:
                d.setdefault(k, []).append(f["data"][k][()])
    return {j: {k: np.concatenate(v) for k, v in d.items()} for j, d in out.items()}


def test_shards_per_joint_and_chunk(store):
    names = store.names()
    assert len(names) == 2 * 3  # 15 samples per joint, 6 per shard
    assert names[0] == "train.cabinet.door_hinge.c000"


def test_joint_states_mix_closed_random_and_extra_closed(store):
    for joint, d in load(store).items():
        assert list(d["sample_index"]) == list(range(15))
        st = d["state"]
        assert (st[12:] == STATE_EXTRA_CLOSED).all() and (st[:12] != STATE_EXTRA_CLOSED).all()
        closed = np.isin(st, (STATE_CLOSED, STATE_EXTRA_CLOSED))
        np.testing.assert_allclose(d["opened_fraction"][closed], 0.0, atol=1e-9)
        rand = st == STATE_RANDOM
        assert 2 <= rand.sum() <= 10  # ~half of 12
        assert (d["opened_fraction"][rand] > 0).all() and (d["opened_fraction"][rand] < 1).all()


def test_flow_is_normalised_3daf_on_the_part_only(store):
    for joint, d in load(store).items():
        norms = np.linalg.norm(d["flow"], axis=-1)  # (S, P)
        assert d["points"].shape == d["flow"].shape == (15, 128, 3) and d["points"].dtype == np.float32
        np.testing.assert_allclose(norms[~d["part_mask"]], 0.0)
        visible = d["part_mask"].any(axis=1)
        assert visible.sum() >= 10
        np.testing.assert_allclose(norms[visible].max(axis=1), 1.0, atol=1e-5)
        if joint == "drawer_slide":  # prismatic: every part point moves the same, along the axis -x
            on = d["part_mask"]
            np.testing.assert_allclose(norms[on], 1.0, atol=1e-5)
            np.testing.assert_allclose(d["flow"][on], np.tile([-1.0, 0.0, 0.0], (on.sum(), 1)), atol=1e-5)


def test_viewpoints_are_random_per_sample(store):
    d = load(store)["door_hinge"]
    assert len({tuple(np.round(e, 4)) for e in d["eye"]}) == 15


def test_samples_do_not_depend_on_chunking_or_workers(store, objects, tmp_path):
    other = ShardStore(tmp_path / "chunks")
    gd.build(other, objects, dataclasses.replace(CFG, samples_per_shard=4), ENV, ExecutorConfig(workers=2), ATTRS,
             progress=False)
    a, b = load(store), load(other)
    for joint in a:
        for k in a[joint]:
            np.testing.assert_array_equal(a[joint][k], b[joint][k])
    same = ShardStore(tmp_path / "same")
    gd.build(same, objects, CFG, ENV, ExecutorConfig(workers=2), ATTRS, progress=False)
    assert {n: same.path(n).read_bytes() for n in same.names()} == {n: store.path(n).read_bytes() for n in store.names()}


def test_summary_counts(store):
    s = gd.summarize(store)
    assert s["samples"] == 30 and s["extra_closed"] == 6 and s["closed"] + s["random"] == 24
    assert s["per_category"] == {"storage": 30}
