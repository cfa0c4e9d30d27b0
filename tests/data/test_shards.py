"""have.data.shards: byte-identical builds, resume after a kill, bad shards reported and rebuilt."""

from __future__ import annotations

import json
import os
import time
import uuid
from pathlib import Path

import h5py
import numpy as np
import pytest

import have
from have.data.shards import (CorruptShardError, ShardData, ShardStore, build_shards, require_group,
                              write_array)
from have.executor import ExecutorConfig, TaskError, derive_seed

ROOT_SEED = 11
PARAMS = {"histories": 3, "points": 16, "nested": {"p": 0.8}}
ATTRS = {"params": PARAMS, "seed": ROOT_SEED}
NAMES = [f"obj_{i:02d}" for i in range(6)]


# Module-level worker (spawned workers import this module to unpickle it).

def make_shard(item: dict) -> ShardData:
    """A small shard whose content depends only on the item; records each call in item['calls']."""
    idx = item["idx"]
    if item.get("calls"):
        # One file per call, unique across processes: counts how often each shard was computed.
        (Path(item["calls"]) / f"{idx}-{uuid.uuid4().hex}").touch()
    if item.get("fail_flag") and idx == item["fail_on"] and not Path(item["fail_flag"]).exists():
        Path(item["fail_flag"]).touch()  # fail only the first time, like a run killed at this item
        raise RuntimeError(f"simulated crash at {idx}")
    seed = derive_seed(ROOT_SEED, "shard", idx)
    rng = np.random.default_rng(seed)
    arrays, attrs = {}, {"": {"shard_seed": seed}}
    for j in range(1 + idx % 3):
        demo = f"data/demo_{j}"
        arrays[f"{demo}/points"] = rng.normal(size=(PARAMS["points"], 3)).astype(np.float32)
        arrays[f"{demo}/labels"] = rng.integers(0, 2, size=PARAMS["points"]).astype(bool)
        attrs[demo] = {"num_samples": PARAMS["points"], "kind": "history"}
    arrays["meta/length"] = np.int64(1 + idx % 3)
    return ShardData(arrays=arrays, attrs=attrs)


def units(calls: Path | None = None, **extra) -> list[tuple[str, dict]]:
    return [(n, {"idx": i, "calls": str(calls) if calls else "", **extra}) for i, n in enumerate(NAMES)]


def calls_per_shard(calls: Path) -> dict[int, int]:
    counts = {i: 0 for i in range(len(NAMES))}
    for p in calls.iterdir():
        counts[int(p.name.split("-")[0])] += 1
    return counts


def file_bytes(store: ShardStore) -> dict[str, bytes]:
    return {n: store.path(n).read_bytes() for n in store.names()}


def serial() -> ExecutorConfig:
    return ExecutorConfig(workers=0)


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    """Bytes of an uninterrupted serial build."""
    store = ShardStore(tmp_path_factory.mktemp("reference"))
    build_shards(store, units(), make_shard, serial(), ATTRS, progress=False)
    return file_bytes(store)


def test_builds_byte_identical_for_workers_1_and_2(tmp_path: Path, reference: dict[str, bytes]) -> None:
    t0 = time.monotonic()
    one = ShardStore(tmp_path / "w1")
    r1 = build_shards(one, units(), make_shard, ExecutorConfig(workers=1), ATTRS, progress=False)
    # HDF5 timestamps have 1 s resolution: make sure the two builds lie in different seconds.
    time.sleep(max(0.0, 1.1 - (time.monotonic() - t0)))
    two = ShardStore(tmp_path / "w2")
    r2 = build_shards(two, units(), make_shard, ExecutorConfig(workers=2), ATTRS, progress=False)
    assert r1.built == r2.built == sorted(NAMES) and r1.skipped == r2.skipped == []
    assert file_bytes(one) == file_bytes(two) == reference
    # And the content is what the worker computed.
    got = one.read("obj_04", deep=True)
    want = make_shard({"idx": 4})
    assert sorted(got.arrays) == sorted(want.arrays)
    for k in want.arrays:
        np.testing.assert_array_equal(got.arrays[k], want.arrays[k])
        assert got.arrays[k].dtype == np.asarray(want.arrays[k]).dtype


def test_gzip_store_is_deterministic_and_round_trips(tmp_path: Path) -> None:
    stores = [ShardStore(tmp_path / s, compression="gzip") for s in ("a", "b")]
    for s in stores:
        build_shards(s, units()[:2], make_shard, serial(), ATTRS, progress=False)
    assert file_bytes(stores[0]) == file_bytes(stores[1])
    with h5py.File(stores[0].path("obj_01"), "r") as f:
        assert f["data/demo_0/points"].compression == "gzip"
    np.testing.assert_array_equal(stores[0].read("obj_01", deep=True).arrays["data/demo_1/points"],
                                  make_shard({"idx": 1}).arrays["data/demo_1/points"])


def test_attrs_carry_params_seed_version_and_name(tmp_path: Path) -> None:
    store = ShardStore(tmp_path)
    build_shards(store, units()[:1], make_shard, serial(), ATTRS, progress=False)
    with h5py.File(store.path("obj_00"), "r") as f:  # plain h5py, as any reader would
        assert json.loads(f.attrs["params"]) == PARAMS
        assert f.attrs["seed"] == ROOT_SEED
        assert f.attrs["have_version"] == have.__version__
        assert f.attrs["shard"] == "obj_00"
        assert f.attrs["shard_seed"] == derive_seed(ROOT_SEED, "shard", 0)
        assert f.attrs["complete"] and f.attrs["num_arrays"] == 3
        assert f["data/demo_0"].attrs["kind"] == "history"


def _truncate(path: Path) -> None:
    os.truncate(path, path.stat().st_size // 2)


def _write_unmarked(path: Path) -> None:
    with h5py.File(path, "w") as f:  # valid HDF5, but not closed through the store: no marker
        f["data/demo_0/points"] = np.zeros((2, 3))


def test_resume_after_kill_matches_uninterrupted_build(tmp_path: Path, reference: dict[str, bytes]) -> None:
    store, calls = ShardStore(tmp_path / "store"), tmp_path / "calls"
    calls.mkdir()
    flag = tmp_path / "crashed_once"
    todo = units(calls, fail_on=3, fail_flag=str(flag))
    # Run 1 "dies" at item 3 (serial: items 0-2 are written, 3 raises, 4-5 never start).
    with pytest.raises(TaskError, match="item 3"):
        build_shards(store, todo, make_shard, serial(), ATTRS, progress=False)
    assert store.names() == ["obj_00", "obj_01", "obj_02"]
    # What a SIGKILL leaves besides: a half-written temp file, a truncated and an unmarked shard.
    temp = store.root / ".obj_03.h5.k1ll3d.tmp"
    temp.write_bytes(reference["obj_03"][:1000])
    _truncate(store.path("obj_01"))
    _write_unmarked(store.path("obj_04"))
    assert "obj_03" not in store.names() and not store.is_complete("obj_03")  # a temp is never data

    # Run 2 resumes with another worker count.
    with pytest.warns(RuntimeWarning) as warned:
        report = build_shards(store, todo, make_shard, ExecutorConfig(workers=2), ATTRS, progress=False)
    messages = " ".join(str(w.message) for w in warned)
    assert "obj_01" in messages and "obj_04" in messages and "obj_00" not in messages
    assert report.removed_temps == [temp.name] and not temp.exists()
    assert report.skipped == ["obj_00", "obj_02"]
    assert [n for n, _ in report.regenerated] == ["obj_01", "obj_04"]
    assert report.built == ["obj_01", "obj_03", "obj_04", "obj_05"]
    assert file_bytes(store) == reference
    counts = calls_per_shard(calls)
    assert counts[0] == counts[2] == 1  # complete shards were not recomputed
    assert counts[1] == 2 and counts[4] == 1 and counts[5] == 1  # rebuilt / first built in run 2
    assert counts[3] == 2  # crashed once, then built
    # Run 3: nothing left to do.
    again = build_shards(store, todo, make_shard, serial(), ATTRS, progress=False)
    assert again.built == [] and again.skipped == sorted(NAMES)
    assert calls_per_shard(calls) == counts


def test_truncated_and_unmarked_shards_reported_by_name_and_regenerated(tmp_path: Path,
                                                                        reference: dict[str, bytes]) -> None:
    store = ShardStore(tmp_path)
    build_shards(store, units(), make_shard, serial(), ATTRS, progress=False)
    _truncate(store.path("obj_02"))
    _write_unmarked(store.path("obj_05"))
    complete, bad = store.scan()
    assert complete == ["obj_00", "obj_01", "obj_03", "obj_04"]
    assert [n for n, _ in bad] == ["obj_02", "obj_05"]
    assert "truncated" in bad[0][1] and "obj_02.h5" in bad[0][1]
    assert "completion marker" in bad[1][1] and "obj_05.h5" in bad[1][1]
    with pytest.raises(CorruptShardError) as info:
        store.validate("obj_02")
    assert info.value.name == "obj_02"

    with pytest.warns(RuntimeWarning) as warned:
        report = build_shards(store, units(), make_shard, serial(), ATTRS, progress=False)
    messages = " ".join(str(w.message) for w in warned)
    assert "obj_02.h5" in messages and "obj_05.h5" in messages
    assert report.built == ["obj_02", "obj_05"]
    assert store.scan() == (sorted(NAMES), [])
    assert file_bytes(store) == reference


def test_deep_validation_catches_flipped_data_byte(tmp_path: Path) -> None:
    store = ShardStore(tmp_path)
    build_shards(store, units()[:1], make_shard, serial(), ATTRS, progress=False)
    path = store.path("obj_00")
    with h5py.File(path, "r") as f:
        offset = f["data/demo_0/points"].id.get_offset()  # raw data of a contiguous dataset
    raw = bytearray(path.read_bytes())
    raw[offset + 5] ^= 0xFF
    path.write_bytes(bytes(raw))
    assert store.is_complete("obj_00")  # metadata intact: the cheap check cannot see it
    with pytest.raises(CorruptShardError, match="checksum"):
        store.validate("obj_00", deep=True)
    with pytest.warns(RuntimeWarning, match="obj_00.*checksum"):  # a resumed build re-hashes by default
        report = build_shards(store, units()[:1], make_shard, serial(), ATTRS, progress=False)
    assert report.built == ["obj_00"] and store.is_complete("obj_00", deep=True)


def test_shards_from_other_params_are_stale(tmp_path: Path) -> None:
    store = ShardStore(tmp_path)
    build_shards(store, units()[:2], make_shard, serial(), ATTRS, progress=False)
    other = {**ATTRS, "params": {**PARAMS, "histories": 4}}
    with pytest.warns(RuntimeWarning, match="stale"):
        report = build_shards(store, units()[:2], make_shard, serial(), other, progress=False)
    assert report.built == ["obj_00", "obj_01"]
    assert all("params" in reason for _, reason in report.regenerated)
    with h5py.File(store.path("obj_00"), "r") as f:
        assert json.loads(f.attrs["params"])["histories"] == 4


def test_failed_write_leaves_nothing_and_keeps_previous_file(tmp_path: Path) -> None:
    store = ShardStore(tmp_path)
    with pytest.raises(RuntimeError, match="boom"):
        with store.open_for_write("x") as f:
            write_array(f, "a/b", np.arange(3))
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []
    with store.open_for_write("x") as f:
        require_group(f, "g/h").attrs["k"] = 1
        write_array(f, "g/h/v", np.arange(4))
    before = store.path("x").read_bytes()
    with pytest.raises(RuntimeError):
        with store.open_for_write("x") as f:
            raise RuntimeError("second writer dies")
    assert store.path("x").read_bytes() == before and store.temp_files() == []
    assert store.is_complete("x", deep=True)


def test_bad_inputs_rejected(tmp_path: Path) -> None:
    store = ShardStore(tmp_path)
    with pytest.raises(ValueError, match="shard name"):
        store.path("../evil")
    with pytest.raises(ValueError, match="reserved"):
        build_shards(store, units()[:1], make_shard, serial(), {"complete": False}, progress=False)
    with pytest.raises(ValueError, match="duplicate"):
        build_shards(store, units()[:1] * 2, make_shard, serial(), ATTRS, progress=False)
    with pytest.raises(TypeError, match="dtype"):
        store.write("y", ShardData({"s": np.array(["a"], dtype=object)}))
    assert store.names() == []
