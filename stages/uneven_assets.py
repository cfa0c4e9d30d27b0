"""Stage `uneven_assets`: build the rod set and the unseen set of the pick-up task, then lift each
object at its centre of mass and beside it to check the scene (docs/uneven.md)."""

import argparse
import sys
from pathlib import Path

from have.config import load_params
from have.io import write_json
from have.sim.index import load_index
from have.tracking import stage_run
from have.uneven.assets import build_uneven_assets, check_objects


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, required=True, help="folder for the URDFs and index.json")
    ap.add_argument("--metrics", type=Path, required=True, help="JSON metrics file")
    args = ap.parse_args(argv)

    params = load_params()
    with stage_run("uneven_assets", {"uneven": {"objects": params.uneven.objects, "env": params.uneven.env}}) as run:
        index = load_index(build_uneven_assets(params.uneven.objects, args.out))
        summary = check_objects(list(index.objects.values()), params.uneven.env)
        summary["tasks"] = {t: {s: len(ids) for s, ids in splits.items()} for t, splits in index.tasks.items()}
        write_json(args.metrics, {**summary, "wall_time_s": run.elapsed})
        run.log_metrics({"oracle_success": summary["oracle_success"], "objects": summary["objects"]})
        run.log_metrics({f"{k}.{c}": v[k] for c, v in summary["per_category"].items()
                         for k in ("oracle_success", "off_com_success")})
        run.log_artifact(args.metrics)
        if summary["failed"]:
            print(f"WARNING: a lift at the centre of mass failed on {', '.join(summary['failed'])}", file=sys.stderr)


if __name__ == "__main__":
    main()
