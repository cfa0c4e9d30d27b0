"""Stage `summary`: the run's headline numbers (have.reporting.summary) in metrics/summary.json,
the one file dvc.yaml declares as DVC metrics, so `dvc exp show` compares experiments on them.
A missing input file leaves its keys out (reported), it does not fail the stage."""

import argparse
import json
import sys
from pathlib import Path

from have.hier.config import HIER_TASKS
from have.parsing import TASKS
from have.io import write_json
from have.reporting.summary import headline
from have.tracking import stage_run


def _load(path: Path) -> dict | None:
    if not path.is_file():
        print(f"[summary] {path} not found: its headline numbers are left out", file=sys.stderr)
        return None
    return json.loads(path.read_text())


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--metrics-dir", type=Path, required=True, help="folder of the stages' metrics files")
    ap.add_argument("--out", type=Path, required=True, help="the summary JSON to write")
    args = ap.parse_args(argv)
    d = args.metrics_dir
    with stage_run("summary") as run:
        evals = {t: m for t in TASKS if (m := _load(d / f"eval_{t}.json")) is not None}
        verifiers = {t: m for t in TASKS if (m := _load(d / f"train_verifier_{t}.json")) is not None}
        hier = {t: m for t in HIER_TASKS if (m := _load(d / f"hier_eval_{t}.json")) is not None}
        out = headline(evals, _load(d / "analysis.json"), _load(d / "analysis_uneven.json"), verifiers, hier)
        write_json(args.out, out)
        run.log_metrics(out)
        print(f"[summary] {len(out)} headline numbers -> {args.out}", flush=True)


if __name__ == "__main__":
    main()
