"""Stage `assets`: build the procedural objects (or index a PartNet-Mobility root) and the multimodal doors,
then check that the oracle opens them."""

import argparse
import sys
from pathlib import Path

from have.config import load_params
from have.io import write_json
from have.sim.assets import build_assets
from have.sim.index import load_index
from have.sim.oracle import group_of, oracle_check, summarize
from have.tracking import stage_run


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, required=True, help="folder for the URDFs and index.json")
    ap.add_argument("--metrics", type=Path, required=True, help="JSON metrics file")
    args = ap.parse_args(argv)

    params = load_params()
    with stage_run("assets", {"assets": params.assets, "env": params.env, "oracle": params.oracle}) as run:
        index = load_index(build_assets(params.assets, args.out))
        objects = list(index.objects.values())
        episodes = oracle_check(objects, params.env, params.oracle, params.executor)
        summary = summarize(episodes, {o.id: group_of(o) for o in objects}, params.oracle.min_success)
        summary["tasks"] = {t: {s: len(ids) for s, ids in splits.items()} for t, splits in index.tasks.items()}
        if "partnet" in index.config:  # source partnet: which folders were used, and why the others were not
            summary["partnet"] = index.config["partnet"]
            if summary["partnet"]["skipped"]:
                print(f"assets: {len(summary['partnet']['skipped'])} PartNet-Mobility folders not used "
                      f"(the reasons: {args.metrics}, 'partnet.skipped')", file=sys.stderr)
        write_json(args.metrics, {**summary, "wall_time_s": run.elapsed})
        run.log_metrics({k: v for k, v in summary.items() if isinstance(v, (int, float))})
        run.log_metrics({f"oracle_success.{g}": v["success_rate"] for g, v in summary["per_category"].items()})
        run.log_artifact(args.metrics)
        if summary["categories_below_min"]:  # reported, not fatal: later stages still have data
            print(
                f"WARNING: the oracle opened fewer than {params.oracle.min_success:.0%} of "
                f"{', '.join(summary['categories_below_min'])} (failed: {', '.join(summary['failed'])})",
                file=sys.stderr,
            )


if __name__ == "__main__":
    main()
