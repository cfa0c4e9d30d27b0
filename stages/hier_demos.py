"""Stage `hier_demos@{task}`: scripted demonstrations of one hierarchical robosuite task, successful
episodes only, with their sub-goals, in one HDF5 file (docs/hierarchical.md, "Demos")."""

import argparse
from pathlib import Path

from have.config import load_params
from have.hier.demos import build_demos, task_clouds, write_demos
from have.hier.tasks import make_task
from have.io import write_json
from have.tracking import stage_run


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--task", required=True, help="hierarchical task (hier.tasks)")
    ap.add_argument("--out", type=Path, required=True, help="the demo HDF5 file")
    ap.add_argument("--metrics", type=Path, required=True, help="JSON metrics file")
    args = ap.parse_args(argv)

    params = load_params()
    cfg = params.hier.demos
    with stage_run(f"hier_demos@{args.task}", {"hier": {"demos": cfg}}) as run:
        demos, summary = build_demos(args.task, cfg, params.executor)
        # the clouds' points as the workers drew them: the same seed, the same model
        write_demos(args.out, args.task, demos, task_clouds(make_task(args.task), cfg), cfg)
        write_json(args.metrics, {**summary, "wall_time_s": run.elapsed})
        run.log_metrics({k: v for k, v in summary.items() if isinstance(v, (int, float))})
        run.log_artifact(args.metrics)


if __name__ == "__main__":
    main()
