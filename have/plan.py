"""What a parameter set would cost: ``have plan``, from the committed run's stage times.

    have plan --overrides docs/paper_scale.yaml        # the paper's scale, on this machine's costs

The estimate starts from the stage times of the run whose ``metrics/*.json`` are at hand (the
committed default run: README, "Measured") and scales each stage by the ratio of the work the
plan asks for to the work that run did, stage by stage:

* data: trajectories (verifier) or samples (generator) per joint, x proposals per set, x objects;
* trainings: optimiser steps x the time of one step, measured here, now, side by side for the
  run's model and the plan's on a synthetic batch of the shapes each trains on
  (:func:`step_seconds`); the generators' evaluation scales with the step time;
* evaluations: episodes (trials x objects x policies) x steps per episode x the cost of a step,
  whose decision part (from the run's measured decision times) scales with N;
* the robosuite stages: demos by their count, the sub-goal trainings by demos x epochs x seeds,
  their evaluations by episodes (rows x seeds x episodes per row);
* everything else (theory, assets, analyses, report) is kept as measured.

Parallel stages (datasets, evaluations, the verifier variants) spread over workers; the others
are one process. GPU hours: the training stages' CPU hours divided by ``gpu_speedup``, an
assumption (no GPU was measured on this machine), stated in the output. Early stopping, the
size of the camera's cloud (``env.points``) in the simulation stages, the analyses' own grids and
the object counts of a PartNet-Mobility root are not modelled: the numbers are an order of
magnitude to plan a cluster by, not a promise.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from have.config import Params

__all__ = ["StageCost", "merge_overrides", "plan", "step_seconds", "workers_for", "render"]

HOUR = 3600.0
GENERATOR_KINDS = ("generator", "cond_generator", "flowbot3d")


@dataclass(frozen=True)
class StageCost:
    """One stage of the plan."""

    stage: str  # dvc stage name, e.g. dataset_verifier@doors
    measured_s: float  # wall time in the run the metrics come from
    cpu_s: float  # estimated CPU-seconds of the plan
    parallel: bool  # spreads over workers (datasets, evaluations, verifier variants)
    training: bool  # would run on a GPU
    why: str  # the factors, in words
    jobs: int = 1  # independent trainings in it (the verifier variants), each on one GPU


def merge_overrides(base: dict, over: dict) -> dict:
    """``base`` with ``over`` merged in: mappings key by key, an empty mapping or any other value
    replacing the entry (docs/paper_scale.yaml)."""
    out = dict(base)
    for k, v in over.items():
        out[k] = merge_overrides(out[k], v) if isinstance(v, dict) and v and isinstance(out.get(k), dict) else v
    return out


def _metrics(root: Path, name: str) -> dict[str, Any] | None:
    f = root / f"{name}.json"
    return json.loads(f.read_text()) if f.is_file() else None


def _ratio(new: float, old: float) -> float:
    return float(new) / float(old) if old else 1.0


def _objects_ratio(run: Params, new: Params, task: str) -> float:
    """Objects of the task (train and test alike) in the plan over the run."""
    if task == "doors":
        return _ratio(new.assets.doors.geometries, run.assets.doors.geometries)
    if task in ("fullset", "heldout"):
        return _ratio(new.assets.instances_per_category, run.assets.instances_per_category)
    return 1.0


def _generator_data_ratio(run: Params, new: Params) -> float:
    """Generator samples per joint in the plan over the run (the extra closed ones included)."""
    g0, g1 = run.dataset.generator, new.dataset.generator
    return _ratio(g1.samples_per_joint + g1.extra_closed, g0.samples_per_joint + g0.extra_closed)


def _eval_objects_ratio(run: Params, new: Params, task: str, objects: int, categories: int) -> float:
    """Objects per category evaluated: min(cap, objects the assets give); the run's cap taken as binding."""
    per_cat = objects / max(1, categories)
    uncapped = per_cat * _objects_ratio(run, new, task)
    cap = new.evaluate.objects_per_category(task)
    return (min(cap, uncapped) if cap else uncapped) / per_cat if per_cat else 1.0


# -- measured step times -----------------------------------------------------------------------------

def _best_of(fn: Callable[[], None], reps: int) -> float:
    fn()  # warm-up: allocation, first-call dispatch
    best = math.inf
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def step_seconds(kind: str, params: Params, task: str, reps: int = 2, batch: int = 2) -> float:
    """Seconds of one optimiser step (loss, backward, AdamW) of ``kind`` (a generator kind or
    ``verifier``) as ``params`` trains it on ``task``, on random inputs of its shapes, 1 thread.
    Timed on ``batch`` examples and scaled to the configured batch size (a paper-scale batch
    does not fit in this machine's memory; the step time grows about linearly with the batch)."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        torch.manual_seed(0)
        if kind == "verifier":
            from have.models.verifier import build_verifier, variant_config
            from have.train.toy import toy_verifier_batch

            tc = params.verifier.train_for(task)
            cfg = variant_config("have", params.verifier.model)
            model = build_verifier(cfg).train()
            points = tc.points or params.env.points
            proposals = tc.proposals or 24  # 0 = every proposal of a set (~24 in the default data)
            history = tc.max_history or params.dataset.verifier_for(task).long_history_max
            size = tc.batch_size
            data = toy_verifier_batch(min(batch, size), points, proposals, history)
            lr, wd = tc.lr, tc.weight_decay
        else:
            from have.models.registry import MODELS, build_model
            from have.train.toy import ToyFlowDataset

            section = getattr(params, kind)
            model = build_model(kind, section.model).train()
            hist = 4 if MODELS[kind].history else 0
            size = section.train.batch_size
            toy = ToyFlowDataset(min(batch, size), section.model.points, max_history=hist)
            data = toy.collate_fn([toy[i] for i in range(len(toy))])
            lr, wd = section.train.lr, section.train.weight_decay
        opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=wd, fused=True)

        def step() -> None:
            opt.zero_grad(set_to_none=True)
            loss, _ = model.loss(data)
            loss.backward()
            opt.step()

        return _best_of(step, reps) * size / min(batch, size)
    finally:
        torch.set_num_threads(threads)


# -- the plan ----------------------------------------------------------------------------------------

def _dataset_costs(run: Params, new: Params, mroot: Path, task: str) -> list[StageCost]:
    out = []
    m = _metrics(mroot, f"dataset_generator_{task}")
    if m:
        f = _generator_data_ratio(run, new) * _objects_ratio(run, new, task)
        out.append(StageCost(f"dataset_generator@{task}", m["wall_time_s"], 2 * m["wall_time_s"] * f, True, False,
                             f"x{f:.3g} samples"))
    m = _metrics(mroot, f"dataset_verifier_{task}")
    if m:
        v0, v1 = run.dataset.verifier_for(task), new.dataset.verifier_for(task)

        share = run.assets.doors.train_fraction if task == "doors" else run.assets.train_fraction

        def trajectories(v):  # train and test splits (each at its own count per joint)
            test = v.test_trajectories_per_joint or v.trajectories_per_joint
            return v.trajectories_per_joint * share + test * (1 - share)

        def extras(v):
            return v.curated_proposals + v.uniform_proposals + v.object_proposals + v.flow_proposals + v.moved_proposals

        per_set = m["proposals"] / max(1, m["samples"])
        fp = (per_set + extras(v1) - extras(v0)) / per_set
        ft = _ratio(trajectories(v1), trajectories(v0))
        f = ft * fp * _objects_ratio(run, new, task)
        out.append(StageCost(f"dataset_verifier@{task}", m["wall_time_s"], 2 * m["wall_time_s"] * f, True, False,
                             f"x{ft:.3g} trajectories, x{fp:.3g} proposals per set"))
    return out


def _generator_costs(run: Params, new: Params, mroot: Path, task: str, steps: dict) -> list[StageCost]:
    out = []
    for kind in GENERATOR_KINDS:
        m = _metrics(mroot, f"train_{kind}_{task}")
        if not m:
            continue
        s0, s1 = getattr(run, kind), getattr(new, kind)
        data = _objects_ratio(run, new, task) * (
            _ratio(new.dataset.verifier_for(task).trajectories_per_joint, run.dataset.verifier_for(task).trajectories_per_joint)
            if kind == "cond_generator" else _generator_data_ratio(run, new))
        train_examples = m["train_examples"] * data
        # whole passes until min_epoch_examples (have.train.generator_eval.RepeatDataset)
        epoch_examples = train_examples * max(1, math.ceil(s1.data.min_epoch_examples / train_examples))
        steps_run = m["epochs"] * math.ceil(m["epoch_examples"] / s0.train.batch_size)
        steps_new = s1.train.epochs * math.ceil(epoch_examples / s1.train.batch_size)
        t = steps[(kind, "new")] / steps[(kind, "run")]
        cpu = (m["train_s"] * _ratio(steps_new, steps_run) + m["eval_s"]) * t + (m["wall_time_s"] - m["train_s"] - m["eval_s"])
        out.append(StageCost(f"train_{kind}@{task}", m["wall_time_s"], cpu, False, True,
                             f"{steps_new} steps (run {steps_run}) x{t:.3g} step time"))
    return out


def _verifier_costs(run: Params, new: Params, mroot: Path, task: str, steps: dict) -> list[StageCost]:
    m = _metrics(mroot, f"train_verifier_{task}")
    if not m:
        return []
    d = _metrics(mroot, f"dataset_verifier_{task}") or {"samples": 0}

    def total_steps(p: Params, samples: float) -> int:
        tc = p.verifier.train_for(task)
        per_epoch = tc.steps_per_epoch or math.ceil(samples * (1 - tc.val_fraction) / tc.batch_size)
        return tc.epochs * per_epoch * len(p.verifier.variants_for(task))

    v0, v1 = run.dataset.verifier_for(task), new.dataset.verifier_for(task)
    samples_new = d["samples"] * _ratio(v1.trajectories_per_joint, v0.trajectories_per_joint) * _objects_ratio(run, new, task)
    n0, n1 = total_steps(run, d["samples"]), total_steps(new, samples_new)
    t = steps[("verifier", f"new@{task}")] / steps[("verifier", f"run@{task}")]
    cpu = 2 * m["wall_time_s"] * _ratio(n1, n0) * t  # two variants at a time in the run
    variants = len(new.verifier.variants_for(task))
    return [StageCost(f"train_verifier@{task}", m["wall_time_s"], cpu, True, True,
                      f"{n1} steps over {variants} variants (run {n0}) x{t:.3g} step time", jobs=variants)]


def _evaluation_cost(run: Params, new: Params, mroot: Path, task: str, step_ratio: float) -> StageCost | None:
    m = _metrics(mroot, f"eval_{task}")
    if not m:
        return None
    budget0, budget1 = run.evaluate.steps_for(task), new.evaluate.steps_for(task)
    decisions = 0.0
    for p in m["policies"].values():  # decision time of the run: episodes x steps taken x time per step
        fail = p["failure_rate"]["avg_s"]
        to_open = p["steps_to_open"]["mean"] or budget0
        steps_taken = fail * budget0 + (1 - fail) * min(to_open, budget0)
        decisions += p["episodes"] * steps_taken * p["decision_s"]["total"]
    cpu_run = 2 * m["wall_time_s"]
    decisions = min(decisions, cpu_run)
    n = _ratio(new.verifier.samples_for(task), run.verifier.samples_for(task))
    objects = next(iter(m["policies"].values()))["objects"]
    fe = (_ratio(new.evaluate.trials_for(task), run.evaluate.trials_for(task))
          * _eval_objects_ratio(run, new, task, objects, len(m["categories"]))
          * _ratio(len(new.evaluate.policies_for(task)), len(run.evaluate.policies_for(task))))
    fs = _ratio(budget1, budget0)
    cpu = fe * fs * ((cpu_run - decisions) + decisions * n * step_ratio)
    return StageCost(f"evaluate@{task}", m["wall_time_s"], cpu, True, False,
                     f"x{fe:.3g} episodes, x{fs:.3g} step budget, decisions ({decisions / cpu_run:.0%} of the run) "
                     f"x{n:.3g} N x{step_ratio:.3g} model time")


def _hier_costs(run: Params, new: Params, mroot: Path) -> list[StageCost]:
    """The robosuite stages: demos by their count; trainings by demos x epochs of each model
    (weighted by its share of the run's epoch times); evaluations by episodes per row."""
    h0, h1 = run.hier, new.hier
    fd = _ratio(h1.demos.episodes, h0.demos.episodes)
    out = []
    for f in sorted(mroot.glob("hier_demos_*.json")):
        w = json.loads(f.read_text())["wall_time_s"]
        out.append(StageCost(f"hier_demos@{f.stem[len('hier_demos_'):]}", w, 2 * w * fd, True, False, f"x{fd:.3g} demos"))
    for f in sorted(mroot.glob("hier_train_*.json")):
        m = json.loads(f.read_text())
        task = f.stem[len("hier_train_"):]
        e0, e1 = h0.train.epochs(), h1.train.epochs()
        # each model's measured seconds per epoch (mean over seeds) weighs its change of epochs; a run
        # that did not record them weighs every model alike
        per_epoch = {k: sum(r[k]["seconds"] for r in m["seeds"].values()) / len(m["seeds"]) / e0[k] if e0[k] else 0.0
                     for k in e0 if all("seconds" in r.get(k, {}) for r in m["seeds"].values())} or {k: 1.0 for k in e0}
        fe = _ratio(sum(per_epoch.get(k, 0.0) * e1[k] for k in e1), sum(per_epoch.get(k, 0.0) * e0[k] for k in e0))
        fs = _ratio(len(h1.train.seeds), len(h0.train.seeds))
        out.append(StageCost(f"hier_train@{task}", m["wall_time_s"], 2 * m["wall_time_s"] * fd * fe * fs, True, True,
                             f"x{fd:.3g} demos, x{fe:.3g} epochs, x{fs:.3g} seeds", jobs=len(h1.train.seeds)))
    for f in sorted(mroot.glob("hier_eval_*.json")):
        m = json.loads(f.read_text())
        task = f.stem[len("hier_eval_"):]
        episodes = lambda h: sum(h.eval.episodes_for(p) * (1 if p == "oracle_subgoals" else len(h.train.seeds))  # noqa: E731
                                 for p in h.eval.policies)
        fe = _ratio(episodes(h1), episodes(h0))
        out.append(StageCost(f"hier_eval@{task}", m["wall_time_s"], 2 * m["wall_time_s"] * fe, True, False,
                             f"x{fe:.3g} episodes"))
    return out


def plan(run: Params, new: Params, metrics: Path, tasks: tuple[str, ...],
         step_time: Callable[[str, Params, str], float] = step_seconds,
         progress: Callable[[str], None] = print) -> list[StageCost]:
    """Every stage's estimated cost under ``new``, scaled from ``run`` and its ``metrics`` folder;
    ``step_time(kind, params, task)`` gives a training step's seconds (:func:`step_seconds`)."""
    steps: dict[tuple[str, str], float] = {}
    for kind in GENERATOR_KINDS:
        progress(f"timing one {kind} step: the run's model, then the plan's")
        steps[(kind, "run")] = step_time(kind, run, "fullset")
        steps[(kind, "new")] = step_time(kind, new, "fullset")
    for task in tasks:
        progress(f"timing one verifier step on {task}: the run's, then the plan's")
        steps[("verifier", f"run@{task}")] = step_time("verifier", run, task)
        steps[("verifier", f"new@{task}")] = step_time("verifier", new, task)
    costs: list[StageCost] = []
    for name in ("theory", "assets", "uneven_assets"):
        m = _metrics(metrics, name)
        if m and m.get("wall_time_s"):
            costs.append(StageCost(name, m["wall_time_s"], m["wall_time_s"], False, False, "as measured"))
    costs += _hier_costs(run, new, metrics)
    for task in tasks:
        costs += _dataset_costs(run, new, metrics, task)
        costs += _generator_costs(run, new, metrics, task, steps)
        costs += _verifier_costs(run, new, metrics, task, steps)
        # a decision's model time: N proposals through the generator and the verifier, taken to cost
        # like one training example of each
        def per_example(p: Params, which: str) -> float:
            return (steps[("generator", which)] / p.generator.train.batch_size
                    + steps[("verifier", f"{which}@{task}")] / p.verifier.train_for(task).batch_size)

        ratio = per_example(new, "new") / per_example(run, "run")
        ev = _evaluation_cost(run, new, metrics, task, ratio)
        if ev is not None:
            costs.append(ev)
    for name in ("analysis", "analysis_uneven"):
        m = _metrics(metrics, name)
        if m:
            w = m["wall_time_s"]["total"] if isinstance(m["wall_time_s"], dict) else m["wall_time_s"]
            costs.append(StageCost(name, w, 2 * w, True, False, "as measured (its grids are their own params)"))
    return costs


def _makespan(jobs: list[float], gpus: int) -> float:
    """Longest-first assignment of independent jobs to ``gpus``: the last one's finish time."""
    load = [0.0] * gpus
    for j in sorted(jobs, reverse=True):
        load[load.index(min(load))] += j
    return max(load, default=0.0)


def workers_for(costs: list[StageCost], hours: float, gpu_speedup: float, gpus: int) -> int | None:
    """Ray workers of one CPU that bring the DAG under ``hours`` when its trainings (independent of
    each other once the data exist) share ``gpus`` GPUs, the data stages before and the evaluations
    after them spread over the workers, and the one-process CPU stages run one after another;
    None if the trainings and those stages alone take longer."""
    jobs = [c.cpu_s / gpu_speedup / c.jobs for c in costs if c.training for _ in range(c.jobs)]
    serial = sum(c.cpu_s for c in costs if not c.training and not c.parallel) + _makespan(jobs, gpus)
    parallel = sum(c.cpu_s for c in costs if c.parallel and not c.training)
    left = hours * HOUR - serial
    return max(1, math.ceil(parallel / left)) if left > 0 else None


def render(costs: list[StageCost], gpu_speedup: float, hours: float, machine: str) -> str:
    """The plan as a text table with its totals and the worker count for ``hours``."""
    lines = [f"{'stage':34s}{'run s':>9s}{'CPU h':>10s}{'GPU h*':>9s}  par  factors"]
    for c in costs:
        gpu = f"{c.cpu_s / gpu_speedup / HOUR:9.2f}" if c.training else f"{'':9s}"
        lines.append(f"{c.stage:34s}{c.measured_s:9.0f}{c.cpu_s / HOUR:10.2f}{gpu}  {'yes' if c.parallel else ' no'}  {c.why}")
    cpu = sum(c.cpu_s for c in costs) / HOUR
    train_cpu = sum(c.cpu_s for c in costs if c.training) / HOUR
    lines += ["", f"total {cpu:.1f} CPU-hours (of which trainings {train_cpu:.1f}); trainings on one GPU: "
                  f"{train_cpu / gpu_speedup:.1f} GPU-hours",
              f"* GPU hours assume a GPU {gpu_speedup:g}x faster than one core of this machine per training step "
              "(--gpu-speedup; not measured here)",
              f"per-item costs: {machine}"]
    lines.append(f"Ray workers of one CPU for the whole DAG in under {hours:g} h, by GPUs shared by the trainings:")
    for gpus in (1, 2, 4, 8, 16, 32, 64):
        w = workers_for(costs, hours, gpu_speedup, gpus)
        lines.append(f"  {gpus:3d} GPU(s): " + (f"{w} worker(s)" if w else "not possible (the trainings alone take longer)"))
    longest = max((c for c in costs if c.training), key=lambda c: c.cpu_s / c.jobs, default=None)
    if longest is not None:
        h = longest.cpu_s / longest.jobs / HOUR
        lines.append(f"the longest single training ({longest.stage}{', one variant' if longest.jobs > 1 else ''}) "
                     f"is {h:.0f} CPU-hours: {h / gpu_speedup:.1f} h on one GPU at the assumed speed-up; under "
                     f"{hours:g} h it needs {h / hours:.0f}x one core here (a faster GPU, or DDP over several)")
    return "\n".join(lines)
