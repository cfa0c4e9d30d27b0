"""The PartNet-Mobility folder loader and the plain URDF loader, on a hand-made fixture."""

from __future__ import annotations

import hashlib
import math
import shutil
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from have.sim.index import resolve_object
from have.sim.partnet import CONTINUOUS_RANGE, AssetError, category_name, load_partnet, load_urdf

FIXTURE = Path(__file__).parent / "fixtures" / "partnet_cabinet"


@pytest.fixture()
def copy(tmp_path) -> Path:
    """A private copy of the fixture that a test may damage."""
    dst = tmp_path / "cab"
    shutil.copytree(FIXTURE, dst)
    return dst


def _hashes(root: Path) -> dict[str, str]:
    return {str(f): hashlib.sha256(f.read_bytes()).hexdigest() for f in sorted(root.rglob("*")) if f.is_file()}


def test_fixture_loads_with_semantics():
    before = _hashes(FIXTURE)
    obj = load_partnet(FIXTURE)
    assert _hashes(FIXTURE) == before  # the user's files are only read
    assert obj.id == "partnet_cabinet" and obj.category == "storage_furniture" and obj.source == "partnet"
    assert obj.urdf == (FIXTURE / "mobility.urdf").resolve()
    by = {j.name: j for j in obj.joints}
    assert list(by) == ["joint_0", "joint_1", "joint_3"]  # fixed joints 2 and 4 skipped
    assert (by["joint_0"].kind, by["joint_0"].link, by["joint_0"].upper) == ("revolute", "link_0", pytest.approx(math.pi / 2))
    assert (by["joint_1"].kind, by["joint_1"].link, by["joint_1"].upper) == ("prismatic", "link_1", 0.3)
    assert (by["joint_3"].kind, by["joint_3"].lower, by["joint_3"].upper) == ("revolute", *CONTINUOUS_RANGE)
    assert all(j.closed == j.lower and j.open == j.upper for j in obj.joints)
    assert obj.meta["semantics"] == {"joint_0": "door", "joint_1": "drawer", "joint_3": "knob"}
    assert obj.meta["semantic_types"]["joint_1"] == "slider"


def test_fixture_in_pybullet_faces_front_and_opens_outwards():
    obj = load_partnet(FIXTURE)
    cid = p.connect(p.DIRECT)
    try:
        b = p.loadURDF(str(obj.urdf), useFixedBase=True, flags=p.URDF_MERGE_FIXED_LINKS, physicsClientId=cid)
        names = {p.getJointInfo(b, i, physicsClientId=cid)[1].decode(): i for i in range(p.getNumJoints(b, physicsClientId=cid))}
        assert set(names) == {j.name for j in obj.joints}  # the welded handle merged into the drawer
        for j in obj.joints[:2]:  # door and drawer: they start at the front (-x) and move further out
            i = names[j.name]
            c0 = np.mean(p.getAABB(b, i, physicsClientId=cid), 0)
            p.resetJointState(b, i, j.open, physicsClientId=cid)
            c1 = np.mean(p.getAABB(b, i, physicsClientId=cid), 0)
            assert c0[0] < 0 and c1[0] < c0[0] - 0.1
    finally:
        p.disconnect(cid)


def test_select_joints_and_closed_override():
    obj = load_partnet(FIXTURE, joints=["joint_1"], closed={"joint_1": 0.3})
    (j,) = obj.joints
    assert (j.closed, j.open) == (0.3, 0.0)  # closed at the upper limit: open is the lower one
    with pytest.raises(AssetError, match="outside its limits"):
        load_partnet(FIXTURE, closed={"joint_1": 0.5})


def test_resolve_folder_and_file():
    assert resolve_object(FIXTURE).joints == load_partnet(FIXTURE).joints
    plain = resolve_object(FIXTURE / "mobility.urdf")
    assert plain.source == "urdf" and [j.name for j in plain.joints] == ["joint_0", "joint_1", "joint_3"]


def test_category_names():
    assert category_name("StorageFurniture") == "storage_furniture"
    assert category_name("washing_machine") == "washing_machine"
    assert category_name("USB") == "usb"


# ----------------------------------------------------------------------------------------------
# clear errors


def test_missing_folder(tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere"):
        load_partnet(tmp_path / "nowhere")


def test_folder_without_mobility_urdf(copy):
    (copy / "mobility.urdf").unlink()
    with pytest.raises(FileNotFoundError, match=r"cab has no mobility.urdf \(found: meta.json"):
        load_partnet(copy)
    with pytest.raises(FileNotFoundError, match="no mobility.urdf"):
        resolve_object(copy)


def test_missing_urdf_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="gone.urdf"):
        load_urdf(tmp_path / "gone.urdf")


def test_malformed_xml_names_file_and_line(copy):
    u = copy / "mobility.urdf"
    lines = u.read_text().splitlines()
    lines[5] = lines[5].replace("</origin>", "").replace("/>", ">")  # an unclosed <origin> on line 6
    u.write_text("\n".join(lines) + "\n")
    with pytest.raises(AssetError, match=r"malformed URDF .*cab/mobility.urdf, line \d+"):
        load_partnet(copy)


def test_not_a_robot(tmp_path):
    f = tmp_path / "x.urdf"
    f.write_text("<world/>")
    with pytest.raises(AssetError, match="expected <robot>"):
        load_urdf(f)


def test_no_movable_joints(tmp_path):
    f = tmp_path / "static.urdf"
    f.write_text('<robot name="s"><link name="a"/><link name="b"/>'
                 '<joint name="j" type="fixed"><parent link="a"/><child link="b"/></joint></robot>')  # fmt: skip
    with pytest.raises(AssetError, match="static.urdf has no movable joint"):
        load_urdf(f)


def test_unknown_category(copy):
    (copy / "meta.json").write_text('{"model_cat": "Spaceship"}')
    with pytest.raises(AssetError, match="unknown category 'Spaceship'; valid: .*storage_furniture"):
        load_partnet(copy)
    assert load_partnet(copy, category="Refrigerator").category == "refrigerator"  # an override wins
    with pytest.raises(AssetError, match="unknown category 'Fridge'"):
        load_partnet(copy, category="Fridge")
    (copy / "meta.json").unlink()
    with pytest.raises(AssetError, match="no category"):
        load_partnet(copy)


def test_unknown_joint():
    with pytest.raises(KeyError, match="unknown joint 'joint_9'.*movable joints: joint_0, joint_1, joint_3"):
        load_partnet(FIXTURE, joints=["joint_9"])
    with pytest.raises(KeyError, match="joint_2"):  # a fixed joint is not a target
        load_partnet(FIXTURE, closed={"joint_2": 0.0})


def test_missing_mesh(copy):
    (copy / "textured_objs" / "original-3.obj").unlink()
    with pytest.raises(FileNotFoundError, match="original-3.obj"):
        load_partnet(copy)


def test_malformed_semantics(copy):
    (copy / "semantics.txt").write_text("link_0 hinge door\nlink_1\n")
    with pytest.raises(AssetError, match=r"semantics.txt, line 2"):
        load_partnet(copy)


# -- closed values of real objects: the pose the part is modelled in --------------------------


def test_rest_value_is_the_range_value_nearest_zero():
    from have.sim.partnet import rest_value

    assert rest_value(0.0, 1.4) == 0.0 and rest_value(-1.4, 0.0) == 0.0
    assert rest_value(-0.79, 0.92) == 0.0 and rest_value(-1.05, 2.02) == 0.0  # straddling 0: the rest pose
    assert rest_value(0.2, 1.5) == 0.2 and rest_value(-1.5, -0.2) == -0.2  # 0 outside: the nearer limit


def _straddling_cabinet(directory: Path, door: tuple[float, float], drawer: tuple[float, float]) -> Path:
    """The test cabinet (door and drawer closed at q = 0) with other joint limits."""
    from have.sim.fixtures import write_cabinet

    urdf = write_cabinet(directory).urdf
    text = urdf.read_text()
    assert 'lower="0.0" upper="1.4"' in text and 'lower="0" upper="0.3"' in text
    text = text.replace('lower="0.0" upper="1.4"', f'lower="{door[0]}" upper="{door[1]}"')
    urdf.write_text(text.replace('lower="0" upper="0.3"', f'lower="{drawer[0]}" upper="{drawer[1]}"'))
    return urdf


@pytest.mark.parametrize("door, drawer", [((-0.79, 0.92), (-0.1, 0.3)), ((-1.05, 2.02), (-0.2, 0.25))])
def test_joints_straddling_zero_close_at_zero_and_the_oracle_opens_them(tmp_path, door, drawer):
    """Ranges on both sides of 0 (a washing-machine door, a rotating window, a drawer that may be
    pushed in): closed at 0, where the parts are modelled, opening towards the farther limit; the
    ground-truth policy opens both from there."""
    from have.sim.config import EnvConfig
    from have.sim.oracle import run_oracle

    obj = load_urdf(_straddling_cabinet(tmp_path, door, drawer), category="storage")
    j = {x.name: x for x in obj.joints}
    assert (j["door_hinge"].closed, j["door_hinge"].open) == (0.0, door[1])
    assert (j["drawer_slide"].closed, j["drawer_slide"].open) == (0.0, drawer[1])
    episodes = run_oracle([obj], EnvConfig(points=512, image_size=96), steps=30, seed=0)
    assert {e["joint"]: e["success"] for e in episodes} == {"door_hinge": True, "drawer_slide": True}


def test_closed_at_the_upper_limit_is_found_and_closed_overrides(tmp_path):
    from have.sim.fixtures import write_cabinet

    upper = load_urdf(write_cabinet(tmp_path, closed_upper=True).urdf)  # door limits [-1.4, 0], modelled closed
    assert {(x.name, x.closed, x.open) for x in upper.joints} >= {("door_hinge", 0.0, -1.4)}
    obj = resolve_object(str(_straddling_cabinet(tmp_path / "s", (-0.79, 0.92), (-0.1, 0.3))),
                         closed={"door_hinge": -0.79})
    door = next(x for x in obj.joints if x.name == "door_hinge")
    assert (door.closed, door.open) == (-0.79, 0.92)
    with pytest.raises(AssetError, match="outside its limits"):
        resolve_object(str(tmp_path / "s" / "cabinet.urdf"), closed={"door_hinge": 1.5})
