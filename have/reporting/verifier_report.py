"""The verifier_summary stage's table and figure: how much each verifier variant loses against HAVE.

Inputs are the train_verifier metrics files (have.train.verifier_eval groups), as
results[task][variant] = the parsed JSON.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from have.models.configs import VARIANT_LABELS

__all__ = ["TARGET", "load_variant_metrics", "variant_summary", "variant_table_latex", "variant_figure"]

TARGET = 0.8  # doors test, history with a failure: top-1 and pairwise accuracy (the verifier's quality target)


def _fmt(v: float) -> str:
    return "--" if v != v else f"{v:.3f}"


def variant_table_latex(results: Mapping[str, Mapping[str, Mapping[str, Any]]], tasks: Sequence[str],
                        variants: Sequence[str], group: str = "failure", split: str = "test",
                        reference: str = "have") -> str:
    """A booktabs table: one row per variant, per task the top-1 and pairwise accuracy of
    ``split``/``group`` and in parentheses the change against ``reference``; the best value of
    every column in bold. results[task][variant] = a train_verifier metrics dict."""
    cols = [(t, m) for t in tasks for m in ("top1", "pairwise")]

    def val(task: str, var: str, metric: str) -> float:
        try:
            return float(results[task][var][split][group][metric])
        except (KeyError, TypeError):
            return math.nan

    best = {}  # the strictly best value of each column; NaN (nothing bold) when it ties
    for t, m in cols:
        finite = [x for x in (val(t, v, m) for v in variants) if x == x]
        top = max(finite) if finite else math.nan
        best[(t, m)] = top if sum(abs(x - top) < 5e-4 for x in finite) == 1 else math.nan
    esc = lambda s: s.replace("_", r"\_")  # noqa: E731
    lines = [r"\begin{tabular}{l" + "rr" * len(tasks) + "}", r"\toprule"]
    lines.append(" & " + " & ".join(rf"\multicolumn{{2}}{{c}}{{{esc(t)}}}" for t in tasks) + r" \\")
    lines.append("".join(rf"\cmidrule(lr){{{2 + 2 * i}-{3 + 2 * i}}}" for i in range(len(tasks))))
    lines.append("Variant & " + " & ".join("Top-1" if m == "top1" else "Pairwise" for _, m in cols) + r" \\")
    lines.append(r"\midrule")
    for v in variants:
        cells = []
        for t, m in cols:
            x = val(t, v, m)
            s = _fmt(x)
            if x == x and abs(x - best[(t, m)]) < 5e-4:
                s = rf"\textbf{{{s}}}"
            ref = val(t, reference, m)
            if v != reference and x == x and ref == ref:
                s += f" ({x - ref:+.3f})"
            cells.append(s)
        lines.append(f"{esc(VARIANT_LABELS.get(v, v))} & " + " & ".join(cells) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}"]
    caption = (f"Verifier variants on the {split} split, decisions whose history holds a failed attempt "
               f"(top-1 over informative sets; in parentheses: change against {esc(VARIANT_LABELS.get(reference, reference))}; "
               f"the strictly best value per column in bold).")
    # shrunk to the text width when wider (never enlarged)
    fit = [r"\resizebox{\ifdim\width>\textwidth\textwidth\else\width\fi}{!}{", *lines, "}"]
    return "\n".join([r"\begin{table}[ht]", r"\centering", r"\small", *fit, rf"\caption{{{caption}}}",
                      r"\end{table}", ""])


def variant_figure(results: Mapping[str, Mapping[str, Mapping[str, Any]]], tasks: Sequence[str],
                   variants: Sequence[str], path: str | Path, group: str = "failure", split: str = "test") -> None:
    """Grouped bars: top-1 and pairwise accuracy of every variant per task (PNG at ``path``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from have.io import atomic_path

    fig, axes = plt.subplots(1, 2, figsize=(12, 3.6), sharey=True)
    w = 0.8 / max(1, len(variants))
    for ax, metric, title in zip(axes, ("top1", "pairwise"), ("top-1 accuracy", "pairwise accuracy")):
        for i, v in enumerate(variants):
            ys = []
            for t in tasks:
                try:
                    ys.append(float(results[t][v][split][group][metric]))
                except (KeyError, TypeError):
                    ys.append(math.nan)
            ax.bar(np.arange(len(tasks)) + (i - (len(variants) - 1) / 2) * w, np.nan_to_num(ys), w,
                   label=VARIANT_LABELS.get(v, v))
        ax.axhline(TARGET, color="k", lw=0.8, ls="--", label=f"target {TARGET:g} (doors)")
        if metric == "pairwise":
            ax.axhline(0.5, color="0.4", lw=0.8, ls=":", label="chance (pairwise 0.5)")
        ax.set_xticks(np.arange(len(tasks)), tasks)
        ax.set_title(f"{title} ({split}, history with a failure)")
        ax.set_ylim(0, 1)
    axes[0].set_ylabel("accuracy")
    handles, labels = axes[1].get_legend_handles_labels()  # the right panel also holds the chance line
    fig.legend(handles, labels, fontsize=8, loc="center right")
    fig.tight_layout(rect=(0, 0, 0.8, 1))  # the legend's column, right of the panels
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def load_variant_metrics(metrics_dir: Path, tasks: Sequence[str], variants: Sequence[str]) -> dict[str, dict[str, Any]]:
    """{task: {variant: metrics}} from ``metrics_dir/train_verifier_<task>.json`` (their ``variants``).
    A missing file or variant raises FileNotFoundError / KeyError naming it and what to run."""
    results: dict[str, dict[str, Any]] = {}
    for task in tasks:
        path = Path(metrics_dir) / f"train_verifier_{task}.json"
        if not path.is_file():
            raise FileNotFoundError(f"missing {path} (run `dvc repro train_verifier@{task}`)")
        trained = json.loads(path.read_text())["variants"]
        missing = [v for v in variants if v not in trained]
        if missing:
            raise KeyError(f"{path} has no {', '.join(missing)} (trained: {', '.join(trained)})")
        results[task] = {v: trained[v] for v in variants}
    return results


def variant_summary(results: Mapping[str, Mapping[str, Mapping[str, Any]]], tasks: Sequence[str],
                    variants: Sequence[str]) -> dict[str, Any]:
    """Flat metrics: every variant's failure-history top-1, near-best top-1 and pairwise accuracy
    (``<task>.<variant>.failure_<metric>``), each non-HAVE variant's loss against HAVE, each task's
    ``top1_near_random`` (a property of the labels), and whether doors HAVE meets :data:`TARGET`."""
    def get(task, v, group, metric):
        x = results.get(task, {}).get(v, {}).get("test", {}).get(group, {}).get(metric)
        return None if x is None else float(x)

    summary: dict[str, Any] = {"target": TARGET}
    for task in tasks:
        for v in variants:
            for m in ("top1", "top1_near", "pairwise"):
                summary[f"{task}.{v}.failure_{m}"] = get(task, v, "failure", m)
                if v != "have":
                    a, b = get(task, v, "failure", m), get(task, "have", "failure", m)
                    summary[f"{task}.{v}.loss_vs_have_{m}"] = None if a is None or b is None else b - a
    for task in tasks:
        summary[f"{task}.failure_top1_near_random"] = get(task, variants[0], "failure", "top1_near_random")
    if "doors" in tasks and "have" in variants:
        t1, pw = get("doors", "have", "failure", "top1"), get("doors", "have", "failure", "pairwise")
        summary["doors_have_meets_target"] = bool(t1 is not None and pw is not None and t1 >= TARGET and pw >= TARGET)
    return summary
