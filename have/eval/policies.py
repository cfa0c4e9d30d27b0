"""Every closed-loop policy of the evaluation (docs/method.md, "Evaluation"; paper Sec. 6, App. E), by name.

:func:`build_policy` turns a name of :data:`POLICY_NAMES` into a :class:`have.eval.interface.Policy`
with the pipeline's checkpoints (a :class:`have.eval.model_store.ModelStore`); :data:`POLICIES`, the one
registry, gives each name its table label, group, builder and verifier variant. The building blocks:

* **Proposal generators** (:class:`have.eval.interface.ProposalGenerator`): :class:`DiffusionSampler`
  (the unconditional FlowGenerator: N flows in one batched ``sample`` call), :class:`CondSampler`
  (the history-conditioned CondFlowGenerator) and :class:`FlowBot3DSampler` (one deterministic
  regression). Each subsamples the observation to its model's ``cfg.points`` with a torch
  generator seeded by the decision seed (the rule of have.train.generator_eval.model_policy), and
  turns each sampled 3DAF into one proposal with :func:`have.models.flow_action.flow_to_actions`:
  its top-1 point / direction is what a verifier scores, its top-k points are the contact
  candidates the env tries in order.
* **Scorers**: :class:`VerifierScorer` (a trained verifier given the episode history) and
  :class:`OracleScorer` (the ground-truth 3DAF; Oracle Verifier).
* :class:`VerifiedPolicy`: step 0 (empty history) executes one generator sample, no verifier;
  every later step draws N = ``cfg.samples`` proposals and executes the top-k candidates of the
  highest-scored one (ties: the lowest index).
* :class:`GeneratorPolicy` (one sample per step: Generator Only, Conditional Diffusion,
  FlowBot3D), :class:`FlowBotHDPolicy` (switch-grasp policy, optional consistency check),
  :class:`OracleSamplerPolicy`, :class:`OraclePolicy`, :class:`RandomPolicy`.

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
from dataclasses import dataclass, field
from typing import Any, Literal, Sequence

import numpy as np
import torch

from have.eval.config import POLICY_NAMES, PolicyParams
from have.eval.flow_estimate import ESTIMATOR_NAME
from have.eval.guidance import ClassifierGuidancePolicy
from have.eval.model_store import ModelStore
from have.eval.interface import Decision, Policy, Proposals, ProposalGenerator, Step
from have.eval.scoring import (OracleScorer, Scorer, VerifierScorer, _as_np, cloud_subsample,  # noqa: F401 (re-exported)
                               combine_max_history, decision_seed, history_fields)
from have.executor import derive_seed
from have.models.flow_action import flow_to_actions
from have.models.generator import subsample_clouds

__all__ = [
    "PolicyParams", "PolicyConfig", "POLICY_NAMES", "POLICIES", "PolicySpec", "POLICY_LABELS", "POLICY_GROUPS",
    "VERIFIER_POLICIES",
    "build_policy", "decision_seed", "Scorer", "VerifierScorer", "OracleScorer", "DiffusionSampler",
    "CondSampler", "FlowBot3DSampler", "VerifiedPolicy", "OracleSamplerPolicy", "GeneratorPolicy",
    "FlowBotHDPolicy", "OraclePolicy", "RandomPolicy", "held_point", "contact_displacement",
    "cloud_subsample", "combine_max_history",
]


# -----------------------------------------------------------------------------
# configuration


@dataclass(frozen=True)
class PolicyConfig:
    """What a policy is built with."""

    samples: int = 10  # N proposals per decision after step 0 (params verifier.samples)
    top_k: int = 5  # contact candidates per action (params env.top_k)
    params: PolicyParams = field(default_factory=PolicyParams)  # the evaluate.policy settings
    largest_flow: bool = True  # an action is a flow's largest point (3DAF); False: its smallest (pick-up flow)
    action_dir: tuple[float, float, float] | None = None  # every action's direction (pick-up: up); None: the flow's

    @classmethod
    def for_env(cls, samples: int, env_cfg, params: PolicyParams) -> "PolicyConfig":
        """The config of policies acting in `env_cfg`'s environment (its top_k and action rule)."""
        return cls(samples=samples, top_k=env_cfg.top_k, params=params, largest_flow=env_cfg.largest_flow,
                   action_dir=env_cfg.action_dir)

    @property
    def rule(self) -> dict:
        """The action rule as flow_to_actions' keyword arguments."""
        return {"largest": self.largest_flow, "direction": self.action_dir}

    def __post_init__(self) -> None:
        if self.samples < 1 or self.top_k < 1:
            raise ValueError(f"samples and top_k must be >= 1, got {self.samples}, {self.top_k}")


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
# proposal generators


class _FlowSampler:
    """Base of the model adapters: ``sample_flows`` -> (cloud (P', 3), flows (n, P', 3)) tensors;
    ``propose`` -> :class:`Proposals` of those flows."""

    def __init__(self, model, top_k: int, device: torch.device | str | None = None, rule: dict | None = None):
        self.model = model
        self.top_k = int(top_k)
        self.rule = rule or {}  # flow_to_actions keywords (PolicyConfig.rule)
        self.device = torch.device(device) if device is not None else next(model.parameters()).device

    def _cloud(self, points: np.ndarray, seed: int) -> tuple[torch.Tensor, torch.Generator]:
        gen = torch.Generator(device=self.device).manual_seed(int(seed))
        pts = torch.as_tensor(np.asarray(points), dtype=torch.float32, device=self.device)[None]
        (pts,) = subsample_clouds(self.model.cfg.points, pts, generator=gen)
        return pts, gen

    def sample_flows(self, points: np.ndarray, n: int, history: Sequence[Step],
                     seed: int) -> tuple[torch.Tensor, torch.Tensor]:
        raise NotImplementedError

    def proposals_of(self, cloud: torch.Tensor, flows: torch.Tensor) -> Proposals:
        """One proposal per flow: cloud (P', 3), flows (n, P', 3)."""
        cand, cdir = flow_to_actions(cloud, flows, k=self.top_k, **self.rule)  # (n, k, 3)
        cand, cdir = _as_np(cand), _as_np(cdir)
        return Proposals(cand[:, 0].copy(), cdir[:, 0].copy(), cand, cdir, _as_np(cloud))

    @torch.no_grad()
    def propose(self, points: np.ndarray, n: int, history: Sequence[Step], seed: int) -> Proposals:
        cloud, flows = self.sample_flows(points, n, history, seed)
        return self.proposals_of(cloud, flows)


class DiffusionSampler(_FlowSampler):
    """The unconditional FlowGenerator: n flows in one batched ``sample`` call (history unused)."""

    @torch.no_grad()
    def sample_flows(self, points, n, history, seed):
        pts, gen = self._cloud(points, seed)
        return pts[0], self.model.sample(pts, int(n), generator=gen)[0]


class FlowBot3DSampler(_FlowSampler):
    """FlowBot3D: one deterministic prediction, repeated n times (history unused)."""

    @torch.no_grad()
    def sample_flows(self, points, n, history, seed):
        pts, _ = self._cloud(points, seed)
        return pts[0], self.model.sample(pts, int(n))[0]


class CondSampler(_FlowSampler):
    """The history-conditioned CondFlowGenerator given the last ``history_len`` steps (None: the
    checkpoint's ``history_len``; 0: all), guidance scale ``cfg_scale`` (None: the checkpoint's).
    An empty history samples the unconditional (null-token) branch."""

    def __init__(self, model, top_k: int, device=None, history_len: int | None = None,
                 cfg_scale: float | None = None, rule: dict | None = None):
        super().__init__(model, top_k, device, rule)
        self.history_len = model.cfg.history_len if history_len is None else int(history_len)
        self.cfg_scale = cfg_scale

    def kept(self, history: Sequence[Step]) -> list[Step]:
        h = list(history)
        return h[-self.history_len:] if self.history_len > 0 else h

    @torch.no_grad()
    def sample_flows(self, points, n, history, seed):
        pts, gen = self._cloud(points, seed)
        hist = history_fields(self.kept(history), self.device)
        flows = self.model.sample(pts, int(n), generator=gen, history=hist, guidance_scale=self.cfg_scale)
        return pts[0], flows[0]


# -----------------------------------------------------------------------------
# policies


def _no_action(info: dict | None = None) -> Decision:
    """A decision with no candidate: the rollout engine counts a no-op step (reason
    ``no_visible_part``) and adds nothing to the history. Returned by the privileged policies when
    no point of the target part is visible, and by every policy on an empty cloud."""
    return Decision(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32), info={"no_action": True, **(info or {})})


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
            return _no_action()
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
            return _no_action()
        ds = decision_seed(self.seed, len(history))
        t0 = time.perf_counter()
        props = self.generator.propose(np.asarray(obs.points, np.float32), 1, history, derive_seed(ds, "generator"))
        return Decision(np.asarray(props.candidates[0]), np.asarray(props.candidate_dirs[0]),
                        time.perf_counter() - t0, 0.0, {"chosen": 0})


def _after_poses(history: Sequence[Step], i: int, obs: Any) -> np.ndarray:
    """Link poses after step i: the next step's poses before, or the current observation's."""
    return history[i + 1].link_poses_before if i + 1 < len(history) else np.asarray(obs.link_poses)


def held_point(history: Sequence[Step], obs: Any) -> np.ndarray | None:
    """Where the gripper holds the object now: the last step's contact point moved with its
    link from that step's poses to ``obs.link_poses``; None when the last step made no contact."""
    from have.sim.flow import transform_action

    if not history or history[-1].contact_point is None or history[-1].contact_link is None:
        return None
    s = history[-1]
    p, _ = transform_action(s.contact_point, np.zeros(3), int(s.contact_link), s.link_poses_before,
                            np.asarray(obs.link_poses))
    return p.astype(np.float32)


def contact_displacement(history: Sequence[Step], i: int, obs: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """(displacement (3,) of step i's contact point during that step, the same vector rotated with
    the contact link to the current state (3,)); None without contact. The displacement is the
    GT observation flow at the contact point (the link's pose change applied to it)."""
    from have.sim.flow import transform_action

    s = history[i]
    if s.contact_point is None or s.contact_link is None:
        return None
    link = int(s.contact_link)
    after = _after_poses(history, i, obs)
    moved, _ = transform_action(s.contact_point, np.zeros(3), link, s.link_poses_before, after)
    disp = moved - np.asarray(s.contact_point, np.float64)
    # in the link frame, then to now: rotate with the link from after-step-i to the current poses
    _, now = transform_action(np.zeros(3), disp, link, after, np.asarray(obs.link_poses))
    return disp, now


class FlowBotHDPolicy:
    """FlowBotHD (docs/method.md, "Generator"): the conditional generator given the last ``hd_history_len`` steps,
    the switch-grasp policy, and optionally the consistency check (CC).

    Switch-grasp: with a held point h (:func:`held_point`), a sampled flow F keeps the grasp -
    candidates [h, then F's top-(k-1)], direction at h = F at the cloud point nearest h - unless
    ``max ||F|| - ||F(nearest h)|| > switch_threshold``, the last pull hit a joint limit, or F is
    zero at h; then (and without a held point) it acts on F's top-k.

    CC: the reference is the last successful pull's contact displacement (moved >
    ``cc_min_move``; :func:`contact_displacement`, rotated with its link to now). Each round
    draws N = ``cfg.samples`` flows; the first whose executed direction has cosine >
    ``cc_cosine`` to the reference is taken; after the first round and ``cc_max_resamples``
    re-sampling rounds without one, the first flow of the first round is executed unfiltered.
    With CC the diffuser's history holds only the successful pulls (contact moved >
    ``cc_min_move``). Without CC: one flow per step, the whole history.
    """

    def __init__(self, name: str, sampler: CondSampler, cfg: PolicyConfig, cc: bool):
        self.name, self.sampler, self.cfg, self.cc = name, sampler, cfg, bool(cc)
        self.seed = 0

    def reset(self, env, seed):
        self.seed = int(seed)

    def _moved(self, history, obs) -> list[int]:
        out = []
        for i in range(len(history)):
            d = contact_displacement(history, i, obs)
            if d is not None and float(np.linalg.norm(d[0])) > self.cfg.params.cc_min_move:
                out.append(i)
        return out

    def grasp_action(self, cloud: np.ndarray, flow: np.ndarray, held: np.ndarray | None,
                     hit_limit: bool) -> tuple[np.ndarray, np.ndarray, bool]:
        """(candidates (k, 3), dirs (k, 3), kept) of one flow (P', 3) on cloud (P', 3): see the class doc."""
        k = self.cfg.top_k
        c, d = flow_to_actions(torch.as_tensor(cloud), torch.as_tensor(flow), k=k, **self.cfg.rule)
        c, d = c.numpy().astype(np.float32), d.numpy().astype(np.float32)
        if held is None or hit_limit:
            return c, d, False
        mags = np.linalg.norm(flow, axis=1)
        j = int(np.argmin(((cloud - held) ** 2).sum(1)))
        if mags[j] <= 1e-9 or float(mags.max() - mags[j]) > self.cfg.params.switch_threshold:
            return c, d, False
        hd = (flow[j] / mags[j]).astype(np.float32)
        return (np.concatenate([held[None].astype(np.float32), c[: k - 1]]),
                np.concatenate([hd[None], d[: k - 1]]), True)

    def act(self, obs, history):
        if len(obs.points) == 0:
            return _no_action()
        p = self.cfg.params
        ds = decision_seed(self.seed, len(history))
        moved = self._moved(history, obs) if self.cc else []
        cond_hist = [history[i] for i in moved] if self.cc else list(history)
        held = held_point(history, obs)
        hit = bool(history and history[-1].hit_limit)
        ref = None
        if self.cc and moved:
            r = contact_displacement(history, moved[-1], obs)[1]
            ref = r / max(float(np.linalg.norm(r)), 1e-12)
        n = self.cfg.samples if (self.cc and ref is not None) else 1
        rounds = 1 + (p.cc_max_resamples if ref is not None else 0)
        t0 = time.perf_counter()
        first, chosen, used_rounds = None, None, 0
        pts = np.asarray(obs.points, np.float32)
        for r in range(rounds):
            used_rounds = r + 1
            cloud, flows = self.sampler.sample_flows(pts, n, cond_hist, derive_seed(ds, "round", r))
            cloud, flows = _as_np(cloud), _as_np(flows)
            for f in flows:
                act = self.grasp_action(cloud, f, held, hit)
                if first is None:
                    first = act
                if ref is None:
                    chosen = act
                    break
                if float(act[1][0] @ ref) > p.cc_cosine:
                    chosen = act
                    break
            if chosen is not None:
                break
        consistent = chosen is not None and ref is not None
        c, d, kept = chosen if chosen is not None else first
        return Decision(c, d, time.perf_counter() - t0, 0.0,
                        {"rounds": used_rounds, "kept_grasp": kept, "consistent": consistent,
                         "filtered": ref is not None})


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
            return _no_action({"no_visible_part": True})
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
            return _no_action({"no_visible_part": True})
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
