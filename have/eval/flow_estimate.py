"""A non-learned observation-flow estimator from two consecutive point clouds alone.

The paper tracks points with a learned 3D tracker (DELTA) at test time; no such tracker with
weights can be installed here (docs/method.md, "Environment", deviation). The "HAVE + Estimated obs flow" rows use
this estimator instead, named :data:`ESTIMATOR_NAME` in the tables. It sees only the clouds
o_{i-1} (P, 3) and o_i (Q, 3): no link ids, no poses, no correspondences (the two clouds are
different renders with different point subsets).

Method ("NN-ICP": nearest-neighbour change detection + rigid trimmed ICP of the moved cluster):

1. Noise floor ``tau = floor_factor x`` the median nearest-neighbour spacing of o_i: two
   samplings of the same static surface are that close.
2. A point of o_{i-1} whose nearest neighbour in o_i is farther than ``tau`` has *left* its
   place (it moved, or it got occluded); a point of o_i farther than ``tau`` from o_{i-1} has
   *appeared* (the moved part at its new place, or newly revealed surface).
3. One rigid motion (R, t) maps the left points onto the appeared ones: trimmed ICP (Kabsch
   on the best ``trim`` fraction of nearest-neighbour pairs), started from the identity and
   from the centroid shift, keeping the start with the lower symmetric truncated residual
   (left -> appeared and back, each distance capped at tau): a planar part can slide along
   itself at a low trimmed residual, but then it no longer covers the appeared points. Objects here
   move one part per step, so one rigid cluster suffices.
   When (almost) no point left - a part lifted off a surface that is revealed right behind it,
   e.g. a closed laptop lid - the appeared points are registered back onto o_{i-1} instead and
   the motion inverted.
4. Flow = R p + t - p on every point of o_{i-1} that the motion carries onto the appeared
   points (within ``land_factor x tau``) and that either left or moves by more than tau (this
   catches moved points hidden from step 2 by a surface revealed right behind them, e.g. a
   drawer front pulled off the cabinet face); zero everywhere else (static points, and every
   point when fewer than ``min_points`` points appeared: nothing measurable moved).

Plain nearest-neighbour displacement ("NN-flow") fails on exactly the points that matter: a
door point's nearest neighbour after a 0.17 m pull is usually the static frame next to where it
was, not the door itself; the ICP step recovers the part's motion as a whole.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["ESTIMATOR_NAME", "FlowEstimateConfig", "estimate_flow", "rigid_fit"]

ESTIMATOR_NAME = "NN-ICP"


@dataclass(frozen=True)
class FlowEstimateConfig:
    """Settings of :func:`estimate_flow` (fixed defaults; not a params.yaml section)."""

    floor_factor: float = 2.5  # noise floor tau = this x the median nearest-neighbour spacing of o_i's distinct points
    min_spacing: float = 1e-3  # lower bound of that spacing (m): depth quantisation
    min_points: int = 6  # fewer left / appeared points than this: report no motion
    trim: float = 0.7  # fraction of the closest ICP pairs used by each Kabsch fit
    iterations: int = 30  # ICP iterations per start
    switch_ratio: float = 0.5  # the centroid-shift ICP start wins only below this x the identity start's cost
    land_factor: float = 2.0  # a left point gets the motion only if its moved position is within this x tau of o_i


def rigid_fit(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rotation R (3, 3) and translation t (3,) with R src_i + t ~ dst_i (Kabsch)."""
    cs, cd = src.mean(0), dst.mean(0)
    H = (src - cs).T @ (dst - cd)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return R, cd - R @ cs


def _icp(src: np.ndarray, tree: cKDTree, R: np.ndarray, t: np.ndarray, cfg: FlowEstimateConfig):
    keep = max(3, int(round(cfg.trim * len(src))))
    err = np.inf
    for _ in range(cfg.iterations):
        moved = src @ R.T + t
        d, j = tree.query(moved)
        order = np.argsort(d, kind="stable")[:keep]
        R_new, t_new = rigid_fit(src[order], tree.data[j[order]])
        new_err = float(np.mean(d[order] ** 2))
        R, t = R_new, t_new
        if abs(err - new_err) < 1e-10:
            break
        err = new_err
    d, _ = tree.query(src @ R.T + t)
    return R, t, d


def estimate_flow(points_before: np.ndarray, points_after: np.ndarray,
                  cfg: FlowEstimateConfig | None = None) -> np.ndarray:
    """Estimated observation flow (P, 3) float32 of the points of o_{i-1} (P, 3), given o_i (Q, 3)."""
    cfg = cfg or FlowEstimateConfig()
    a = np.asarray(points_before, np.float64).reshape(-1, 3)
    b = np.asarray(points_after, np.float64).reshape(-1, 3)
    flow = np.zeros_like(a)
    if len(a) < cfg.min_points or len(b) < cfg.min_points:
        return flow.astype(np.float32)
    tree_b, tree_a = cKDTree(b), cKDTree(a)
    ub = np.unique(b, axis=0)  # clouds of few visible pixels repeat points (sampled with replacement)
    if len(ub) < 2:
        return flow.astype(np.float32)
    spacing = cKDTree(ub).query(ub, k=2)[0][:, 1]
    tau = cfg.floor_factor * max(float(np.median(spacing)), cfg.min_spacing)
    left = tree_b.query(a)[0] > tau
    appeared = tree_a.query(b)[0] > tau
    if appeared.sum() < cfg.min_points:
        return flow.astype(np.float32)
    dst = b[appeared]
    tree_dst = cKDTree(dst)
    if left.sum() >= cfg.min_points:
        src = a[left]
        fits = [_icp(src, tree_dst, R0, t0, cfg)
                for R0, t0 in ((np.eye(3), np.zeros(3)), (np.eye(3), dst.mean(0) - src.mean(0)))]

        def cost(R, t, d):  # truncated both ways: a point off the other cloud costs tau^2
            back = cKDTree(src @ R.T + t).query(dst)[0]
            return float(np.mean(np.minimum(d, tau) ** 2) + np.mean(np.minimum(back, tau) ** 2))

        c = [cost(*f) for f in fits]
        # small motion first (classic ICP from the identity); the centroid start only when clearly
        # better (a long pull that leaves the identity start in a local minimum)
        R, t = fits[1 if c[1] < cfg.switch_ratio * c[0] else 0][:2]
    else:
        # nothing visibly left its place (a lid lifted off a surface that is now revealed right
        # below it): register the appeared points back onto o_{i-1} and invert that motion
        Ri, ti, _ = _icp(dst, tree_a, np.eye(3), np.zeros(3), cfg)
        R, t = Ri.T, -Ri.T @ ti
    # every point of o_{i-1} that the motion carries onto the appeared points moves with it: this
    # also catches moved points that a newly revealed surface hides from step 2 (e.g. a drawer
    # front pulled off the cabinet face right behind it)
    moved = a @ R.T + t
    lands = tree_dst.query(moved)[0] <= cfg.land_factor * tau
    lands &= left | (np.linalg.norm(moved - a, axis=1) > tau)  # a static point next to its own place is not moving
    flow[lands] = moved[lands] - a[lands]
    return flow.astype(np.float32)
