"""have.reporting.report: the index links everything and the gathered tables compile with pdflatex."""

import shutil
from pathlib import Path

import pytest

from have.reporting.report import collect, compile_latex, readme, tables_document

BOOKTABS_TABLE = r"""\begin{tabular}{lrr}
\toprule
Method & AVG$_c$ & AVG$_s$ \\
\midrule
Generator Only & 0.40 & 0.38 \\
HAVE & \textbf{0.10} & \textbf{0.12} \\
\bottomrule
\end{tabular}
"""


def _reports(tmp_path: Path, table: str) -> Path:
    r = tmp_path / "reports"
    (r / "tables" / "stage_a").mkdir(parents=True)
    (r / "figures" / "stage_a").mkdir(parents=True)
    (r / "tables" / "stage_a" / "fr_table.tex").write_text(table)
    (r / "figures" / "stage_a" / "curve.png").write_bytes(b"\x89PNG")
    return r


def test_index_lists_every_table_and_figure(tmp_path):
    r = _reports(tmp_path, BOOKTABS_TABLE)
    tables, figures = collect(r)
    assert tables == [Path("tables/stage_a/fr_table.tex")]
    assert figures == [Path("figures/stage_a/curve.png")]
    md = readme(tables, figures)
    assert "(tables/stage_a/fr_table.tex)" in md and "![curve](figures/stage_a/curve.png)" in md
    assert r"\input{tables/stage_a/fr_table}" in tables_document(tables)


needs_pdflatex = pytest.mark.skipif(
    shutil.which("pdflatex") is None and not __import__("os").environ.get("CI"),
    reason="pdflatex not installed (CI installs it; see .ci/run)",
)


@needs_pdflatex
def test_tables_compile_with_pdflatex(tmp_path):
    r = _reports(tmp_path, BOOKTABS_TABLE)
    tex = r / "tables.tex"
    tex.write_text(tables_document(collect(r)[0]))
    pdf = compile_latex(tex)
    assert pdf.stat().st_size > 1000


@needs_pdflatex
def test_broken_table_fails_to_compile(tmp_path):
    r = _reports(tmp_path, r"\begin{tabular}{ll} a & b \\ \undefinedmacro" + "\n")
    tex = r / "tables.tex"
    tex.write_text(tables_document(collect(r)[0]))
    with pytest.raises(RuntimeError, match="pdflatex failed"):
        compile_latex(tex)
