"""Configuration of the ``evaluate@{task}`` stages (``evaluate:`` in params.yaml) and of the
``analysis`` stage (``analysis:``), without torch.

:func:`have.config.load_params` checks params.yaml against them without importing the policies.
:mod:`have.eval.policies` re-exports :data:`POLICY_NAMES` and :class:`PolicyParams` (and checks
its labels and groups against the names at import); :mod:`have.eval.analysis` re-exports
:data:`ANALYSES` and :class:`AnalysisConfig`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from have.parsing import TASKS

__all__ = ["POLICY_NAMES", "PolicyParams", "EvaluateConfig", "ANALYSES", "AnalysisConfig"]


# Every policy have.eval.policies.build_policy builds, in table order.
POLICY_NAMES: tuple[str, ...] = (
    "flowbot3d", "flowbothd", "flowbothd_cc", "generator_only", "cond_diffusion",
    "have", "have_est_flow", "oracle_sampler", "oracle_verifier",
    "have_no_uncond_loss", "have_no_history_loss", "have_pcd_as_result", "have_sparse_action",
    "have_vanilla_transformer", "have_small", "have_big", "classifier_guidance", "have_cond",
    "oracle", "random",
)


@dataclass(frozen=True)
class PolicyParams:
    """Policy settings shared by the evaluation stages (params.yaml ``evaluate.policy``)."""

    max_history: int = 0  # the verifier sees at most the last K steps (0 = all; also capped by what it was trained on)
    flow_noise: float = 0.0  # std (m) of Gaussian noise added to every observation-flow vector the verifier sees
    cc_cosine: float = 0.8  # FlowBotHD CC: keep proposals whose direction has cosine > this to the reference
    cc_max_resamples: int = 2  # FlowBotHD CC: re-sample rounds (N samples each) before acting unfiltered (paper 50)
    cc_min_move: float = 0.01  # FlowBotHD CC: a pull counts (reference, history) only if the contact moved > this (m)
    switch_threshold: float = 0.2  # FlowBotHD switch-grasp: re-grasp when ||best flow|| - ||flow at held point|| > this
    hd_history_len: int = 1  # FlowBotHD's diffuser = the conditional generator given the last K steps
    cfg_scale: float | None = None  # conditional generator's guidance scale (None = the checkpoint's)
    cg_scale: float = 1.0  # classifier guidance scale (verifier gradient, App. E.5)
    device: str = "auto"  # "auto" | "cpu" | "cuda": where the models run

    def __post_init__(self) -> None:
        if self.max_history < 0 or self.hd_history_len < 0 or self.cc_max_resamples < 0:
            raise ValueError("max_history, hd_history_len and cc_max_resamples must be >= 0")
        if self.flow_noise < 0 or self.cc_min_move < 0:
            raise ValueError("flow_noise and cc_min_move must be >= 0")
        if not -1.0 <= self.cc_cosine <= 1.0:
            raise ValueError(f"cc_cosine must lie in [-1, 1], got {self.cc_cosine}")
        if self.device not in ("auto", "cpu", "cuda"):
            raise ValueError(f"device must be auto, cpu or cuda, got {self.device!r}")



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
class EvaluateConfig:
    """Closed-loop evaluation protocol (paper Sec. 6.1: 30 steps, 5 trials per object)."""

    seed: int  # root seed of every episode (have.eval.rollout.episode_seed) and of the bootstrap
    steps: int | dict[str, int]  # step budget per episode, stopping at the first success (paper: 30; uneven
    #   objects 5); one number for every task, or task -> number (a task not listed: 30)
    trials: int | dict[str, int]  # episodes per (policy, object, joint), each with its own seed (paper 5);
    #   one number for every task, or task -> number (a task not listed: 1)
    split: Literal["train", "test"]  # split of the task to evaluate on (paper: test)
    max_objects_per_category: dict[str, int]  # task -> objects kept per category, the first by id; 0 = all
    bootstrap: int  # resamples of the 95% bootstrap intervals over objects; 0 = point estimates only
    policies: dict[str, list[str]]  # task -> policies evaluated on it (names of have.eval.policies.POLICY_NAMES)
    policy: PolicyParams  # how every policy is built (history length, noise, FlowBotHD and guidance settings)
    extra_splits: dict[str, dict[str, int]]  # task -> {split: trials} evaluated beside `split` and reported
    #   apart (the pick-up task's rod set is its train split: the paper reports it next to the unseen set)
    reference: dict[str, str]  # task -> the policy whose paired differences to every other are reported
    #   (a task not listed: have)

    def __post_init__(self) -> None:
        for task, n in (self.steps.items() if isinstance(self.steps, dict) else [("every task", self.steps)]):
            if n < 1:
                raise ValueError(f"steps ({task}) must be >= 1, got {n}")
        per_task = self.trials if isinstance(self.trials, dict) else {"every task": self.trials}
        for task, n in per_task.items():
            if n < 1:
                raise ValueError(f"trials ({task}) must be >= 1, got {n}")
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")
        if self.bootstrap < 0:
            raise ValueError(f"bootstrap must be >= 0, got {self.bootstrap}")
        for name in ("max_objects_per_category", "policies", "trials", "steps", "extra_splits", "reference"):
            if not isinstance(getattr(self, name), dict):
                continue
            unknown = sorted(set(getattr(self, name)) - set(TASKS))
            if unknown:
                raise ValueError(f"{name}: unknown task(s) {', '.join(unknown)}; valid: {', '.join(TASKS)}")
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

        for task, splits in self.extra_splits.items():
            if self.split in splits:
                raise ValueError(f"extra_splits.{task} repeats the evaluation split {self.split!r}")
            if any(n < 1 for n in splits.values()):
                raise ValueError(f"extra_splits.{task}: trials must be >= 1, got {splits}")
        for task, name in self.reference.items():
            if task in self.policies and name not in self.policies[task]:
                raise ValueError(f"reference.{task}: {name!r} is not among policies.{task}")

    def splits_for(self, task: str) -> dict[str, int]:
        """Split -> trials evaluated on `task`: `split` first, then its extra splits."""
        return {self.split: self.trials_for(task), **self.extra_splits.get(task, {})}

    def reference_for(self, task: str) -> str:
        return self.reference.get(task, "have")

    def policies_for(self, task: str) -> list[str]:
        """The policies of `task`, with a clear error for a task that has none configured."""
        if task not in self.policies or not self.policies[task]:
            raise ValueError(f"evaluate.policies has no policies for task {task!r}; "
                             f"configured: {', '.join(self.policies) or 'none'}")
        return list(self.policies[task])

    def steps_for(self, task: str) -> int:
        """Step budget of an episode on `task`."""
        return int(self.steps.get(task, 30)) if isinstance(self.steps, dict) else int(self.steps)

    def trials_for(self, task: str) -> int:
        """Trials per (policy, object, joint) on `task`."""
        return int(self.trials.get(task, 1)) if isinstance(self.trials, dict) else int(self.trials)

    def objects_per_category(self, task: str) -> int:
        """Objects kept per category on `task` (0 = all); a task not listed keeps all."""
        return int(self.max_objects_per_category.get(task, 0))


# -- the analyses (params.yaml ``analysis:``; have.eval.analysis) -----------------------------------

ANALYSES = ("n_sweep", "k_sweep", "noise", "valid_rate", "cfg_sweep", "guidance", "generators", "overfitting",
            "capacity")


@dataclass(frozen=True)
class AnalysisConfig:
    """``analysis:`` in params.yaml (each value's measured cost is commented there)."""

    seed: int  # root seed of the analysis episodes (rollout.episode_seed), the valid-rate draws and the timing inputs
    task: str  # task of the N / K / noise / CFG sweeps (its test split; paper: each task)
    analyses: list[str]  # which analyses to run, a subset of ANALYSES
    n_grid: list[int]  # N values: timing and the N-sweep episodes
    timing_n_grid: list[int]  # N values of the decision-time curve only (cheap, no episodes)
    k_grid: list[int]  # maximum history lengths K (0 = all)
    noise_grid: list[float]  # observation-flow noise std values (m)
    cfg_grid: list[float]  # classifier-free guidance scales of cond_diffusion
    trials: int  # episodes per (object, joint) per grid point
    bootstrap: int  # resamples of the sweeps' 95% intervals over objects (have.eval.metrics)
    steps: int  # step budget per analysis episode (evaluation: 30)
    sweep_objects: int  # sweep-task test objects per category (doors: per mode), first by id; 0 = all
    max_objects_per_category: int  # overfitting / capacity train objects per category (doors: per mode); 0 = all
    overfit_tasks: list[str]  # tasks of the overfitting table
    timing_repeats: int  # timed runs per N (median; one extra warm-up run)
    timing_history: int  # K history steps given to the verifier when timing (paper 5)
    valid_samples_per_mode: int  # actions sampled per door mode (paper 20)
    valid_histories: int  # failure histories per door geometry and history length
    valid_sampler: Literal["distinct", "flow_weighted", "gt_top"]  # how the per-mode actions are drawn (have.eval.analysis_valid)

    def __post_init__(self) -> None:
        bad = [a for a in self.analyses if a not in ANALYSES]
        if bad:
            raise ValueError(f"analyses: unknown {', '.join(bad)}; valid: {', '.join(ANALYSES)}")
        for name in ("task",):
            if getattr(self, name) not in TASKS:
                raise ValueError(f"{name} must be one of {', '.join(TASKS)}, got {getattr(self, name)!r}")
        bad = [t for t in self.overfit_tasks if t not in TASKS]
        if bad:
            raise ValueError(f"overfit_tasks: unknown {', '.join(bad)}; valid: {', '.join(TASKS)}")
        for name in ("trials", "steps", "timing_repeats", "valid_samples_per_mode", "valid_histories"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("sweep_objects", "max_objects_per_category", "timing_history", "seed"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if any(n < 1 for n in [*self.n_grid, *self.timing_n_grid]):
            raise ValueError(f"n_grid / timing_n_grid values must be >= 1, got {self.n_grid} / {self.timing_n_grid}")
        for name in ("n_grid", "timing_n_grid", "k_grid", "noise_grid", "cfg_grid"):
            grid = getattr(self, name)
            if len(set(grid)) != len(grid):
                raise ValueError(f"{name} lists a value twice: {grid}")
        if not self.n_grid:
            raise ValueError("n_grid must not be empty")
        if any(k < 0 for k in self.k_grid):
            raise ValueError(f"k_grid values must be >= 0 (0 = all), got {self.k_grid}")
        if any(s < 0 for s in [*self.noise_grid, *self.cfg_grid]):
            raise ValueError(f"noise_grid / cfg_grid values must be >= 0, got {self.noise_grid} / {self.cfg_grid}")
