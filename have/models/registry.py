"""The registry of generator-type models: what configures each kind, how it is built and loaded.

A kind's name is also its params.yaml section (``generator``, ``cond_generator``, ``flowbot3d``),
its folder under ``models/`` and its training stage (``train_<kind>@<task>``, stages/train_generator.py).
The training stage builds models through :func:`build_model`, the evaluation's
:class:`have.eval.model_store.ModelStore` loads them through :func:`load_model`, and every list of
these kinds derives from :data:`MODELS`. Adding a generator-type model is one entry here plus its module.

The verifier is registered by variant instead (:data:`have.models.configs.PRESETS`, built by
:func:`have.models.verifier.build_verifier`): it is not imported here, so that the generator
trainings do not depend on the verifier's code (a verifier change re-runs no generator stage).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import torch.nn as nn

from have.models.cond_generator import CondFlowGenerator
from have.models.configs import CondGeneratorConfig, FlowBot3DConfig, GeneratorConfig
from have.models.flowbot3d import FlowBot3D
from have.models.generator import FlowGenerator

__all__ = ["ModelKind", "MODELS", "build_model", "load_model"]


@dataclass(frozen=True)
class ModelKind:
    """One entry of the registry."""

    config: type  # the dataclass of its params section's ``model`` (have.models.configs)
    build: Callable[[Any], nn.Module]  # config -> an untrained model
    load: Callable[[Path, Any], nn.Module]  # (checkpoint path, map_location) -> the trained model, eval mode
    checkpoint: str  # the file its stage writes: models/<kind>/<task>/<file>
    history: bool  # trained on verifier shards with histories (else on generator shards)
    role: str  # what evaluation uses it for


MODELS: dict[str, ModelKind] = {
    "generator": ModelKind(GeneratorConfig, FlowGenerator, FlowGenerator.from_checkpoint, "checkpoint.pt", False,
                           "HAVE's proposals, Generator Only, the oracles and every ablation"),
    "cond_generator": ModelKind(CondGeneratorConfig, CondFlowGenerator, CondFlowGenerator.from_checkpoint,
                                "checkpoint.pt", True, "Conditional Diffusion, FlowBotHD, HAVE + Cond"),
    "flowbot3d": ModelKind(FlowBot3DConfig, FlowBot3D, FlowBot3D.from_checkpoint, "checkpoint.pt", False,
                           "the FlowBot3D regressor"),
}


def _kind(name: str) -> ModelKind:
    if name not in MODELS:
        raise ValueError(f"unknown model kind {name!r}; valid: {', '.join(MODELS)}, verifier")
    return MODELS[name]


def build_model(name: str, cfg: Any) -> nn.Module:
    """An untrained model of kind ``name`` from its config (a :attr:`ModelKind.config`)."""
    kind = _kind(name)
    if not isinstance(cfg, kind.config):
        raise TypeError(f"{name} is built from a {kind.config.__name__}, got {type(cfg).__name__}")
    return kind.build(cfg)


def load_model(name: str, path: str | Path, map_location: Any = "cpu") -> nn.Module:
    """The trained model of kind ``name`` in the checkpoint file ``path``, in eval mode."""
    return _kind(name).load(Path(path), map_location).eval()
