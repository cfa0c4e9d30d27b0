"""Evaluation metrics on hand-made episode tables (values computed by hand in the comments)."""

import json

import numpy as np
import pytest

from have.eval.metrics import bootstrap_objects, policy_metrics, steps_to_open_value, summarize


def rec(obj, cat, success, steps, steps_to_open, final, decision_s=0.1, policy="p"):
    return {"policy": policy, "object": obj, "category": cat, "success": success, "steps": steps,
            "steps_to_open": steps_to_open, "final_opened_fraction": final,
            "normalized_distance": float(np.clip(final, 0, 1)), "generator_s": decision_s / 2,
            "verifier_s": decision_s / 4, "decision_s": decision_s}


# Objects a, b in category X; c in category Y. Budget 30 steps.
TABLE = [
    rec("a", "X", False, 30, None, 0.2, 0.1),   # fail, never opened -> steps to open 31
    rec("a", "X", True, 3, 3, 1.3, 0.4),        # success; final clipped to 1
    rec("b", "X", False, 30, None, -0.1, 0.2),  # fail, never opened -> 31; final clipped to 0
    rec("b", "X", False, 30, 10, 0.5, 0.3),     # fail, but opened past 5% at step 10
    rec("c", "Y", True, 2, 2, 0.95, 1.0),       # success
]


def test_avg_c_differs_from_avg_s_by_hand():
    m = policy_metrics(TABLE, steps=30, resamples=200, seed=0)
    fr = m["failure_rate"]
    assert fr["avg_s"] == pytest.approx(3 / 5)  # 3 failures in 5 episodes
    assert m["per_category"] == pytest.approx({"X": 3 / 4, "Y": 0.0})
    assert fr["avg_c"] == pytest.approx((3 / 4 + 0.0) / 2)  # 0.375 != 0.6
    assert m["episodes"] == 5 and m["objects"] == 3
    assert m["steps_to_open"]["mean"] == pytest.approx((31 + 3 + 31 + 10 + 2) / 5)
    assert m["normalized_distance"]["mean"] == pytest.approx((0.2 + 1.0 + 0.0 + 0.5 + 0.95) / 5)
    # per decision: each episode's mean weighted by its steps
    total = (0.1 * 30 + 0.4 * 3 + 0.2 * 30 + 0.3 * 30 + 1.0 * 2) / (30 + 3 + 30 + 30 + 2)
    assert m["decision_s"]["total"] == pytest.approx(total)
    assert m["decision_s"]["generator"] == pytest.approx(total / 2)
    assert m["decision_s"]["verifier"] == pytest.approx(total / 4)


def test_steps_to_open_counts_never_opened_as_budget_plus_one():
    assert steps_to_open_value({"steps_to_open": None}, 30) == 31
    assert steps_to_open_value({"steps_to_open": 4}, 30) == 4


def test_bootstrap_ci_contains_estimate_and_is_reproducible():
    m1 = policy_metrics(TABLE, steps=30, resamples=500, seed=3)
    m2 = policy_metrics(TABLE, steps=30, resamples=500, seed=3)
    assert m1 == m2
    fr = m1["failure_rate"]
    for key in ("avg_c", "avg_s"):
        lo, hi = fr[f"{key}_ci"]
        assert 0.0 <= lo <= fr[key] <= hi <= 1.0
        assert hi > lo  # objects differ: a real interval
    for key in ("steps_to_open", "normalized_distance"):
        lo, hi = m1[key]["ci"]
        assert lo <= m1[key]["mean"] <= hi
    # resampling is over objects: object b always fails, so a resample of only b gives 1.0 and
    # one of only c gives 0.0; with 3 objects such resamples are common enough to reach the extremes
    assert fr["avg_s_ci"][1] > 0.6 and fr["avg_s_ci"][0] < 0.6


def test_bootstrap_degenerate_for_identical_objects():
    table = [rec(o, c, s, 30 if not s else 5, None if not s else 5, 0.5)
             for o, c in (("a", "X"), ("b", "X"), ("c", "Y"), ("d", "Y")) for s in (True, False, False)]
    m = policy_metrics(table, steps=30, resamples=300, seed=0)
    fr = m["failure_rate"]
    assert fr["avg_s"] == pytest.approx(2 / 3) and fr["avg_c"] == pytest.approx(2 / 3)
    assert fr["avg_s_ci"] == pytest.approx([2 / 3, 2 / 3]) and fr["avg_c_ci"] == pytest.approx([2 / 3, 2 / 3])
    assert m["steps_to_open"]["ci"] == pytest.approx([m["steps_to_open"]["mean"]] * 2)


def test_bootstrap_draws_objects_with_replacement():
    w = bootstrap_objects(5, 400, seed=1)
    assert w.shape == (400, 5) and np.all(w.sum(axis=1) == 5)
    assert (w == 0).any() and (w >= 2).any()  # some objects left out, some drawn twice
    assert np.array_equal(w, bootstrap_objects(5, 400, seed=1))
    assert not np.array_equal(w, bootstrap_objects(5, 400, seed=2))


def test_summarize_schema_and_policy_order():
    table = TABLE + [dict(r, policy="q", success=True) for r in TABLE]
    out = summarize(table, task="fullset", steps=30, trials=1, samples=10, labels={"p": "Policy P"},
                    groups={"p": "Ours"}, resamples=100, seed=0, wall_time_s=1.5)
    json.dumps(out, allow_nan=False)  # strict JSON
    assert out["categories"] == ["X", "Y"] and out["policy_order"] == ["p", "q"]
    assert {k for k in out} >= {"task", "steps", "trials", "samples", "categories", "policies", "wall_time_s"}
    p, q = out["policies"]["p"], out["policies"]["q"]
    assert (p["label"], p["group"], q["label"], q["group"]) == ("Policy P", "Ours", "q", "")
    assert set(p) == {"label", "group", "episodes", "objects", "failure_rate", "per_category", "steps_to_open",
                      "normalized_distance", "decision_s"}
    assert q["failure_rate"]["avg_c"] == 0.0 and q["failure_rate"]["avg_c_ci"] == [0.0, 0.0]
    assert p["failure_rate"]["avg_c"] == pytest.approx(0.375)


def test_no_resamples_gives_point_intervals():
    m = policy_metrics(TABLE, steps=30, resamples=0)
    assert m["failure_rate"]["avg_c_ci"] == [m["failure_rate"]["avg_c"]] * 2


def test_inconsistent_category_is_an_error():
    with pytest.raises(ValueError, match="object 'a'"):
        policy_metrics([rec("a", "X", True, 1, 1, 1.0), rec("a", "Y", True, 1, 1, 1.0)], steps=30)


def test_paired_differences_share_the_object_resamples():
    # HAVE fails on a only; the baseline fails on a, b and c; one category, one trial per object
    have = [rec(o, "X", o != "a", 5, 2, 1.0, policy="have") for o in "abcd"]
    base = [rec(o, "X", o == "d", 30, None, 0.0, policy="base") for o in "abcd"]
    m = summarize(have + base, task="t", steps=30, trials=1, samples=10, resamples=500, seed=0)
    d = m["paired"]["policies"]["base"]
    assert m["paired"]["reference"] == "have" and "have" not in m["paired"]["policies"]
    assert d["avg_c"]["diff"] == pytest.approx(0.25 - 0.75) and d["avg_s"]["diff"] == pytest.approx(-0.5)
    assert d["steps_to_open"]["diff"] == pytest.approx(2 - 31)  # never opened: budget + 1
    lo, hi = d["avg_c"]["ci"]
    # per object the difference is -1 (b, c), 0 (a), +1 (d): every resample lies in [-1, 1], the
    # interval brackets the estimate, and a resample of only a and d can reach >= 0
    assert -1.0 <= lo <= -0.5 <= hi <= 1.0
    # identical policies: a zero difference with a zero-width interval
    same = summarize(have + [dict(r, policy="copy") for r in have], task="t", steps=30, trials=1, samples=10,
                     resamples=200, seed=0)["paired"]["policies"]["copy"]
    assert same["avg_s"] == {"diff": 0.0, "ci": [0.0, 0.0]}


def test_paired_differences_need_the_same_objects():
    have = [rec(o, "X", True, 2, 2, 1.0, policy="have") for o in "ab"]
    other = [rec(o, "X", False, 30, None, 0.0, policy="other") for o in "bc"]
    assert summarize(have + other, task="t", steps=30, trials=1, samples=10)["paired"]["policies"] == {}
    assert summarize(other, task="t", steps=30, trials=1, samples=10)["paired"] == {"reference": "have", "policies": {}}
