"""Generator training data: point clouds with their GT 3DAF and target-part mask (docs/method.md, "Generator").

Per (object, joint): ``samples_per_joint`` samples whose joint state is fully closed with
probability ``closed_fraction`` and otherwise a uniform opened fraction in [0, 1] (the authors'
50/50 closed-or-random mix), plus ``extra_closed`` fully closed samples (the extra closed examples);
every sample has its own random viewpoint. Sample ``i`` of (object, joint) is a pure function of
``derive_seed(seed, object, joint, "generator", i)`` (the env's viewpoint and subsampling; the
joint state draws from a stream derived from it), so how samples are chunked into shards, which
worker runs a shard and in which order never changes a sample. Layout: :mod:`have.data.schema`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from have.data.config import GeneratorDataConfig
from have.data.schema import (SCHEMA_VERSION, STATE_CLOSED, STATE_EXTRA_CLOSED, STATE_RANDOM, chunk_units,
                              object_attrs)
from have.data.shards import BuildReport, ShardData, ShardStore, build_shards
from have.envs import AnyEnvConfig, make_env
from have.executor import ExecutorConfig, derive_seed
from have.sim.objects import ArticulatedObject


@dataclass(frozen=True)
class GeneratorUnit:
    """One shard's work: samples [start, stop) of (obj, joint). Picklable."""

    obj: ArticulatedObject
    joint: str
    split: str
    chunk: int
    start: int
    stop: int
    cfg: GeneratorDataConfig
    env: AnyEnvConfig


def sample_state(cfg: GeneratorDataConfig, index: int, rng: np.random.Generator) -> tuple[int, float]:
    """(state kind, opened fraction) of sample `index`: the extra closed ones come last."""
    if index >= cfg.samples_per_joint:
        return STATE_EXTRA_CLOSED, 0.0
    if rng.random() < cfg.closed_fraction:
        return STATE_CLOSED, 0.0
    return STATE_RANDOM, float(rng.random())


def units(objects: Sequence[tuple[ArticulatedObject, str]], cfg: GeneratorDataConfig,
          env: AnyEnvConfig) -> list[tuple[str, GeneratorUnit]]:
    """Shard units ``(name, unit)`` of every target joint of (object, split) pairs, in input order."""
    return chunk_units(objects, cfg.total_per_joint, cfg.samples_per_shard,
                       lambda *where: GeneratorUnit(*where, cfg, env))


def make_shard(unit: GeneratorUnit) -> ShardData:
    """Simulate one shard (worker side; pure function of the unit)."""
    cfg = unit.cfg
    rows: dict[str, list] = {k: [] for k in ("points", "flow", "part_mask", "link_ids", "q", "opened_fraction",
                                             "state", "sample_index", "seed", "eye", "look_at")}
    with make_env(unit.env) as env:
        for i in range(unit.start, unit.stop):
            seed = derive_seed(cfg.seed, unit.obj.id, unit.joint, "generator", i, bits=32)  # viewpoint, subsampling
            rng = np.random.default_rng(derive_seed(seed, "joint_state"))
            state, fraction = sample_state(cfg, i, rng)
            obs = env.reset(unit.obj, unit.joint, seed=seed, viewpoint=cfg.viewpoint, start_fraction=fraction)
            rows["points"].append(obs.points.astype(np.float32))
            rows["flow"].append(env.gt_flow(obs, joints=cfg.flow_joints).astype(np.float32))
            rows["part_mask"].append(obs.part_mask.astype(bool))
            rows["link_ids"].append(obs.link_ids.astype(np.int16))
            rows["q"].append(obs.q)
            rows["opened_fraction"].append(obs.opened_fraction)
            rows["state"].append(state)
            rows["sample_index"].append(i)
            rows["seed"].append(seed)
            rows["eye"].append(obs.eye)
            rows["look_at"].append(obs.target)
    dtypes = {"points": np.float32, "flow": np.float32, "part_mask": bool, "link_ids": np.int16,
              "q": np.float64, "opened_fraction": np.float64, "state": np.int8, "sample_index": np.int64,
              "seed": np.int64, "eye": np.float32, "look_at": np.float32}
    arrays = {f"data/{k}": np.asarray(np.stack(v) if k in ("points", "flow", "part_mask", "link_ids", "eye",
                                                          "look_at") else v, dtype=dtypes[k])
              for k, v in rows.items()}
    attrs = object_attrs(unit.obj, unit.joint, unit.split, unit.chunk, unit.stop - unit.start)
    return ShardData(arrays=arrays, attrs={"": attrs})


def shard_attrs(cfg, attrs: dict) -> dict:
    """The root attributes every shard of a build carries (and a resumed build checks): `attrs` plus
    kind, schema version and seed (build_shards adds have_version)."""
    return {**attrs, "kind": "generator", "schema_version": SCHEMA_VERSION, "seed": cfg.seed}


def build(store: ShardStore, objects: Sequence[tuple[ArticulatedObject, str]], cfg: GeneratorDataConfig,
          env: AnyEnvConfig, executor: ExecutorConfig, attrs: dict, progress: bool = True) -> BuildReport:
    """Build (or resume) every generator shard of `objects` ((object, split) pairs) into `store`.

    `attrs` are the build-wide root attributes (task, params, hashes; see :func:`build_attrs`).
    """
    return build_shards(store, units(objects, cfg, env), make_shard, executor, shard_attrs(cfg, attrs),
                        desc="generator shards", progress=progress)


def summarize(store: ShardStore) -> dict:
    """Counts of a built generator store: samples, per state kind, per category, opened fractions."""
    import h5py

    states = np.zeros(3, dtype=np.int64)
    per_category: dict[str, int] = {}
    fractions = []
    for name in store.names():
        with h5py.File(store.path(name), "r") as f:
            st = f["data/state"][()]
            states += np.bincount(st, minlength=3)[:3]
            cat = f.attrs["category"]
            per_category[cat] = per_category.get(cat, 0) + len(st)
            fractions.append(f["data/opened_fraction"][()])
    return {"samples": int(states.sum()), "closed": int(states[STATE_CLOSED]),
            "random": int(states[STATE_RANDOM]), "extra_closed": int(states[STATE_EXTRA_CLOSED]),
            "per_category": dict(sorted(per_category.items())),
            "opened_fraction": np.concatenate(fractions) if fractions else np.zeros(0)}


def write_histogram(fractions: np.ndarray, path: Path, title: str) -> None:
    """Histogram of the sampled opened fractions (closed states pile up at 0)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.hist(np.clip(fractions, 0, 1), bins=20, range=(0, 1), color="tab:blue")
    ax.set_xlabel("opened fraction of the sample's joint state")
    ax.set_ylabel("samples")
    ax.set_title(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, metadata={"Software": None})
    plt.close(fig)
