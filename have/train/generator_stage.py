"""The library side of the generator-type training stages (``train_generator@{task}``,
``train_cond_generator@{task}``, ``train_flowbot3d@{task}``; one script, stages/train_generator.py).

* :func:`build`: the model and datasets of one model type (params.yaml section ``<model>``).
* Resume rule: next to the checkpoint, ``<ckpt>.json`` records what it was trained with
  (:func:`fingerprint`: model config, the optimisation settings that change the result, the data
  settings, a digest of the training shards and :func:`model_code_digest` of the training code). A run
  whose record matches resumes (a killed run, or more epochs); any other starts over
  (:func:`prepare_checkpoint` deletes the old checkpoint, saying why).
* :func:`evaluate` / :func:`stage_metrics`: the measurements after training (have.train.generator_eval)
  and the stage's metrics record.
* :func:`distributed`: rank handling under ``torchrun --nproc_per_node N`` (have.train.loop's own
  process-group setup): every rank trains (DDP), rank 0 alone prepares the checkpoint, evaluates,
  writes the outputs and logs to MLflow; the others wait at a barrier and exit.
"""

from __future__ import annotations

import hashlib
import json
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Literal, Sequence

import torch
import torch.distributed as dist
from torch import nn
from torch.utils.data import Dataset

from have.models.registry import MODELS, build_model
from have.parsing import to_dict
from have.io import write_json

__all__ = ["MODELS", "NEUTRAL_TRAIN", "GeneratorSetup", "build", "model_code_digest", "fingerprint",
           "prepare_checkpoint", "evaluate", "stage_metrics", "Ranks", "distributed"]

# TrainConfig fields that do not change the trained weights (a changed one keeps the checkpoint).
NEUTRAL_TRAIN = ("epochs", "val_every", "wta_k", "val_examples", "ckpt_every", "num_workers", "device", "threads")
# The code that determines the trained weights, relative to the `have` package (this module seeds
# the initial weights, so it is part of it).
_DIGEST_FILES = ("models/configs.py", "models/action_field.py", "models/generator.py", "models/cond_generator.py",
                 "models/flowbot3d.py", "models/registry.py")
_DIGEST_TAIL = ("train/loop.py", "train/config.py", "train/generator_stage.py", "data/datasets.py", "models/batch.py")  # after nn/*.py (the record's order)


@dataclass(frozen=True)
class GeneratorSetup:
    """What one training run works on."""

    model: nn.Module  # freshly initialised (torch's global RNG: the same weights in every process)
    train_base: Dataset  # the train split, one pass (its reader's shards enter the record)
    train: Dataset  # the train split repeated (whole passes) to >= data.min_epoch_examples: one epoch
    test: Dataset  # the test split: validation loss and the evaluation after training


def build(model_name: str, section: Any, data_dir: Path) -> GeneratorSetup:
    """Model and datasets of ``model_name`` (one of :data:`MODELS`) from its params section.
    ``data_dir`` holds generator shards (verifier shards for ``cond_generator``)."""
    from have.data.datasets import CondGeneratorDataset, GeneratorDataset
    from have.executor import derive_seed
    from have.train.generator_eval import RepeatDataset

    # The initial weights come from torch's global stream: seed it, so a fresh run is reproducible.
    torch.manual_seed(derive_seed(section.train.seed, "init", model_name))
    model = build_model(model_name, section.model)
    if MODELS[model_name].history:
        h = section.model.history_len or None
        train_base = CondGeneratorDataset(data_dir, "train", section.data.history_prefixes, max_history=h)
        test = CondGeneratorDataset(data_dir, "test", section.data.history_prefixes, max_history=h)
    else:
        train_base, test = GeneratorDataset(data_dir, "train"), GeneratorDataset(data_dir, "test")
    return GeneratorSetup(model, train_base, RepeatDataset.at_least(train_base, section.data.min_epoch_examples), test)


def model_code_digest(root: Path | None = None) -> str:
    """SHA-256 of the code that determines the trained weights: models, nn blocks, the training
    loop, datasets, under ``root`` (default: the installed ``have`` package). Missing files are
    skipped; each file enters with its path relative to ``root``."""
    if root is None:
        import have

        root = Path(have.__file__).resolve().parent
    files = [root / f for f in _DIGEST_FILES] + sorted((root / "nn").glob("*.py")) + [root / f for f in _DIGEST_TAIL]
    h = hashlib.sha256()
    for f in files:
        if f.is_file():
            h.update(f"{f.relative_to(root)}\0".encode() + f.read_bytes())
    return h.hexdigest()


def fingerprint(model: nn.Module, section: Any, train_base: Any) -> dict:
    """The checkpoint record: what the trained weights depend on (see the module doc).
    ``train_base``: a dataset of :mod:`have.data.datasets` (its ``reader`` hashes the shards)."""
    tcfg = {k: v for k, v in to_dict(section.train).items() if k not in NEUTRAL_TRAIN}
    return {"model_class": type(model).__name__, "model": model.config_dict(), "train": tcfg,
            "data": to_dict(section.data), "train_shards_sha256": train_base.reader.content_sha256(), "train_examples": len(train_base),
            "code_sha256": model_code_digest()}


def prepare_checkpoint(ckpt: Path, fp: dict) -> Literal["resume", "fresh"]:
    """Keep a checkpoint whose record (``ckpt`` with suffix ``.json``) equals ``fp``: "resume".
    Otherwise delete the checkpoint (printing which record fields differ), write ``fp`` as the
    new record: "fresh". Call on one process only (rank 0)."""
    rec = ckpt.with_suffix(".json")
    if ckpt.exists():
        old = json.loads(rec.read_text()) if rec.exists() else None
        if old == fp:
            return "resume"
        diff = sorted(k for k in fp if old is None or old.get(k) != fp.get(k))
        print(f"{ckpt}: trained with other settings ({', '.join(diff) or 'no record'}); starting over")
        ckpt.unlink()
    write_json(rec, fp)
    return "fresh"


def evaluate(model: nn.Module, test: Dataset, test_objects: Sequence, section: Any, env: Any,
             device: torch.device) -> dict[str, Any]:
    """The measurements after training (have.train.generator_eval, settings ``section.eval``):
    ``wta`` (WTA cosine error vs K on the test split), ``success`` (one-step success of one sample
    on ``test_objects``) and ``door_modes`` (coverage on the handle-less doors among them; None
    without doors or with ``eval.mode_samples`` 0)."""
    from have.train import generator_eval as E

    ev = section.eval
    wta = E.wta_curve(model, test, ev.wta_ks, ev.wta_examples, ev.seed, ev.batch_size, device)
    success = E.one_step_success(E.model_policy(model, env.top_k, device, {"largest": env.largest_flow, "direction": env.action_dir}), test_objects, env,
                                 ev.success_trials, ev.seed)
    doors = [o for o in test_objects if o.source == "door"]
    modes = (E.door_mode_coverage(model, doors, env, ev.mode_samples, ev.seed, ev.min_mode_fraction, device)
             if doors and ev.mode_samples else None)
    return {"wta": wta, "success": success, "door_modes": modes}


def stage_metrics(model_name: str, task: str, checkpoint: str, history: list[dict], setup: GeneratorSetup,
                  evaluation: dict[str, Any], epochs_run: int, train_s: float, eval_s: float) -> dict[str, Any]:
    """The stage's metrics record (without ``wall_time_s``, which the stage adds last)."""
    last = history[-1] if history else {}
    curve = evaluation["wta"]["wta_cos_err"]
    success = evaluation["success"]
    metrics = {
        "model": model_name, "task": task, "checkpoint": checkpoint,
        "epochs": len(history), "train_examples": len(setup.train_base), "epoch_examples": len(setup.train),
        "test_examples": len(setup.test),
        "train_loss": last.get("train_loss"), "val_loss": last.get("val_loss"),
        "wta_cos_err": {str(k): v for k, v in curve.items()},
        "wta_gain": curve[min(curve)] - curve[max(curve)],  # error drop from K_min to K_max samples
        "per_sample_cos_err": evaluation["wta"]["per_sample_cos_err"],
        "one_step_success": success["success_rate"],
        "one_step_mean_progress": success["mean_progress"],
        "one_step_trials": success["trials"],
        "one_step_success_per_category": success["per_category"],
        "epochs_run": epochs_run, "train_s": train_s, "eval_s": eval_s,
        "train_s_all_epochs": sum(float(r.get("time_s", 0.0)) for r in history),  # incl. epochs before a resume
    }
    if evaluation["door_modes"] is not None:
        metrics["door_modes"] = evaluation["door_modes"]
    return metrics


@dataclass(frozen=True)
class Ranks:
    """This process's place under torchrun (rank 0 of 1 in a plain run)."""

    rank: int  # global rank (torchrun's RANK)
    world: int  # number of processes (WORLD_SIZE)

    @property
    def is_main(self) -> bool:
        """Whether this process does the single-process work: records, evaluation, outputs, MLflow."""
        return self.rank == 0

    def barrier(self) -> None:
        """Wait for every rank (a no-op in a plain run)."""
        if self.world > 1:
            dist.barrier()


@contextmanager
def distributed(device: str = "auto") -> Iterator[Ranks]:
    """Join torchrun's process group for a whole stage (have.train.loop's setup: gloo on CPU, nccl
    on CUDA; ``device`` as ``TrainConfig.device``), so that the stage can synchronise around
    :func:`have.train.loop.train`, which then reuses the group. On a normal exit every rank meets
    at a final barrier (the others wait while rank 0 evaluates); the group is destroyed on exit.
    Without ``WORLD_SIZE > 1`` nothing is initialised: rank 0 of 1."""
    from have.train.loop import _setup_dist

    d, _ = _setup_dist(device)
    ranks = Ranks(d.rank, d.world)
    try:
        yield ranks
        ranks.barrier()
    finally:
        if d.owns_group and dist.is_initialized():
            dist.destroy_process_group()
