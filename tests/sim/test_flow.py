"""GT 3DAF, GT observation flow and history-action transforms against PyBullet's own kinematics."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from have.sim import flow as F


def _link_pose(env, link: int) -> np.ndarray:
    """World-from-link (4, 4) straight from PyBullet (independent of env.link_poses)."""
    if link < 0:
        pos, orn = p.getBasePositionAndOrientation(env.body, physicsClientId=env.client)
    else:
        pos, orn = p.getLinkState(env.body, link, computeForwardKinematics=1,
                                  physicsClientId=env.client)[4:6]
    m = np.eye(4)
    m[:3, :3] = np.asarray(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
    m[:3, 3] = pos
    return m


def _finite_difference_flow(env, obs, eps=F.FLOW_EPS):
    """Move the target joint by eps towards open (resetJointState) and track each point in its
    link frame: the definition of the GT 3DAF, computed without any of have.sim.flow."""
    ji = env.joint
    j = env._joint_index[ji.name]
    sign = 1.0 if ji.open > ji.closed else -1.0
    links = np.unique(obs.link_ids)
    before = {l: _link_pose(env, l) for l in links}
    q = env.q
    p.resetJointState(env.body, j, q + sign * eps, 0.0, physicsClientId=env.client)
    after = {l: _link_pose(env, l) for l in links}
    p.resetJointState(env.body, j, q, 0.0, physicsClientId=env.client)
    disp = np.zeros((len(obs.points), 3))
    for l in links:
        m = obs.link_ids == l
        local = np.linalg.inv(before[l]) @ np.c_[obs.points[m], np.ones(m.sum())].T
        disp[m] = (after[l] @ local)[:3].T - obs.points[m]
    norms = np.linalg.norm(disp, axis=1)
    return disp / norms.max()


@pytest.mark.parametrize("obj_name", ["cabinet", "cabinet_upper"])
@pytest.mark.parametrize("joint", ["door_hinge", "drawer_slide"])
@pytest.mark.parametrize("start", [0.0, 0.6])
def test_gt_flow_matches_finite_difference(env, request, obj_name, joint, start):
    obj = request.getfixturevalue(obj_name)
    obs = env.reset(obj, joint, seed=4, viewpoint="random", start_fraction=start)
    flow = env.gt_flow()
    fd = _finite_difference_flow(env, obs)
    assert flow.shape == obs.points.shape and flow.dtype == np.float32
    np.testing.assert_allclose(flow, fd, atol=1e-5)
    norms = np.linalg.norm(flow, axis=1)
    assert norms.max() == pytest.approx(1.0, abs=1e-6)
    assert np.all(norms[~obs.part_mask] == 0) and np.all(norms[obs.part_mask] > 0)


@pytest.mark.parametrize("obj_name", ["cabinet", "cabinet_upper"])
def test_gt_flow_points_outwards_when_closed(env, request, obj_name):
    """At the closed state both doors (closed=lower and closed=upper) swing out towards -x."""
    env.reset(request.getfixturevalue(obj_name), "door_hinge", seed=0, viewpoint="fixed")
    point, direction = env.gt_action()
    assert direction[0] < -0.95 and np.linalg.norm(direction) == pytest.approx(1.0)
    # The GT point is on the free edge (far from the hinge at y = -0.3), on the door.
    assert point[1] > 0.15
    assert env.link_of_point(point, env.obs) == 0


def test_gt_flow_all_joints(env, cabinet):
    obs = env.reset(cabinet, "door_hinge", seed=0, viewpoint="fixed")
    both = env.gt_flow(joints="all")
    moving = np.linalg.norm(both, axis=1) > 0
    np.testing.assert_array_equal(moving, obs.link_ids >= 0)


def test_observation_flow_matches_link_motion(env, cabinet):
    obs0 = env.reset(cabinet, "door_hinge", seed=2, viewpoint="random")
    res = env.oracle_step()
    assert res.delta_q > 0.1
    flow = res.obs_flow
    assert flow.shape == obs0.points.shape
    # Independent check: rotate the door points about the hinge line by delta_q.
    origin = np.array([-0.2, -0.3, 0.6])
    rot = F.rotation_about(np.array([0.0, 0.0, 1.0]), res.delta_q)
    door = obs0.link_ids == 0
    expected = (obs0.points[door] - origin) @ rot.T + origin - obs0.points[door]
    np.testing.assert_allclose(flow[door], expected, atol=1e-5)
    assert np.all(flow[obs0.link_ids == -1] == 0)
    assert np.all(flow[obs0.link_ids == 1] == 0)  # the drawer did not move


def test_observation_flow_prismatic(env, cabinet):
    obs0 = env.reset(cabinet, "drawer_slide", seed=2, viewpoint="fixed")
    res = env.oracle_step()
    drawer = obs0.link_ids == 1
    np.testing.assert_allclose(res.obs_flow[drawer], [[-res.delta_q, 0, 0]] * drawer.sum(), atol=1e-6)


def test_transformed_history_action_stays_on_the_link_point(env, cabinet):
    obs0 = env.reset(cabinet, "door_hinge", seed=5, viewpoint="random")
    point, direction = env.gt_action()
    link = env.link_of_point(point, obs0)
    local_then = np.linalg.inv(_link_pose(env, link)) @ np.r_[point, 1.0]
    dir_then = _link_pose(env, link)[:3, :3].T @ direction
    for _ in range(3):
        env.oracle_step()
    assert env.opened_fraction > 0.4
    new_point, new_dir = env.transform_action(point, direction, obs0)
    now = _link_pose(env, link)
    np.testing.assert_allclose(np.linalg.inv(now) @ np.r_[new_point, 1.0], local_then, atol=1e-6)
    np.testing.assert_allclose(now[:3, :3].T @ new_dir, dir_then, atol=1e-6)
    assert np.linalg.norm(new_point - point) > 0.1  # it really moved
    # Same answer from the raw pose array + explicit link.
    p2, d2 = env.transform_action(point, direction, obs0.link_poses, link=link)
    np.testing.assert_allclose(p2, new_point)
    # A base point does not move.
    base_pt = obs0.points[obs0.link_ids == -1][0]
    bp, _ = env.transform_action(base_pt, direction, obs0)
    np.testing.assert_allclose(bp, base_pt, atol=1e-6)


def test_relative_poses_and_move_with_links_are_consistent():
    rng = np.random.default_rng(0)
    def rand_pose():
        q = rng.normal(size=4)
        return F.pose_matrix(rng.normal(size=3), q / np.linalg.norm(q))
    a = np.stack([rand_pose() for _ in range(3)])
    b = np.stack([rand_pose() for _ in range(3)])
    pts = rng.normal(size=(10, 3))
    ids = rng.integers(-1, 2, size=10)
    moved = F.move_with_links(pts, ids, a, b)
    for i in range(10):
        local = np.linalg.inv(a[ids[i] + 1]) @ np.r_[pts[i], 1]
        np.testing.assert_allclose(moved[i], (b[ids[i] + 1] @ local)[:3], atol=1e-9)
    np.testing.assert_allclose(F.move_with_links(pts, ids, a, a), pts, atol=1e-9)
    assert np.all(F.normalize_flow(np.zeros((4, 3))) == 0)
