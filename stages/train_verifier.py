"""Stage `train_verifier@{task}`: train every verifier variant of the task (`verifier.variants`, or its
`verifier.task_variants` entry) on a task's data.

The variants train in parallel through the executor (have.train.verifier_stage.train_variant:
one folder, one history CSV and one MLflow run per variant). Outputs: `<out>/<variant>/checkpoint.pt`
(last epoch, the resume point) and `model.pt` (best epoch; load with
have.models.verifier.load_verifier); one metrics file holding every variant's metrics under
`variants`; `<history>/<variant>.csv`. Folders of variants no longer listed are removed.
"""

import argparse
import dataclasses
import shutil
from pathlib import Path

from have.config import load_params
from have.executor import run_tasks
from have.io import write_json
from have.models.verifier import variant_config
from have.tracking import stage_run
from have.train.verifier_stage import VariantJob, by_cost, train_variant


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--task", required=True, help="fullset, heldout, doors or uneven")
    ap.add_argument("--data", type=Path, required=True, help="the task's verifier shard folder")
    ap.add_argument("--out", type=Path, required=True, help="folder of one subfolder per variant")
    ap.add_argument("--metrics", type=Path, required=True, help="JSON metrics file (every variant)")
    ap.add_argument("--history", type=Path, required=True, help="folder of per-variant epoch CSVs (DVC plots)")
    args = ap.parse_args(argv)

    params = load_params()
    vp = params.verifier
    tc = vp.train_for(args.task)
    variants = vp.variants_for(args.task)
    # one torch thread per worker: the variants, not the threads, use the cores
    executor = dataclasses.replace(params.executor, threads_per_worker=tc.threads)
    with stage_run(f"train_verifier@{args.task}", {"verifier": {"model": vp.model, "train": tc,
                                                               "variants": variants},
                                                  "task": args.task, "executor": executor}) as run:
        for stale in (args.out, args.history):
            if stale.is_dir():
                for p in stale.iterdir():
                    if p.stem not in variants:
                        (shutil.rmtree if p.is_dir() else Path.unlink)(p)
        # absolute: a worker of a Ray cluster does not run in the stage's working directory
        jobs = [VariantJob(args.task, v, variant_config(v, vp.model), tc, str(args.data.resolve()),
                           str((args.out / v).resolve()), str((args.history / f"{v}.csv").resolve()))
                for v in by_cost(variants)]
        results = {}
        for i, metrics in run_tasks(train_variant, jobs, executor, desc=f"train_verifier@{args.task}"):
            results[jobs[i].variant] = metrics
        metrics = {"task": args.task, "variants": {v: results[v] for v in variants}, "wall_time_s": run.elapsed}
        write_json(args.metrics, metrics)
        run.log_metrics({f"{v}.test.failure.{k}": m["test"]["failure"][k] for v, m in results.items()
                         for k in ("top1", "top1_near", "pairwise") if m["test"]["failure"][k] is not None})
        run.log_artifact(args.metrics)


if __name__ == "__main__":
    main()
