"""Scripted demonstrations of the hierarchical tasks, their sub-goals, and the demo HDF5 file.

A demo is one successful scripted episode (:mod:`have.hier.scripted`), recorded at every control
step before the action is applied. Sub-goals (docs/hierarchical.md, "Sub-goals"): the *critical
frames* are the steps where the commanded gripper switches between open and closed, plus the last
step; every step t is labelled with the gripper cloud at the first critical frame after t (the last
step with its own).

File layout (one file per task; robomimic's layout where it has one, our additions marked *)::

    data/                     attrs: task, schema ("have.hier.demos/1"), total (steps of all demos),
                                     env_args (JSON: task and controller), params (JSON: hier.demos)
    data/demo_<i>/            attrs: num_samples (T), seed (the env reset seed), script_steps
        actions               float32 (T, 7)   OSC_POSE delta: dx dy dz (x 0.05 m), axis-angle (x 0.5 rad), gripper -1 open / +1 closed
        states                float64 (T, S)   MuJoCo state [time, qpos, qvel] (env.sim.get_state().flatten())
        obs/scene_points*     float32 (T, Ps, 3) task objects' points, world frame (have.hier.clouds)
        obs/gripper_points*   float32 (T, Pg, 3) hand and finger points, world frame
        obs/gripper_closed*   bool    (T,)     commanded gripper state (action[:, 6] > 0)
        obs/robot0_eef_pos    float32 (T, 3)   grip site position
        obs/robot0_eef_quat   float32 (T, 4)   grip site orientation (x, y, z, w)
        subgoal/frames*       int64   (C,)     critical frames, increasing, the last = T - 1
        subgoal/target*       int64   (T,)     the critical frame each step is labelled with
    meta/*                    scene_local (Ps, 3), scene_geom (Ps,), gripper_local (Pg, 3),
                              gripper_geom (Pg,): every cloud point in its geom's frame and its geom
                              id (the same points in every frame of every demo)
    mask/train, mask/valid    demo names of the train / validation split (robomimic's filter keys)

Point i of a cloud is the same material point in every frame, so the sub-goal displacement of step
t is ``gripper_points[target[t]] - gripper_points[t]`` point by point.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Sequence

import h5py
import mujoco
import numpy as np

from have.executor import derive_seed
from have.hier.clouds import GeomCloud, body_geoms
from have.hier.config import HierDemosConfig

__all__ = ["SCHEMA", "Demo", "DemoJob", "critical_frames", "subgoal_targets", "task_clouds", "record_demo",
           "run_demo_job", "write_demos", "read_demos", "split_names"]

SCHEMA = "have.hier.demos/1"
VALID_EVERY = 5  # every 5th demo (by index) goes to mask/valid


def critical_frames(closed: np.ndarray, every: int = 0) -> np.ndarray:
    """(C,) the steps t > 0 where ``closed[t] != closed[t - 1]``, with ``every`` > 0 also every
    that many steps, then the last step. closed: (T,) bool, T >= 1."""
    closed = np.asarray(closed, bool)
    if closed.ndim != 1 or len(closed) == 0:
        raise ValueError(f"closed must be a non-empty 1-d array, got shape {closed.shape}")
    switches = np.flatnonzero(closed[1:] != closed[:-1]) + 1
    last = len(closed) - 1
    dense = np.arange(every, last, every) if every > 0 else np.zeros(0, np.int64)
    return np.unique(np.r_[switches, dense, last]).astype(np.int64)


def subgoal_targets(frames: np.ndarray, length: int) -> np.ndarray:
    """(T,) for each step t the first critical frame after t (the last step: itself)."""
    t = np.arange(length)
    k = np.searchsorted(frames, t, side="right")  # first frame > t
    return frames[np.minimum(k, len(frames) - 1)].astype(np.int64)


@dataclass
class Demo:
    """One recorded episode; shapes as in the module doc."""

    seed: int
    actions: np.ndarray
    states: np.ndarray
    scene_points: np.ndarray
    gripper_points: np.ndarray
    eef_pos: np.ndarray
    eef_quat: np.ndarray

    @property
    def gripper_closed(self) -> np.ndarray:
        return self.actions[:, 6] > 0

    @property
    def frames(self) -> np.ndarray:
        return critical_frames(self.gripper_closed)

    @property
    def targets(self) -> np.ndarray:
        return subgoal_targets(self.frames, len(self.actions))


def task_clouds(env, cfg: HierDemosConfig) -> tuple[GeomCloud, GeomCloud]:
    """The scene and gripper clouds of ``env``'s task: drawn once from the task's own seed."""
    model = env.sim.model._model
    scene = GeomCloud.sample(model, body_geoms(model, env.scene_bodies, group=0), cfg.scene_points,
                             derive_seed(cfg.seed, env.name, "scene_cloud", bits=32))
    gripper = GeomCloud.sample(model, body_geoms(model, env.gripper_bodies, group=1), cfg.gripper_points,
                               derive_seed(cfg.seed, env.name, "gripper_cloud", bits=32))
    return scene, gripper


def record_demo(env, seed: int, cfg: HierDemosConfig, clouds: tuple[GeomCloud, GeomCloud]) -> Demo | None:
    """Reset ``env`` for ``seed``, run its script recording every step; the demo if it succeeded."""
    from have.hier.scripted import eef_pose, run_script
    from scipy.spatial.transform import Rotation

    env.reset(seed)
    scene, gripper = clouds
    model, data = env.sim.model._model, env.sim.data._data
    rec: dict[str, list] = {k: [] for k in ("actions", "states", "scene", "gripper", "pos", "quat")}

    def on_step(action: np.ndarray) -> None:
        # after a physics step the geom poses are those before its integration; bring them to the qpos
        # that `states` records (kinematics only: the dynamics are untouched)
        mujoco.mj_kinematics(model, data)
        pos, rot = eef_pose(env)
        rec["actions"].append(action.astype(np.float32))
        rec["states"].append(np.asarray(env.sim.get_state().flatten(), np.float64))
        rec["scene"].append(scene.world(data))
        rec["gripper"].append(gripper.world(data))
        rec["pos"].append(pos.astype(np.float32))
        rec["quat"].append(Rotation.from_matrix(rot).as_quat().astype(np.float32))

    result = run_script(env, on_step, max_steps=cfg.max_steps)
    if not result.success or not rec["actions"]:
        return None
    return Demo(seed, np.stack(rec["actions"]), np.stack(rec["states"]), np.stack(rec["scene"]),
                np.stack(rec["gripper"]), np.stack(rec["pos"]), np.stack(rec["quat"]))


@dataclass(frozen=True)
class DemoJob:
    """One scripted attempt (an executor item)."""

    task: str
    attempt: int
    cfg: HierDemosConfig

    @property
    def seed(self) -> int:
        return derive_seed(self.cfg.seed, self.task, self.attempt, bits=31)


_ENVS: dict[str, object] = {}  # per worker process: one env per task (building one takes seconds)


def run_demo_job(job: DemoJob) -> Demo | None:
    """The demo of one attempt, or None when the script failed. Pure in ``job``: every episode
    resets the env (robot noise, placements) from its own seed."""
    from have.hier.tasks import make_task

    if job.task not in _ENVS:
        _ENVS[job.task] = make_task(job.task)
    env = _ENVS[job.task]
    return record_demo(env, job.seed, job.cfg, task_clouds(env, job.cfg))


def split_names(n: int) -> tuple[list[str], list[str]]:
    """(train, valid) demo names of a file with ``n`` demos: every VALID_EVERY-th is valid."""
    names = [f"demo_{i}" for i in range(n)]
    valid = names[VALID_EVERY - 1::VALID_EVERY] if n >= VALID_EVERY else []
    return [x for x in names if x not in valid], valid


def write_demos(path: str | Path, task: str, demos: Sequence[Demo], clouds: tuple[GeomCloud, GeomCloud],
                cfg: HierDemosConfig) -> None:
    """Write the demo file atomically (a temporary file, then a rename)."""
    from have.io import atomic_path

    scene, gripper = clouds
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            g = f.create_group("data")
            g.attrs.update(task=task, schema=SCHEMA, total=int(sum(len(d.actions) for d in demos)),
                           env_args=json.dumps({"task": task, "controller": "BASIC", "control_freq": 20}),
                           params=json.dumps(asdict(cfg)))
            for i, d in enumerate(demos):
                e = g.create_group(f"demo_{i}")
                e.attrs.update(num_samples=len(d.actions), seed=int(d.seed))
                e.create_dataset("actions", data=d.actions)
                e.create_dataset("states", data=d.states, compression="gzip")
                o = e.create_group("obs")
                o.create_dataset("scene_points", data=d.scene_points, compression="gzip", shuffle=True)
                o.create_dataset("gripper_points", data=d.gripper_points, compression="gzip", shuffle=True)
                o.create_dataset("gripper_closed", data=d.gripper_closed)
                o.create_dataset("robot0_eef_pos", data=d.eef_pos)
                o.create_dataset("robot0_eef_quat", data=d.eef_quat)
                s = e.create_group("subgoal")
                s.create_dataset("frames", data=d.frames)
                s.create_dataset("target", data=d.targets)
            m = f.create_group("meta")
            m.create_dataset("scene_local", data=scene.local)
            m.create_dataset("scene_geom", data=scene.geom)
            m.create_dataset("gripper_local", data=gripper.local)
            m.create_dataset("gripper_geom", data=gripper.geom)
            train, valid = split_names(len(demos))
            mask = f.create_group("mask")
            mask.create_dataset("train", data=np.array(train, dtype="S"))
            mask.create_dataset("valid", data=np.array(valid, dtype="S"))


def read_demos(path: str | Path, split: str | None = None) -> tuple[list[Demo], dict]:
    """(demos, data attrs) of a demo file; ``split`` "train" / "valid" keeps that mask's demos."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"demo file not found: {path} (dvc repro hier_demos@<task> builds it)")
    with h5py.File(path, "r") as f:
        if "data" not in f or f["data"].attrs.get("schema") != SCHEMA:
            raise ValueError(f"{path}: not a {SCHEMA} demo file")
        attrs = dict(f["data"].attrs)
        names = sorted(f["data"], key=lambda n: int(n.split("_")[1]))
        if split is not None:
            if split not in f["mask"]:
                raise KeyError(f"{path}: no split {split!r}; valid: {', '.join(f['mask'])}")
            keep = {n.decode() for n in f["mask"][split][()]}
            names = [n for n in names if n in keep]
        demos = []
        for n in names:
            e = f["data"][n]
            demos.append(Demo(int(e.attrs["seed"]), e["actions"][()], e["states"][()], e["obs/scene_points"][()],
                              e["obs/gripper_points"][()], e["obs/robot0_eef_pos"][()], e["obs/robot0_eef_quat"][()]))
    return demos, attrs


def build_demos(task: str, cfg: HierDemosConfig, executor) -> tuple[list[Demo], dict]:
    """The first ``cfg.episodes`` successful attempts of ``task`` (by attempt index, so the file does
    not depend on the worker count), run through the executor in rounds of the attempts still
    needed. Returns (demos, summary); raises RuntimeError when ``max_attempts`` do not suffice."""
    from have.executor import map_tasks

    done: dict[int, Demo | None] = {}
    while True:
        wins = [a for a in sorted(done) if done[a] is not None]
        if len(wins) >= cfg.episodes:
            break
        start = len(done)
        if start >= cfg.max_attempts:
            raise RuntimeError(f"hier_demos@{task}: {len(wins)} of {start} scripted attempts succeeded, fewer than "
                               f"hier.demos.episodes = {cfg.episodes}; raise hier.demos.max_attempts")
        n = min(cfg.max_attempts - start, cfg.episodes - len(wins))
        jobs = [DemoJob(task, a, cfg) for a in range(start, start + n)]
        for job, demo in zip(jobs, map_tasks(run_demo_job, jobs, executor, desc=f"demos {task}")):
            done[job.attempt] = demo
    keep = [done[a] for a in wins[:cfg.episodes]]
    attempts = max(wins[:cfg.episodes]) + 1
    steps = [len(d.actions) for d in keep]
    summary = {"task": task, "demos": len(keep), "attempts": attempts,
               "script_success": sum(done[a] is not None for a in range(attempts)) / attempts,
               "steps_mean": float(np.mean(steps)), "steps_max": int(max(steps)),
               "subgoals_mean": float(np.mean([len(d.frames) for d in keep]))}
    return keep, summary
