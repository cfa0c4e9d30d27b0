"""Multimodal doors: one geometry, several joint configurations (paper Sec. 6.1.2).

A door geometry is a panel inset in a frame (jambs + header), front at -x like every procedural
object (see :mod:`have.sim.procedural`). Its *modes* differ only in the joint:

* with a handle: 2 modes, ``push`` / ``pull``; the hinge is on the side opposite the handle;
* without a handle: 4 modes, ``push-left``, ``push-right``, ``pull-left``, ``pull-right``
  (push = swings away from the viewer, +x; pull = towards the viewer, -x; left/right = the hinge
  side as the viewer sees it, left = +y).

All modes of a geometry have identical visual and collision shapes in the closed pose (the shapes
are drawn in world coordinates and only then expressed in each mode's joint frame), so the
observation alone cannot tell the mode. A pull door turns about the front edge of its hinge side,
a push door about the back edge, so an inset panel never cuts into its jamb.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from have.sim.objects import ArticulatedObject
from have.sim.builder import GAP, Builder, ObjectModel, front_door, normalizing_scale, write_model

HANDLED_MODES = ("push", "pull")
UNHANDLED_MODES = ("push-left", "push-right", "pull-left", "pull-right")


@dataclass(frozen=True)
class DoorGeometry:
    """Everything that determines how a door looks; no joint information."""

    width: float  # m, panel width (y)
    height: float  # m, panel height (z)
    thickness: float  # m, panel thickness (x)
    frame_width: float  # m, jamb/header width seen from the front
    frame_depth: float  # m, jamb depth (x), >= thickness
    mass: float  # kg, panel (+ handle)
    travel: float  # rad, opening angle of every mode
    handle: str  # "bar" | "knob" | "none"
    handle_side: str  # "left" | "right": where the handle sits (hinge opposite); "" without handle
    detail_seed: int  # seeds the handle details (standoff, size, height) identically for every mode


def sample_door_geometry(rng: np.random.Generator, handle_fraction: float = 0.5) -> DoorGeometry:
    """Draw one door geometry; a handle with probability `handle_fraction`."""
    w, h, t = rng.uniform(0.7, 1.0), rng.uniform(1.9, 2.2), rng.uniform(0.035, 0.05)
    handle = str(rng.choice(["bar", "knob"])) if rng.random() < handle_fraction else "none"
    return DoorGeometry(
        width=float(w), height=float(h), thickness=float(t), frame_width=float(rng.uniform(0.05, 0.1)),
        frame_depth=float(t + rng.uniform(0.02, 0.08)), mass=float(rng.uniform(12, 30)),
        travel=float(rng.uniform(1.5, 1.9)), handle=handle,
        handle_side="" if handle == "none" else str(rng.choice(["left", "right"])),
        detail_seed=int(rng.integers(2**31)),
    )  # fmt: skip


def modes_for(g: DoorGeometry) -> tuple[str, ...]:
    return HANDLED_MODES if g.handle != "none" else UNHANDLED_MODES


def _hinge_side(g: DoorGeometry, mode: str) -> str:
    if g.handle != "none":
        return "right" if g.handle_side == "left" else "left"
    return mode.split("-")[1]


def door_model(g: DoorGeometry, mode: str, name: str = "door") -> ObjectModel:
    """The URDF model of geometry `g` opening in `mode`."""
    if mode not in modes_for(g):
        raise ValueError(f"door mode {mode!r} is not valid for this geometry; valid: {', '.join(modes_for(g))}")
    b = Builder(name)
    W, H, T, fw, fd = g.width, g.height, g.thickness, g.frame_width, g.frame_depth
    jy = W / 2 + GAP  # inner face of the jambs
    b.box((-fd / 2, jy, 0.0), (fd / 2, jy + fw, H + GAP + fw))  # left jamb (+y)
    b.box((-fd / 2, -jy - fw, 0.0), (fd / 2, -jy, H + GAP + fw))  # right jamb
    b.box((-fd / 2, -jy, H + GAP), (fd / 2, jy, H + GAP + fw))  # header
    pull = mode.startswith("pull")
    b.variant = mode
    front_door(
        b, "door_0", T / 2, -W / 2, W / 2, GAP / 2, H, T, _hinge_side(g, mode), g.handle, g.travel, g.mass,
        np.random.default_rng(g.detail_seed), hinge_on="front" if pull else "back",
        opens_towards=(-1.0, 0.0, 0.0) if pull else (1.0, 0.0, 0.0),
    )  # fmt: skip
    b.base_mass = 40.0
    model = b.build()
    model.meta["door_geometry"] = asdict(g)
    return model


def build_door_variants(g: DoorGeometry, geometry_id: str, out_dir: Path, min_diagonal: float = 0.0) -> list[ArticulatedObject]:
    """Write every mode of one geometry as ``<out_dir>/<geometry_id>_<mode>.urdf``."""
    objs = []
    for mode in modes_for(g):
        model = door_model(g, mode)
        model = model.scaled(normalizing_scale(model, min_diagonal))
        oid = f"{geometry_id}_{mode}"
        objs.append(write_model(model, Path(out_dir) / f"{oid}.urdf", oid, "door", "door", geometry_id, mode))
    return objs


__all__ = ["DoorGeometry", "HANDLED_MODES", "UNHANDLED_MODES", "sample_door_geometry", "modes_for", "door_model",
           "build_door_variants"]  # fmt: skip
