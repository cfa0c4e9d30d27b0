"""Point clouds from geom poses and sub-goal labels (have.hier.clouds, have.hier.demos), on hand-made inputs."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from have.hier.clouds import GeomCloud, body_geoms, sample_geom_surface
from have.hier.demos import critical_frames, subgoal_targets

# one body of every primitive type, each geom offset and turned inside its body, the body free
XML = """
<mujoco>
  <asset><mesh name="tet" vertex="0 0 0  0.1 0 0  0 0.1 0  0 0 0.1"/></asset>
  <worldbody>
    <body name="thing" pos="0.3 -0.2 0.5" quat="0.9 0.1 0.3 0.2">
      <freejoint/>
      <geom name="box" type="box" size="0.05 0.02 0.01" pos="0.1 0 0" quat="0.8 0 0.6 0"/>
      <geom name="ball" type="sphere" size="0.03" pos="0 0.1 0"/>
      <geom name="pill" type="capsule" size="0.01 0.04" pos="0 0 0.1" quat="0.7 0.7 0 0"/>
      <geom name="can" type="cylinder" size="0.02 0.03" pos="-0.1 0 0"/>
      <body name="child" pos="0 0 -0.1"><geom name="tet" type="mesh" mesh="tet"/></body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def scene():
    model = mujoco.MjModel.from_xml_string(XML)
    data = mujoco.MjData(model)
    data.qvel[:] = [0.2, -0.1, 0.3, 1.0, -2.0, 0.5]
    for _ in range(50):  # a free fall with spin: every geom moves and turns
        mujoco.mj_step(model, data)
    mujoco.mj_forward(model, data)
    return model, data


def _gid(model, name):
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)


def test_points_lie_on_each_primitive_surface(scene):
    model, _ = scene
    rng = np.random.default_rng(0)
    box = sample_geom_surface(model, _gid(model, "box"), 500, rng) / model.geom_size[_gid(model, "box")]
    assert np.allclose(np.abs(box).max(1), 1.0) and (np.abs(box) <= 1 + 1e-9).all()
    ball = sample_geom_surface(model, _gid(model, "ball"), 500, rng)
    assert np.allclose(np.linalg.norm(ball, axis=1), 0.03)
    can = sample_geom_surface(model, _gid(model, "can"), 2000, rng)
    r, z = np.linalg.norm(can[:, :2], axis=1), can[:, 2]
    assert (np.isclose(r, 0.02) | np.isclose(np.abs(z), 0.03)).all() and (r <= 0.02 + 1e-9).all()
    pill = sample_geom_surface(model, _gid(model, "pill"), 2000, rng)
    axial = np.clip(pill[:, 2], -0.04, 0.04)  # distance to the capsule's segment is its radius
    assert np.allclose(np.linalg.norm(pill - np.c_[np.zeros((2000, 2)), axial], axis=1), 0.01)


def test_mesh_points_lie_on_its_faces(scene):
    model, _ = scene
    pts = sample_geom_surface(model, _gid(model, "tet"), 1000, np.random.default_rng(1))
    verts = model.mesh_vert[: model.mesh_vertnum[0]]
    lo, hi = verts.min(0), verts.max(0)
    assert (pts >= lo - 1e-9).all() and (pts <= hi + 1e-9).all()
    # each point is on one face's plane: the tetrahedron's four planes through its (recentred) vertices
    faces = verts[model.mesh_face[: model.mesh_facenum[0]]]
    normal = np.cross(faces[:, 1] - faces[:, 0], faces[:, 2] - faces[:, 0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    dist = np.abs(np.einsum("fi,pi->pf", normal, pts) - np.einsum("fi,fi->f", normal, faces[:, 0]))
    assert np.allclose(dist.min(1), 0.0, atol=1e-7)  # float32 vertices


def test_world_points_follow_mujocos_geom_poses(scene):
    model, data = scene
    geoms = body_geoms(model, ["thing"])
    assert {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in geoms} == {"box", "ball", "pill", "can", "tet"}
    cloud = GeomCloud.sample(model, geoms, 400, seed=0)
    world = cloud.world(data)
    assert world.shape == (400, 3) and set(np.unique(cloud.geom)) == set(geoms)
    # against MuJoCo's own transform of each geom's frame: a point at the geom origin lands on geom_xpos,
    # and the distances between a geom's points are kept (a rigid motion)
    for g in geoms:
        m = cloud.geom == g
        expected = data.geom_xpos[g] + cloud.local[m] @ data.geom_xmat[g].reshape(3, 3).T
        assert np.allclose(world[m], expected, atol=1e-6)
        d_local = np.linalg.norm(cloud.local[m][:, None] - cloud.local[m][None], axis=-1)
        d_world = np.linalg.norm(world[m][:, None] - world[m][None], axis=-1)
        assert np.allclose(d_local, d_world, atol=1e-5)
    # the box's points are on the box MuJoCo placed: inside its half sizes in its world frame
    b = _gid(model, "box")
    rel = (world[cloud.geom == b] - data.geom_xpos[b]) @ data.geom_xmat[b].reshape(3, 3)
    assert np.allclose(np.abs(rel / model.geom_size[b]).max(1), 1.0, atol=1e-4)


def test_cloud_is_fixed_by_its_seed_and_covers_every_geom(scene):
    model, _ = scene
    geoms = body_geoms(model, ["thing"])
    a, b = GeomCloud.sample(model, geoms, 64, seed=3), GeomCloud.sample(model, geoms, 64, seed=3)
    assert np.array_equal(a.local, b.local) and np.array_equal(a.geom, b.geom)
    assert not np.array_equal(a.local, GeomCloud.sample(model, geoms, 64, seed=4).local)
    with pytest.raises(ValueError, match="at least one per geom"):
        GeomCloud.sample(model, geoms, 3, seed=0)
    with pytest.raises(KeyError, match="no body 'nope'"):
        body_geoms(model, ["nope"])


def test_critical_frames_and_subgoal_targets_of_a_hand_made_trajectory():
    # open 0-3, closed 4-8 (grasp at 4), open 9-11 (release at 9): frames 4, 9 and the last, 11
    closed = np.array([0, 0, 0, 0, 1, 1, 1, 1, 1, 0, 0, 0], bool)
    frames = critical_frames(closed)
    assert frames.tolist() == [4, 9, 11]
    target = subgoal_targets(frames, len(closed))
    assert target.tolist() == [4, 4, 4, 4, 9, 9, 9, 9, 9, 11, 11, 11]
    # a switch at the last step is one frame, not two; no switch at all: the end only
    assert critical_frames(np.array([0, 0, 1], bool)).tolist() == [2]
    assert critical_frames(np.zeros(5, bool)).tolist() == [4]
    assert subgoal_targets(np.array([4]), 5).tolist() == [4] * 5
    with pytest.raises(ValueError, match="non-empty"):
        critical_frames(np.zeros(0, bool))
    # denser sub-goals (hier.train.subgoal_every): every 3rd step too, a switch kept where it falls
    assert critical_frames(closed, every=3).tolist() == [3, 4, 6, 9, 11]
    assert subgoal_targets(critical_frames(closed, every=3), len(closed)).tolist() == [3, 3, 3, 4, 6, 6, 9, 9, 9, 11, 11, 11]
