"""Build every procedural object and multimodal door, plus the index with the task splits.

With ``source: partnet`` the full-set and held-out objects are the user's PartNet-Mobility folders
instead (:mod:`have.sim.partnet_assets`): the index points at them where they are, and the doors
are built as always. Layout of the output folder::

    <out_dir>/index.json                             (see have.sim.index)
    <out_dir>/procedural/<category>/<category>_<k>.urdf
    <out_dir>/doors/mmdoor_<g>_<mode>.urdf

Determinism: instance k of category c is drawn from ``SeedSequence(seed, spawn_key=(crc32(c), k))``,
door geometry g from ``SeedSequence(seed, spawn_key=(crc32("mmdoor"), g))``, so an instance does
not change when other categories or counts change, and the same config gives the same bytes.
The folder is built beside `out_dir` and renamed into place, so a crash never leaves half a set.
"""

from __future__ import annotations

import zlib
from pathlib import Path
from typing import Callable

import numpy as np

from have.io import atomic_dir
from have.sim.config import AssetsConfig, DoorsConfig, HeldoutConfig, validate
from have.sim.doors import build_door_variants, sample_door_geometry
from have.sim.index import INDEX_NAME, write_index
from have.sim.objects import ArticulatedObject
from have.sim.partnet_assets import partnet_tasks, scan_root
from have.sim.procedural import CATEGORIES, generate_object

# Paper App. E.1 / FlowBot3D / UMPNet: 11 training categories, 10 unseen test categories.
PAPER_HELDOUT_TRAIN = ["storage_furniture", "refrigerator", "microwave", "trash_can", "laptop", "toilet", "window",
                       "kettle", "stapler", "switch", "folding_chair"]  # fmt: skip
PAPER_HELDOUT_TEST = ["box", "phone", "dishwasher", "safe", "oven", "washing_machine", "table", "kitchen_pot",
                      "bucket", "door"]  # fmt: skip


# parts whose joints the paper's tasks pull open (assets.partnet_parts)
DEFAULT_PARTS = ("door", "drawer", "lid", "window", "screen", "seat", "switch", "lever", "cover")


def default_assets_config() -> AssetsConfig:
    """The CPU default: every category, 6 instances each, 8 door geometries.

    ``min_diagonal=0.5``: phones, switches and staplers (10-20 cm) are scaled up to a 0.5 m
    diagonal, so they are more than a few pixels in the 2.8 m reference camera (PartNet-Mobility
    meshes are normalised in a similar way); everything larger keeps its real size."""
    return AssetsConfig(
        seed=0, source="procedural", partnet_root="", partnet_parts=list(DEFAULT_PARTS), partnet_split="",
        categories=list(CATEGORIES), instances_per_category=6, instances_override={},
        train_fraction=0.8, min_diagonal=0.5,
        heldout=HeldoutConfig(list(PAPER_HELDOUT_TRAIN), list(PAPER_HELDOUT_TEST)),
        doors=DoorsConfig(geometries=8, handle_fraction=0.5, train_fraction=0.75),
    )  # fmt: skip


def _key(name: str) -> int:
    return zlib.crc32(name.encode())


def _split_ids(ids: list[str], train_fraction: float, seed: int, tag: str) -> tuple[list[str], list[str]]:
    """Seeded train/test split; at least one of each when there are two or more items."""
    n = len(ids)
    n_test = 0 if n < 2 else min(n - 1, max(1, round((1 - train_fraction) * n)))
    perm = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(_key("split"), _key(tag)))).permutation(n)
    test = {ids[i] for i in perm[:n_test]}
    return [i for i in ids if i not in test], [i for i in ids if i in test]


def build_assets(cfg: AssetsConfig, out_dir: Path) -> Path:
    """Write every URDF and index.json under `out_dir` (replaced atomically); returns the index path."""
    out_dir = Path(out_dir).resolve()
    with atomic_dir(out_dir) as tmp:
        _build_into(cfg, tmp)
    return out_dir / INDEX_NAME


def _choose(seed: int) -> Callable[[list[str], int, str], list[str]]:
    """Seeded choice of n of a list of ids, stable under the order they were found in."""
    def choose(ids: list[str], n: int, tag: str) -> list[str]:
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(_key("choose"), _key(tag))))
        return sorted(ids[i] for i in rng.permutation(len(ids))[:n])
    return choose


def _build_into(cfg: AssetsConfig, tmp: Path) -> None:
    objects: list[ArticulatedObject] = []
    provenance = cfg.provenance()
    if cfg.source == "partnet":
        scan = scan_root(Path(cfg.partnet_root), cfg, _choose(cfg.seed))
        objects += scan.objects
        tasks = partnet_tasks(scan.objects, cfg, lambda ids, f, tag: _split_ids(ids, f, cfg.seed, tag))
        used = {i for sp in tasks.values() for ids in sp.values() for i in ids}
        skipped = dict(scan.skipped)
        skipped.update({o.id: "in neither split of assets.partnet_split" for o in scan.objects if o.id not in used})
        provenance["partnet"] = {"root": str(Path(cfg.partnet_root).expanduser().resolve()), "objects": len(scan.objects),
                                 "skipped": dict(sorted(skipped.items()))}
    else:
        tasks = _procedural(cfg, tmp, objects)
    door_geoms: list[str] = []
    door_ids: dict[str, list[str]] = {}
    for g in range(cfg.doors.geometries):
        gid = f"mmdoor_{g:03d}"
        rng = np.random.default_rng(np.random.SeedSequence(cfg.seed, spawn_key=(_key("mmdoor"), g)))
        geom = sample_door_geometry(rng, cfg.doors.handle_fraction)
        variants = build_door_variants(geom, gid, tmp / "doors", cfg.min_diagonal)
        objects += variants
        door_geoms.append(gid)
        door_ids[gid] = [o.id for o in variants]
    gtr, gte = _split_ids(door_geoms, cfg.doors.train_fraction, cfg.seed, "doors")
    tasks["doors"] = {"train": [i for g in gtr for i in door_ids[g]], "test": [i for g in gte for i in door_ids[g]]}
    write_index(tmp / INDEX_NAME, objects, tasks, provenance)


def _procedural(cfg: AssetsConfig, tmp: Path, objects: list[ArticulatedObject]) -> dict[str, dict[str, list[str]]]:
    """Generate every procedural instance into `tmp` (appended to `objects`); their fullset and heldout splits."""
    by_cat: dict[str, list[str]] = {}
    for cat in cfg.categories:
        for k in range(cfg.count(cat)):
            oid = f"{cat}_{k:03d}"
            ss = np.random.SeedSequence(cfg.seed, spawn_key=(_key(cat), k))
            objects.append(generate_object(cat, ss, tmp / "procedural" / cat / f"{oid}.urdf", oid, cfg.min_diagonal))
            by_cat.setdefault(cat, []).append(oid)
    fullset = {"train": [], "test": []}
    for cat, ids in by_cat.items():
        tr, te = _split_ids(ids, cfg.train_fraction, cfg.seed, f"fullset/{cat}")
        fullset["train"] += tr
        fullset["test"] += te
    heldout = {
        "train": [i for c in cfg.heldout.train_categories for i in by_cat[c]],
        "test": [i for c in cfg.heldout.test_categories for i in by_cat[c]],
    }
    return {"fullset": fullset, "heldout": heldout}


__all__ = ["AssetsConfig", "HeldoutConfig", "DoorsConfig", "default_assets_config", "build_assets", "validate",
           "PAPER_HELDOUT_TRAIN", "PAPER_HELDOUT_TEST"]  # fmt: skip
