"""What the evaluation writes besides its metrics: the per-episode CSV and the per-policy bar plot.

The CSV has one row per episode (:func:`episodes_csv`); :func:`policy_figure` draws the failure
rate (AVG_c) and the mean steps to open of each policy with their 95% bootstrap intervals, for
the evaluate stage's own figure and for the report's door figure.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

__all__ = ["CSV_COLUMNS", "episodes_csv", "parse_lifts", "policy_figure"]

# The columns the evaluation issue asks for, then the episode's identity and step outcomes.
CSV_COLUMNS = ("policy", "object", "category", "joint", "trial", "success", "steps", "steps_to_open",
               "final_opened_fraction", "normalized_distance", "generator_s", "verifier_s", "decision_s",
               "label", "group", "kind", "seed", "reasons")


def episodes_csv(records: Sequence[Mapping[str, Any]]) -> str:
    """CSV text of the episode records of :func:`have.eval.rollout.run_episodes` (steps_to_open
    empty when never opened; reasons as ``reason:count`` separated by spaces). Pick-up episodes add
    a ``lifts`` column: ``x:tilt:dropped`` per step (m, rad, 0/1), separated by spaces
    (:func:`parse_lifts` reads it back)."""
    lifts = any("lifts" in r for r in records)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CSV_COLUMNS + (("lifts",) if lifts else ()), extrasaction="ignore",
                       lineterminator="\n")
    w.writeheader()
    for r in records:
        row = dict(r)
        row["steps_to_open"] = "" if r["steps_to_open"] is None else r["steps_to_open"]
        row["reasons"] = " ".join(f"{k}:{v}" for k, v in r["reasons"].items())
        if lifts:
            row["lifts"] = " ".join(f"{x:.5f}:{t:.5f}:{int(d)}" for x, t, d in r.get("lifts", []))
        w.writerow(row)
    return buf.getvalue()


def parse_lifts(text: str) -> list[tuple[float, float, bool]]:
    """The ``lifts`` cell of :func:`episodes_csv` as (x, tilt, dropped) per step."""
    out = []
    for tok in text.split():
        x, t, d = tok.split(":")
        out.append((float(x), float(t), d == "1"))
    return out


def _value(m: Mapping[str, Any], key: str, mean: str, ci: str) -> tuple[float, tuple[float, float]]:
    """(mean, whisker lengths below / above) of metrics entry m[key]; NaN / 0 where missing."""
    d = m.get(key) if isinstance(m.get(key), Mapping) else {}
    try:
        v = float(d.get(mean))
    except (TypeError, ValueError):
        v = math.nan
    lo_hi = d.get(ci)
    if v != v or not isinstance(lo_hi, Sequence) or len(lo_hi) != 2 or None in lo_hi:
        return v, (0.0, 0.0)
    return v, (max(0.0, v - float(lo_hi[0])), max(0.0, float(lo_hi[1]) - v))


# the policy families (the tables' row groups, have.eval.policies.POLICIES), in table order
GROUP_ORDER = ("Baselines", "Ours", "Ours (Oracle)", "Ablations")


def group_colours(groups: Sequence[str]) -> dict[str, str]:
    """One colour per policy family, the same in every figure; ``groups`` in first-seen order."""
    order = list(dict.fromkeys([*GROUP_ORDER, *groups]))
    return {g: f"C{order.index(g) % 10}" for g in dict.fromkeys(groups)}


def policy_figure(rows: Sequence[tuple[str, str, Mapping[str, Any]]], path: str | Path, title: str,
                  legend: Mapping[str, str] | None = None) -> None:
    """Bar plot (PNG at ``path``): failure rate AVG_c (%) and mean steps to open per policy.

    rows: (label, colour, the policy's entry of ``metrics/eval_<task>.json``) in bar order;
    legend: {name: colour} shown above the panels (e.g. the table groups)."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    from have.io import atomic_path

    x = np.arange(len(rows))
    fig = Figure(figsize=(max(6.0, 0.55 * len(rows) + 2.5), 4.6))
    axes = fig.subplots(1, 2)
    panels = (("failure rate AVG$_c$ (lower is better)", "failure rate (%)", "failure_rate", "avg_c", "avg_c_ci", 100.0),
              ("mean steps to open (lower is better)", "steps", "steps_to_open", "mean", "ci", 1.0))
    for ax, (panel, ylabel, key, mean, ci, scale) in zip(axes, panels):
        vals = [_value(m, key, mean, ci) for _, _, m in rows]
        means = np.array([v for v, _ in vals])
        errs = np.array([e for _, e in vals]).reshape(-1, 2).T
        ax.bar(x, np.nan_to_num(means) * scale, color=[c for _, c, _ in rows], yerr=errs * scale, capsize=3, ecolor="k")
        for i in np.flatnonzero(np.isnan(means)):
            ax.text(x[i], 0, "n/a", ha="center", va="bottom", fontsize=7)
        ax.set_xticks(x, [label for label, _, _ in rows], rotation=60, ha="right", fontsize=8)
        ax.set_ylabel(ylabel, fontsize=9)
        ax.set_title(panel, fontsize=9)
    if legend:
        fig.legend([Patch(color=c) for c in legend.values()], list(legend), loc="upper center", ncol=len(legend),
                   fontsize=8)
    fig.suptitle(title, fontsize=9, y=0.93 if legend else 0.98)
    fig.tight_layout(rect=(0, 0, 1, 0.91 if legend else 0.95))
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
