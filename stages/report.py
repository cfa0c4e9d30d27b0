"""Stage `report`: index every table and figure under reports/ and gather the tables into one LaTeX file."""

import argparse
from pathlib import Path

from have.io import write_text
from have.reporting.report import collect, readme, tables_document
from have.tracking import stage_run


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--reports", type=Path, required=True, help="the reports folder to index")
    ap.add_argument("--readme", type=Path, required=True, help="Markdown index to write")
    ap.add_argument("--latex", type=Path, required=True, help="standalone LaTeX document to write")
    args = ap.parse_args(argv)

    with stage_run("report") as run:
        tables, figures = collect(args.reports)
        write_text(args.readme, readme(tables, figures))
        write_text(args.latex, tables_document(tables))
        run.log_metrics({"tables": len(tables), "figures": len(figures)})
        run.log_artifact(args.readme)
        run.log_artifact(args.latex)


if __name__ == "__main__":
    main()
