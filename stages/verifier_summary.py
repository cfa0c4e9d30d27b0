"""Stage `verifier_summary`: how much each verifier variant loses against HAVE (table + figure).

Reads metrics/train_verifier_<task>.json of every task (its `variants`: every variant of
verifier.variants); writes a booktabs table (test split, decisions whose history holds a failed
attempt: top-1 and pairwise accuracy, change against HAVE, best per column in bold), a bar
figure, and a metrics file with every variant's top-1, near-best top-1 and pairwise accuracy, each
task's top1_near_random (have.train.verifier_eval) and HAVE's doors numbers against the quality
targets (0.8, on the strict top-1).
"""

import argparse
import json
from pathlib import Path

from have.config import load_params
from have.io import write_json, write_text
from have.tracking import stage_run
from have.reporting.verifier_report import variant_figure, variant_table_latex

TARGET = 0.8  # doors test, history with a failure: top-1 and pairwise accuracy (the verifier's quality target)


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
        results: dict = {}
        for task in args.tasks:
            path = args.metrics_dir / f"train_verifier_{task}.json"
            if not path.is_file():
                raise SystemExit(f"verifier_summary: missing {path} (run `dvc repro train_verifier@{task}`)")
            trained = json.loads(path.read_text())["variants"]
            missing = [v for v in variants if v not in trained]
            if missing:
                raise SystemExit(f"verifier_summary: {path} has no {', '.join(missing)} (trained: {', '.join(trained)})")
            results[task] = {v: trained[v] for v in variants}
        write_text(args.table, variant_table_latex(results, args.tasks, variants))
        variant_figure(results, args.tasks, variants, args.figure)

        def get(task, v, group, metric):
            x = results.get(task, {}).get(v, {}).get("test", {}).get(group, {}).get(metric)
            return None if x is None else float(x)

        summary: dict = {"target": TARGET}
        for task in args.tasks:
            for v in variants:
                for m in ("top1", "top1_near", "pairwise"):
                    summary[f"{task}.{v}.failure_{m}"] = get(task, v, "failure", m)
                    if v != "have":
                        a, b = get(task, v, "failure", m), get(task, "have", "failure", m)
                        summary[f"{task}.{v}.loss_vs_have_{m}"] = None if a is None or b is None else b - a
        for task in args.tasks:  # a property of the labels, the same for every variant
            summary[f"{task}.failure_top1_near_random"] = get(task, variants[0], "failure", "top1_near_random")
        if "doors" in args.tasks and "have" in variants:
            t1, pw = get("doors", "have", "failure", "top1"), get("doors", "have", "failure", "pairwise")
            summary["doors_have_meets_target"] = bool(t1 is not None and pw is not None and t1 >= TARGET and pw >= TARGET)
        write_json(args.metrics, summary)
        run.log_metrics({k: v for k, v in summary.items() if isinstance(v, (int, float)) and not isinstance(v, bool)})
        run.log_artifact(args.table)
        run.log_artifact(args.figure)


if __name__ == "__main__":
    main()
