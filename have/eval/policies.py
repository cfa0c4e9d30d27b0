"""Every closed-loop policy of the evaluation (docs/method.md, "Evaluation"; paper Sec. 6, App. E), by name.

:func:`build_policy` turns a name of :data:`POLICY_NAMES` into a :class:`have.eval.interface.Policy`
with the pipeline's checkpoints (a :class:`have.eval.model_store.ModelStore`); :data:`POLICIES`, the one
registry, gives each name its table label, group, builder and verifier variant. The building blocks:

* **Proposal generators** (:mod:`have.eval.samplers`): the trained generator-type models behind
  :class:`have.eval.interface.ProposalGenerator` (N flows, each turned into one proposal).
* **Scorers**: :class:`VerifierScorer` (a trained verifier given the episode history) and
  :class:`OracleScorer` (the ground-truth 3DAF; Oracle Verifier).
* :class:`VerifiedPolicy`: step 0 (empty history) executes one generator sample, no verifier;
  every later step draws N = ``cfg.samples`` proposals and executes the top-k candidates of the
  highest-scored one (ties: the lowest index).
* :class:`GeneratorPolicy` (one sample per step: Generator Only, Conditional Diffusion,
  FlowBot3D), FlowBotHD (:mod:`have.eval.flowbothd`: switch-grasp policy, optional consistency
  check), :class:`OracleSamplerPolicy`, :class:`OraclePolicy`, :class:`RandomPolicy`.

Seeds: a decision's seed is ``derive_seed(episode_seed, "decision", step)`` (step = len(history));
everything random in that decision (the generator's point subset and diffusion noise, flow
noise, CC re-sampling rounds) derives from it, and the verifier's subset of each cloud from
(episode seed, cloud index); so an episode is a pure function of its seed whatever process
runs it.

A user's own generator keeps the HAVE verifier by implementing ``propose``::

    import numpy as np
    from have.eval.interface import Proposals
    from have.eval.policies import PolicyConfig, VerifiedPolicy
    from have.eval.model_store import ModelStore

    class RandomPulls:  # pulls at random points of the cloud, towards the camera (-x)
        def propose(self, points, n, history, seed):
            rng = np.random.default_rng(seed)
            idx = rng.choice(len(points), size=(n, 3))  # 3 contact candidates per proposal
            dirs = np.tile([-1.0, 0.0, 0.0], (n, 3, 1))
            return Proposals(points[idx[:, 0]], dirs[:, 0], points[idx], dirs, points)

    store = ModelStore("models", "fullset")
    trained = store.verifier_inputs("have")  # the cloud size / history length it was trained with
    policy = VerifiedPolicy("mine", RandomPulls(), store.verifier("have"), PolicyConfig(samples=10, top_k=3),
                            verifier_points=trained["points"], verifier_max_history=trained["max_history"])
    # then: policy.reset(env, seed); decision = policy.act(obs, history) (have.eval.rollout.run_episode)
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Literal, Sequence

import numpy as np
import torch

from have.eval.config import POLICY_NAMES, PolicyConfig, PolicyParams
from have.eval.flow_estimate import ESTIMATOR_NAME
from have.eval.flowbothd import FlowBotHDPolicy, contact_displacement, held_point  # noqa: F401 (re-exported)
from have.eval.guidance import ClassifierGuidancePolicy
from have.eval.interface import Decision, Policy, Proposals, ProposalGenerator, Step, no_action
from have.eval.model_store import ModelStore
from have.eval.samplers import CondSampler, DiffusionSampler, FlowBot3DSampler
from have.eval.scoring import (OracleScorer, Scorer, VerifierScorer, cloud_subsample,  # noqa: F401 (re-exported)
                               combine_max_history, decision_seed)
from have.executor import derive_seed

__all__ = [
    "PolicyParams", "PolicyConfig", "POLICY_NAMES", "POLICIES", "PolicySpec", "POLICY_LABELS", "POLICY_GROUPS",
    "VERIFIER_POLICIES",
    "build_policy", "decision_seed", "Scorer", "VerifierScorer", "OracleScorer", "DiffusionSampler",
    "CondSampler", "FlowBot3DSampler", "VerifiedPolicy", "OracleSamplerPolicy", "GeneratorPolicy",
    "FlowBotHDPolicy", "OraclePolicy", "RandomPolicy", "held_point", "contact_displacement",
    "cloud_subsample", "combine_max_history",
]


# -----------------------------------------------------------------------------
# the registry of policies


@dataclass(frozen=True)
class PolicySpec:
    """One entry of the policy registry: how a policy is shown and what it loads."""

    label: str  # its row in the tables
    group: str  # its block of rows ("Baselines", "Ours", ...)
    build: str  # the builder of :data:`_BUILDERS` that makes it
    verifier: str | None = None  # the verifier variant it loads (models/verifier/<task>/<variant>/model.pt)


# The registry, in table order: every list of policies (labels, groups, the verifier map) derives
# from it. POLICY_NAMES (have.eval.config: params.yaml is checked against it without torch) must
# list the same names in the same order; the import fails otherwise.
POLICIES: dict[str, PolicySpec] = {
    "flowbot3d": PolicySpec("FlowBot3D", "Baselines", "flowbot3d"),
    "flowbothd": PolicySpec("FlowBotHD (w/o CC)", "Baselines", "flowbothd"),
    "flowbothd_cc": PolicySpec("FlowBotHD (w/ CC)", "Baselines", "flowbothd"),
    "generator_only": PolicySpec("Generator Only", "Baselines", "generator_only"),
    "cond_diffusion": PolicySpec("Conditional Diffusion", "Baselines", "cond_diffusion"),
    "have": PolicySpec("HAVE (Ours) + GT obs flow", "Ours", "verified", "have"),
    "have_est_flow": PolicySpec(f"HAVE (Ours) + Estimated obs flow ({ESTIMATOR_NAME})", "Ours", "verified", "have"),
    "oracle_sampler": PolicySpec("Oracle Sampler", "Ours (Oracle)", "verified", "have"),
    "oracle_verifier": PolicySpec("Oracle Verifier", "Ours (Oracle)", "oracle_verifier"),
    "have_no_uncond_loss": PolicySpec("w/o Unconditional Score Loss", "Ablations", "verified", "no_uncond_loss"),
    "have_no_history_loss": PolicySpec("w/o History Score Loss", "Ablations", "verified", "no_history_loss"),
    "have_pcd_as_result": PolicySpec("Point Cloud as Result", "Ablations", "verified", "pcd_as_result"),
    "have_sparse_action": PolicySpec("Sparse Action", "Ablations", "verified", "sparse_action"),
    "have_vanilla_transformer": PolicySpec("Vanilla Transformer", "Ablations", "verified", "vanilla_transformer"),
    "have_small": PolicySpec("HAVE (smaller capacity)", "Analysis", "verified", "small"),
    "have_big": PolicySpec("HAVE (bigger capacity)", "Analysis", "verified", "big"),
    "classifier_guidance": PolicySpec("Classifier Guidance (verifier gradient)", "Analysis", "guidance", "have"),
    "have_cond": PolicySpec("HAVE + Conditional Generator", "Analysis", "verified", "have"),
    "oracle": PolicySpec("Oracle (GT action)", "Reference", "oracle"),
    "random": PolicySpec("Random", "Reference", "random"),
}
if tuple(POLICIES) != POLICY_NAMES:
    raise ImportError("have.eval.policies.POLICIES does not list have.eval.config.POLICY_NAMES in its order")

POLICY_LABELS: dict[str, str] = {n: s.label for n, s in POLICIES.items()}
POLICY_GROUPS: dict[str, str] = {n: s.group for n, s in POLICIES.items()}
VERIFIER_POLICIES: dict[str, str] = {n: s.verifier for n, s in POLICIES.items() if s.verifier}  # name -> variant


# -----------------------------------------------------------------------------
# policies


class VerifiedPolicy:
    """Generator proposes, verifier picks (see the module doc). ``verifier``: a trained verifier
    model (wrapped in :class:`VerifierScorer` with ``verifier_points`` / ``verifier_max_history``
    / ``flow_source`` / ``flow_noise``) or any :class:`Scorer`."""

    def __init__(self, name: str, generator: ProposalGenerator, verifier, cfg: PolicyConfig,
                 flow_source: Literal["gt", "estimated"] = "gt", verifier_points: int = 0,
                 verifier_max_history: int = 0):
        self.name, self.generator, self.cfg = name, generator, cfg
        if isinstance(verifier, torch.nn.Module):
            verifier = VerifierScorer(verifier, verifier_points,
                                      combine_max_history(cfg.params.max_history, verifier_max_history),
                                      flow_source, cfg.params.flow_noise)
        self.scorer = verifier
        self.env, self.seed = None, 0

    def reset(self, env: Any, seed: int) -> None:
        self.env, self.seed = env, int(seed)
        self.scorer.reset(env, seed)
        if hasattr(self.generator, "reset"):
            self.generator.reset(env, seed)

    def extra_proposals(self, obs: Any, proposals: Proposals) -> Proposals:
        """Hook: proposals added before scoring (the Oracle Sampler appends the GT action)."""
        return proposals

    def act(self, obs: Any, history: Sequence[Step]) -> Decision:
        if len(obs.points) == 0:
            return no_action()
        ds = decision_seed(self.seed, len(history))
        n = 1 if not history else self.cfg.samples
        t0 = time.perf_counter()
        props = self.generator.propose(np.asarray(obs.points, np.float32), n, history, derive_seed(ds, "generator"))
        gen_s = time.perf_counter() - t0
        if not history:
            return Decision(np.asarray(props.candidates[0]), np.asarray(props.candidate_dirs[0]), gen_s, 0.0,
                            {"scores": None, "chosen": 0})
        props = self.extra_proposals(obs, props)
        t1 = time.perf_counter()
        scores = np.asarray(self.scorer.score(obs, props, history, ds), np.float64)
        ver_s = time.perf_counter() - t1
        c = int(np.argmax(scores))
        return Decision(np.asarray(props.candidates[c]), np.asarray(props.candidate_dirs[c]), gen_s, ver_s,
                        {"scores": scores, "chosen": c})


class OracleSamplerPolicy(VerifiedPolicy):
    """HAVE with the GT action (``env.gt_candidates``, top-k) appended to the N proposals."""

    def extra_proposals(self, obs, proposals):
        pts, dirs = self.env.gt_candidates(obs, k=proposals.candidates.shape[1])
        if len(pts) == 0:
            return proposals
        k = proposals.candidates.shape[1]
        pad = np.arange(k).clip(max=len(pts) - 1)  # fewer GT candidates than k: repeat the last
        pts, dirs = np.asarray(pts, np.float32)[pad], np.asarray(dirs, np.float32)[pad]
        return Proposals(
            np.concatenate([proposals.points, pts[:1]]), np.concatenate([proposals.dirs, dirs[:1]]),
            np.concatenate([proposals.candidates, pts[None]]), np.concatenate([proposals.candidate_dirs, dirs[None]]),
            proposals.cloud,
        )


class GeneratorPolicy:
    """One generator sample per step, executed (Generator Only, Conditional Diffusion, FlowBot3D)."""

    def __init__(self, name: str, generator: ProposalGenerator, cfg: PolicyConfig):
        self.name, self.generator, self.cfg = name, generator, cfg
        self.seed = 0

    def reset(self, env, seed):
        self.seed = int(seed)

    def act(self, obs, history):
        if len(obs.points) == 0:
            return no_action()
        ds = decision_seed(self.seed, len(history))
        t0 = time.perf_counter()
        props = self.generator.propose(np.asarray(obs.points, np.float32), 1, history, derive_seed(ds, "generator"))
        return Decision(np.asarray(props.candidates[0]), np.asarray(props.candidate_dirs[0]),
                        time.perf_counter() - t0, 0.0, {"chosen": 0})


class OraclePolicy:
    """The ground-truth policy of have.sim.oracle (``env.gt_candidates``: top-k GT candidates,
    approach-probed); no candidate (a no-op step) when no part point is visible."""

    def __init__(self, name: str = "oracle", cfg: PolicyConfig | None = None):
        self.name, self.cfg, self.env = name, cfg or PolicyConfig(), None

    def reset(self, env, seed):
        self.env = env

    def act(self, obs, history):
        pts, dirs = self.env.gt_candidates(obs, k=self.cfg.top_k)
        if len(pts) == 0:
            return no_action({"no_visible_part": True})
        return Decision(np.asarray(pts, np.float32), np.asarray(dirs, np.float32))


class RandomPolicy:
    """have.sim.oracle.random_act as a Policy: a uniform visible point of the target part and a
    uniform random unit direction (privileged: it knows the part), seeded per decision."""

    def __init__(self, name: str = "random", cfg: PolicyConfig | None = None):
        self.name, self.cfg, self.seed = name, cfg or PolicyConfig(), 0

    def reset(self, env, seed):
        self.seed = int(seed)

    def act(self, obs, history):
        idx = np.flatnonzero(obs.part_mask)
        if idx.size == 0:
            return no_action({"no_visible_part": True})
        rng = np.random.default_rng(decision_seed(self.seed, len(history)))
        i = int(rng.choice(idx))
        d = rng.normal(size=3)
        return Decision(np.asarray(obs.points[i : i + 1], np.float32), (d / np.linalg.norm(d))[None].astype(np.float32))


# -----------------------------------------------------------------------------
# the registry


def _verified(name: str, models: ModelStore, cfg: PolicyConfig) -> Policy:
    """HAVE and its variants: a generator's N proposals, a trained verifier's pick."""
    p, variant = cfg.params, POLICIES[name].verifier
    inputs = models.verifier_inputs(variant)
    gen = (CondSampler(models.cond_generator(), cfg.top_k, models.device, None, p.cfg_scale, cfg.rule)
           if name == "have_cond" else DiffusionSampler(models.generator(), cfg.top_k, models.device, cfg.rule))
    cls = OracleSamplerPolicy if name == "oracle_sampler" else VerifiedPolicy
    return cls(name, gen, models.verifier(variant), cfg, flow_source="estimated" if name == "have_est_flow" else "gt",
               verifier_points=inputs["points"], verifier_max_history=inputs["max_history"])


def _guidance(name: str, models: ModelStore, cfg: PolicyConfig) -> Policy:
    inputs = models.verifier_inputs(POLICIES[name].verifier)
    return ClassifierGuidancePolicy(name, models.generator(), models.verifier(POLICIES[name].verifier), cfg,
                                    inputs["points"], inputs["max_history"])


def _flowbothd(name: str, models: ModelStore, cfg: PolicyConfig) -> Policy:
    p = cfg.params
    sampler = CondSampler(models.cond_generator(), cfg.top_k, models.device, p.hd_history_len, p.cfg_scale, cfg.rule)
    return FlowBotHDPolicy(name, sampler, cfg, cc=name == "flowbothd_cc")


# builder name -> (policy name, models, config) -> Policy
_BUILDERS = {
    "oracle": lambda name, models, cfg: OraclePolicy(name, cfg),
    "random": lambda name, models, cfg: RandomPolicy(name, cfg),
    "flowbot3d": lambda name, models, cfg: GeneratorPolicy(
        name, FlowBot3DSampler(models.flowbot3d(), cfg.top_k, models.device, cfg.rule), cfg),
    "generator_only": lambda name, models, cfg: GeneratorPolicy(
        name, DiffusionSampler(models.generator(), cfg.top_k, models.device, cfg.rule), cfg),
    "cond_diffusion": lambda name, models, cfg: GeneratorPolicy(
        name, CondSampler(models.cond_generator(), cfg.top_k, models.device, None, cfg.params.cfg_scale, cfg.rule), cfg),
    "flowbothd": _flowbothd,
    "oracle_verifier": lambda name, models, cfg: VerifiedPolicy(
        name, DiffusionSampler(models.generator(), cfg.top_k, models.device, cfg.rule), OracleScorer(), cfg),
    "verified": _verified,
    "guidance": _guidance,
}
if {s.build for s in POLICIES.values()} != set(_BUILDERS):
    raise ImportError("have.eval.policies: every POLICIES entry needs a builder of _BUILDERS, and every builder a policy")


def build_policy(name: str, models: ModelStore, cfg: PolicyConfig) -> Policy:
    """The policy called ``name`` (one of :data:`POLICY_NAMES`) with the checkpoints of ``models``."""
    if name not in POLICIES:
        raise ValueError(f"unknown policy {name!r}; valid names: {', '.join(POLICY_NAMES)}")
    return _BUILDERS[POLICIES[name].build](name, models, cfg)
