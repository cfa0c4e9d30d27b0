"""What the tilts seen so far say about the centre of mass, and the verifier's labels (docs/uneven.md).

Coordinates are along the object's long axis, object frame (m): a lift at x whose object tilted
with its +x end up (tilt > threshold) puts the CoM on the -x side of x, and the -x end up on the
+x side; a level lift puts it over the spatula; a drop says nothing about the side.
"""

from __future__ import annotations

from typing import Iterable

import numpy as np

__all__ = ["com_intervals", "inside", "history_target", "proposal_target"]


def com_intervals(length: float, lifts: Iterable[tuple[float, float, bool]], tilt_threshold: float = 0.01,
                  half_width: float = 0.0) -> np.ndarray:
    """The CoM interval the lifts allow after each attempt: (T, 2) rows (lo, hi).

    lifts: (x, tilt, dropped) per attempt in order; starts from the whole length [-L/2, L/2].
    half_width: half the spatula's length; a level lift (|tilt| <= threshold, not dropped) narrows
    the interval to [x - half_width, x + half_width] (0: leave it unchanged).
    """
    lo, hi = -length / 2, length / 2
    out = []
    for x, tilt, dropped in lifts:
        if not dropped:
            if tilt > tilt_threshold:
                hi = min(hi, x)
            elif tilt < -tilt_threshold:
                lo = max(lo, x)
            elif half_width > 0:
                lo, hi = max(lo, x - half_width), min(hi, x + half_width)
        out.append((lo, hi))
    return np.asarray(out, dtype=np.float64).reshape(-1, 2)


def inside(x: float | np.ndarray, interval: np.ndarray) -> np.ndarray:
    """Whether x lies in [lo, hi] (interval: (2,) or (..., 2) broadcast against x)."""
    interval = np.asarray(interval, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    return (x >= interval[..., 0]) & (x <= interval[..., 1])


def history_target(lift_x: np.ndarray | float, com_x: float, length: float, dropped: np.ndarray | bool) -> np.ndarray:
    """The history signal of a lift: its signed offset from the CoM in half-lengths,
    clip((x - c) / (L / 2), -1, 1) (> 0: the lift was on the +x side, so the +x end rose), and -1
    for a drop (paper App. B.2)."""
    off = np.clip((np.asarray(lift_x, dtype=np.float64) - com_x) / (length / 2), -1.0, 1.0)
    return np.where(np.asarray(dropped, dtype=bool), -1.0, off).astype(np.float32)


def proposal_target(lift_x: np.ndarray | float, com_x: float, length: float) -> np.ndarray:
    """The proposal score: 1 at the CoM, falling linearly with the distance from it to 0 a quarter
    length away and -1 at half a length or more, clip(1 - 4 |x - c| / L, -1, 1). Maximal at the
    CoM, so the verifier's argmax is the best lift; a level lift (within half the spatula, 3 cm by
    default) scores above 0.88 on a 1 m rod."""
    d = np.abs(np.asarray(lift_x, dtype=np.float64) - com_x)
    return np.clip(1.0 - 4.0 * d / length, -1.0, 1.0).astype(np.float32)
