"""Building articulated objects from primitives: the model, the builder, reusable parts, the URDF writer.

The category samplers (:mod:`have.sim.procedural`) and the multimodal doors (:mod:`have.sim.doors`)
build on this module. Frame convention (shared by every procedural object and every multimodal door):

* **The front faces -x.** A viewer in front of the object stands on the -x side looking towards +x
  with +z up; the viewer's *left* is +y and *right* is -y. This is the frame in which real
  PartNet-Mobility ``mobility.urdf`` files appear when loaded in PyBullet with an identity base
  pose, and the one the reference camera sampler assumes (azimuth 90 deg = on the -x axis:
  ``eye = r * (-cos(el) sin(az), cos(az), sin(el) sin(az))``, azimuth 30-150 deg sweeps the front
  half), so one camera helper serves procedural and PartNet objects alike.
* **Centred at the origin.** The axis-aligned bounding box of the closed object (all links at
  ``closed``) is centred at (0, 0, 0); its size is ``meta["extent"]``.
* **Closed at q = 0.** Every procedural target joint has ``closed == 0`` and the URDF geometry is
  drawn in the closed pose. ``open`` is the other limit: usually ``upper`` (> 0); sliding windows
  use ``closed == upper == 0`` and ``open == lower`` (< 0), so nothing may assume closed == lower.
* **Sizes in metres, masses in kg, realistic** (a stapler is 15 cm long, a door 2 m tall); the
  optional ``min_diagonal`` of :func:`generate_object` scales small objects up uniformly
  (geometry, prismatic limits, masses x s^3); ``AssetsConfig.min_diagonal`` sets it for a build.

Structure: one fixed base link (``base``) and one child link per movable part, each a direct child
of ``base`` through a revolute or prismatic joint. Handles are extra shapes *of the moving link*
(no fixed joints anywhere), so a suction constraint on a handle acts on the jointed link and
``URDF_MERGE_FIXED_LINKS`` changes nothing. Every link has box/cylinder collision shapes. Moving
parts keep a clearance of a few millimetres to the frame at ``closed`` (:data:`GAP`), so with or
without self-collision nothing starts in contact.

``meta`` of every object holds ``extent`` (closed bbox size, m), ``semantics`` (joint -> part
name, e.g. "door"), ``hinge`` (joint -> left/right/top/bottom/slide), ``handle`` (joint ->
bar/knob/none), ``grasp`` (joint -> {"point": world point on the outer face of the moving part,
on the handle when there is one, "normal": its outward normal}) and ``variant`` (layout name).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Sequence

import numpy as np

from have.sim.objects import ArticulatedObject, JointInfo
from have.sim.urdf import Box, Cylinder, Joint, Link, Robot, Shape, fmt, link_inertial, shape_aabb

GAP = 0.004  # m: clearance between a moving part and the frame at the closed state
DAMPING_TIME = 0.5  # s: joint damping = (inertia about the axis) / this; a released part coasts ~this long

FRAME_RGBA = (0.78, 0.74, 0.68, 1.0)
PART_RGBA = (0.55, 0.62, 0.72, 1.0)
HANDLE_RGBA = (0.15, 0.15, 0.15, 1.0)

X, Y, Z = np.eye(3)


# ----------------------------------------------------------------------------------------------
# the model a sampler returns


@dataclass(frozen=True)
class ObjectModel:
    """A sampled object before it is written: URDF model + target joints + metadata."""

    robot: Robot
    joints: tuple[JointInfo, ...]
    meta: dict = field(default_factory=dict)

    def scaled(self, s: float) -> "ObjectModel":
        """Uniformly scaled copy (geometry, prismatic limits, masses, metadata points)."""
        if s == 1.0:
            return self
        def r(v: float) -> float:
            return float(fmt(v * s)) + 0.0  # as written into the URDF

        joints = tuple(
            replace(j, lower=r(j.lower), upper=r(j.upper), closed=r(j.closed), open=r(j.open))
            if j.kind == "prismatic"
            else j
            for j in self.joints
        )
        meta = dict(self.meta)
        meta["extent"] = [v * s for v in meta["extent"]]
        meta["grasp"] = {
            k: {"point": [v * s for v in g["point"]], "normal": g["normal"]} for k, g in meta["grasp"].items()
        }
        meta["scale"] = meta.get("scale", 1.0) * s
        return ObjectModel(self.robot.scaled(s), joints, meta)


@dataclass
class _Part:
    link: str
    joint: str
    kind: str  # revolute | prismatic
    origin: np.ndarray  # hinge point / slide origin, world frame
    axis: np.ndarray  # unit, world frame, oriented so that q > 0 opens (or closes, see flip)
    travel: float  # rad or m between closed and open
    shapes: list[Shape]  # world frame
    mass: float
    semantic: str
    hinge: str
    handle: str
    grasp_point: np.ndarray
    grasp_normal: np.ndarray
    closed_at_upper: bool = False


class Builder:
    """Collects world-frame shapes of the base and of each moving part, then writes a Robot.

    Samplers think in one frame (the world, z = 0 at the bottom, front at -x); the builder moves
    each part's shapes into its joint frame and centres the whole object at the origin.
    """

    def __init__(self, name: str):
        self.name = name
        self.base: list[Shape] = []
        self.base_mass = 0.0
        self.parts: list[_Part] = []
        self.variant = ""

    # shapes -------------------------------------------------------------------------------
    def box(self, lo: Sequence[float], hi: Sequence[float], rgba=FRAME_RGBA, name=None) -> Shape:
        """A box spanning the world-frame corners lo..hi, added to the base."""
        sh = box_shape(lo, hi, rgba, name)
        self.base.append(sh)
        return sh

    def add(self, *shapes: Shape) -> None:
        self.base.extend(shapes)

    # parts --------------------------------------------------------------------------------
    def revolute(
        self, name: str, shapes: list[Shape], hinge: Sequence[float], axis: Sequence[float],
        opens_towards: Sequence[float], travel: float, mass: float, semantic: str, hinge_side: str,
        handle: str, grasp: tuple[np.ndarray, np.ndarray],
    ) -> None:  # fmt: skip
        """A hinged part. The axis sign is chosen so that q > 0 moves the grasp point towards
        `opens_towards` (computed, not hand-signed: hand-signed hinges are the classic bug)."""
        h = np.asarray(hinge, float)
        a = np.asarray(axis, float) / np.linalg.norm(axis)
        lever = np.asarray(grasp[0], float) - h
        if np.dot(np.cross(a, lever), opens_towards) < 0:
            a = -a
        self.parts.append(
            _Part(f"{name}", f"{name}_joint", "revolute", h, a, travel, shapes, mass, semantic,
                  hinge_side, handle, np.asarray(grasp[0], float), np.asarray(grasp[1], float))
        )  # fmt: skip

    def prismatic(
        self, name: str, shapes: list[Shape], direction: Sequence[float], travel: float, mass: float,
        semantic: str, handle: str, grasp: tuple[np.ndarray, np.ndarray], closed_at_upper: bool = False,
    ) -> None:  # fmt: skip
        """A sliding part moving along `direction` when opened. With `closed_at_upper` the joint
        axis is reversed and the limits are [-travel, 0]: closed = upper = 0, open = lower."""
        d = np.asarray(direction, float) / np.linalg.norm(direction)
        c = _centroid(shapes)
        self.parts.append(
            _Part(name, f"{name}_joint", "prismatic", c, d, travel, shapes, mass, semantic, "slide",
                  handle, np.asarray(grasp[0], float), np.asarray(grasp[1], float), closed_at_upper)
        )  # fmt: skip

    # output -------------------------------------------------------------------------------
    def build(self) -> ObjectModel:
        if not self.parts:
            raise ValueError(f"{self.name}: an object needs at least one moving part")
        lo, hi = _aabb(self.base + [s for p in self.parts for s in p.shapes])
        off = -(lo + hi) / 2  # centre the closed object at the origin
        base = Link("base", tuple(_moved(s, off) for s in self.base), max(self.base_mass, 1.0))
        links, joints, infos = [base], [], []
        meta: dict = {"extent": [float(v) for v in hi - lo], "semantics": {}, "hinge": {}, "handle": {},
                      "grasp": {}, "variant": self.variant}  # fmt: skip
        for p in self.parts:
            origin = p.origin + off
            link = Link(p.link, tuple(_moved(s, -p.origin) for s in p.shapes), p.mass)
            axis = -p.axis if p.closed_at_upper else p.axis
            travel = float(fmt(p.travel))  # exactly the value the URDF text (and PyBullet) will hold
            lower, upper = (-travel, 0.0) if p.closed_at_upper else (0.0, travel)
            joints.append(
                Joint(p.joint, p.kind, "base", p.link, xyz=tuple(origin), axis=_clean(axis),
                      lower=lower, upper=upper, damping=_damping(link, axis, p.kind))
            )  # fmt: skip
            links.append(link)
            opened = lower if p.closed_at_upper else upper
            infos.append(JointInfo(p.joint, p.link, p.kind, lower, upper, 0.0, opened))  # type: ignore[arg-type]
            meta["semantics"][p.joint] = p.semantic
            meta["hinge"][p.joint] = p.hinge
            meta["handle"][p.joint] = p.handle
            meta["grasp"][p.joint] = {"point": [round(float(v), 6) for v in p.grasp_point + off],
                                      "normal": [float(v) for v in p.grasp_normal]}  # fmt: skip
        return ObjectModel(Robot(self.name, tuple(links), tuple(joints)), tuple(infos), meta)


def _damping(link: Link, axis: np.ndarray, kind: str) -> float:
    if kind == "prismatic":
        return link.mass / DAMPING_TIME
    com, inertia = link_inertial(link)  # link frame = joint frame, whose origin is on the axis
    i_axis = float(axis @ inertia @ axis + link.mass * (com @ com - (com @ axis) ** 2))
    return i_axis / DAMPING_TIME


def _clean(v: np.ndarray) -> tuple[float, float, float]:
    return tuple(float(round(x, 9)) + 0.0 for x in v)  # type: ignore[return-value]


def box_shape(lo: Sequence[float], hi: Sequence[float], rgba=FRAME_RGBA, name=None) -> Shape:
    lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)
    return Shape(Box(tuple(float(v) for v in hi - lo)), tuple(float(v) for v in (lo + hi) / 2), rgba=rgba, name=name)


def cylinder_shape(centre, radius, length, axis: str = "z", rgba=FRAME_RGBA, name=None) -> Shape:
    """Cylinder along a world axis ("x", "y" or "z")."""
    rpy = {"x": (0.0, math.pi / 2, 0.0), "y": (math.pi / 2, 0.0, 0.0), "z": (0.0, 0.0, 0.0)}[axis]
    return Shape(Cylinder(float(radius), float(length)), tuple(float(v) for v in centre), rpy, rgba, name)


def _moved(sh: Shape, off: np.ndarray) -> Shape:
    return replace(sh, xyz=tuple(float(v) for v in np.asarray(sh.xyz) + off))


def _aabb(shapes: list[Shape]) -> tuple[np.ndarray, np.ndarray]:
    boxes = [shape_aabb(s) for s in shapes]
    return np.min([b[0] for b in boxes], 0), np.max([b[1] for b in boxes], 0)


def _centroid(shapes: list[Shape]) -> np.ndarray:
    lo, hi = _aabb(shapes)
    return (lo + hi) / 2


# ----------------------------------------------------------------------------------------------
# reusable pieces


def handle_shapes(kind: str, face_centre, normal, along, length: float, rng: np.random.Generator) -> tuple[list[Shape], np.ndarray]:
    """Shapes of a handle on a face (outward `normal`, long axis `along` for bars) and the grasp
    point on its outer surface. Kinds: "bar" (a bar on two standoffs), "knob" (a short cylinder),
    "none" (no shapes; the grasp point is the face centre)."""
    p = np.asarray(face_centre, float)
    n = np.asarray(normal, float)
    u = np.asarray(along, float)
    if kind == "none":
        return [], p
    w = np.abs(np.cross(n, u))  # third axis
    if kind == "bar":
        stand = rng.uniform(0.02, 0.035)  # standoff: room for fingers / a suction cup
        t = rng.uniform(0.014, 0.022)  # bar cross-section
        shapes = []
        for s in (-1, 1):
            c = p + n * stand / 2 + u * s * (length / 2 - t / 2)
            half = (n * stand + u * t + w * t * 0.8) / 2
            shapes.append(box_shape(c - half, c + half, HANDLE_RGBA, "handle"))
        c = p + n * (stand + t / 2)
        half = (n * t + u * length + w * t) / 2
        shapes.append(box_shape(c - half, c + half, HANDLE_RGBA, "handle"))
        return shapes, p + n * (stand + t)
    if kind == "knob":
        r = rng.uniform(0.012, 0.022)
        h = rng.uniform(0.02, 0.035)
        axis = "xyz"[int(np.argmax(np.abs(n)))]
        return [cylinder_shape(p + n * h / 2, r, h, axis, HANDLE_RGBA, "handle")], p + n * h
    raise ValueError(f"unknown handle kind {kind!r}; valid: bar, knob, none")


def pick_handle(rng: np.random.Generator, p_bar: float = 0.45, p_knob: float = 0.35) -> str:
    u = rng.random()
    return "bar" if u < p_bar else ("knob" if u < p_bar + p_knob else "none")


def shell(b: Builder, x0, x1, y0, y1, z0, z1, t, open_face: str = "front", rgba=FRAME_RGBA) -> None:
    """A hollow box (walls of thickness t) with one open face: "front" (-x) or "top" (+z)."""
    if open_face == "front":
        b.box((x1 - t, y0, z0), (x1, y1, z1), rgba)  # back
        b.box((x0, y0, z0), (x1 - t, y0 + t, z1), rgba)  # right side (-y)
        b.box((x0, y1 - t, z0), (x1 - t, y1, z1), rgba)  # left side (+y)
        b.box((x0, y0 + t, z0), (x1 - t, y1 - t, z0 + t), rgba)  # bottom
        b.box((x0, y0 + t, z1 - t), (x1 - t, y1 - t, z1), rgba)  # top
    elif open_face == "top":
        b.box((x0, y0, z0), (x1, y1, z0 + t), rgba)  # bottom
        b.box((x0, y0, z0 + t), (x0 + t, y1, z1), rgba)  # front
        b.box((x1 - t, y0, z0 + t), (x1, y1, z1), rgba)  # back
        b.box((x0 + t, y0, z0 + t), (x1 - t, y0 + t, z1), rgba)  # right
        b.box((x0 + t, y1 - t, z0 + t), (x1 - t, y1, z1), rgba)  # left
    else:
        raise ValueError(open_face)


def front_door(
    b: Builder, name: str, x_back: float, y0: float, y1: float, z0: float, z1: float, thick: float,
    hinge: str, handle: str, travel: float, mass: float, rng: np.random.Generator, semantic: str = "door",
    handle_len: float | None = None, hinge_on: str = "back", opens_towards: Sequence[float] = (-1.0, 0.0, 0.0),
) -> None:  # fmt: skip
    """A panel on the front (its back face at x = x_back) hinged on its left/right/top/bottom edge,
    swinging out towards `opens_towards` (-x: pull; +x: push). The hinge line lies on the panel's
    `hinge_on` face ("back" or "front") at that edge: an overlay door turns about its back edge; a
    panel inset in a frame must turn about the edge on the side it swings to, or its other corner
    would cut into the jamb."""
    panel = box_shape((x_back - thick, y0, z0), (x_back, y1, z1), PART_RGBA, "panel")
    xf = x_back - thick  # front face
    x_hinge = {"back": x_back, "front": xf}[hinge_on]
    m = min(0.06, 0.15 * (y1 - y0), 0.15 * (z1 - z0))  # handle inset from the free edge
    if hinge in ("left", "right"):
        y_h = y1 if hinge == "left" else y0
        y_free = y0 + m if hinge == "left" else y1 - m
        zc = z0 + (z1 - z0) * (0.5 if (z1 - z0) < 1.0 else rng.uniform(0.4, 0.55))
        L = handle_len or min(0.6 * (z1 - z0), rng.uniform(0.1, 0.35))
        hs, gp = handle_shapes(handle, (xf, y_free, zc), -X, Z, L, rng)
        pivot, axis = (x_hinge, y_h, (z0 + z1) / 2), Z
    else:
        z_h = z0 if hinge == "bottom" else z1
        z_free = z1 - m if hinge == "bottom" else z0 + m
        L = handle_len or min(0.7 * (y1 - y0), rng.uniform(0.1, 0.45))
        hs, gp = handle_shapes(handle, (xf, (y0 + y1) / 2, z_free), -X, Y, L, rng)
        pivot, axis = (x_hinge, (y0 + y1) / 2, z_h), Y
    b.revolute(name, [panel, *hs], pivot, axis, opens_towards, travel, mass, semantic, hinge, handle, (gp, -X))


def lid(
    b: Builder, name: str, x0: float, x1: float, y0: float, y1: float, z_bottom: float, thick: float,
    handle: str, travel: float, mass: float, rng: np.random.Generator, round_radius: float | None = None,
    semantic: str = "lid",
) -> None:  # fmt: skip
    """A lid lying on a top face, hinged along its back edge (x = x1), opening upwards."""
    if round_radius is None:
        shapes = [box_shape((x0, y0, z_bottom), (x1, y1, z_bottom + thick), PART_RGBA, "lid")]
    else:
        c = ((x0 + x1) / 2, (y0 + y1) / 2, z_bottom + thick / 2)
        shapes = [cylinder_shape(c, round_radius, thick, "z", PART_RGBA, "lid")]
    top = z_bottom + thick
    m = min(0.04, 0.2 * (x1 - x0))
    hp = (x0 + m, (y0 + y1) / 2, top)  # handle near the front edge, free side
    hs, gp = handle_shapes(handle, hp, Z, Y, min(0.6 * (y1 - y0), rng.uniform(0.06, 0.2)), rng)
    shapes += hs
    b.revolute(name, shapes, (x1, (y0 + y1) / 2, z_bottom), Y, Z, travel, mass, semantic, "top", handle, (gp, Z))


def drawer(
    b: Builder, name: str, x_front: float, front: tuple[float, float, float, float],
    tray: tuple[float, float, float, float], depth: float, handle: str, mass: float, rng: np.random.Generator,
) -> None:  # fmt: skip
    """A drawer sliding out along -x: an overlay front panel (y0, y1, z0, z1) just in front of the
    cabinet face x_front, and an open tray (ty0, ty1, tz0, tz1) inside the cavity behind it."""
    y0, y1, z0, z1 = front
    ty0, ty1, tz0, tz1 = tray
    tf = rng.uniform(0.015, 0.022)
    tw = 0.01  # tray wall
    xb = x_front - GAP
    shapes = [box_shape((xb - tf, y0, z0), (xb, y1, z1), PART_RGBA, "front")]
    xe = x_front + depth  # back of the tray
    shapes += [
        box_shape((xb, ty0, tz0), (xe, ty1, tz0 + tw), PART_RGBA),  # bottom
        box_shape((xb, ty0, tz0 + tw), (xe, ty0 + tw, tz1), PART_RGBA),  # sides
        box_shape((xb, ty1 - tw, tz0 + tw), (xe, ty1, tz1), PART_RGBA),
        box_shape((xe - tw, ty0 + tw, tz0 + tw), (xe, ty1 - tw, tz1), PART_RGBA),  # back
    ]
    hp = (xb - tf, (y0 + y1) / 2, z0 + 0.5 * (z1 - z0))
    hs, gp = handle_shapes(handle, hp, -X, Y, min(0.6 * (y1 - y0), rng.uniform(0.08, 0.3)), rng)
    travel = rng.uniform(0.65, 0.85) * depth
    b.prismatic(name, shapes + hs, -X, travel, mass, "drawer", handle, (gp, -X))


def write_model(model: ObjectModel, urdf_path: Path, obj_id: str, category: str, source: str = "procedural",
                geometry: str | None = None, mode: str | None = None) -> ArticulatedObject:  # fmt: skip
    """Write the URDF (creating parent folders) and return the ArticulatedObject describing it."""
    urdf_path = Path(urdf_path)
    urdf_path.parent.mkdir(parents=True, exist_ok=True)
    urdf_path.write_text(model.robot.to_xml(), encoding="utf-8")
    return ArticulatedObject(
        id=obj_id, category=category, urdf=urdf_path.resolve(), joints=model.joints, source=source,  # type: ignore[arg-type]
        geometry=geometry, mode=mode, meta=model.meta,
    )


def normalizing_scale(model: ObjectModel, min_diagonal: float) -> float:
    """Scale factor that brings the closed bbox diagonal up to `min_diagonal` (1 when already
    larger, or when `min_diagonal` <= 0)."""
    diag = float(np.linalg.norm(model.meta["extent"]))
    return 1.0 if min_diagonal <= 0 or diag >= min_diagonal else min_diagonal / diag


__all__ = ["GAP", "Builder", "ObjectModel", "write_model", "normalizing_scale", "handle_shapes", "front_door", "lid",
           "drawer", "shell", "box_shape", "cylinder_shape", "pick_handle"]  # fmt: skip
