"""Closed-loop episodes: one policy on one object's joint, and many of them in parallel.

:func:`run_episode` is the loop every evaluation shares (the ``evaluate`` stages, the analyses,
``have rollout``)::

    obs = env.reset(obj, joint, seed, viewpoint)     # fully closed, the fixed evaluation camera
    policy.reset(env, seed)
    for t in 1..steps:                                # stop at the first success
        decision = policy.act(obs, history)
        result = env.step(decision.points, decision.dirs)
        history.append(Step.from_result(obs, decision, result))

:func:`run_episodes` runs a list of :class:`EpisodeSpec` through :func:`have.executor.run_tasks`,
one executor task per (policy, object) group of specs, and returns one record per spec in spec
order. Every random draw of an episode (camera subsampling, the policy's samples) comes from
:func:`episode_seed`, which depends on the episode's identity (object, joint, trial) and not on
the policy, so every policy faces the same observations, and not on the worker that ran it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, Mapping, Protocol, Sequence

import numpy as np

from have.envs import make_env
from have.eval.interface import Policy, Step
from have.eval.journal import EpisodeJournal, inputs_key
from have.executor import ExecutorConfig, derive_seed, map_tasks, run_tasks
from have.sim.articulated import NO_VISIBLE_PART, ArticulatedEnv, EnvConfig
from have.sim.objects import ArticulatedObject
from have.sim.oracle import group_of

if TYPE_CHECKING:  # the policy registry imports torch; keep `import have.eval.rollout` light
    from have.eval.policies import PolicyConfig

__all__ = ["loadable_objects", "EpisodeObserver", "EpisodeSpec", "RECORD_FIELDS", "TIMING_FIELDS", "episode_seed", "run_episode", "run_episodes",
           "select_objects", "build_specs"]

# Every key of an episode record, in order (the contract's record
# plus `kind`, the joint type, and `opened`, the opened fraction after each step).
RECORD_FIELDS = ("policy", "label", "object", "category", "group", "kind", "joint", "trial", "seed", "success",
                 "steps", "steps_to_open", "final_opened_fraction", "normalized_distance", "generator_s",
                 "verifier_s", "decision_s", "reasons", "opened")
# Wall-clock fields: the only ones that differ between two runs of the same episode.
TIMING_FIELDS = ("generator_s", "verifier_s", "decision_s")


class EpisodeObserver(Protocol):
    """Watches one episode as it runs (``have rollout`` prints each step and records a video)."""

    def reset(self, env: ArticulatedEnv) -> None:
        """Called once, after the env and the policy were reset (the part is closed)."""

    def step(self, t: int, decision: Any, result: Any) -> None:
        """Called after step ``t`` (1-based) with the policy's Decision and the env's StepResult."""


@dataclass(frozen=True)
class EpisodeSpec:
    """One episode to run: which policy, on which object's joint, which trial, built how."""

    policy: str  # a name of have.eval.policies.POLICY_NAMES
    object: ArticulatedObject  # the object (its URDF path must exist where the episode runs)
    joint: str  # target joint name (one of object.joints)
    trial: int  # trial number >= 0; a different trial is a different episode seed
    cfg: "PolicyConfig"  # what the policy is built with (per spec, so sweeps vary N / K / noise / cfg scale)
    label: str = ""  # free tag copied into the record (e.g. "N=10" in a sweep)


def episode_seed(seed: int, object_id: str, joint: str, trial: int) -> int:
    """The seed of one episode (env reset and policy reset), from the stage seed and the
    episode's identity. Not the policy: all policies face the same views and subsamplings."""
    return derive_seed(seed, "episode", object_id, joint, int(trial), bits=32)


def select_objects(objects: Sequence[ArticulatedObject], max_per_category: int = 0) -> list[ArticulatedObject]:
    """The first `max_per_category` objects by id of every category (0 = all), sorted by id.
    Multimodal doors count per opening mode (one category holds them all), so a subset still
    covers every mode."""
    if max_per_category < 0:
        raise ValueError(f"max_per_category must be >= 0, got {max_per_category}")
    objs = sorted(objects, key=lambda o: o.id)
    if max_per_category == 0:
        return objs
    kept: Counter[tuple] = Counter()
    out = []
    for o in objs:
        group = (o.category, o.mode if o.source == "door" else None)
        if kept[group] < max_per_category:
            kept[group] += 1
            out.append(o)
    return out


def build_specs(policies: Sequence[str], objects: Sequence[ArticulatedObject], trials: int, cfg: "PolicyConfig",
                label: str = "") -> list[EpisodeSpec]:
    """Every policy x object x movable target joint (object.joints) x trial, in that nesting order."""
    if trials < 1:
        raise ValueError(f"trials must be >= 1, got {trials}")
    return [EpisodeSpec(p, o, j.name, t, cfg, label) for p in policies for o in objects for j in o.joints
            for t in range(trials)]


def _load_error(job: tuple[ArticulatedObject, EnvConfig]) -> str | None:
    """Executor task: why `obj` cannot be evaluated (its URDF or a joint does not load), or None."""
    obj, env_cfg = job
    try:
        with make_env(env_cfg) as env:
            for j in obj.joints:
                env.reset(obj, j.name, seed=0, viewpoint="fixed")
    except (OSError, ValueError, KeyError) as e:  # the loader's errors name the object and the file
        return str(e.args[0] if isinstance(e, KeyError) and e.args else e)
    return None


def loadable_objects(objects: Sequence[ArticulatedObject], env_cfg: EnvConfig, executor: ExecutorConfig,
                     desc: str = "objects") -> tuple[list[ArticulatedObject], dict[str, str]]:
    """(the objects whose every target joint loads, {object id: why} of the others): a broken
    object (a truncated URDF, a missing mesh, a joint the file lacks) is reported and left out
    instead of stopping an evaluation after hours of episodes."""
    errors = map_tasks(_load_error, [(o, env_cfg) for o in objects], executor, desc=f"{desc}: loading")
    ok = [o for o, e in zip(objects, errors) if e is None]
    return ok, {o.id: e for o, e in zip(objects, errors) if e is not None}


def run_episode(
    env: ArticulatedEnv,
    policy: Policy,
    obj: ArticulatedObject,
    joint: str,
    steps: int = 30,
    seed: int = 0,
    viewpoint: Literal["random", "fixed"] = "fixed",
    *,
    trial: int = 0,
    label: str = "",
    observer: EpisodeObserver | None = None,
) -> dict:
    """Run `policy` on `obj`'s joint `joint` for at most `steps` steps, stopping at success.

    The env is reset fully closed with `seed` (viewpoint and point subsampling), then the policy
    with the same seed. A decision with no candidate (``decision.points`` of shape (0, 3)) is a
    no-op step (reason ``no_visible_part``) and adds nothing to the history. ``observer``, when
    given, sees the reset and each step as it happens (:class:`EpisodeObserver`). Returns the record
    (keys :data:`RECORD_FIELDS`, JSON-ready):

    * ``success``: opened fraction >= env.cfg.success_threshold within the budget;
    * ``steps``: steps taken (= decisions made);
    * ``steps_to_open``: first step whose opened fraction > env.cfg.steps_to_open_threshold, or None;
    * ``final_opened_fraction`` (unclipped) and ``normalized_distance`` = clip(final, 0, 1), the
      paper's "normalized distance" (App. E.6, higher is better; see have.eval.metrics);
    * ``generator_s`` / ``verifier_s`` / ``decision_s``: mean wall time per decision of proposing,
      scoring, and the whole ``policy.act`` call (s);
    * ``reasons``: StepResult.reason -> count; ``opened``: opened fraction after each step;
    * ``lifts`` (pick-up task only): [lift x along the object (m), tilt (rad), dropped] per step.
    """
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    obs = env.reset(obj, joint, seed=seed, viewpoint=viewpoint)
    policy.reset(env, seed)
    if observer is not None:
        observer.reset(env)
    history: list[Step] = []
    opened: list[float] = []
    lifts: list[list] = []
    reasons: Counter[str] = Counter()
    gen_s = ver_s = dec_s = 0.0
    success = False
    steps_to_open = None
    threshold = env.cfg.steps_to_open_threshold
    for t in range(1, steps + 1):
        t0 = time.perf_counter()
        decision = policy.act(obs, history)
        dec_s += time.perf_counter() - t0
        gen_s += float(decision.generator_s)
        ver_s += float(decision.verifier_s)
        points = np.asarray(decision.points, dtype=np.float64).reshape(-1, 3)
        dirs = np.asarray(decision.dirs, dtype=np.float64).reshape(-1, 3)
        if len(points) == 0 or len(dirs) == 0:
            result = env.noop_step(NO_VISIBLE_PART)
        else:
            result = env.step(points, dirs)
            history.append(Step.from_result(obs, decision, result))
        obs = result.obs
        if observer is not None:
            observer.step(t, decision, result)
        opened.append(float(result.opened_fraction))
        if hasattr(result, "lift_x"):
            lifts.append([float(result.lift_x), float(result.tilt), bool(result.dropped)])
        reasons[result.reason] += 1
        if steps_to_open is None and result.opened_fraction > threshold:
            steps_to_open = t
        if result.success:
            success = True
            break
    n = len(opened)
    final = opened[-1]
    extra = {"lifts": lifts} if lifts else {}
    return {
        "policy": policy.name,
        "label": label,
        "object": obj.id,
        "category": obj.category,
        "group": group_of(obj),
        "kind": obj.joint(joint).kind,
        "joint": joint,
        "trial": int(trial),
        "seed": int(seed),
        "success": bool(success),
        "steps": n,
        "steps_to_open": steps_to_open,
        "final_opened_fraction": final,
        "normalized_distance": float(np.clip(final, 0.0, 1.0)),
        "generator_s": gen_s / n,
        "verifier_s": ver_s / n,
        "decision_s": dec_s / n,
        "reasons": dict(sorted(reasons.items())),
        "opened": opened,
        **extra,
    }


# --------------------------------------------------------------------------------------------
# parallel runs
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Group:
    """One executor task: specs of one (policy, object), with everything a worker needs."""

    specs: tuple[EpisodeSpec, ...]
    env_cfg: EnvConfig
    models_root: str
    task: str
    steps: int
    seed: int
    overrides: tuple[tuple[str, str], ...]
    device: str
    viewpoint: str


# Model stores of this worker process, by (root, task, overrides, device). Only a cache of
# read-only, eval-mode checkpoints: every episode resets its policy with its own seed, so a
# result never depends on which models a worker happened to have loaded before.
_STORES: dict[tuple, Any] = {}


def _store(g: _Group):
    from have.eval.model_store import ModelStore

    key = (g.models_root, g.task, g.overrides, g.device)
    if key not in _STORES:
        _STORES[key] = ModelStore(g.models_root, g.task, overrides=dict(g.overrides) or None, device=g.device)
    return _STORES[key]


def _run_group(g: _Group) -> list[dict]:
    """Executor task: the group's episodes in order, on a fresh env (no state from other tasks)."""
    from have.eval.policies import build_policy

    models = _store(g)
    policies: dict[Any, Policy] = {}  # one policy per distinct config within the group
    out = []
    with make_env(g.env_cfg) as env:
        for s in g.specs:
            key = (s.policy, s.cfg)
            if key not in policies:
                policies[key] = build_policy(s.policy, models, s.cfg)
            seed = episode_seed(g.seed, s.object.id, s.joint, s.trial)
            rec = run_episode(env, policies[key], s.object, s.joint, g.steps, seed, g.viewpoint,  # type: ignore[arg-type]
                              trial=s.trial, label=s.label)
            rec["policy"] = s.policy  # the registry name, whatever the policy object calls itself
            out.append(rec)
    return out


def run_episodes(
    specs: Sequence[EpisodeSpec],
    *,
    env_cfg: EnvConfig,
    models_root: str | Path,
    task: str,
    steps: int,
    seed: int,
    executor: ExecutorConfig,
    overrides: Mapping[str, str] | None = None,
    device: str = "cpu",
    desc: str = "episodes",
    viewpoint: Literal["random", "fixed"] = "fixed",
    journal: str | Path | None = None,
) -> list[dict]:
    """Run every spec (see :func:`run_episode`), in parallel; one record per spec, in spec order.

    Specs are grouped by (policy, object id), one executor task per group (a worker builds its
    env and policy once per task and reuses its model store across tasks). `models_root` / `task`
    / `overrides` / `device` build the :class:`have.eval.model_store.ModelStore` the policies load
    from; `seed` is the stage seed of :func:`episode_seed`. The records are identical whatever
    the executor's backend or worker count, except :data:`TIMING_FIELDS`. With ``journal``, each
    finished group is appended to that file and a group found there is not run again
    (:mod:`have.eval.journal`: a killed evaluation resumes).
    """
    specs = list(specs)
    for i, s in enumerate(specs):
        names = [j.name for j in s.object.joints]
        if s.joint not in names:
            raise ValueError(f"spec {i}: object {s.object.id!r} has no joint {s.joint!r}; joints: {', '.join(names)}")
        if s.trial < 0:
            raise ValueError(f"spec {i}: trial must be >= 0, got {s.trial}")
    order: dict[tuple[str, str], list[int]] = {}
    for i, s in enumerate(specs):
        order.setdefault((s.policy, s.object.id), []).append(i)
    from have.eval.model_store import resolve_device

    ov = tuple(sorted((str(k), str(v)) for k, v in (overrides or {}).items()))
    dev = str(resolve_device(device))  # resolved once here: every worker uses the same device
    # absolute: a worker of a Ray cluster does not run in the stage's working directory
    root = str(Path(models_root).resolve())
    groups = [_Group(tuple(specs[i] for i in idx), env_cfg, root, task, int(steps), int(seed), ov,
                     dev, viewpoint) for idx in order.values()]
    results: list[list[dict] | None] = [None] * len(groups)
    book, digests = None, []
    if journal is not None:
        # a group's identity for the journal; the checkpoints' content is in the journal's key, not their path
        digests = [hashlib.sha256(repr(dataclasses.replace(g, models_root="")).encode()).hexdigest() for g in groups]
        book = EpisodeJournal(journal, inputs_key(root, task, [v for _, v in ov]))
        done = book.load()
        results = [done.get(d) for d in digests]
        if any(r is not None for r in results):
            found = sum(len(g.specs) for g, r in zip(groups, results) if r is not None)
            print(f"[{desc}] {found} of {len(specs)} episodes taken from {journal}", flush=True)
    todo = [i for i, r in enumerate(results) if r is None]
    for j, recs in run_tasks(_run_group, [groups[i] for i in todo], executor, desc=desc):
        results[todo[j]] = recs
        if book is not None:
            book.append(digests[todo[j]], recs)
    out: list[dict | None] = [None] * len(specs)
    for idx, recs in zip(order.values(), results):
        for i, r in zip(idx, recs):
            out[i] = r
    return out  # type: ignore[return-value]
