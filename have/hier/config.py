"""Configuration of the hierarchical tasks (params.yaml ``hier:``), without robosuite or torch.

``hier.demos`` (:class:`HierDemosConfig`): the scripted demonstrations of each task;
``hier.generator`` / ``hier.verifier``: the sub-goal models, ``hier.low_level``: the DP3-like
low-level policy (:mod:`have.models.configs`);
``hier.train`` (:class:`HierTrainConfig`) and ``hier.eval`` (:class:`HierEvalConfig`)
(docs/hierarchical.md).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from have.models.configs import ChunkPolicyConfig, SubgoalConfig, SubgoalVerifierConfig
from have.parsing import parse

__all__ = ["HIER_TASKS", "HIER_POLICIES", "LOW_LEVELS", "low_level_of", "HierDemosConfig", "HierTrainConfig", "HierEvalConfig", "HierConfig"]

# The table's rows. With the goal-reaching low level: one sampled sub-goal | the verifier's pick of
# ``hier.eval.samples`` | the scripted demo's own sub-goals from the same initial state (what the low level
# achieves with perfect sub-goals). With the DP3-like learned low level (suffix _dp3): the two learned rows.
HIER_POLICIES = ("tax3d", "tax3d_verifier", "oracle_subgoals", "tax3d_dp3", "tax3d_verifier_dp3")
LOW_LEVELS = ("reach", "dp3")  # the goal-reaching controller | the DP3-like policy (docs/hierarchical.md)


def low_level_of(policy: str) -> str:
    """The low level a row of HIER_POLICIES runs with."""
    return "dp3" if policy.endswith("_dp3") else "reach"

HIER_TASKS = ("square_d2", "nut_assembly_d0", "threading_d2")  # the paper's MimicGen table, in its column order


@dataclass(frozen=True)
class HierDemosConfig:
    """Scripted demos: successful episodes only, written to one HDF5 file per task."""

    seed: int = 0  # root seed; attempt i of a task resets its env with derive_seed(seed, task, i)
    episodes: int = 20  # successful demos kept per task (paper scale: MimicGen's 1000)
    max_attempts: int = 40  # scripted episodes tried per task to reach `episodes`; fewer successes fail the stage
    max_steps: int = 800  # control steps (20 Hz) per scripted episode
    scene_points: int = 512  # points of the scene cloud (the task objects), sampled once on their geoms
    gripper_points: int = 128  # points of the gripper cloud (hand and fingers)

    def __post_init__(self) -> None:
        if self.seed < 0:
            raise ValueError(f"hier.demos.seed must be >= 0, got {self.seed}")
        if self.episodes < 1 or self.max_attempts < self.episodes:
            raise ValueError(f"hier.demos: need 1 <= episodes <= max_attempts, got {self.episodes}, {self.max_attempts}")
        if self.max_steps < 50:
            raise ValueError(f"hier.demos.max_steps must be >= 50, got {self.max_steps}")
        if self.scene_points < 16 or self.gripper_points < 16:
            raise ValueError(f"hier.demos: scene_points and gripper_points must be >= 16, got "
                             f"{self.scene_points}, {self.gripper_points}")


@dataclass(frozen=True)
class HierTrainConfig:
    """Training of the sub-goal generator and verifier of one task, once per training seed."""

    seeds: list[int] = field(default_factory=lambda: [0, 1, 2])  # training seeds (the table: mean +- std over them)
    stride: int = 2  # every stride-th step of a train demo is an example
    generator_epochs: int = 8  # passes over the examples (generator)
    verifier_epochs: int = 4  # passes over the examples (verifier; each example gives a positive and a negative)
    low_level_epochs: int = 8  # passes over the examples (the DP3-like low level; 0 = not trained, no _dp3 rows)
    batch_size: int = 16  # examples per optimiser step
    lr: float = 1.0e-3  # AdamW learning rate
    weight_decay: float = 1.0e-5  # AdamW weight decay
    negative_translation: float = 0.03  # m, std of the shift of a perturbed sub-goal (per axis; half along z)
    negative_yaw: float = 0.4  # rad, std of its turn about the vertical through its centroid
    other_frame_prob: float = 0.5  # P(a negative is the gripper at another critical frame of the demo)
    subgoal_every: int = 0  # sub-goals at the gripper's switches and also every this many steps (0 = the switches only)
    augment_shift: float = 0.1  # m, train examples: scene and sub-goal shifted by U(-this, this) in x, y (0 = off)
    augment_yaw: float = 0.5  # rad, and turned together about the vertical by U(-this, this)
    threads: int = 1  # torch threads per training process

    def __post_init__(self) -> None:
        if not self.seeds or any(s < 0 for s in self.seeds):
            raise ValueError(f"hier.train.seeds must be non-negative and non-empty, got {self.seeds}")
        if self.low_level_epochs < 0:
            raise ValueError(f"hier.train.low_level_epochs must be >= 0, got {self.low_level_epochs}")
        for name in ("stride", "generator_epochs", "verifier_epochs", "batch_size", "threads"):
            if getattr(self, name) < 1:
                raise ValueError(f"hier.train.{name} must be >= 1, got {getattr(self, name)}")
        if self.subgoal_every < 0:
            raise ValueError(f"hier.train.subgoal_every must be >= 0, got {self.subgoal_every}")
        if min(self.weight_decay, self.negative_yaw, self.augment_shift, self.augment_yaw) < 0:
            raise ValueError("hier.train: weight_decay, negative_yaw, augment_shift and augment_yaw must be >= 0")
        if self.lr <= 0 or self.negative_translation <= 0:
            raise ValueError("hier.train: lr and negative_translation must be > 0")
        if not 0.0 <= self.other_frame_prob <= 1.0:
            raise ValueError(f"hier.train.other_frame_prob must be in [0, 1], got {self.other_frame_prob}")

    def epochs(self) -> dict[str, int]:
        """Passes over the examples per model (the names of ``HierConfig``'s model sections)."""
        return {"generator": self.generator_epochs, "verifier": self.verifier_epochs, "low_level": self.low_level_epochs}


@dataclass(frozen=True)
class HierEvalConfig:
    """Closed-loop evaluation: each policy x training seed x ``episodes`` fresh initial states."""

    seed: int = 0  # root seed of the episodes' initial states (the same states for every policy and model seed)
    episodes: int = 10  # episodes per (policy, training seed) with the goal-reaching low level
    dp3_episodes: int = 2  # the same for the _dp3 rows (the first dp3_episodes initial states; ~3x the cost each)
    samples: int = 5  # sub-goals sampled per decision by tax3d_verifier (tax3d: 1)
    max_subgoals: int = 8  # decisions per episode
    max_steps: int = 800  # control steps per episode
    policies: list[str] = field(default_factory=lambda: list(HIER_POLICIES))  # table rows (HIER_POLICIES)
    oracle_every: int = 0  # oracle_subgoals: also the demo's frame every this many steps (0 = the switch frames only)
    headline_low_level: str = "reach"  # the low level (LOW_LEVELS) whose rows are the summary's headline numbers

    def samples_for(self, policy: str) -> int:
        """Sub-goals a row samples per decision: ``samples`` with the verifier, else 1."""
        return self.samples if policy.removesuffix("_dp3") == "tax3d_verifier" else 1

    def episodes_for(self, policy: str) -> int:
        """Initial states a row of ``policies`` runs on (per training seed)."""
        return self.dp3_episodes if low_level_of(policy) == "dp3" else self.episodes

    def __post_init__(self) -> None:
        if self.headline_low_level not in LOW_LEVELS:
            raise ValueError(f"hier.eval.headline_low_level must be one of {', '.join(LOW_LEVELS)}, got {self.headline_low_level!r}")
        if self.dp3_episodes < (1 if any(low_level_of(p) == "dp3" for p in self.policies) else 0):
            raise ValueError(f"hier.eval.dp3_episodes must be >= 1 with _dp3 rows in hier.eval.policies (>= 0 "
                             f"without), got {self.dp3_episodes}")
        if self.episodes < 1 or self.samples < 1 or self.max_subgoals < 1 or self.max_steps < 1:
            raise ValueError("hier.eval: episodes, samples, max_subgoals and max_steps must be >= 1")
        if self.oracle_every < 0:
            raise ValueError(f"hier.eval.oracle_every must be >= 0, got {self.oracle_every}")
        unknown = sorted(set(self.policies) - set(HIER_POLICIES))
        if unknown or not self.policies:
            raise ValueError(f"hier.eval.policies: unknown {unknown}; valid: {', '.join(HIER_POLICIES)}")


@dataclass(frozen=True)
class HierConfig:
    """params.yaml ``hier:``."""

    demos: HierDemosConfig  # scripted demonstrations
    generator: SubgoalConfig  # the TAX3D-like sub-goal generator
    verifier: SubgoalVerifierConfig  # the sub-goal verifier
    low_level: ChunkPolicyConfig  # the DP3-like low level
    train: HierTrainConfig  # their training (stage hier_train@{task})
    eval: HierEvalConfig  # the closed loop (stage hier_eval@{task})

    def __post_init__(self) -> None:
        dp3 = [p for p in self.eval.policies if low_level_of(p) == "dp3"]
        if dp3 and self.train.low_level_epochs == 0:
            raise ValueError(f"hier.eval.policies {dp3} need the DP3-like low level, which hier.train.low_level_epochs 0 "
                             "does not train")

    @classmethod
    def from_dict(cls, d: dict) -> "HierConfig":
        return parse(cls, d, "hier")

    def to_dict(self) -> dict:
        return asdict(self)
