"""Closed-loop evaluation of the hierarchical policies (docs/hierarchical.md, "Evaluation"; stage
``hier_eval@{task}``, ``have hier-eval``).

An episode: reset to a fresh initial state, then decisions. A decision samples sub-goal gripper
clouds from the generator (``tax3d``: one; ``tax3d_verifier``: ``samples``, scored by the verifier,
the best kept; ``oracle_subgoals``: the scripted demo's own sub-goals from the same initial state,
in order, with the demo's gripper command at each (``oracle_every``: also intermediate frames):
what the low level achieves with perfect sub-goals). With the goal-reaching low level
(:mod:`have.hier.reach`; up to ``max_subgoals`` decisions) the gripper moves there and switches open
<-> closed; with the DP3-like one (the ``_dp3`` rows) a decision precedes every action chunk. The
episode succeeds when the task's success holds after a decision's motion, its switch or its chunk.

Policies, model seeds and episodes are executor items; every random draw comes from the item's
seeds (the initial state from ``hier.eval.seed`` and the episode index, shared by all policies and
model seeds; the sampling noise from the episode and the decision), so results do not depend on
the worker count."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import mujoco
import numpy as np
import torch

from have.executor import derive_seed
from have.hier.config import HierDemosConfig, HierEvalConfig, low_level_of
from have.hier.reach import reach_waypoints, rigid_fit, subgoal_pose
from have.hier.scripted import Waypoint, follow

__all__ = ["HierEpisodeJob", "HierObserver", "run_hier_episode", "summarize", "evaluate", "model_path", "ORACLE_SEED"]

SWITCH_STEPS = 8  # control steps the gripper is given to open or close after a sub-goal
ORACLE_SEED = -1  # model_seed of oracle_subgoals rows: it uses no model, so it runs once per initial state


@dataclass(frozen=True)
class HierEpisodeJob:
    task: str
    policy: str  # a row of have.hier.config.HIER_POLICIES
    model_seed: int  # which training seed's models (ORACLE_SEED for oracle_subgoals)
    episode: int  # index of the initial state
    models: str  # path of that seed's models.pt
    demos: HierDemosConfig  # the clouds' sizes and seeds (the models index into these clouds)
    cfg: HierEvalConfig

    @property
    def reset_seed(self) -> int:
        return derive_seed(self.cfg.seed, self.task, "episode", self.episode, bits=31)


_CACHE: dict[Any, Any] = {}  # per worker: envs by task, models by path


def _env(task: str, demos: HierDemosConfig):
    from have.hier.demos import task_clouds
    from have.hier.tasks import make_task

    key = ("env", task, demos)
    if key not in _CACHE:
        env = make_task(task)
        _CACHE[key] = (env, task_clouds(env, demos))
    return _CACHE[key]


def _models(path: str):
    from have.train.hier_train import load_hier_models

    if ("models", path) not in _CACHE:
        _CACHE[("models", path)] = load_hier_models(path)
    return _CACHE[("models", path)]


def _choose(models, policy: str, scene: np.ndarray, gripper: np.ndarray, n: int, seed: int) -> tuple[np.ndarray, list[float]]:
    """The sub-goal (Pg_all, 3) on every gripper point (the generator's goal carried to all points by
    its rigid fit), and the verifier's scores of the candidates (empty for tax3d)."""
    gsi, ggi = models.generator_idx
    t = lambda x: torch.as_tensor(x, dtype=torch.float32)[None]  # noqa: E731
    gen = torch.Generator().manual_seed(seed)
    goals = models.generator.sample(t(scene[gsi]), t(gripper[ggi]), n, generator=gen)[0].numpy()  # (n, Pg, 3)
    full = []
    for g in goals:  # the low level executes a rigid motion: judge and execute that
        r, tr = rigid_fit(gripper[ggi], g)
        full.append(gripper @ r.T + tr)
    full = np.stack(full).astype(np.float32)  # (n, P, 3)
    if policy == "tax3d":
        return full[0], []
    vsi, vgi = models.verifier_idx
    with torch.no_grad():
        s = models.verifier(t(scene[vsi]).expand(n, -1, -1), t(gripper[vgi]).expand(n, -1, -1),
                            torch.as_tensor(full[:, vgi]))
    scores = s.numpy().astype(float).tolist()
    return full[int(np.argmax(scores))], scores


def _oracle_subgoals(env, job: HierEpisodeJob, clouds) -> list[tuple[np.ndarray, float]] | None:
    """The scripted demo's sub-goals from this episode's initial state, as (gripper cloud, the
    demo's gripper command there): its switch frames, and with ``oracle_every`` > 0 also every
    that many steps. None: the script failed from this state."""
    from have.hier.demos import record_demo

    demo = record_demo(env, job.reset_seed, job.demos, clouds)
    if demo is None:
        return None
    frames = set(demo.frames.tolist())
    if job.cfg.oracle_every:
        frames |= set(range(job.cfg.oracle_every, len(demo.actions), job.cfg.oracle_every))
    return [(demo.gripper_points[f], 1.0 if demo.actions[f, 6] > 0 else -1.0) for f in sorted(frames)]


class HierObserver:
    """Hooks of :func:`run_hier_episode` (``have rollout`` prints and films through them); no-ops here."""

    def on_step(self, env) -> None:
        """Before each control step."""

    def on_decision(self, k: int, scores: list[float], chosen: int) -> None:
        """Decision ``k`` made: the verifier's scores of its candidates (empty without a verifier)
        and the index of the one executed."""

    def on_outcome(self, k: int, steps: int, success: bool) -> None:
        """After decision ``k``'s motion and switch: the control steps so far, the task's success."""


def run_hier_episode(job: HierEpisodeJob, observer: HierObserver | None = None) -> dict:
    """One episode; returns {task, policy, model_seed, episode, success, steps, decisions, scores}."""
    torch.set_num_threads(1)
    obs = observer or HierObserver()
    env, (scene_cloud, gripper_cloud) = _env(job.task, job.demos)
    on_step = lambda _a: obs.on_step(env)  # noqa: E731
    result = {"task": job.task, "policy": job.policy, "model_seed": job.model_seed, "episode": job.episode}
    oracle = _oracle_subgoals(env, job, (scene_cloud, gripper_cloud)) if job.policy == "oracle_subgoals" else None
    if job.policy == "oracle_subgoals" and oracle is None:  # no demo from this state: nothing to follow
        return {**result, "success": False, "steps": 0, "decisions": 0, "scores": []}
    models = None if oracle is not None else _models(job.models)
    env.reset(job.reset_seed)
    n = job.cfg.samples_for(job.policy)
    if low_level_of(job.policy) == "dp3":
        return {**result, **_dp3_episode(job, env, (scene_cloud, gripper_cloud), models, n, obs, on_step)}
    model, data = env.sim.model._model, env.sim.data._data
    grip, steps, success, scores = -1.0, 0, False, []
    decisions = 0
    for k in range(job.cfg.max_subgoals if oracle is None else len(oracle)):
        mujoco.mj_kinematics(model, data)
        scene, gripper = scene_cloud.world(data), gripper_cloud.world(data)
        if oracle is not None:
            (goal, command), s = oracle[k], []
        else:
            goal, s = _choose(models, job.policy, scene, gripper, n, derive_seed(job.reset_seed, "decision", k, bits=31))
        scores.append(s)
        decisions += 1
        obs.on_decision(k, s, int(np.argmax(s)) if s else 0)
        target, yaw = subgoal_pose(env, gripper, goal)
        for wp in reach_waypoints(env, target, yaw, grip):
            _, used = follow(env, wp, on_step, budget=job.cfg.max_steps - steps)
            steps += used
        success = env.success()
        # every learned sub-goal is a switch (or the end); the oracle's carry the demo's command
        new_grip = -grip if oracle is None else command
        if not success and new_grip != grip:  # switch where it is, SWITCH_STEPS to open or close
            grip = new_grip
            _, used = follow(env, Waypoint(target, yaw, grip, tol=1.0, max_steps=0, hold=SWITCH_STEPS), on_step,
                             budget=max(0, job.cfg.max_steps - steps))
            steps += used
            success = env.success()
        obs.on_outcome(k, steps, bool(success))
        if success or steps >= job.cfg.max_steps:
            break
    return {**result, "success": bool(success), "steps": steps, "decisions": decisions, "scores": scores}


def _dp3_episode(job: HierEpisodeJob, env, clouds, models, n: int, obs: HierObserver, on_step) -> dict:
    """The DP3-like low level: before every chunk the high level chooses a sub-goal from the current
    clouds (a decision), the policy samples ``horizon`` actions from the last ``obs_steps`` frames and
    that sub-goal, and the first ``action_steps`` are executed; until success or ``max_steps``."""
    if models.low_level is None:
        raise ValueError(f"{job.models}: trained without the DP3-like low level (hier.train.low_level_epochs 0); "
                         f"{job.policy} needs it")
    cfg, pol = job.cfg, models.low_level
    si, gi = models.low_level_idx
    model, data = env.sim.model._model, env.sim.data._data
    t = lambda x: torch.as_tensor(np.stack(x), dtype=torch.float32)[None]  # noqa: E731

    def now() -> tuple[np.ndarray, np.ndarray]:
        mujoco.mj_kinematics(model, data)
        return clouds[0].world(data), clouds[1].world(data)

    frames = deque([now()] * pol.cfg.obs_steps, maxlen=pol.cfg.obs_steps)  # (scene, gripper) per step, newest last
    steps, success, scores, decision = 0, False, [], 0
    while steps < cfg.max_steps and not success:
        scene, gripper = frames[-1]
        goal, s = _choose(models, job.policy.removesuffix("_dp3"), scene, gripper, n,
                          derive_seed(job.reset_seed, "decision", decision, bits=31))
        scores.append(s)
        obs.on_decision(decision, s, int(np.argmax(s)) if s else 0)
        gen = torch.Generator().manual_seed(derive_seed(job.reset_seed, "chunk", decision, bits=31))
        chunk = pol.sample(t([f[0][si] for f in frames]), t([f[1][gi] for f in frames]), t(goal[gi]),
                           generator=gen)[0].numpy()  # (horizon, 7)
        for a in chunk[:min(pol.cfg.action_steps, cfg.max_steps - steps)]:
            on_step(a)
            env.step(a)
            steps += 1
            frames.append(now())
        success = env.success()
        obs.on_outcome(decision, steps, bool(success))
        decision += 1
    return {"success": bool(success), "steps": steps, "decisions": decision, "scores": scores}


def _bootstrap(values: np.ndarray, resamples: int, seed: int) -> list[float] | None:
    """95% percentile interval of the mean of ``values`` (E,), resampling its entries (the episodes)."""
    from have.eval.metrics import bootstrap_objects

    if len(values) == 0:
        return None
    w = bootstrap_objects(len(values), resamples, seed)  # (resamples, E) draw counts
    lo, hi = np.quantile(w @ values / len(values), [0.025, 0.975])
    return [float(lo), float(hi)]


def _by_episode(rows: Sequence[dict], policy: str) -> dict[int, float]:
    """Per initial state, the policy's success averaged over its model seeds."""
    per: dict[int, list[float]] = {}
    for x in rows:
        if x["policy"] == policy:
            per.setdefault(x["episode"], []).append(float(x["success"]))
    return {e: float(np.mean(v)) for e, v in sorted(per.items())}


def summarize(rows: Sequence[dict], policies: Sequence[str], seeds: Sequence[int], resamples: int = 1000) -> dict:
    """Per policy: the success rate per model seed, their mean and std (the paper's table) and a 95%
    bootstrap interval over the initial states; and the paired gain tax3d_verifier - tax3d
    (``verifier_gain``; with the DP3-like low level ``verifier_gain_dp3``): per seed, and per initial
    state (averaged over seeds) with its paired bootstrap interval.
    ``oracle_subgoals`` has no model seeds: one rate over its episodes, std None."""
    out: dict = {"policies": {}}
    for p in policies:
        per_seed = {}
        for s in ([] if p == "oracle_subgoals" else seeds):
            r = [x["success"] for x in rows if x["policy"] == p and x["model_seed"] == s]
            per_seed[str(s)] = float(np.mean(r)) if r else None
        vals = [v for v in per_seed.values() if v is not None]
        ep = np.array(list(_by_episode(rows, p).values()))
        mean = float(np.mean(vals)) if vals else (float(ep.mean()) if len(ep) else None)
        out["policies"][p] = {"per_seed": per_seed, "mean": mean, "std": float(np.std(vals)) if vals else None,
                              "interval": _bootstrap(ep, resamples, 0),
                              "episodes": sum(1 for x in rows if x["policy"] == p)}
    for sfx in ("", "_dp3"):  # the verifier's gain with each low level
        single, verified = f"tax3d{sfx}", f"tax3d_verifier{sfx}"
        if not {single, verified} <= set(policies):
            continue
        ps = {p: out["policies"][p]["per_seed"] for p in (single, verified)}
        d = [ps[verified][str(s)] - ps[single][str(s)] for s in seeds
             if ps[single][str(s)] is not None and ps[verified][str(s)] is not None]
        # paired over the same initial states (every policy and seed starts from the same ones)
        a, b = _by_episode(rows, single), _by_episode(rows, verified)
        diff = np.array([b[e] - a[e] for e in a if e in b])
        keys = lambda p: {(x["model_seed"], x["episode"]) for x in rows if x["policy"] == p}  # noqa: E731
        out[f"verifier_gain{sfx}"] = {"per_seed": d, "mean": float(np.mean(d)) if d else None,
                                      "paired_episodes": len(keys(single) & keys(verified)),
                                      "paired_mean": float(diff.mean()) if len(diff) else None,
                                      "interval": _bootstrap(diff, resamples, 1)}
    return out


def model_path(root: str | Path, seed: int) -> str:
    return str(Path(root) / f"seed_{seed}" / "models.pt")


def evaluate(cfg, task: str, models: str | Path, executor) -> tuple[list[dict], dict]:
    """Every policy of ``cfg.eval.policies`` x training seed x episode (``cfg``: a HierConfig):
    (one row per episode, :func:`summarize` of them)."""
    from have.executor import map_tasks

    learned = any(p != "oracle_subgoals" for p in cfg.eval.policies)
    for s in cfg.train.seeds if learned else []:
        if not Path(model_path(models, s)).is_file():
            raise FileNotFoundError(f"no models of training seed {s} at {model_path(models, s)} "
                                    f"(`dvc repro hier_train@{task}` or `have hier-train`)")
    jobs = [HierEpisodeJob(task, p, s, e, "" if s == ORACLE_SEED else model_path(models, s), cfg.demos, cfg.eval)
            for p in cfg.eval.policies for s in ([ORACLE_SEED] if p == "oracle_subgoals" else cfg.train.seeds)
            for e in range(cfg.eval.episodes_for(p))]
    rows = map_tasks(run_hier_episode, jobs, executor, desc=f"hier-eval {task}")
    return rows, summarize(rows, cfg.eval.policies, cfg.train.seeds)
