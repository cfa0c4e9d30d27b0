"""The evaluation tables and the door figure of the `report` stage (paper Table 1, App. E, Fig. door).

Inputs are the parsed ``metrics/eval_<task>.json`` files of the evaluate stage and
``metrics/analysis.json`` of the analysis stage (schemas: the docstrings of
have.eval.metrics.summarize and have.eval.analysis; in short
``eval["policies"][name] = {"label", "group", "episodes", "objects", "failure_rate": {"avg_c",
"avg_s", "avg_c_ci", "avg_s_ci"}, "per_category", "steps_to_open", ...}``; rates are fractions).
Every function is data in, LaTeX text (or a PNG) out, and never fails on a missing piece: a policy
that was not evaluated has no row, an analysis that did not run has no table (``None``).

Tables follow the paper's layout in booktabs rules (no vertical rules): one header row per row group
(Baselines / Ours / Ours (Oracle) / Ablations), failure rates in % with one decimal, the strictly
best (lowest) value of every column in bold (none where the best is a tie); oracle rows use privileged information, so (like the
paper's Oracle Sampler row) they are never bold and do not take part in the comparison. Category
names stand in for the paper's icons, rotated. Captions state the setup read from the JSON and that
the numbers come from this pipeline's own (CPU) run.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from have.eval.config import POLICY_NAMES
from have.eval.outputs import GROUP_ORDER, group_colours, policy_figure
from have.reporting.summary import lookup

__all__ = [
    "GROUP_ORDER",
    "ORACLE_GROUPS",
    "ROW_ORDER",
    "category_label",
    "tex_escape",
    "category_table",
    "ci_table",
    "door_table",
    "door_figure",
    "valid_rate_table",
    "overfitting_table",
    "capacity_table",
    "eval_tables",
]

# Row groups of the paper's tables, in order; policies of other groups ("Analysis", "Reference")
# belong to the analysis figures, not to these tables.
# Groups whose policies read the simulator's ground truth: shown, but never compared (bold).
ORACLE_GROUPS = frozenset({"Ours (Oracle)"})
# Row order inside a group: the policy registry's (the paper's). A policy not listed goes after the
# listed ones of its group, by name.
ROW_ORDER = POLICY_NAMES

# Short column heads for the categories (the paper uses icons); others: "kitchen_pot" -> "Kitchen pot".
_CATEGORY_SHORT = {
    "storage_furniture": "Storage",
    "refrigerator": "Fridge",
    "washing_machine": "Washer",
    "dishwasher": "Dishwasher",
    "kitchen_pot": "Pot",
    "trash_can": "Trash can",
    "folding_chair": "Fold. chair",
    "coffee_machine": "Coffee m.",
}
# Heads of the overfitting table's columns (paper: General / Doors / Held-out).
_TASK_LABEL = {"fullset": "General", "doors": "Doors", "heldout": "Held-out", "uneven": "Uneven"}
# Columns of the capacity table: verifier variant policy -> the paper's head.
_CAPACITY_LABEL = {"have": "Original", "have_small": "Smaller", "have_big": "Bigger"}
_SOURCE = "Numbers from this pipeline's own CPU run, not the paper's."

_TEX_SPECIAL = {
    "\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
    "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}",
}  # fmt: skip


def tex_escape(s: str) -> str:
    """`s` as LaTeX text: every character special to LaTeX escaped."""
    return "".join(_TEX_SPECIAL.get(c, c) for c in str(s))


def category_label(category: str) -> str:
    """Short column head of a category: "storage_furniture" -> "Storage", "kitchen_pot" -> "Pot"."""
    if category in _CATEGORY_SHORT:
        return _CATEGORY_SHORT[category]
    s = category.replace("_", " ").strip()
    return s[:1].upper() + s[1:]


# ---------------------------------------------------------------------------------------------
# numbers


def _num(x: Any) -> float:
    """A finite float, or NaN for anything missing / not a number."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        return math.nan
    return v if math.isfinite(v) else math.nan


def _fmt(x: float, scale: float = 1.0, digits: int = 1) -> str:
    return "--" if x != x else f"{x * scale:.{digits}f}"


def _shown(x: float, scale: float, digits: int) -> float:
    """The value as printed (bold is decided on what the reader sees: a printed tie has no winner)."""
    return x if x != x else round(x * scale, digits)


def _bold_if(text: str, value: float, best: float) -> str:
    """``text`` in bold when ``value`` is the (finite) best of its column or row."""
    return rf"\textbf{{{text}}}" if value == value and value == best else text


def _best(values: Sequence[float], lower: bool = True) -> float:
    """The strictly best finite value; NaN (nothing bold) when fewer than two values can be compared
    or the best is shared (a column where several policies tie at the top has no winner)."""
    finite = [v for v in values if v == v]
    if len(finite) < 2:
        return math.nan
    best = min(finite) if lower else max(finite)
    return best if finite.count(best) == 1 else math.nan


def _ci(ci: Any, scale: float = 100.0, digits: int = 1) -> str:
    if not isinstance(ci, Sequence) or len(ci) != 2:
        return "--"
    lo, hi = _num(ci[0]), _num(ci[1])
    if lo != lo or hi != hi:
        return "--"
    return f"[{lo * scale:.{digits}f}, {hi * scale:.{digits}f}]"


# ---------------------------------------------------------------------------------------------
# rows


def _rows(ev: Mapping[str, Any], groups: Sequence[str] = GROUP_ORDER) -> list[tuple[str, list[tuple[str, Mapping[str, Any]]]]]:
    """The evaluated policies of the table `groups`: [(group, [(name, entry), ...]), ...] in table order;
    empty groups are left out."""
    policies = ev.get("policies") or {}
    rank = {n: i for i, n in enumerate(ROW_ORDER)}
    # then the evaluate stage's own order (its extra key "policy_order"), then the name
    order = ev.get("policy_order") if isinstance(ev.get("policy_order"), list) else []
    ran = {n: i for i, n in enumerate(order)}
    out = []
    for group in groups:
        names = [n for n, p in policies.items() if isinstance(p, Mapping) and p.get("group") == group]
        names.sort(key=lambda n: (rank.get(n, len(rank)), ran.get(n, len(ran)), n))
        if names:
            out.append((group, [(n, policies[n]) for n in names]))
    return out


def _run_setup(ev: Mapping[str, Any]) -> list[str]:
    """The run settings of an evaluation: ["at most 30 steps", "5 trials per object and joint", "$N=30$ ..."]."""
    parts = []
    if lookup(ev, "steps") is not None:
        parts.append(f"at most {int(ev['steps'])} steps")
    if lookup(ev, "trials") is not None:
        n = int(ev["trials"])
        parts.append(f"{n} trial{'' if n == 1 else 's'} per object and joint")
    if lookup(ev, "samples") is not None:
        parts.append(f"$N={int(ev['samples'])}$ proposals per decision after step 0")
    return parts


def _objects(ev: Mapping[str, Any]) -> str | None:
    """"40 test objects (200 episodes per policy)", or None if the policies do not say."""
    pols = [p for p in (ev.get("policies") or {}).values() if isinstance(p, Mapping)]
    objs = sorted({int(_num(p.get("objects"))) for p in pols if not math.isnan(_num(p.get("objects")))})
    eps = sorted({int(_num(p.get("episodes"))) for p in pols if not math.isnan(_num(p.get("episodes")))})
    if not objs:
        return None
    o = str(objs[0]) if len(objs) == 1 else f"{objs[0]}--{objs[-1]}"
    e = "" if not eps else (f" ({eps[0]}" if len(eps) == 1 else f" ({eps[0]}--{eps[-1]}") + " episodes per policy)"
    return f"{o} test objects{e}"


def _setup(ev: Mapping[str, Any]) -> str:
    """"Task `fullset`: at most 30 steps, 5 trials per object and joint, $N=30$ ..., 40 test objects (...)."."""
    parts = _run_setup(ev) + [x for x in [_objects(ev)] if x]
    task = tex_escape(ev.get("task", "?"))
    return f"Task \\texttt{{{task}}}: " + ", ".join(parts) + "." if parts else f"Task \\texttt{{{task}}}."


def _group_header(group: str, ncols: int) -> list[str]:
    return [rf"\textbf{{{tex_escape(group)}}} & \multicolumn{{{ncols}}}{{c}}{{}} \\"]


def _rules(body: list[str]) -> list[str]:
    """booktabs rules for a table body written with a rule marker ``RULE`` between blocks: the
    first becomes \\toprule, the last \\bottomrule, the others \\midrule."""
    idx = [i for i, line in enumerate(body) if line == _RULE]
    out = list(body)
    for k, i in enumerate(idx):
        out[i] = r"\toprule" if k == 0 else r"\bottomrule" if k == len(idx) - 1 else r"\midrule"
    return out


_RULE = "RULE"


def _bold_rows(
    groups: list[tuple[str, list[tuple[str, Mapping[str, Any]]]]],
    columns: Sequence[Callable[[Mapping[str, Any]], float]],
    scale: float,
    digits: int,
    lower: bool = True,
) -> tuple[list[tuple[str, list[tuple[str, list[str]]]]], list[float]]:
    """Format every row's cells; bold the best printed value per column over the non-oracle rows."""
    vals = {(g, n): [_shown(_num(c(p)), scale, digits) for c in columns] for g, rows in groups for n, p in rows}
    best = [
        _best([v[j] for (g, _), v in vals.items() if g not in ORACLE_GROUPS], lower) for j in range(len(columns))
    ]
    out = []
    for g, rows in groups:
        cells_rows = []
        for n, p in rows:
            cells = []
            for j, v in enumerate(vals[(g, n)]):
                s = "--" if v != v else f"{v:.{digits}f}"
                cells.append(s if g in ORACLE_GROUPS else _bold_if(s, v, best[j]))
            cells_rows.append((tex_escape(p.get("label") or n), cells))
        out.append((g, cells_rows))
    return out, best


PART_COLUMNS = 12  # category_table: numeric columns per stacked part (two parts of the full set fit one page)


def _fit(body: list[str]) -> list[str]:
    """``body`` (one tabular) shrunk to the text width if wider; a narrow one is never blown up."""
    return [r"\resizebox{\ifdim\width>\textwidth\textwidth\else\width\fi}{!}{", *body, "}"]


def _table(body: list[str], caption: str, label: str, star: bool = False, resize: bool = True) -> str:
    env = "table*" if star else "table"
    inner = _fit(body) if resize else body
    return "\n".join(
        [rf"\begin{{{env}}}[ht]", r"\centering", *inner, r"\smallskip", rf"\caption{{{caption}}}",
         rf"\label{{{label}}}", rf"\end{{{env}}}", ""]
    )  # fmt: skip


def _excluded_note(ev: Mapping[str, Any]) -> str:
    """The caption's note on oracle rows, if the table has any."""
    if not any(g in ORACLE_GROUPS for g, _ in _rows(ev)):
        return ""
    return " Oracle rows read the simulator's ground truth and are left out of the comparison (never bold)."


# ---------------------------------------------------------------------------------------------
# tables


def category_table(ev: Mapping[str, Any], title: str = "Failure Rate", table_groups: Sequence[str] = GROUP_ORDER) -> str | None:
    """Paper Table 1 / App. E held-out table: AVG_c, AVG_s, then one column per category of
    ``ev["categories"]``; failure rate in %, best per column bold. None if no policy has a row.
    ``table_groups``: the policy groups shown, in order (the paper's; "Reference" adds the GT oracle)."""
    groups = _rows(ev, table_groups)
    if not groups:
        return None
    cats = [str(c) for c in ev.get("categories") or []]
    if not cats:  # fall back to what the policies report, in a stable order
        cats = sorted({c for _, rows in groups for _, p in rows for c in (p.get("per_category") or {})})
    columns: list[Callable[[Mapping[str, Any]], float]] = [
        lambda p: lookup(p, "failure_rate", "avg_c"),
        lambda p: lookup(p, "failure_rate", "avg_s"),
    ]
    columns += [(lambda p, c=c: lookup(p, "per_category", c)) for c in cats]
    formatted, _ = _bold_rows(groups, columns, 100.0, 1)
    heads = [r"\textbf{AVG$_c$}", r"\textbf{AVG$_s$}", *(rf"\rotatebox{{90}}{{{tex_escape(category_label(c))}}}" for c in cats)]
    # at most PART_COLUMNS numbers per row, the parts stacked: every part at its natural size
    # (one row of 23 columns had to be shrunk to ~6 pt to fit the page)
    parts = -(-len(heads) // PART_COLUMNS)
    size = -(-len(heads) // parts)
    body = [r"\renewcommand{\arraystretch}{1.2}", r"\setlength\tabcolsep{.3em}"]
    for k in range(parts):
        cols = range(k * size, min(len(heads), (k + 1) * size))
        part = [r"\begin{tabular}{l" + "c" * len(cols) + "}", _RULE,
                "".join(f" & {heads[j]}" for j in cols) + r" \\"]
        for g, rows in formatted:
            part += [_RULE, *_group_header(g, len(cols))]
            part += [f"{label} & " + " & ".join(cells[j] for j in cols) + r" \\" for label, cells in rows]
        body += ([r"\par\medskip"] if k else []) + _fit(_rules([*part, _RULE, r"\end{tabular}"]))
    caption = (
        rf"\textbf{{{tex_escape(title)} \% ($\downarrow$)}}: lower is better; AVG$_c$ = average over categories, "
        r"AVG$_s$ = average over all episodes; best value per column in bold. "
        + _setup(ev)
        + _excluded_note(ev)
        + " "
        + _SOURCE
    )
    return _table(body, caption, f"tab:eval-{ev.get('task', 'task')}", star=True, resize=False)


def ci_table(ev: Mapping[str, Any]) -> str | None:
    """AVG_c and AVG_s (%) of every row with their 95% bootstrap intervals over objects, and the mean
    normalized distance (higher is better). None if no policy has a row."""
    groups = _rows(ev)
    if not groups:
        return None
    columns: list[Callable[[Mapping[str, Any]], float]] = [
        lambda p: lookup(p, "failure_rate", "avg_c"),
        lambda p: lookup(p, "failure_rate", "avg_s"),
    ]
    formatted, _ = _bold_rows(groups, columns, 100.0, 1)
    nd_groups = _bold_rows(groups, [lambda p: lookup(p, "normalized_distance", "mean")], 1.0, 3, lower=False)[0]
    body = [
        r"\begin{tabular}{lccccc}",
        _RULE,
        r" & \textbf{AVG$_c$} & 95\% CI & \textbf{AVG$_s$} & 95\% CI & Norm. dist. ($\uparrow$) \\",
    ]
    for (g, rows), (_, nd_rows) in zip(formatted, nd_groups):
        body += [_RULE, *_group_header(g, 5)]
        entries = dict(groups)[g]
        for (label, cells), (_, p), (_, nd) in zip(rows, entries, nd_rows):
            fr = p.get("failure_rate") or {}
            body.append(
                f"{label} & {cells[0]} & {_ci(fr.get('avg_c_ci'))} & {cells[1]} & {_ci(fr.get('avg_s_ci'))} & {nd[0]}"
                + r" \\"
            )
    body = _rules([*body, _RULE, r"\end{tabular}"])
    caption = (
        r"\textbf{Failure Rate \% ($\downarrow$) with 95\% bootstrap intervals over objects}, and the mean "
        r"normalized distance to fully open ($\uparrow$); best value per column in bold. "
        + _setup(ev)
        + _excluded_note(ev)
        + " "
        + _SOURCE
    )
    return _table(body, caption, f"tab:eval-{ev.get('task', 'task')}-ci")


def _signed_ci(ci: Any, scale: float, digits: int) -> str:
    """"[-62.5, -12.5]", bold when the interval excludes 0."""
    text = _ci(ci, scale, digits)
    if text == "--":
        return text
    lo, hi = _num(ci[0]), _num(ci[1])
    return rf"\textbf{{{text}}}" if lo > 0 or hi < 0 else text


def paired_table(ev: Mapping[str, Any]) -> str | None:
    """HAVE minus every other policy on the same objects (the evaluation's ``paired`` block): failure
    rate AVG_c and AVG_s in points and mean steps to open, each with its 95% paired bootstrap interval,
    the interval in bold where it excludes 0. None without paired differences."""
    paired = ev.get("paired") or {}
    diffs = paired.get("policies") or {}
    ref = (ev.get("policies") or {}).get(paired.get("reference"), {})
    rows = [(n, p) for _, group in _rows(ev) for n, p in group if n in diffs]
    if not rows:
        return None
    body = [r"\begin{tabular}{lrcrcrc}", r"\toprule",
            r"$-$ & $\Delta$AVG$_c$ & 95\% CI & $\Delta$AVG$_s$ & 95\% CI & $\Delta$steps to open & 95\% CI \\",
            r"\midrule"]
    for n, p in rows:
        d = diffs[n]
        cells = []
        for key, scale, digits in (("avg_c", 100.0, 1), ("avg_s", 100.0, 1), ("steps_to_open", 1.0, 2)):
            cells += [_fmt(_num(lookup(d, key, "diff")), scale, digits), _signed_ci(lookup(d, key, "ci"), scale, digits)]
        body.append(f"{tex_escape(p.get('label') or n)} & " + " & ".join(cells) + r" \\")
    body += [r"\bottomrule", r"\end{tabular}"]
    caption = (
        rf"\textbf{{{tex_escape(ref.get('label') or paired.get('reference', '?'))} minus each policy}} on the same "
        r"objects: failure rate in percentage points and mean steps to open (negative: the reference is better), "
        r"with 95\% paired bootstrap intervals over objects (one resampling of objects for both policies); an "
        r"interval in bold excludes 0. " + _setup(ev) + " " + _SOURCE
    )
    return _table(body, caption, f"tab:eval-{ev.get('task', 'task')}-paired")


def door_table(ev: Mapping[str, Any]) -> str | None:
    """The door figure's numbers: failure rate (%) and mean steps to open, each with its 95% interval."""
    groups = _rows(ev)
    if not groups:
        return None
    fr = _bold_rows(groups, [lambda p: lookup(p, "failure_rate", "avg_s")], 100.0, 1)[0]
    st = _bold_rows(groups, [lambda p: lookup(p, "steps_to_open", "mean")], 1.0, 1)[0]
    body = [
        r"\begin{tabular}{lcccc}",
        _RULE,
        r" & \textbf{Failure rate \%} & 95\% CI & \textbf{Steps to open} & 95\% CI \\",
    ]
    for (g, rows), (_, st_rows) in zip(fr, st):
        body += [_RULE, *_group_header(g, 4)]
        for (label, cells), (_, p), (_, sc) in zip(rows, dict(groups)[g], st_rows):
            body.append(
                f"{label} & {cells[0]} & {_ci(lookup(p, 'failure_rate', 'avg_s_ci'))} & {sc[0]} & "
                f"{_ci(lookup(p, 'steps_to_open', 'ci'), 1.0)}" + r" \\"
            )
    body = _rules([*body, _RULE, r"\end{tabular}"])
    caption = (
        r"\textbf{Multi-modal doors}: failure rate over all episodes ($\downarrow$) and mean steps to open "
        r"($\downarrow$; an episode that never opens counts as the step limit plus one), with 95\% bootstrap "
        r"intervals over objects; best value per column in bold. "
        + _setup(ev)
        + _excluded_note(ev)
        + " "
        + _SOURCE
    )
    return _table(body, caption, "tab:eval-doors")


def door_figure(ev: Mapping[str, Any], path: str | Path) -> bool:
    """Bar plot (PNG at `path`) of the door result: failure rate (%) and mean steps to open per policy,
    95% interval whiskers, bars coloured by row group. False (nothing written) if no policy has a row."""

    groups = _rows(ev)
    if not groups:
        return False
    colours = group_colours([g for g, _ in groups])
    rows = [(str(p.get("label") or n), colours[g], p) for g, rs in groups for n, p in rs]
    trials = ev.get("trials", "?")
    setup = f"{ev.get('steps', '?')} steps, {trials} trial{'' if trials == 1 else 's'}, N={ev.get('samples', '?')}"
    policy_figure(rows, path, f"Multi-modal doors ({setup}); whiskers: 95% bootstrap CI over objects",
                  legend={g: colours[g] for g, _ in groups})
    return True


def _setup_of(tasks: Sequence[str | None], evals: Mapping[str, Mapping[str, Any]]) -> str:
    """The caption sentence with the setup of the evaluations of `tasks` (those given): the run
    settings once if they agree, and the objects per task."""
    evs = [(t, evals[t]) for t in tasks if t and isinstance(evals.get(t), Mapping)]
    if not evs:
        return ""
    if len({tuple(_run_setup(ev)) for _, ev in evs}) > 1:
        return " Test numbers: " + " ".join(_setup(ev) for _, ev in evs)
    objs = [f"\\texttt{{{tex_escape(t)}}} {_objects(ev) or '--'}" for t, ev in evs]
    return " Test numbers: " + ", ".join(_run_setup(evs[0][1]) + objs) + "."


def _section_setup(section: Mapping[str, Any]) -> str:
    """The setup an analysis recorded beside its numbers (any of steps / trials / samples / objects;
    a value per split, e.g. steps {"train": 20, "test": 30}, is written out per split)."""
    parts = []
    for k in ("steps", "trials", "samples", "objects"):
        v = section.get(k)
        if isinstance(v, Mapping):
            parts += [f"{v[s]} {k} ({s})" for s in sorted(v) if v[s] is not None]
        elif v is not None:
            parts.append(f"{v} {k}")
    return (" Setup: " + ", ".join(tex_escape(x) for x in parts) + ".") if parts else ""


def _source_of(section: Mapping[str, Any], split: str) -> str:
    """Where a split's numbers came from: the evaluation stage's episodes or the analysis stage's."""
    src = ((section.get("sources") or {}).get(split) or {}).get("source")
    return {"evaluate": "the evaluation", "analysis": "the analysis stage's own rollouts"}.get(src, "")


def valid_rate_table(analysis: Mapping[str, Any], evals: Mapping[str, Mapping[str, Any]] | None = None) -> str | None:
    """App. E.1 valid-rate table: rows 1 / 2 / 3 failed steps in the history, the % of trials whose
    top-scored action avoids the failed modes (highest in bold), and the trial counts. None if the
    analysis did not run."""
    vr = analysis.get("valid_rate")
    if not isinstance(vr, Mapping) or not isinstance(vr.get("rows"), Mapping) or not vr["rows"]:
        return None
    rows = sorted(vr["rows"], key=lambda k: (_num(k) if _num(k) == _num(k) else math.inf, str(k)))
    vals = [_shown(_num(vr["rows"][k]), 100.0, 1) for k in rows]
    best = _best(vals, lower=False)
    trials = vr.get("trials") or {}
    body = [r"\begin{tabular}{rcc}", r"\toprule",
            r"\textbf{Failed steps in the history} & \textbf{Valid rate \%} & Trials \\", r"\midrule"]  # fmt: skip
    for k, v in zip(rows, vals):
        s = _bold_if(_fmt(v, 1.0, 1), v, best)
        n = trials.get(k, trials.get(str(k)))
        body.append(f"{tex_escape(k)} & {s} & {'--' if n is None else int(n)}" + r" \\")
    body += [r"\bottomrule", r"\end{tabular}"]
    task = vr.get("task", "doors")
    geos = vr.get("geometries")
    where = f", {len(geos)} door geometries of the test split" if isinstance(geos, list) and geos else ""
    caption = (
        r"\textbf{Failure history analysis (valid rate, $\uparrow$)}: with 1, 2 or 3 failed steps in the "
        r"history, the share of trials whose top-scored action avoids every failed mode; best in bold. "
        rf"Task \texttt{{{tex_escape(task)}}}{where}.{_section_setup(vr)} {_SOURCE}"
    )
    return _table(body, caption, "tab:valid-rate")


def _columns(section: Mapping[str, Any], splits: Sequence[str], labels: Mapping[str, str]) -> list[str]:
    """The keys present in any of ``section``'s splits: those of ``labels`` in its order, then the rest sorted."""
    present = {k for s in splits for k in section[s]}
    return [k for k in labels if k in present] + sorted(present - set(labels))


def _column_header(keys: Sequence[str], labels: Mapping[str, str]) -> str:
    return " & " + " & ".join(tex_escape(labels.get(k, k)) for k in keys) + r" \\"


def overfitting_table(analysis: Mapping[str, Any], evals: Mapping[str, Mapping[str, Any]] | None = None) -> str | None:
    """Overfitting table: rows train / test set, columns General / Doors / Held-out (AVG_c failure
    rate %, lower in bold) and, when the pick-up task was evaluated, Uneven: its reference policy
    (HAVE + Cond) on the rod set (train) and the unseen set (test), both from its evaluation. None
    if the analysis did not run."""
    of = analysis.get("overfitting")
    if not isinstance(of, Mapping):
        return None
    of = {s: dict(of[s]) if isinstance(of.get(s), Mapping) else of.get(s) for s in of}
    uneven = (evals or {}).get("uneven")
    ref = lookup(uneven, "paired", "reference")
    if isinstance(uneven, Mapping) and ref and isinstance(of.get("train"), dict) and isinstance(of.get("test"), dict):
        of["train"]["uneven"] = lookup(uneven, "splits", "train", "policies", ref, "failure_rate", "avg_c")
        of["test"]["uneven"] = lookup(uneven, "policies", ref, "failure_rate", "avg_c")
    splits = [s for s in ("train", "test") if isinstance(of.get(s), Mapping)]
    if not splits:
        return None
    tasks = _columns(of, splits, _TASK_LABEL)
    vals = {s: [_shown(_num(of[s].get(t)), 100.0, 1) for t in tasks] for s in splits}
    best = [_best([vals[s][j] for s in splits]) for j in range(len(tasks))]
    body = [r"\begin{tabular}{lc" + "c" * (len(tasks) - 1) + "}", r"\toprule",
            _column_header(tasks, _TASK_LABEL), r"\midrule"]  # fmt: skip
    for s in splits:
        cells = []
        for j, v in enumerate(vals[s]):
            cells.append(_bold_if(_fmt(v, 1.0, 1), v, best[j]))
        body.append(f"{'Train set' if s == 'train' else 'Test set'} & " + " & ".join(cells) + r" \\")
    body += [r"\bottomrule", r"\end{tabular}"]
    setups = _setup_of(tasks, evals or {})
    caption = (
        r"\textbf{Overfitting analysis} (HAVE's failure rate \%, averaged over categories, $\downarrow$) on "
        r"the training objects (the analysis stage's own rollouts) and on the test objects (the evaluation); "
        + (r"Uneven: HAVE + Cond on the training rods and on the unseen objects, both from the evaluation; "
           if "uneven" in tasks else "")
        + rf"lower of each column in bold.{_section_setup(of)}{setups} {_SOURCE}"
    )
    return _table(body, caption, "tab:overfitting")


def capacity_table(analysis: Mapping[str, Any], evals: Mapping[str, Mapping[str, Any]] | None = None) -> str | None:
    """Capacity table: rows train / unseen categories, columns Original / Smaller / Bigger verifier,
    cells "AVG_s (AVG_c)" failure rate % like the paper; the lowest AVG_s of each row in bold (the
    columns are the models compared). None if the analysis did not run."""
    cap = analysis.get("capacity")
    if not isinstance(cap, Mapping):
        return None
    splits = [s for s in ("train", "test") if isinstance(cap.get(s), Mapping) and cap[s]]
    if not splits:
        return None
    pols = _columns(cap, splits, _CAPACITY_LABEL)
    body = [r"\begin{tabular}{l" + "c" * len(pols) + "}", r"\toprule",
            _column_header(pols, _CAPACITY_LABEL), r"\midrule"]  # fmt: skip
    for s in splits:
        avg_s = [_shown(_num(lookup(cap[s], p, "avg_s")), 100.0, 1) for p in pols]
        avg_c = [_shown(_num(lookup(cap[s], p, "avg_c")), 100.0, 1) for p in pols]
        best = _best(avg_s)
        cells = []
        for vs, vc in zip(avg_s, avg_c):
            cells.append(_bold_if(f"{_fmt(vs, 1.0, 1)} ({_fmt(vc, 1.0, 1)})", vs, best))
        body.append(f"{'Train categories' if s == 'train' else 'Unseen categories'} & " + " & ".join(cells) + r" \\")
    body += [r"\bottomrule", r"\end{tabular}"]
    task = cap.get("task", "heldout")
    train_src = _source_of(cap, "train") or "the analysis stage's own rollouts"
    test_src = _source_of(cap, "test") or "the evaluation"
    caption = (
        rf"\textbf{{Capacity analysis on \texttt{{{tex_escape(task)}}}}} (failure rate \%, $\downarrow$), "
        r"cells AVG$_s$ (AVG$_c$); lowest AVG$_s$ of each row in bold. Original / Smaller / Bigger: "
        r"the verifier at the default, smaller and bigger transformer size; train categories: "
        rf"{train_src} on training objects, unseen categories: {test_src}."
        rf"{_section_setup(cap)}{_setup_of([task], evals or {})} {_SOURCE}"
    )
    return _table(body, caption, "tab:capacity")


# The pick-up table's rows (paper Table uneven-object-val): policy -> (group, label).
_UNEVEN_ROWS = {
    "flowbot3d": ("Baselines", "FlowBot3D"), "flowbothd": ("Baselines", "FlowBotHD (w/o CC)"),
    "generator_only": ("Baselines", "Generator Only"), "cond_diffusion": ("Baselines", "Conditional Diffusion"),
    "have": ("Ours", "HAVE + Uncond (Ours)"), "have_cond": ("Ours", "HAVE + Cond (Ours)"),
    "oracle_sampler": ("Oracle", "Oracle Sampler"),
}


def _uneven_sets(ev: Mapping[str, Any]) -> list[tuple[str, Mapping[str, Any]]]:
    """(column head, summary) of the rod set (the train split) and the unseen set (the evaluation split)."""
    sets = [("Rod", lookup(ev, "splits", "train")), ("Unseen", ev)]
    return [(name, m) for name, m in sets if isinstance(m, Mapping) and isinstance(m.get("policies"), Mapping)]


def uneven_table(ev: Mapping[str, Any]) -> str | None:
    """Paper Table uneven-object-val: failure rate % (share of episodes, AVG_s) on the rod set and the
    unseen set with their 95% bootstrap intervals, the paper's rows in its order; lowest of each
    column among the non-oracle rows in bold. None without a pick-up evaluation."""
    sets = _uneven_sets(ev)
    if not sets:
        return None
    rows = [p for p in _UNEVEN_ROWS if any(p in m["policies"] for _, m in sets)]
    val = {(p, c): _shown(_num(lookup(m, "policies", p, "failure_rate", "avg_s")), 100.0, 1)
           for p in rows for c, m in sets}
    best = {c: _best([val[(p, c)] for p in rows if _UNEVEN_ROWS[p][0] != "Oracle"]) for c, _ in sets}
    body = [r"\begin{tabular}{l" + "c" * len(sets) + "}", _RULE,
            " & " + " & ".join(rf"\textbf{{{c}}}" for c, _ in sets) + r" \\"]
    group = None
    for p in rows:
        g, label = _UNEVEN_ROWS[p]
        if g != group:
            body.append(_RULE)
            if g == "Baselines":
                body += _group_header("Baselines", len(sets))
            group = g
        cells = []
        for c, m in sets:
            v = val[(p, c)]
            text = _fmt(v, 1.0, 1) if g == "Oracle" else _bold_if(_fmt(v, 1.0, 1), v, best[c])
            ci = _ci(lookup(m, "policies", p, "failure_rate", "avg_s_ci"))
            cells.append(text + (rf" {{\scriptsize {ci}}}" if ci != "--" else ""))
        body.append(f"{tex_escape(label)} & " + " & ".join(cells) + r" \\")
    body = _rules([*body, _RULE, r"\end{tabular}"])
    caption = (
        r"\textbf{Failure rate \% given the step budget on the ambiguous rod set and the unseen set} "
        r"($\downarrow$), brackets: 95\% bootstrap interval over objects; lowest non-oracle value of each "
        rf"column in bold. {_setup(ev)} Rod: the training rods ({lookup(ev, 'splits', 'train', 'trials')} trials "
        rf"per rod); Unseen: objects never trained on. {_SOURCE}"
    )
    return _table(body, caption, "tab:uneven-object-val")


def uneven_paired_table(ev: Mapping[str, Any]) -> str | None:
    """The reference policy (HAVE + Cond) minus each other row, failure rate points with the paired
    95% bootstrap interval over objects, on the rod set and the unseen set."""
    sets = [(c, m) for c, m in _uneven_sets(ev) if isinstance(lookup(m, "paired", "policies"), Mapping)]
    if not sets:
        return None
    ref = lookup(sets[0][1], "paired", "reference")
    others = [p for p in _UNEVEN_ROWS if p != ref and any(p in m["paired"]["policies"] for _, m in sets)]
    if not others:
        return None
    body = [r"\begin{tabular}{l" + "c" * len(sets) + "}", r"\toprule",
            " & " + " & ".join(c for c, _ in sets) + r" \\", r"\midrule"]
    for p in others:
        cells = []
        for _, m in sets:
            d = lookup(m, "paired", "policies", p, "avg_s")
            cells.append("--" if not isinstance(d, Mapping) else
                         f"{_fmt(_num(d.get('diff')), 100.0, 1)} {_signed_ci(d.get('ci'), 100.0, 1)}")
        body.append(f"{tex_escape(_UNEVEN_ROWS[p][1])} & " + " & ".join(cells) + r" \\")
    body += [r"\bottomrule", r"\end{tabular}"]
    ref_label = _UNEVEN_ROWS.get(ref, ("", str(ref)))[1]
    caption = (
        rf"\textbf{{{tex_escape(ref_label)} minus each policy}}: failure-rate difference in points (share of "
        r"episodes), paired 95\% bootstrap interval over objects in brackets (an interval below 0: "
        rf"{tex_escape(ref_label)} fails less). {_setup(ev)} {_SOURCE}"
    )
    return _table(body, caption, "tab:uneven-paired")


def eval_tables(
    evals: Mapping[str, Mapping[str, Any]], analysis: Mapping[str, Any] | None
) -> dict[str, str]:
    """Every table that the inputs allow, as {file name: LaTeX}. ``evals[task]`` = a parsed
    eval_<task>.json; the doors task gets the door table, every other task the category tables."""
    out: dict[str, str] = {}
    for task, ev in sorted(evals.items()):
        if task == "doors":
            tables = {"doors.tex": door_table(ev)}
        elif task == "uneven":
            out.update({k: v for k, v in (("uneven.tex", uneven_table(ev)),
                                          ("uneven_paired.tex", uneven_paired_table(ev))) if v is not None})
            continue
        else:
            title = "Failure Rate on Held-out Categories" if task == "heldout" else "Failure Rate"
            tables = {f"{task}.tex": category_table(ev, title), f"{task}_ci.tex": ci_table(ev)}
        tables[f"{task}_paired.tex"] = paired_table(ev)
        out.update({k: v for k, v in tables.items() if v is not None})
    if analysis:
        for name, fn in (("valid_rate.tex", valid_rate_table), ("overfitting.tex", overfitting_table),
                         ("capacity.tex", capacity_table)):  # fmt: skip
            t = fn(analysis, evals)
            if t is not None:
                out[name] = t
    return out
