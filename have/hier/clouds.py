"""Point clouds of a MuJoCo scene without rendering (docs/hierarchical.md, "Point clouds").

Points are sampled once on the surface of each chosen geom, in that geom's own frame (a mesh's
vertices are stored in its geom frame), and moved with the geom's pose every step:

    world = geom_xpos[g] + geom_xmat[g] @ local

so point i is the same material point in every frame of an episode (exact correspondences, which
the sub-goal displacement targets rely on). One ``GeomCloud`` holds the points of a set of geoms;
the scene and the gripper are two clouds.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

__all__ = ["GeomCloud", "body_geoms", "sample_geom_surface"]

_BOX, _SPHERE, _CAPSULE, _CYLINDER, _MESH = (int(mujoco.mjtGeom.mjGEOM_BOX), int(mujoco.mjtGeom.mjGEOM_SPHERE),
                                             int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_CYLINDER),
                                             int(mujoco.mjtGeom.mjGEOM_MESH))


def body_geoms(model: mujoco.MjModel, bodies: list[str], group: int | None = None) -> list[int]:
    """Geom ids of the named bodies and of every body below them. ``group``: keep only geoms of
    that MuJoCo group (robosuite: 0 collision, 1 visual); a body with none of that group keeps
    all of its geoms. Raises KeyError naming a body the model lacks."""
    ids = []
    for name in bodies:
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        if b < 0:
            raise KeyError(f"no body {name!r} in the model")
        ids.append(b)
    below = set(ids)
    for b in range(model.nbody):  # parents have smaller ids than their children
        if int(model.body_parentid[b]) in below and b != 0:
            below.add(b)
    out = []
    for b in sorted(below):
        geoms = [g for g in range(model.ngeom) if int(model.geom_bodyid[g]) == b]
        if group is not None and any(int(model.geom_group[g]) == group for g in geoms):
            geoms = [g for g in geoms if int(model.geom_group[g]) == group]
        out += geoms
    return out


def _area(model: mujoco.MjModel, g: int) -> float:
    t, s = int(model.geom_type[g]), model.geom_size[g]
    if t == _BOX:
        a, b, c = 2 * s[:3]
        return float(2 * (a * b + b * c + a * c))
    if t == _SPHERE:
        return float(4 * np.pi * s[0] ** 2)
    if t in (_CAPSULE, _CYLINDER):
        r, h = s[0], 2 * s[1]
        caps = 4 * np.pi * r ** 2 if t == _CAPSULE else 2 * np.pi * r ** 2
        return float(2 * np.pi * r * h + caps)
    if t == _MESH:
        return float(_mesh_triangles(model, g)[1].sum())
    raise ValueError(f"geom {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)!r}: type {t} has no surface sampler")


def _mesh_triangles(model: mujoco.MjModel, g: int) -> tuple[np.ndarray, np.ndarray]:
    """(F, 3, 3) triangles of a mesh geom in its geom frame, (F,) their areas."""
    m = int(model.geom_dataid[g])
    v0, nv = int(model.mesh_vertadr[m]), int(model.mesh_vertnum[m])
    f0, nf = int(model.mesh_faceadr[m]), int(model.mesh_facenum[m])
    verts = np.asarray(model.mesh_vert[v0:v0 + nv], np.float64)
    tri = verts[np.asarray(model.mesh_face[f0:f0 + nf])]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    return tri, area


def sample_geom_surface(model: mujoco.MjModel, g: int, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) points uniform on the surface of geom ``g``, in its geom frame."""
    t, s = int(model.geom_type[g]), np.asarray(model.geom_size[g], np.float64)
    if n == 0:
        return np.zeros((0, 3))
    if t == _BOX:
        face_area = np.array([s[1] * s[2], s[1] * s[2], s[0] * s[2], s[0] * s[2], s[0] * s[1], s[0] * s[1]])
        face = rng.choice(6, size=n, p=face_area / face_area.sum())
        p = rng.uniform(-1.0, 1.0, size=(n, 3))
        axis, sign = face // 2, np.where(face % 2 == 0, 1.0, -1.0)
        p[np.arange(n), axis] = sign
        return p * s[:3]
    if t == _SPHERE:
        d = rng.normal(size=(n, 3))
        return s[0] * d / np.linalg.norm(d, axis=1, keepdims=True)
    if t in (_CAPSULE, _CYLINDER):
        r, h = s[0], s[1]
        side, ends = 2 * np.pi * r * 2 * h, (4 * np.pi * r ** 2 if t == _CAPSULE else 2 * np.pi * r ** 2)
        on_side = rng.random(n) < side / (side + ends)
        out = np.zeros((n, 3))
        k = int(on_side.sum())
        phi = rng.uniform(0, 2 * np.pi, k)
        out[on_side] = np.stack([r * np.cos(phi), r * np.sin(phi), rng.uniform(-h, h, k)], 1)
        m = n - k
        if t == _CAPSULE:  # two hemispheres: a sphere split at the equator and pushed to the ends
            d = rng.normal(size=(m, 3))
            d = r * d / np.linalg.norm(d, axis=1, keepdims=True)
            d[:, 2] += np.where(d[:, 2] >= 0, h, -h)
        else:  # two discs
            rad, phi = r * np.sqrt(rng.random(m)), rng.uniform(0, 2 * np.pi, m)
            d = np.stack([rad * np.cos(phi), rad * np.sin(phi), np.where(rng.random(m) < 0.5, h, -h)], 1)
        out[~on_side] = d
        return out
    if t == _MESH:
        tri, area = _mesh_triangles(model, g)
        f = rng.choice(len(tri), size=n, p=area / area.sum())
        u, v = rng.random(n), rng.random(n)
        flip = u + v > 1
        u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
        a, b, c = tri[f, 0], tri[f, 1], tri[f, 2]
        return a + u[:, None] * (b - a) + v[:, None] * (c - a)
    raise ValueError(f"geom {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)!r}: type {t} has no surface sampler")


@dataclass(frozen=True)
class GeomCloud:
    """``points`` points spread over ``geoms`` in proportion to their surface area.

    local: (P, 3) each point in its geom's frame; geom: (P,) the geom id of each point."""

    local: np.ndarray
    geom: np.ndarray

    @classmethod
    def sample(cls, model: mujoco.MjModel, geoms: list[int], points: int, seed: int) -> GeomCloud:
        """Draw the points once (the geoms' shapes are fixed; only their poses change)."""
        if not geoms:
            raise ValueError("a point cloud needs at least one geom")
        if points < len(geoms):
            raise ValueError(f"{points} points cannot cover {len(geoms)} geoms; use at least one per geom")
        rng = np.random.default_rng(seed)
        area = np.array([_area(model, g) for g in geoms])
        # one point per geom first, so that no small part (a finger pad) vanishes, the rest by area
        counts = 1 + rng.multinomial(points - len(geoms), area / area.sum())
        local = np.concatenate([sample_geom_surface(model, g, int(c), rng) for g, c in zip(geoms, counts)])
        geom = np.repeat(np.asarray(geoms, np.int64), counts)
        return cls(local.astype(np.float64), geom)

    def world(self, data: mujoco.MjData) -> np.ndarray:
        """(P, 3) float32 world positions at the current state (``mj_forward`` or a step done)."""
        pos = data.geom_xpos[self.geom]  # (P, 3)
        rot = data.geom_xmat[self.geom].reshape(-1, 3, 3)  # (P, 3, 3)
        return (pos + np.einsum("pij,pj->pi", rot, self.local)).astype(np.float32)
