"""Run the ground-truth (oracle) policy on objects: a check that every object can be opened.

The ``assets`` stage uses :func:`run_oracle` to require that the oracle opens (almost) every
procedural object of every category; the same numbers tell whether an object, a camera setting
or a suction setting is broken before any learning happens.
"""

from __future__ import annotations

from collections import Counter
from typing import Callable, Iterable, Literal

import numpy as np

from have.executor import ExecutorConfig, derive_seed, map_tasks
from have.sim.articulated import NO_VISIBLE_PART, ArticulatedEnv, EnvConfig, StepResult
from have.sim.config import OracleConfig
from have.sim.objects import ArticulatedObject


# A policy acts once on the env's current state and returns what happened.
Act = Callable[[ArticulatedEnv], StepResult]


def oracle_act(env: ArticulatedEnv) -> StepResult:
    """The GT policy: top-k GT candidates (see ArticulatedEnv.gt_candidates)."""
    return env.oracle_step()


def random_act(rng: np.random.Generator) -> Act:
    """A baseline: a uniform visible point of the target part, a uniform random direction."""

    def act(env: ArticulatedEnv) -> StepResult:
        idx = np.flatnonzero(env.obs.part_mask)
        if idx.size == 0:
            return env.noop_step(NO_VISIBLE_PART)
        i = int(rng.choice(idx))
        d = rng.normal(size=3)
        return env.step(env.obs.points[i], d / np.linalg.norm(d))

    return act


def oracle_episode_seed(seed: int, object_id: str, joint: str) -> int:
    """Per-episode seed from the stage seed and the episode's identity (not its position in a
    list), so results do not depend on object order or on how work is split among workers."""
    return derive_seed(seed, object_id, joint, bits=32)


def run_oracle_episode(
    env: ArticulatedEnv,
    obj: ArticulatedObject,
    joint: str,
    steps: int = 30,
    seed: int = 0,
    viewpoint: Literal["random", "fixed"] = "fixed",
    act: Act = oracle_act,
) -> dict:
    """One episode of policy `act` (default: the oracle) on `obj`/`joint`, stopping at success.

    Returns a JSON-ready dict: object, category, joint, kind, seed, success, steps,
    steps_to_open (first step with opened fraction > cfg.steps_to_open_threshold, or None),
    final_opened_fraction, final_opened_clipped, opened (fraction after each step), reasons
    (StepResult.reason -> count)."""
    env.reset(obj, joint, seed=seed, viewpoint=viewpoint)
    opened: list[float] = []
    reasons: Counter[str] = Counter()
    success = False
    steps_to_open = None
    for t in range(1, steps + 1):
        res = act(env)
        opened.append(float(res.opened_fraction))
        reasons[res.reason] += 1
        if steps_to_open is None and res.opened_fraction > env.cfg.steps_to_open_threshold:
            steps_to_open = t
        if res.success:
            success = True
            break
    final = opened[-1] if opened else env.opened_fraction
    return {
        "object": obj.id,
        "category": obj.category,
        "joint": joint,
        "kind": obj.joint(joint).kind,
        "seed": int(seed),
        "success": success,
        "steps": len(opened),
        "steps_to_open": steps_to_open,  # None when never past the threshold
        "final_opened_fraction": float(final),
        "final_opened_clipped": float(np.clip(final, 0.0, 1.0)),  # paper's "normalized distance"
        "opened": opened,  # opened fraction after each step
        "reasons": dict(sorted(reasons.items())),
    }


def run_oracle(
    objects: Iterable[ArticulatedObject],
    cfg: EnvConfig,
    steps: int = 30,
    seed: int = 0,
    viewpoint: Literal["random", "fixed"] = "fixed",
) -> list[dict]:
    """Oracle episodes on every target joint of every object (one env, reused).

    Episode seeds come from :func:`oracle_episode_seed`. Returns one dict per (object, joint), see
    :func:`run_oracle_episode`.
    """
    out = []
    with ArticulatedEnv(cfg) as env:
        for obj in objects:
            for ji in obj.joints:
                s = oracle_episode_seed(seed, obj.id, ji.name)
                out.append(run_oracle_episode(env, obj, ji.name, steps, s, viewpoint))
    return out


def _oracle_object(job: tuple[ArticulatedObject, EnvConfig, OracleConfig]) -> list[dict]:
    obj, env_cfg, cfg = job
    return run_oracle([obj], env_cfg, steps=cfg.steps, seed=cfg.seed, viewpoint=cfg.viewpoint)


def oracle_check(
    objects: list[ArticulatedObject], env_cfg: EnvConfig, cfg: OracleConfig, executor: ExecutorConfig
) -> list[dict]:
    """:func:`run_oracle` on every object, one executor task per object, episodes in object order."""
    jobs = [(obj, env_cfg, cfg) for obj in objects]
    return [ep for eps in map_tasks(_oracle_object, jobs, executor, desc="oracle check") for ep in eps]


def group_of(obj: ArticulatedObject) -> str:
    """Reporting group: the category, with multimodal door variants kept apart from plain doors."""
    return "multimodal_door" if obj.source == "door" else obj.category


def summarize(episodes: list[dict], groups: dict[str, str], min_success: float) -> dict:
    """Per-group and overall oracle success (JSON-ready).

    `groups` maps object id -> reporting group (see :func:`group_of`). ``failed`` lists the
    episodes that did not open, so a broken object can be found by name.
    """
    by_group: dict[str, list[dict]] = {}
    for ep in episodes:
        by_group.setdefault(groups[ep["object"]], []).append(ep)
    per = {}
    for g, eps in sorted(by_group.items()):
        ok = [e for e in eps if e["success"]]
        per[g] = {
            "episodes": len(eps),
            "success_rate": len(ok) / len(eps),
            "mean_steps_success": float(np.mean([e["steps"] for e in ok])) if ok else None,
        }
    rates = [v["success_rate"] for v in per.values()]
    return {
        "episodes": len(episodes),
        "objects": len({e["object"] for e in episodes}),
        "success_rate": float(np.mean([e["success"] for e in episodes])) if episodes else 0.0,
        "min_category_success_rate": min(rates) if rates else 0.0,
        "categories_below_min": sorted(g for g, v in per.items() if v["success_rate"] < min_success),
        "per_category": per,
        "failed": [f"{e['object']}/{e['joint']}" for e in episodes if not e["success"]],
    }
