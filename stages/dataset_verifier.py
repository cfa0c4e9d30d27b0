"""Stage `dataset_verifier@{task}`: history trajectories with simulated, labelled proposal sets (docs/method.md, "Training data")."""

import argparse
from pathlib import Path

from have.config import load_params
from have.data import verifier_data
from have.data.stage import build_task
from have.io import write_json
from have.tracking import stage_run


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--task", required=True, help="asset task: fullset, heldout or doors")
    ap.add_argument("--assets", type=Path, required=True, help="folder of index.json (the assets stage's output)")
    ap.add_argument("--out", type=Path, required=True, help="shard folder to build (resumed if present)")
    ap.add_argument("--figures", type=Path, required=True, help="folder for the target histogram")
    ap.add_argument("--metrics", type=Path, required=True, help="JSON metrics file")
    args = ap.parse_args(argv)

    params = load_params()
    cfg = params.dataset.verifier_for(args.task)
    with stage_run(f"dataset_verifier@{args.task}",
                   {"dataset": {"splits": params.dataset.splits, "verifier": cfg}, "env": params.env}) as run:
        built = build_task("verifier", verifier_data, args.task, args.assets, args.out, params)
        summary = verifier_data.summarize(built.store, params.env.success_threshold)
        prop_targets, hist_targets = summary.pop("prop_targets"), summary.pop("hist_targets")
        figure = args.figures / "targets.png"
        verifier_data.write_histogram(prop_targets, hist_targets, figure,
                                      f"verifier data: {args.task} ({summary['samples']} trajectories)")
        metrics = {
            **summary,
            **built.counts(),
            "task": args.task,
            "labelled_proposals_per_s": summary["proposals"] * built.built_fraction / max(built.build_s, 1e-9),
            "wall_time_s": run.elapsed,
        }
        write_json(args.metrics, metrics)
        run.log_metrics({k: v for k, v in metrics.items() if isinstance(v, (int, float))})
        run.log_metrics({f"positive_fraction.{c}": v for c, v in summary["per_category_positive_fraction"].items()})
        run.log_artifact(args.metrics)
        run.log_artifact(figure)


if __name__ == "__main__":
    main()
