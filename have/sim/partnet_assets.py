"""The full-set and held-out objects from a PartNet-Mobility root (``assets.source: partnet``).

A root holds one folder per object, either flat as SAPIEN's download (``<root>/<id>/mobility.urdf``)
or by category as UMPNet's (``<root>/<Category>/<id>/mobility.urdf``). Every object folder is read
with :func:`have.sim.partnet.load_partnet` (category from ``meta.json``, closed values by
:func:`~have.sim.partnet.rest_value`), nothing is written into the root, and each folder that
cannot be used is reported with the reason rather than silently dropped:

* **joints**: the targets are the movable joints of parts whose semantic name (``semantics.txt``)
  contains one of ``assets.partnet_parts`` ("door" keeps "rotation_door", "drawer" keeps
  "slider_drawer"); a folder without ``semantics.txt`` keeps all of them, ``[]`` keeps every
  movable joint anywhere;
* **categories**: objects of categories outside ``assets.categories`` are skipped;
* **instances**: at most ``assets.count(category)`` per category (0 = all), a seeded choice;
* **splits**: with ``assets.partnet_split`` (UMPNet's layout: ``{"train" | "test": {Category:
  {"train": [ids], "test": [ids]}}}``, outer keys the category split, inner the instance split) the
  full set is the training categories' train / test instances and the held-out task trains on the
  training categories' train instances and tests on every instance of the test categories, as
  FlowBot3D evaluates; without it the same seeded rules as the procedural objects
  (``train_fraction`` of each category's instances, ``heldout`` categories).

docs/partnet.md describes the params and the checks.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Sequence

from have.sim.config import AssetsConfig
from have.sim.objects import ArticulatedObject
from have.sim.partnet import AssetError, category_name, load_partnet, snake_case

__all__ = ["Scan", "find_object_folders", "scan_root", "keep_part_joints", "read_split", "partnet_tasks"]


@dataclass(frozen=True)
class Scan:
    """What a root holds: the usable objects and why each other folder is not used."""

    objects: list[ArticulatedObject]  # usable, sorted by id
    skipped: dict[str, str]  # folder (relative to the root) -> reason


def find_object_folders(root: Path) -> list[Path]:
    """Folders with a ``mobility.urdf`` one or two levels under `root`, sorted; a clear error when
    the root is missing or holds none."""
    root = Path(root).expanduser()
    if not root.is_dir():
        raise FileNotFoundError(f"assets.partnet_root: folder not found: {root}")
    found = sorted({u.parent for pattern in ("*/mobility.urdf", "*/*/mobility.urdf") for u in root.glob(pattern)})
    if not found:
        listing = ", ".join(sorted(p.name for p in root.iterdir())[:8]) or "nothing"
        raise AssetError(f"assets.partnet_root {root} holds no PartNet-Mobility object (no <id>/mobility.urdf or "
                         f"<Category>/<id>/mobility.urdf; found: {listing})")
    return found


def keep_part_joints(obj: ArticulatedObject, parts: Sequence[str]) -> ArticulatedObject | None:
    """`obj` with only the joints of parts named by `parts` (module doc); None when none is left."""
    names = obj.meta.get("semantics", {})
    if not parts or not names:
        return obj
    keep = tuple(j for j in obj.joints if any(w in names.get(j.name, "") for w in parts))
    return replace(obj, joints=keep) if keep else None


def scan_root(root: Path, cfg: AssetsConfig, choose: Callable[[list[str], int, str], list[str]]) -> Scan:
    """Every usable object under `root` for `cfg` (module doc); ``choose(ids, n, tag)`` picks n of
    a category's ids (the build's seeded choice)."""
    root = Path(root).expanduser()
    for c in cfg.categories:
        try:
            category_name(c)
        except AssetError as e:
            raise AssetError(f"assets.categories: {e}") from None
    by_cat: dict[str, list[ArticulatedObject]] = {}
    skipped: dict[str, str] = {}
    seen: dict[str, Path] = {}
    for folder in find_object_folders(root):
        rel = folder.relative_to(root).as_posix()
        try:
            obj = load_partnet(folder)
        except (AssetError, FileNotFoundError, KeyError) as e:
            skipped[rel] = str(e)
            continue
        if obj.id in seen:
            skipped[rel] = f"id {obj.id} already read from {seen[obj.id].relative_to(root).as_posix()}"
            continue
        seen[obj.id] = folder
        if obj.category not in cfg.categories:
            skipped[rel] = f"category {obj.category} is not in assets.categories"
            continue
        kept = keep_part_joints(obj, cfg.partnet_parts)
        if kept is None:
            parts = sorted(set(obj.meta.get("semantics", {}).values()))
            skipped[rel] = f"no joint of a part named in assets.partnet_parts (its movable parts: {', '.join(parts)})"
            continue
        by_cat.setdefault(obj.category, []).append(kept)
    objects = []
    for cat, objs in sorted(by_cat.items()):
        ids = sorted(o.id for o in objs)
        n = cfg.count(cat)
        chosen = set(ids if n == 0 or n >= len(ids) else choose(ids, n, f"partnet/{cat}"))
        for o in objs:
            if o.id not in chosen:
                skipped[seen[o.id].relative_to(root).as_posix()] = f"beyond assets' {n} instances of {cat}"
        objects += [o for o in objs if o.id in chosen]
    if not objects:
        reasons = "; ".join(f"{k}: {v}" for k, v in list(skipped.items())[:5])
        raise AssetError(f"assets.partnet_root {root}: no usable object among {len(skipped)} folders ({reasons})")
    return Scan(sorted(objects, key=lambda o: o.id), dict(sorted(skipped.items())))


def read_split(path: Path) -> dict[str, dict[str, dict[str, list[str]]]]:
    """A UMPNet-layout split file -> {"train" | "test": {category (snake_case): {"train": ids, "test": ids}}}."""
    path = Path(path).expanduser()
    if not path.is_file():
        raise FileNotFoundError(f"assets.partnet_split: file not found: {path}")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as e:
        raise AssetError(f"malformed split file {path}, line {e.lineno}: {e.msg}") from None
    out: dict[str, dict[str, dict[str, list[str]]]] = {}
    for kind in ("train", "test"):
        cats = data.get(kind, {})
        if not isinstance(cats, dict):
            raise AssetError(f"split file {path}: '{kind}' must map categories to {{train: [...], test: [...]}}")
        out[kind] = {}
        for cat, inst in cats.items():
            if not isinstance(inst, dict) or not set(inst) <= {"train", "test"}:
                raise AssetError(f"split file {path}: {kind}.{cat} must be {{train: [ids], test: [ids]}}")
            out[kind][snake_case(cat)] = {s: [str(i) for i in inst.get(s, [])] for s in ("train", "test")}
    return out


def partnet_tasks(objects: Sequence[ArticulatedObject], cfg: AssetsConfig,
                  split_ids: Callable[[list[str], float, str], tuple[list[str], list[str]]]) -> dict[str, dict[str, list[str]]]:  # fmt: skip
    """The fullset and heldout splits of the scanned objects (module doc); ``split_ids(ids,
    fraction, tag)`` is the build's seeded train/test split."""
    by_cat: dict[str, list[str]] = {}
    for o in objects:
        by_cat.setdefault(o.category, []).append(o.id)
    if cfg.partnet_split:
        split = read_split(Path(cfg.partnet_split))
        have = {o.id for o in objects}

        def ids(kind: str, inst: Sequence[str]) -> list[str]:
            return sorted(i for c in split[kind].values() for s in inst for i in c[s] if i in have)

        return {"fullset": {"train": ids("train", ["train"]), "test": ids("train", ["test"])},
                "heldout": {"train": ids("train", ["train"]), "test": ids("test", ["train", "test"])}}
    fullset: dict[str, list[str]] = {"train": [], "test": []}
    for cat, members in sorted(by_cat.items()):
        tr, te = split_ids(members, cfg.train_fraction, f"fullset/{cat}")
        fullset["train"] += tr
        fullset["test"] += te
    heldout = {"train": [i for c in cfg.heldout.train_categories for i in by_cat.get(c, [])],
               "test": [i for c in cfg.heldout.test_categories for i in by_cat.get(c, [])]}
    return {"fullset": fullset, "heldout": heldout}
