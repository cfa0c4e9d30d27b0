"""Quality metrics of a trained verifier, and the variant-loss summary table.

A *decision* is one proposal set (M real proposals with targets t_j in [-1, 1]) scored s_j by the
verifier, with the history the model saw. Per decision:

* **MSE**: mean over its proposals of (s_j - t_j)^2 (pooled over every proposal of a group).
* **pairwise accuracy**: over the pairs (i, j) whose targets differ by more than ``TIE``, the
  share ranked the right way, (s_i - s_j)(t_i - t_j) > 0; a tie in scores counts one half.
  Pooled over every pair of a group. Pairs with tied targets are skipped.
* **top-1 accuracy**: whether the argmax-score proposal is one of the best-labelled ones
  (t_argmax >= max_j t_j - TIE). ``top1`` counts only *informative* decisions (at least two
  distinct targets; when every proposal has the same target, e.g. all fail, any choice is right);
  ``top1_all`` counts every decision.
* **near-best top-1** (``top1_near``): the same over informative decisions, but the argmax only has
  to be within ``NEAR`` of the best target. Why: the GT action defines a target of 1 and
  everything at least as good is clipped to 1, so of two equivalent actions (the GT and the
  re-proposed last successful history action, which opens the part 1-2 % less or more in that
  step) one lands on 1 and the other on 0.97-0.99 by simulation detail; the strict ``top1``
  counts the second as a miss. ``top1_near_random`` is the strict ``top1`` that a scorer would
  get which ranks every near-best proposal first, in random order (per decision: the number of
  best-labelled proposals over the number of near-best ones): what finding the near-best set
  alone is worth on the strict measure.

Groups (of the history given to the model, i.e. after ``max_history`` truncation): ``all``;
by history length ``hist_0`` (0 steps), ``hist_1_5`` (1-5), ``hist_gt5`` (> 5); by failure
``failure`` / ``no_failure``: the history holds a failed attempt iff some step has target
<= -1 + TIE, i.e. score <= 0: the action did not open the part at all (the data's target is
clip(s, 0, 1) * 2 - 1 with s = progress / score_scale). An empty group has NaN metrics and
count 0.
"""

from __future__ import annotations

import math
from typing import Iterable, Mapping, Sequence

import numpy as np
import torch

__all__ = ["TIE", "NEAR", "GROUPS", "history_bucket", "history_has_failure", "decision_stats", "aggregate",
           "evaluate_verifier"]

TIE = 1e-6
NEAR = 0.05  # top1_near: target units, i.e. 2.5 % less progress than the GT action in that step
GROUPS = ("all", "hist_0", "hist_1_5", "hist_gt5", "failure", "no_failure")


def history_bucket(length: int) -> str:
    """``hist_0`` | ``hist_1_5`` | ``hist_gt5`` of a history of ``length`` steps."""
    if length <= 0:
        return "hist_0"
    return "hist_1_5" if length <= 5 else "hist_gt5"


def history_has_failure(hist_target: np.ndarray | torch.Tensor, hist_mask: np.ndarray | torch.Tensor) -> np.ndarray:
    """(B,) bool: some real step of the (B, K) history has target <= -1 + TIE."""
    t = np.asarray(hist_target, dtype=np.float64)
    m = np.asarray(hist_mask, dtype=bool)
    return ((t <= -1.0 + TIE) & m).any(axis=1) if t.size else np.zeros(t.shape[0], dtype=bool)


def decision_stats(scores: Sequence[float], targets: Sequence[float]) -> dict[str, float]:
    """Sums of one decision: sq_err, n_props, pairs_correct, pairs, top1 and top1_near (1/0, NaN
    if not informative), top1_near_random (a share, NaN if not informative), top1_all (1/0)."""
    s = np.asarray(scores, dtype=np.float64)
    t = np.asarray(targets, dtype=np.float64)
    if s.shape != t.shape or s.ndim != 1 or s.size == 0:
        raise ValueError(f"scores and targets must be equal non-empty 1-D arrays, got {s.shape}, {t.shape}")
    dt = t[:, None] - t[None, :]
    ds = s[:, None] - s[None, :]
    upper = np.triu(np.ones_like(dt, dtype=bool), k=1)
    valid = upper & (np.abs(dt) > TIE)
    agree = np.where(ds == 0, 0.5, (np.sign(ds) == np.sign(dt)).astype(np.float64))
    best = t.max()
    is_best, is_near = t >= best - TIE, t >= best - NEAR  # (M,) bool
    pick = int(np.argmax(s))
    hit = float(is_best[pick])
    informative = best - t.min() > TIE
    return {
        "sq_err": float(((s - t) ** 2).sum()),
        "n_props": float(s.size),
        "pairs_correct": float(agree[valid].sum()),
        "pairs": float(valid.sum()),
        "top1": hit if informative else math.nan,
        "top1_near": float(is_near[pick]) if informative else math.nan,
        "top1_near_random": float(is_best.sum() / is_near.sum()) if informative else math.nan,
        "top1_all": hit,
    }


def aggregate(stats: Sequence[Mapping[str, float]]) -> dict[str, float]:
    """Pooled metrics of a group of decisions: mse, pairwise, top1, top1_near, top1_near_random,
    top1_all and the counts decisions, informative, pairs (NaN metrics where the counts are 0)."""
    def ratio(a: float, b: float) -> float:
        return a / b if b > 0 else math.nan

    n_props = sum(x["n_props"] for x in stats)
    pairs = sum(x["pairs"] for x in stats)

    def informative_mean(key: str) -> float:  # NaN marks a decision that is not informative
        v = [x[key] for x in stats if x[key] == x[key]]
        return ratio(sum(v), len(v))

    return {
        "mse": ratio(sum(x["sq_err"] for x in stats), n_props),
        "pairwise": ratio(sum(x["pairs_correct"] for x in stats), pairs),
        "top1": informative_mean("top1"),
        "top1_near": informative_mean("top1_near"),
        "top1_near_random": informative_mean("top1_near_random"),
        "top1_all": ratio(sum(x["top1_all"] for x in stats), len(stats)),
        "decisions": len(stats),
        "informative": sum(1 for x in stats if x["top1"] == x["top1"]),
        "pairs": int(pairs),
    }


def group_metrics(records: Iterable[tuple[dict[str, float], int, bool]]) -> dict[str, dict[str, float]]:
    """records: (decision_stats, history length seen, failure in history) -> {group: aggregate}."""
    groups: dict[str, list] = {g: [] for g in GROUPS}
    for st, length, failure in records:
        groups["all"].append(st)
        groups[history_bucket(length)].append(st)
        groups["failure" if failure else "no_failure"].append(st)
    return {g: aggregate(v) for g, v in groups.items()}


@torch.no_grad()
def evaluate_verifier(model, dataset, batch_size: int = 8, device: str | torch.device = "cpu") -> dict[str, dict[str, float]]:
    """Score every decision of ``dataset`` (items as :class:`have.train.verifier_train.PreparedVerifierData`,
    full proposal sets) in eval mode and return :func:`group_metrics`."""
    from have.data.datasets import collate_verifier

    records = []
    model.eval()
    for i in range(0, len(dataset), batch_size):
        batch = collate_verifier([dataset[j] for j in range(i, min(len(dataset), i + batch_size))]).to(device)
        scores = model.score_batch(batch).float().cpu().numpy()
        targets = batch.prop_target.cpu().numpy()
        pm = batch.prop_mask.cpu().numpy().astype(bool)
        hm = batch.hist_mask.cpu().numpy().astype(bool)
        fail = history_has_failure(batch.hist_target.cpu().numpy(), hm)
        for b in range(scores.shape[0]):
            records.append((decision_stats(scores[b][pm[b]], targets[b][pm[b]]), int(hm[b].sum()), bool(fail[b])))
    return group_metrics(records)
