"""Stage `analysis_uneven`: did the pick-up policies use what the tilts told them? (paper Fig. 4)

Reads the pick-up evaluation's episodes (the rod set: the evaluation's ``train`` split) and counts,
per policy, the choices after the first attempt that fall inside the CoM interval the earlier
tilts allow (have.uneven.analysis), with 95% Wilson intervals; draws the episode
``uneven.analysis.example`` / ``trial`` of each policy of ``uneven.analysis.policies`` side by side.
"""

import argparse
import csv
from pathlib import Path

from have.config import load_params
from have.eval.outputs import parse_lifts
from have.io import atomic_dir, write_json
from have.sim.index import load_index
from have.tracking import stage_run
from have.uneven.analysis import draw_episodes, interval_summary


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--episodes", type=Path, required=True, help="the pick-up evaluation's episode CSV")
    ap.add_argument("--assets", type=Path, required=True, help="the uneven objects' folder (index.json)")
    ap.add_argument("--metrics", type=Path, required=True, help="JSON metrics file")
    ap.add_argument("--figures", type=Path, required=True, help="folder for the figure")
    args = ap.parse_args(argv)

    params = load_params()
    cfg, env = params.uneven.analysis, params.uneven.env
    with stage_run("analysis_uneven", {"uneven": {"analysis": cfg, "env": env}}) as run:
        index = load_index(args.assets)
        rods = set(index.tasks["uneven"]["train"])
        with args.episodes.open(newline="") as f:
            rows = [r for r in csv.DictReader(f) if r["object"] in rods]
        if not rows:
            raise SystemExit(f"analysis_uneven: {args.episodes} holds no rod-set episode (objects {sorted(rods)[:3]}...)")
        episodes = [{"policy": r["policy"], "object": r["object"], "trial": int(r["trial"]),
                     "lifts": parse_lifts(r["lifts"])} for r in rows]
        meta = {i: index.get(i).meta for i in rods}
        summary = interval_summary(episodes, meta, env.tilt_threshold)
        panels = []
        for policy in cfg.policies:
            ep = next((e for e in episodes if e["policy"] == policy and e["object"] == cfg.example
                       and e["trial"] == cfg.trial), None)
            if ep is None:
                raise SystemExit(f"analysis_uneven: no episode of {policy!r} on {cfg.example!r} trial {cfg.trial} "
                                 f"in {args.episodes}")
            panels.append((f"{policy} on {cfg.example} (trial {cfg.trial})", meta[cfg.example], ep["lifts"]))
        with atomic_dir(args.figures) as tmp:
            draw_episodes(panels, tmp / "com_interval.png", env.tilt_threshold, env.spatula_size[0] / 2)
        metrics = {"inside_interval": summary, "example": {"object": cfg.example, "trial": cfg.trial},
                   "wall_time_s": run.elapsed}
        write_json(args.metrics, metrics)
        run.log_metrics({f"{p}.inside_fraction": v["inside_fraction"] for p, v in summary.items()
                         if v["inside_fraction"] is not None})
        run.log_artifact(args.metrics)
        run.log_artifact(args.figures)
        for p, v in summary.items():
            frac = "--" if v["inside_fraction"] is None else f"{v['inside_fraction']:.2f}"
            print(f"[analysis_uneven] {p:<16} inside the CoM interval: {frac} of {v['choices']} choices")


if __name__ == "__main__":
    main()
