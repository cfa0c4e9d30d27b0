"""The uneven objects: rods with an unknown centre of mass, and the unseen rods, bookmarks and knives.

Every object is one rigid link built from boxes (:mod:`have.sim.urdf`), lying along its x axis with
its bottom face at z = 0 and its middle at x = y = 0, so it rests flat on two supports. Its centre
of mass (CoM) is written as the URDF inertial origin (PyBullet cannot move it afterwards); the
inertia is that of the uniform-density shape about the CoM (parallel-axis shift).

Sets (paper App. E.1; docs/uneven.md):

* the ambiguous rod set: identical rods (``rod_size``, ``rod_mass``), CoM at ``alpha * L / 2``
  along the rod for each alpha of ``rod_alphas``; ids ``rod_a{alpha:+.1f}``;
* the unseen set: ``unseen_counts`` objects per category, each drawn from
  ``SeedSequence(seed, spawn_key=(crc32(category), k))`` so one instance does not change when
  counts change. Length L ~ U(length_range) for every category; CoM along x ~
  U(+-(0.45 L - com_margin)), at mid-height. Shapes:

  - ``rod``: a box L x w x h, w ~ U(rod_width_range), h ~ U(0.5, 1) w;
  - ``complex_bookmark``: a thin plate (w ~ U(0.05, 0.1), 4-8 mm thick) with a tab at one end and
    2-4 raised ornaments on top;
  - ``irregular_bookmark``: 6-10 plate segments along x with random widths (0.03-0.1 m) and
    lateral offsets, so the outline is ragged;
  - ``knife``: a handle (a third to two fifths of L, 2-3 cm thick) and a 3-5 mm blade of 4 segments
    narrowing towards the tip.

Pure Python + numpy; nothing here imports pybullet.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from have.sim.urdf import Box, Link, Robot, Shape
from have.uneven.config import UNEVEN_CATEGORIES, UnevenObjectsConfig

__all__ = ["UnevenShape", "rod_set", "unseen_set", "sample_shape", "shape_robot", "write_urdf", "LIFT_JOINT"]

# the name of the pseudo-joint an uneven object carries in the index and in episode records: the
# shared episode loop iterates over (object, joint) pairs, and lifting is the one "joint" to solve
LIFT_JOINT = "lift"

_ROD_RGBA = (0.55, 0.45, 0.35, 1.0)


@dataclass(frozen=True)
class UnevenShape:
    """One uneven object before it is written: boxes in the object frame plus its CoM and mass."""

    category: str  # "rod", "complex_bookmark", "irregular_bookmark" or "knife"
    boxes: tuple[tuple[tuple[float, float, float], tuple[float, float, float]], ...]  # (centre, size) each
    com: tuple[float, float, float]  # centre of mass in the object frame (m)
    mass: float  # kg

    @property
    def length(self) -> float:
        """Extent along x (m)."""
        lo = min(c[0] - s[0] / 2 for c, s in self.boxes)
        hi = max(c[0] + s[0] / 2 for c, s in self.boxes)
        return hi - lo

    @property
    def height(self) -> float:
        return max(c[2] + s[2] / 2 for c, s in self.boxes)

    def meta(self) -> dict:
        """What the index stores beside the URDF (the CoM is privileged: labels and analyses only)."""
        return {"com": [float(v) for v in self.com], "length": self.length, "mass": self.mass,
                "height": self.height}


def _box(x0: float, x1: float, w: float, h: float, y: float = 0.0, z0: float = 0.0):
    """(centre, size) of a box spanning x0..x1, width w centred at y, from z0 up by h."""
    return ((float((x0 + x1) / 2), float(y), float(z0 + h / 2)), (float(x1 - x0), float(w), float(h)))


def _rod(length: float, width: float, height: float, com_x: float, mass: float) -> UnevenShape:
    return UnevenShape("rod", (_box(-length / 2, length / 2, width, height),), (com_x, 0.0, height / 2), mass)


def rod_set(cfg: UnevenObjectsConfig) -> list[tuple[str, UnevenShape]]:
    """The ambiguous rods: (id, shape) for each alpha, identical but for the CoM."""
    length, width, height = cfg.rod_size
    return [(f"rod_a{a:+.1f}", _rod(length, width, height, a * length / 2, cfg.rod_mass)) for a in cfg.rod_alphas]


def sample_shape(category: str, rng: np.random.Generator, cfg: UnevenObjectsConfig) -> UnevenShape:
    """One unseen object of `category` (see module doc)."""
    length = float(rng.uniform(*cfg.length_range))
    half = length / 2
    com_x = float(rng.uniform(-1, 1) * (0.45 * length - cfg.com_margin))
    if category == "rod":
        w = float(rng.uniform(*cfg.rod_width_range))
        return _rod(length, w, float(rng.uniform(0.5, 1.0) * w), com_x, cfg.rod_mass)
    if category == "complex_bookmark":
        w, t = float(rng.uniform(0.05, 0.1)), float(rng.uniform(0.004, 0.008))
        tab = float(rng.uniform(0.05, 0.1)) * length
        boxes = [_box(-half, half - tab, w, t), _box(half - tab, half, 0.4 * w, t)]
        for _ in range(int(rng.integers(2, 5))):
            x = float(rng.uniform(-half + 0.1 * length, half - tab - 0.1 * length))
            s = float(rng.uniform(0.02, 0.05))
            boxes.append(_box(x - s / 2, x + s / 2, 0.6 * w, float(rng.uniform(0.002, 0.006)), z0=t))
        heights = [c[2] + s[2] / 2 for c, s in boxes]
        return UnevenShape(category, tuple(boxes), (com_x, 0.0, max(heights) / 2), cfg.rod_mass)
    if category == "irregular_bookmark":
        t = float(rng.uniform(0.004, 0.008))
        edges = np.linspace(-half, half, int(rng.integers(6, 11)) + 1)
        boxes = [_box(a, b, float(rng.uniform(0.03, 0.1)), t, y=float(rng.uniform(-0.01, 0.01)))
                 for a, b in zip(edges[:-1], edges[1:])]
        return UnevenShape(category, tuple(boxes), (com_x, 0.0, t / 2), cfg.rod_mass)
    if category == "knife":
        handle = float(rng.uniform(1 / 3, 0.4)) * length
        hw, hh = float(rng.uniform(0.025, 0.035)), float(rng.uniform(0.02, 0.03))
        bt, bw = float(rng.uniform(0.003, 0.005)), float(rng.uniform(0.035, 0.05))
        boxes = [_box(-half, -half + handle, hw, hh)]
        edges = np.linspace(-half + handle, half, 5)
        for k, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
            boxes.append(_box(a, b, bw * (1 - 0.2 * k), bt))
        return UnevenShape(category, tuple(boxes), (com_x, 0.0, hh / 2), cfg.rod_mass)
    raise ValueError(f"unknown uneven category {category!r}")


def _key(name: str) -> int:
    return zlib.crc32(name.encode())


def unseen_set(cfg: UnevenObjectsConfig) -> list[tuple[str, UnevenShape]]:
    """The unseen objects: (id, shape), ids ``<category>_<k:03d>``, categories in UNEVEN_CATEGORIES order."""
    out = []
    for cat in UNEVEN_CATEGORIES:
        for k in range(cfg.unseen_counts.get(cat, 0)):
            rng = np.random.default_rng(np.random.SeedSequence(cfg.seed, spawn_key=(_key(cat), k)))
            out.append((f"{cat}_{k:03d}", sample_shape(cat, rng, cfg)))
    return out


def shape_robot(name: str, shape: UnevenShape) -> Robot:
    """The one-link URDF model of `shape`."""
    shapes = tuple(Shape(Box(size), xyz=centre, rgba=_ROD_RGBA) for centre, size in shape.boxes)
    return Robot(name, (Link("body", shapes, mass=shape.mass, com=shape.com),))


def write_urdf(name: str, shape: UnevenShape, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(shape_robot(name, shape).to_xml(), encoding="utf-8")
    return path
