"""The paper's analyses of the closed-loop policies (Sec. 6.3, App. E), stage ``analysis``.

Each analysis is one key of ``metrics/analysis.json`` (present only when it ran) and one figure
(have.eval.analysis_figures):

* ``n_sweep`` (Fig. 5): decision time of the generator and the verifier against N
  (have.eval.analysis_timing), and the failure rate of ``have`` and ``oracle_verifier`` against N
  (closed-loop episodes, PolicyConfig.samples = N);
* ``k_sweep``: failure rate of ``have`` against the verifier's maximum history K (PolicyParams.max_history);
* ``noise`` (Fig. 4): failure rate of ``have`` and ``have_vanilla_transformer`` against the std of
  Gaussian noise on the observation flow (PolicyParams.flow_noise);
* ``valid_rate`` (App. E.1 table): static failure histories on doors (have.eval.analysis_valid);
* ``cfg_sweep`` (App. E.6): normalized distance of ``cond_diffusion`` against the CFG scale
  (PolicyParams.cfg_scale), with ``have`` and ``flowbot3d`` from the evaluation files as references;
* ``guidance`` (App. E.5) and ``generators`` (App. E.4): failure rate AVG_c per task of
  classifier_guidance / generator_only / have, and of have_cond / have / cond_diffusion /
  generator_only, read from the evaluation files; on the sweep task (``analysis.task``), when its
  file lacks one of the analysis' policies, ALL of that analysis' policies come from episodes here
  (the sweep objects, ``analysis.steps``), so the bars of one task are always comparable;
* ``overfitting``: AVG_c of ``have`` on a subset of each task's TRAIN objects (episodes here, at
  ``analysis.steps``) next to its test value from the evaluation files (at ``evaluate.steps``; both
  budgets are recorded under ``steps``, as a shorter budget raises the train value);
* ``capacity``: ``have``, ``have_small``, ``have_big`` on held-out's train categories (train
  objects, episodes here) and unseen categories (eval_heldout.json; when it lacks one of the three,
  all three run here on the test split, ``max_objects_per_category`` per category), AVG_s and AVG_c.

``guidance``, ``generators`` and ``capacity`` say where each group of numbers came from under
``sources`` (group = task, or train / test): ``{"source": "evaluate" | "analysis" | None (no
file), "task", "split", "steps", "trials", "objects"}`` (+ ``object_ids`` for episodes here).

Every sweep varies exactly one PolicyConfig field (:func:`vary`) of the evaluation's base
config. Episodes are those of have.eval.rollout (same seeds: every policy and grid point faces the
same views); an episode needed by two analyses (same policy, object, joint, trial and config) runs
once. Failure rates are fractions 0..1 (have.eval.metrics).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from have.parsing import TASKS
from have.eval.config import ANALYSES, AnalysisConfig
from have.eval.rollout import EpisodeSpec, select_objects
from have.sim.objects import ArticulatedObject

__all__ = ["ANALYSES", "AnalysisConfig", "vary", "sweep_specs", "plan_episodes", "Episodes",
           "run_analyses", "read_eval", "missing_policies", "eval_source", "analysis_source"]

GUIDANCE_POLICIES = ("generator_only", "classifier_guidance", "have")
GENERATOR_POLICIES = ("generator_only", "cond_diffusion", "have", "have_cond")
CAPACITY_POLICIES = ("have", "have_small", "have_big")


# --------------------------------------------------------------------------------------------
# specs
# --------------------------------------------------------------------------------------------


def vary(base: Any, field: str, value: Any) -> Any:
    """`base` (a PolicyConfig) with one field replaced: ``samples`` / ``top_k`` on the config
    itself, any other name on its ``params`` (PolicyParams)."""
    top = {f.name for f in dataclasses.fields(base)} - {"params"}
    if field in top:
        return dataclasses.replace(base, **{field: value})
    names = {f.name for f in dataclasses.fields(base.params)}
    if field not in names:
        raise ValueError(f"unknown policy config field {field!r}; valid: {', '.join(sorted(top | names))}")
    return dataclasses.replace(base, params=dataclasses.replace(base.params, **{field: value}))


def sweep_specs(policies: Sequence[str], objects: Sequence[ArticulatedObject], trials: int, base: Any, field: str,
                values: Sequence[Any]) -> list[tuple[str, Any, EpisodeSpec]]:
    """(policy, value, spec) for every policy x value x object x joint x trial; each spec's cfg is
    ``vary(base, field, value)`` and its label ``"<field>=<value>"``."""
    out = []
    for pol in policies:
        for v in values:
            cfg = vary(base, field, v)
            for obj in objects:
                for j in obj.joints:
                    for t in range(trials):
                        out.append((pol, v, EpisodeSpec(pol, obj, j.name, t, cfg, label=f"{field}={v}")))
    return out


# --------------------------------------------------------------------------------------------
# episodes, shared between analyses
# --------------------------------------------------------------------------------------------


class Episodes:
    """Runs specs through have.eval.rollout.run_episodes, each distinct episode once.

    ``run_kw``: the keyword arguments of run_episodes other than specs / task (env_cfg,
    models_root, steps, seed, executor, device)."""

    def __init__(self, **run_kw: Any):
        self.run_kw = run_kw
        self._done: dict[tuple, dict] = {}

    @staticmethod
    def key(task: str, s: EpisodeSpec) -> tuple:
        return (task, s.policy, s.object.id, s.joint, s.trial, s.cfg)

    def run(self, task: str, specs: Sequence[EpisodeSpec], desc: str) -> list[dict]:
        from have.eval.rollout import run_episodes

        todo, seen = [], set()
        for s in specs:
            k = self.key(task, s)
            if k not in self._done and k not in seen:
                seen.add(k)
                todo.append(s)
        if todo:
            for s, r in zip(todo, run_episodes(todo, task=task, desc=desc, **self.run_kw)):
                self._done[self.key(task, s)] = r
        return [self._done[self.key(task, s)] for s in specs]

    @property
    def count(self) -> int:
        return len(self._done)


def _blocks(task: str, items: Sequence[tuple[str, Any, EpisodeSpec]], episodes: Episodes, steps: int, desc: str,
            resamples: int = 0, seed: int = 0) -> dict[str, list[dict]]:
    """{policy: [have.eval.metrics.policy_metrics of the value's records] in value order} of
    sweep_specs items (``resamples``: bootstrap draws of their intervals; 0 = none)."""
    from have.eval.metrics import policy_metrics

    recs = episodes.run(task, [s for _, _, s in items], desc)
    groups: dict[str, dict[Any, list[dict]]] = {}
    for (pol, v, _), r in zip(items, recs):
        groups.setdefault(pol, {}).setdefault(v, []).append(r)
    return {pol: [policy_metrics(rs, steps, resamples=resamples, seed=seed) for rs in by_v.values()]
            for pol, by_v in groups.items()}


def _avg_c(m: dict) -> float:
    return float(m["failure_rate"]["avg_c"])


def _avg_s_c(m: dict) -> dict[str, float]:
    return {k: float(m["failure_rate"][k]) for k in ("avg_s", "avg_c")}


def _avg_s_c_ci(m: dict) -> dict[str, list[float]]:
    return {k: [float(x) for x in m["failure_rate"][f"{k}_ci"]] for k in ("avg_s", "avg_c")}


def _dist(m: dict) -> float:
    return float(m["normalized_distance"]["mean"])


def _avg_c_ci(m: dict) -> list[float]:
    return [float(x) for x in m["failure_rate"]["avg_c_ci"]]


def _dist_ci(m: dict) -> list[float]:
    return [float(x) for x in m["normalized_distance"]["ci"]]


# --------------------------------------------------------------------------------------------
# evaluation files
# --------------------------------------------------------------------------------------------


def read_eval(evals: Mapping[str, Mapping[str, Any]], task: str, policy: str, *path: str) -> float | None:
    """evals[task]["policies"][policy][path...] or None when the task or the policy is missing."""
    v: Any = evals.get(task, {}).get("policies", {}).get(policy)
    for p in path:
        if not isinstance(v, Mapping):
            return None
        v = v.get(p)
    return None if v is None else float(v)


def read_eval_ci(evals: Mapping[str, Mapping[str, Any]], task: str, policy: str, key: str = "avg_c") -> list[float] | None:
    """The 95% interval of a failure rate (``key`` avg_c or avg_s) in task's evaluation file, or None."""
    v: Any = evals.get(task, {}).get("policies", {}).get(policy)
    ci = v.get("failure_rate", {}).get(f"{key}_ci") if isinstance(v, Mapping) else None
    return None if ci is None else [float(x) for x in ci]


def missing_policies(evals: Mapping[str, Mapping[str, Any]], task: str, policies: Sequence[str]) -> list[str]:
    """The `policies` that task's evaluation file lacks (all of them when there is no file)."""
    have = evals.get(task, {}).get("policies", {})
    return [p for p in policies if not isinstance(have.get(p), Mapping)]


def eval_source(evals: Mapping[str, Mapping[str, Any]], task: str, policies: Sequence[str]) -> dict:
    """The ``sources`` entry of numbers read from task's evaluation file: its budget, trials and
    the most objects any of `policies` was evaluated on (source None when there is no file)."""
    ev = evals.get(task)
    if not isinstance(ev, Mapping):
        return {"source": None, "task": task, "split": None, "steps": None, "trials": None, "objects": None}
    objs = [int(n) for p in policies if (n := read_eval(evals, task, p, "objects")) is not None]
    return {"source": "evaluate", "task": task, "split": "test", "steps": ev.get("steps"), "trials": ev.get("trials"),
            "objects": max(objs) if objs else None}


def analysis_source(task: str, split: str, items: Sequence[tuple[str, Any, EpisodeSpec]], steps: int,
                    trials: int) -> dict:
    """The ``sources`` entry of numbers from this stage's episodes (sweep_specs items)."""
    ids = sorted({s.object.id for _, _, s in items})
    return {"source": "analysis", "task": task, "split": split, "steps": int(steps), "trials": int(trials),
            "objects": len(ids), "object_ids": ids}


# --------------------------------------------------------------------------------------------
# the stage's entry point
# --------------------------------------------------------------------------------------------


# sweeps: analysis -> (policies, PolicyConfig field, params grid attribute, metric)
SWEEPS = {"n_sweep": (("have", "oracle_verifier"), "samples", "n_grid", _avg_c, _avg_c_ci),
          "k_sweep": (("have",), "max_history", "k_grid", _avg_c, _avg_c_ci),
          "noise": (("have", "have_vanilla_transformer"), "flow_noise", "noise_grid", _avg_c, _avg_c_ci),
          "cfg_sweep": (("cond_diffusion",), "cfg_scale", "cfg_grid", _dist, _dist_ci)}


# analyses that read the evaluation files and run episodes of their own only for what is missing
EVAL_READS = {"guidance": GUIDANCE_POLICIES, "generators": GENERATOR_POLICIES}


def plan_episodes(cfg: AnalysisConfig, index, base_cfg: Any,
                  evals: Mapping[str, Mapping[str, Any]] | None = None,
                  task_samples: Mapping[str, int] | None = None) -> dict[str, list[tuple[str, list]]]:
    """analysis -> [(task, sweep_specs items)] of every episode analysis in cfg.analyses (pure).

    evals: task -> evaluation file (None = no files); task_samples: task -> the N of its evaluation
    (verifier.samples per task), which the episodes on that task use (None: base_cfg.samples). ``guidance`` / ``generators`` get episodes
    (all their policies, the sweep objects) only when cfg.task's file lacks one of their policies;
    the capacity test row likewise gets its own key ``capacity:test`` (held-out test split, at most
    max_objects_per_category objects per category) when eval_heldout.json lacks one of its policies."""
    evals = evals or {}
    sweep_objs = select_objects(index.split(cfg.task, "test"), cfg.sweep_objects)
    subset = lambda t, split: select_objects(index.split(t, split), cfg.max_objects_per_category)  # noqa: E731
    samples = lambda t: task_samples[t] if task_samples else base_cfg.samples  # noqa: E731
    # the evaluation's own config on task t, as a one-point "sweep"
    one = lambda t, pols, objs: sweep_specs(pols, objs, cfg.trials, base_cfg, "samples", [samples(t)])  # noqa: E731
    plan: dict[str, list[tuple[str, list]]] = {}
    for name in (a for a in ANALYSES if a in cfg.analyses):
        if name in SWEEPS:
            pols, field, grid = SWEEPS[name][:3]
            base = dataclasses.replace(base_cfg, samples=samples(cfg.task))
            plan[name] = [(cfg.task, sweep_specs(pols, sweep_objs, cfg.trials, base, field, getattr(cfg, grid)))]
        elif name in EVAL_READS and missing_policies(evals, cfg.task, EVAL_READS[name]):
            plan[name] = [(cfg.task, one(cfg.task, EVAL_READS[name], sweep_objs))]
        elif name == "overfitting":
            plan[name] = [(t, one(t, ("have",), subset(t, "train"))) for t in cfg.overfit_tasks]
        elif name == "capacity":
            plan[name] = [("heldout", one("heldout", CAPACITY_POLICIES, subset("heldout", "train")))]
            if missing_policies(evals, "heldout", CAPACITY_POLICIES):
                plan["capacity:test"] = [("heldout", one("heldout", CAPACITY_POLICIES, subset("heldout", "test")))]
    return plan


def run_analyses(cfg: AnalysisConfig, *, index, base_cfg: Any, env_cfg, models_root: str | Path,
                 evals: Mapping[str, Mapping[str, Any]], executor, device: str = "cpu",
                 task_samples: Mapping[str, int] | None = None,
                 log: Callable[[str], None] = print) -> tuple[dict, dict[str, float]]:
    """Run the analyses of ``cfg.analyses``: (results for analysis.json, wall seconds).

    index: the asset Index; base_cfg: the evaluation's PolicyConfig (samples = verifier.samples,
    top_k = env.top_k, params = evaluate.policy) that every sweep varies; task_samples: as
    plan_episodes; evals: task ->
    metrics/eval_<task>.json contents (missing tasks / policies give None, except where
    plan_episodes runs them here: guidance / generators on cfg.task, the capacity test row).

    The episodes of all analyses run first, one run_episodes call per task (one process pool,
    work balanced over every analysis), then each analysis reads its records. Wall seconds:
    ``episodes_<task>`` per task, ``timing`` (in n_sweep) and ``valid_rate``; ``episodes``
    in the log gives each analysis' episode count."""
    episodes = Episodes(env_cfg=env_cfg, models_root=str(models_root), steps=cfg.steps, seed=cfg.seed,
                        executor=executor, device=device)
    plan = plan_episodes(cfg, index, base_cfg, evals, task_samples)
    walls: dict[str, float] = {}
    by_task: dict[str, list[EpisodeSpec]] = {}
    for name, parts in plan.items():
        for task, items in parts:
            by_task.setdefault(task, []).extend(s for _, _, s in items)
    for task, specs in by_task.items():
        t0 = time.perf_counter()
        episodes.run(task, specs, f"analysis episodes ({task})")
        walls[f"episodes_{task}"] = time.perf_counter() - t0
        log(f"[analysis] episodes on {task}: {walls[f'episodes_{task}']:.1f} s ({episodes.count} distinct so far; "
            + ", ".join(f"{n} {sum(len(i) for t, i in p if t == task)}" for n, p in plan.items()) + ")")

    run = _Run(cfg, index, base_cfg, env_cfg, str(models_root), evals, device, plan, episodes, walls, log)
    out = {name: _RESULTS[name](run) for name in ANALYSES if name in cfg.analyses}
    return out, walls


# --------------------------------------------------------------------------------------------
# one function per analysis: its entry of analysis.json from the episodes already run
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass
class _Run:
    """What every analysis reads: run_analyses' arguments, its plan and the finished episodes."""

    cfg: AnalysisConfig
    index: Any
    base_cfg: Any
    env_cfg: Any
    models_root: str
    evals: Mapping[str, Mapping[str, Any]]
    device: str
    plan: dict[str, list[tuple[str, list]]]
    episodes: Episodes
    walls: dict[str, float]
    log: Callable[[str], None]

    def measure(self, task: str, items: Sequence[tuple[str, Any, EpisodeSpec]], desc: str,
                metric: Callable[[dict], Any], interval: Callable[[dict], Any]) -> tuple[dict, dict]:
        """({policy: [metric per value]}, {policy: [its 95% interval over objects]}) of sweep_specs items."""
        blocks = _blocks(task, items, self.episodes, self.cfg.steps, desc, self.cfg.bootstrap, self.cfg.seed)
        return ({p: [metric(m) for m in ms] for p, ms in blocks.items()},
                {p: [interval(m) for m in ms] for p, ms in blocks.items()})

    def sweep(self, name: str) -> tuple[str, list, dict[str, list[Any]], dict[str, list[Any]]]:
        """(task, items, {policy: [metric per grid value]}, {policy: [its 95% interval]}) of a sweep."""
        (task, items), = self.plan[name]
        return (task, items, *self.measure(task, items, name, *SWEEPS[name][3:]))


def _n_sweep(r: _Run) -> dict:
    from have.eval.analysis_timing import decision_times
    from have.eval.model_store import ModelStore
    from have.sim.articulated import ArticulatedEnv

    cfg = r.cfg
    _, items, rates, intervals = r.sweep("n_sweep")
    t0 = time.perf_counter()
    store = ModelStore(r.models_root, cfg.task, device=r.device)
    gen, ver = store.generator(), store.verifier("have")
    o = items[0][2].object  # the first sweep object's closed view
    with ArticulatedEnv(r.env_cfg) as env:
        cloud = env.reset(o, o.joints[0].name, seed=cfg.seed, viewpoint="fixed").points
    grid = sorted({*cfg.n_grid, *cfg.timing_n_grid})
    times = decision_times(gen, ver, cloud, grid, cfg.timing_history, cfg.timing_repeats,
                           cfg.seed, gen.cfg.points, store.verifier_inputs("have")["points"],
                           top_k=r.base_cfg.top_k)
    r.walls["timing"] = time.perf_counter() - t0
    return {"task": cfg.task, "n": list(cfg.n_grid), "failure_rate": rates, "failure_rate_ci": intervals,
            "decision_s": {k: [v[grid.index(n)] for n in cfg.n_grid] for k, v in times.items()},
            "timing": {"n": grid, **times, "history": cfg.timing_history}}


def _k_sweep(r: _Run) -> dict:
    _, _, rates, intervals = r.sweep("k_sweep")
    return {"task": r.cfg.task, "k": list(r.cfg.k_grid), "failure_rate": rates["have"],
            "failure_rate_ci": intervals["have"]}


def _noise(r: _Run) -> dict:
    _, _, rates, intervals = r.sweep("noise")
    return {"task": r.cfg.task, "sigma": list(r.cfg.noise_grid), "failure_rate": rates, "failure_rate_ci": intervals}


def _cfg_sweep(r: _Run) -> dict:
    _, _, dist, intervals = r.sweep("cfg_sweep")
    return {"task": r.cfg.task, "scale": list(r.cfg.cfg_grid),
            "normalized_distance": dist["cond_diffusion"], "normalized_distance_ci": intervals["cond_diffusion"],
            "reference": {p: read_eval(r.evals, r.cfg.task, p, "normalized_distance", "mean")
                          for p in ("have", "flowbot3d")}}


def _valid_rate(r: _Run) -> dict:
    from have.eval.analysis_valid import analysis_door_actions, door_geometries, store_valid_rate
    from have.eval.model_store import ModelStore

    t0 = time.perf_counter()
    # the test geometries without a handle; a tiny asset set may have none: then the train ones
    split = next((s for s in ("test", "train") if door_geometries(r.index.split("doors", s))), None)
    if split is None:
        r.log("[analysis] valid_rate: no handle-less door geometry in the doors task: rows are null")
        out = {"task": "doors", "split": None, "geometries": [], "rows": {k: None for k in "123"},
               "trials": {k: 0 for k in "123"}}
    else:
        store = ModelStore(r.models_root, "doors", device=r.device)
        doors = analysis_door_actions(r.index.split("doors", split), r.env_cfg, r.cfg)
        out = {"task": "doors", "split": split, "geometries": [d.geometry for d in doors],
               **store_valid_rate(store, "have", doors, r.cfg)}
    r.walls["valid_rate"] = time.perf_counter() - t0
    return out


def _eval_reads(name: str) -> Callable[[_Run], dict]:
    """guidance / generators: AVG_c per task from the evaluation files, the sweep task's from
    episodes here when its file lacks one of the policies."""
    pols = EVAL_READS[name]

    def result(r: _Run) -> dict:
        out: dict[str, Any] = {t: {p: read_eval(r.evals, t, p, "failure_rate", "avg_c") for p in pols} for t in TASKS}
        ci = {t: {p: read_eval_ci(r.evals, t, p) for p in pols} for t in TASKS}
        out["sources"] = {t: eval_source(r.evals, t, pols) for t in TASKS}
        if name in r.plan:
            (task, items), = r.plan[name]
            rates, intervals = r.measure(task, items, name, _avg_c, _avg_c_ci)
            out[task] = {p: rates[p][0] for p in pols}
            ci[task] = {p: intervals[p][0] for p in pols}
            out["sources"][task] = analysis_source(task, "test", items, r.cfg.steps, r.cfg.trials)
            r.log(f"[analysis] {name}: {task} from {len(items)} episodes here (the evaluation lacks "
                  f"{', '.join(missing_policies(r.evals, task, pols))})")
        out["ci"] = ci
        return out

    return result


def _overfitting(r: _Run) -> dict:
    S, tasks = r.cfg.steps, r.cfg.overfit_tasks
    train = {t: r.measure(t, items, "overfitting", _avg_c, _avg_c_ci) for t, items in r.plan["overfitting"]}
    return {"train": {t: v["have"][0] for t, (v, _) in train.items()},
            "test": {t: read_eval(r.evals, t, "have", "failure_rate", "avg_c") for t in tasks},
            "train_ci": {t: ci["have"][0] for t, (_, ci) in train.items()},
            "test_ci": {t: read_eval_ci(r.evals, t, "have") for t in tasks},
            "steps": {"train": S, "test": {t: r.evals.get(t, {}).get("steps") for t in tasks}}}


def _capacity(r: _Run) -> dict:
    S = r.cfg.steps
    (task, items), = r.plan["capacity"]
    rates, intervals = r.measure(task, items, "capacity", _avg_s_c, _avg_s_c_ci)
    test = {p: {m: read_eval(r.evals, "heldout", p, "failure_rate", m) for m in ("avg_s", "avg_c")}
            for p in CAPACITY_POLICIES}
    test_ci = {p: {m: read_eval_ci(r.evals, "heldout", p, m) for m in ("avg_s", "avg_c")} for p in CAPACITY_POLICIES}
    test_source = eval_source(r.evals, "heldout", CAPACITY_POLICIES)
    if "capacity:test" in r.plan:  # eval_heldout.json lacks a variant: the whole row from episodes here
        (_, test_items), = r.plan["capacity:test"]
        test_rates, test_intervals = r.measure(task, test_items, "capacity", _avg_s_c, _avg_s_c_ci)
        test = {p: test_rates[p][0] for p in CAPACITY_POLICIES}
        test_ci = {p: test_intervals[p][0] for p in CAPACITY_POLICIES}
        test_source = analysis_source(task, "test", test_items, S, r.cfg.trials)
        r.log(f"[analysis] capacity: unseen categories from {len(test_items)} episodes here (the evaluation "
              f"lacks {', '.join(missing_policies(r.evals, 'heldout', CAPACITY_POLICIES))})")
    return {"task": "heldout", "train": {p: rates[p][0] for p in CAPACITY_POLICIES}, "test": test,
            "train_ci": {p: intervals[p][0] for p in CAPACITY_POLICIES}, "test_ci": test_ci,
            "steps": {"train": S, "test": test_source["steps"]},
            "sources": {"train": analysis_source(task, "train", items, S, r.cfg.trials), "test": test_source}}


# analysis -> its entry of analysis.json (every name of ANALYSES; a test keeps them equal)
_RESULTS: dict[str, Callable[[_Run], dict]] = {
    "n_sweep": _n_sweep, "k_sweep": _k_sweep, "noise": _noise, "valid_rate": _valid_rate, "cfg_sweep": _cfg_sweep,
    "guidance": _eval_reads("guidance"), "generators": _eval_reads("generators"), "overfitting": _overfitting,
    "capacity": _capacity,
}
