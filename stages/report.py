"""Stage `report`: the evaluation tables and door figure, then an index of every table and figure
under reports/ and one LaTeX document gathering the tables.

The evaluation part reads metrics/eval_<task>.json (--eval, any number; the task is the file's
"task" field), metrics/analysis.json (--analysis) and metrics/hier_eval_<task>.json (--hier, the
MimicGen table, have.reporting.hier_report) and writes the paper's tables
(have.reporting.eval_report) into --eval-tables and the door bar plot into --eval-figures; both
folders are replaced as a whole, so a table whose input went away does not linger. A missing
input file is reported and skipped: the index still gets built from what exists.
"""

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from have.io import atomic_dir, write_text
from have.reporting.eval_report import door_figure, eval_tables
from have.reporting.hier_report import mimicgen_table
from have.reporting.report import collect, readme, tables_document
from have.tracking import stage_run


def _load(path: Path) -> dict[str, Any] | None:
    """The parsed JSON file, or None (with a note on stderr) if it is missing or unreadable."""
    if not path.is_file():
        print(f"report: {path} not found; its tables are skipped", file=sys.stderr)
        return None
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        print(f"report: {path} is not valid JSON ({err}); its tables are skipped", file=sys.stderr)
        return None
    if not isinstance(data, dict):
        print(f"report: {path} does not hold a JSON object; its tables are skipped", file=sys.stderr)
        return None
    return data


def _inside(path: Path, root: Path) -> bool:
    try:
        path.resolve().relative_to(root.resolve())
    except ValueError:
        return False
    return True


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--reports", type=Path, required=True, help="the reports folder to index")
    ap.add_argument("--readme", type=Path, required=True, help="Markdown index to write")
    ap.add_argument("--latex", type=Path, required=True, help="standalone LaTeX document to write")
    ap.add_argument("--eval", type=Path, nargs="*", default=[], help="metrics/eval_<task>.json files")
    ap.add_argument("--analysis", type=Path, default=None, help="metrics/analysis.json")
    ap.add_argument("--hier", type=Path, nargs="*", default=[], help="metrics/hier_eval_<task>.json files")
    ap.add_argument("--eval-tables", type=Path, default=None, help="folder for the evaluation tables (under --reports)")
    ap.add_argument("--eval-figures", type=Path, default=None,
                    help="folder for the evaluation figures (under --reports)")  # fmt: skip
    args = ap.parse_args(argv)
    wants_eval = bool(args.eval) or args.analysis is not None or bool(args.hier)
    if wants_eval and (args.eval_tables is None or args.eval_figures is None):
        ap.error("--eval / --analysis need --eval-tables and --eval-figures")
    for name in ("eval_tables", "eval_figures"):
        folder = getattr(args, name)
        if folder is not None and not _inside(folder, args.reports):
            ap.error(f"--{name.replace('_', '-')} {folder} is outside --reports {args.reports}: "
                     f"the index and {args.latex} would not include it")  # fmt: skip

    with stage_run("report") as run:
        metrics: dict[str, float] = {}
        if wants_eval:
            evals: dict[str, dict[str, Any]] = {}
            for path in args.eval:
                ev = _load(path)
                if ev is None:
                    continue
                task = str(ev.get("task") or path.stem.removeprefix("eval_"))
                if task in evals:
                    raise SystemExit(f"report: two --eval files for task {task!r} (second: {path})")
                evals[task] = ev
            analysis = _load(args.analysis) if args.analysis is not None else None
            tables = eval_tables(evals, analysis)
            hier = {str(h.get("task") or path.stem.removeprefix("hier_eval_")): h
                    for path in args.hier if (h := _load(path)) is not None}
            if (table := mimicgen_table(hier)) is not None:
                tables["mimicgen.tex"] = table
            with atomic_dir(args.eval_tables) as tmp:
                for name, text in tables.items():
                    write_text(tmp / name, text)
            figures = 0
            with atomic_dir(args.eval_figures) as tmp:
                if "doors" in evals and door_figure(evals["doors"], tmp / "doors.png"):
                    figures += 1
            metrics.update({"eval_tables": len(tables), "eval_figures": figures})

        tables, figures = collect(args.reports)
        write_text(args.readme, readme(tables, figures))
        write_text(args.latex, tables_document(tables))
        metrics.update({"tables": len(tables), "figures": len(figures)})
        run.log_metrics(metrics)
        run.log_artifact(args.readme)
        run.log_artifact(args.latex)


if __name__ == "__main__":
    main()
