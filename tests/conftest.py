"""Shared fixtures of the test suite.

* ``cabinet`` (session): the procedural test cabinet (have.sim.fixtures.write_cabinet: a revolute
  door closed at its lower limit and a prismatic drawer), written once; treat it as read-only.

* ``tiny_models`` (session): a models root laid out like the pipeline's ``models/`` for task
  ``"fullset"``, holding TINY random-init checkpoints of every model kind, written by the real
  writers: ``generator/fullset/checkpoint.pt``, ``cond_generator/fullset/checkpoint.pt``,
  ``flowbot3d/fullset/checkpoint.pt`` (have.train.loop.train, one epoch on the toy dataset, so
  the exact training-checkpoint format) and ``verifier/fullset/<variant>/model.pt`` for every
  variant of have.models.verifier.PRESETS (have.models.verifier.save_verifier, with
  ``extra`` {"points": TINY_VERIFIER_POINTS, "max_history": TINY_VERIFIER_HISTORY} as
  stages/train_verifier.py records them). Returns the root Path; open it with
  ``ModelStore(tiny_models, "fullset")``.
* ``tiny_objects`` (session): a list of real ArticulatedObjects - a procedural storage
  cabinet (index 0) and one multimodal door variant (index 1) - written to a temp folder.
* ``tiny_verifier_inputs``: the {"points", "max_history"} recorded in every tiny model.pt.
* ``tiny_env_cfg``: a small EnvConfig (256 points, 96 px) for fast episodes.
* ``tiny_cfg``: a PolicyConfig with samples 3, top_k 3 and default PolicyParams (device cpu).

Model sizes follow tests/test_pipeline.py's TINY (points 32, encoder tiny, hidden 16, ...).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import torch

TASK = "fullset"
TINY_POINTS = 32  # generator-type models' cfg.points
TINY_VERIFIER_POINTS = 32  # what the tiny verifiers "were trained on" (model.pt extra)
TINY_VERIFIER_HISTORY = 3


def _train_one_epoch(model, path: Path, max_history: int = 0) -> None:
    from have.train.loop import TrainConfig, train
    from have.train.toy import ToyFlowDataset

    cfg = TrainConfig(seed=0, epochs=1, batch_size=4, lr=1e-3, weight_decay=1e-5, grad_clip=1.0, val_every=1,
                      wta_k=0, threads=1)
    train(model, ToyFlowDataset(4, TINY_POINTS, 0, max_history=max_history), None, cfg, path)


def _tiny_verifier_base():
    from have.models.verifier import VerifierConfig

    return VerifierConfig(d_model=16, heads=2, layers=1, ffn=16, pn_ratios=(0.25,), pn_radii=(0.3,), pn_k=(8,),
                          pn_sa_mlps=((16, 16),), pn_global_mlp=(16, 32))


# the capacity presets at a tiny scale (each keeps its own shape: fewer / more heads and layers)
_TINY_CAPACITY = {"small": {"d_model": 8, "heads": 2, "layers": 1, "ffn": 8},
                  "big": {"d_model": 32, "heads": 4, "layers": 2, "ffn": 32}}


@pytest.fixture(scope="session")
def cabinet(tmp_path_factory):
    from have.sim.fixtures import write_cabinet

    return write_cabinet(tmp_path_factory.mktemp("cabinet"))


@pytest.fixture(scope="session")
def tiny_models(tmp_path_factory) -> Path:
    from have.models.cond_generator import CondFlowGenerator
    from have.models.configs import CondGeneratorConfig, FlowBot3DConfig, GeneratorConfig
    from have.models.flowbot3d import FlowBot3D
    from have.models.generator import FlowGenerator
    from have.models.verifier import PRESETS, build_verifier, save_verifier, variant_config

    root = tmp_path_factory.mktemp("models")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        gen = dict(points=TINY_POINTS, encoder="tiny", feat_dim=16, hidden=16, depth=1, heads=2, sample_steps=3)
        torch.manual_seed(0)
        _train_one_epoch(FlowGenerator(GeneratorConfig(**gen)), root / "generator" / TASK / "checkpoint.pt")
        torch.manual_seed(1)
        cond = CondGeneratorConfig(**gen, hist_encoder="tiny", hist_dim=8, hist_layers=1, hist_heads=2, hist_ff=16,
                                   history_len=2)
        _train_one_epoch(CondFlowGenerator(cond), root / "cond_generator" / TASK / "checkpoint.pt", max_history=2)
        torch.manual_seed(2)
        _train_one_epoch(FlowBot3D(FlowBot3DConfig(points=TINY_POINTS, encoder="tiny", feat_dim=16)),
                         root / "flowbot3d" / TASK / "checkpoint.pt")
        base = _tiny_verifier_base()
        for i, variant in enumerate(PRESETS):
            cfg = variant_config(variant, base)
            if variant in _TINY_CAPACITY:
                cfg = dataclasses.replace(cfg, **_TINY_CAPACITY[variant])
            torch.manual_seed(10 + i)
            model = build_verifier(cfg).eval()
            save_verifier(model, cfg, root / "verifier" / TASK / variant / "model.pt",
                            extra={"epoch": 1, "val_loss": math.nan, "points": TINY_VERIFIER_POINTS,
                                   "max_history": TINY_VERIFIER_HISTORY})
    finally:
        torch.set_num_threads(threads)
    return root


@pytest.fixture(scope="session")
def tiny_objects(tmp_path_factory) -> list:
    from have.sim.doors import build_door_variants, sample_door_geometry
    from have.sim.procedural import generate_object

    d = tmp_path_factory.mktemp("objects")
    cabinet = generate_object("storage_furniture", 0, d / "storage_furniture_0" / "mobility.urdf",
                              "storage_furniture_0")
    doors = build_door_variants(sample_door_geometry(np.random.default_rng(0)), "door_g0", d / "doors")
    return [cabinet, doors[0]]


@pytest.fixture(scope="session")
def tiny_verifier_inputs() -> dict:
    return {"points": TINY_VERIFIER_POINTS, "max_history": TINY_VERIFIER_HISTORY}


@pytest.fixture
def tiny_env_cfg():
    from have.sim.articulated import EnvConfig

    return EnvConfig(points=256, image_size=96, top_k=3)


@pytest.fixture
def tiny_cfg():
    from have.eval.policies import PolicyConfig, PolicyParams

    return PolicyConfig(samples=3, top_k=3, params=PolicyParams(device="cpu"))


@pytest.fixture
def one_thread():
    """Torch on one thread for the test: tiny tensors gain nothing from a second thread, and on a
    shared 2-core machine a second thread that waits for a busy core slows the run several-fold
    (the evaluation's workers run one thread each too)."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
