"""The results a visitor sees before running anything: a few figures and the compiled tables of a
finished run, copied into the repository (``docs/results/``) with the commit and machine they
came from, so the README can show them in a fresh clone.

    have publish-results --reports reports --metrics metrics/summary.json --out docs/results

Figures are downscaled to at most ``max_width`` pixels (PNG, a few tens of kB each); the tables
document (``reports/tables.tex``, written by the report stage) is compiled with pdflatex. Nothing
of the pipeline reads ``docs/results``: it is a snapshot, refreshed by hand after a run.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import subprocess
import tempfile
from datetime import date
from pathlib import Path
from typing import Mapping

from have.io import atomic_dir
from have.reporting.report import compile_latex

__all__ = ["FIGURES", "publish"]

# file under reports/figures -> what it shows (the paper's figure where there is one)
FIGURES: dict[str, str] = {
    "eval/doors.png": "Multimodal doors: failure rate and steps to open per policy (paper Fig. 3)",
    "analysis/n_sweep.png": "Failure rate and decision time against N (paper Fig. 5)",
    "analysis_uneven/com_interval.png": "Pick-up: the CoM interval the tilts allow, and each policy's lifts (paper Fig. 4)",
    "analysis/valid_rate.png": "Failure-history valid rate on doors (App. E.1)",
    "eval_fullset/failure_rate.png": "Full set: failure rate per policy",
    "verifier/variants.png": "Verifier variants: test accuracy with a failure in the history",
    "theory/theory_binary.png": "Theory: the verifier's gain with binary rewards (Sec. 4)",
}


def _commit(cwd: Path) -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=cwd, capture_output=True, text=True,
                             timeout=10, check=True)
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def _downscale(src: Path, dst: Path, max_width: int) -> None:
    from PIL import Image

    with Image.open(src) as im:
        if im.width > max_width:
            im = im.resize((max_width, round(im.height * max_width / im.width)), Image.LANCZOS)
        im.save(dst, optimize=True)


def publish(reports: Path, summary: Path | None, out: Path, max_width: int = 900,
            figures: Mapping[str, str] = FIGURES) -> list[str]:
    """Write the snapshot into ``out`` (replaced as a whole); returns the files written.

    Missing figures are skipped and listed in the snapshot's README; a missing tables document or
    a pdflatex failure raises (a snapshot without its tables would mislead)."""
    tex = reports / "tables.tex"
    if not tex.is_file():
        raise FileNotFoundError(f"{tex} not found: run `dvc repro report` first")
    commit = _commit(reports)
    with atomic_dir(out) as tmp, tempfile.TemporaryDirectory(prefix="have-latex-") as scratch:
        pdf = compile_latex(tex, Path(scratch))
        written, missing = [], []
        for rel, caption in figures.items():
            src = reports / "figures" / rel
            if not src.is_file():
                missing.append(rel)
                continue
            name = rel.replace("/", "_")
            _downscale(src, tmp / name, max_width)
            written.append(name)
        shutil.copy2(pdf, tmp / "tables.pdf")
        written.append("tables.pdf")
        headline = json.loads(summary.read_text()) if summary is not None and summary.is_file() else {}
        lines = ["# Results of one default run", "",
                 f"Written by `have publish-results` on {date.today().isoformat()} from the outputs of commit "
                 f"`{commit}` on {_machine()}. The README's \"Measured\" section says how the run was made.", "",
                 "[All tables (PDF)](tables.pdf)", ""]
        for rel, caption in figures.items():
            if rel not in missing:
                lines += [f"**{caption}**", "", f"![{caption}]({rel.replace('/', '_')})", ""]
        if headline:
            lines += ["## Headline numbers (`metrics/summary.json`)", "", "| metric | value |", "| --- | --- |"]
            lines += [f"| `{k}` | {v:.3f} |" for k, v in headline.items()]
            lines.append("")
        if missing:
            lines += ["Not in this run: " + ", ".join(f"`{m}`" for m in missing), ""]
        (tmp / "README.md").write_text("\n".join(lines))
        written.append("README.md")
    return written
