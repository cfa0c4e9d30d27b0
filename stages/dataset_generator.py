"""Stage `dataset_generator@{task}`: point clouds with their GT 3DAF and part mask for the generator (DESIGN 3.4)."""

import argparse
import time
from pathlib import Path

from have.config import load_params
from have.data import generator_data
from have.data.schema import build_attrs, prune, remove_stale, task_objects
from have.data.shards import ShardStore
from have.io import write_json
from have.sim.index import load_index
from have.tracking import stage_run


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--task", required=True, help="asset task: fullset, heldout or doors")
    ap.add_argument("--assets", type=Path, required=True, help="folder of index.json (the assets stage's output)")
    ap.add_argument("--out", type=Path, required=True, help="shard folder to build (resumed if present)")
    ap.add_argument("--figures", type=Path, required=True, help="folder for the histogram figure")
    ap.add_argument("--metrics", type=Path, required=True, help="JSON metrics file")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()

    params = load_params()
    cfg, splits = params.dataset.generator, params.dataset.splits
    with stage_run(f"dataset_generator@{args.task}",
                   {"dataset": {"splits": splits, "generator": cfg}, "env": params.env}) as run:
        index = load_index(args.assets)
        objects = task_objects(index, args.task, splits)
        attrs = build_attrs(args.task, "generator", splits, cfg, params.env, [o for o, _ in objects])
        store = ShardStore(args.out)
        stale = remove_stale(store, generator_data.shard_attrs(cfg, attrs))
        if stale:
            print(f"removed {len(stale)} stale shard(s) made with other params, code or assets; rebuilding them")
        start = time.perf_counter()
        report = generator_data.build(store, objects, cfg, params.env, params.executor, attrs)
        build_s = time.perf_counter() - start
        removed = prune(store, [n for n, _ in generator_data.units(objects, cfg, params.env)])
        summary = generator_data.summarize(store)
        fractions = summary.pop("opened_fraction")
        figure = args.figures / "opened_fraction.png"
        generator_data.write_histogram(fractions, figure, f"generator data: {args.task} ({summary['samples']} samples)")
        metrics = {
            **summary,
            "task": args.task,
            "shards": len(store.names()),
            "shards_built": len(report.built),
            "shards_resumed": len(report.skipped),
            "shards_regenerated": [n for n, _ in report.regenerated],
            "shards_pruned": removed,
            "shards_stale": len(stale),
            "build_s": build_s,
            "samples_per_s": summary["samples"] * len(report.built) / max(len(store.names()), 1) / max(build_s, 1e-9),
            "wall_time_s": time.perf_counter() - t0,
        }
        write_json(args.metrics, metrics)
        run.log_metrics({k: v for k, v in metrics.items() if isinstance(v, (int, float))})
        run.log_metrics({f"samples.{c}": n for c, n in summary["per_category"].items()})
        run.log_artifact(args.metrics)
        run.log_artifact(figure)


if __name__ == "__main__":
    main()
