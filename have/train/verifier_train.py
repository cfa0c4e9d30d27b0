"""Verifier training helpers (stage ``train_verifier@{task}-{variant}``).

* :class:`VerifierTrainConfig`: params.yaml ``verifier.train`` (optimisation and the CPU-scale
  data reductions).
* :class:`PreparedVerifierData`: a task split's verifier trajectories read once into memory,
  each cloud subsampled to ``points`` points (deterministically per trajectory and cloud), the
  history cut to its most recent ``max_history`` steps; optionally each item's proposal set
  subsampled to the GT action + random others (``proposals``), redrawn on every access from
  torch's global RNG (which :func:`have.train.loop.train` seeds per epoch, so a resumed run is
  the run that never stopped). Items carry the :class:`~have.models.batch.VerifierBatch` fields
  plus ``hist_len_full`` (the data's history length before the cut).
* :func:`train_with_early_stopping`: :func:`have.train.loop.train` one epoch at a time (each
  call resumes from the checkpoint), stopping when the validation loss has not improved by
  ``min_delta`` for ``patience`` epochs; the best epoch's weights go to a separate
  :func:`have.models.verifier.save_verifier` file. The stopping decision is a pure function
  of the validation-loss history (:func:`early_stop_state`), so a killed run resumes to the same
  decision.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import torch
import torch.nn as nn
from torch.utils.data import Dataset, Subset

from have.data.datasets import VerifierDataset, collate_verifier
from have.io import read_torch
from have.parsing import to_dict
from have.train.config import VerifierParams, VerifierTrainConfig
from have.train.loop import train_seed, load_training_checkpoint, train

__all__ = ["VerifierParams", "VerifierTrainConfig", "PreparedVerifierData", "split_indices", "early_stop_state",
           "train_with_early_stopping", "VerifierTrainModule"]


def _subsample_idx(rng: np.random.Generator, n: int, k: int) -> np.ndarray:
    if k <= 0 or k >= n:
        return np.arange(n)
    return np.sort(rng.choice(n, size=k, replace=False))


class PreparedVerifierData(Dataset):
    """In-memory verifier items of one task split (see the module doc).

    ``indices``: keep only these trajectories (positions in the store's order). Items: dicts of
    tensors with the VerifierBatch field names (unpadded), ``hist_len_full`` (int) and
    ``gt_proposal`` (int, -1 if none; -1 too when the proposals are subsampled).
    """

    collate_fn = staticmethod(collate_verifier)

    def __init__(self, root: str | Path, split: str, points: int = 0, max_history: int = 0, proposals: int = 0,
                 seed: int = 0, indices: Sequence[int] | None = None, source: VerifierDataset | None = None) -> None:
        # one source (split None) serves every split: opening a store validates all of its shards
        src = source if source is not None else VerifierDataset(root, split=None)
        self.proposals = int(proposals)
        mine = [i for i, (n, _) in enumerate(src.index) if src.reader.attrs[n]["split"] == split]
        order = mine if indices is None else [mine[j] for j in indices]
        self.items: list[dict[str, Any]] = []
        t = torch.from_numpy
        for i in order:  # i: the position in the whole store (seeds the point subsample)
            name, key = src.index[i]
            g = src.reader.file(name)["data"][key]
            L = int(g["hist/target"].shape[0])
            k0 = 0 if max_history <= 0 else max(0, L - max_history)
            obs = g["obs/points"][k0:]  # o_k0 .. o_L, (L + 1 - k0, P, 3)
            flow = g["hist/flow"][k0:]
            rng = np.random.default_rng(train_seed(seed, i, 7))
            idx = [_subsample_idx(rng, obs.shape[1], points) for _ in range(L + 1)]  # one per cloud o_j
            steps = range(k0, L)

            def cloud(j: int) -> np.ndarray:
                return obs[j - k0][idx[j]]
            empty = np.zeros((0, len(idx[L]), 3), np.float32)
            # re-proposals of steps cut by max_history are dropped: their label would depend on a
            # result the model never sees
            hi = g["prop/history_index"][()]
            keep = np.flatnonzero((hi < 0) | (hi >= k0))
            gt = int(g.attrs.get("gt_proposal", -1))
            self.items.append({
                "points": t(np.ascontiguousarray(cloud(L))),
                "hist_points_before": t(np.stack([cloud(j) for j in steps]) if L > k0 else empty),
                "hist_points_after": t(np.stack([cloud(j + 1) for j in steps]) if L > k0 else empty.copy()),
                "hist_flow": t(np.stack([flow[j - k0][idx[j]] for j in steps]) if L > k0 else empty.copy()),
                "hist_action_point": t(g["hist/action_point"][k0:]),
                "hist_action_dir": t(g["hist/action_dir"][k0:]),
                "hist_target": t(g["hist/target"][k0:]),
                "prop_action_point": t(g["prop/action_point"][()][keep]),
                "prop_action_dir": t(g["prop/action_dir"][()][keep]),
                "prop_target": t(g["prop/target"][()][keep]),
                "gt_proposal": int(np.searchsorted(keep, gt)) if gt >= 0 else -1,
                "hist_len_full": int(L),
            })
        self.data_sha256 = src.reader.content_sha256()  # every shard of the store (all splits)
        if source is None:
            src.reader.close()

    @classmethod
    def load_splits(cls, root: str | Path, splits: Sequence[str] = ("train", "test"), **kw) -> dict[str, "PreparedVerifierData"]:
        """{split: data} of a store opened (and validated) once; ``kw`` as the constructor's."""
        src = VerifierDataset(root, split=None)
        try:
            return {s: cls(root, s, source=src, **kw) for s in splits}
        finally:
            src.reader.close()

    def view(self, indices: Sequence[int], proposals: int | None = None) -> "PreparedVerifierData":
        """The items at ``indices`` (shared, not copied), optionally with another ``proposals``."""
        out = object.__new__(type(self))
        out.items = [self.items[i] for i in indices]
        out.proposals = self.proposals if proposals is None else int(proposals)
        out.data_sha256 = self.data_sha256
        return out

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i: int) -> dict[str, Any]:
        it = self.items[i]
        M = it["prop_target"].shape[0]
        if self.proposals <= 0 or M <= self.proposals:
            return it
        gt = it["gt_proposal"]
        others = torch.tensor([j for j in range(M) if j != gt], dtype=torch.long)
        n_other = self.proposals - (1 if gt >= 0 else 0)
        pick = others[torch.randperm(len(others))[:n_other]]
        keep = torch.cat([torch.tensor([gt]), pick]) if gt >= 0 else pick
        keep = keep.sort().values
        out = dict(it)
        for k in ("prop_action_point", "prop_action_dir", "prop_target"):
            out[k] = it[k][keep]
        out["gt_proposal"] = -1
        return out


def split_indices(n: int, val_fraction: float, seed: int) -> tuple[list[int], list[int]]:
    """(train, val) positions of n trajectories: a seeded random hold-out of round(n * val_fraction)
    (at least 1 when n >= 2) for validation."""
    n_val = min(n - 1, max(1, round(n * val_fraction))) if n >= 2 else 0
    perm = np.random.default_rng(train_seed(seed, 11)).permutation(n)
    return sorted(perm[n_val:].tolist()), sorted(perm[:n_val].tolist())


def early_stop_state(val_losses: Sequence[float], patience: int, min_delta: float = 0.0) -> tuple[int, bool]:
    """(best epoch, 1-based, 0 if none; whether to stop) after the given per-epoch validation
    losses. An epoch improves when its loss is below best - min_delta; training stops once
    ``patience`` epochs in a row did not improve (patience 0: never). NaN never improves."""
    best, best_epoch, since = math.inf, 0, 0
    for e, v in enumerate(val_losses, start=1):
        if v == v and v < best - min_delta:
            best, best_epoch, since = v, e, 0
        else:
            since += 1
    return best_epoch, patience > 0 and since >= patience and len(val_losses) > 0


class VerifierTrainModule(nn.Module):
    """What :func:`have.train.loop.train` trains: the verifier plus a ``config_dict`` that also
    records the data reductions, so a checkpoint of other settings is never resumed."""

    def __init__(self, verifier: nn.Module, fingerprint: dict[str, Any]):
        super().__init__()
        self.verifier = verifier
        self._fingerprint = dict(fingerprint)

    def loss(self, batch):
        return self.verifier.loss(batch)

    def config_dict(self) -> dict[str, Any]:
        return dict(self._fingerprint)


def _epoch_subset(ds: Dataset, steps: int, batch: int, seed: int, epoch: int) -> Dataset:
    n = steps * batch
    if steps <= 0 or n >= len(ds):
        return ds
    idx = np.random.default_rng(train_seed(seed, epoch, 13)).choice(len(ds), size=n, replace=False)
    sub = Subset(ds, sorted(idx.tolist()))
    sub.collate_fn = collate_verifier  # type: ignore[attr-defined]
    return sub


def train_with_early_stopping(module: VerifierTrainModule, train_ds: Dataset, val_ds: Dataset,
                              cfg: VerifierTrainConfig, ckpt_path: str | Path, best_path: str | Path,
                              log_fn: Callable[[dict], None] | None = None) -> tuple[list[dict], dict[str, Any]]:
    """Train epoch by epoch with early stopping (module doc). ``ckpt_path``: the loop's resume
    checkpoint (last epoch); ``best_path``: the best epoch's verifier (have.verifier/1 format,
    extra = {epoch, val_loss}). A checkpoint written with another fingerprint or other
    optimisation settings is deleted first (started over). Returns (history, info) with info =
    {best_epoch, best_val_loss, stopped_early, epochs_run, resumed_from}."""
    from have.models.verifier import save_verifier

    ckpt_path, best_path = Path(ckpt_path), Path(best_path)
    inputs = {"points": int(cfg.points), "max_history": int(cfg.max_history)}
    resumed_from = 0
    if ckpt_path.exists():
        ck = load_training_checkpoint(ckpt_path)
        mine = to_dict(cfg.loop_config(1))
        theirs = dict(ck.get("train_config", {}))
        same = ck.get("model_config") == module.config_dict() and all(
            theirs.get(k) == v for k, v in mine.items() if k not in ("epochs", "threads", "device"))
        if same:
            resumed_from = int(ck["epoch"])
        else:
            print(f"[train_verifier] {ckpt_path} was written with other settings: starting over", flush=True)
            ckpt_path.unlink()
            best_path.unlink(missing_ok=True)

    def best_file_epoch() -> int:
        if not best_path.exists():
            return 0
        return int(read_torch(best_path).get("extra", {}).get("epoch", 0))

    history: list[dict] = []
    epoch = resumed_from
    if resumed_from:  # the module holds the checkpoint's (last epoch's) weights from here on
        ck = load_training_checkpoint(ckpt_path)
        history = list(ck["history"])
        module.load_state_dict(ck["model"])
    while True:
        losses = [float(r.get("val_loss", math.nan)) for r in history]
        best_epoch, stop = early_stop_state(losses, cfg.patience, cfg.min_delta)
        if best_epoch and best_epoch == epoch and best_file_epoch() != best_epoch:
            # the model in memory (just trained, or just resumed) is the best epoch's
            save_verifier(module.verifier, module.verifier.cfg, best_path,
                            extra={"epoch": best_epoch, "val_loss": losses[best_epoch - 1], **inputs})
        if stop or epoch >= cfg.epochs:
            break
        sub = _epoch_subset(train_ds, cfg.steps_per_epoch, cfg.batch_size, cfg.seed, epoch)
        out = train(module, sub, val_ds, cfg.loop_config(epoch + 1), ckpt_path, log_fn)
        history = history + out[len(history):]  # earlier epochs as recorded here: with their time_s
        epoch = len(history)
    if not best_path.exists():  # no finite validation loss at all: keep the last weights
        save_verifier(module.verifier, module.verifier.cfg, best_path,
                        extra={"epoch": epoch, "val_loss": math.nan, **inputs})
    losses = [float(r.get("val_loss", math.nan)) for r in history]
    best_epoch, stop = early_stop_state(losses, cfg.patience, cfg.min_delta)
    info = {"best_epoch": best_epoch, "best_val_loss": losses[best_epoch - 1] if best_epoch else math.nan,
            "stopped_early": bool(stop and epoch < cfg.epochs), "epochs_run": epoch, "resumed_from": resumed_from}
    return history, info
