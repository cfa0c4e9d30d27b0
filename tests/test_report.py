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
    pdf = compile_latex(tex, tmp_path / "latex")
    assert pdf.stat().st_size > 1000


@needs_pdflatex
def test_broken_table_fails_to_compile(tmp_path):
    r = _reports(tmp_path, r"\begin{tabular}{ll} a & b \\ \undefinedmacro" + "\n")
    tex = r / "tables.tex"
    tex.write_text(tables_document(collect(r)[0]))
    with pytest.raises(RuntimeError, match="pdflatex failed"):
        compile_latex(tex, tmp_path / "latex")


# ------------------------------------------------------------------------------------------------
# Evaluation tables (have.reporting.eval_report) and the report stage, from hand-made JSONs of the
# eval contract's schema (metrics/eval_<task>.json, metrics/analysis.json).

import json  # noqa: E402
import runpy  # noqa: E402
import socket  # noqa: E402

from have.reporting.eval_report import (  # noqa: E402
    GROUP_ORDER,
    capacity_table,
    category_table,
    door_figure,
    eval_tables,
    overfitting_table,
    tex_escape,
    valid_rate_table,
)

REPO = Path(__file__).resolve().parents[1]
CATS = ["storage_furniture", "kitchen_pot", "door"]
# name: (label, group, avg_c, avg_s, per-category rates or None to leave the category out)
POLICIES = {
    "flowbot3d": ("FlowBot3D", "Baselines", 0.134, 0.057, [0.053, 0.0, 0.20]),
    "generator_only": ("Generator Only", "Baselines", 0.228, 0.136, [0.493, 0.0, None]),
    "have": ("HAVE (Ours) + GT obs flow", "Ours", 0.025, 0.023, [0.0, 0.04, 0.0]),
    "oracle_sampler": ("HAVE (Ours) + Oracle Sampler", "Ours (Oracle)", 0.017, 0.011, [0.0, 0.0, 0.0]),
    "have_sparse_action": ("Sparse Action", "Ablations", 0.091, 0.037, [0.0, 0.0, 0.20]),
    "have_no_uncond_loss": ("w/o Unconditional Score Loss", "Ablations", 0.032, 0.029, [0.0, 0.04, 0.10]),
    "classifier_guidance": ("Classifier Guidance", "Analysis", 0.001, 0.001, [0.0, 0.0, 0.0]),
}


def _policy(label, group, avg_c, avg_s, per_cat, cats=CATS, steps=30):
    return {
        "label": label, "group": group, "episodes": 15, "objects": 3,
        "failure_rate": {"avg_c": avg_c, "avg_s": avg_s,
                         "avg_c_ci": [max(0.0, avg_c - 0.02), avg_c + 0.03],
                         "avg_s_ci": [max(0.0, avg_s - 0.02), avg_s + 0.03]},
        "per_category": {c: v for c, v in zip(cats, per_cat) if v is not None},
        "steps_to_open": {"mean": 1 + steps * avg_s, "ci": [0.5 + steps * avg_s, 2 + steps * avg_s]},
        "normalized_distance": {"mean": 1 - avg_s, "ci": [0.8 - avg_s, 1.0]},
        "decision_s": {"generator": 0.1, "verifier": 0.05, "total": 0.15},
    }  # fmt: skip


def _eval(task="fullset", policies=POLICIES, cats=CATS):
    return {
        "task": task, "steps": 30, "trials": 5, "samples": 30, "categories": cats, "wall_time_s": 12.0,
        "policies": {n: _policy(*v, cats=cats) for n, v in sorted(policies.items())},  # sorted like write_json
    }  # fmt: skip


ANALYSIS = {
    "valid_rate": {"task": "doors", "rows": {"1": 0.9979, "2": 0.9747, "3": 0.9901},
                   "trials": {"1": 480, "2": 400, "3": 320}},
    "overfitting": {"train": {"fullset": 0.0184, "doors": 0.0296, "heldout": 0.0369},
                    "test": {"fullset": 0.0226, "doors": 0.1677, "heldout": 0.0100}},
    "capacity": {"task": "heldout",
                 "train": {"have": {"avg_s": 0.0249, "avg_c": 0.0369}, "have_small": {"avg_s": 0.0286, "avg_c": 0.0337},
                           "have_big": {"avg_s": 0.0216, "avg_c": 0.0254}},
                 "test": {"have": {"avg_s": 0.1131, "avg_c": 0.1692}, "have_big": {"avg_s": 0.1270, "avg_c": 0.2057}}},
}  # fmt: skip


def _row(tex: str, label: str) -> list[str]:
    """The cells after the row name of the tabular row named `label`."""
    head = tex_escape(label) + " & "
    rows = [ln for ln in tex.splitlines() if ln.startswith(head)]
    assert len(rows) == 1, f"{label!r}: {len(rows)} rows"
    return [c.strip() for c in rows[0][len(head):].removesuffix(r"\\").split("&")]


def _plain(cell: str) -> str:
    return cell.removeprefix(r"\textbf{").removesuffix("}")


def test_category_table_structure_and_bold_on_the_minimum():
    tex = category_table(_eval())
    # AVG_c, then AVG_s, then the categories in the JSON's order, as rotated short names
    header = next(ln for ln in tex.splitlines() if "AVG$_c$" in ln)
    assert header.index("AVG$_c$") < header.index("AVG$_s$") < header.index("{Storage}") < header.index("{Pot}")
    assert r"\rotatebox{90}{Door}" in header
    # values in %, one decimal, AVG_c before AVG_s
    assert [_plain(c) for c in _row(tex, "FlowBot3D")] == ["13.4", "5.7", "5.3", "0.0", "20.0"]
    # a category a policy has no value for is a dash, never a number
    assert _row(tex, "Generator Only")[4] == "--"
    have = _row(tex, "HAVE (Ours) + GT obs flow")
    assert have[0] == r"\textbf{2.5}" and have[1] == r"\textbf{2.3}"  # the oracle's lower values do not count
    assert have[3] == "4.0"  # not the minimum of the Pot column
    # a tie at the minimum has no winner: nothing bold (Storage: 0.0 for HAVE and both ablations)
    for label in ("HAVE (Ours) + GT obs flow", "Sparse Action", "w/o Unconditional Score Loss"):
        assert _row(tex, label)[2] == "0.0"
    assert _row(tex, "FlowBot3D")[2] == "5.3"
    # booktabs rules, no vertical ones
    assert r"\toprule" in tex and r"\bottomrule" in tex and r"\hline" not in tex and "{|" not in tex
    # oracle rows: shown, never bold, and the caption says so
    assert all(r"\textbf" not in c for c in _row(tex, "HAVE (Ours) + Oracle Sampler"))
    assert "never bold" in tex and "not the paper's" in tex
    # a column's bold entry is its smallest non-oracle value when exactly one row has it, else none
    rows = [_row(tex, v[0]) for n, v in POLICIES.items() if v[1] in ("Baselines", "Ours", "Ablations")]
    for j in range(5):
        nums = [float(_plain(r[j])) for r in rows if r[j] != "--"]
        bold = [float(_plain(r[j])) for r in rows if r[j].startswith(r"\textbf")]
        assert bold == ([min(nums)] if nums.count(min(nums)) == 1 else [])
    # setup in the caption
    assert "at most 30 steps" in tex and "5 trials" in tex and "$N=30$" in tex and "3 test objects" in tex


def test_category_table_group_order_and_skipped_rows():
    tex = category_table(_eval())
    heads = [tex.index(rf"\textbf{{{tex_escape(g)}}} & \multicolumn") for g in GROUP_ORDER]
    assert heads == sorted(heads)  # Baselines, Ours, Ours (Oracle), Ablations
    assert "Classifier Guidance" not in tex  # an "Analysis" policy is not a row of the paper's tables
    # paper order inside a group, although the JSON is key-sorted
    assert tex.index("w/o Unconditional Score Loss") < tex.index("Sparse Action")
    # a policy that was not evaluated has no row, and an empty group no header
    part = {n: v for n, v in POLICIES.items() if n not in ("generator_only", "oracle_sampler")}
    tex2 = category_table(_eval(policies=part))
    assert "Generator Only" not in tex2 and r"\textbf{Ours (Oracle)}" not in tex2 and "never bold" not in tex2
    assert _row(tex2, "FlowBot3D")[0] == "13.4"
    assert category_table(_eval(policies={})) is None
    assert category_table({"task": "fullset"}) is None  # nothing evaluated: no table, no crash


def test_analysis_tables():
    vr = valid_rate_table(ANALYSIS)
    assert [_plain(c) for c in _row(vr, "1")[:1]] == ["99.8"] and _row(vr, "1")[0].startswith(r"\textbf")
    assert _row(vr, "2") == ["97.5", "400"] and _row(vr, "3")[0] == "99.0"
    of = overfitting_table(ANALYSIS, {"doors": _eval("doors")})
    header = next(ln for ln in of.splitlines() if "General" in ln)
    assert header.index("General") < header.index("Doors") < header.index("Held-out")
    assert _row(of, "Train set") == [r"\textbf{1.8}", r"\textbf{3.0}", "3.7"]
    assert _row(of, "Test set") == ["2.3", "16.8", r"\textbf{1.0}"]
    assert "at most 30 steps" in of  # setup of the evaluated task
    cap = capacity_table(ANALYSIS)
    header = next(ln for ln in cap.splitlines() if "Original" in ln)
    assert header.index("Original") < header.index("Smaller") < header.index("Bigger")
    assert _row(cap, "Train categories") == ["2.5 (3.7)", "2.9 (3.4)", r"\textbf{2.2 (2.5)}"]
    assert _row(cap, "Unseen categories") == [r"\textbf{11.3 (16.9)}", "-- (--)", "12.7 (20.6)"]
    for fn in (valid_rate_table, overfitting_table, capacity_table):
        assert fn({}) is None and fn({"valid_rate": None, "overfitting": {}, "capacity": {"train": {}}}) is None


def test_eval_tables_skip_what_is_missing(tmp_path):
    evals = {"fullset": _eval(), "doors": _eval("doors", cats=["door"])}
    names = set(eval_tables(evals, {"capacity": ANALYSIS["capacity"]}))
    assert names == {"fullset.tex", "fullset_ci.tex", "doors.tex", "capacity.tex"}
    assert eval_tables({}, None) == {}
    assert door_figure(_eval("doors", policies={}), tmp_path / "none.png") is False
    assert not (tmp_path / "none.png").exists()


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_report_stage_writes_eval_tables_and_skips_missing_inputs(tmp_path, monkeypatch):
    # no MLflow server: tracking is off, the stage still writes everything
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"http://127.0.0.1:{_closed_port()}")
    m = tmp_path / "metrics"
    m.mkdir()
    (m / "eval_fullset.json").write_text(json.dumps(_eval()))
    (m / "eval_doors.json").write_text(json.dumps(_eval("doors", cats=["door"])))
    (m / "analysis.json").write_text(json.dumps({"valid_rate": ANALYSIS["valid_rate"]}))
    r = _reports(tmp_path, BOOKTABS_TABLE)
    stale = r / "tables" / "eval" / "heldout.tex"  # from an earlier run whose input is gone now
    stale.parent.mkdir(parents=True)
    stale.write_text("stale")
    stage = runpy.run_path(str(REPO / "stages" / "report.py"))
    stage["main"]([
        "--reports", str(r), "--readme", str(r / "README.md"), "--latex", str(r / "tables.tex"),
        "--eval", str(m / "eval_fullset.json"), str(m / "eval_heldout.json"), str(m / "eval_doors.json"),
        "--analysis", str(m / "analysis.json"),
        "--eval-tables", str(r / "tables" / "eval"), "--eval-figures", str(r / "figures" / "eval"),
    ])  # fmt: skip
    assert sorted(p.name for p in (r / "tables" / "eval").iterdir()) == [
        "doors.tex", "fullset.tex", "fullset_ci.tex", "valid_rate.tex"]  # fmt: skip
    png = r / "figures" / "eval" / "doors.png"
    assert png.read_bytes()[:4] == b"\x89PNG" and png.stat().st_size > 5000
    doc = (r / "tables.tex").read_text()
    assert r"\input{tables/eval/fullset}" in doc and r"\input{tables/stage_a/fr_table}" in doc
    assert "(figures/eval/doors.png)" in (r / "README.md").read_text()
    if shutil.which("pdflatex"):
        pdf = compile_latex(r / "tables.tex", tmp_path / "latex")
        assert pdf.stat().st_size > 5000
        log = pdf.with_suffix(".log").read_text(errors="replace")
        assert "Overfull" not in log and "Float too large" not in log  # every table fits its page


@needs_pdflatex
def test_every_eval_table_compiles(tmp_path):
    evals = {"fullset": _eval(), "heldout": _eval("heldout", cats=["box", "phone", "kitchen_pot", "trash_can"],
             policies={n: (*v[:4], [0.1, 0.0, 0.5, 0.25]) for n, v in POLICIES.items()}),
             "doors": _eval("doors", cats=["door"])}  # fmt: skip
    tables = eval_tables(evals, ANALYSIS)
    assert len(tables) == 8
    r = tmp_path / "reports"
    for name, text in tables.items():
        (r / "tables" / "eval").mkdir(parents=True, exist_ok=True)
        (r / "tables" / "eval" / name).write_text(text)
    tex = r / "tables.tex"
    tex.write_text(tables_document(collect(r)[0]))
    assert compile_latex(tex, tmp_path / "latex").stat().st_size > 5000


FULLSET_CATS = ["box", "bucket", "dishwasher", "door", "folding_chair", "kettle", "kitchen_pot", "laptop", "microwave",
                "oven", "phone", "refrigerator", "safe", "stapler", "storage_furniture", "switch", "table", "toilet",
                "trash_can", "washing_machine", "window"]


def test_a_wide_category_table_is_split_into_parts_that_fit_the_page(tmp_path):
    """The full set's 21 categories: the 23 numbers of a row run over two stacked tabulars of at most
    12 columns, each row's cells in order across them; compiled, nothing overfull or too large."""
    rates = [i / 40 for i in range(21)]
    ev = _eval(cats=FULLSET_CATS, policies={n: (*v[:4], rates) for n, v in POLICIES.items()})
    tex = category_table(ev)
    assert tex.count(r"\begin{tabular}") == 2 and tex.count(r"\toprule") == 2
    head = tex_escape("FlowBot3D") + " & "
    rows = [ln[len(head):].removesuffix(r"\\").split("&") for ln in tex.splitlines() if ln.startswith(head)]
    assert [len(r) for r in rows] == [12, 11]
    cells = [_plain(c.strip()) for r in rows for c in r]
    assert cells[:2] == ["13.4", "5.7"] and cells[2:] == [f"{100 * x:.1f}" for x in rates]
    if shutil.which("pdflatex"):
        r = tmp_path / "reports"
        (r / "tables" / "eval").mkdir(parents=True)
        (r / "tables" / "eval" / "fullset.tex").write_text(tex)
        (r / "tables.tex").write_text(tables_document(collect(r)[0]))
        log = compile_latex(r / "tables.tex", tmp_path / "latex").with_suffix(".log").read_text(errors="replace")
        assert "Overfull" not in log and "Float too large" not in log


def test_row_order_matches_the_policy_registry():
    from have.eval import policies  # a broken registry fails here, not skips
    from have.reporting.eval_report import ROW_ORDER

    assert tuple(ROW_ORDER) == tuple(policies.POLICY_NAMES)


def test_report_stage_refuses_eval_folders_outside_reports(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"http://127.0.0.1:{_closed_port()}")
    r = _reports(tmp_path, BOOKTABS_TABLE)
    stage = runpy.run_path(str(REPO / "stages" / "report.py"))
    with pytest.raises(SystemExit):
        stage["main"](["--reports", str(r), "--readme", str(r / "README.md"), "--latex", str(r / "tables.tex"),
                       "--eval", str(tmp_path / "eval_fullset.json"),
                       "--eval-tables", str(tmp_path / "elsewhere"),
                       "--eval-figures", str(r / "figures" / "eval")])  # fmt: skip
    assert "outside --reports" in capsys.readouterr().err
    assert not (r / "README.md").exists()


def test_a_value_with_nothing_to_compare_is_not_bold():
    runs = {"train": {"fullset": 0.05, "heldout": None}, "test": {"fullset": 0.07, "heldout": 0.3}}
    of = overfitting_table({"overfitting": runs})
    assert _row(of, "Train set") == [r"\textbf{5.0}", "--"]
    assert _row(of, "Test set") == ["7.0", "30.0"]  # held-out: no train number, so no comparison
    one = category_table(_eval(policies={"have": POLICIES["have"], "oracle_sampler": POLICIES["oracle_sampler"]}))
    assert r"\textbf{2.5}" not in one  # a single comparable row is not "best"


def test_paired_table_from_the_evaluation_metrics(tmp_path):
    from have.eval.metrics import summarize
    from have.reporting.eval_report import paired_table

    def rec(policy, obj, success):
        return {"policy": policy, "object": obj, "category": "door", "success": success, "steps": 3 if success else 30,
                "steps_to_open": 2 if success else None, "final_opened_fraction": 1.0 if success else 0.0,
                "normalized_distance": 1.0 if success else 0.0, "generator_s": 0.1, "verifier_s": 0.1, "decision_s": 0.2}

    objs = [f"d{i}" for i in range(8)]
    records = ([rec("have", o, True) for o in objs] + [rec("generator_only", o, False) for o in objs]
               + [rec("cond_diffusion", o, i % 2 == 0) for i, o in enumerate(objs)])
    ev = summarize(records, task="doors", steps=30, trials=1, samples=10,
                   labels={"have": "HAVE (Ours)", "generator_only": "Generator Only", "cond_diffusion": "Cond. Diff."},
                   groups={"have": "Ours", "generator_only": "Baselines", "cond_diffusion": "Baselines"})
    tex = paired_table(ev)
    # HAVE opens every door, Generator Only none: -100 points, an interval of one point, excluding 0
    assert _row(tex, "Generator Only")[:2] == ["-100.0", r"\textbf{[-100.0, -100.0]}"]
    cd = _row(tex, "Cond. Diff.")
    assert cd[0] == "-50.0" and cd[1].startswith(r"\textbf{[")  # 4 of 8 fail: every resample below 0
    assert "HAVE (Ours)" not in [ln.split("&")[0].strip() for ln in tex.splitlines()]
    assert r"\toprule" in tex and r"\hline" not in tex
    assert paired_table({**ev, "paired": {}}) is None
    if shutil.which("pdflatex"):
        (tmp_path / "tables" / "eval").mkdir(parents=True)
        (tmp_path / "tables" / "eval" / "doors_paired.tex").write_text(tex)
        doc = tmp_path / "tables.tex"
        doc.write_text(tables_document(collect(tmp_path)[0]))
        assert compile_latex(doc, tmp_path / "latex").stat().st_size > 2000


# -- the headline summary (have.reporting.summary) ------------------------------------------------


def _ev(rates: dict, paired: dict | None = None, key: str = "avg_c", **extra) -> dict:
    pol = {p: {"failure_rate": {key: r}, "steps_to_open": {"mean": 2.0 + r}} for p, r in rates.items()}
    ev = {"policies": pol, **extra}
    if paired:
        ev["paired"] = {"policies": {p: {key: {"diff": d, "ci": [d - 0.1, d + 0.1]}} for p, d in paired.items()}}
    return ev


def test_headline_names_the_claims_numbers_and_skips_what_is_missing():
    from have.reporting.summary import headline

    evals = {"fullset": _ev({"have": 0.2, "generator_only": 0.5}, {"generator_only": -0.3}),
             "doors": _ev({"have": 0.0, "generator_only": 0.75}, {"generator_only": -0.75}, key="avg_s"),
             "uneven": _ev({"have_cond": 0.4}, key="avg_s", splits={"train": _ev({"have_cond": 0.3}, key="avg_s")})}
    analysis = {"valid_rate": {"rows": {"1": 1.0, "2": 0.9, "3": None}},
                "n_sweep": {"n": [1, 10], "decision_s": {"generator": [0.05, 0.2], "verifier": [0.01, 0.02]}}}
    verifiers = {"doors": {"variants": {"have": {"test": {"failure": {"top1_near": 0.8, "pairwise": 0.85}}}}}}
    h = headline(evals, analysis, {"inside_interval": {"have_cond": {"inside_fraction": 0.9}}}, verifiers)
    assert h["fullset.have.failure_rate"] == 0.2 and h["fullset.have_vs_generator_only.failure_ratio"] == 0.4
    assert (h["fullset.have_vs_generator_only.failure_diff"], h["fullset.have_vs_generator_only.failure_diff_lo"],
            h["fullset.have_vs_generator_only.failure_diff_hi"]) == pytest.approx((-0.3, -0.4, -0.2))
    assert h["doors.generator_only.failure_rate"] == 0.75 and h["doors.have.steps_to_open"] == 2.0
    assert h["uneven.unseen.have_cond.failure_rate"] == 0.4 and h["uneven.rods.have_cond.failure_rate"] == 0.3
    assert h["doors.verifier.near_best_top1"] == 0.8 and h["uneven.have_cond.inside_interval"] == 0.9
    assert h["doors.have.valid_rate_2"] == 0.9 and "doors.have.valid_rate_3" not in h  # None: left out
    assert h["decision_s.n10.generator"] == 0.2
    assert "heldout.have.failure_rate" not in h and all(isinstance(v, float) for v in h.values())
    assert headline({}) == {}  # nothing run yet: an empty summary, not an error


def test_table_sections_are_titled_in_words():
    from pathlib import Path

    from have.reporting.report import table_title, tables_document

    assert table_title(Path("tables/eval/fullset_paired.tex")) == "Full set: paired differences"
    assert table_title(Path("tables/eval/valid_rate.tex")) == "Failure-history valid rate"
    doc = tables_document([Path("tables/eval/doors.tex")])
    assert r"\section*{Multimodal doors: failure rate}" in doc and r"\input{tables/eval/doors}" in doc


def _hier_rows(tax3d: list[bool], verifier: list[bool], seeds=(0, 1)) -> list[dict]:
    """Episode rows of hier_eval: the same success list for every seed, episode index = position."""
    return [{"policy": p, "model_seed": s, "episode": e, "success": ok}
            for p, oks in (("tax3d", tax3d), ("tax3d_verifier", verifier)) for s in seeds for e, ok in enumerate(oks)]


def test_the_mimicgen_table_and_its_headline_numbers(tmp_path):
    """The paper's MimicGen table from hier_eval summaries: tasks in the paper's order, mean +- std,
    the better learned row bold, the paired gain with its interval, the demo sub-goals as reference."""
    from have.eval.hier_eval import ORACLE_SEED, summarize
    from have.reporting.hier_report import mimicgen_table
    from have.reporting.summary import headline

    oracle = [{"policy": "oracle_subgoals", "model_seed": ORACLE_SEED, "episode": e, "success": e < 3} for e in range(4)]
    evals = {t: {"task": t, **summarize(rows + oracle, ["tax3d", "tax3d_verifier", "oracle_subgoals"], [0, 1])}
             for t, rows in (("threading_d2", _hier_rows([False] * 4, [True, False, False, False])),
                             ("square_d2", _hier_rows([True, True, False, False], [True, True, False, False])))}
    assert evals["threading_d2"]["policies"]["oracle_subgoals"] == {
        "per_seed": {}, "mean": 0.75, "std": None, "interval": evals["threading_d2"]["policies"]["oracle_subgoals"]["interval"],
        "episodes": 4}
    gain = evals["threading_d2"]["verifier_gain"]
    assert gain["paired_mean"] == 0.25 and gain["paired_episodes"] == 8 and 0.0 <= gain["interval"][0] <= 0.25 <= gain["interval"][1]
    tex = mimicgen_table(evals)
    lines = tex.splitlines()
    assert lines[4] == r" & Square D2 & Threading D2 \\"  # the paper's column order, not the dict's
    assert lines[6] == r"\multicolumn{3}{l}{\textit{Goal-reaching low level}} \\" and "DP3" not in tex  # not evaluated
    assert lines[7] == r"TAX3D & 0.50 $\pm$ 0.00 & 0.00 $\pm$ 0.00 \\"
    assert lines[8] == r"TAX3D + Verifier & 0.50 $\pm$ 0.00 & \textbf{0.25 $\pm$ 0.00} \\"  # a tie is not bold
    assert lines[9].startswith(r"Verifier gain, paired [95\% CI] & +0.00 [+0.00, +0.00] & +0.25 [")
    assert r"Demo sub-goals, goal-reaching (reference) & 0.75 & 0.75 \\" in tex and "2 training seeds" in tex
    assert mimicgen_table({}) is None
    # the DP3-like rows form their own group, and the headline names the low level the stage was told to
    dp3 = summarize([{**r, "policy": r["policy"] + "_dp3"} for r in _hier_rows([True] * 4, [False] * 4)],
                    ["tax3d_dp3", "tax3d_verifier_dp3"], [0, 1])
    both = {**evals, "threading_d2": {**evals["threading_d2"], "policies": {**evals["threading_d2"]["policies"],
                                                                           **dp3["policies"]},
                                      "verifier_gain_dp3": dp3["verifier_gain_dp3"], "headline_low_level": "dp3"}}
    tex = mimicgen_table(both)
    assert r"\textit{DP3-like learned low level}" in tex and r"TAX3D & -- & \textbf{1.00 $\pm$ 0.00} \\" in tex
    assert headline({}, hier=both)["hier.threading_d2.verifier_gain"] == -1.0
    h = headline({}, hier=evals)
    assert h["hier.threading_d2.tax3d_verifier.success"] == 0.25 and h["hier.threading_d2.verifier_gain"] == 0.25
    assert h["hier.square_d2.oracle_subgoals.success"] == 0.75 and len(h) == 8
    if shutil.which("pdflatex"):
        (tmp_path / "tables").mkdir()
        (tmp_path / "tables" / "mimicgen.tex").write_text(tex)
        (tmp_path / "tables.tex").write_text(tables_document([Path("tables/mimicgen.tex")]))
        assert compile_latex(tmp_path / "tables.tex", tmp_path / "latex").stat().st_size > 1000
