"""A tiny URDF writer for objects built from primitives (boxes, cylinders, meshes).

The procedural objects and the multimodal doors are described as a :class:`Robot` of
:class:`Link` s, each a list of :class:`Shape` s (used for both visual and collision), joined by
:class:`Joint` s. :meth:`Robot.to_xml` writes deterministic text (fixed float formatting, fixed
element order), so the same model always gives the same bytes.

Inertials are computed, not guessed: a link's mass is spread over its shapes in proportion to
their volume, and the inertia tensor about the centre of mass is the sum of each shape's own
tensor (solid box / solid cylinder, rotated into the link frame) plus the parallel-axis term.
A shape whose volume is unknown (a mesh without ``extent``) carries no mass.

Pure Python + numpy; nothing here imports pybullet.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace
from typing import Literal, Sequence

import numpy as np

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Box:
    size: Vec3  # full edge lengths along the shape's local x, y, z (m)


@dataclass(frozen=True)
class Cylinder:
    radius: float  # m
    length: float  # m, along the shape's local z (URDF convention)


@dataclass(frozen=True)
class Mesh:
    filename: str  # as written into the URDF (relative to the URDF file, or absolute)
    scale: Vec3 = (1.0, 1.0, 1.0)
    extent: Vec3 | None = None  # bounding-box size, only used to give the mesh mass/inertia


Geometry = Box | Cylinder | Mesh


@dataclass(frozen=True)
class Shape:
    """One primitive, written both as <visual> and as <collision> of its link."""

    geometry: Geometry
    xyz: Vec3 = (0.0, 0.0, 0.0)  # pose of the primitive in the link frame
    rpy: Vec3 = (0.0, 0.0, 0.0)
    rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)
    name: str | None = None  # optional, e.g. "handle"; written as the visual's name


@dataclass(frozen=True)
class Link:
    name: str
    shapes: tuple[Shape, ...] = ()
    mass: float = 0.0  # kg; 0 with no shapes gives an empty link (e.g. the root of a PartNet file)
    com: Vec3 | None = None  # centre of mass in the link frame; None: that of uniform density
    # (an uneven object's CoM is set here: PyBullet's changeDynamics cannot move it)


@dataclass(frozen=True)
class Joint:
    name: str
    type: Literal["revolute", "prismatic", "continuous", "fixed"]
    parent: str
    child: str
    xyz: Vec3 = (0.0, 0.0, 0.0)  # joint frame (= child link frame) in the parent link frame
    rpy: Vec3 = (0.0, 0.0, 0.0)
    axis: Vec3 = (0.0, 0.0, 1.0)  # in the joint frame; unit length
    lower: float = 0.0
    upper: float = 0.0
    effort: float = 1000.0  # only informative: the environment disables joint motors
    velocity: float = 10.0
    damping: float = 0.0  # N m s/rad or N s/m; PyBullet reads <dynamics damping>


@dataclass(frozen=True)
class Robot:
    name: str
    links: tuple[Link, ...]
    joints: tuple[Joint, ...] = ()

    def link(self, name: str) -> Link:
        for lk in self.links:
            if lk.name == name:
                return lk
        raise KeyError(f"robot {self.name!r} has no link {name!r}")

    def scaled(self, s: float) -> "Robot":
        """Uniformly scaled copy: lengths x s, prismatic limits x s, masses x s^3."""
        if s == 1.0:
            return self
        links = tuple(
            replace(lk, mass=lk.mass * s**3, shapes=tuple(_scale_shape(sh, s) for sh in lk.shapes))
            for lk in self.links
        )
        joints = []
        for j in self.joints:
            lim = s if j.type == "prismatic" else 1.0
            # Damping keeps the same time constant: it scales like mass (prismatic) or mass*L^2.
            damp = j.damping * (s**3 if j.type == "prismatic" else s**5)
            joints.append(
                replace(j, xyz=_mul(j.xyz, s), lower=j.lower * lim, upper=j.upper * lim, damping=damp)
            )
        return replace(self, links=links, joints=tuple(joints))

    def to_xml(self) -> str:
        """Deterministic URDF text."""
        root = ET.Element("robot", name=self.name)
        for lk in self.links:
            root.append(_link_xml(lk))
        for j in self.joints:
            root.append(_joint_xml(j))
        ET.indent(root, space="  ")
        return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


# ----------------------------------------------------------------------------------------------
# geometry helpers (also used by the samplers to compute bounding boxes)


def rpy_matrix(rpy: Sequence[float]) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def shape_volume(g: Geometry) -> float:
    if isinstance(g, Box):
        return g.size[0] * g.size[1] * g.size[2]
    if isinstance(g, Cylinder):
        return math.pi * g.radius**2 * g.length
    if g.extent is None:
        return 0.0
    return g.extent[0] * g.extent[1] * g.extent[2] * g.scale[0] * g.scale[1] * g.scale[2]


def _half_extents(g: Geometry) -> np.ndarray:
    if isinstance(g, Box):
        return np.asarray(g.size, dtype=float) / 2
    if isinstance(g, Cylinder):
        return np.array([g.radius, g.radius, g.length / 2])
    if g.extent is None:
        return np.zeros(3)
    return np.asarray(g.extent, dtype=float) * np.asarray(g.scale, dtype=float) / 2


def shape_aabb(sh: Shape, offset: Sequence[float] = (0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned box of a shape (link frame + `offset`); exact for boxes, tight for cylinders
    only when axis-aligned (conservative otherwise)."""
    rot = np.abs(rpy_matrix(sh.rpy))
    half = rot @ _half_extents(sh.geometry)
    c = np.asarray(sh.xyz, dtype=float) + np.asarray(offset, dtype=float)
    return c - half, c + half


def _solid_inertia(g: Geometry, m: float) -> np.ndarray:
    """Inertia tensor of a solid primitive about its own centre, in its own frame."""
    if isinstance(g, Cylinder):
        r, h = g.radius, g.length
        ixx = m * (3 * r**2 + h**2) / 12
        return np.diag([ixx, ixx, m * r**2 / 2])
    a, b, c = 2 * _half_extents(g)
    return np.diag([m * (b * b + c * c), m * (a * a + c * c), m * (a * a + b * b)]) / 12


def link_inertial(lk: Link) -> tuple[np.ndarray, np.ndarray]:
    """(centre of mass in the link frame, 3x3 inertia about it in the link frame)."""
    vols = np.array([shape_volume(sh.geometry) for sh in lk.shapes], dtype=float)
    if lk.mass <= 0 or vols.sum() <= 0:
        return np.zeros(3), np.eye(3) * 1e-6
    masses = lk.mass * vols / vols.sum()
    centres = np.array([sh.xyz for sh in lk.shapes], dtype=float)
    com = (masses[:, None] * centres).sum(0) / lk.mass
    inertia = np.zeros((3, 3))
    for sh, m, c in zip(lk.shapes, masses, centres):
        if m <= 0:
            continue
        r = rpy_matrix(sh.rpy)
        d = c - com
        inertia += r @ _solid_inertia(sh.geometry, m) @ r.T + m * (d @ d * np.eye(3) - np.outer(d, d))
    if lk.com is not None:  # the same mass about a moved centre: parallel-axis shift
        d = np.asarray(lk.com, dtype=float) - com
        inertia = inertia + lk.mass * (d @ d * np.eye(3) - np.outer(d, d))
        com = com + d
    # Thin panels can make one principal moment tiny; a floor keeps the solver well conditioned.
    floor = 1e-6 + 1e-4 * lk.mass * float(np.max(np.abs(centres - com))) ** 2
    return com, inertia + np.eye(3) * floor


# ----------------------------------------------------------------------------------------------
# XML


def fmt(v: float) -> str:
    """Fixed, platform-independent float text: 7 decimals, trailing zeros stripped, no -0."""
    s = f"{v:.7f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def _vec(v: Sequence[float]) -> str:
    return " ".join(fmt(x) for x in v)


def _mul(v: Sequence[float], s: float) -> Vec3:
    return (v[0] * s, v[1] * s, v[2] * s)


def _scale_shape(sh: Shape, s: float) -> Shape:
    g = sh.geometry
    if isinstance(g, Box):
        g2: Geometry = Box(_mul(g.size, s))
    elif isinstance(g, Cylinder):
        g2 = Cylinder(g.radius * s, g.length * s)
    else:
        g2 = replace(g, scale=_mul(g.scale, s))
    return replace(sh, geometry=g2, xyz=_mul(sh.xyz, s))


def _geometry_xml(parent: ET.Element, g: Geometry) -> None:
    geo = ET.SubElement(parent, "geometry")
    if isinstance(g, Box):
        ET.SubElement(geo, "box", size=_vec(g.size))
    elif isinstance(g, Cylinder):
        ET.SubElement(geo, "cylinder", radius=fmt(g.radius), length=fmt(g.length))
    else:
        ET.SubElement(geo, "mesh", filename=g.filename, scale=_vec(g.scale))


def _link_xml(lk: Link) -> ET.Element:
    el = ET.Element("link", name=lk.name)
    if lk.mass > 0:
        com, inertia = link_inertial(lk)
        inert = ET.SubElement(el, "inertial")
        ET.SubElement(inert, "origin", xyz=_vec(com), rpy="0 0 0")
        ET.SubElement(inert, "mass", value=fmt(lk.mass))
        i = inertia
        ET.SubElement(
            inert, "inertia",
            ixx=fmt(i[0, 0]), ixy=fmt(i[0, 1]), ixz=fmt(i[0, 2]),
            iyy=fmt(i[1, 1]), iyz=fmt(i[1, 2]), izz=fmt(i[2, 2]),
        )  # fmt: skip
    for k, sh in enumerate(lk.shapes):
        vis = ET.SubElement(el, "visual", name=sh.name or f"{lk.name}_{k}")
        ET.SubElement(vis, "origin", xyz=_vec(sh.xyz), rpy=_vec(sh.rpy))
        _geometry_xml(vis, sh.geometry)
        mat = ET.SubElement(vis, "material", name=f"{lk.name}_{k}_mat")
        ET.SubElement(mat, "color", rgba=_vec(sh.rgba))
    for sh in lk.shapes:
        col = ET.SubElement(el, "collision")
        ET.SubElement(col, "origin", xyz=_vec(sh.xyz), rpy=_vec(sh.rpy))
        _geometry_xml(col, sh.geometry)
    return el


def _joint_xml(j: Joint) -> ET.Element:
    el = ET.Element("joint", name=j.name, type=j.type)
    ET.SubElement(el, "parent", link=j.parent)
    ET.SubElement(el, "child", link=j.child)
    ET.SubElement(el, "origin", xyz=_vec(j.xyz), rpy=_vec(j.rpy))
    if j.type != "fixed":
        ET.SubElement(el, "axis", xyz=_vec(j.axis))
        lim = {"effort": fmt(j.effort), "velocity": fmt(j.velocity)}
        if j.type != "continuous":
            lim = {"lower": fmt(j.lower), "upper": fmt(j.upper), **lim}
        ET.SubElement(el, "limit", **lim)
        ET.SubElement(el, "dynamics", damping=fmt(j.damping), friction="0")
    return el


__all__ = [
    "Box", "Cylinder", "Mesh", "Shape", "Link", "Joint", "Robot",
    "rpy_matrix", "shape_volume", "shape_aabb", "link_inertial", "fmt",
]  # fmt: skip
