"""Stage `dataset_generator@{task}`: point clouds with their GT 3DAF and part mask for the generator (docs/method.md, "Generator")."""

import argparse
from pathlib import Path

from have.config import load_params
from have.data import generator_data
from have.data.stage import build_task
from have.io import write_json
from have.tracking import stage_run


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--task", required=True, help="asset task: fullset, heldout or doors")
    ap.add_argument("--assets", type=Path, required=True, help="folder of index.json (the assets stage's output)")
    ap.add_argument("--out", type=Path, required=True, help="shard folder to build (resumed if present)")
    ap.add_argument("--figures", type=Path, required=True, help="folder for the histogram figure")
    ap.add_argument("--metrics", type=Path, required=True, help="JSON metrics file")
    args = ap.parse_args(argv)

    params = load_params()
    cfg = params.dataset.generator
    with stage_run(f"dataset_generator@{args.task}",
                   {"dataset": {"splits": params.dataset.splits, "generator": cfg}, "env": params.env}) as run:
        built = build_task("generator", generator_data, args.task, args.assets, args.out, params)
        summary = generator_data.summarize(built.store)
        fractions = summary.pop("opened_fraction")
        figure = args.figures / "opened_fraction.png"
        generator_data.write_histogram(fractions, figure, f"generator data: {args.task} ({summary['samples']} samples)")
        metrics = {
            **summary,
            **built.counts(),
            "task": args.task,
            "samples_per_s": summary["samples"] * built.built_fraction / max(built.build_s, 1e-9),
            "wall_time_s": run.elapsed,
        }
        write_json(args.metrics, metrics)
        run.log_metrics({k: v for k, v in metrics.items() if isinstance(v, (int, float))})
        run.log_metrics({f"samples.{c}": n for c, n in summary["per_category"].items()})
        run.log_artifact(args.metrics)
        run.log_artifact(figure)


if __name__ == "__main__":
    main()
