"""Typed view of the ``dataset:`` section of params.yaml (stages ``dataset_generator@{task}`` and
``dataset_verifier@{task}``). The data layout these settings produce is documented in
:mod:`have.data.schema`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from have.parsing import TaskOverrides


@dataclass(frozen=True)
class GeneratorDataConfig:
    """Generator training data: (point cloud, GT 3DAF, target-part mask) at sampled joint states."""

    seed: int  # root seed; each sample's seed derives from (seed, object, joint, sample index)
    samples_per_joint: int  # samples per (object, joint) at closed-or-random states (50/50 by closed_fraction)
    closed_fraction: float  # probability that one of those samples is fully closed (else uniform opened fraction)
    extra_closed: int  # additional fully closed samples per (object, joint) (the paper's extra closed examples)
    samples_per_shard: int  # samples per shard file: one shard = (object, joint, chunk)
    viewpoint: Literal["random", "fixed"]  # camera: random data viewpoints (default) or the evaluation view
    flow_joints: Literal["target", "all"]  # 3DAF of the target joint only, or of every listed joint (FlowBot3D)

    def __post_init__(self) -> None:
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")
        if self.samples_per_joint < 0 or self.extra_closed < 0:
            raise ValueError("samples_per_joint and extra_closed must be >= 0")
        if self.samples_per_joint + self.extra_closed < 1:
            raise ValueError("samples_per_joint + extra_closed must be >= 1")
        if not 0.0 <= self.closed_fraction <= 1.0:
            raise ValueError(f"closed_fraction must be in [0, 1], got {self.closed_fraction}")
        if self.samples_per_shard < 1:
            raise ValueError(f"samples_per_shard must be >= 1, got {self.samples_per_shard}")

    @property
    def total_per_joint(self) -> int:
        return self.samples_per_joint + self.extra_closed


@dataclass(frozen=True)
class VerifierDataConfig:
    """Verifier training data: history trajectories with a labelled proposal set (docs/method.md, "Training data")."""

    seed: int  # root seed; trajectory t of (object, joint) draws from derive_seed(seed, object, joint, t)
    trajectories_per_joint: int  # M history trajectories per (object, joint) (paper: 200)
    trajectories_per_shard: int  # trajectories per shard file: one shard = (object, joint, chunk)
    long_history_prob: float  # P(history length ~ U[1, long_history_max]); else U[1, short_history_max] (ref: 0.5)
    long_history_max: int  # longest history (ref: 30)
    short_history_max: int  # longest "short" history (ref: 9; uneven objects: 10)
    random_prob_closed: float  # P(random action) at a step while the opened fraction < open_threshold (ref: 0.8)
    random_prob_open: float  # P(random action) at a step once opened >= open_threshold (ref: 0.2)
    open_threshold: float  # opened fraction separating the two regimes above (ref: 0.1)
    gt_last_prob: float  # P(the last history step is the GT action) (ref: 1.0); otherwise it is drawn like the earlier steps
    curated_fraction: float  # share of random history actions that are curated failures (ref: 0.5)
    curated_proposals: int  # curated failures in each proposal set (ref: 3, one of each kind, cycled)
    uniform_proposals: int  # uniform random actions in each proposal set (ref: 7)
    score_scale: float  # step score s = progress / score_scale, progress = change of opened fraction (ref: 0.1)
    min_best_score: float  # proposal target = clip(s / max(s_ref, min_best_score), 0, 1) * 2 - 1 (ref: 0.1)
    target_reference: Literal["gt", "best"]  # s_ref: the GT action's score (paper App. B.2) or the set's best (docs/method.md, "Training data")
    truncate_at_success: bool  # deviation (off = docs/method.md, "Training data"): end a history at its last GT step short of success
    viewpoint: Literal["random", "fixed"]  # camera of each trajectory: random data viewpoints or the eval view
    # P(a trajectory is a failure history: 1..short_history_max failed attempts (the curated failures first,
    # each once), never the GT action: labelled at a closed or barely open state); 0 = the reference's data
    failure_history_prob: float = 0.0
    test_trajectories_per_joint: int = 0  # trajectories per (object, joint) of the test split; 0 = trajectories_per_joint
    informed_history_prob: float = 0.0  # pick-up task: P(a history lift lies inside the CoM interval the earlier ones allow)
    # Proposal kinds beyond the reference's (0 = its data; docs/design.md, "Proposals like a generator's"):
    object_proposals: int = 0  # uniform visible points of the whole object (mostly off the part), random directions
    flow_proposals: int = 0  # uniform part points with their GT flow direction + N(0, flow_proposal_noise^2) per axis
    flow_proposal_noise: float = 0.5  # std of that perturbation (before re-normalising; 0.5: a median error of ~35 deg)
    moved_proposals: int = 0  # a random history action's direction at a uniform part point: is a failure tied to the place?
    # Curated failures at varied contact points (docs/design.md, "Curated failures at varied points"): the
    # "smallest-flow" point drawn from the part's lowest `curated_spread` quantile of GT flow, the reversed GT
    # action at a point of the highest quantile; 0 = the reference (the smallest-flow strip, the GT point)
    curated_spread: float = 0.0

    def draw_history_length(self, rng) -> int:
        """L ~ U[1, long_history_max] with probability long_history_prob, else U[1, short_history_max]
        (`rng`: a numpy Generator)."""
        hi = self.long_history_max if rng.random() < self.long_history_prob else self.short_history_max
        return int(rng.integers(1, hi + 1))

    def trajectories_for(self, split: str) -> int:
        """Trajectories per (object, joint) of `split`."""
        if split == "test" and self.test_trajectories_per_joint:
            return self.test_trajectories_per_joint
        return self.trajectories_per_joint

    def __post_init__(self) -> None:
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")
        if self.test_trajectories_per_joint < 0:
            raise ValueError(f"test_trajectories_per_joint must be >= 0, got {self.test_trajectories_per_joint}")
        if self.trajectories_per_joint < 1 or self.trajectories_per_shard < 1:
            raise ValueError("trajectories_per_joint and trajectories_per_shard must be >= 1")
        if not 1 <= self.short_history_max <= self.long_history_max:
            raise ValueError("need 1 <= short_history_max <= long_history_max")
        for name in ("long_history_prob", "random_prob_closed", "random_prob_open", "gt_last_prob", "curated_fraction",
                     "failure_history_prob", "informed_history_prob", "curated_spread"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {v}")
        for name in ("curated_proposals", "uniform_proposals", "object_proposals", "flow_proposals", "moved_proposals"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.flow_proposal_noise < 0:
            raise ValueError(f"flow_proposal_noise must be >= 0, got {self.flow_proposal_noise}")
        if self.score_scale <= 0 or self.min_best_score <= 0:
            raise ValueError("score_scale and min_best_score must be > 0")


@dataclass(frozen=True)
class DatasetConfig:
    """``dataset:`` in params.yaml."""

    splits: list[str]  # task splits to build data for, e.g. [train, test] (test data: validation / analysis)
    generator: GeneratorDataConfig  # stage dataset_generator@{task}
    verifier: VerifierDataConfig  # stage dataset_verifier@{task}
    verifier_overrides: TaskOverrides  # per task, keys of `verifier` that its data uses instead ({} = none)

    def __post_init__(self) -> None:
        if not self.splits or len(set(self.splits)) != len(self.splits):
            raise ValueError(f"splits must be a non-empty list without repeats, got {self.splits}")
        self.verifier_overrides.check(self.verifier, "dataset.verifier_overrides")

    def verifier_for(self, task: str) -> VerifierDataConfig:
        """The verifier data settings of ``task``: ``verifier`` with the task's overrides."""
        return self.verifier_overrides.apply(task, self.verifier, "dataset.verifier_overrides")

    def for_task(self, kind: Literal["generator", "verifier"], task: str) -> GeneratorDataConfig | VerifierDataConfig:
        """The settings that build ``task``'s data of ``kind``."""
        return self.verifier_for(task) if kind == "verifier" else self.generator
