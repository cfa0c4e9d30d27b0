"""have.eval.proposal_ranking: a fixed decision set of generator proposals, scored by any verifier."""

from __future__ import annotations

import numpy as np

from have.eval.model_store import ModelStore
from have.eval.policies import PolicyConfig
from have.eval.proposal_ranking import collect_decisions, rank_decisions
from have.sim.articulated import ArticulatedEnv, EnvConfig
from have.sim.fixtures import write_cabinet


def test_collect_then_rank_on_the_same_decisions(tiny_models, tmp_path):
    cab = write_cabinet(tmp_path / "cab")
    store = ModelStore(tiny_models, task="fullset", device="cpu")
    cfg = PolicyConfig(samples=4, top_k=2)
    with ArticulatedEnv(EnvConfig(points=128, image_size=96)) as env:
        decisions = collect_decisions(env, [cab], store, cfg, steps=3, seed=0)
        again = collect_decisions(env, [cab], store, cfg, steps=3, seed=0)
    assert decisions and all(d.step >= 1 and len(d.progress) == 4 for d in decisions)
    # deterministic: the same decisions, proposals and simulated worth
    assert [d.step for d in decisions] == [d.step for d in again]
    assert all(np.array_equal(a.progress, b.progress) for a, b in zip(decisions, again))
    v = store.verifier("have")
    out = rank_decisions(decisions, v, store.verifier_inputs("have")["points"])
    assert out["decisions"] == len(decisions)
    best, rand = out["best"]["progress"], out["random"]["progress"]
    for k in ("verifier", "verifier_no_history", "oracle_verifier"):
        assert rand - 1e-9 <= best and out[k]["progress"] <= best + 1e-9  # no pick beats the best proposal
    assert 0.0 <= out["on_target"]["proposals"] <= 1.0
