"""The robosuite tasks, their scripts and the demo file (have.hier.tasks, scripted, demos).

Real robosuite envs (no rendering); one env per task for the module (building one takes seconds)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

pytest.importorskip("robosuite")

from have.hier.config import HIER_TASKS, HierDemosConfig  # noqa: E402
from have.hier.demos import SCHEMA, DemoJob, build_demos, read_demos, run_demo_job, task_clouds, write_demos  # noqa: E402
from have.hier.scripted import YAW_RANGE, plan_needle_yaws, plan_nut_yaws, run_script  # noqa: E402
from have.hier.tasks import TASKS, make_task  # noqa: E402
from have.executor import ExecutorConfig  # noqa: E402

CFG = HierDemosConfig(episodes=2, max_attempts=6, max_steps=800, scene_points=64, gripper_points=32)
SERIAL = ExecutorConfig(workers=1)


@pytest.fixture(scope="module")
def envs():
    return {t: make_task(t) for t in HIER_TASKS}


def _state(env) -> np.ndarray:
    return np.asarray(env.sim.get_state().flatten())


def test_the_registry_is_the_configured_task_list():
    assert tuple(TASKS) == HIER_TASKS
    dvc = yaml.safe_load((Path(__file__).resolve().parents[2] / "dvc.yaml").read_text())
    assert tuple(next(v["hier_tasks"] for v in dvc["vars"] if "hier_tasks" in v)) == HIER_TASKS
    with pytest.raises(KeyError, match="unknown hierarchical task 'square'"):
        make_task("square")


@pytest.mark.parametrize("task", HIER_TASKS)
def test_reset_is_reproducible_for_a_seed(envs, task):
    env = envs[task]
    env.reset(3)
    first = _state(env)[1:]  # without the time
    env.reset(4)
    other = _state(env)[1:]
    env.reset(3)
    assert np.array_equal(_state(env)[1:], first)
    assert not np.allclose(other, first)  # placements and robot noise do depend on the seed


def test_square_d2_places_the_peg_away_from_the_nut_within_the_ranges(envs):
    env = envs["square_d2"]
    for seed in range(5):
        env.reset(seed)
        nut = env.sim.data.body_xpos[env.obj_body_id["SquareNut"]][:2]
        peg = env.sim.data.body_xpos[env.peg1_body_id][:2]
        assert np.linalg.norm(nut - peg) >= 0.15 - 1e-6
        assert env.PEG_X[0] - 1e-6 <= peg[0] <= env.PEG_X[1] + 1e-6 and env.PEG_Y[0] - 1e-6 <= peg[1] <= env.PEG_Y[1] + 1e-6
        assert not env.success()


def test_yaw_plans_stay_in_range_and_match_the_peg():
    for nut in np.linspace(-np.pi, np.pi, 13):
        for peg in np.linspace(0, np.pi / 2, 4):
            g, p = plan_nut_yaws(nut, peg)
            assert YAW_RANGE[0] <= g <= YAW_RANGE[1] and YAW_RANGE[0] <= p <= YAW_RANGE[1]
            assert np.isclose(np.cos(2 * (g - nut)), 1.0)  # fingers across the handle: grasp = nut yaw mod pi
            final_nut = nut + (p - g)
            assert np.isclose(np.cos(4 * (final_nut - peg)), 1.0, atol=1e-6)  # square: mod pi / 2
        g, p = plan_nut_yaws(nut, None)  # round peg: the handle ends on the robot's side
        assert np.cos(nut + p - g) < 0.5
        g, p, side = plan_needle_yaws(nut, 0.7)
        assert YAW_RANGE[0] <= p <= YAW_RANGE[1] and side in (1.0, -1.0)


@pytest.mark.parametrize("task,seeds", [("square_d2", (0, 1)), ("nut_assembly_d0", (2,)), ("threading_d2", (0, 1))])
def test_the_script_succeeds_and_success_waits_for_the_release(envs, task, seeds):
    env = envs[task]
    for seed in seeds:
        env.reset(seed)
        held_on_peg = []

        def on_step(action):
            if task != "threading_d2" and action[6] > 0:  # closed: whatever the nut's position, no success yet
                held_on_peg.append(env.success())

        result = run_script(env, on_step)
        assert result.success, (task, seed, result)
        assert not any(held_on_peg)
    if task != "threading_d2":
        # robosuite's own check fires while the (last) nut is still held; ours does not
        env.reset(seeds[0])
        fired_while_held = []
        last = env.nuts[env.nut_id if task == "square_d2" else 1]  # nut assembly: the round nut goes second

        def watch(action):
            if action[6] > 0 and env.gripper_touches(last):
                fired_while_held.append(bool(env._check_success()) and not env.success())

        run_script(env, watch)
        assert any(fired_while_held)


def test_demo_file_round_trip_and_schema(tmp_path, envs):
    demos, summary = build_demos("threading_d2", CFG, SERIAL)
    assert len(demos) == 2 and summary["demos"] == 2 and summary["attempts"] >= 2
    again = run_demo_job(DemoJob("threading_d2", 0, CFG))
    if again is not None:  # attempt 0 succeeded: the same episode, step for step
        assert np.array_equal(again.actions, demos[0].actions) and np.array_equal(again.states, demos[0].states)
    clouds = task_clouds(envs["threading_d2"], CFG)
    path = tmp_path / "threading_d2.hdf5"
    write_demos(path, "threading_d2", demos, clouds, CFG)
    back, attrs = read_demos(path)
    assert attrs["schema"] == SCHEMA and attrs["total"] == sum(len(d.actions) for d in demos)
    for a, b in zip(back, demos):
        assert np.array_equal(a.scene_points, b.scene_points) and np.array_equal(a.actions, b.actions)
    with h5py.File(path) as f:
        e = f["data/demo_0"]
        T = e.attrs["num_samples"]
        assert e["obs/scene_points"].shape == (T, 64, 3) and e["obs/gripper_points"].shape == (T, 32, 3)
        frames, target = e["subgoal/frames"][()], e["subgoal/target"][()]
        assert frames[-1] == T - 1 and (np.diff(frames) > 0).all() and len(frames) >= 2  # grasp, end
        assert (target > np.arange(T))[:-1].all() and target[-1] == T - 1
        # the recorded clouds are the stored local points moved by the geom poses of the recorded states
        env = envs["threading_d2"]
        env.sim.set_state_from_flattened(e["states"][5])
        env.sim.forward()
        assert np.allclose(clouds[1].world(env.sim.data._data), e["obs/gripper_points"][5], atol=1e-5)
        assert np.array_equal(f["meta/scene_local"][()], clouds[0].local)
    with pytest.raises(FileNotFoundError, match="hier_demos"):
        read_demos(tmp_path / "missing.hdf5")


def test_too_few_successes_fail_naming_the_param():
    cfg = dataclasses.replace(CFG, episodes=1, max_attempts=1, max_steps=50)  # 50 steps: no script finishes
    with pytest.raises(RuntimeError, match="hier.demos.max_attempts"):
        build_demos("square_d2", cfg, SERIAL)


def test_episodes_of_every_policy_run_and_report(tmp_path, envs):
    import torch

    from have.eval.hier_eval import HierEpisodeJob, run_hier_episode
    from have.hier.config import HierEvalConfig
    from have.models.chunk_policy import ChunkPolicy
    from have.models.configs import ChunkPolicyConfig, SubgoalConfig, SubgoalVerifierConfig
    from have.models.subgoal import SubgoalGenerator, SubgoalVerifier
    from have.train.hier_train import load_hier_models, point_subsets, save_hier_models

    torch.manual_seed(0)  # random-init models: the loop, not their skill, is tested here
    gen = SubgoalGenerator(SubgoalConfig(scene_points=32, gripper_points=16, feat_dim=16, hidden=16, depth=1, heads=2,
                                         diffusion_steps=30, sample_steps=2))
    ver = SubgoalVerifier(SubgoalVerifierConfig(scene_points=32, gripper_points=16, width=16, hidden=16))
    low = ChunkPolicy(ChunkPolicyConfig(scene_points=32, gripper_points=16, width=16, hidden=16, depth=1, horizon=4,
                                        action_steps=3, diffusion_steps=30, sample_steps=2))
    idx = point_subsets("threading_d2", 32, 16, CFG.scene_points, CFG.gripper_points)
    save_hier_models(tmp_path / "models.pt", "threading_d2", 0,
                     {"generator": (gen, idx), "verifier": (ver, idx), "low_level": (low, idx)})
    assert load_hier_models(tmp_path / "models.pt").generator_idx[1].tolist() == idx[1].tolist()
    ev = HierEvalConfig(episodes=1, samples=3, max_subgoals=2, max_steps=120)
    rows = {p: run_hier_episode(HierEpisodeJob("threading_d2", p, 0, 0, str(tmp_path / "models.pt"), CFG, ev))
            for p in ("tax3d", "tax3d_verifier", "oracle_subgoals")}
    # the DP3-like low level: a decision (a chunk of action_steps actions) until max_steps
    short = dataclasses.replace(ev, max_steps=10)
    dp3 = run_hier_episode(HierEpisodeJob("threading_d2", "tax3d_verifier_dp3", 0, 0, str(tmp_path / "models.pt"), CFG, short))
    assert dp3["steps"] == 10 and dp3["decisions"] == 4 and [len(s) for s in dp3["scores"]] == [3] * 4
    assert [len(s) for s in rows["tax3d_verifier"]["scores"]] == [3] * rows["tax3d_verifier"]["decisions"]
    assert rows["tax3d"]["scores"] == [[]] * rows["tax3d"]["decisions"]
    assert all(1 <= r["decisions"] <= 2 and 0 < r["steps"] <= 120 + 8 for r in rows.values())
    # the same initial state for every policy: the episode's reset seed does not depend on the policy
    jobs = [HierEpisodeJob("threading_d2", p, 0, 0, "", CFG, ev) for p in ("tax3d", "oracle_subgoals")]
    assert jobs[0].reset_seed == jobs[1].reset_seed
