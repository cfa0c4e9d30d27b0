"""A reusable training loop for every model of the pipeline (generators, FlowBot3D, verifiers).

The model contract:

* ``model.loss(batch) -> (loss, parts)``: a scalar loss and a dict of detached scalar parts
  (logged as ``train_<part>`` / ``val_<part>``);
* optional ``model.validation_metrics(batch, k, generator) -> {name: (B,) tensor}``: per-example
  values averaged over the validation set (NaN entries skipped), e.g. the winner-take-all cosine
  error over ``wta_k`` samples;
* optional ``model.config_dict()``: the model's config as plain data, stored in the checkpoint.

Batches are whatever the DataLoader yields (dicts of tensors here); tensors are moved to the
device recursively. The collate function is ``dataset.collate_fn`` when the dataset has one.

What ``train`` guarantees:

* AdamW(lr, weight_decay), fused, optional gradient-norm clipping.
* Determinism: the shuffling order and the model's random draws (diffusion t / noise, history
  dropout) of epoch e come from seeds derived from (seed, e, rank), so a run resumed at epoch e
  is bit-for-bit the run that never stopped (on one machine, same thread count).
* Checkpoints: a plain dict (tensors, numbers, strings, lists, dicts) saved atomically
  (temporary file + rename) every ``ckpt_every`` epochs and at the end, loadable with
  ``torch.load(path, weights_only=True)``; ``train`` resumes from ``ckpt_path`` when it exists
  (model, optimizer, epoch, history).
* Distributed: when ``WORLD_SIZE > 1`` (``torchrun --nproc_per_node N``) the process group is
  initialised (gloo on CPU, nccl on CUDA), the model is wrapped in DDP, each rank reads its
  DistributedSampler shard of the global batch ``batch_size``, only rank 0 validates and writes
  checkpoints, and every rank returns the same history. No code change between the two modes.
"""

from __future__ import annotations

import math
import os
import sys
import random
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
import torch
import torch.distributed as dist
import torch.nn as nn
from torch.utils.data import DataLoader, Dataset, DistributedSampler, RandomSampler, SequentialSampler, Subset

from have.io import atomic_path, read_torch, write_torch
from have.parsing import to_dict
from have.train.config import TrainConfig

__all__ = ["TrainConfig", "NonFiniteLoss", "train", "load_training_checkpoint", "write_history_csv", "to_device", "train_seed",
           "CHECKPOINT_FORMAT"]

CHECKPOINT_FORMAT = 1


def train_seed(*keys: int) -> int:
    """A 63-bit seed of training randomness (initialisation, splits, shuffles) from integer keys
    (numpy SeedSequence: independent streams per key tuple). Data and episode seeds come from
    :func:`have.executor.derive_seed`."""
    return int(np.random.SeedSequence([int(k) for k in keys]).generate_state(2, np.uint64)[0] >> np.uint64(1))


def to_device(x: Any, device: torch.device) -> Any:
    """Move tensors inside dicts / lists / tuples / dataclass-like objects with ``.to``."""
    if isinstance(x, torch.Tensor):
        return x.to(device, non_blocking=True)
    if isinstance(x, Mapping):
        return {k: to_device(v, device) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return type(x)(to_device(v, device) for v in x)
    if hasattr(x, "to") and callable(x.to):
        return x.to(device)
    return x


def load_training_checkpoint(path: str | Path, map_location: Any = "cpu") -> dict:
    """Read a checkpoint written by :func:`train` (``weights_only=True``)."""
    return read_torch(path, map_location)


class _LossModule(nn.Module):
    """forward(batch) = model.loss(batch): DDP only synchronises gradients through forward()."""

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model

    def forward(self, batch):
        return self.model.loss(batch)


@dataclass
class _Dist:
    rank: int = 0
    world: int = 1
    local_rank: int = 0
    local_world: int = 1
    owns_group: bool = False

    @property
    def active(self) -> bool:
        return self.world > 1


def _setup_dist(device_pref: str) -> tuple[_Dist, torch.device]:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    use_cuda = torch.cuda.is_available() and device_pref in ("auto", "cuda")
    if device_pref == "cuda" and not torch.cuda.is_available():
        raise RuntimeError("device: cuda requested but CUDA is not available")
    if world <= 1:
        return _Dist(), torch.device("cuda" if use_cuda else "cpu")
    d = _Dist(rank=int(os.environ["RANK"]), world=world, local_rank=int(os.environ.get("LOCAL_RANK", "0")),
              local_world=int(os.environ.get("LOCAL_WORLD_SIZE", str(world))))
    if use_cuda:
        torch.cuda.set_device(d.local_rank)
        device = torch.device("cuda", d.local_rank)
    else:
        device = torch.device("cpu")
    if not dist.is_initialized():
        dist.init_process_group("nccl" if use_cuda else "gloo")
        d.owns_group = True
    return d, device


def _seed_all(seed: int) -> None:
    torch.manual_seed(seed)
    random.seed(seed)
    np.random.seed(seed % 2**32)


def _loader(ds: Dataset | DataLoader, batch: int, cfg: TrainConfig, d: _Dist, epoch: int, train: bool) -> DataLoader:
    if isinstance(ds, DataLoader):
        return ds
    collate = getattr(ds, "collate_fn", None)
    if d.active and train:
        sampler = DistributedSampler(ds, num_replicas=d.world, rank=d.rank, shuffle=True, seed=cfg.seed)
        sampler.set_epoch(epoch)
    elif train:
        sampler = RandomSampler(ds, generator=torch.Generator().manual_seed(train_seed(cfg.seed, epoch, 1)))
    else:
        sampler = SequentialSampler(ds)
    return DataLoader(ds, batch_size=batch, sampler=sampler, num_workers=cfg.num_workers, collate_fn=collate,
                      generator=torch.Generator().manual_seed(train_seed(cfg.seed, epoch, 2, d.rank)))


def _num(x: Any) -> float:
    return float(x.detach().item()) if isinstance(x, torch.Tensor) else float(x)


def _batch_len(batch: Any) -> int:
    if isinstance(batch, Mapping):
        for v in batch.values():
            if isinstance(v, torch.Tensor) and v.ndim > 0:
                return int(v.shape[0])
    if isinstance(batch, (list, tuple)) and batch and isinstance(batch[0], torch.Tensor):
        return int(batch[0].shape[0])
    for name in ("points",):
        v = getattr(batch, name, None)
        if isinstance(v, torch.Tensor):
            return int(v.shape[0])
    return 1


@torch.no_grad()
def _validate(model: nn.Module, val_ds, cfg: TrainConfig, device: torch.device, batch: int, d: _Dist,
              epoch: int) -> dict[str, float]:
    """Example-weighted mean val loss and parts, and the per-example validation metrics. The
    random draws use a fixed seed (comparable across epochs) inside fork_rng, so validating
    does not change the training stream."""
    model.eval()
    sums: dict[str, float] = {}
    n_total = 0
    metric_vals: dict[str, list[float]] = {}
    devices = [device.index or 0] if device.type == "cuda" else []
    if not isinstance(val_ds, DataLoader) and 0 < cfg.val_examples < len(val_ds):
        idx = torch.linspace(0, len(val_ds) - 1, cfg.val_examples, dtype=torch.float64).round().long().unique()
        collate = getattr(val_ds, "collate_fn", None)
        val_ds = Subset(val_ds, idx.tolist())
        if collate is not None:
            val_ds.collate_fn = collate  # type: ignore[attr-defined]
    with torch.random.fork_rng(devices=devices):
        _seed_all(train_seed(cfg.seed, 0, 3))
        gen = torch.Generator(device=device).manual_seed(train_seed(cfg.seed, 0, 4))
        for b in _loader(val_ds, batch, cfg, _Dist(), epoch, train=False):
            b = to_device(b, device)
            n = _batch_len(b)
            loss, parts = model.loss(b)
            sums["loss"] = sums.get("loss", 0.0) + _num(loss) * n
            for k, v in parts.items():
                sums[k] = sums.get(k, 0.0) + _num(v) * n
            n_total += n
            if cfg.wta_k > 0 and hasattr(model, "validation_metrics"):
                for k, v in model.validation_metrics(b, cfg.wta_k, gen).items():
                    metric_vals.setdefault(k, []).extend(float(x) for x in v.reshape(-1).tolist())
    model.train()
    out = {f"val_{k}": v / max(n_total, 1) for k, v in sums.items()}
    for k, vals in metric_vals.items():
        finite = [x for x in vals if math.isfinite(x)]
        if finite:
            out[f"val_{k}"] = sum(finite) / len(finite)
    return out


def _save(path: Path, model: nn.Module, opt: torch.optim.Optimizer, epoch: int, history: list, cfg: TrainConfig,
          d: _Dist) -> None:

    ckpt = {
        "format": CHECKPOINT_FORMAT,
        "model_class": type(model).__name__,
        "model_config": model.config_dict() if hasattr(model, "config_dict") else {},
        "train_config": to_dict(cfg),
        "model": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "optimizer": opt.state_dict(),
        "epoch": int(epoch),
        # no wall times: the same training then writes the same bytes, and DVC re-runs nothing downstream
        "history": [{k: v for k, v in r.items() if k != "time_s"} for r in history],
        "world_size": int(d.world),
    }
    write_torch(path, _interned(ckpt))


def _interned(x: Any) -> Any:
    """``x`` with every string interned. Pickle shares a string by object identity, and a resumed
    run holds strings read back from its checkpoint (history keys, optimiser settings) where a run
    that never stopped holds the ones it built: interned, both write the same bytes."""
    if isinstance(x, str):
        return sys.intern(x)
    if isinstance(x, dict):
        return {_interned(k): _interned(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return type(x)(_interned(v) for v in x)
    return x


def train(model: nn.Module, train_ds: Dataset | DataLoader, val_ds: Dataset | DataLoader | None,
          cfg: TrainConfig, ckpt_path: str | Path, log_fn: Callable[[dict], None] | None = None) -> list[dict]:
    """Train ``model`` for ``cfg.epochs`` epochs (resuming from ``ckpt_path`` if it exists).

    Returns the per-epoch history, one dict per epoch: ``epoch`` (1-based), ``train_loss``,
    ``train_<part>``, ``val_loss`` / ``val_<part>`` / ``val_<metric>`` on validated epochs,
    ``lr``, ``time_s`` (wall time of the epoch). ``log_fn(record)`` is called on rank 0 after
    every epoch (e.g. MLflow ``log_metrics(step=epoch)``); the history of a resumed run
    includes the epochs before the resume (from the checkpoint).
    """
    d, device = _setup_dist(cfg.device)
    threads = torch.get_num_threads()
    try:
        return _train(model, train_ds, val_ds, cfg, Path(ckpt_path), log_fn, d, device)
    finally:
        torch.set_num_threads(threads)  # the caller's setting is restored
        if d.owns_group and dist.is_initialized():
            dist.destroy_process_group()


def _train(model, train_ds, val_ds, cfg: TrainConfig, ckpt_path: Path, log_fn, d: _Dist, device) -> list[dict]:
    if cfg.threads > 0:
        torch.set_num_threads(cfg.threads)
    elif d.active and device.type == "cpu":
        torch.set_num_threads(max(1, (os.cpu_count() or 1) // d.local_world))
    model.to(device)
    # fused: one kernel for every parameter, ~5x cheaper than the per-parameter loop on CPU
    # (benchmarks/bench_verifier_train.py); float32 parameters on CPU and CUDA support it
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay, fused=True)
    start, history = _resume(ckpt_path, model, opt, device)
    if start >= cfg.epochs:
        return history
    wrapped = _wrap(model, d, device)
    per_rank = max(1, cfg.batch_size // d.world)
    if d.active and cfg.batch_size % d.world:
        raise ValueError(f"batch_size {cfg.batch_size} is not divisible by the world size {d.world}")

    for epoch in range(start, cfg.epochs):
        t0 = time.perf_counter()
        try:
            means = _train_epoch(model, wrapped, opt, train_ds, cfg, d, device, epoch, per_rank)
        except NonFiniteLoss as e:  # before the step that would spoil the weights: the checkpoint stays good
            kept = f"the last good checkpoint is kept: {ckpt_path}" if ckpt_path.exists() else \
                "no checkpoint was written before it"
            raise NonFiniteLoss(f"{e}; training stopped, {kept}") from None
        record: dict[str, Any] = {"epoch": epoch + 1, **{f"train_{k}": v for k, v in means.items()}}
        last = epoch + 1 == cfg.epochs
        if val_ds is not None and cfg.val_every > 0 and ((epoch + 1) % cfg.val_every == 0 or last):
            val = [_validate(model, val_ds, cfg, device, per_rank * d.world, d, epoch) if d.rank == 0 else None]
            if d.active:
                dist.broadcast_object_list(val, src=0)
            record.update(val[0])
        record["lr"] = float(opt.param_groups[0]["lr"])
        record["time_s"] = time.perf_counter() - t0
        history.append(record)
        if d.rank == 0:
            if (epoch + 1) % cfg.ckpt_every == 0 or last:
                _save(ckpt_path, model, opt, epoch + 1, history, cfg, d)
            if log_fn is not None:
                log_fn(dict(record))
        if d.active:
            dist.barrier()
    return history


def _resume(ckpt_path: Path, model: nn.Module, opt, device) -> tuple[int, list[dict]]:
    """(epochs done, history) of the checkpoint at ``ckpt_path``, whose weights and optimiser
    state are loaded; (0, []) without one. A checkpoint of another model or config is refused."""
    if not ckpt_path.exists():
        return 0, []
    ck = load_training_checkpoint(ckpt_path, map_location=device)
    if ck.get("model_class") not in (None, type(model).__name__):
        raise ValueError(f"{ckpt_path} holds a {ck['model_class']}, not a {type(model).__name__}")
    if hasattr(model, "config_dict") and ck.get("model_config") and ck["model_config"] != model.config_dict():
        diff = sorted(k for k in set(ck["model_config"]) | set(model.config_dict())
                      if ck["model_config"].get(k) != model.config_dict().get(k))
        raise ValueError(f"{ckpt_path} was trained with another model config (differs in {', '.join(diff)}); "
                         "delete it to start over")
    model.load_state_dict(ck["model"])
    opt.load_state_dict(ck["optimizer"])
    return int(ck["epoch"]), list(ck["history"])


def _wrap(model: nn.Module, d: _Dist, device) -> nn.Module:
    """The module whose forward is the loss, under DDP when distributed."""
    wrapped: nn.Module = _LossModule(model)
    if d.active:
        wrapped = nn.parallel.DistributedDataParallel(
            wrapped, device_ids=[device.index] if device.type == "cuda" else None,
            find_unused_parameters=True,  # e.g. the history encoder when a whole batch drops its history
            broadcast_buffers=False)
    return wrapped


class NonFiniteLoss(RuntimeError):
    """A NaN or infinite training loss; the message names the epoch, the step and the checkpoint kept."""


def _train_epoch(model: nn.Module, wrapped: nn.Module, opt, train_ds, cfg: TrainConfig, d: _Dist, device,
                 epoch: int, per_rank: int) -> dict[str, float]:
    """One pass over ``train_ds``: the example-weighted mean of the loss and its parts (over every rank)."""
    from tqdm.auto import tqdm

    _seed_all(train_seed(cfg.seed, epoch, 0, d.rank))
    model.train()
    sums: dict[str, float] = {}
    n_seen = 0
    loader = _loader(train_ds, per_rank, cfg, d, epoch, train=True)
    bar = tqdm(loader, desc=f"epoch {epoch + 1}/{cfg.epochs}", leave=False, disable=True if d.rank else None)
    for step, batch in enumerate(bar):
        batch = to_device(batch, device)
        n = _batch_len(batch)
        loss, parts = wrapped(batch)
        value = _num(loss)
        if not math.isfinite(value):
            detail = ", ".join(f"{k} {_num(v):.4g}" for k, v in sorted(parts.items()))
            raise NonFiniteLoss(f"loss is {value} at epoch {epoch + 1}, step {step + 1} ({detail})")
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.grad_clip is not None:
            torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
        opt.step()
        sums["loss"] = sums.get("loss", 0.0) + value * n
        for k, v in parts.items():
            sums[k] = sums.get(k, 0.0) + _num(v) * n
        n_seen += n
    keys = sorted(sums)
    if d.active:
        t = torch.tensor([sums[k] for k in keys] + [float(n_seen)], dtype=torch.float64)
        dist.all_reduce(t)
        sums, n_seen = dict(zip(keys, t[:-1].tolist())), int(t[-1].item())
    return {k: sums[k] / max(n_seen, 1) for k in keys}


def write_history_csv(history: list[dict], path: str | Path) -> None:
    """Write the per-epoch history as a CSV (DVC plots), atomically: one row per epoch, the
    columns in order of first appearance, empty cells where an epoch lacks a value (e.g. val_*
    on epochs without validation)."""
    import csv

    cols: list[str] = []
    for r in history:
        cols += [k for k in r if k not in cols]
    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=cols, restval="")
            w.writeheader()
            for r in history:
                w.writerow(r)
