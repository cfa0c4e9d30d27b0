"""Load real PartNet-Mobility folders and plain URDF files as :class:`ArticulatedObject`.

A PartNet-Mobility folder (as downloaded from SAPIEN) holds::

    <id>/mobility.urdf      links with meshes "textured_objs/original-*.obj", relative to the URDF
    <id>/meta.json          {"model_cat": "StorageFurniture", ...}
    <id>/semantics.txt      one line per link: "<link> <joint type> <part name>", e.g.
                            "link_0 hinge door", "link_1 slider drawer", "link_2 static body"
    <id>/textured_objs/...  the meshes

What the loader does:

* every ``revolute``, ``prismatic`` and ``continuous`` joint becomes a :class:`JointInfo` (``fixed``
  and other types are skipped); ``link`` is the joint's child link, ``closed`` is the value of
  its range nearest 0 (:func:`rest_value`) unless the caller says otherwise
  (``closed={"joint_0": 0.3}``, ``have rollout --closed joint_0=0.3``) and ``open`` is the limit
  farther from ``closed``. PartNet-Mobility models every part in its rest pose, the closed one, at
  q = 0, and many ranges straddle it (a washing-machine door [-0.79, 0.92] rad, rotating windows
  [-1.05, 2.02]): closing those at the lower limit would start them half open the wrong way;
* a ``continuous`` joint has no limits; it is given the range :data:`CONTINUOUS_RANGE`
  (0 to a quarter turn: a full turn cannot be "opened");
* a movable joint whose range is empty (``lower >= upper``) is skipped; a file without any usable
  movable joint is an error;
* ``meta["semantics"]`` maps joint name -> part name from ``semantics.txt`` (via the child link),
  ``meta["semantic_types"]`` joint -> "hinge" / "slider" / ...;
* the category comes from ``meta.json`` (``model_cat``) unless given, in PartNet's CamelCase
  ("StorageFurniture") or snake_case ("storage_furniture"); it is stored in snake_case, the naming
  the procedural categories use.

Nothing is written: the user's files are only read. Referenced mesh files are checked to exist so
that a broken download fails here with the file's name rather than inside PyBullet.

Frame: real PartNet-Mobility objects loaded with an identity base pose face -x, like the
procedural ones (see :mod:`have.sim.procedural`); they are roughly, not exactly, centred.
"""

from __future__ import annotations

import json
import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Mapping, Sequence

from have.sim.objects import ArticulatedObject, JointInfo

CONTINUOUS_RANGE = (0.0, math.pi / 2)  # rad: the range given to "continuous" joints

# The 46 PartNet-Mobility categories (meta.json "model_cat").
PARTNET_CATEGORIES = (
    "Bottle", "Box", "Bucket", "Camera", "Cart", "Chair", "Clock", "CoffeeMachine", "Dishwasher",
    "Dispenser", "Display", "Door", "Eyeglasses", "Fan", "Faucet", "FoldingChair", "Globe", "Kettle",
    "Keyboard", "KitchenPot", "Knife", "Lamp", "Laptop", "Lighter", "Microwave", "Mouse", "Oven", "Pen",
    "Phone", "Pliers", "Printer", "Refrigerator", "Remote", "Safe", "Scissors", "Stapler",
    "StorageFurniture", "Suitcase", "Switch", "Table", "Toaster", "Toilet", "TrashCan", "USB",
    "WashingMachine", "Window",
)  # fmt: skip

MOVABLE_TYPES = ("revolute", "prismatic", "continuous")


class AssetError(ValueError):
    """A user-supplied object (folder, URDF, index entry) is unusable; the message names it."""


def snake_case(name: str) -> str:
    """"StorageFurniture" -> "storage_furniture", "USB" -> "usb"; snake_case is kept."""
    s = re.sub(r"(?<=[a-z0-9])(?=[A-Z])", "_", name.strip())
    return s.lower()


KNOWN_CATEGORIES = tuple(sorted({snake_case(c) for c in PARTNET_CATEGORIES}))


def category_name(name: str) -> str:
    """Canonical (snake_case) category; a clear error for a name that is not a known category."""
    snake = snake_case(name)
    if snake not in KNOWN_CATEGORIES:
        raise AssetError(f"unknown category {name!r}; valid: {', '.join(KNOWN_CATEGORIES)}")
    return snake


def parse_urdf(path: Path) -> ET.Element:
    """Parse a URDF; a syntax error names the file, line and column."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"URDF file not found: {path}")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        line, col = e.position
        raise AssetError(f"malformed URDF {path}, line {line}, column {col}: {e}") from None
    if root.tag != "robot":
        raise AssetError(f"malformed URDF {path}: the root element is <{root.tag}>, expected <robot>")
    return root


def _floats(text: str | None, n: int, default: float = 0.0) -> tuple[float, ...]:
    if text is None:
        return (default,) * n
    vals = tuple(float(v) for v in text.split())
    return vals if len(vals) == n else (default,) * n


def _check_meshes(root: ET.Element, urdf: Path) -> None:
    for mesh in root.iter("mesh"):
        fn = mesh.get("filename", "")
        if not fn or "://" in fn:  # package:// URIs are resolved by the simulator's search path
            continue
        f = Path(fn) if Path(fn).is_absolute() else urdf.parent / fn
        if not f.is_file():
            raise FileNotFoundError(f"mesh {fn!r} referenced by {urdf} not found (looked for {f})")


def rest_value(lower: float, upper: float) -> float:
    """The closed value of a joint with limits [lower, upper]: 0 when the range holds it (the pose
    the part is modelled in), else the limit nearest 0."""
    return min(max(0.0, float(lower)), float(upper))


def open_limit(lower: float, upper: float, closed: float) -> float:
    """The fully open value of a joint closed at ``closed``: the limit farther from it."""
    return upper if (upper - closed) >= (closed - lower) else lower


def movable_joints(root: ET.Element, urdf: Path) -> list[JointInfo]:
    """Every usable movable joint of a parsed URDF, closed at :func:`rest_value`."""
    out = []
    for j in root.iter("joint"):
        jtype, name = j.get("type", ""), j.get("name", "")
        if jtype not in MOVABLE_TYPES:
            continue
        child = j.find("child")
        if child is None or not child.get("link"):
            raise AssetError(f"malformed URDF {urdf}: joint {name!r} has no <child link=...>")
        if jtype == "continuous":
            lower, upper = CONTINUOUS_RANGE
        else:
            lim = j.find("limit")
            if lim is None:
                continue  # no range to open
            try:
                lower, upper = float(lim.get("lower", 0.0)), float(lim.get("upper", 0.0))
            except ValueError:
                raise AssetError(f"malformed URDF {urdf}: joint {name!r} has a non-numeric limit") from None
            if not lower < upper:
                continue  # an empty range: nothing to open
        kind = "prismatic" if jtype == "prismatic" else "revolute"
        closed = rest_value(lower, upper)
        out.append(JointInfo(name, child.get("link"), kind, lower, upper, closed,  # type: ignore[arg-type]
                             open_limit(lower, upper, closed)))
    return out


def select_joints(joints: list[JointInfo], names: Sequence[str] | None, closed: Mapping[str, float] | None,
                  src: Path | str) -> tuple[JointInfo, ...]:  # fmt: skip
    """The joints named in ``names`` (None: all), with the closed values of ``closed`` checked
    against their limits and each open value the limit farther from its closed one; ``src`` names
    the object in errors (a file or an id)."""
    if not joints:
        raise AssetError(f"{src} has no movable joint (revolute, prismatic or continuous with a non-empty range)")
    by_name = {j.name: j for j in joints}
    valid = ", ".join(by_name)
    for n in list(names or []) + list(closed or {}):
        if n not in by_name:
            raise KeyError(f"unknown joint {n!r} in {src}; movable joints: {valid}")
    chosen = [by_name[n] for n in names] if names else joints
    out = []
    for j in chosen:
        c = float((closed or {}).get(j.name, j.closed))
        if not j.lower <= c <= j.upper:
            raise AssetError(f"closed value {c} of joint {j.name!r} in {src} is outside its limits [{j.lower}, {j.upper}]")
        out.append(JointInfo(j.name, j.link, j.kind, j.lower, j.upper, c, open_limit(j.lower, j.upper, c)))
    return tuple(out)


def load_urdf(path: str | Path, category: str = "unknown", joints: Sequence[str] | None = None,
              closed: Mapping[str, float] | None = None, obj_id: str | None = None) -> ArticulatedObject:  # fmt: skip
    """Any URDF file: its movable joints become the targets (or only `joints`, by name).

    `category` is free-form for plain URDFs (it only groups results); `closed` overrides the
    closed value of named joints (default: :func:`rest_value`)."""
    path = Path(path).expanduser()
    if path.is_dir():
        raise AssetError(f"{path} is a folder; load_urdf expects a .urdf file (use load_partnet for a PartNet folder)")
    root = parse_urdf(path)
    _check_meshes(root, path)
    sel = select_joints(movable_joints(root, path), joints, closed, path)
    return ArticulatedObject(
        id=obj_id or path.stem, category=category, urdf=path.resolve(), joints=sel, source="urdf",
        meta={"robot": root.get("name", "")},
    )  # fmt: skip


def read_semantics(path: Path) -> dict[str, tuple[str, str]]:
    """semantics.txt -> {link: (joint type word, part name)}; a malformed line names file and line."""
    out = {}
    for k, line in enumerate(Path(path).read_text(encoding="utf-8").splitlines(), 1):
        if not line.strip():
            continue
        parts = line.split()
        if len(parts) < 3:
            raise AssetError(f"malformed {path}, line {k}: expected '<link> <joint type> <part name>', got {line!r}")
        out[parts[0]] = (parts[1], " ".join(parts[2:]))
    return out


def load_partnet(folder: str | Path, category: str | None = None, joints: Sequence[str] | None = None,
                 closed: Mapping[str, float] | None = None) -> ArticulatedObject:  # fmt: skip
    """A PartNet-Mobility folder (``mobility.urdf`` + ``meta.json`` + ``semantics.txt``).

    `category` overrides meta.json's ``model_cat`` (and is required when meta.json is missing);
    `joints` restricts the targets to these joint names; `closed` overrides closed values."""
    folder = Path(folder).expanduser()
    if not folder.exists():
        raise FileNotFoundError(f"PartNet-Mobility folder not found: {folder}")
    if not folder.is_dir():
        raise AssetError(f"{folder} is not a folder; a PartNet-Mobility object is a folder with mobility.urdf")
    urdf = folder / "mobility.urdf"
    if not urdf.is_file():
        found = ", ".join(sorted(p.name for p in folder.iterdir())[:8]) or "nothing"
        raise FileNotFoundError(f"{folder} has no mobility.urdf (found: {found})")
    meta_path = folder / "meta.json"
    meta: dict = {}
    if meta_path.is_file():
        try:
            meta = json.loads(meta_path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as e:
            raise AssetError(f"malformed {meta_path}, line {e.lineno}: {e.msg}") from None
    cat = category if category is not None else meta.get("model_cat")
    if cat is None:
        raise AssetError(f"{folder}: no category: meta.json is missing or has no 'model_cat'; pass category=")
    cat = category_name(str(cat))
    root = parse_urdf(urdf)
    _check_meshes(root, urdf)
    sel = select_joints(movable_joints(root, urdf), joints, closed, urdf)
    sem_path = folder / "semantics.txt"
    sem = read_semantics(sem_path) if sem_path.is_file() else {}
    return ArticulatedObject(
        id=folder.name, category=cat, urdf=urdf.resolve(), joints=sel, source="partnet",
        meta={
            "semantics": {j.name: sem[j.link][1] for j in sel if j.link in sem},
            "semantic_types": {j.name: sem[j.link][0] for j in sel if j.link in sem},
            "model_cat": meta.get("model_cat", ""),
        },
    )  # fmt: skip


__all__ = ["AssetError", "CONTINUOUS_RANGE", "PARTNET_CATEGORIES", "KNOWN_CATEGORIES", "category_name",
           "snake_case", "parse_urdf", "movable_joints", "load_urdf", "load_partnet", "read_semantics"]  # fmt: skip
