"""Assets from a PartNet-Mobility root (``assets.source: partnet``) on the hand-made fixture folders."""

import dataclasses
import json
import shutil
from pathlib import Path

import pytest

from have.config import load_params
from have.executor import ExecutorConfig
from have.sim.assets import build_assets, default_assets_config
from have.sim.config import AssetsConfig, DoorsConfig, HeldoutConfig
from have.sim.index import load_index
from have.sim.oracle import oracle_check
from have.sim.partnet import AssetError

ROOT = Path(__file__).parent / "fixtures" / "partnet_root"
CATEGORIES = ["storage_furniture", "microwave", "washing_machine", "dishwasher"]


def partnet_cfg(**kw) -> AssetsConfig:
    base = dataclasses.replace(
        default_assets_config(), source="partnet", partnet_root=str(ROOT), categories=CATEGORIES,
        heldout=HeldoutConfig(["storage_furniture", "microwave"], ["washing_machine", "dishwasher"]),
        doors=DoorsConfig(geometries=2, handle_fraction=0.0, train_fraction=0.5))
    return dataclasses.replace(base, **kw)


@pytest.fixture(scope="module")
def index(tmp_path_factory):
    return load_index(build_assets(partnet_cfg(), tmp_path_factory.mktemp("assets") / "assets"))


def test_every_fixture_object_is_indexed_where_it_lies(index):
    real = {i: o for i, o in index.objects.items() if o.source == "partnet"}
    assert sorted(real) == sorted(p.name for p in ROOT.iterdir())
    for o in real.values():
        assert o.urdf == (ROOT / o.id / "mobility.urdf").resolve()  # not copied: the user's folder
    assert index.config["partnet"]["skipped"] == {}
    assert index.config["source"] == "partnet"
    # the doors stay procedural, built beside the index
    assert {o.source for i, o in index.objects.items() if i not in real} == {"door"}


def test_target_joints_are_the_parts_to_open(index):
    cabinet = index.get("40001")  # door, drawer and a knob: the knob is not a part the task opens
    assert [j.name for j in cabinet.joints] == ["joint_0", "joint_1"]
    assert [j.kind for j in cabinet.joints] == ["revolute", "prismatic"]
    # the washing machines' door ranges straddle 0: closed at 0, open at the limit farther away
    assert [(j.closed, j.open) for j in index.get("10001").joints] == [(0.0, 0.92)]
    assert [(j.closed, j.open) for j in index.get("10002").joints] == [(0.0, 2.02)]


def test_splits_follow_the_categories(index):
    cat = {i: o.category for i, o in index.objects.items()}
    held = index.tasks["heldout"]
    assert {cat[i] for i in held["train"]} == {"storage_furniture", "microwave"}
    assert {cat[i] for i in held["test"]} == {"washing_machine", "dishwasher"}
    full = index.tasks["fullset"]
    assert not set(full["train"]) & set(full["test"])
    assert sorted(full["train"] + full["test"]) == sorted(i for i, o in index.objects.items() if o.source == "partnet")
    for c in CATEGORIES:  # every category has unseen instances
        assert any(cat[i] == c for i in full["test"]) and any(cat[i] == c for i in full["train"])


def test_the_oracle_opens_the_real_layout_objects(index):
    objs = [index.get(i) for i in ("40001", "10001", "10002", "11001")]
    episodes = oracle_check(objs, load_params().env, dataclasses.replace(load_params().oracle, steps=15),
                            ExecutorConfig(workers=1))
    assert len(episodes) == 5 and all(e["success"] for e in episodes), episodes


def test_a_procedural_build_records_no_partnet_keys(tmp_path):
    cfg = dataclasses.replace(default_assets_config(), categories=["microwave", "door"], instances_per_category=2,
                              heldout=HeldoutConfig(["microwave"], ["door"]),
                              doors=DoorsConfig(geometries=0, handle_fraction=0.5, train_fraction=0.5))
    config = json.loads((build_assets(cfg, tmp_path / "a")).read_text())["config"]
    assert "source" not in config and "partnet_root" not in config and config["instances_per_category"] == 2


def test_instances_per_category_caps_and_reports_the_rest(tmp_path):
    idx = load_index(build_assets(partnet_cfg(instances_per_category=1, train_fraction=0.5), tmp_path / "a"))
    real = [o for o in idx.objects.values() if o.source == "partnet"]
    assert sorted(o.category for o in real) == sorted(CATEGORIES)
    skipped = idx.config["partnet"]["skipped"]
    assert len(skipped) == 5 and all("beyond assets' 1 instances" in r for r in skipped.values())
    again = load_index(build_assets(partnet_cfg(instances_per_category=1, train_fraction=0.5), tmp_path / "b"))
    assert sorted(again.objects) == sorted(idx.objects)  # the seeded choice


def test_a_split_file_in_umpnet_layout_decides_the_splits(tmp_path):
    split = {"train": {"StorageFurniture": {"train": ["40001", "40002"], "test": ["40003"]},
                       "Microwave": {"train": ["7001"], "test": ["7002"]}},
             "test": {"WashingMachine": {"train": [], "test": ["10001", "10002"]}, "Dishwasher": {"test": ["11001"]}}}
    f = tmp_path / "split.json"
    f.write_text(json.dumps(split))
    idx = load_index(build_assets(partnet_cfg(partnet_split=str(f)), tmp_path / "a"))
    assert idx.tasks["fullset"] == {"train": ["40001", "40002", "7001"], "test": ["40003", "7002"]}
    assert idx.tasks["heldout"] == {"train": ["40001", "40002", "7001"], "test": ["10001", "10002", "11001"]}
    assert idx.config["partnet"]["skipped"] == {"11002": "in neither split of assets.partnet_split"}


def test_broken_folders_are_skipped_with_the_reason(tmp_path):
    root = tmp_path / "root"
    shutil.copytree(ROOT, root)
    (root / "7002" / "mobility.urdf").write_text("<robot><link")  # a truncated download
    shutil.copytree(root / "7001", root / "Oven" / "9001")  # UMPNet's <Category>/<id>/ layout
    (root / "Oven" / "9001" / "meta.json").write_text('{"model_cat": "Oven"}')
    idx = load_index(build_assets(partnet_cfg(partnet_root=str(root)), tmp_path / "a"))
    skipped = idx.config["partnet"]["skipped"]
    assert "malformed URDF" in skipped["7002"] and "7002" not in idx.objects
    assert skipped["Oven/9001"] == "category oven is not in assets.categories"


def test_unusable_roots_fail_naming_the_path(tmp_path):
    with pytest.raises(FileNotFoundError, match="partnet_root: folder not found: .*nowhere"):
        build_assets(partnet_cfg(partnet_root=str(tmp_path / "nowhere")), tmp_path / "a")
    (tmp_path / "empty" / "notes").mkdir(parents=True)
    with pytest.raises(AssetError, match=r"empty holds no PartNet-Mobility object .*found: notes"):
        build_assets(partnet_cfg(partnet_root=str(tmp_path / "empty")), tmp_path / "a")
    with pytest.raises(AssetError, match="no usable object among 9 folders"):
        build_assets(partnet_cfg(categories=["oven"], heldout=HeldoutConfig([], ["oven"])), tmp_path / "a")
    with pytest.raises(AssetError, match="assets.categories: unknown category 'ovn'"):
        build_assets(partnet_cfg(categories=["ovn"], heldout=HeldoutConfig([], [])), tmp_path / "a")
    assert not (tmp_path / "a").exists()  # nothing half-built


def test_config_checks_the_source_keys():
    with pytest.raises(ValueError, match="source partnet needs partnet_root"):
        partnet_cfg(partnet_root="")
    with pytest.raises(ValueError, match="instances_per_category must be >= 1 with source procedural"):
        dataclasses.replace(default_assets_config(), instances_per_category=0)
    assert partnet_cfg(instances_per_category=0).count("microwave") == 0  # partnet: 0 = all
