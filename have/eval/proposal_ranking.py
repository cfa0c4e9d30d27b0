"""What a verifier picks among a generator's own proposals, on one fixed set of decisions.

The offline test metrics of ``train_verifier`` score a verifier on its training data's kind of
proposals (history actions, the GT action, curated failures, uniform part points); the closed loop
asks it to choose among the generator's. This module measures the second directly:

1. :func:`collect_decisions` runs Generator-Only episodes (the evaluation's seeds and camera) and,
   at every step after the first, draws N generator proposals and simulates each one from the
   saved state: its progress (change of the opened fraction) is the proposal's true worth.
2. :func:`rank_decisions` scores those same decisions with any verifier (given each decision's
   history) and with the Oracle Verifier's privileged score, and reports the mean progress of
   each one's pick against a random pick and the best proposal.

Every verifier scored on one collected set sees the same states and the same proposals, so their
numbers compare side by side (docs/design.md, "What the full-set verifier picks among generator
proposals")::

    have proposal-ranking collect --task fullset --steps 12 --out decisions.pkl
    have proposal-ranking rank --decisions decisions.pkl --models models --task fullset
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from have.eval.policies import PolicyConfig, build_policy
from have.eval.scoring import OracleScorer, VerifierScorer, combine_max_history, decision_seed
from have.eval.interface import Proposals, Step
from have.eval.rollout import episode_seed, run_episode
from have.executor import derive_seed
from have.sim.articulated import ArticulatedEnv
from have.sim.objects import ArticulatedObject

__all__ = ["Decision", "collect_decisions", "rank_decisions", "OPENS", "collect_for_task", "rank_for_task"]

OPENS = 0.05  # a pick "opens the part" when its progress exceeds this (opened fraction)


@dataclass
class Decision:
    """One collected decision: the state's observation and history, N proposals and their worth."""

    object: str  # object id
    step: int  # steps taken before this decision (>= 1)
    seed: int  # the decision seed (the verifier's cloud subsampling)
    obs: Any  # the Observation the decision is made on
    history: list[Step]  # the episode so far
    proposals: Proposals  # N generator proposals
    progress: np.ndarray  # (N,) simulated progress of each proposal from the saved state
    gt_flow: np.ndarray  # (P, 3) GT 3DAF of obs (the Oracle Verifier's score)


class _RecordingPolicy:
    """Generator Only, recording before each decision after the first the N proposals of its own
    generator, each simulated from the saved state (the policy then acts as usual)."""

    def __init__(self, policy, env: ArticulatedEnv, samples: int):
        self.policy, self.name, self.env, self.samples = policy, policy.name, env, samples
        self.object, self.decisions = "", []

    def reset(self, env, seed):
        self.policy.reset(env, seed)

    def act(self, obs, history):
        if history:
            ds = decision_seed(self.policy.seed, len(history))
            props = self.policy.generator.propose(np.asarray(obs.points, np.float32), self.samples, history,
                                                  derive_seed(ds, "ranking"))
            env, saved = self.env, self.env.save()
            try:
                progress = []
                for c in range(len(props.candidates)):
                    env.restore(saved)
                    progress.append(env.step(np.asarray(props.candidates[c]), np.asarray(props.candidate_dirs[c])).progress)
                env.restore(saved)
            finally:
                env.discard(saved)
            self.decisions.append(Decision(self.object, len(history), ds, obs, list(history), props,
                                           np.asarray(progress, np.float64), env.gt_flow(obs)))
        return self.policy.act(obs, history)


def collect_decisions(env: ArticulatedEnv, objects: Sequence[ArticulatedObject], models, cfg: PolicyConfig,
                      steps: int, seed: int) -> list[Decision]:
    """Generator-Only episodes of at most `steps` steps on every joint of `objects` (trial 0 of
    the evaluation seeds); at each step after the first, N = cfg.samples proposals of the same
    generator, each simulated from the saved state. `models`: a have.eval.model_store.ModelStore."""
    recorder = _RecordingPolicy(build_policy("generator_only", models, cfg), env, cfg.samples)
    for obj in objects:
        for j in obj.joints:
            recorder.object = obj.id
            run_episode(env, recorder, obj, j.name, steps, episode_seed(seed, obj.id, j.name, 0))
    return recorder.decisions


def rank_decisions(decisions: Sequence[Decision], verifier, points: int = 0, max_history: int = 0) -> dict:
    """The pick of `verifier` (a trained verifier model), of the same verifier without the
    history, of the Oracle Verifier, of a random choice and of the best proposal, on every
    decision. Returns mean progress and the share of picks that open the part (> OPENS) of each,
    the on-target share of the proposals and of the verifier's picks, and the mean per-decision
    correlation of the verifier's scores with progress."""
    scorer = VerifierScorer(verifier, points, max_history)
    picks = {k: [] for k in ("verifier", "verifier_no_history", "oracle_verifier", "random", "best")}
    on_all, on_pick, corr = [], [], []
    for d in decisions:
        scorer.reset(None, d.seed)
        s = np.asarray(scorer.score(d.obs, d.proposals, d.history, d.seed), np.float64)
        s0 = np.asarray(scorer.score(d.obs, d.proposals, [], d.seed), np.float64)
        o = OracleScorer.scores_from(d.obs.points, d.gt_flow, d.proposals)
        p = d.progress
        picks["verifier"].append(p[int(np.argmax(s))])
        picks["verifier_no_history"].append(p[int(np.argmax(s0))])
        picks["oracle_verifier"].append(p[int(np.argmax(o))])
        picks["random"].append(float(p.mean()))
        picks["best"].append(float(p.max()))
        pts = np.asarray(d.obs.points, np.float64)
        near = np.argmin(((np.asarray(d.proposals.points, np.float64)[:, None] - pts[None]) ** 2).sum(-1), axis=1)
        on = np.asarray(d.obs.part_mask, bool)[near]
        on_all.append(on.mean())
        on_pick.append(on[int(np.argmax(s))])
        if p.std() > 1e-9 and s.std() > 1e-9:
            corr.append(float(np.corrcoef(s, p)[0, 1]))
    out = {"decisions": len(decisions)}
    for k, v in picks.items():
        v = np.asarray(v, np.float64)
        out[k] = {"progress": float(v.mean()) if v.size else None,
                  "opens": None if k == "random" or not v.size else float((v > OPENS).mean())}
    out["on_target"] = {"proposals": float(np.mean(on_all)) if on_all else None,
                        "verifier_pick": float(np.mean(on_pick)) if on_pick else None}
    out["score_progress_correlation"] = float(np.mean(corr)) if corr else None
    return out


def collect_for_task(params: Any, task: str, steps: int, assets: str, models: str) -> list:
    """:func:`collect_decisions` on the evaluation's objects of ``task`` (params: have.config.Params)."""
    from have.eval.model_store import ModelStore
    from have.eval.rollout import select_objects
    from have.sim.index import load_index

    ev = params.evaluate
    objects = select_objects(load_index(assets).split(task, ev.split), ev.objects_per_category(task))
    cfg = PolicyConfig(samples=params.verifier.samples_for(task), top_k=params.env.top_k, params=ev.policy)
    with ArticulatedEnv(params.env) as env:
        return collect_decisions(env, objects, ModelStore(models, task=task), cfg, steps, ev.seed)


def rank_for_task(params: Any, decisions: Sequence, models: str, task: str, variant: str) -> dict:
    """:func:`rank_decisions` with ``variant``'s trained verifier of ``task``, at the cloud size and
    history length it was trained on (params: have.config.Params)."""
    from have.eval.model_store import ModelStore

    store = ModelStore(models, task=task)
    inputs = store.verifier_inputs(variant)
    return rank_decisions(decisions, store.verifier(variant), inputs["points"],
                          combine_max_history(params.evaluate.policy.max_history, inputs["max_history"]))
