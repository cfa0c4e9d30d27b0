"""Stage `theory`: closed forms and Monte Carlo of the generation-verification gap (paper Sec. 4, App. A)."""

import argparse
import re
from pathlib import Path

from have.config import load_params
from have.io import write_json
from have.reporting.theory_stage import run_theory
from have.tracking import stage_run


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--figures", type=Path, required=True, help="folder for the PNG figures")
    ap.add_argument("--tables", type=Path, required=True, help="folder for the LaTeX table")
    ap.add_argument("--metrics", type=Path, required=True, help="JSON metrics file")
    args = ap.parse_args(argv)

    cfg = load_params().theory
    with stage_run("theory", {"theory": cfg}) as run:
        metrics = run_theory(cfg, figures_dir=args.figures, tables_dir=args.tables)
        write_json(args.metrics, {**metrics, "wall_time_s": run.elapsed})
        # each worked example's n, p_G, p_V are its inputs: MLflow params, the rest are results
        inputs = {k: v for k, v in metrics.items() if re.fullmatch(r"example\d+_(n|p_g|p_v)", k)}
        run.log_params(inputs)
        run.log_metrics({k: v for k, v in metrics.items() if k not in inputs})
        run.log_artifact(args.figures, "figures")
        run.log_artifact(args.tables, "tables")


if __name__ == "__main__":
    main()
