"""Procedural objects, multimodal doors, the asset build and its index/splits."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from have.config import ConfigError
from have.sim.assets import AssetsConfig, DoorsConfig, build_assets, default_assets_config
from have.sim.doors import door_model, modes_for, sample_door_geometry
from have.sim.index import load_index, resolve_object, write_index
from have.sim.objects import ArticulatedObject
from have.sim.partnet import KNOWN_CATEGORIES, AssetError, load_urdf
from have.sim.procedural import CATEGORIES, generate_object, sample_object, write_model

# ----------------------------------------------------------------------------------------------
# helpers


@pytest.fixture()
def client():
    cid = p.connect(p.DIRECT)
    p.setGravity(0, 0, 0, physicsClientId=cid)
    yield cid
    p.disconnect(cid)


def load(obj: ArticulatedObject, cid: int) -> tuple[int, dict[str, int]]:
    """Load as the environment will: fixed base, merged fixed links, motors off; joints by name."""
    b = p.loadURDF(str(obj.urdf), useFixedBase=True, flags=p.URDF_MERGE_FIXED_LINKS, physicsClientId=cid)
    names = {}
    for i in range(p.getNumJoints(b, physicsClientId=cid)):
        names[p.getJointInfo(b, i, physicsClientId=cid)[1].decode()] = i
        p.setJointMotorControl2(b, i, p.VELOCITY_CONTROL, force=0, physicsClientId=cid)
    for j in obj.joints:
        p.resetJointState(b, names[j.name], j.closed, physicsClientId=cid)
    return b, names


def body_aabb(b: int, cid: int) -> tuple[np.ndarray, np.ndarray]:
    boxes = [p.getAABB(b, i, physicsClientId=cid) for i in range(-1, p.getNumJoints(b, physicsClientId=cid))]
    return np.min([x[0] for x in boxes], 0), np.max([x[1] for x in boxes], 0)


def world_point(b: int, link: int, local, cid: int) -> np.ndarray:
    ls = p.getLinkState(b, link, computeForwardKinematics=True, physicsClientId=cid)
    return np.array(p.multiplyTransforms(ls[4], ls[5], local, (0, 0, 0, 1))[0])


def push_open(obj: ArticulatedObject, cid: int, steps: int = 200) -> dict[str, float]:
    """For each target joint, from all-closed: push the grasp point along its instantaneous opening
    direction with a modest force (2 x link mass, N) and return the opened fraction reached."""
    out = {}
    for j in obj.joints:
        b, names = load(obj, cid)
        ji = names[j.name]
        ls = p.getLinkState(b, ji, computeForwardKinematics=True, physicsClientId=cid)
        inv = p.invertTransform(ls[4], ls[5])
        local = p.multiplyTransforms(inv[0], inv[1], obj.meta["grasp"][j.name]["point"], (0, 0, 0, 1))[0]
        force = max(0.05, 2.0 * p.getDynamicsInfo(b, ji, physicsClientId=cid)[0])
        sign = np.sign(j.open - j.closed)
        for _ in range(steps):
            q, qd = p.getJointState(b, ji, physicsClientId=cid)[:2]
            w0 = world_point(b, ji, local, cid)
            p.resetJointState(b, ji, q + 1e-4 * sign, physicsClientId=cid)
            d = world_point(b, ji, local, cid) - w0
            p.resetJointState(b, ji, q, targetVelocity=qd, physicsClientId=cid)
            d = d / (np.linalg.norm(d) + 1e-12)
            p.applyExternalForce(b, ji, (force * d).tolist(), w0.tolist(), p.WORLD_FRAME, physicsClientId=cid)
            p.stepSimulation(physicsClientId=cid)
        out[j.name] = j.opened_fraction(p.getJointState(b, ji, physicsClientId=cid)[0])
        p.removeBody(b, physicsClientId=cid)
    return out


def min_clearance(obj: ArticulatedObject, cid: int) -> float:
    """Smallest distance between a moving link and any other link, all joints closed."""
    b, names = load(obj, cid)
    worst = 1.0
    n = p.getNumJoints(b, physicsClientId=cid)
    for j in obj.joints:
        ji = names[j.name]
        for k in range(-1, n):
            if k != ji:
                for c in p.getClosestPoints(b, b, 0.02, ji, k, physicsClientId=cid):
                    worst = min(worst, c[8])
    p.removeBody(b, physicsClientId=cid)
    return worst


SMALL = dataclasses.replace(
    default_assets_config(), instances_per_category=3, instances_override={"storage_furniture": 5},
    doors=DoorsConfig(geometries=4, handle_fraction=0.5, train_fraction=0.5),
)  # fmt: skip


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    return build_assets(SMALL, tmp_path_factory.mktemp("assets") / "assets")


# ----------------------------------------------------------------------------------------------
# categories


def test_at_least_14_categories_all_partnet_names():
    assert len(CATEGORIES) >= 14
    assert set(CATEGORIES) <= set(KNOWN_CATEGORIES)  # same names as PartNet-Mobility, snake_case


@pytest.mark.parametrize("category", list(CATEGORIES))
def test_category_loads_with_sane_joints(category, tmp_path, client):
    for seed in (0, 1):
        obj = generate_object(category, seed, tmp_path / f"{category}_{seed}.urdf", f"{category}_{seed}")
        b, names = load(obj, client)
        # every PyBullet joint is a target joint: no fixed/extra links, handles live in the moving link
        assert sorted(names) == sorted(j.name for j in obj.joints)
        for j in obj.joints:
            info = p.getJointInfo(b, names[j.name], physicsClientId=client)
            assert info[2] == (p.JOINT_REVOLUTE if j.kind == "revolute" else p.JOINT_PRISMATIC)
            assert info[12].decode() == j.link
            assert (info[8], info[9]) == pytest.approx((j.lower, j.upper))
            assert j.closed == 0.0 and {j.closed, j.open} == {j.lower, j.upper}
            span = j.upper - j.lower
            assert (0.3 <= span <= 2.7) if j.kind == "revolute" else (0.01 <= span <= 0.6)
            mass = p.getDynamicsInfo(b, names[j.name], physicsClientId=client)[0]
            assert 0.001 <= mass <= 60.0
            assert min(p.getDynamicsInfo(b, names[j.name], physicsClientId=client)[2]) > 0
            # reset to open works and changes the pose
            a0 = p.getAABB(b, names[j.name], physicsClientId=client)
            p.resetJointState(b, names[j.name], j.open, physicsClientId=client)
            assert p.getJointState(b, names[j.name], physicsClientId=client)[0] == pytest.approx(j.open)
            assert not np.allclose(a0, p.getAABB(b, names[j.name], physicsClientId=client), atol=1e-3)
            p.resetJointState(b, names[j.name], j.closed, physicsClientId=client)
            # the grasp point is on the moving part and faces the front or the top (camera side)
            g = obj.meta["grasp"][j.name]
            lo, hi = np.array(a0[0]), np.array(a0[1])
            assert np.all(np.array(g["point"]) >= lo - 0.01) and np.all(np.array(g["point"]) <= hi + 0.01)
            assert g["normal"][0] <= 0.0
        # centred at the origin, with the documented extent
        lo, hi = body_aabb(b, client)
        assert np.allclose((lo + hi) / 2, 0.0, atol=0.01)
        assert np.allclose(hi - lo, obj.meta["extent"], atol=0.02)
        p.removeBody(b, physicsClientId=client)


@pytest.mark.parametrize("category", list(CATEGORIES))
def test_category_not_jammed_and_no_overlap_at_closed(category, tmp_path, client):
    obj = generate_object(category, 7, tmp_path / "o.urdf", "o")
    assert min_clearance(obj, client) > 0.0005  # a few mm of clearance, never penetration
    fractions = push_open(obj, client)
    assert all(f > 0.3 for f in fractions.values()), fractions


def test_doors_open_outwards(tmp_path, client):
    """Pull doors swing towards the viewer (-x), push doors away (+x); drawers slide out (-x)."""
    g = sample_door_geometry(np.random.default_rng(3), handle_fraction=0.0)
    for mode in modes_for(g):
        obj = write_model(door_model(g, mode), tmp_path / f"{mode}.urdf", mode, "door", "door")
        b, names = load(obj, client)
        ji = names["door_0_joint"]
        c0 = np.mean(p.getAABB(b, ji, physicsClientId=client), 0)
        p.resetJointState(b, ji, 0.5, physicsClientId=client)
        c1 = np.mean(p.getAABB(b, ji, physicsClientId=client), 0)
        assert np.sign(c1[0] - c0[0]) == (-1 if mode.startswith("pull") else 1)
        # the hinge side: the free edge moves, the hinge edge stays
        side = mode.split("-")[1]
        assert np.sign(c1[1] - c0[1]) == (1 if side == "left" else -1)


def test_some_category_is_closed_at_upper_limit():
    closed_upper = []
    for seed in range(12):
        for j in sample_object("window", np.random.default_rng(seed)).joints:
            if j.closed == j.upper:
                closed_upper.append(j)
                assert j.open == j.lower < j.closed
                assert j.opened_fraction(j.lower) == 1.0 and j.opened_fraction(j.upper) == 0.0
    assert closed_upper


def test_instances_vary():
    ext = {tuple(np.round(sample_object("storage_furniture", np.random.default_rng(s)).meta["extent"], 4)) for s in range(6)}
    layouts = {sample_object("storage_furniture", np.random.default_rng(s)).meta["variant"] for s in range(20)}
    njoints = {len(sample_object("storage_furniture", np.random.default_rng(s)).joints) for s in range(20)}
    hinges = {sample_object("microwave", np.random.default_rng(s)).meta["hinge"]["door_0_joint"] for s in range(30)}
    assert len(ext) == 6 and len(layouts) == 3 and len(njoints) >= 3 and hinges == {"left", "right"}


def test_unknown_category_error():
    with pytest.raises(KeyError, match="spaceship.*valid: .*microwave"):
        sample_object("spaceship", np.random.default_rng(0))


def test_min_diagonal_scales_small_objects(tmp_path):
    small = generate_object("stapler", 0, tmp_path / "a.urdf")
    big = generate_object("stapler", 0, tmp_path / "b.urdf", min_diagonal=1.0)
    assert np.linalg.norm(small.meta["extent"]) < 0.5
    assert np.linalg.norm(big.meta["extent"]) == pytest.approx(1.0, rel=1e-6)
    assert big.joints[0].upper == small.joints[0].upper  # revolute limits are scale-free


# ----------------------------------------------------------------------------------------------
# multimodal doors


def test_door_modes_and_identical_geometry(tmp_path, client):
    seen = set()
    for seed in range(6):
        g = sample_door_geometry(np.random.default_rng(seed))
        modes = modes_for(g)
        assert len(modes) == (2 if g.handle != "none" else 4)
        seen.add(len(modes))
        shapes, joints = [], set()
        for mode in modes:
            obj = write_model(door_model(g, mode), tmp_path / f"{seed}_{mode}.urdf", mode, "door", "door")
            b, names = load(obj, client)
            links = range(-1, p.getNumJoints(b, physicsClientId=client))
            aabbs = np.array([p.getAABB(b, i, physicsClientId=client) for i in links])
            vis = sorted((v[1], v[2], tuple(np.round(v[3], 6))) for v in p.getVisualShapeData(b, physicsClientId=client))
            shapes.append((aabbs, vis))
            info = p.getJointInfo(b, names["door_0_joint"], physicsClientId=client)
            joints.add((tuple(np.round(info[13], 6)), tuple(np.round(info[14], 6))))  # axis, frame position
            p.removeBody(b, physicsClientId=client)
        for aabbs, vis in shapes[1:]:
            assert np.allclose(aabbs, shapes[0][0], atol=1e-6)  # same look at the closed state
            assert vis == shapes[0][1]
        assert len(joints) == len(modes)  # ... but a different joint for every mode
    assert seen == {2, 4}


def test_door_invalid_mode():
    g = sample_door_geometry(np.random.default_rng(0), handle_fraction=1.0)
    with pytest.raises(ValueError, match="push-left.*valid: push, pull"):
        door_model(g, "push-left")


# ----------------------------------------------------------------------------------------------
# build, determinism, index, splits


def _tree(root: Path) -> dict[str, bytes]:
    return {str(f.relative_to(root)): f.read_bytes() for f in sorted(root.rglob("*")) if f.is_file()}


def test_build_is_deterministic(built, tmp_path):
    again = build_assets(SMALL, tmp_path / "again")
    assert _tree(built.parent) == _tree(again.parent)
    other = build_assets(dataclasses.replace(SMALL, seed=1), tmp_path / "other")
    a, b = _tree(built.parent), _tree(other.parent)
    proc = [k for k in a if k.startswith("procedural/")]
    assert proc == [k for k in b if k.startswith("procedural/")]  # same names ...
    assert sum(a[k] != b[k] for k in proc) > 0.9 * len(proc)  # ... other instances
    assert a["index.json"] != b["index.json"]


def test_instance_independent_of_counts(built, tmp_path):
    cfg = dataclasses.replace(SMALL, categories=["microwave", "safe"], instances_per_category=1, instances_override={},
                              heldout=dataclasses.replace(SMALL.heldout, train_categories=["microwave"],
                                                          test_categories=["safe"]))  # fmt: skip
    ix = build_assets(cfg, tmp_path / "few")
    for rel in ("procedural/microwave/microwave_000.urdf", "procedural/safe/safe_000.urdf"):
        assert (ix.parent / rel).read_bytes() == (built.parent / rel).read_bytes()


def test_build_replaces_atomically(tmp_path):
    cfg = dataclasses.replace(SMALL, categories=["box", "safe"], instances_override={},
                              heldout=dataclasses.replace(SMALL.heldout, train_categories=["box"], test_categories=["safe"]))  # fmt: skip
    out = tmp_path / "a"
    build_assets(cfg, out)
    (out / "stale.txt").write_text("x")
    build_assets(cfg, out)
    assert not (out / "stale.txt").exists()
    assert sorted(q.name for q in tmp_path.iterdir()) == ["a"]  # no temp or old folders left


def test_index_contents_and_splits(built):
    ix = load_index(built)
    n_proc = sum(SMALL.count(c) for c in SMALL.categories)
    procedural = [o for o in ix.objects.values() if o.source == "procedural"]
    doors = [o for o in ix.objects.values() if o.source == "door"]
    assert len(procedural) == n_proc
    for o in ix.objects.values():
        assert o.urdf.is_file() and o.urdf.is_relative_to(ix.root)
    # fullset: every procedural object once; every category in train and test
    fs_tr, fs_te = ix.tasks["fullset"]["train"], ix.tasks["fullset"]["test"]
    assert not set(fs_tr) & set(fs_te) and set(fs_tr) | set(fs_te) == {o.id for o in procedural}
    for c in SMALL.categories:
        assert c in ix.categories("fullset", "train") and c in ix.categories("fullset", "test")
    assert len(ix.split("fullset", "test")) == sum(max(1, round(0.2 * SMALL.count(c))) for c in SMALL.categories)
    assert all(o.split == "test" for o in ix.split("fullset", "test"))
    # heldout: categories exactly as configured (the paper's 11 / 10)
    assert ix.categories("heldout", "train") == sorted(SMALL.heldout.train_categories)
    assert ix.categories("heldout", "test") == sorted(SMALL.heldout.test_categories)
    assert not set(ix.tasks["heldout"]["train"]) & set(ix.tasks["heldout"]["test"])
    # doors: split by geometry; modes 2 (handle) or 4 (no handle) per geometry
    by_geom: dict[str, list[ArticulatedObject]] = {}
    for o in doors:
        by_geom.setdefault(o.geometry, []).append(o)
    assert len(by_geom) == SMALL.doors.geometries
    for objs in by_geom.values():
        assert len(objs) in (2, 4) and len({o.mode for o in objs}) == len(objs)
        splits = {s for s in ("train", "test") for o in objs if o.id in ix.tasks["doors"][s]}
        assert len(splits) == 1
    assert ix.tasks["doors"]["train"] and ix.tasks["doors"]["test"]
    assert {o.category for o in doors} == {"door"}


def test_default_config_sizes_and_paper_heldout():
    cfg = default_assets_config()
    assert len(cfg.heldout.train_categories) == 11 and len(cfg.heldout.test_categories) == 10
    assert set(cfg.heldout.train_categories) | set(cfg.heldout.test_categories) == set(CATEGORIES)
    assert cfg.instances_per_category * len(cfg.categories) <= 200  # CPU-sized


def test_index_roundtrip_and_errors(built, tmp_path):
    ix = load_index(built)
    obj = next(iter(ix.objects.values()))
    assert resolve_object(obj.id, built) == obj
    assert resolve_object(str(obj.urdf)).joints == obj.joints  # a plain URDF loads the same joints
    with pytest.raises(KeyError, match="did you mean"):
        resolve_object(obj.id + "x", built)
    with pytest.raises(KeyError, match="unknown task 'nope'"):
        ix.split("nope", "train")
    with pytest.raises(FileNotFoundError, match="no_such.urdf"):
        resolve_object(tmp_path / "no_such.urdf")
    with pytest.raises(AssetError, match="no index"):
        resolve_object("microwave_000")
    data = json.loads(built.read_text())
    data["version"] = 99
    (tmp_path / "index.json").write_text(json.dumps(data))
    with pytest.raises(AssetError, match="version 99"):
        load_index(tmp_path)
    with pytest.raises(AssetError, match="unknown object 'ghost'"):
        write_index(tmp_path / "i.json", [obj], {"t": {"train": ["ghost"]}})
    with pytest.raises(AssetError, match="both"):
        write_index(tmp_path / "i.json", [obj], {"t": {"train": [obj.id], "test": [obj.id]}})


def test_config_from_dict_is_strict():
    d = default_assets_config().to_dict()
    assert AssetsConfig.from_dict(d) == default_assets_config()
    with pytest.raises(ConfigError, match="unknown key assets.doors.colour"):
        AssetsConfig.from_dict({**d, "doors": {**d["doors"], "colour": 1}})
    with pytest.raises(ConfigError, match="missing key assets.seed"):
        AssetsConfig.from_dict({k: v for k, v in d.items() if k != "seed"})
    with pytest.raises(ConfigError, match="assets.instances_per_category: expected an integer"):
        AssetsConfig.from_dict({**d, "instances_per_category": "6"})
    with pytest.raises(ConfigError, match="overlap: box"):
        AssetsConfig.from_dict({**d, "heldout": {"train_categories": ["box"], "test_categories": ["box"]}})
    with pytest.raises(ConfigError, match="unknown category 'spaceship'"):
        AssetsConfig.from_dict({**d, "categories": ["spaceship"]})


def test_procedural_urdf_reloads_through_plain_loader(tmp_path):
    obj = generate_object("refrigerator", 4, tmp_path / "f.urdf", "f")
    again = load_urdf(obj.urdf, category="refrigerator")
    assert [(j.name, j.link, j.kind) for j in again.joints] == [(j.name, j.link, j.kind) for j in obj.joints]
    assert [(j.lower, j.upper) for j in again.joints] == [(j.lower, j.upper) for j in obj.joints]  # bit-exact
