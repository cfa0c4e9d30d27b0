"""Stage `hier_eval@{task}`: TAX3D (one sampled sub-goal) against TAX3D + Verifier (the verifier's
pick of `hier.eval.samples`) in closed loop, with the goal-reaching low level and with the DP3-like
learned one (the `_dp3` rows), on the same initial states for every policy and training seed, and
the demo script's own sub-goals as the reference row (have.eval.hier_eval; docs/hierarchical.md, "Evaluation"). Episodes run through the executor.

The metrics file holds per policy the success rate per training seed, mean and std over seeds (the
paper's table), a 95% bootstrap interval over the initial states, the paired gain of the verifier,
and every episode's record.
"""

import argparse
from pathlib import Path

from have.config import load_params
from have.eval.hier_eval import evaluate
from have.io import write_json
from have.tracking import stage_run


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--task", required=True, help="hierarchical task (have.hier.config.HIER_TASKS)")
    ap.add_argument("--models", type=Path, required=True, help="the hier_train output folder of the task")
    ap.add_argument("--metrics", type=Path, required=True, help="JSON metrics file")
    args = ap.parse_args(argv)

    params = load_params()
    h = params.hier
    with stage_run(f"hier_eval@{args.task}", {"hier": {"eval": h.eval, "train": {"seeds": h.train.seeds}},
                                              "executor": params.executor}) as run:
        rows, summary = evaluate(h, args.task, args.models.resolve(), params.executor)
        write_json(args.metrics, {"task": args.task, **summary, "headline_low_level": h.eval.headline_low_level,
                                  "wall_time_s": run.elapsed, "episodes": rows})
        run.log_metrics({f"{p}.success": v["mean"] for p, v in summary["policies"].items() if v["mean"] is not None})
        run.log_artifact(args.metrics)
        for p, v in summary["policies"].items():
            print(f"[hier_eval@{args.task}] {p}: success {v['mean']:.2f} ({v['episodes']} episodes)", flush=True)


if __name__ == "__main__":
    main()
