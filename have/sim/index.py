"""The asset index: which objects exist and how each task splits them.

``index.json`` (written by :func:`have.sim.assets.build_assets`, next to the URDFs) is::

    {
      "version": 1,
      "config": {...},                      # the AssetsConfig that built it (provenance only)
      "objects": [                          # ArticulatedObject.to_dict(relative_to=<index folder>)
        {"id": "microwave_003", "category": "microwave", "urdf": "procedural/microwave/microwave_003.urdf",
         "joints": [{"name": ..., "link": ..., "kind": ..., "lower": ..., "upper": ..., "closed": ..., "open": ...}],
         "source": "procedural", "split": null, "geometry": null, "mode": null, "meta": {...}},
        ...
      ],
      "tasks": {                            # task -> split -> sorted object ids
        "fullset": {"train": [...], "test": [...]},   # procedural objects, unseen instances
        "heldout": {"train": [...], "test": [...]},   # procedural objects, unseen categories
        "doors":   {"train": [...], "test": [...]}    # multimodal doors, unseen geometries
      }
    }

URDF paths are relative to the index's folder, so the whole folder can move. An object's ``split``
is ``null`` in the file (one object belongs to several tasks); :meth:`Index.split` returns the
objects of one task/split with ``split`` filled in.
"""

from __future__ import annotations

import difflib
import json
import os
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Iterable, Mapping, Sequence

from have.sim.objects import ArticulatedObject
from have.sim.partnet import AssetError, load_partnet, load_urdf, select_joints

INDEX_VERSION = 1
INDEX_NAME = "index.json"


@dataclass(frozen=True)
class Index:
    root: Path  # folder of index.json; URDF paths in the file are relative to it
    objects: dict[str, ArticulatedObject]  # id -> object (split = None)
    tasks: dict[str, dict[str, list[str]]]  # task -> split -> ids
    config: dict  # the config that built the assets

    def get(self, obj_id: str) -> ArticulatedObject:
        try:
            return self.objects[obj_id]
        except KeyError:
            near = difflib.get_close_matches(obj_id, list(self.objects), n=3)
            hint = f"; did you mean {', '.join(near)}?" if near else ""
            raise KeyError(f"no object {obj_id!r} in index {self.root / INDEX_NAME}{hint}") from None

    def split(self, task: str, split: str) -> list[ArticulatedObject]:
        """Objects of one task's split, in index order, with `split` set."""
        if task not in self.tasks:
            raise KeyError(f"unknown task {task!r}; valid: {', '.join(self.tasks)}")
        if split not in self.tasks[task]:
            raise KeyError(f"task {task!r} has no split {split!r}; valid: {', '.join(self.tasks[task])}")
        return [replace(self.objects[i], split=split) for i in self.tasks[task][split]]

    def categories(self, task: str, split: str) -> list[str]:
        return sorted({o.category for o in self.split(task, split)})


def write_index(path: Path, objects: Sequence[ArticulatedObject], tasks: Mapping[str, Mapping[str, Sequence[str]]],
                config: Mapping | None = None) -> Path:  # fmt: skip
    """Write index.json atomically; URDF paths are stored relative to its folder."""
    path = Path(path)
    root = path.parent.resolve()
    ids = [o.id for o in objects]
    if len(set(ids)) != len(ids):
        dup = sorted({i for i in ids if ids.count(i) > 1})
        raise AssetError(f"duplicate object ids: {', '.join(dup)}")
    _check_tasks(tasks, set(ids), path)
    data = {
        "version": INDEX_VERSION,
        "config": dict(config or {}),
        "objects": [o.to_dict(relative_to=root) for o in objects],
        "tasks": {t: {s: list(v) for s, v in sp.items()} for t, sp in tasks.items()},
    }
    text = json.dumps(data, indent=1, sort_keys=True) + "\n"
    fd, tmp = tempfile.mkstemp(dir=root, prefix=".index.", suffix=".tmp")
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(text)
    os.replace(tmp, path)
    return path


def _check_tasks(tasks: Mapping[str, Mapping[str, Sequence[str]]], ids: set[str], where: Path) -> None:
    for t, sp in tasks.items():
        seen: dict[str, str] = {}
        for s, members in sp.items():
            for i in members:
                if i not in ids:
                    raise AssetError(f"{where}: task {t!r} split {s!r} names unknown object {i!r}")
                if i in seen:
                    raise AssetError(f"{where}: object {i!r} is in both {seen[i]!r} and {s!r} of task {t!r}")
                seen[i] = s


def load_index(path: str | Path) -> Index:
    """Read index.json (or the folder holding it) with clear errors."""
    path = Path(path)
    if path.is_dir():
        path = path / INDEX_NAME
    if not path.is_file():
        raise FileNotFoundError(f"asset index not found: {path}")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as e:
        raise AssetError(f"malformed asset index {path}, line {e.lineno}: {e.msg}") from None
    if data.get("version") != INDEX_VERSION:
        raise AssetError(f"asset index {path} has version {data.get('version')!r}; this code reads {INDEX_VERSION}")
    root = path.parent.resolve()
    objs = {}
    for d in data["objects"]:
        o = ArticulatedObject.from_dict(d, root=root)
        objs[o.id] = o
    _check_tasks(data["tasks"], set(objs), path)
    return Index(root, objs, data["tasks"], data.get("config", {}))


def resolve_object(path_or_id: str | Path, index_path: str | Path | None = None,
                   closed: Mapping[str, float] | None = None) -> ArticulatedObject:
    """Whatever a user points at, as an ArticulatedObject:

    * a folder with ``mobility.urdf`` -> :func:`load_partnet`;
    * a ``.urdf`` file -> :func:`load_urdf`;
    * otherwise an object id looked up in the index at `index_path` (file or folder).

    ``closed``: joint -> closed value, replacing the loader's rule (files) or the index's value (ids).
    """
    s = str(path_or_id)
    p = Path(s).expanduser()
    if p.is_dir():
        return load_partnet(p, closed=closed)
    if p.is_file():
        if p.suffix.lower() != ".urdf":
            raise AssetError(f"{p} is neither a .urdf file nor a PartNet-Mobility folder")
        return load_urdf(p, closed=closed)
    if index_path is not None:
        index = load_index(index_path)
        if s in index.objects:
            return _with_closed(index.objects[s], closed)
    if p.suffix.lower() == ".urdf" or os.sep in s or "/" in s:
        raise FileNotFoundError(f"no such URDF file or PartNet-Mobility folder: {p}")
    if index_path is None:
        raise AssetError(f"{s!r} is not an existing file or folder, and no index was given to look it up as an id")
    return _with_closed(index.get(s), closed)  # raises a KeyError with near matches


def _with_closed(obj: ArticulatedObject, closed: Mapping[str, float] | None) -> ArticulatedObject:
    """`obj` with the closed values of ``closed`` (the loader's rule: checked against the limits,
    open at the limit farther away)."""
    return replace(obj, joints=select_joints(list(obj.joints), None, closed, obj.id)) if closed else obj


def disjoint(*groups: Iterable[str]) -> bool:
    seen: set[str] = set()
    for g in groups:
        g = set(g)
        if seen & g:
            return False
        seen |= g
    return True


__all__ = ["INDEX_VERSION", "INDEX_NAME", "Index", "write_index", "load_index", "resolve_object", "disjoint"]
