"""The work of stage ``train_verifier@{task}``: every verifier variant of a task, trained in parallel.

Each variant is one :class:`VariantJob`, run by :func:`train_variant` in an executor worker (one
torch thread each, so two variants train at once on two cores; ``executor`` params). A job is the
whole former per-variant stage: the train split's trajectories are split (``verifier.train.seed``,
``val_fraction``) into training and validation parts; AdamW with early stopping on the
validation loss (:func:`have.train.verifier_train.train_with_early_stopping`); ``checkpoint.pt``
(last epoch, the resume point of a killed run) and ``model.pt`` (the best epoch's verifier) in the
variant's own folder; its metrics on the validation part and the test split
(:mod:`have.train.verifier_eval`); its per-epoch history CSV; its own MLflow run
(``train_verifier@{task}-{variant}``). A job is a pure function of its inputs, so the result does
not depend on the worker count.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from have.models.verifier import VerifierConfig, build_verifier, load_verifier
from have.tracking import stage_run
from have.train.loop import train_seed, write_history_csv
from have.train.verifier_eval import evaluate_verifier
from have.train.verifier_train import (PreparedVerifierData, VerifierTrainConfig, VerifierTrainModule, split_indices,
                                       train_with_early_stopping)

__all__ = ["VariantJob", "train_variant", "by_cost"]

# relative cost of a variant's training step (measured: big ~3x, the rest about equal); the
# longest jobs start first so that the last one to finish is a short one
_COST = {"big": 3.0, "pcd_as_result": 1.3}


@dataclass(frozen=True)
class VariantJob:
    """One variant's training (picklable: it crosses to an executor worker)."""

    task: str  # asset task whose verifier data is trained on
    variant: str  # verifier variant name (have.models.verifier.PRESETS)
    model: VerifierConfig  # the variant's architecture (variant_config of verifier.model)
    train: VerifierTrainConfig  # the task's training settings (verifier.train with its overrides)
    data: str  # the task's verifier shard folder
    out: str  # the variant's folder: checkpoint.pt (last epoch) and model.pt (best epoch)
    history: str  # the variant's per-epoch CSV
    run_name: str = ""  # its MLflow run's name; "" = the pipeline's (train_verifier@<task>-<variant>)

    @property
    def stage(self) -> str:
        return self.run_name or f"train_verifier@{self.task}-{self.variant}"


def by_cost(variants: list[str]) -> list[str]:
    """``variants`` ordered most expensive first (stable among equals)."""
    return sorted(variants, key=lambda v: -_COST.get(v, 1.0))


def _clean_json(x: Any) -> Any:
    """NaN / inf -> None (strict JSON), recursively."""
    if isinstance(x, dict):
        return {k: _clean_json(v) for k, v in x.items()}
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def train_variant(job: VariantJob) -> dict[str, Any]:
    """Train, evaluate and record one variant (module doc); returns its metrics (plain data)."""
    t_start = time.perf_counter()
    tc = job.train
    out = Path(job.out)
    with stage_run(job.stage, {"verifier": {"model": job.model, "train": tc}, "task": job.task,
                               "variant": job.variant}) as run:
        torch.set_num_threads(tc.threads)
        t0 = time.perf_counter()
        data = PreparedVerifierData.load_splits(job.data, ("train", "test"), points=tc.points,
                                                max_history=tc.max_history, seed=tc.seed)
        full, test = data["train"], data["test"]
        tr_idx, val_idx = split_indices(len(full), tc.val_fraction, tc.seed)
        train_ds, val_ds = full.view(tr_idx, proposals=tc.proposals), full.view(val_idx, proposals=0)
        load_s = time.perf_counter() - t0
        if len(train_ds) == 0 or len(val_ds) == 0:
            raise ValueError(f"{job.stage}: too few train-split trajectories in {job.data} ({len(full)})")

        torch.manual_seed(train_seed(tc.seed, 17))
        verifier = build_verifier(job.model)
        # the data's hash too: a checkpoint trained on other data (e.g. rebuilt shards) is started over
        fingerprint = {"task": job.task, "model": job.model.to_dict(), "data_sha256": full.data_sha256,
                       "data": {k: getattr(tc, k) for k in ("points", "max_history", "proposals", "val_fraction",
                                                            "steps_per_epoch", "patience", "min_delta")}}
        module = VerifierTrainModule(verifier, fingerprint)
        out.mkdir(parents=True, exist_ok=True)
        t1 = time.perf_counter()
        history, info = train_with_early_stopping(
            module, train_ds, val_ds, tc, out / "checkpoint.pt", out / "model.pt",
            log_fn=lambda r: run.log_metrics({k: v for k, v in r.items() if k != "epoch"}, step=int(r["epoch"])))
        train_s = time.perf_counter() - t1

        t2 = time.perf_counter()
        device = "cuda" if tc.device != "cpu" and torch.cuda.is_available() else "cpu"
        best = load_verifier(out / "model.pt", map_location=device)
        val_m = evaluate_verifier(best, val_ds, tc.batch_size, device)
        test_m = evaluate_verifier(best, test, tc.batch_size, device)
        eval_s = time.perf_counter() - t2
        per_epoch = min(len(train_ds), tc.steps_per_epoch * tc.batch_size or len(train_ds))
        metrics = _clean_json({
            "task": job.task,
            "variant": job.variant,
            "train": {**info, "steps": info["epochs_run"] * math.ceil(per_epoch / tc.batch_size),
                      "train_trajectories": len(train_ds), "val_trajectories": len(val_ds),
                      "test_trajectories": len(test), "parameters": sum(p.numel() for p in verifier.parameters()),
                      "load_s": load_s, "train_s": train_s, "eval_s": eval_s,
                      "final_train_loss": history[-1].get("train_loss") if history else None},
            "val": val_m,
            "test": test_m,
            "wall_time_s": time.perf_counter() - t_start,
        })
        write_history_csv(history, job.history)
        run.log_metrics({k: v for k, v in metrics.items() if k not in ("task", "variant")})
    t = test_m["failure"]
    print(f"[{job.stage}] best epoch {info['best_epoch']}/{info['epochs_run']} (val loss {info['best_val_loss']:.4f}); "
          f"test, history with a failure: top-1 {t['top1']:.3f} (near-best {t['top1_near']:.3f}; {t['informative']} sets), "
          f"pairwise {t['pairwise']:.3f} ({t['pairs']} pairs); train {train_s:.1f} s, "
          f"total {time.perf_counter() - t_start:.1f} s", flush=True)
    return metrics
