"""The pick-up environment: lift an object of unknown centre of mass with a spatula (paper Sec. 6.2).

The object (:mod:`have.uneven.objects`, long axis x) rests across two fixed supports centred at
``+-support_at * L``. An action is a lift point: the spatula, a thin plate of ``spatula_size``,
starts just under the object's bottom at the point's x (clamped so that it clears the supports),
rises ``lift_height`` at ``lift_speed`` and holds ``settle_steps`` ticks; then the outcome is read:

* ``tilt``: angle of the object's long axis above the horizontal (rad; > 0 when the +x end rose,
  i.e. the CoM lies on the -x side of the lift point);
* ``rise``: how far the CoM rose (m); ``dropped``: it ended more than 2 cm below its rest height;
* success: not dropped, ``|tilt| <= tilt_threshold`` and ``rise >= rise_threshold``.

Between attempts the object is put back at rest, so every decision of an episode sees the same
scene (the appearance never shows the CoM; only the history does). Gravity is on (it is what
tilts the object). The spatula is a dynamic body held by a fixed constraint whose pivot is moved
each tick, so contacts are resolved by the solver rather than by teleporting.

The class mirrors the interface of :class:`have.sim.articulated.ArticulatedEnv` that the data
builders, policies and the episode loop use (``reset``, ``obs``, ``step``, ``gt_flow``,
``gt_candidates``, ``save``/``restore``, ...): the lift is the object's one pseudo-joint
(:data:`have.uneven.objects.LIFT_JOINT`), its "opened fraction" is 1 after a successful lift and 0
otherwise, and an action's direction is ignored (the spatula always lifts straight up).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p

from have.sim import flow as F
from have.sim.articulated import INVALID_ACTION, OK, Observation, StepResult, _quiet_stdout
from have.sim.camera import Camera, fixed_viewpoint, sample_viewpoint, subsample
from have.sim.objects import ArticulatedObject
from have.uneven.config import UnevenEnvConfig

__all__ = ["UnevenEnv", "LiftResult", "UP", "lift_offset"]

UP = np.array([0.0, 0.0, 1.0])  # the direction of every lift
_DROP = 0.02  # m below the rest height of the CoM: the object fell
_PARK = np.array([0.0, 0.0, -5.0])  # where the spatula waits between lifts


@dataclass(frozen=True, eq=False)
class LiftResult(StepResult):
    """A :class:`StepResult` plus what the lift did (``delta_q`` is the CoM rise too)."""

    lift_x: float  # lift point along the object's long axis, object frame (m), after clamping
    clamped: bool  # the requested point was over a support or beyond an end, and was moved in
    tilt: float  # rad, > 0 when the +x end rose
    rise: float  # CoM rise (m)
    dropped: bool  # the object fell


def lift_offset(lift_x: float | np.ndarray, com_x: float, length: float) -> np.ndarray:
    """Signed offset of lift points from the CoM, in half-lengths: (x - c) / (L / 2)."""
    return (np.asarray(lift_x, dtype=np.float64) - com_x) / (length / 2)


@dataclass(frozen=True, eq=False)
class UnevenState:
    """Handle from :meth:`UnevenEnv.save` (the object is at rest between lifts: nothing else to keep)."""

    obs: Observation
    steps: int
    rng_state: dict
    object_id: str


class UnevenEnv:
    """One PyBullet DIRECT client with the pick-up scene; one object at a time. See module doc."""

    def __init__(self, cfg: UnevenEnvConfig | None = None):
        self.cfg = cfg or UnevenEnvConfig()
        self.client = p.connect(p.DIRECT)
        self.object: ArticulatedObject | None = None
        self.joint = None
        self.body: int | None = None
        self.camera: Camera | None = None
        self.capture_peak: int = 0  # > 0: keep an image of that size at the top of each lift (videos)
        self.peak_image: np.ndarray | None = None
        self._obs: Observation | None = None
        self._steps = 0
        self._rng = np.random.default_rng(0)

    def close(self) -> None:
        if self.client is not None and p.isConnected(self.client):
            p.disconnect(self.client)
        self.client = None

    def __enter__(self) -> "UnevenEnv":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):  # best effort; close() is the contract
        try:
            self.close()
        except Exception:
            pass

    # -- scene --------------------------------------------------------------------------------
    def _load(self, obj: ArticulatedObject) -> None:
        c, cfg = self.client, self.cfg
        p.resetSimulation(physicsClientId=c)
        p.setGravity(0, 0, -cfg.gravity, physicsClientId=c)
        p.setTimeStep(cfg.time_step, physicsClientId=c)
        meta = obj.meta
        self.length = float(meta["length"])
        self.com_local = np.asarray(meta["com"], dtype=np.float64)
        sx, sy, sz = cfg.support_size
        self.support_top = sz
        floor = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=c)
        self._bodies = [p.createMultiBody(0, floor, physicsClientId=c)]
        box = p.createCollisionShape(p.GEOM_BOX, halfExtents=[sx / 2, sy / 2, sz / 2], physicsClientId=c)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=[sx / 2, sy / 2, sz / 2], rgbaColor=[0.3, 0.3, 0.35, 1],
                                  physicsClientId=c)
        at = cfg.support_at * self.length
        self._bodies += [p.createMultiBody(0, box, vis, basePosition=[s * at, 0, sz / 2], physicsClientId=c)
                         for s in (-1.0, 1.0)]
        with _quiet_stdout():
            self.body = p.loadURDF(str(obj.urdf), [0, 0, sz], physicsClientId=c)
        wx, wy, wz = cfg.spatula_size
        spat = p.createCollisionShape(p.GEOM_BOX, halfExtents=[wx / 2, wy / 2, wz / 2], physicsClientId=c)
        svis = p.createVisualShape(p.GEOM_BOX, halfExtents=[wx / 2, wy / 2, wz / 2], rgbaColor=[0.8, 0.8, 0.85, 1],
                                   physicsClientId=c)
        self.spatula = p.createMultiBody(0.5, spat, svis, basePosition=_PARK.tolist(), physicsClientId=c)
        self._drive = p.createConstraint(self.spatula, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0],
                                         _PARK.tolist(), physicsClientId=c)
        for b in self._bodies + [self.body, self.spatula]:
            p.changeDynamics(b, -1, lateralFriction=cfg.friction, physicsClientId=c)
        # every lift starts from the pose as loaded (bottom face on the supports), not from a settled
        # one: settling would tilt each rod by ~1e-4 rad depending on its CoM, a leak into the view
        self._rest = p.getBasePositionAndOrientation(self.body, physicsClientId=c)
        self._rest_link = self._link_pose()
        self._urdf = str(obj.urdf)
        # the spatula may lift between the supports' inner edges, minus its own half length
        self.lift_limit = at - sx / 2 - wx / 2 - 1e-3

    def _put_back(self) -> None:
        c = self.client
        p.resetBasePositionAndOrientation(self.body, *self._rest, physicsClientId=c)
        p.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0], physicsClientId=c)
        p.resetBasePositionAndOrientation(self.spatula, _PARK.tolist(), [0, 0, 0, 1], physicsClientId=c)
        p.resetBaseVelocity(self.spatula, [0, 0, 0], [0, 0, 0], physicsClientId=c)
        p.changeConstraint(self._drive, _PARK.tolist(), maxForce=self.cfg.max_force, physicsClientId=c)

    def _link_pose(self) -> np.ndarray:
        """(4, 4) world-from-object frame now (PyBullet reports the CoM frame; the URDF frame is the
        object's bottom centre)."""
        pos, orn = p.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        t = F.pose_matrix(pos, orn)
        t[:3, 3] -= t[:3, :3] @ self.com_local
        return t

    # -- reset --------------------------------------------------------------------------------
    def reset(self, obj: ArticulatedObject, joint: str | None = None, seed: int = 0, viewpoint: str = "random",
              start_fraction: float = 0.0) -> Observation:
        """Start an episode on `obj` at rest and return the first view. `joint` and
        `start_fraction` exist for the articulated interface: the one joint is the lift, and a
        pick-up always starts at rest. `seed` fixes the viewpoint and the point subsampling."""
        if viewpoint not in ("random", "fixed"):
            raise ValueError(f"viewpoint must be 'random' or 'fixed', got {viewpoint!r}")
        if obj.source != "uneven" or "com" not in obj.meta:
            raise ValueError(f"object {obj.id!r} is not an uneven object (source {obj.source!r}); the pick-up "
                             f"environment needs one built by the uneven_assets stage")
        if self.body is None or self._urdf != str(obj.urdf):
            self._load(obj)
        self.object = obj
        self.joint = obj.joint(joint)
        self._put_back()
        view_seq, sample_seq = np.random.SeedSequence(int(seed)).spawn(2)
        vp = (sample_viewpoint(np.random.default_rng(view_seq), self.cfg.camera) if viewpoint == "random"
              else fixed_viewpoint(self.cfg.camera))
        target = self._rest_link[:3, 3] + np.array([0.0, 0.0, 0.01]) + np.asarray(self.cfg.camera.target_offset)
        self.camera = Camera(vp.eye(target), target, self.cfg.image_size, self.cfg.camera)
        self.viewpoint = vp
        self._rng = np.random.default_rng(sample_seq)
        self._steps = 0
        self.peak_image = None
        self._obs = self.render()
        return self._obs

    # -- state queries ------------------------------------------------------------------------
    @property
    def obs(self) -> Observation:
        return self._obs

    @property
    def steps(self) -> int:
        return self._steps

    @property
    def q(self) -> float:
        return 0.0

    @property
    def opened_fraction(self) -> float:
        return 0.0

    @property
    def com_world(self) -> np.ndarray:
        """(3,) the CoM at rest, world frame (privileged: labels, oracle and analyses only)."""
        return self._rest_link[:3, :3] @ self.com_local + self._rest_link[:3, 3]

    def link_poses(self) -> np.ndarray:
        """(1, 4, 4) world-from-object pose now."""
        return self._link_pose()[None]

    def render(self) -> Observation:
        """Render the object at rest (consumes the episode's subsampling stream)."""
        pts, links = self.camera.render(self.client, self.body)
        idx = subsample(len(pts), self.cfg.points, self._rng)
        return Observation(
            points=pts[idx].astype(np.float32), link_ids=links[idx], part_mask=np.ones(len(idx), dtype=bool),
            link_poses=self.link_poses(), q=0.0, opened_fraction=0.0, eye=self.camera.eye.copy(),
            target=self.camera.target.copy(), visible_pixels=int(len(pts)), visible_part_pixels=int(len(pts)))

    def lift_coordinate(self, point: np.ndarray) -> float | np.ndarray:
        """World points' coordinate along the object's long axis at rest (object frame, m):
        point (3,) -> float, points (N, 3) -> (N,)."""
        t = self._rest_link
        x = (np.asarray(point, dtype=np.float64) - t[:3, 3]) @ t[:3, 0]  # row 0 of R^T: the long axis
        return float(x) if x.ndim == 0 else x

    # -- ground truth -------------------------------------------------------------------------
    def gt_flow(self, obs: Observation | None = None, joints: str = "target") -> np.ndarray:
        """The "pick-up flow" (P, 3) float32 of `obs`: per point a vertical vector whose length is the
        point's distance from the CoM divided by the object's length (paper App. B.1), so the
        action point is the point of *smallest* flow. `joints` exists for the articulated interface."""
        obs = self._obs if obs is None else obs
        d = np.linalg.norm(obs.points.astype(np.float64) - self.com_world, axis=1) / self.length
        return (d[:, None] * UP).astype(np.float32)

    def gt_candidates(self, obs: Observation | None = None, k: int | None = None,
                      probe: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """The k visible points nearest the CoM (smallest pick-up flow), each with the up direction."""
        obs = self._obs if obs is None else obs
        k = self.cfg.top_k if k is None else k
        mag = np.linalg.norm(self.gt_flow(obs), axis=1)
        order = np.argsort(mag, kind="stable")[:k]
        pts = obs.points[order].astype(np.float64)
        return pts, np.tile(UP, (len(pts), 1))

    def gt_action(self, obs: Observation | None = None) -> tuple[np.ndarray, np.ndarray] | None:
        pts, dirs = self.gt_candidates(obs, k=1)
        return (pts[0], dirs[0]) if len(pts) else None

    # -- acting -------------------------------------------------------------------------------
    def oracle_step(self) -> LiftResult:
        pts, dirs = self.gt_candidates()
        return self.step(pts, dirs)

    def noop_step(self, reason: str) -> LiftResult:
        self._steps += 1
        return self._result(False, reason, self._obs, np.zeros_like(self._obs.points), 0.0, False, 0.0, 0.0, False,
                            None, attempts=0)

    def step(self, point: np.ndarray, direction: np.ndarray | None = None) -> LiftResult:
        """Lift at the first finite row of `point` ((3,) or (k, 3), world frame); `direction` is
        ignored (the spatula lifts straight up). Never raises for a bad action."""
        pts = np.atleast_2d(np.asarray(point, dtype=np.float64))
        finite = [g for g in pts if np.all(np.isfinite(g))]
        self._steps += 1
        prev = self._obs
        if not finite:
            return self._result(False, INVALID_ACTION, prev, np.zeros_like(prev.points), 0.0, False, 0.0, 0.0, False,
                                None, attempts=len(pts))
        x_req = self.lift_coordinate(finite[0])
        x = float(np.clip(x_req, -self.lift_limit, self.lift_limit))
        contact, lifted_pose, tilt, rise, dropped = self._lift(x)
        rel = lifted_pose @ np.linalg.inv(self._rest_link)
        flow = (prev.points.astype(np.float64) @ rel[:3, :3].T + rel[:3, 3] - prev.points).astype(np.float32)
        self._put_back()
        self._obs = self.render()
        where = self._rest_link[:3, :3] @ np.array([x, 0.0, 0.0]) + self._rest_link[:3, 3]
        return self._result(contact, OK, self._obs, flow, x, abs(x - x_req) > 1e-9, tilt, rise, dropped, where,
                            attempts=1)

    def _lift(self, x: float) -> tuple[bool, np.ndarray, float, float, bool]:
        """Run one lift at object-frame x; (contact, world-from-object pose at the top, tilt, rise, dropped)."""
        c, cfg = self.client, self.cfg
        t = self._rest_link
        start = t[:3, :3] @ np.array([x, 0.0, 0.0]) + t[:3, 3]
        start[2] = self.support_top - cfg.spatula_size[2] / 2 - 2e-3
        p.resetBasePositionAndOrientation(self.spatula, start.tolist(), [0, 0, 0, 1], physicsClientId=c)
        p.changeConstraint(self._drive, start.tolist(), maxForce=cfg.max_force, physicsClientId=c)
        com0 = self.com_world
        dz = cfg.lift_speed * cfg.time_step
        ticks = int(round((cfg.lift_height + 2e-3) / dz))
        contact = False
        pivot = start.copy()
        for i in range(ticks):
            pivot[2] += dz
            p.changeConstraint(self._drive, pivot.tolist(), maxForce=cfg.max_force, physicsClientId=c)
            p.stepSimulation(physicsClientId=c)
            if not contact and i % 10 == 0:
                contact = bool(p.getContactPoints(self.spatula, self.body, physicsClientId=c))
        for _ in range(cfg.settle_steps):
            p.stepSimulation(physicsClientId=c)
        contact = contact or bool(p.getContactPoints(self.spatula, self.body, physicsClientId=c))
        pose = self._link_pose()
        if self.capture_peak:
            self.peak_image = self.camera.image(c, self.capture_peak)
        axis = pose[:3, 0]
        tilt = float(np.arcsin(np.clip(axis[2], -1.0, 1.0)))
        com = pose[:3, :3] @ self.com_local + pose[:3, 3]
        rise = float(com[2] - com0[2])
        return contact, pose, tilt, rise, bool(rise < -_DROP)

    def _result(self, contact: bool, reason: str, obs: Observation, flow: np.ndarray, x: float, clamped: bool,
                tilt: float, rise: float, dropped: bool, where: np.ndarray | None, attempts: int) -> LiftResult:
        cfg = self.cfg
        success = bool(reason == OK and contact and not dropped and abs(tilt) <= cfg.tilt_threshold
                       and rise >= cfg.rise_threshold)
        done = 1.0 if success else 0.0
        return LiftResult(
            contact=contact, reason=reason, delta_q=rise, progress=done, opened_fraction=done, success=success,
            hit_limit=False, obs=obs, obs_flow=flow, attempts=attempts, candidate=0 if attempts and reason == OK else -1,
            contact_link=None, contact_point=None if where is None else where.copy(),  # nothing stays held
            on_part=contact, step=self._steps, lift_x=x, clamped=clamped, tilt=tilt, rise=rise, dropped=dropped)

    # -- history actions ----------------------------------------------------------------------
    def link_of_point(self, point: np.ndarray, obs: Observation) -> int:
        return -1

    def transform_action(self, point: np.ndarray, direction: np.ndarray, source, link: int | None = None):
        """The object is back at rest before every decision: an earlier action applies unchanged."""
        return np.asarray(point, dtype=np.float64).copy(), np.asarray(direction, dtype=np.float64).copy()

    def image(self, size: int = 256) -> np.ndarray:
        if self.camera is None:
            raise RuntimeError("UnevenEnv.image needs a reset env (no camera yet)")
        return self.camera.image(self.client, size)

    # -- save / restore -----------------------------------------------------------------------
    def save(self) -> UnevenState:
        return UnevenState(self._obs, self._steps, self._rng.bit_generator.state, self.object.id)

    def restore(self, state: UnevenState) -> None:
        if state.object_id != self.object.id:
            raise ValueError(f"state saved on {state.object_id}, env is on {self.object.id}")
        self._put_back()
        self._obs, self._steps = state.obs, state.steps
        self._rng.bit_generator.state = state.rng_state

    def discard(self, state: UnevenState) -> None:
        pass
