"""One PNG per analysis (have.eval.analysis results), drawn on bare matplotlib Figures (Agg, no
pyplot state) and written atomically. Each function takes the analysis' JSON block; values that
are None (a policy missing from an evaluation file) are left out of the plot; a block's
``sources`` (evaluation file or the analysis' own episodes, objects, steps) labels its groups."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

from have.io import atomic_path

__all__ = ["FIGURES", "draw"]

_LABELS = {"have": "HAVE", "oracle_verifier": "Oracle verifier", "have_vanilla_transformer": "Vanilla transformer",
           "cond_diffusion": "Conditional diffusion", "flowbot3d": "FlowBot3D", "generator_only": "Generator only",
           "classifier_guidance": "Classifier guidance", "have_cond": "HAVE + cond. generator",
           "have_small": "Smaller", "have_big": "Bigger"}


def _label(name: str) -> str:
    return _LABELS.get(name, name)


def _save(fig: Figure, path: Path) -> None:
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)


def _line(ax, x: Sequence[float], y: Sequence[Any], label: str, ci: Sequence[Any] | None = None,
          scale: float = 1.0, **kw) -> None:
    """y (x ``scale``) against x; with ``ci`` ([lo, hi] per point) whiskers of the 95% interval."""
    ci = ci if ci is not None else [None] * len(y)
    pts = [(a, b * scale, c) for a, b, c in zip(x, y, ci) if b is not None]
    if not pts:
        return
    xs, ys = [p[0] for p in pts], [p[1] for p in pts]
    if all(p[2] is not None for p in pts):
        err = np.array([[y - scale * c[0] for _, y, c in pts], [scale * c[1] - y for _, y, c in pts]])
        ax.errorbar(xs, ys, yerr=np.clip(err, 0, None), marker="o", capsize=3, label=label, **kw)
    else:
        ax.plot(xs, ys, marker="o", label=label, **kw)


def _pct(v):
    return None if v is None else 100.0 * v


def _wilson(rate: float, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a proportion observed ``rate`` over ``n`` trials."""
    if n <= 0:
        return rate, rate
    centre = (rate + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(rate * (1 - rate) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


_WHISKERS = "whiskers: 95% bootstrap interval over objects"


def n_sweep(r: Mapping[str, Any], path: Path) -> None:
    fig = Figure(figsize=(9, 3.4))
    a, b = fig.subplots(1, 2)
    n = r["n"]
    timing = r.get("timing", {"n": n, **r["decision_s"]})  # the wider timing grid when present
    for k in ("generator", "verifier"):
        _line(a, timing["n"], [None if v is None else 1e3 * v for v in timing.get(k, [])], k)
    a.set(xlabel="N (proposals per decision)", ylabel="time per decision (ms, 1 thread)",
          title=f"Decision time (verifier: {timing.get('history', '?')}-step history)")
    a.legend()
    cis = r.get("failure_rate_ci", {})
    for name, ys in r["failure_rate"].items():
        _line(b, n, ys, _label(name), cis.get(name), scale=100.0)
    b.set(xlabel="N (proposals per decision)", ylabel="failure rate (%)", ylim=(-5, 105),
          title=f"Failure rate vs N ({r['task']})")
    b.legend(title=_WHISKERS if cis else None, title_fontsize=7)
    _save(fig, path)


def k_sweep(r: Mapping[str, Any], path: Path) -> None:
    fig = Figure(figsize=(4.8, 3.4))
    ax = fig.subplots()
    # K = 0 is "the whole history": the values as categories, the whole history last
    order = sorted(range(len(r["k"])), key=lambda i: (r["k"][i] == 0, r["k"][i]))
    pick = lambda xs: None if xs is None else [xs[i] for i in order]  # noqa: E731
    _line(ax, range(len(order)), pick(r["failure_rate"]), "HAVE", pick(r.get("failure_rate_ci")), scale=100.0)
    ax.set_xticks(range(len(order)), [str(r["k"][i]) if r["k"][i] else "all" for i in order])
    ax.set(xlabel="history steps given to the verifier (K)", ylabel="failure rate (%)", ylim=(-5, 105),
           title=f"History length ({r['task']})")
    if r.get("failure_rate_ci"):
        ax.legend(title=_WHISKERS, title_fontsize=7)
    _save(fig, path)


def noise(r: Mapping[str, Any], path: Path) -> None:
    fig = Figure(figsize=(4.8, 3.4))
    ax = fig.subplots()
    cis = r.get("failure_rate_ci", {})
    for name, ys in r["failure_rate"].items():
        _line(ax, r["sigma"], ys, _label(name), cis.get(name), scale=100.0)
    ax.set(xlabel="observation-flow noise std (m)", ylabel="failure rate (%)", ylim=(-5, 105),
           title=f"Noisy observation flow ({r['task']})")
    ax.legend(title=_WHISKERS if cis else None, title_fontsize=7)
    _save(fig, path)


def valid_rate(r: Mapping[str, Any], path: Path) -> None:
    fig = Figure(figsize=(8, 3.4))
    a, b = fig.subplots(1, 2)
    rows = list(r["rows"])
    heights = [_pct(r["rows"][k]) or 0.0 for k in rows]  # null rows (no door) draw as 0
    wilson = [_wilson(r["rows"][k] or 0.0, int(r["trials"][k] or 0)) for k in rows]
    a.bar(rows, heights, color="tab:green", yerr=np.clip([[h - 100 * lo for h, (lo, _) in zip(heights, wilson)],
                                                          [100 * hi - h for h, (_, hi) in zip(heights, wilson)]], 0, None),
          capsize=3, label="HAVE (whiskers: 95% Wilson interval)")
    for i, k in enumerate(rows):
        a.text(i, 100 * wilson[i][1] + 2, f"n={r['trials'][k]}", ha="center", fontsize=8)
    chance = [100.0 * (1 - int(k) / 4) for k in rows]  # uniform pick among 4 modes
    a.plot(range(len(rows)), chance, "k--", label="chance")
    a.set(xlabel="failed steps in history", ylabel="valid rate (%)", ylim=(0, 115), title="Failure-history valid rate")
    a.legend(loc="lower left", fontsize=8)
    if r.get("score_failed"):
        x = np.arange(len(rows))
        b.bar(x - 0.2, [r["score_failed"][k] or 0.0 for k in rows], 0.4, label="failed modes", color="tab:red")
        b.bar(x + 0.2, [r["score_other"][k] or 0.0 for k in rows], 0.4, label="other modes", color="tab:blue")
        b.set_xticks(x, rows)
        b.set(xlabel="failed steps in history", ylabel="mean normalised score", title="Verifier scores")
        b.legend()
    _save(fig, path)


def cfg_sweep(r: Mapping[str, Any], path: Path) -> None:
    fig = Figure(figsize=(4.8, 3.4))
    ax = fig.subplots()
    _line(ax, r["scale"], r["normalized_distance"], _label("cond_diffusion"), r.get("normalized_distance_ci"))
    for (name, v), ls in zip(r["reference"].items(), ("--", ":")):
        if v is not None:
            ax.axhline(v, ls=ls, color="k" if name == "have" else "gray", label=_label(name))
    ax.set(xlabel="classifier-free guidance scale", ylabel="normalized distance (higher better)",
           title=f"CFG scale ({r['task']})", ylim=(0, 1.05))
    ax.legend()
    _save(fig, path)


def _grouped(ax, groups: Sequence[str], series: Mapping[str, Sequence[Any]], ylabel: str,
             intervals: Mapping[str, Sequence[Any]] | None = None) -> None:
    """Bars of every series per group; ``intervals`` ([lo, hi] per bar, in the bars' units, or None)
    draws their 95% whiskers."""
    x = np.arange(len(groups))
    w = 0.8 / max(1, len(series))
    for i, (name, ys) in enumerate(series.items()):
        heights = [np.nan if v is None else v for v in ys]
        cis = (intervals or {}).get(name) or [None] * len(ys)
        err = np.array([[0.0, 0.0] if c is None or np.isnan(h) else [max(0.0, h - c[0]), max(0.0, c[1] - h)]
                        for h, c in zip(heights, cis)]).T
        ax.bar(x + (i - (len(series) - 1) / 2) * w, heights, w, label=_label(name),
               yerr=err if intervals else None, capsize=2 if intervals else 0)
    ax.set_xticks(x, groups)
    ax.set_ylabel(ylabel)
    # beside the axes: inside, it covers the bars of the last group
    ax.legend(fontsize=8, title=_WHISKERS.replace(": ", ":\n") if intervals else None, title_fontsize=7,
              loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def _pct_ci(ci: Sequence[float] | None, flip: bool = False) -> list[float] | None:
    """An interval of a rate in % (``flip``: of 1 - rate)."""
    if ci is None:
        return None
    lo, hi = 100.0 * ci[0], 100.0 * ci[1]
    return [100.0 - hi, 100.0 - lo] if flip else [lo, hi]


def _source(src: Mapping[str, Any] | None) -> str:
    """Tick-label suffix saying where a group's numbers came from (bars of one group share it)."""
    if not src or src.get("source") is None:
        return ""
    return f"\n{src['source']}:\n{src.get('objects', '?')} obj, {src.get('steps', '?')} steps"


def _by_task(r: Mapping[str, Any], path: Path, title: str, ylabel: str, success: bool = False) -> None:
    """Bars per task and policy of AVG_c (``success``: 1 - AVG_c), with the intervals of ``r["ci"]``."""
    sources, ci = r.get("sources", {}), r.get("ci")
    tasks = [t for t in r if t not in ("sources", "ci")]
    policies = list(dict.fromkeys(p for t in tasks for p in r[t]))
    fig = Figure(figsize=(8.5, 3.6))
    ax = fig.subplots()
    value = (lambda v: None if v is None else 100.0 * (1 - v)) if success else _pct
    _grouped(ax, [t + _source(sources.get(t)) for t in tasks],
             {p: [value(r[t].get(p)) for t in tasks] for p in policies}, ylabel,
             {p: [_pct_ci((ci.get(t) or {}).get(p), success) for t in tasks] for p in policies} if ci else None)
    ax.set_title(title)
    _save(fig, path)


def guidance(r: Mapping[str, Any], path: Path) -> None:
    # the paper plots success rate (up) for classifier guidance (App. E.5)
    _by_task(r, path, "Classifier guidance vs HAVE", "success rate (%)", success=True)


def generators(r: Mapping[str, Any], path: Path) -> None:
    _by_task(r, path, "HAVE with unconditional vs conditional generator", "failure rate AVG_c (%)")


def overfitting(r: Mapping[str, Any], path: Path) -> None:
    tasks = list(dict.fromkeys([*r["train"], *r["test"]]))
    fig = Figure(figsize=(7.0, 3.4))
    ax = fig.subplots()
    cis = {"train set": [_pct_ci(r.get("train_ci", {}).get(t)) for t in tasks],
           "test set": [_pct_ci(r.get("test_ci", {}).get(t)) for t in tasks]} if "train_ci" in r else None
    _grouped(ax, tasks, {"train set": [_pct(r["train"].get(t)) for t in tasks],
                         "test set": [_pct(r["test"].get(t)) for t in tasks]}, "failure rate AVG_c (%)", cis)
    ax.set_title("Overfitting: HAVE on train vs test objects")
    _save(fig, path)


def capacity(r: Mapping[str, Any], path: Path) -> None:
    order = ("have", "have_small", "have_big")  # the table's column order (the JSON is key-sorted)
    policies = sorted(dict.fromkeys([*r["train"], *r["test"]]), key=lambda p: (p not in order, order.index(p)
                                                                              if p in order else 0, p))
    fig = Figure(figsize=(12, 3.8))
    axes = fig.subplots(1, 2)
    for ax, metric in zip(axes, ("avg_s", "avg_c")):
        cis = ({p: [_pct_ci(((r.get(f"{s}_ci") or {}).get(p) or {}).get(metric)) for s in ("train", "test")]
                for p in policies} if "train_ci" in r else None)
        _grouped(ax, [f"{name}{_source(r.get('sources', {}).get(s))}"
                      for name, s in (("train categories", "train"), ("unseen categories", "test"))],
                 {p: [_pct((r[s].get(p) or {}).get(metric)) for s in ("train", "test")] for p in policies},
                 f"failure rate {metric.upper()} (%)", cis)
        ax.set_title(f"Capacity ({r['task']}): {metric}")
    _save(fig, path)


FIGURES = {"n_sweep": n_sweep, "k_sweep": k_sweep, "noise": noise, "valid_rate": valid_rate, "cfg_sweep": cfg_sweep,
           "guidance": guidance, "generators": generators, "overfitting": overfitting, "capacity": capacity}


def draw(results: Mapping[str, Any], folder: Path) -> list[Path]:
    """Draw every analysis present in `results` as <folder>/<analysis>.png; returns the paths."""
    out = []
    for name, fn in FIGURES.items():
        if name in results:
            path = Path(folder) / f"{name}.png"
            fn(results[name], path)
            out.append(path)
    return out
