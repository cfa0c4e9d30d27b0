"""Stage `dataset_{generator,verifier}@{task}`: one task's training data of one kind (docs/method.md, "Training data").

`--kind generator`: point clouds with their GT 3DAF and part mask for the generators;
`--kind verifier`: history trajectories with simulated, labelled proposal sets. Shards are
resumed when present (have.data.stage.build_task); metrics and a histogram figure per task.
"""

import argparse
from pathlib import Path

from have.config import load_params
from have.data.stage import BUILDERS, build_task, dataset_report
from have.io import write_json
from have.tracking import stage_run


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--kind", required=True, choices=sorted(BUILDERS), help="which data to build")
    ap.add_argument("--task", required=True, help="task: fullset, heldout, doors or uneven")
    ap.add_argument("--assets", type=Path, required=True, help="folder of index.json (the assets or uneven_assets stage's output)")
    ap.add_argument("--out", type=Path, required=True, help="shard folder to build (resumed if present)")
    ap.add_argument("--figures", type=Path, required=True, help="folder for the histogram figure")
    ap.add_argument("--metrics", type=Path, required=True, help="JSON metrics file")
    args = ap.parse_args(argv)

    params = load_params()
    section = {"splits": params.dataset.splits, args.kind: params.dataset.for_task(args.kind, args.task)}
    with stage_run(f"dataset_{args.kind}@{args.task}", {"dataset": section, "env": params.env_for(args.task)}) as run:
        built = build_task(args.kind, args.task, args.assets, args.out, params)
        metrics, figure, per_category = dataset_report(args.kind, built, args.task, args.figures, params)
        metrics["wall_time_s"] = run.elapsed
        write_json(args.metrics, metrics)
        run.log_metrics({k: v for k, v in metrics.items() if isinstance(v, (int, float))})
        run.log_metrics(per_category)
        run.log_artifact(args.metrics)
        run.log_artifact(figure)


if __name__ == "__main__":
    main()
