"""Typed, validated view of ``params.yaml``.

``params.yaml`` is the single source of truth; every stage loads it through :func:`load_params`,
which checks the *whole* file against :class:`Params` before any work starts. An unknown key
(what DVC writes when ``-S`` is mistyped), a missing key or a value of the wrong type raises
:class:`ConfigError` naming the key and listing the valid ones.

Each section's dataclass lives in its package's configuration module (``have.sim.config``,
``have.train.config``, ...), none of which imports torch or pybullet, so checking params.yaml loads
neither the networks nor the simulator. The parsing itself is :mod:`have.parsing`, re-exported here.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from have.data.config import DatasetConfig
from have.eval.config import AnalysisConfig, EvaluateConfig
from have.executor import ExecutorConfig
from have.hier.config import HierConfig
from have.parsing import TASKS, UNEVEN, ConfigError, TaskOverrides, flatten, parse, read_yaml, to_dict
from have.sim.config import AssetsConfig, EnvConfig, OracleConfig
from have.theory_config import TheoryConfig
from have.train.config import CondGeneratorStageSection, FlowBot3DStageSection, GeneratorStageSection, VerifierParams
from have.uneven.config import UnevenConfig, UnevenEnvConfig

__all__ = ["Params", "load_params", "TASKS", "UNEVEN", "ConfigError", "TaskOverrides", "flatten", "parse", "read_yaml",
           "to_dict"]


@dataclass(frozen=True)
class Params:
    """Every section of params.yaml."""

    theory: TheoryConfig  # generation-verification gap: closed forms and Monte Carlo (paper Sec. 4, App. A)
    env: EnvConfig  # the PyBullet suction environment and its camera (docs/method.md, "Environment")
    assets: AssetsConfig  # procedural articulated objects, doors, splits
    oracle: OracleConfig  # the ground-truth policy's check of every object (assets stage)
    executor: ExecutorConfig  # how stages spread work over processes or a Ray cluster
    dataset: DatasetConfig  # generator and verifier training data (docs/method.md, "Training data"; have.data.schema)
    generator: GeneratorStageSection  # unconditional 3DAF diffusion generator: model, train, data, eval (docs/method.md, "Generator")
    cond_generator: CondGeneratorStageSection  # history-conditioned generator (Conditional Diffusion, App. D.6)
    flowbot3d: FlowBot3DStageSection  # FlowBot3D baseline (3DAF regression)
    verifier: VerifierParams  # verifiers: architecture, training, the variant matrix, evaluation N (Sec. 5)
    evaluate: EvaluateConfig  # closed-loop evaluation of every policy (stages evaluate@{task}, docs/method.md, "Evaluation")
    analysis: AnalysisConfig  # the paper's analyses of the closed-loop policies (Sec. 6.3, App. E)
    uneven: UnevenConfig  # uneven-object pick-up: rods of unknown CoM, the unseen set, the spatula (docs/uneven.md)
    hier: HierConfig  # hierarchical sub-goal verification on robosuite (docs/hierarchical.md)

    def env_for(self, task: str) -> EnvConfig | UnevenEnvConfig:
        """The environment settings of ``task``'s simulations: ``uneven.env`` for the pick-up task,
        ``env`` for the articulated ones."""
        return self.uneven.env if task == UNEVEN else self.env


def load_params(path: str | Path = "params.yaml") -> Params:
    """Read and validate the whole params file; raises :class:`ConfigError` on any mismatch."""
    return parse(Params, read_yaml(Path(path)))
