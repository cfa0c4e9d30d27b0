"""The one policy interface of closed-loop evaluation, and the episode history it reads.

A policy is reset once per episode and then asked for one action per step::

    policy.reset(env, seed)                  # per-episode state; privileged policies keep `env`
    decision = policy.act(obs, history)      # obs: the current Observation; history: past Steps
    result = env.step(decision.points, decision.dirs)
    history.append(Step.from_result(obs, decision, result))

``decision.points`` / ``decision.dirs`` are the contact candidates the env tries in order
(top-k of the chosen proposal, ``env.top_k`` at most). Learned policies only read ``obs.points``
and the history's clouds, actions and observation flows; the oracle policies (Oracle Sampler,
Oracle Verifier) read the env's ground truth, which is why ``reset`` hands them the env.

A user policy only has to implement :class:`Policy`; a user *generator* that should keep the
verifier implements :class:`ProposalGenerator` and is wrapped by
``have.eval.policies.VerifiedPolicy``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, Sequence, runtime_checkable

import numpy as np

__all__ = ["Decision", "Step", "Policy", "ProposalGenerator", "Proposals"]


@dataclass
class Decision:
    """What a policy chose at one step."""

    points: np.ndarray  # (k, 3) contact candidates, tried in order by env.step
    dirs: np.ndarray  # (k, 3) pull directions (unit)
    generator_s: float = 0.0  # wall time spent proposing (sampling flows), s
    verifier_s: float = 0.0  # wall time spent scoring proposals, s
    info: dict[str, Any] = field(default_factory=dict)  # e.g. {"scores": (N,), "chosen": i}


@dataclass
class Step:
    """One executed step, as every history-aware policy sees it (the verifier's History is built
    from these: points_before, flow, action_point, action_dir, points_after)."""

    points_before: np.ndarray  # (P, 3) the cloud the action was chosen on (o_{i-1})
    action_point: np.ndarray  # (3,) the contact point actually used (first candidate if none touched)
    action_dir: np.ndarray  # (3,) its unit pull direction
    flow: np.ndarray  # (P, 3) GT observation flow of points_before's points (m); zeros if nothing moved
    points_after: np.ndarray  # (P, 3) the cloud after the step (o_i)
    progress: float  # change of the opened fraction in this step
    opened_fraction: float  # opened fraction after the step
    contact: bool  # some candidate touched the object
    on_part: bool  # the contact was on the target part
    hit_limit: bool  # the pull ended the part at a joint limit
    contact_point: np.ndarray | None  # (3,) world contact point at grasp time, None without contact
    contact_link: int | None  # link touched (-1 base), None without contact
    link_poses_before: np.ndarray  # (L+1, 4, 4) link poses of o_{i-1} (to move old actions with links)

    @classmethod
    def from_result(cls, obs_before: Any, decision: Decision, result: Any) -> "Step":
        """Build a Step from the observation acted on, the decision and env.step's StepResult."""
        used = result.candidate if result.candidate is not None and result.candidate >= 0 else 0
        used = min(used, len(decision.points) - 1)
        return cls(
            points_before=np.asarray(obs_before.points, np.float32),
            action_point=np.asarray(decision.points[used], np.float32),
            action_dir=np.asarray(decision.dirs[used], np.float32),
            flow=np.asarray(result.obs_flow, np.float32),
            points_after=np.asarray(result.obs.points, np.float32),
            progress=float(result.progress),
            opened_fraction=float(result.opened_fraction),
            contact=bool(result.contact),
            on_part=bool(result.on_part),
            hit_limit=bool(result.hit_limit),
            contact_point=None if result.contact_point is None else np.asarray(result.contact_point, np.float32),
            contact_link=result.contact_link,
            link_poses_before=np.asarray(obs_before.link_poses),
        )


@runtime_checkable
class Policy(Protocol):
    """A closed-loop policy. ``name`` is what ``have rollout --policy`` and the tables call it."""

    name: str

    def reset(self, env: Any, seed: int) -> None:
        """Start an episode: clear per-episode state, seed the policy's own randomness."""

    def act(self, obs: Any, history: Sequence[Step]) -> Decision:
        """Choose the next action on observation `obs` given the steps taken so far."""


@dataclass
class Proposals:
    """N candidate actions of one decision, each with its own contact candidates."""

    points: np.ndarray  # (N, 3) contact point of each proposal (what the verifier scores)
    dirs: np.ndarray  # (N, 3) unit direction of each proposal
    candidates: np.ndarray  # (N, k, 3) contact candidates of each proposal (top-k), tried in order
    candidate_dirs: np.ndarray  # (N, k, 3) their directions
    cloud: np.ndarray  # (P', 3) the (subsampled) cloud the proposals were made on


@runtime_checkable
class ProposalGenerator(Protocol):
    """Anything that proposes N actions for a cloud, e.g. a user's own policy kept with HAVE."""

    def propose(self, points: np.ndarray, n: int, history: Sequence[Step], seed: int) -> Proposals:
        """points (P, 3) -> N proposals (deterministic given seed)."""


def no_action(info: dict | None = None) -> Decision:
    """A decision with no candidate: the rollout engine counts a no-op step (reason
    ``no_visible_part``) and adds nothing to the history. Returned by the privileged policies when
    no point of the target part is visible, and by every policy on an empty cloud."""
    return Decision(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32), info={"no_action": True, **(info or {})})
