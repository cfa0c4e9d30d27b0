"""Did the policies use what the tilts told them? (paper Fig. 4 and App. E.1, "Failure History (Uneven Objects)")

For each step t > 1 of a rod-set episode, the CoM interval the earlier lifts allow
(:func:`have.uneven.interval.com_intervals`) is what a policy knew when it chose lift t; a choice
inside it is consistent with the history. :func:`interval_summary` counts those choices per policy
(with a 95% Wilson interval), :func:`draw_episodes` draws one episode per policy side by side:
bars for the interval before each attempt, dots for the chosen lift points, a line at the true CoM.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from have.uneven.interval import com_intervals, inside

__all__ = ["intervals_before", "interval_summary", "draw_episodes", "wilson"]


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a proportion k / n ((nan, nan) for n = 0)."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def intervals_before(length: float, lifts: Sequence[tuple[float, float, bool]], tilt_threshold: float) -> np.ndarray:
    """(T, 2): the CoM interval known before each of the T lifts (the whole length before the first)."""
    after = com_intervals(length, lifts, tilt_threshold)
    return np.vstack([[[-length / 2, length / 2]], after[:-1]]) if len(lifts) else np.zeros((0, 2))


def interval_summary(episodes: Sequence[Mapping], objects: Mapping[str, Mapping], tilt_threshold: float) -> dict:
    """Per policy over `episodes` (dicts with ``policy``, ``object``, ``lifts``: [(x, tilt, dropped)]):
    the share of choices after the first step that lie in the interval the earlier lifts allow.
    `objects`: id -> meta ({"length", "com"}). JSON-ready."""
    counts: dict[str, list[int]] = {}
    for ep in episodes:
        meta = objects[ep["object"]]
        lifts = ep["lifts"]
        known = intervals_before(meta["length"], lifts, tilt_threshold)
        hits = [bool(inside(x, known[t])) for t, (x, _, _) in enumerate(lifts) if t > 0]
        c = counts.setdefault(ep["policy"], [0, 0, 0])
        c[0] += sum(hits)
        c[1] += len(hits)
        c[2] += 1
    out = {}
    for policy, (k, n, eps) in counts.items():
        lo, hi = wilson(k, n)
        out[policy] = {"inside_fraction": k / n if n else None, "ci95": [lo, hi] if n else None, "choices": n,
                       "episodes": eps}
    return out


def draw_episodes(panels: Sequence[tuple[str, Mapping, Sequence[tuple[float, float, bool]]]], path: Path,
                  tilt_threshold: float, half_width: float) -> Path:
    """One panel per (title, object meta, lifts): the interval before each attempt (bars), the lift
    points (dots: green level, red tilted, black dropped) and the true CoM (dashed line). PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from have.io import atomic_path

    fig, axes = plt.subplots(1, len(panels), figsize=(3.6 * len(panels), 3.4), sharey=True, squeeze=False)
    for ax, (title, meta, lifts) in zip(axes[0], panels):
        half = meta["length"] / 2
        known = intervals_before(meta["length"], lifts, tilt_threshold)
        steps = np.arange(1, len(lifts) + 1)
        for t, (lo, hi) in zip(steps, known):
            ax.bar(t, hi - lo, bottom=lo, width=0.5, color="tab:blue", alpha=0.25)
        for t, (x, tilt, dropped) in zip(steps, lifts):
            colour = "black" if dropped else ("tab:green" if abs(tilt) <= tilt_threshold else "tab:red")
            ax.plot(t, x, "o", color=colour, ms=7)
        com = meta["com"][0]
        ax.axhline(com, color="k", ls="--", lw=1)
        ax.axhspan(com - half_width, com + half_width, color="tab:green", alpha=0.12)
        ax.set_xlim(0.4, max(len(lifts), 1) + 0.6)
        ax.set_ylim(-half, half)
        ax.set_xticks(steps)
        ax.set_xlabel("attempt")
        ax.set_title(title, fontsize=9)
    axes[0][0].set_ylabel("position along the rod (m)")
    fig.suptitle("CoM interval allowed by earlier tilts (bars), lift points (dots), true CoM (dashed)", fontsize=9)
    fig.tight_layout()
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)
    return path
