"""The paper's MimicGen table (App. "Generation-Verification for Hierarchical Policy Learning") from
the ``metrics/hier_eval_<task>.json`` files of the hier_eval stage (schema: the docstring of
have.eval.hier_eval.summarize; rates are fractions).

Rows, once per low level (the goal-reaching controller, the DP3-like learned policy; a group only
where it was evaluated): TAX3D (one sampled sub-goal) and TAX3D + Verifier (the verifier's pick of
N), success rate mean +- std over the training seeds as the paper gives them, and the paired gain of
the verifier per initial state with its 95% bootstrap interval; then the demo script's own
sub-goals with the goal-reaching low level, the reference that says what it reaches with perfect
sub-goals (never bold). Columns: the tasks in the
paper's order, those evaluated only.
"""

from __future__ import annotations

from typing import Any, Mapping

from have.hier.config import HIER_TASKS
from have.reporting.eval_report import tex_escape
from have.reporting.summary import lookup

__all__ = ["TASK_LABELS", "mimicgen_table"]

TASK_LABELS = {"square_d2": "Square D2", "nut_assembly_d0": "Nut Assembly D0", "threading_d2": "Threading D2"}
_ROWS = (("tax3d", "TAX3D"), ("tax3d_verifier", "TAX3D + Verifier"))
# row suffix, group title, its short name in the caption
_GROUPS = (("", "Goal-reaching low level", "goal-reaching"), ("_dp3", "DP3-like learned low level", "DP3-like"))


def _rate(p: Mapping[str, Any] | None) -> str:
    if not p or p.get("mean") is None:
        return "--"
    std = p.get("std")
    return f"{p['mean']:.2f}" + (rf" $\pm$ {std:.2f}" if std is not None else "")


def _interval(ci: Any) -> str:
    return f"[{ci[0]:+.2f}, {ci[1]:+.2f}]" if isinstance(ci, (list, tuple)) and len(ci) == 2 else "--"


def mimicgen_table(evals: Mapping[str, Mapping[str, Any]]) -> str | None:
    """LaTeX table of the hierarchical tasks in ``evals`` (task -> hier_eval metrics), None if none."""
    tasks = [t for t in HIER_TASKS if t in evals] + sorted(t for t in evals if t not in HIER_TASKS)
    if not tasks:
        return None
    body = []
    for sfx, group, _ in _GROUPS:
        rows = [(p + sfx, label) for p, label in _ROWS]
        if not any(lookup(evals[t], "policies", p) for t in tasks for p, _ in rows):
            continue
        body.append(rf"\multicolumn{{{len(tasks) + 1}}}{{l}}{{\textit{{{group}}}}} \\")
        means = {t: [lookup(evals[t], "policies", p, "mean") for p, _ in rows] for t in tasks}
        for i, (p, label) in enumerate(rows):
            cells = []
            for t in tasks:
                text = _rate(lookup(evals[t], "policies", p))
                m = means[t]
                if None not in m and m[i] == max(m) and m.count(max(m)) == 1:
                    text = rf"\textbf{{{text}}}"
                cells.append(text)
            body.append(f"{label} & " + " & ".join(cells) + r" \\")
        body.append(r"Verifier gain, paired [95\% CI] & " + " & ".join(
            (f"{g:+.2f} " if (g := lookup(evals[t], "verifier_gain" + sfx, "paired_mean")) is not None else "")
            + _interval(lookup(evals[t], "verifier_gain" + sfx, "interval")) for t in tasks) + r" \\")
    if any(lookup(evals[t], "policies", "oracle_subgoals") for t in tasks):
        body.append(r"\midrule")
        body.append(r"Demo sub-goals, goal-reaching (reference) & " + " & ".join(
            _rate(lookup(evals[t], "policies", "oracle_subgoals")) for t in tasks) + r" \\")
    learned = [p + sfx for sfx, _, _ in _GROUPS for p, _ in _ROWS]
    seeds = max(len(lookup(evals[t], "policies", p, "per_seed") or {}) for t in tasks for p in learned)
    groups = [(sfx, short) for sfx, _, short in _GROUPS
              if any(lookup(evals[t], "policies", "tax3d_verifier" + sfx) for t in tasks)]
    setup = f"({' / '.join(short for _, short in groups)}): " + ", ".join(
        f"{tex_escape(TASK_LABELS.get(t, t))} " + " / ".join(
            str(lookup(evals[t], "policies", "tax3d_verifier" + sfx, "episodes") or "--") for sfx, _ in groups)
        for t in tasks)
    caption = (r"\textbf{Hierarchical sub-goal verification} (success rate, $\uparrow$): mean $\pm$ std over "
               f"{seeds} training seed{'s' if seeds != 1 else ''}; the better of the two learned rows of a low level in bold. Episodes per learned row {setup}. "
               "The paired gain is TAX3D + Verifier minus TAX3D per initial state (the same states for every "
               "policy and seed), its interval a bootstrap over the states. Demo sub-goals: the scripted demo's "
               "own sub-goals from the same initial state, executed by the goal-reaching low level. Numbers from this pipeline's "
               "own CPU run, not the paper's.")
    return "\n".join([
        r"\begin{table}[ht]", r"\centering", r"\begin{tabular}{l" + "c" * len(tasks) + "}", r"\toprule",
        " & " + " & ".join(tex_escape(TASK_LABELS.get(t, t)) for t in tasks) + r" \\", r"\midrule",
        *body, r"\bottomrule", r"\end{tabular}", r"\smallskip", rf"\caption{{{caption}}}", r"\label{tab:mimicgen}",
        r"\end{table}", ""])
