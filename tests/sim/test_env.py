"""The suction environment: oracle, determinism, isolation, robustness, save/restore."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from have.config import ConfigError, parse, to_dict

from have.sim.articulated import (
    INVALID_ACTION,
    NO_CONTACT,
    NO_VISIBLE_PART,
    OK,
    SIM_UNSTABLE,
    ArticulatedEnv,
    EnvConfig,
)
from have.sim.camera import CameraConfig, Viewpoint
from have.sim.oracle import run_oracle


def _oracle_episode(env, steps=30):
    trace = []
    for _ in range(steps):
        res = env.oracle_step()
        trace.append(res)
        if res.success:
            break
    return trace


@pytest.mark.parametrize("joint", ["door_hinge", "drawer_slide"])
@pytest.mark.parametrize("viewpoint", ["fixed", "random"])
def test_oracle_opens_fixture(env, cabinet, joint, viewpoint):
    obs = env.reset(cabinet, joint, seed=1, viewpoint=viewpoint)
    assert obs.opened_fraction == 0.0
    trace = _oracle_episode(env)
    assert trace[-1].success, [r.opened_fraction for r in trace]
    assert len(trace) <= 30
    fractions = [r.opened_fraction for r in trace]
    assert all(b > a for a, b in zip(fractions, fractions[1:])), fractions
    assert all(r.reason == OK and r.contact and r.on_part for r in trace)
    # The oracle opens a 1.4 rad door in big steps, not by creeping.
    assert trace[0].progress > 0.1


def test_closed_upper_door_opens_towards_lower(env, cabinet_upper):
    env.reset(cabinet_upper, "door_hinge", seed=0, viewpoint="fixed")
    res = env.oracle_step()
    assert res.delta_q < -0.1  # q decreases from the upper limit 0 ...
    assert res.progress > 0.05  # ... which is opening
    trace = [res] + _oracle_episode(env, 29)
    assert trace[-1].success
    assert trace[-1].obs.q == pytest.approx(-1.4, abs=0.15)


def test_observation_contents(env, cabinet, cfg):
    obs = env.reset(cabinet, "door_hinge", seed=0, viewpoint="fixed")
    assert obs.points.shape == (cfg.points, 3) and obs.points.dtype == np.float32
    assert obs.link_ids.shape == (cfg.points,)
    assert set(np.unique(obs.link_ids)) <= {-1, 0, 1}
    np.testing.assert_array_equal(obs.part_mask, obs.link_ids == 0)
    assert obs.part_mask.any() and (~obs.part_mask).any()
    # Object points only: everything inside the cabinet's bounding box (+ a pixel of slack).
    lo, hi = np.array([-0.27, -0.31, -0.01]), np.array([0.21, 0.31, 0.81])
    assert np.all((obs.points >= lo) & (obs.points <= hi))
    # Fixed eval view: straight in front (on the -x side), 45 deg up.
    d = obs.eye - obs.target
    assert np.linalg.norm(d) == pytest.approx(2.8)
    assert d[0] < -1.9 and abs(d[1]) < 1e-9 and d[2] == pytest.approx(2.8 / np.sqrt(2))


def test_random_viewpoints_cover_the_configured_ranges():
    rng = np.random.default_rng(0)
    from have.sim.camera import sample_viewpoint

    cfg = CameraConfig()
    vps = [sample_viewpoint(rng, cfg) for _ in range(200)]
    az = np.array([v.azimuth_deg for v in vps])
    el = np.array([v.elevation_deg for v in vps])
    assert az.min() >= 30 and az.max() <= 150 and az.max() - az.min() > 100
    assert el.min() >= 30 and el.max() <= 60
    # azimuth 30 / 150: 60 deg to either side of the front, always on the front (-x) half.
    for v in (Viewpoint(2.8, 30, 45), Viewpoint(2.8, 150, 45)):
        assert v.eye(np.zeros(3))[0] < 0


def _episode_arrays(env, obj, joint, seed):
    obs = env.reset(obj, joint, seed=seed, viewpoint="random")
    out = [obs.points.copy(), obs.link_ids.copy()]
    rng = np.random.default_rng(1)
    for s in range(4):
        if s % 2:
            res = env.oracle_step()
        else:
            i = rng.integers(len(env.obs.points))
            res = env.step(env.obs.points[i], rng.normal(size=3))
        out += [res.obs.points.copy(), res.obs_flow.copy(), np.array([res.opened_fraction, res.delta_q])]
    return out


def _same(a, b):
    return len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))


def test_determinism_reset_and_step(cfg, cabinet, cabinet_upper):
    with ArticulatedEnv(cfg) as e1, ArticulatedEnv(cfg) as e2:
        a = _episode_arrays(e1, cabinet, "door_hinge", 7)
        _episode_arrays(e1, cabinet_upper, "drawer_slide", 3)  # reload another object in between
        b = _episode_arrays(e1, cabinet, "door_hinge", 7)
        c = _episode_arrays(e2, cabinet, "door_hinge", 7)
        d = _episode_arrays(e2, cabinet, "door_hinge", 8)
    assert _same(a, b) and _same(a, c)
    assert not np.array_equal(a[0], d[0])  # another seed, another view


def test_two_envs_do_not_interfere(cfg, cabinet):
    with ArticulatedEnv(cfg) as alone:
        alone.reset(cabinet, "drawer_slide", seed=2, viewpoint="fixed")
        ref = [alone.oracle_step().opened_fraction for _ in range(2)]
    with ArticulatedEnv(cfg) as e1, ArticulatedEnv(cfg) as e2:
        assert e1.client != e2.client
        e1.reset(cabinet, "drawer_slide", seed=2, viewpoint="fixed")
        e2.reset(cabinet, "door_hinge", seed=5, viewpoint="random")
        got = []
        for _ in range(2):
            e2.oracle_step()  # e2 acts in between: must not move e1's drawer
            got.append(e1.oracle_step().opened_fraction)
        assert e2.opened_fraction > 0.3
    assert got == ref


def test_close_disconnects(cfg, cabinet):
    env = ArticulatedEnv(cfg)
    client = env.client
    env.reset(cabinet, None, seed=0, viewpoint="fixed")
    env.close()
    assert not p.isConnected(physicsClientId=client)
    env.close()  # idempotent


def test_bad_actions_do_not_crash(env, cabinet):
    env.reset(cabinet, "door_hinge", seed=0, viewpoint="fixed")
    q0 = env.q
    # Point in empty space in front of the cabinet; the gripper backs away along -d.
    res = env.step(np.array([-1.0, 0.0, 0.4]), np.array([1.0, 0.0, 0.0]))
    assert not res.contact and res.reason == NO_CONTACT and res.attempts == 1
    # Far away, sweeping through nothing.
    res = env.step(np.array([5.0, 5.0, 5.0]), np.array([0.0, 0.0, 1.0]))
    assert not res.contact and res.reason == NO_CONTACT
    # Degenerate directions.
    res = env.step(np.array([-0.22, 0.2, 0.6]), np.zeros(3))
    assert not res.contact and res.reason == INVALID_ACTION
    res = env.step(np.array([np.nan, 0, 0]), np.array([1.0, 0, 0]))
    assert res.reason == INVALID_ACTION
    assert env.q == q0 and env.steps == 4
    assert np.all(res.obs_flow == 0)
    # The env still works afterwards.
    assert env.oracle_step().progress > 0.1


def test_top_k_tries_candidates_in_order(env, cabinet):
    env.reset(cabinet, "drawer_slide", seed=0, viewpoint="fixed")
    point, direction = env.gt_action()
    pts = np.stack([[-1.0, 0.0, 0.4], point, point])
    dirs = np.stack([[1.0, 0.0, 0.0], direction, direction])
    res = env.step(pts, dirs)
    assert res.contact and res.candidate == 1 and res.attempts == 2 and res.on_part
    assert res.progress > 0.3
    # Only cfg.top_k candidates are considered.
    env.cfg.top_k = 1
    res = env.step(pts, dirs)
    assert not res.contact and res.attempts == 1


def test_no_visible_part_is_a_failed_step(cabinet):
    # Camera behind the cabinet: the door is hidden by the body.
    cam = CameraConfig(fixed_azimuth_deg=270.0, fixed_elevation_deg=10.0)
    with ArticulatedEnv(EnvConfig(points=256, camera=cam)) as env:
        obs = env.reset(cabinet, "door_hinge", seed=0, viewpoint="fixed")
        assert obs.visible_part_pixels == 0 and not obs.part_mask.any()
        assert env.gt_action() is None
        res = env.oracle_step()
    assert res.reason == NO_VISIBLE_PART and not res.contact and not res.success
    assert res.step == 1


def test_unstable_physics_is_rolled_back(env, cabinet, monkeypatch):
    env.reset(cabinet, "door_hinge", seed=0, viewpoint="fixed")
    q0 = env.q
    gripper = env.gripper

    def explode(d_hat):  # stands in for a solver blow-up during the pull
        p.resetJointState(env.body, 0, 1e6, 0.0, physicsClientId=env.client)

    monkeypatch.setattr(gripper, "pull", explode)
    res = env.step(*env.gt_action())
    assert res.reason == SIM_UNSTABLE and not res.success
    assert env.q == q0 and res.obs is env.obs
    monkeypatch.undo()
    assert env.oracle_step().reason == OK


def test_hit_limit_and_clamp(env, cabinet):
    env.reset(cabinet, "drawer_slide", seed=0, viewpoint="fixed")
    results = _oracle_episode(env, 5)
    assert results[-1].success and results[-1].hit_limit
    assert not results[0].hit_limit
    assert 0.0 <= env.q <= 0.3


def test_save_restore_replays_bitwise(env, cabinet):
    env.reset(cabinet, "door_hinge", seed=3, viewpoint="random")
    env.oracle_step()
    state = env.save()
    a = env.oracle_step()
    env.restore(state)
    assert env.steps == 1 and env.obs is state.obs
    # A different action from the saved state, then back again.
    env.step(env.obs.points[0], np.array([0.0, 1.0, 0.0]))
    env.restore(state)
    b = env.oracle_step()
    env.discard(state)
    assert a.opened_fraction == b.opened_fraction
    assert np.array_equal(a.obs.points, b.obs.points)
    assert np.array_equal(a.obs_flow, b.obs_flow)
    with pytest.raises(ValueError):
        env.restore(state)


def test_start_fraction(env, cabinet):
    obs = env.reset(cabinet, "drawer_slide", seed=0, viewpoint="fixed", start_fraction=0.5)
    assert obs.q == pytest.approx(0.15) and obs.opened_fraction == pytest.approx(0.5)


def test_run_oracle_reports_episodes(cfg, cabinet, cabinet_upper):
    eps = run_oracle([cabinet, cabinet_upper], cfg, steps=30, seed=0)
    assert len(eps) == 4
    assert {(e["object"], e["joint"]) for e in eps} == {
        (o, j) for o in ("cabinet", "cabinet_upper") for j in ("door_hinge", "drawer_slide")
    }
    for e in eps:
        assert e["success"] and e["category"] == "storage"
        assert 1 <= e["steps_to_open"] <= e["steps"] <= 30
        assert e["final_opened_fraction"] >= 0.9
        assert sum(e["reasons"].values()) == e["steps"]
    # Same seed -> same report, whatever the object order.
    again = run_oracle([cabinet_upper, cabinet], cfg, steps=30, seed=0)
    key = lambda e: (e["object"], e["joint"])  # noqa: E731
    assert sorted(eps, key=key) == sorted(again, key=key)


def test_env_config_parses_strictly():
    base = to_dict(EnvConfig())
    cfg = parse(EnvConfig, {**base, "points": 256, "camera": {**base["camera"], "fov_deg": 35}}, "env")
    assert cfg.points == 256 and cfg.camera.fov_deg == 35.0 and cfg.suction.offset == 0.2
    with pytest.raises(ConfigError, match="env.camera.fovv"):
        parse(EnvConfig, {**base, "camera": {**base["camera"], "fovv": 1}}, "env")
    with pytest.raises(ConfigError, match="env.points"):
        parse(EnvConfig, {**base, "points": 1.5}, "env")
    with pytest.raises(ConfigError, match="radius_range"):
        parse(EnvConfig, {**base, "camera": {**base["camera"], "radius_range": "far"}}, "env")
    with pytest.raises(ConfigError, match="missing key env.top_k"):
        parse(EnvConfig, {k: v for k, v in base.items() if k != "top_k"}, "env")


_WALL_URDF = """<?xml version="1.0"?>
<robot name="wall">
  <link name="base">
    <inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
    <collision><origin xyz="{wall_x} 0 0"/><geometry><box size="{wall_t} 0.4 0.4"/></geometry></collision>
  </link>
  <joint name="flap" type="revolute"><parent link="base"/><child link="plate"/>
    <origin xyz="0 -0.15 0"/><axis xyz="0 0 1"/><limit lower="0" upper="1" effort="1" velocity="1"/>
  </joint>
  <link name="plate">
    <inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
    <collision><origin xyz="0 0.15 0"/><geometry><box size="0.02 0.3 0.3"/></geometry></collision>
  </link>
</robot>
"""


@pytest.mark.parametrize("wall_x, wall_t", [(0.1, 0.02), (0.2, 0.1)])  # behind / around the start
def test_approach_starts_in_the_free_gap(env, tmp_path, wall_x, wall_t):
    """An action whose nominal start g + 0.2 d lies behind (or inside) other geometry still
    reaches the part at g: the gripper starts in the free gap in front of g."""
    from have.sim.objects import ArticulatedObject, JointInfo

    urdf = tmp_path / "wall.urdf"
    urdf.write_text(_WALL_URDF.format(wall_x=wall_x, wall_t=wall_t))
    obj = ArticulatedObject("wall", "test", urdf, (JointInfo("flap", "plate", "revolute", 0, 1, 0, 1),))
    env.reset(obj, "flap", seed=0, viewpoint="fixed")
    g, d = np.array([0.01, 0.0, 0.0]), np.array([1.0, 0.0, 0.0])
    ct = env.gripper.approach(env.body, g, d)
    assert ct is not None and ct.link == 0
    assert np.allclose(ct.point, [0.01, 0.0, 0.0], atol=0.01)
    # Nothing in the way: the nominal start and tick count are unchanged (0.2 m - 2 cm gripper
    # half length = 108 ticks of 1/600 m).
    ct = env.gripper.approach(env.body, np.array([-0.01, 0.0, 0.0]), -d)
    assert ct.link == 0 and ct.ticks == 108


def test_env_config_round_trips_through_a_plain_dict():
    d = to_dict(EnvConfig())
    assert parse(EnvConfig, d, "env") == EnvConfig()
    assert d["suction"]["offset"] == 0.2 and d["suction"]["pull_steps"] == 100
    assert d["time_step"] == pytest.approx(1 / 240)
