"""Stage `verifier_summary`: how much each verifier variant loses against HAVE (table + figure).

Reads metrics/train_verifier_<task>.json of every task (its `variants`: every variant of
verifier.variants); writes a booktabs table (test split, decisions whose history holds a failed
attempt: top-1 and pairwise accuracy, change against HAVE, best per column in bold), a bar
figure, and a metrics file (have.reporting.verifier_report.variant_summary).
"""

import argparse
from pathlib import Path

from have.config import load_params
from have.io import write_json, write_text
from have.reporting.verifier_report import load_variant_metrics, variant_figure, variant_summary, variant_table_latex
from have.tracking import stage_run


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--metrics-dir", type=Path, required=True, help="folder of the train_verifier metrics files")
    ap.add_argument("--tasks", nargs="+", required=True, help="tasks (table column groups)")
    ap.add_argument("--table", type=Path, required=True, help="LaTeX table to write")
    ap.add_argument("--figure", type=Path, required=True, help="PNG figure to write")
    ap.add_argument("--metrics", type=Path, required=True, help="JSON summary metrics")
    args = ap.parse_args(argv)

    variants = load_params().verifier.variants
    with stage_run("verifier_summary", {"verifier": {"variants": variants}}) as run:
        try:
            results = load_variant_metrics(args.metrics_dir, args.tasks, variants)
        except (FileNotFoundError, KeyError) as e:
            raise SystemExit(f"verifier_summary: {e.args[0]}") from None
        write_text(args.table, variant_table_latex(results, args.tasks, variants))
        variant_figure(results, args.tasks, variants, args.figure)
        summary = variant_summary(results, args.tasks, variants)
        write_json(args.metrics, summary)
        run.log_metrics({k: v for k, v in summary.items() if isinstance(v, (int, float)) and not isinstance(v, bool)})
        run.log_artifact(args.table)
        run.log_artifact(args.figure)


if __name__ == "__main__":
    main()
