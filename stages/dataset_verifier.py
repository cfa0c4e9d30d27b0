"""Stage `dataset_verifier@{task}`: history trajectories with simulated, labelled proposal sets (DESIGN 3.3)."""

import argparse
import time
from pathlib import Path

from have.config import load_params
from have.data import verifier_data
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
    ap.add_argument("--figures", type=Path, required=True, help="folder for the target histogram")
    ap.add_argument("--metrics", type=Path, required=True, help="JSON metrics file")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()

    params = load_params()
    cfg, splits = params.dataset.verifier, params.dataset.splits
    with stage_run(f"dataset_verifier@{args.task}",
                   {"dataset": {"splits": splits, "verifier": cfg}, "env": params.env}) as run:
        index = load_index(args.assets)
        objects = task_objects(index, args.task, splits)
        attrs = build_attrs(args.task, "verifier", splits, cfg, params.env, [o for o, _ in objects])
        store = ShardStore(args.out)
        stale = remove_stale(store, verifier_data.shard_attrs(cfg, attrs))
        if stale:
            print(f"removed {len(stale)} stale shard(s) made with other params, code or assets; rebuilding them")
        start = time.perf_counter()
        report = verifier_data.build(store, objects, cfg, params.env, params.executor, attrs)
        build_s = time.perf_counter() - start
        removed = prune(store, [n for n, _ in verifier_data.units(objects, cfg, params.env)])
        summary = verifier_data.summarize(store, params.env.success_threshold)
        prop_targets, hist_targets = summary.pop("prop_targets"), summary.pop("hist_targets")
        figure = args.figures / "targets.png"
        verifier_data.write_histogram(prop_targets, hist_targets, figure,
                                      f"verifier data: {args.task} ({summary['samples']} trajectories)")
        built_fraction = len(report.built) / max(len(store.names()), 1)  # resumed shards cost nothing now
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
            "labelled_proposals_per_s": summary["proposals"] * built_fraction / max(build_s, 1e-9),
            "wall_time_s": time.perf_counter() - t0,
        }
        write_json(args.metrics, metrics)
        run.log_metrics({k: v for k, v in metrics.items() if isinstance(v, (int, float))})
        run.log_metrics({f"positive_fraction.{c}": v for c, v in summary["per_category_positive_fraction"].items()})
        run.log_artifact(args.metrics)
        run.log_artifact(figure)


if __name__ == "__main__":
    main()
