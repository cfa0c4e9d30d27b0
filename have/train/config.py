"""Configuration dataclasses of the training stages, without torch.

params.yaml ``<model>.train`` (:class:`TrainConfig`), the generator-type sections ``generator:``,
``cond_generator:`` and ``flowbot3d:`` (model + train, then + data + eval) and ``verifier:``.
:func:`have.config.load_params` checks params.yaml against them without importing the training code.
The modules that use them re-export them: :mod:`have.train.loop` (TrainConfig),
:mod:`have.models.configs` (the model + train sections), :mod:`have.train.generator_eval` (the stage
sections and their data / eval parts), :mod:`have.train.verifier_train` (the verifier sections).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from have.parsing import TASKS, TaskOverrides
from have.models.configs import PRESETS, CondGeneratorConfig, FlowBot3DConfig, GeneratorConfig, VerifierConfig

__all__ = [
    "TrainConfig",
    "GeneratorSection",
    "CondGeneratorSection",
    "FlowBot3DSection",
    "GeneratorDataConfig",
    "CondGeneratorDataConfig",
    "GeneratorEvalConfig",
    "GeneratorStageSection",
    "CondGeneratorStageSection",
    "FlowBot3DStageSection",
    "VerifierTrainConfig",
    "VerifierParams",
]


@dataclass
class TrainConfig:
    """Optimisation settings shared by every training stage (params.yaml ``<model>.train``)."""

    seed: int = 0  # root seed: shuffling and the model's random draws of epoch e derive from (seed, e, rank)
    epochs: int = 10  # total epochs (paper generator: 400); a resumed run continues up to this
    batch_size: int = 32  # global batch, split evenly across DDP ranks (paper 32)
    lr: float = 1e-4  # AdamW learning rate (paper 1e-4)
    weight_decay: float = 1e-5  # AdamW weight decay (paper 1e-5)
    grad_clip: float | None = 1.0  # max global gradient norm; null = no clipping
    val_every: int = 1  # validate every this many epochs and at the last one; 0 = never
    wta_k: int = 10  # samples per validation cloud for the winner-take-all metric; 0 = skip the metric
    val_examples: int = 64  # validate on this many examples, evenly spaced over the val set; 0 = all
    ckpt_every: int = 1  # write the checkpoint every this many epochs (and always at the end)
    num_workers: int = 0  # DataLoader worker processes per rank
    device: Literal["auto", "cpu", "cuda"] = "auto"  # "auto": CUDA when available
    threads: int = 0  # torch threads per process; 0 = torch's default alone, cores // local world size under torchrun

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size", "ckpt_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("val_every", "wta_k", "val_examples", "num_workers", "threads"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.lr <= 0 or self.weight_decay < 0:
            raise ValueError("lr must be > 0 and weight_decay >= 0")
        if self.grad_clip is not None and self.grad_clip <= 0:
            raise ValueError(f"grad_clip must be > 0 or null, got {self.grad_clip}")


# -- params.yaml sections: a model config plus its training settings -----------------------------

@dataclass
class GeneratorSection:
    """params.yaml ``generator:`` (the unconditional generator of HAVE / generator-only)."""

    model: GeneratorConfig  # architecture, diffusion and sampler
    train: TrainConfig  # optimisation


@dataclass
class CondGeneratorSection:
    """params.yaml ``cond_generator:`` (Conditional Diffusion) and ``flowbothd:`` (history_len 1)."""

    model: CondGeneratorConfig  # architecture, history encoder, CFG
    train: TrainConfig  # optimisation


@dataclass
class FlowBot3DSection:
    """params.yaml ``flowbot3d:``."""

    model: FlowBot3DConfig  # architecture and loss weights
    train: TrainConfig  # optimisation


# -- the generator-type stages' sections: + data handling and evaluation (have.train.generator_eval) --

@dataclass
class GeneratorDataConfig:
    """How a training stage reads its data (``<model>.data``)."""

    min_epoch_examples: int = 0  # an epoch repeats the train split (whole passes) until it has at least this many examples; 0 = one pass

    def __post_init__(self) -> None:
        if self.min_epoch_examples < 0:
            raise ValueError(f"min_epoch_examples must be >= 0, got {self.min_epoch_examples}")


@dataclass
class CondGeneratorDataConfig(GeneratorDataConfig):
    """``cond_generator.data``: examples come from the verifier trajectories."""

    history_prefixes: int = 3  # states used per verifier trajectory, evenly spaced ending at its last (0 = all)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.history_prefixes < 0:
            raise ValueError(f"history_prefixes must be >= 0, got {self.history_prefixes}")


@dataclass
class GeneratorEvalConfig:
    """The stage's evaluation after training (``<model>.eval``), see the module doc."""

    seed: int = 0  # root seed of the evaluation draws (subsampling, sampling noise, episode seeds)
    wta_ks: list[int] = field(default_factory=lambda: [1, 2, 4, 8])  # K values of the WTA curve (max K flows drawn per cloud)
    wta_examples: int = 32  # test clouds of the WTA curve, evenly spaced over the test split; 0 = all
    batch_size: int = 8  # clouds sampled together (x K_max rows per forward)
    success_trials: int = 2  # one-step trials per test (object, joint) (different seeds: point subsampling, noise)
    mode_samples: int = 40  # doors: flows drawn per handle-less test door geometry for the mode coverage
    min_mode_fraction: float = 0.1  # doors: a mode counts as covered with at least this share of the samples

    def __post_init__(self) -> None:
        if not self.wta_ks or min(self.wta_ks) < 1:
            raise ValueError(f"wta_ks must be a non-empty list of K >= 1, got {self.wta_ks}")
        for name in ("wta_examples", "success_trials", "mode_samples"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {self.batch_size}")
        if not 0.0 <= self.min_mode_fraction <= 1.0:
            raise ValueError(f"min_mode_fraction must lie in [0, 1], got {self.min_mode_fraction}")


@dataclass
class GeneratorStageSection(GeneratorSection):
    """params.yaml ``generator:``: model + train (have.models.configs) + data + eval."""

    data: GeneratorDataConfig  # training data handling
    eval: GeneratorEvalConfig  # evaluation after training


@dataclass
class CondGeneratorStageSection(CondGeneratorSection):
    """params.yaml ``cond_generator:``."""

    data: CondGeneratorDataConfig  # verifier trajectories as training examples
    eval: GeneratorEvalConfig  # evaluation after training


@dataclass
class FlowBot3DStageSection(FlowBot3DSection):
    """params.yaml ``flowbot3d:``."""

    data: GeneratorDataConfig  # training data handling
    eval: GeneratorEvalConfig  # evaluation after training


# -- the verifiers (params.yaml ``verifier:``; have.train.verifier_train) ---------------------------

@dataclass
class VerifierTrainConfig:
    """params.yaml ``verifier.train``."""

    seed: int = 0  # root seed: validation hold-out, point subsampling, shuffling, proposal draws, init
    epochs: int = 30  # maximum epochs (early stopping usually ends sooner)
    patience: int = 5  # stop after this many epochs without a validation-loss improvement; 0 = never stop early
    min_delta: float = 0.0  # an improvement must lower the best validation loss by more than this
    steps_per_epoch: int = 0  # optimiser steps per epoch (a fresh random subset each epoch); 0 = one full pass
    batch_size: int = 8  # trajectories (decisions) per batch
    lr: float = 1e-4  # AdamW learning rate
    weight_decay: float = 1e-5  # AdamW weight decay
    grad_clip: float | None = 1.0  # max global gradient norm; null = none
    val_fraction: float = 0.2  # share of the train split's trajectories held out for validation / early stopping
    val_examples: int = 0  # validation trajectories per epoch (evenly spaced over the held-out part); 0 = all
    points: int = 0  # points per cloud after subsampling at load time; 0 = keep all (env.points)
    max_history: int = 0  # keep only the most recent steps of each history; 0 = all
    proposals: int = 0  # training: proposals per set (the GT action + random others, redrawn each epoch); 0 = all
    threads: int = 1  # torch threads per training process
    device: str = "auto"  # "auto": CUDA when available; "cpu"; "cuda"

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size", "threads"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("patience", "steps_per_epoch", "points", "max_history", "proposals", "val_examples"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.proposals == 1:
            raise ValueError("proposals must be 0 (all) or >= 2 (a ranking needs two)")
        if not 0.0 < self.val_fraction < 1.0:
            raise ValueError(f"val_fraction must lie in (0, 1), got {self.val_fraction}")
        if self.lr <= 0 or self.weight_decay < 0 or self.min_delta < 0:
            raise ValueError("lr must be > 0, weight_decay and min_delta >= 0")
        if self.device not in ("auto", "cpu", "cuda"):
            raise ValueError(f"device must be auto, cpu or cuda, got {self.device!r}")

    def loop_config(self, epochs: int) -> TrainConfig:
        """The :class:`TrainConfig` of :func:`have.train.loop.train` running up to ``epochs``."""
        return TrainConfig(seed=self.seed, epochs=epochs, batch_size=self.batch_size, lr=self.lr,
                           weight_decay=self.weight_decay, grad_clip=self.grad_clip, val_every=1, wta_k=0,
                           val_examples=self.val_examples, ckpt_every=1, num_workers=0, device=self.device,  # type: ignore[arg-type]
                           threads=self.threads)


@dataclass
class VerifierParams:
    """params.yaml ``verifier``: the training stages read ``model`` and ``train``; ``samples`` is
    for the evaluation stages only (so changing it re-runs no training)."""

    samples: int | dict[str, int]  # N proposals drawn per decision at evaluation time (evaluation stages
    #   only): one number for every task, or task -> number naming every task (paper: 10; uneven objects 20)
    model: VerifierConfig  # architecture and losses of the "have" base; each variant overrides it (variant_config)
    train: VerifierTrainConfig  # optimisation and data reductions shared by every task (see train_overrides)
    train_overrides: TaskOverrides  # per task, keys of `train` that its trainings use instead ({} = none)
    variants: list[str]  # the train_verifier matrix (dvc.yaml reads this list) and the summary table's rows
    task_variants: dict[str, list[str]]  # task -> the variants its stage trains instead; [] = `variants`
    #   (the pick-up task's table has HAVE only, so it trains [have])

    def __post_init__(self) -> None:
        if isinstance(self.samples, dict):
            missing, unknown = sorted(set(TASKS) - set(self.samples)), sorted(set(self.samples) - set(TASKS))
            if missing or unknown:
                raise ValueError(f"samples: a per-task N names every task ({', '.join(TASKS)}); "
                                 f"missing: {', '.join(missing) or 'none'}, unknown: {', '.join(unknown) or 'none'}")
        per_task = self.samples if isinstance(self.samples, dict) else {"every task": self.samples}
        for task, n in per_task.items():
            if n < 1:
                raise ValueError(f"samples ({task}) must be >= 1, got {n}")
        unknown = [v for v in self.variants if v not in PRESETS]
        if unknown or not self.variants or len(set(self.variants)) != len(self.variants):
            raise ValueError(f"variants must be distinct names of {', '.join(PRESETS)}; got {self.variants}")
        self.train_overrides.check(self.train, "verifier.train_overrides")
        for task, names in self.task_variants.items():
            if task not in TASKS:
                raise ValueError(f"task_variants: unknown task {task!r}; valid: {', '.join(TASKS)}")
            bad = [v for v in names if v not in PRESETS]
            if bad or len(set(names)) != len(names):
                raise ValueError(f"task_variants.{task} must be distinct names of {', '.join(PRESETS)}; got {names}")

    def samples_for(self, task: str) -> int:
        """N proposals per decision on `task`."""
        return int(self.samples[task]) if isinstance(self.samples, dict) else int(self.samples)

    def variants_for(self, task: str) -> list[str]:
        """The variants ``task``'s stage trains."""
        return list(self.task_variants.get(task) or self.variants)

    def train_for(self, task: str) -> VerifierTrainConfig:
        """The training settings of ``task``'s verifiers: ``train`` with the task's overrides."""
        return self.train_overrides.apply(task, self.train, "verifier.train_overrides")
