"""The goal-reaching low level (docs/hierarchical.md, "Low level"): from a sub-goal gripper cloud to
gripper motions, without learning.

The sub-goal cloud and the current gripper cloud share their points (point i is the same material
point), so the rigid motion between them is a least-squares fit (Kabsch). Applied to the grip
site's pose it gives the target pose; the gripper goes there along safe waypoints (up to a carry
height, over, down, as the scripts do) and then switches open <-> closed: every sub-goal of the
demos is a frame where the gripper switches (or the episode's end).
"""

from __future__ import annotations

import numpy as np

from have.hier.scripted import YAW_RANGE, Waypoint, eef_pose, eef_yaw

__all__ = ["rigid_fit", "subgoal_pose", "reach_waypoints"]

CARRY = 0.08  # m, clearance above the higher of start and target when travelling between them
TRAVEL = 0.04  # m, moves shorter than this (horizontal) go straight


def rigid_fit(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R (3, 3), t (3,)) minimising sum |R src_i + t - dst_i|^2 (Kabsch, no reflection). src, dst: (P, 3)."""
    src, dst = np.asarray(src, np.float64), np.asarray(dst, np.float64)
    cs, cd = src.mean(0), dst.mean(0)
    h = (src - cs).T @ (dst - cd)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return r, cd - r @ cs


def subgoal_pose(env, gripper_now: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, float]:
    """(grip-site position (3,), yaw) that moves the gripper cloud ``gripper_now`` (P, 3) onto ``goal`` (P, 3):
    the fitted rotation applied to the grip site, its turn about the vertical as the yaw."""
    pos, rot = eef_pose(env)
    r, t = rigid_fit(gripper_now, goal)
    target_rot = r @ rot
    yaw_now, yaw = eef_yaw(rot), eef_yaw(target_rot)
    # the turn of a yaw is only defined mod 2 pi: of its equivalents in the scripts' range (joint 7),
    # the one nearest the current yaw (the demos never turn by more than pi at once)
    options = [yaw + 2 * np.pi * k for k in range(-2, 3) if YAW_RANGE[0] <= yaw + 2 * np.pi * k <= YAW_RANGE[1]]
    yaw = min(options, key=lambda y: abs(y - yaw_now)) if options else float(np.clip(yaw, *YAW_RANGE))
    return r @ pos + t, float(yaw)


def reach_waypoints(env, target: np.ndarray, yaw: float, grip: float) -> list[Waypoint]:
    """Waypoints from the current pose to ``target`` with gripper command ``grip`` held: straight
    when close, else up to CARRY above the higher end, across, and down."""
    pos, _ = eef_pose(env)
    if np.linalg.norm(target[:2] - pos[:2]) < TRAVEL:
        return [Waypoint(target, yaw, grip, tol=0.006, max_steps=60)]
    top = max(pos[2], target[2]) + CARRY
    # over the target precisely before going down: a held nut comes down onto its peg vertically
    return [Waypoint(np.r_[pos[:2], top], yaw, grip, tol=0.015, max_steps=40),
            Waypoint(np.r_[target[:2], top], yaw, grip, tol=0.004, max_steps=100),
            Waypoint(target, yaw, grip, tol=0.006, max_steps=60)]

