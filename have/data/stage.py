"""What both dataset stages do around their kind's builder: select the task's objects, drop stale
shards, build (resuming the rest), prune shards that no longer belong, count what happened, and
summarise the data (metrics and a histogram figure). ``stages/dataset.py --kind {generator,verifier}``
is the one stage script of both kinds."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

from have.data import generator_data, verifier_data
from have.data.schema import build_attrs, prune, remove_stale, task_objects
from have.data.shards import BuildReport, ShardStore
from have.sim.index import load_index


BUILDERS: dict[str, ModuleType] = {"generator": generator_data, "verifier": verifier_data}  # kind -> its builder


@dataclass
class TaskBuild:
    """The outcome of building one task's shard folder."""

    store: ShardStore  # the built folder
    report: BuildReport  # built / resumed / regenerated shards
    stale: list[str]  # shards removed because params, code or assets changed
    pruned: list[str]  # shards removed because they no longer belong to the task
    build_s: float  # seconds spent simulating (resumed shards cost nothing)

    def counts(self) -> dict:
        """The shard bookkeeping every dataset stage reports in its metrics."""
        return {
            "shards": len(self.store.names()),
            "shards_built": len(self.report.built),
            "shards_resumed": len(self.report.skipped),
            "shards_regenerated": [n for n, _ in self.report.regenerated],
            "shards_pruned": self.pruned,
            "shards_stale": len(self.stale),
            "build_s": self.build_s,
        }

    @property
    def built_fraction(self) -> float:
        """Share of the shards built in this run (the rest were resumed)."""
        return len(self.report.built) / max(len(self.store.names()), 1)


def build_task(kind: str, task: str, assets: Path, out: Path, params) -> TaskBuild:
    """Build `task`'s shards of `kind` ("generator" | "verifier"; its module in :data:`BUILDERS`:
    ``shard_attrs``, ``build``, ``units``) from the validated `params`."""
    builder = BUILDERS[kind]
    cfg, splits, env = params.dataset.for_task(kind, task), params.dataset.splits, params.env_for(task)
    objects = task_objects(load_index(assets), task, splits)
    attrs = build_attrs(task, kind, splits, cfg, env, [o for o, _ in objects])
    store = ShardStore(out)
    stale = remove_stale(store, builder.shard_attrs(cfg, attrs))
    if stale:
        print(f"removed {len(stale)} stale shard(s) made with other params, code or assets; rebuilding them")
    start = time.perf_counter()
    report = builder.build(store, objects, cfg, env, params.executor, attrs)
    build_s = time.perf_counter() - start
    pruned = prune(store, [n for n, _ in builder.units(objects, cfg, env)])
    return TaskBuild(store, report, stale, pruned, build_s)


def dataset_report(kind: str, built: TaskBuild, task: str, figures: Path, params) -> tuple[dict, Path, dict]:
    """(metrics, figure, per-category metrics) of a built task: the kind's summary, the shard
    counts, the build rate; the figure is written to ``figures`` (the generator data's opened
    fractions, or the verifier data's proposal and history targets)."""
    if kind == "generator":
        summary = generator_data.summarize(built.store)
        figure = figures / "opened_fraction.png"
        generator_data.write_histogram(summary.pop("opened_fraction"), figure,
                                       f"generator data: {task} ({summary['samples']} samples)")
        rate = {"samples_per_s": summary["samples"] * built.built_fraction / max(built.build_s, 1e-9)}
        per_category = {f"samples.{c}": n for c, n in summary["per_category"].items()}
    elif kind == "verifier":
        summary = verifier_data.summarize(built.store, params.env_for(task).success_threshold)
        figure = figures / "targets.png"
        verifier_data.write_histogram(summary.pop("prop_targets"), summary.pop("hist_targets"), figure,
                                      f"verifier data: {task} ({summary['samples']} trajectories)")
        rate = {"labelled_proposals_per_s": summary["proposals"] * built.built_fraction / max(built.build_s, 1e-9)}
        per_category = {f"positive_fraction.{c}": v for c, v in summary["per_category_positive_fraction"].items()}
    else:
        raise ValueError(f"unknown dataset kind {kind!r}; valid: {', '.join(BUILDERS)}")
    metrics: dict[str, Any] = {**summary, **built.counts(), "task": task, **rate}
    return metrics, figure, per_category
