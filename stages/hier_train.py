"""Stage `hier_train@{task}`: the sub-goal generator, the sub-goal verifier and the DP3-like low
level of one hierarchical robosuite task, once per training seed (`hier.train.seeds`), the seeds in
parallel through the executor (docs/hierarchical.md, "High level", "Sub-goal verifier", "Learned
low level").

Outputs: `<out>/seed_<s>/models.pt` (the models; load with have.train.hier_train.load_hier_models)
and their loss CSVs beside it; the metrics file holds each seed's last-epoch losses and accuracies
and how far its sub-goals land from the validation demos' (`subgoal_error`).
"""

import argparse
from pathlib import Path

from have.config import load_params
from have.io import atomic_dir, write_json
from have.tracking import stage_run
from have.train.hier_train import train_seeds


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--task", required=True, help="hierarchical task (have.hier.config.HIER_TASKS)")
    ap.add_argument("--demos", type=Path, required=True, help="the task's demo HDF5 file")
    ap.add_argument("--out", type=Path, required=True, help="folder of one subfolder per training seed")
    ap.add_argument("--metrics", type=Path, required=True, help="JSON metrics file")
    args = ap.parse_args(argv)

    params = load_params()
    h = params.hier
    with stage_run(f"hier_train@{args.task}", {"hier": {"generator": h.generator, "verifier": h.verifier,
                                                         "low_level": h.low_level, "train": h.train},
                                                "executor": params.executor}) as run:
        with atomic_dir(args.out) as tmp:  # absolute: a Ray worker does not share the stage's cwd
            seeds = train_seeds(h, args.task, args.demos.resolve(), tmp.resolve(), params.executor)
        write_json(args.metrics, {"task": args.task, "seeds": seeds, "wall_time_s": run.elapsed})
        run.log_metrics({f"seed_{s}.{k}": v for s, r in seeds.items() for k, v in
                         [("generator.val_mse", r["generator"]["val_mse"]),
                          ("verifier.val_accuracy", r["verifier"]["val_accuracy"]),
                          ("subgoal_error.mean", r["subgoal_error"]["mean"])]})
        run.log_artifact(args.metrics)


if __name__ == "__main__":
    main()
