"""Configuration of the ``evaluate@{task}`` stages (``evaluate:`` in params.yaml)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from have.config import TASKS
from have.eval.policies import POLICY_NAMES, PolicyParams

__all__ = ["EvaluateConfig"]


@dataclass(frozen=True)
class EvaluateConfig:
    """Closed-loop evaluation protocol (paper Sec. 6.1: 30 steps, 5 trials per object)."""

    seed: int  # root seed of every episode (have.eval.rollout.episode_seed) and of the bootstrap
    steps: int  # step budget per episode; an episode stops at its first success (paper 30)
    trials: int | dict[str, int]  # episodes per (policy, object, joint), each with its own seed (paper 5);
    #   one number for every task, or task -> number (a task not listed: 1)
    split: Literal["train", "test"]  # split of the task to evaluate on (paper: test)
    max_objects_per_category: dict[str, int]  # task -> objects kept per category, the first by id; 0 = all
    bootstrap: int  # resamples of the 95% bootstrap intervals over objects; 0 = point estimates only
    policies: dict[str, list[str]]  # task -> policies evaluated on it (names of have.eval.policies.POLICY_NAMES)
    policy: PolicyParams  # how every policy is built (history length, noise, FlowBotHD and guidance settings)

    def __post_init__(self) -> None:
        if self.steps < 1:
            raise ValueError(f"steps must be >= 1, got {self.steps}")
        per_task = self.trials if isinstance(self.trials, dict) else {"every task": self.trials}
        for task, n in per_task.items():
            if n < 1:
                raise ValueError(f"trials ({task}) must be >= 1, got {n}")
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")
        if self.bootstrap < 0:
            raise ValueError(f"bootstrap must be >= 0, got {self.bootstrap}")
        for field in ("max_objects_per_category", "policies", "trials"):
            if not isinstance(getattr(self, field), dict):
                continue
            unknown = sorted(set(getattr(self, field)) - set(TASKS))
            if unknown:
                raise ValueError(f"{field}: unknown task(s) {', '.join(unknown)}; valid: {', '.join(TASKS)}")
        for task, m in self.max_objects_per_category.items():
            if m < 0:
                raise ValueError(f"max_objects_per_category.{task} must be >= 0, got {m}")
        for task, names in self.policies.items():
            bad = [n for n in names if n not in POLICY_NAMES]
            if bad:
                raise ValueError(f"policies.{task}: unknown policy name(s) {', '.join(bad)}; valid: "
                                 f"{', '.join(POLICY_NAMES)}")
            dup = sorted({n for n in names if names.count(n) > 1})
            if dup:
                raise ValueError(f"policies.{task}: listed twice: {', '.join(dup)}")

    def policies_for(self, task: str) -> list[str]:
        """The policies of `task`, with a clear error for a task that has none configured."""
        if task not in self.policies or not self.policies[task]:
            raise ValueError(f"evaluate.policies has no policies for task {task!r}; "
                             f"configured: {', '.join(self.policies) or 'none'}")
        return list(self.policies[task])

    def trials_for(self, task: str) -> int:
        """Trials per (policy, object, joint) on `task`."""
        return int(self.trials.get(task, 1)) if isinstance(self.trials, dict) else int(self.trials)

    def objects_per_category(self, task: str) -> int:
        """Objects kept per category on `task` (0 = all); a task not listed keeps all."""
        return int(self.max_objects_per_category.get(task, 0))
