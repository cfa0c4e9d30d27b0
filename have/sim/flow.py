"""Ground-truth flows and history-action transforms, from link poses alone (pure numpy).

Link poses are stacked as ``poses: (L+1, 4, 4)`` world-from-link homogeneous matrices, row 0 for
the base and row ``l + 1`` for link ``l``; link ids follow PyBullet (-1 = base), so a point with
link id ``l`` uses row ``l + 1``. Every function here is vectorised over points.

* 3D articulation flow (3DAF): where each point would go under a small articulation of a joint in
  its opening direction, normalised so the largest per-point norm is 1.
* Observation flow: each point of an earlier observation moved rigidly with its link's pose change.
* History actions: a contact point moves with its link; a direction rotates with it.
"""

from __future__ import annotations

import numpy as np

FLOW_EPS = 0.01  # articulation step of the GT 3DAF (rad or m), paper / FlowBot3D convention


def pose_matrix(position, quaternion) -> np.ndarray:
    """(4, 4) homogeneous matrix from a position (3,) and a PyBullet quaternion (x, y, z, w)."""
    x, y, z, w = (float(v) for v in quaternion)
    rot = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    m = np.eye(4)
    m[:3, :3] = rot
    m[:3, 3] = position
    return m


def relative_poses(poses_from: np.ndarray, poses_to: np.ndarray) -> np.ndarray:
    """Per-link world-frame motion ``T_to @ inv(T_from)``: (L+1, 4, 4)."""
    rot_t = np.transpose(poses_from[:, :3, :3], (0, 2, 1))
    inv = np.zeros_like(poses_from)
    inv[:, :3, :3] = rot_t
    inv[:, :3, 3] = -np.einsum("lij,lj->li", rot_t, poses_from[:, :3, 3])
    inv[:, 3, 3] = 1.0
    return poses_to @ inv


def move_with_links(
    points: np.ndarray, link_ids: np.ndarray, poses_from: np.ndarray, poses_to: np.ndarray
) -> np.ndarray:
    """Points (P, 3) rigidly attached to links `link_ids` (P,), moved from one pose set to another.

    Returns (P, 3) float64.
    """
    rel = relative_poses(poses_from, poses_to)[np.asarray(link_ids) + 1]  # (P, 4, 4)
    pts = np.asarray(points, dtype=np.float64)
    return np.einsum("pij,pj->pi", rel[:, :3, :3], pts) + rel[:, :3, 3]


def observation_flow(
    points: np.ndarray, link_ids: np.ndarray, poses_from: np.ndarray, poses_to: np.ndarray
) -> np.ndarray:
    """GT observation flow (P, 3) float32: displacement of each earlier point with its link."""
    moved = move_with_links(points, link_ids, poses_from, poses_to)
    return (moved - np.asarray(points, dtype=np.float64)).astype(np.float32)


def transform_action(
    point: np.ndarray,
    direction: np.ndarray,
    link: int,
    poses_from: np.ndarray,
    poses_to: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Map an action recorded at `poses_from` to `poses_to`.

    point, direction: (3,) world frame at record time; link: PyBullet link id (-1 = base) the
    point belongs to. Returns (point (3,), direction (3,)) in the world frame now: the point moved
    with its link, the direction rotated with it (its norm kept).
    """
    rel = relative_poses(poses_from[link + 1 : link + 2], poses_to[link + 1 : link + 2])[0]
    pt = rel[:3, :3] @ np.asarray(point, dtype=np.float64) + rel[:3, 3]
    d = rel[:3, :3] @ np.asarray(direction, dtype=np.float64)
    return pt, d


def joint_axis_world(child_pose: np.ndarray, axis_local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint line in the world: (origin (3,), unit axis (3,)).

    URDF puts the joint frame at the child link frame, and PyBullet reports the joint axis in that
    frame, so the axis passes through the child link origin.
    """
    axis = child_pose[:3, :3] @ np.asarray(axis_local, dtype=np.float64)
    return child_pose[:3, 3].copy(), axis / np.linalg.norm(axis)


def rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    """(3, 3) rotation by `angle` (rad) about unit `axis` (Rodrigues)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def articulation_displacement(
    points: np.ndarray,
    moving: np.ndarray,
    kind: str,
    origin: np.ndarray,
    axis: np.ndarray,
    amount: float,
) -> np.ndarray:
    """Exact displacement (P, 3) of `points` (P, 3) under a joint motion of `amount` (rad or m).

    moving: (P,) bool, points on the joint's child link or its descendants; others get 0.
    """
    pts = np.asarray(points, dtype=np.float64)
    out = np.zeros_like(pts)
    if kind == "revolute":
        rot = rotation_about(axis, amount)
        rel = pts[moving] - origin
        out[moving] = rel @ rot.T - rel
    elif kind == "prismatic":
        out[moving] = amount * axis
    else:
        raise ValueError(f"unknown joint kind {kind!r}")
    return out


def normalize_flow(flow: np.ndarray) -> np.ndarray:
    """Scale (P, 3) so the largest per-point norm is 1 (all-zero stays zero); float32."""
    flow = np.asarray(flow, dtype=np.float64)
    norms = np.linalg.norm(flow, axis=1)
    m = norms.max() if norms.size else 0.0
    return (flow / m if m > 0 else flow).astype(np.float32)


def articulation_flow(
    points: np.ndarray,
    moving: np.ndarray,
    kind: str,
    origin: np.ndarray,
    axis: np.ndarray,
    opening_sign: float,
    eps: float = FLOW_EPS,
) -> np.ndarray:
    """GT 3DAF (P, 3) float32: displacement under ``opening_sign * eps``, max norm 1."""
    return normalize_flow(
        articulation_displacement(points, moving, kind, origin, axis, opening_sign * eps)
    )
