"""A verifier's robustness over training seeds: trainings on the same data that differ only in
``verifier.train.seed``, each measured as the pipeline measures its own.

    have seed-sweep --task doors --seeds 0 1 2 3 4 --out runs/seed_sweep

Uses the parsed params (``verifier.model`` with the variant's preset, the task's ``verifier.train``
with its overrides, ``env``, ``analysis``, ``executor``), the task's verifier shards and, for doors,
its assets. Each seed is one :func:`have.train.verifier_stage.train_variant` job (the function
``train_verifier@<task>`` runs, so seed 0 reproduces the pipeline's own model); the jobs run through
the executor, two at a time on two cores. Per seed: the test accuracies on decisions whose history
holds a failure (top-1, near-best top-1, pairwise) and, on doors, the failure-history valid rate
with 1 / 2 / 3 failed steps for every action sampler of the analysis (``distinct``,
``flow_weighted``, ``gt_top``; docs/design.md, "Failure-history valid rate"). Writes
``<out>/seed_<s>/`` (checkpoints, history CSV), ``<out>/seed_sweep.json``, and prints the table as
markdown, with how many seeds meet the requirements given by ``--valid-min`` / ``--accuracy-min``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Sequence

from have.eval.analysis_valid import FAILED_STEPS, analysis_door_actions, door_geometries, valid_rate
from have.executor import run_tasks
from have.models.verifier import load_verifier, variant_config
from have.sim.index import load_index
from have.train.verifier_stage import VariantJob, train_variant

__all__ = ["SAMPLERS", "seed_jobs", "sweep", "markdown_table"]

SAMPLERS = ("distinct", "flow_weighted", "gt_top")  # the valid rate's action samplers (analysis.valid_sampler)
ACCURACY = ("top1", "top1_near", "pairwise")


def seed_jobs(params, task: str, variant: str, seeds: Sequence[int], data: Path, out: Path) -> list[VariantJob]:
    """One training job per seed: the pipeline's job for (task, variant) with ``seed`` replaced."""
    vp = params.verifier
    base = vp.train_for(task)
    model = variant_config(variant, vp.model)
    return [VariantJob(task, variant, model, dataclasses.replace(base, seed=int(s)), str(data),
                       str(out / f"seed_{s}"), str(out / f"seed_{s}" / "history.csv"),
                       run_name=f"seed_sweep@{task}-{variant}-seed{s}") for s in seeds]


def sweep(params, task: str, variant: str, seeds: Sequence[int], data: Path, assets: Path | None,
          out: Path) -> dict[str, Any]:
    """Train every seed and measure it (module doc). Returns {"task", "variant", "seeds": {seed: row}}."""
    jobs = seed_jobs(params, task, variant, seeds, data, out)
    executor = dataclasses.replace(params.executor, threads_per_worker=jobs[0].train.threads)
    trained = dict(run_tasks(train_variant, jobs, executor, desc=f"seed sweep {task}/{variant}"))
    doors = None
    if task == "doors" and assets is not None:
        index = load_index(assets)
        # as the analysis: the handle-less test geometries, or the train ones of an asset set without any
        split = next((s for s in ("test", "train") if door_geometries(index.split("doors", s))), None)
        if split is not None:
            doors = {s: analysis_door_actions(index.split("doors", split), params.env,
                                              dataclasses.replace(params.analysis, valid_sampler=s)) for s in SAMPLERS}
    rows: dict[str, Any] = {}
    for i, job in enumerate(jobs):
        m = trained[i]
        row: dict[str, Any] = {k: m["test"]["failure"][k] for k in ACCURACY}
        row["best_epoch"] = m["train"]["best_epoch"]
        if doors is not None:
            model = load_verifier(Path(job.out) / "model.pt")
            a = params.analysis
            row["valid"] = {s: valid_rate(model, d, FAILED_STEPS, a.valid_histories, a.seed, job.train.points)["rows"]
                            for s, d in doors.items()}
        rows[str(job.train.seed)] = row
    return {"task": task, "variant": variant, "seeds": rows}


def _f(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f}"


def markdown_table(result: dict[str, Any], valid_min: float = 0.95, accuracy_min: float = 0.8) -> str:
    """The sweep as a markdown table, then how many seeds reach ``valid_min`` per failed-step count
    and ``accuracy_min`` in near-best top-1 and pairwise."""
    rows = result["seeds"]
    has_valid = any("valid" in r for r in rows.values())
    head = "| seed | top-1 / near-best / pairwise |" + "".join(f" valid, {s} |" for s in SAMPLERS if has_valid)
    lines = [head, "|" + " --- |" * (head.count("|") - 1)]
    for seed, r in rows.items():
        cells = [" / ".join(_f(r[k]) for k in ACCURACY)]
        if has_valid:
            cells += [" / ".join(_f(r["valid"][s].get(str(k))) for k in FAILED_STEPS) for s in SAMPLERS]
        lines.append(f"| {seed} | " + " | ".join(cells) + " |")
    n = len(rows)
    meets = [f"near-best >= {accuracy_min}: {sum((r['top1_near'] or 0) >= accuracy_min for r in rows.values())} of {n}",
             f"pairwise >= {accuracy_min}: {sum((r['pairwise'] or 0) >= accuracy_min for r in rows.values())} of {n}"]
    if has_valid:
        for k in FAILED_STEPS:
            ok = sum((r["valid"]["distinct"].get(str(k)) or 0) >= valid_min for r in rows.values())
            meets.append(f"valid ({k} failed, distinct) >= {valid_min}: {ok} of {n}")
    return "\n".join(lines) + "\n\n" + "; ".join(meets) + "\n"
