"""Scripted demonstrations from simulator state (docs/hierarchical.md, "Demos").

No dataset can be downloaded, so the expert is a waypoint script that reads object poses from the
simulator. A script is a generator of :class:`Waypoint` targets (gripper position, yaw about the
vertical, open / closed); it resumes after each waypoint is reached, so later targets are computed
from the state the earlier ones left (a nut that slipped in the grasp is still placed right).
:func:`waypoint_action` turns a target into the 7-d OSC_POSE delta action (dx dy dz in units of
the controller's 0.05 m, axis-angle in units of 0.5 rad, gripper -1 open / +1 closed).

Gripper yaw 0 is the top-down grasp whose fingers close along world y. Panda joint 7 follows the
yaw, q7 ~ 0.81 - yaw (its rest angle at yaw 0; limits +-2.9), and the controller turns the short way
round, so every planned yaw stays in ``YAW_RANGE`` and each turn is below pi: grasp and place yaws
are planned together (:func:`plan_nut_yaws`, :func:`plan_needle_yaws`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterator

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["Waypoint", "waypoint_action", "follow", "eef_pose", "plan_nut_yaws", "plan_needle_yaws", "SCRIPTS", "run_script", "ScriptResult"]

R_DOWN = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # eef axes (columns) at yaw 0
YAW_RANGE = (-1.7, 3.2)  # rad, planned gripper yaws: q7 within [-2.4, 2.5], room for drift while moving
POS_UNIT, ROT_UNIT = 0.05, 0.5  # the OSC_POSE controller's output at action 1 (m, rad)
MAX_POS_ACTION = 0.6  # speed limit: 3 cm per control step
MAX_ROT_ACTION = 0.4  # 0.2 rad per step: faster turns bend the wrist and elbow instead of turning joint 7
# m, grasp point from the nut centre along the nut's x: on the handle's outer half, so the open fingers
# clear the nut's ring (handle spans: square 0.029-0.079, round 0.035-0.085)
NUT_GRASP = {"SquareNut_main": 0.064, "RoundNut_main": 0.072}


@dataclass(frozen=True)
class Waypoint:
    pos: np.ndarray  # (3,) gripper (grip site) target, world frame
    yaw: float  # rad, gripper yaw about world z
    grip: float  # -1 open, +1 closed
    tol: float = 0.006  # m, reached when the position error is below this (and the yaw error below 0.05 rad)
    max_steps: int = 60  # control steps before the script gives up on this waypoint
    hold: int = 0  # extra steps at the target once reached (the gripper closing)


def _yaw_rot(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def eef_pose(env) -> tuple[np.ndarray, np.ndarray]:
    """(position (3,), rotation (3, 3)) of the grip site."""
    site = env.robots[0].eef_site_id["right"]
    return np.array(env.sim.data.site_xpos[site]), np.array(env.sim.data.site_xmat[site]).reshape(3, 3)


def eef_yaw(rot: np.ndarray) -> float:
    """Yaw of a (near) top-down grip-site rotation: the angle of its x axis from world y."""
    x = rot[:, 0]
    return float(np.arctan2(-x[0], x[1]))


def waypoint_action(env, wp: Waypoint) -> tuple[np.ndarray, float, float]:
    """(action (7,), position error (m), rotation error (rad)) toward ``wp``."""
    pos, rot = eef_pose(env)
    dp = wp.pos - pos
    target = _yaw_rot(wp.yaw) @ R_DOWN
    aa = Rotation.from_matrix(target @ rot.T).as_rotvec()
    a = np.zeros(7)
    a[:3] = np.clip(dp / POS_UNIT, -MAX_POS_ACTION, MAX_POS_ACTION)
    a[3:6] = np.clip(aa / ROT_UNIT, -MAX_ROT_ACTION, MAX_ROT_ACTION)
    a[6] = wp.grip
    return a, float(np.linalg.norm(dp)), float(np.linalg.norm(aa))


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)


def _in_range(*yaws: float) -> bool:
    return all(YAW_RANGE[0] <= y <= YAW_RANGE[1] for y in yaws)


def plan_nut_yaws(nut_yaw: float, peg_yaw: float | None, symmetry: float = np.pi / 2) -> tuple[float, float]:
    """(grasp yaw, place yaw) of the gripper for a nut at ``nut_yaw`` onto a peg at ``peg_yaw``.

    The fingers close across the handle, so grasp yaw = nut yaw (mod pi). The nut turns with the
    gripper; at the peg its yaw must match the peg's modulo ``symmetry`` (a square peg: pi / 2;
    ``peg_yaw`` None: a round peg, any yaw). Among the choices in YAW_RANGE: the handle pointing
    most nearly at the robot when the nut is on the peg (reach), then the smallest turn."""
    best, key = None, None
    for k in range(-2, 3):
        grasp = _wrap(nut_yaw) + k * np.pi
        if abs(grasp) >= np.pi:
            continue
        # a round peg: any nut yaw; the candidates put the handle toward the robot (-x), +-90 deg
        goals = [np.pi + j * np.pi / 4 for j in range(-2, 3)] if peg_yaw is None else \
            [peg_yaw + j * symmetry for j in range(4)]
        turns = sorted({round(_wrap(g - nut_yaw), 9) for g in goals})
        for turn in turns:
            if not _in_range(grasp, grasp + turn):
                continue
            # the handle toward the robot (-x) keeps the far pegs in reach; then the smallest turn
            k_ = (round(float(np.cos(nut_yaw + turn)), 1), abs(turn))
            if key is None or k_ < key:
                best, key = (grasp, grasp + turn), k_
    if best is None:
        raise ValueError(f"no grasp / place yaw pair in {YAW_RANGE} rad for nut yaw {nut_yaw:.2f}")
    return best


def plan_needle_yaws(needle_yaw: float, ring_yaw: float) -> tuple[float, float, float]:
    """(grasp yaw, place yaw, side) for threading: fingers across the needle (grasp yaw = needle yaw
    + pi/2 mod pi), the needle turned onto the ring's axis (its body y) pointing along ``side`` x
    that axis (+1 or -1: the needle may enter the ring from either side). Among the choices in
    YAW_RANGE: the needle not pointing back at the robot (reach), then the smallest turn."""
    axis = np.array([-np.sin(needle_yaw), np.cos(needle_yaw)])
    ring = np.array([-np.sin(ring_yaw), np.cos(ring_yaw)])
    best, key = None, None
    for k in range(-2, 3):
        grasp = _wrap(needle_yaw + np.pi / 2) + k * np.pi
        if abs(grasp) >= np.pi:
            continue
        for side in (1.0, -1.0):
            turn = _wrap(np.arctan2(side * ring[1], side * ring[0]) - np.arctan2(axis[1], axis[0]))
            # the needle pointing away from the robot (+x) keeps the gripper on the near side of the ring
            k_ = (bool(side * ring[0] < -0.3), abs(turn))
            if _in_range(grasp, grasp + turn) and (key is None or k_ < key):
                best, key = (grasp, grasp + turn, side), k_
    if best is None:
        raise ValueError(f"no grasp / place yaw pair in {YAW_RANGE} rad for needle yaw {needle_yaw:.2f}")
    return best


def _body_yaw(env, body: str) -> float:
    w, x, y, z = env.sim.data.xquat[env.sim.model.body_name2id(body)]
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def _body_pos(env, body: str) -> np.ndarray:
    return np.array(env.sim.data.xpos[env.sim.model.body_name2id(body)])


def _place_nut(env, nut: str, peg: str, square: bool) -> Iterator[Waypoint]:
    """Grasp ``nut`` by its handle and drop it over ``peg``."""
    table = float(env.table_offset[2])
    peg_top = _body_pos(env, peg)[2] + 0.1
    nut_pos, nut_yaw = _body_pos(env, nut), _body_yaw(env, nut)
    grasp_yaw, place_yaw = plan_nut_yaws(nut_yaw, _body_yaw(env, peg) if square else None)
    handle = nut_pos + NUT_GRASP[nut] * np.array([np.cos(nut_yaw), np.sin(nut_yaw), 0.0])
    yield Waypoint(handle + [0, 0, 0.1], grasp_yaw, -1.0, tol=0.01, max_steps=80)
    yield Waypoint(handle, grasp_yaw, -1.0, tol=0.004, max_steps=60)
    yield Waypoint(handle, grasp_yaw, 1.0, tol=0.01, max_steps=10, hold=8)
    carry = max(peg_top + 0.05, handle[2] + 0.1)
    pos, _ = eef_pose(env)
    yield Waypoint(np.array([pos[0], pos[1], carry]), grasp_yaw, 1.0, tol=0.01, max_steps=60)
    yield Waypoint(np.array([pos[0], pos[1], carry]), place_yaw, 1.0, tol=0.01, max_steps=60)
    for tol in (0.01, 0.003):  # twice: the second from the re-measured offset
        pos, _ = eef_pose(env)
        offset = pos[:2] - _body_pos(env, nut)[:2]  # grip site from the nut centre, as held
        target = np.r_[_body_pos(env, peg)[:2] + offset, carry]
        yield Waypoint(target, place_yaw, 1.0, tol=tol, max_steps=80)
    # down the peg: the peg pushes the nut a few mm sideways, hence the loose tolerance
    yield Waypoint(np.r_[target[:2], table + 0.03 + (pos[2] - _body_pos(env, nut)[2])], place_yaw, 1.0,
                   tol=0.012, max_steps=60)
    yield Waypoint(eef_pose(env)[0], place_yaw, -1.0, tol=0.02, max_steps=6, hold=6)
    yield Waypoint(eef_pose(env)[0] + [0, 0, 0.1], place_yaw, -1.0, tol=0.02, max_steps=40)


def square_script(env) -> Iterator[Waypoint]:
    yield from _place_nut(env, "SquareNut_main", "peg1", square=True)


def nut_assembly_script(env) -> Iterator[Waypoint]:
    yield from _place_nut(env, "SquareNut_main", "peg1", square=True)
    yield from _place_nut(env, "RoundNut_main", "peg2", square=False)


def threading_script(env) -> Iterator[Waypoint]:
    """Grasp the needle's handle, turn the needle onto the ring's axis, push the tip through."""
    needle, tripod = "needle_root", "tripod_root"
    n_pos, n_yaw = _body_pos(env, needle), _body_yaw(env, needle)
    axis = np.array([-np.sin(n_yaw), np.cos(n_yaw), 0.0])  # the needle points along its body y
    handle = n_pos - 0.06 * axis
    ring = np.array(env.sim.data.site_xpos[env.ring_site])
    r_yaw = _body_yaw(env, tripod)
    r_axis = np.array([-np.sin(r_yaw), np.cos(r_yaw), 0.0])
    grasp, place, sign = plan_needle_yaws(n_yaw, r_yaw)
    yield Waypoint(handle + [0, 0, 0.1], grasp, -1.0, tol=0.01, max_steps=80)
    yield Waypoint(handle, grasp, -1.0, tol=0.004, max_steps=60)
    yield Waypoint(handle, grasp, 1.0, tol=0.01, max_steps=10, hold=8)
    pos, _ = eef_pose(env)
    lift = ring[2] + 0.06
    yield Waypoint(np.array([pos[0], pos[1], lift]), grasp, 1.0, tol=0.01, max_steps=60)
    yield Waypoint(np.array([pos[0], pos[1], lift]), place, 1.0, tol=0.01, max_steps=80)
    for back, tol in ((0.05, 0.01), (0.05, 0.003), (0.0, 0.003)):
        pos, _ = eef_pose(env)
        tip = np.array(env.sim.data.site_xpos[env.tip_site])
        d = sign * r_axis  # the direction the needle moves in along the ring axis
        target = pos + (ring - back * d - tip)  # d is horizontal: the tip goes to the ring's height
        yield Waypoint(target, place, 1.0, tol=tol, max_steps=80)


SCRIPTS: dict[str, Callable[..., Iterator[Waypoint]]] = {
    "square_d2": square_script, "nut_assembly_d0": nut_assembly_script, "threading_d2": threading_script}


@dataclass
class ScriptResult:
    success: bool  # the task's success (after release) at the end
    steps: int  # control steps taken
    stalled: list[int]  # indices of waypoints not reached within their max_steps


def follow(env, wp: Waypoint, on_step: Callable[[np.ndarray], None] | None = None, budget: int | None = None) -> tuple[bool, int]:
    """Step toward ``wp`` until reached (then ``wp.hold`` more steps) or ``wp.max_steps``;
    at most ``budget`` steps. Returns (reached, steps taken)."""
    reached, extra, steps = False, 0, 0
    limit = wp.max_steps + wp.hold if budget is None else min(budget, wp.max_steps + wp.hold)
    while steps < limit:
        a, dp, dr = waypoint_action(env, wp)
        if dp < wp.tol and dr < 0.05:
            reached = True
        if reached:
            if extra >= wp.hold:
                break
            extra += 1
        if on_step is not None:
            on_step(a)
        env.step(a)
        steps += 1
    return reached, steps


def run_script(env, on_step: Callable[[np.ndarray], None] | None = None, max_steps: int = 1000) -> ScriptResult:
    """Run the task's script from the env's current state. ``on_step(action)`` is called before
    each ``env.step(action)`` (the recorder reads the state the action is taken in)."""
    steps, stalled = 0, []
    for i, wp in enumerate(SCRIPTS[env.name](env)):
        if steps >= max_steps:
            break
        reached, n = follow(env, wp, on_step, budget=max_steps - steps)
        steps += n
        if not reached:
            stalled.append(i)
    return ScriptResult(bool(env.success()), steps, stalled)
