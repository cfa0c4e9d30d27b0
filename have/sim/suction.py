"""A floating suction gripper driven by setting its velocity every physics tick.

Executing an action (point g, direction d), as in the authors' environment *(ref)*:

1. teleport the gripper to ``g + offset * d_hat``, its suction axis (local +z) facing ``-d_hat``;
2. approach along ``-d_hat`` at ``speed`` until it touches the object (at most
   ``max_approach_steps`` ticks); when that start is inside or behind other geometry, start
   instead at the far end of the free gap in front of g (see :meth:`SuctionGripper.approach`);
3. weld it to the touched link with a fixed constraint at the contact point (whatever link it
   touched: a contact on the wrong part is a real, if useless, grasp);
4. pull along ``d_hat`` at ``speed`` for ``pull_steps`` ticks, resetting the gripper velocity
   every tick (not applying forces), so the constraint drags the part;
5. release.

Two choices that differ from a naive reimplementation, both to keep results clean:

* The approach is kinematic: the gripper is swept by ``speed * dt`` per tick and touching is
  tested with ``getClosestPoints`` (with conservative advancement: a pure translation cannot
  close a gap of distance s in fewer than s / (speed dt) ticks, so we jump ahead that many ticks).
  The tick at which contact happens is exactly that of the per-tick loop, but no physics step
  runs and the gripper never bumps the part before it grasps it.
* The gripper has collisions disabled (group/mask 0) for its whole life: only the constraint
  couples it to the object, so it cannot jam against the part it is pulling. ``getClosestPoints``
  ignores collision masks, so detection still works.

The gripper is heavy (10 kg, as in the reference) so that the velocity-reset body actually drags a
part through the constraint instead of being dragged back by it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p

from have.sim.config import SuctionConfig

# Far outside every camera frustum; the gripper is parked here whenever it is not acting.
PARK_POSITION = (0.0, 0.0, -50.0)


@dataclass(frozen=True)
class Contact:
    """Where the approach touched the object."""

    link: int  # link index of the object (-1 = base)
    point: np.ndarray  # (3,) world contact point on the object surface
    gripper_position: np.ndarray  # (3,) gripper position at contact
    ticks: int  # approach ticks until contact (0 = already touching at the start pose)


def _quat_z_to(direction: np.ndarray) -> list[float]:
    """Quaternion (x, y, z, w) rotating local +z onto unit vector `direction` (3,)."""
    z = np.array([0.0, 0.0, 1.0])
    c = float(np.dot(z, direction))
    if c < -1.0 + 1e-9:  # opposite: any half-turn about a perpendicular axis
        return [1.0, 0.0, 0.0, 0.0]
    axis = np.cross(z, direction)
    q = np.array([axis[0], axis[1], axis[2], 1.0 + c])
    return (q / np.linalg.norm(q)).tolist()


class SuctionGripper:
    """One floating suction body in one physics client."""

    def __init__(self, client: int, cfg: SuctionConfig, time_step: float):
        self.client = client
        self.cfg = cfg
        self.tick = cfg.speed * time_step  # distance moved per physics tick
        shape = p.createCollisionShape(
            p.GEOM_BOX, halfExtents=list(cfg.half_extents), physicsClientId=client
        )
        self.body = p.createMultiBody(
            baseMass=cfg.mass,
            baseCollisionShapeIndex=shape,
            baseVisualShapeIndex=-1,
            basePosition=PARK_POSITION,
            physicsClientId=client,
        )
        p.setCollisionFilterGroupMask(self.body, -1, 0, 0, physicsClientId=client)
        self.constraint: int | None = None
        self.attached_link: int | None = None

    # -- pose ---------------------------------------------------------------------------------
    def park(self) -> None:
        """Move out of view and stop."""
        p.resetBasePositionAndOrientation(
            self.body, PARK_POSITION, [0, 0, 0, 1], physicsClientId=self.client
        )
        p.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)

    def position(self) -> np.ndarray:
        """Current position (3,)."""
        pos, _ = p.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        return np.asarray(pos)

    # -- primitive ----------------------------------------------------------------------------
    def approach(self, body: int, point: np.ndarray, d_hat: np.ndarray) -> Contact | None:
        """Steps 1-2: sweep from ``point + offset d_hat`` along ``-d_hat``; the first touch or None.

        point, d_hat: (3,) world frame, d_hat unit length. When the sweep touches something well
        before reaching `point` (the nominal start is buried in, or the line is blocked by, other
        geometry: a seat folding towards its backrest, a lid opening towards a tank), the start
        moves to the far end of the free gap in front of `point` and the sweep is redone from
        there: a teleport into (or behind) solid geometry is not a pose a gripper can be in.
        ``Contact.ticks`` always counts from the nominal start.
        """
        contact = self._sweep(body, point, d_hat, self.cfg.offset)
        remaining = None if contact is None else self.cfg.offset - contact.ticks * self.tick
        if remaining is None or remaining <= self.cfg.half_extents[2] + 0.02:
            return contact
        s = self._free_start(body, point, d_hat)
        if s is None:
            return contact
        again = self._sweep(body, point, d_hat, s)
        return again if again is not None else contact

    def _pose(self, pos: np.ndarray, orn: list[float]) -> None:
        p.resetBasePositionAndOrientation(self.body, pos, orn, physicsClientId=self.client)

    def _sweep(self, body: int, point: np.ndarray, d_hat: np.ndarray, start_s: float) -> Contact | None:
        """Sweep from ``point + start_s d_hat`` along ``-d_hat`` until the first touch."""
        cfg, c = self.cfg, self.client
        nominal = point + cfg.offset * d_hat
        orn = _quat_z_to(-d_hat)
        max_ticks = cfg.max_approach_steps
        # ceil: never start closer to the far end than `start_s` (that side may be a wall).
        k = int(np.ceil((cfg.offset - start_s) / self.tick - 1e-9))
        reach = (max_ticks - k) * self.tick + 0.05  # nothing farther can be touched in time
        while k <= max_ticks:
            pos = nominal - k * self.tick * d_hat
            self._pose(pos, orn)
            pts = p.getClosestPoints(self.body, body, reach, physicsClientId=c)
            if not pts:
                return None
            dists = np.array([q[8] for q in pts])
            i = int(np.argmin(dists))  # ties: first, i.e. lowest link index -> deterministic
            if dists[i] <= 0.0:
                q = pts[i]
                return Contact(int(q[4]), np.asarray(q[6]), np.asarray(pos), k)
            # Conservative advancement: a pure translation cannot close a gap of s in fewer
            # than s / tick ticks; the 1e-6 guard keeps an exact gap from jumping past its tick.
            k += max(1, int((dists[i] - 1e-6) / self.tick))
            reach = (max_ticks - k) * self.tick + 0.05
        return None

    def _free_start(self, body: int, point: np.ndarray, d_hat: np.ndarray) -> float | None:
        """Distance s <= offset of the farthest free gripper pose ``point + s d_hat`` in the gap
        next to `point`: walk outwards, first off the surface at `point` (tick strides), then with
        conservative advancement (strides of the clearance, at least a tick) until the next
        touch. None when the gripper never gets free within `offset`."""
        orn = _quat_z_to(-d_hat)
        offset, c = self.cfg.offset, self.client
        s = 0.0
        while True:  # leave the surface the point lies on
            if s > offset:
                return None
            self._pose(point + s * d_hat, orn)
            if not p.getClosestPoints(self.body, body, 0.0, physicsClientId=c):
                break
            s += self.tick
        while True:  # free: advance until something is in the way
            self._pose(point + s * d_hat, orn)
            pts = p.getClosestPoints(self.body, body, offset - s + 0.01, physicsClientId=c)
            if not pts:
                return offset
            gap = min(q[8] for q in pts)
            nxt = s + max(gap - 1e-6, self.tick)
            if nxt >= offset:
                return offset
            self._pose(point + nxt * d_hat, orn)
            if p.getClosestPoints(self.body, body, 0.0, physicsClientId=c):
                return s
            s = nxt

    def attach(self, body: int, contact: Contact) -> None:
        """Step 3: weld the gripper to ``contact.link`` at ``contact.point``, keeping poses."""
        c = self.client
        g_pos, g_orn = p.getBasePositionAndOrientation(self.body, physicsClientId=c)
        if contact.link < 0:
            l_pos, l_orn = p.getBasePositionAndOrientation(body, physicsClientId=c)
        else:  # constraint frames are relative to the link's centre of mass frame
            l_pos, l_orn = p.getLinkState(body, contact.link, physicsClientId=c)[:2]
        pt = contact.point.tolist()
        inv_g = p.invertTransform(g_pos, g_orn)
        inv_l = p.invertTransform(l_pos, l_orn)
        parent_pos, _ = p.multiplyTransforms(*inv_g, pt, [0, 0, 0, 1])
        # Child frame orientation = gripper orientation seen from the link, so the weld holds
        # the current relative pose instead of snapping the two frames together.
        child_pos, child_orn = p.multiplyTransforms(*inv_l, pt, g_orn)
        self.constraint = p.createConstraint(
            self.body,
            -1,
            body,
            contact.link,
            p.JOINT_FIXED,
            [0, 0, 0],
            parent_pos,
            child_pos,
            parentFrameOrientation=[0, 0, 0, 1],
            childFrameOrientation=child_orn,
            physicsClientId=c,
        )
        p.changeConstraint(self.constraint, maxForce=self.cfg.max_force, physicsClientId=c)
        self.attached_link = contact.link

    def pull(self, d_hat: np.ndarray) -> None:
        """Step 4: drive the gripper along ``d_hat`` at ``speed`` for ``pull_steps`` ticks."""
        c = self.client
        v = (self.cfg.speed * d_hat).tolist()
        zero = [0.0, 0.0, 0.0]
        for _ in range(self.cfg.pull_steps):
            p.resetBaseVelocity(self.body, v, zero, physicsClientId=c)
            p.stepSimulation(physicsClientId=c)

    def release(self) -> None:
        """Step 5: drop the constraint and park."""
        if self.constraint is not None:
            p.removeConstraint(self.constraint, physicsClientId=self.client)
        self.constraint = None
        self.attached_link = None
        self.park()
