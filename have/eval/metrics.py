"""Evaluation metrics of episode records (have.eval.rollout), with bootstrap intervals over objects.

Definitions (per policy; an *episode* is one (object, joint, trial) record):

* **failure rate**: 1 - success, where success = opened fraction >= env.success_threshold within
  the step budget. ``avg_s`` is the mean over episodes (the paper's AVG_s, "mean over samples");
  ``avg_c`` the mean over categories of each category's mean over its episodes (AVG_c), so every
  category weighs the same however many objects, joints and trials it has.
* **steps to open** (doors, paper Sec. 6.1): the first step whose opened fraction exceeds
  env.steps_to_open_threshold (0.05). An episode that never gets there counts as ``steps + 1``
  (the budget plus one), so a policy is not rewarded for failing to open; mean over episodes.
* **normalized distance**: the mean over episodes of clip(final opened fraction, 0, 1). This is
  what the paper plots as "Normalized Distance (↑)" (App. E.6, "the normalized distance to being
  fully open"; higher is better; the authors' code logs this quantity under that name). FlowBot3D's
  own "normalized distance" is the complement, 1 - this value, lower better; it is not reported.
* **95% intervals**: percentile bootstrap over OBJECTS: each resample draws the policy's objects
  with replacement (all episodes of a drawn object come along: its joints and trials) and
  recomputes the statistic; a category absent from a resample is left out of that resample's
  AVG_c. Seeded, so the intervals are reproducible; identical objects give a zero-width interval.
* **paired differences** (``paired``, against ``reference``, HAVE by default): for every other
  policy evaluated on the same objects, the reference's failure rate (AVG_c and AVG_s) and mean
  steps to open minus the other's, with a 95% interval from ONE bootstrap over objects applied to
  both policies (each resample draws the same objects for the two), so the interval reflects the
  difference's own noise, not the sum of two independent ones. An interval that excludes 0 says
  the two policies differ on these objects.
* **decision times**: mean wall time per decision of the generator (proposing), the verifier
  (scoring) and the whole decision, over all decisions of the policy's episodes.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from have.executor import seed_sequence

__all__ = ["DEFINITIONS", "bootstrap_objects", "policy_metrics", "paired_differences", "summarize",
           "steps_to_open_value"]

DEFINITIONS = {
    "failure_rate": "1 - success (opened fraction >= env.success_threshold within `steps`); avg_s = mean over "
                    "episodes, avg_c = mean over categories of the per-category mean; fractions 0..1",
    "steps_to_open": "first step with opened fraction > env.steps_to_open_threshold; an episode that never "
                     "gets there counts as steps + 1; mean over episodes",
    "normalized_distance": "mean over episodes of clip(final opened fraction, 0, 1): the paper's 'Normalized "
                           "Distance (higher is better)', App. E.6; FlowBot3D's distance is 1 - this",
    "ci": "95% percentile bootstrap over objects (objects resampled with replacement, all their episodes kept)",
    "decision_s": "mean wall time per decision (s): generator = proposing, verifier = scoring, total = policy.act",
    "paired": "reference policy minus each other policy on the same objects (failure rate avg_c / avg_s, steps to "
              "open), 95% interval from one bootstrap over objects shared by both; negative = the reference is better",
}


def steps_to_open_value(record: Mapping[str, Any], steps: int) -> int:
    """One episode's steps-to-open, ``steps + 1`` when it never opened past the threshold."""
    s = record["steps_to_open"]
    return int(steps) + 1 if s is None else int(s)


class _Table:
    """One policy's episodes as arrays, indexed by object and category."""

    def __init__(self, records: Sequence[Mapping[str, Any]], steps: int):
        self.objects = sorted({r["object"] for r in records})
        self.categories = sorted({r["category"] for r in records})
        oi = {o: i for i, o in enumerate(self.objects)}
        ci = {c: i for i, c in enumerate(self.categories)}
        self.obj = np.array([oi[r["object"]] for r in records], dtype=np.int64)  # (E,)
        self.cat = np.array([ci[r["category"]] for r in records], dtype=np.int64)  # (E,)
        obj_cat = {}
        for r in records:
            if obj_cat.setdefault(r["object"], r["category"]) != r["category"]:
                raise ValueError(f"object {r['object']!r} appears with categories {obj_cat[r['object']]!r} "
                                 f"and {r['category']!r}")
        # (O, C) membership: which category each object belongs to
        self.member = np.zeros((len(self.objects), len(self.categories)))
        self.member[[oi[o] for o in obj_cat], [ci[c] for c in obj_cat.values()]] = 1.0
        self.fail = np.array([0.0 if r["success"] else 1.0 for r in records])  # (E,)
        self.sto = np.array([steps_to_open_value(r, steps) for r in records], dtype=np.float64)  # (E,)
        self.dist = np.array([float(r["normalized_distance"]) for r in records])  # (E,)

    def per_object(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(sum of `values` per object (O,), episodes per object (O,))."""
        n = len(self.objects)
        return np.bincount(self.obj, values, n), np.bincount(self.obj, minlength=n).astype(np.float64)


def _avg_s(weights: np.ndarray, sums: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Episode mean under object weights (B, O) (how often each object was drawn): (B,)."""
    return (weights @ sums) / (weights @ counts)


def _avg_c(weights: np.ndarray, sums: np.ndarray, counts: np.ndarray, member: np.ndarray) -> np.ndarray:
    """Mean over present categories of the per-category episode mean, weights (B, O): (B,)."""
    num = (weights * sums) @ member  # (B, C)
    den = (weights * counts) @ member  # (B, C)
    present = den > 0
    rate = np.divide(num, den, out=np.zeros_like(num), where=present)
    return rate.sum(axis=1) / present.sum(axis=1)


def bootstrap_objects(n_objects: int, resamples: int, seed: int) -> np.ndarray:
    """Object draw counts (resamples, n_objects): row b says how often each object is in resample b."""
    rng = np.random.default_rng(seed_sequence(seed, "bootstrap", n_objects))
    draws = rng.integers(0, n_objects, size=(resamples, n_objects))
    return np.stack([np.bincount(d, minlength=n_objects) for d in draws]).astype(np.float64)


def _interval(samples: np.ndarray) -> list[float]:
    lo, hi = np.quantile(samples, [0.025, 0.975])
    return [float(lo), float(hi)]


def _weighted_time(records: Sequence[Mapping[str, Any]], key: str) -> float:
    """Mean per decision over all decisions (an episode's mean weighted by its steps)."""
    steps = np.array([r["steps"] for r in records], dtype=np.float64)
    vals = np.array([r[key] for r in records], dtype=np.float64)
    return float((vals * steps).sum() / steps.sum())


def policy_metrics(records: Sequence[Mapping[str, Any]], steps: int, resamples: int = 1000,
                   seed: int = 0) -> dict:
    """Metrics of one policy's episode records (the per-policy block of :func:`summarize`)."""
    if not records:
        raise ValueError("policy_metrics needs at least one episode record")
    t = _Table(records, steps)
    ones = np.ones((1, len(t.objects)))
    w = bootstrap_objects(len(t.objects), resamples, seed) if resamples > 0 else None
    f_sum, n = t.per_object(t.fail)
    s_sum, _ = t.per_object(t.sto)
    d_sum, _ = t.per_object(t.dist)

    def stat(fn, *a):
        point = float(fn(ones, *a)[0])
        return point, (_interval(fn(w, *a)) if w is not None else [point, point])

    avg_s, avg_s_ci = stat(_avg_s, f_sum, n)
    avg_c, avg_c_ci = stat(_avg_c, f_sum, n, t.member)
    sto, sto_ci = stat(_avg_s, s_sum, n)
    dist, dist_ci = stat(_avg_s, d_sum, n)
    per_cat = {c: float(t.fail[t.cat == i].mean()) for i, c in enumerate(t.categories)}
    return {
        "episodes": len(records),
        "objects": len(t.objects),
        "failure_rate": {"avg_c": avg_c, "avg_s": avg_s, "avg_c_ci": avg_c_ci, "avg_s_ci": avg_s_ci},
        "per_category": per_cat,
        "steps_to_open": {"mean": sto, "ci": sto_ci},
        "normalized_distance": {"mean": dist, "ci": dist_ci},
        "decision_s": {"generator": _weighted_time(records, "generator_s"),
                       "verifier": _weighted_time(records, "verifier_s"),
                       "total": _weighted_time(records, "decision_s")},
    }


def paired_differences(ref: Sequence[Mapping[str, Any]], other: Sequence[Mapping[str, Any]], steps: int,
                       resamples: int = 1000, seed: int = 0) -> dict | None:
    """``ref`` minus ``other`` (episode records of two policies): failure rate avg_c / avg_s and
    steps to open, each {"diff", "ci"}; the same object resamples for both. None when the two were
    not run on the same objects."""
    a, b = _Table(ref, steps), _Table(other, steps)
    if a.objects != b.objects or a.categories != b.categories:
        return None
    ones = np.ones((1, len(a.objects)))
    w = bootstrap_objects(len(a.objects), resamples, seed) if resamples > 0 else None
    out = {}
    for key, fn, field in (("avg_c", _avg_c, "fail"), ("avg_s", _avg_s, "fail"), ("steps_to_open", _avg_s, "sto")):
        (sa, na), (sb, nb) = a.per_object(getattr(a, field)), b.per_object(getattr(b, field))
        extra = (a.member,) if key == "avg_c" else ()  # same objects: the same category membership

        def diff(weights):
            return fn(weights, sa, na, *extra) - fn(weights, sb, nb, *extra)

        point = float(diff(ones)[0])
        out[key] = {"diff": point, "ci": _interval(diff(w)) if w is not None else [point, point]}
    return out


def summarize(
    records: Sequence[Mapping[str, Any]],
    *,
    task: str,
    steps: int,
    trials: int,
    samples: int,
    labels: Mapping[str, str] | None = None,
    groups: Mapping[str, str] | None = None,
    resamples: int = 1000,
    seed: int = 0,
    wall_time_s: float | None = None,
    reference: str = "have",
) -> dict:
    """``metrics/eval_<task>.json``: per policy (in order of first appearance in `records`) the
    metrics of :func:`policy_metrics` plus its table label and group (`labels` / `groups`, by
    policy name; default the name / ""). Extra keys beside the contract's: ``policy_order``
    (the policies in that order; JSON files are written key-sorted), ``definitions`` and ``paired``
    ({"reference": name, "policies": {other policy: :func:`paired_differences` of the reference minus
    it}}; no policies when the reference was not evaluated)."""
    by_policy: dict[str, list[Mapping[str, Any]]] = {}
    for r in records:
        by_policy.setdefault(r["policy"], []).append(r)
    labels, groups = labels or {}, groups or {}
    policies = {}
    for name, recs in by_policy.items():
        policies[name] = {"label": labels.get(name, name), "group": groups.get(name, ""),
                          **policy_metrics(recs, steps, resamples, seed)}
    paired = {}
    if reference in by_policy:
        for name, recs in by_policy.items():
            d = None if name == reference else paired_differences(by_policy[reference], recs, steps, resamples, seed)
            if d is not None:
                paired[name] = d
    return {
        "task": task,
        "steps": int(steps),
        "trials": int(trials),
        "samples": int(samples),
        "categories": sorted({r["category"] for r in records}),
        "policies": policies,
        "policy_order": list(by_policy),
        "definitions": DEFINITIONS,
        "paired": {"reference": reference, "policies": paired},
        "wall_time_s": None if wall_time_s is None else float(wall_time_s),
    }
