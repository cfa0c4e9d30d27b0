"""Stage `analysis`: the paper's analyses of the closed-loop policies (have.eval.analysis).

N sweep (decision time and failure rate, Fig. 5), history-length sweep, noisy observation flow
(Fig. 4), the failure-history valid rate on doors (App. E.1), the CFG-scale sweep (App. E.6),
classifier guidance and conditional-generator comparisons (App. E.4-5, from the evaluation
files), the overfitting and capacity tables. Writes metrics/analysis.json and one PNG per
analysis; episodes run through the executor (params `executor`, never a dependency).
"""

import argparse
import json
from pathlib import Path

from have.config import TASKS, load_params
from have.eval.analysis import run_analyses
from have.eval.analysis_figures import draw
from have.eval.policies import PolicyConfig
from have.io import atomic_dir, write_json
from have.sim.index import load_index
from have.tracking import stage_run


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--assets", type=Path, required=True, help="asset folder (index.json)")
    ap.add_argument("--models", type=Path, required=True, help="root of the trained checkpoints")
    ap.add_argument("--eval-metrics", type=Path, required=True, help="folder of metrics/eval_<task>.json")
    ap.add_argument("--metrics", type=Path, required=True, help="analysis JSON to write")
    ap.add_argument("--figures", type=Path, required=True, help="folder for the analysis figures")
    args = ap.parse_args(argv)

    params = load_params()
    cfg = params.analysis
    samples = {t: params.verifier.samples_for(t) for t in TASKS}
    base = PolicyConfig(samples=samples[cfg.task], top_k=params.env.top_k, params=params.evaluate.policy)
    logged = {"analysis": cfg, "verifier": {"samples": params.verifier.samples}, "env": params.env,
              "evaluate": {"policy": params.evaluate.policy}}
    with stage_run("analysis", logged) as run:
        evals = {}
        for t in TASKS:
            path = args.eval_metrics / f"eval_{t}.json"
            if path.is_file():
                evals[t] = json.loads(path.read_text())
            else:
                print(f"[analysis] {path} not found: its reference values are null", flush=True)
        results, walls = run_analyses(cfg, index=load_index(args.assets), base_cfg=base, env_cfg=params.env,
                                      models_root=args.models, evals=evals, executor=params.executor,
                                      device=params.evaluate.policy.device, task_samples=samples)
        results["wall_time_s"] = {**walls, "total": run.elapsed}
        with atomic_dir(args.figures) as tmp:
            draw(results, tmp)
        write_json(args.metrics, results)
        run.log_metrics({k: v for k, v in results.items() if k != "wall_time_s"})
        run.log_metrics({f"wall_time_s.{k}": v for k, v in results["wall_time_s"].items()})
        run.log_artifact(args.metrics)
        run.log_artifact(args.figures)
        print(f"[analysis] done in {run.elapsed:.1f} s: " + ", ".join(f"{k} {v:.0f} s" for k, v in walls.items()),
              flush=True)


if __name__ == "__main__":
    main()
