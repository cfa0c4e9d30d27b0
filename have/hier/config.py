"""Configuration of the hierarchical tasks (params.yaml ``hier:``), without robosuite.

``hier.demos`` (:class:`HierDemosConfig`): the scripted demonstrations of each task
(docs/hierarchical.md, "Demos").
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from have.parsing import parse

__all__ = ["HIER_TASKS", "HierDemosConfig", "HierConfig"]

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
class HierConfig:
    """params.yaml ``hier:``."""

    demos: HierDemosConfig  # scripted demonstrations

    @classmethod
    def from_dict(cls, d: dict) -> "HierConfig":
        return parse(cls, d, "hier")

    def to_dict(self) -> dict:
        return asdict(self)
