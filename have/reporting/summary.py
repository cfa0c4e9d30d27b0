"""The headline numbers of a run: the few dozen values `dvc exp show` puts side by side.

Every stage writes its full metrics file (per category, per split, definitions, timings); only
this summary is declared as DVC metrics, so an experiment table holds the numbers the paper's
claims rest on, under names that say what they are:

* ``<task>.<policy>.failure_rate``: AVG_c on the articulated tasks (mean over categories; the
  paper's Table 1 column), the share of failed episodes on doors and on the pick-up task's two
  sets (``uneven.unseen.*``, ``uneven.rods.*``);
* ``doors.<policy>.steps_to_open``;
* ``<task>.have_vs_<policy>.failure_diff`` with ``_lo`` / ``_hi``: HAVE minus the baseline, paired
  95 % bootstrap over objects, for the comparisons the claims name (Generator Only everywhere,
  Conditional Diffusion on doors and the pick-up task, whose reference is HAVE + Cond);
* ``fullset.have_vs_generator_only.failure_ratio``: the full-set claim (at most half);
* ``<task>.verifier.near_best_top1`` / ``.pairwise``: the HAVE verifier on test decisions whose
  history holds a failure; ``doors.have.valid_rate_<k>``: the failure-history valid rate;
* ``uneven.have_cond.inside_interval``: share of HAVE + Cond's lifts in the CoM interval;
* ``decision_s.n<N>.generator`` / ``.verifier``: seconds per decision at the largest N swept;
* ``hier.<task>.<policy>.success`` (mean over training seeds) and ``hier.<task>.verifier_gain``
  (TAX3D + Verifier minus TAX3D, paired over initial states; its interval is in the stage's file and
  the MimicGen table): the robosuite tasks, with the low level of ``hier.eval.headline_low_level``
  (the demo sub-goals' row is always the goal-reaching one's).

A missing input gives missing keys, never an error: the summary of a partial run is partial.
"""

from __future__ import annotations

from typing import Any, Mapping

__all__ = ["ARTICULATED_POLICIES", "DOOR_POLICIES", "UNEVEN_POLICIES", "headline"]

ARTICULATED_POLICIES = ("have", "generator_only", "cond_diffusion", "flowbot3d", "oracle_verifier")
DOOR_POLICIES = ("have", "generator_only", "cond_diffusion")
UNEVEN_POLICIES = ("have_cond", "generator_only", "cond_diffusion")


def lookup(d: Any, *path: str) -> Any:
    """``d[path[0]][path[1]]...``, or None where a level is missing or not a mapping."""
    for k in path:
        if not isinstance(d, Mapping) or k not in d:
            return None
        d = d[k]
    return d


def _paired(out: dict, prefix: str, ev: Mapping, rival: str, metric: str) -> None:
    p = lookup(ev, "paired", "policies", rival, metric)
    if p is None:
        return
    out[f"{prefix}_vs_{rival}.failure_diff"] = p["diff"]
    out[f"{prefix}_vs_{rival}.failure_diff_lo"], out[f"{prefix}_vs_{rival}.failure_diff_hi"] = p["ci"]


def headline(evals: Mapping[str, Mapping], analysis: Mapping | None = None, analysis_uneven: Mapping | None = None,
             verifiers: Mapping[str, Mapping] | None = None, hier: Mapping[str, Mapping] | None = None) -> dict[str, float]:
    """The flat headline dict (module doc). evals: task -> metrics/eval_<task>.json; analysis,
    analysis_uneven: their metrics files; verifiers: task -> metrics/train_verifier_<task>.json;
    hier: robosuite task -> metrics/hier_eval_<task>.json."""
    out: dict[str, Any] = {}
    for task in ("fullset", "heldout"):
        ev = evals.get(task) or {}
        for p in ARTICULATED_POLICIES:
            out[f"{task}.{p}.failure_rate"] = lookup(ev, "policies", p, "failure_rate", "avg_c")
        _paired(out, f"{task}.have", ev, "generator_only", "avg_c")
    have, gen = out.get("fullset.have.failure_rate"), out.get("fullset.generator_only.failure_rate")
    out["fullset.have_vs_generator_only.failure_ratio"] = have / gen if have is not None and gen else None

    doors = evals.get("doors") or {}
    for p in DOOR_POLICIES:
        out[f"doors.{p}.failure_rate"] = lookup(doors, "policies", p, "failure_rate", "avg_s")
        out[f"doors.{p}.steps_to_open"] = lookup(doors, "policies", p, "steps_to_open", "mean")
    for rival in ("generator_only", "cond_diffusion"):
        _paired(out, "doors.have", doors, rival, "avg_s")

    uneven = evals.get("uneven") or {}
    reference = lookup(uneven, "paired", "reference") or "have_cond"
    for split, ev in (("unseen", uneven), ("rods", lookup(uneven, "splits", "train") or {})):
        for p in UNEVEN_POLICIES:
            out[f"uneven.{split}.{p}.failure_rate"] = lookup(ev, "policies", p, "failure_rate", "avg_s")
        for rival in ("generator_only", "cond_diffusion"):
            _paired(out, f"uneven.{split}.{reference}", ev, rival, "avg_s")
    out["uneven.have_cond.inside_interval"] = lookup(analysis_uneven, "inside_interval", "have_cond", "inside_fraction")

    for task, m in (verifiers or {}).items():
        failure = lookup(m, "variants", "have", "test", "failure") or {}
        out[f"{task}.verifier.near_best_top1"] = failure.get("top1_near")
        out[f"{task}.verifier.pairwise"] = failure.get("pairwise")
    for k in ("1", "2", "3"):
        out[f"doors.have.valid_rate_{k}"] = lookup(analysis, "valid_rate", "rows", k)
    n = lookup(analysis, "n_sweep", "n")
    if n:
        for part in ("generator", "verifier"):
            times = lookup(analysis, "n_sweep", "decision_s", part)
            out[f"decision_s.n{n[-1]}.{part}"] = times[-1] if times else None
    for task, m in (hier or {}).items():  # the rows of the low level the stage names (hier.eval.headline_low_level)
        sfx = "_dp3" if m.get("headline_low_level") == "dp3" else ""
        for p in ("tax3d", "tax3d_verifier"):
            out[f"hier.{task}.{p}.success"] = lookup(m, "policies", p + sfx, "mean")
        out[f"hier.{task}.oracle_subgoals.success"] = lookup(m, "policies", "oracle_subgoals", "mean")
        out[f"hier.{task}.verifier_gain"] = lookup(m, "verifier_gain" + sfx, "paired_mean")
    return {k: float(v) for k, v in out.items() if v is not None}
