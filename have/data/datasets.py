"""Torch datasets over the sharded HDF5 training data (layout: :mod:`have.data.schema`).

* :class:`GeneratorDataset` -> dicts of tensors; :func:`collate_generator` -> :class:`GeneratorBatch`.
* :class:`VerifierDataset` -> one history trajectory with its proposal set per item;
  :func:`collate_verifier` pads histories (K) and proposal sets (M) with masks into a
  :class:`have.models.batch.VerifierBatch` (the tensor contract of every verifier model).

Both read lazily: opening a dataset validates every shard (a bad one raises
:class:`~have.data.shards.CorruptShardError` naming it) and reads only attributes and group names;
arrays are read per item. Each process (DataLoader worker) opens its own h5py handles on first use,
so the datasets are safe with ``num_workers > 0``. Use them as::

    ds = VerifierDataset("data/datasets/verifier/fullset", split="train")
    loader = DataLoader(ds, batch_size=16, shuffle=True, collate_fn=collate_verifier)
    for batch in loader:          # VerifierBatch
        scores = model(batch)     # (B, M)
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Sequence

import h5py
import torch
from torch.utils.data import Dataset

from have.models.batch import VerifierBatch
from have.data.schema import SCHEMA_VERSION
from have.data.shards import CorruptShardError, ShardStore


@dataclass
class GeneratorBatch:
    """One batch of generator training samples."""

    points: torch.Tensor  # (B, P, 3) partial point cloud
    flow: torch.Tensor  # (B, P, 3) GT 3DAF (max norm 1; 0 off the part)
    part_mask: torch.Tensor  # (B, P) bool, points on the target part
    opened_fraction: torch.Tensor  # (B,) joint state of each sample

    def to(self, device: torch.device | str) -> "GeneratorBatch":
        return GeneratorBatch(**{f.name: getattr(self, f.name).to(device) for f in fields(self)})


def _rebuild_hint(root: Path, kind: str) -> str:
    """How to rebuild a shard folder: the pipeline's stage when it is one of its folders."""
    if root.parent.name == kind and root.parent.parent.name == "datasets":
        return f"delete it and run `dvc repro dataset_{kind}@{root.name}`"
    return f"delete it and rebuild {root}"


class _ShardReader:
    """Lazily opened, per-process h5py handles on the shards of one store."""

    def __init__(self, root: str | Path, kind: str, split: str | None, objects: Sequence[str] | None,
                 deep_verify: bool) -> None:
        self.store = ShardStore(root)
        if not self.store.root.is_dir():
            raise FileNotFoundError(f"no dataset folder {self.store.root}")
        self.names: list[str] = []
        self.attrs: dict[str, dict[str, Any]] = {}
        wanted = set(objects) if objects is not None else None
        for name in self.store.names():
            try:
                self.store.validate(name, deep=deep_verify)
            except CorruptShardError as e:  # name the file and how to rebuild it, before any step runs
                raise CorruptShardError(name, f"{e.reason}; {_rebuild_hint(self.store.root, kind)}") from e
            try:
                with h5py.File(self.store.path(name), "r") as f:
                    attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
                    keys = sorted(f["data"]) if kind == "verifier" else []
            except (OSError, KeyError) as e:  # validated a moment ago: this is a real surprise
                raise CorruptShardError(name, f"unreadable: {e}") from e
            if attrs.get("kind") != kind:
                raise CorruptShardError(name, f"is a {attrs.get('kind')!r} shard, expected {kind!r}")
            if int(attrs.get("schema_version", -1)) != SCHEMA_VERSION:
                raise CorruptShardError(name, f"schema_version {attrs.get('schema_version')} != {SCHEMA_VERSION}")
            if split is not None and attrs["split"] != split:
                continue
            if wanted is not None and attrs["object_id"] not in wanted:
                continue
            attrs["_keys"] = keys
            self.names.append(name)
            self.attrs[name] = attrs
        self._files: dict[str, h5py.File] = {}
        self._pid = os.getpid()

    def content_sha256(self) -> str:
        """One hash of the shards read (names and recorded content checksums): what a trained
        model's data was, so a checkpoint trained on other data is never resumed."""
        h = hashlib.sha256()
        for name in sorted(self.names):
            h.update(f"{name}\0{self.attrs[name].get('content_sha256', '')}\0".encode())
        return h.hexdigest()

    def file(self, name: str) -> h5py.File:
        if self._pid != os.getpid():  # forked into a DataLoader worker: never share handles
            self._files, self._pid = {}, os.getpid()
        f = self._files.get(name)
        if f is None:
            f = self._files[name] = h5py.File(self.store.path(name), "r")
        return f

    def close(self) -> None:
        for f in self._files.values():
            f.close()
        self._files = {}

    def __getstate__(self) -> dict:  # pickled into spawned DataLoader workers without open files
        state = dict(self.__dict__)
        state["_files"] = {}
        return state


class GeneratorDataset(Dataset):
    """Generator samples of one task's store: ``{"points", "flow", "part_mask", "opened_fraction"}``.

    root: e.g. ``data/datasets/generator/fullset``; split: "train" / "test" / None (all);
    objects: restrict to these object ids; deep_verify: re-hash every shard on open against its
    recorded checksum (default; False checks only the structure, for quick looks).
    """

    # collate_fn = collate_generator (-> GeneratorBatch), set below the function

    def __init__(self, root: str | Path, split: str | None = "train", objects: Sequence[str] | None = None,
                 deep_verify: bool = True) -> None:
        self.reader = _ShardReader(root, "generator", split, objects, deep_verify)
        self.index: list[tuple[str, int]] = [(n, i) for n in self.reader.names
                                             for i in range(int(self.reader.attrs[n]["num_samples"]))]

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, i: int) -> dict[str, Any]:
        name, j = self.index[i]
        d = self.reader.file(name)["data"]
        return {
            "points": torch.from_numpy(d["points"][j]),  # (P, 3)
            "flow": torch.from_numpy(d["flow"][j]),  # (P, 3)
            "part_mask": torch.from_numpy(d["part_mask"][j]),  # (P,)
            "opened_fraction": torch.tensor(float(d["opened_fraction"][j]), dtype=torch.float32),
            "object_id": self.reader.attrs[name]["object_id"],
            "category": self.reader.attrs[name]["category"],
        }


def collate_generator(items: Sequence[dict[str, Any]]) -> GeneratorBatch:
    """Stack generator items (all clouds have P points)."""
    return GeneratorBatch(
        points=torch.stack([it["points"] for it in items]),
        flow=torch.stack([it["flow"] for it in items]),
        part_mask=torch.stack([it["part_mask"] for it in items]),
        opened_fraction=torch.stack([it["opened_fraction"] for it in items]),
    )


class VerifierDataset(Dataset):
    """Verifier samples (one history trajectory + proposal set each) of one task's store.

    Items are dicts of tensors with the :class:`VerifierBatch` field names, unpadded: ``points``
    (P, 3); ``hist_*`` with K = history length; ``prop_*`` with M proposals; ``hist_target`` (K,),
    ``prop_target`` (M,); plus ``flow`` (P, 3), the GT 3DAF of the current cloud (not part of
    the VerifierBatch: for history-conditioned generators), ``object_id``, ``category``. max_history: keep only the most recent
    steps (None: all).
    """

    # collate_fn = collate_verifier (-> VerifierBatch), set below the function

    def __init__(self, root: str | Path, split: str | None = "train", objects: Sequence[str] | None = None,
                 max_history: int | None = None, deep_verify: bool = True) -> None:
        self.reader = _ShardReader(root, "verifier", split, objects, deep_verify)
        self.max_history = max_history
        self.index: list[tuple[str, str]] = [(n, k) for n in self.reader.names for k in self.reader.attrs[n]["_keys"]]

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, i: int) -> dict[str, Any]:
        name, key = self.index[i]
        g = self.reader.file(name)["data"][key]
        pts = g["obs/points"][()]  # (L+1, P, 3)
        L = pts.shape[0] - 1
        k0 = 0 if self.max_history is None else max(0, L - self.max_history)
        t = torch.from_numpy
        return {
            "points": t(pts[L]),
            "hist_points_before": t(pts[k0:L]),
            "hist_points_after": t(pts[k0 + 1:L + 1]),
            "hist_flow": t(g["hist/flow"][k0:]),
            "hist_action_point": t(g["hist/action_point"][k0:]),
            "hist_action_dir": t(g["hist/action_dir"][k0:]),
            "hist_target": t(g["hist/target"][k0:]),
            "prop_action_point": t(g["prop/action_point"][()]),
            "prop_action_dir": t(g["prop/action_dir"][()]),
            "prop_target": t(g["prop/target"][()]),
            "flow": t(g["obs/flow"][L]),  # (P, 3) GT 3DAF of the current cloud (history-conditioned generators)
            "object_id": self.reader.attrs[name]["object_id"],
            "category": self.reader.attrs[name]["category"],
        }

    def categories(self) -> list[str]:
        """Category of each item, in index order (e.g. for per-category metrics or sampling weights)."""
        return [self.reader.attrs[n]["category"] for n, _ in self.index]


def _pad(seqs: Sequence[torch.Tensor], length: int) -> torch.Tensor:
    """Stack (n_i, ...) tensors into (B, length, ...) with zeros after each n_i."""
    first = seqs[0]
    out = first.new_zeros((len(seqs), length, *first.shape[1:]))
    for b, s in enumerate(seqs):
        out[b, : s.shape[0]] = s
    return out


def collate_verifier(items: Sequence[dict[str, Any]]) -> VerifierBatch:
    """Pad K (history) and M (proposals) to the batch maxima; masks mark the real entries.

    Padded history steps and proposals are all zeros (targets too) with ``*_mask == False``.
    """
    k = max(it["hist_action_point"].shape[0] for it in items)
    m = max(it["prop_action_point"].shape[0] for it in items)
    hist_len = torch.tensor([it["hist_action_point"].shape[0] for it in items])
    prop_len = torch.tensor([it["prop_action_point"].shape[0] for it in items])
    hist_mask = torch.arange(k)[None, :] < hist_len[:, None]  # (B, K)
    prop_mask = torch.arange(m)[None, :] < prop_len[:, None]  # (B, M)
    if k == 0:  # every item has an empty history (max_history=0): keep the shapes (B, 0, ...)
        p = items[0]["points"].shape[0]
        empty = torch.zeros((len(items), 0, p, 3))
        hist = {"hist_points_before": empty, "hist_points_after": empty.clone(), "hist_flow": empty.clone(),
                "hist_action_point": torch.zeros((len(items), 0, 3)), "hist_action_dir": torch.zeros((len(items), 0, 3)),
                "hist_target": torch.zeros((len(items), 0))}
    else:
        hist = {key: _pad([it[key] for it in items], k) for key in
                ("hist_points_before", "hist_points_after", "hist_flow", "hist_action_point", "hist_action_dir",
                 "hist_target")}
    return VerifierBatch(
        points=torch.stack([it["points"] for it in items]),
        hist_mask=hist_mask,
        prop_action_point=_pad([it["prop_action_point"] for it in items], m),
        prop_action_dir=_pad([it["prop_action_dir"] for it in items], m),
        prop_mask=prop_mask,
        prop_target=_pad([it["prop_target"] for it in items], m),
        **hist,
    )


GeneratorDataset.collate_fn = staticmethod(collate_generator)  # type: ignore[attr-defined]
VerifierDataset.collate_fn = staticmethod(collate_verifier)  # type: ignore[attr-defined]


class CondGeneratorDataset(Dataset):
    """Training examples of the history-conditioned generator, read from the *verifier* store.

    One trajectory o_0 .. o_L (with its actions and observation flows) gives examples at the
    states l in ``prefix_lengths(L)``: the cloud ``points = obs/points[l]``, its GT 3DAF ``flow =
    obs/flow[l]`` (the target), ``part_mask = obs/part_mask[l]``, and the history of the l
    actions before it (the most recent ``max_history``): ``hist_points_before`` (h, P, 3) =
    o_{l-h} .. o_{l-1}, ``hist_flow`` (h, P, 3), ``hist_action_point`` / ``hist_action_dir`` (h, 3),
    ``hist_mask`` (h,) all True; plus ``object_id``, ``category``. l = 0 has an empty history.
    Batch with :func:`have.models.cond_generator.collate_history` (``collate_fn``), which pads h.

    prefixes: states per trajectory, evenly spaced over 0..L with both ends (the episode start
    and the verifier's current observation); 0 = every state 0..L.
    """

    def __init__(self, root: str | Path, split: str | None = "train", prefixes: int = 0,
                 max_history: int | None = None, objects: Sequence[str] | None = None,
                 deep_verify: bool = True) -> None:
        if prefixes < 0:
            raise ValueError(f"prefixes must be >= 0, got {prefixes}")
        self.reader = _ShardReader(root, "verifier", split, objects, deep_verify)
        self.max_history = max_history
        self.index: list[tuple[str, str, int]] = []
        for n in self.reader.names:
            f = self.reader.file(n)
            for k in self.reader.attrs[n]["_keys"]:
                L = int(f["data"][k].attrs["history_length"])
                self.index += [(n, k, l) for l in self.prefix_lengths(L, prefixes)]
        self.reader.close()  # handles are reopened lazily per process

    @staticmethod
    def prefix_lengths(L: int, prefixes: int) -> list[int]:
        """The states l (history lengths) used of a trajectory of L actions: ``prefixes`` values
        evenly spaced over [0, L], both ends included (1: L only; all L + 1 when prefixes is 0 or
        > L). l = 0 is the episode start (no history), where every policy takes its first step."""
        if prefixes <= 0 or prefixes > L:
            return list(range(L + 1))
        if prefixes == 1:
            return [L]
        return sorted({int(round(i * L / (prefixes - 1))) for i in range(prefixes)})

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, i: int) -> dict[str, Any]:
        name, key, l = self.index[i]
        g = self.reader.file(name)["data"][key]
        k0 = 0 if self.max_history is None else max(0, l - self.max_history)
        t = torch.from_numpy
        return {
            "points": t(g["obs/points"][l]),
            "flow": t(g["obs/flow"][l]),
            "part_mask": t(g["obs/part_mask"][l]),
            "hist_points_before": t(g["obs/points"][k0:l]),
            "hist_flow": t(g["hist/flow"][k0:l]),
            "hist_action_point": t(g["hist/action_point"][k0:l]),
            "hist_action_dir": t(g["hist/action_dir"][k0:l]),
            "hist_mask": torch.ones(l - k0, dtype=torch.bool),
            "object_id": self.reader.attrs[name]["object_id"],
            "category": self.reader.attrs[name]["category"],
        }

    @staticmethod
    def collate_fn(items: Sequence[dict[str, Any]]) -> dict[str, Any]:
        from have.models.cond_generator import collate_history

        return collate_history(items)

    def categories(self) -> list[str]:
        """Category of each item, in index order."""
        return [self.reader.attrs[n]["category"] for n, _, _ in self.index]
