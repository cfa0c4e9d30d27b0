"""The articulated-object environment: open one joint of a fixed-base object with a suction gripper.

One :class:`ArticulatedEnv` owns one PyBullet DIRECT client (several can live in one process
without interfering) and loads one :class:`~have.sim.objects.ArticulatedObject` at a time.
Physics: gravity 0, 1/240 s ticks, object base fixed, self-collision off, every joint motor
disabled (PyBullet's default velocity motor would otherwise hold each joint with ~240 N),
fixed links merged into their parents (a constraint on a welded handle link would be silently
ignored; merged, a grasp on the handle drags the part it belongs to).

Quasi-static actions: after each pull the part is released and its joint velocities are zeroed
(no gravity, no damping: it would otherwise coast forever), and a small overshoot past a joint limit
is clamped back to the limit.

Typical use::

    with ArticulatedEnv(EnvConfig()) as env:
        obs = env.reset(obj, joint=None, seed=0, viewpoint="fixed")
        for _ in range(30):
            res = env.oracle_step()
            if res.success:
                break
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pybullet as p

from have.sim import flow as F
from have.sim.camera import Camera, fixed_viewpoint, sample_viewpoint, subsample
from have.sim.config import EnvConfig
from have.sim.objects import ArticulatedObject, JointInfo
from have.sim.suction import Contact, SuctionGripper

ViewpointKind = Literal["random", "fixed"]

# Step outcomes (StepResult.reason).
OK = "ok"  # contact made and the pull executed (the part may or may not have moved)
NO_CONTACT = "no_contact"  # no candidate touched the object within the approach budget
INVALID_ACTION = "invalid_action"  # every candidate had a NaN/inf point or a zero direction
NO_VISIBLE_PART = "no_visible_part"  # the policy had no visible point on the target part
SIM_UNSTABLE = "sim_unstable"  # NaN / exploding state after the pull; state rolled back
REASONS = (OK, NO_CONTACT, INVALID_ACTION, NO_VISIBLE_PART, SIM_UNSTABLE)


@dataclass(frozen=True, eq=False)
class Observation:
    """What the camera saw, plus the simulator state it was taken in (for GT labels).

    Arrays are never modified in place by the environment.
    """

    points: np.ndarray  # (P, 3) float32 world-frame object points
    link_ids: np.ndarray  # (P,) int32 PyBullet link index of each point (-1 = base)
    part_mask: np.ndarray  # (P,) bool: point on the target joint's child link or its descendants
    link_poses: np.ndarray  # (L+1, 4, 4) float64 world-from-link; row 0 base, row l+1 link l
    q: float  # target joint value (rad or m)
    opened_fraction: float  # JointInfo.opened_fraction(q), unclipped
    eye: np.ndarray  # (3,) camera position
    target: np.ndarray  # (3,) camera look-at point
    visible_pixels: int  # object pixels before subsampling
    visible_part_pixels: int  # target-part pixels before subsampling


@dataclass(frozen=True, eq=False)
class StepResult:
    """Outcome of one action."""

    contact: bool  # some candidate touched the object and the pull ran
    reason: str  # one of REASONS
    delta_q: float  # q_after - q_before of the target joint (rad or m, signed)
    progress: float  # opened fraction after - before (positive = opening)
    opened_fraction: float  # after the step, unclipped
    success: bool  # opened_fraction >= cfg.success_threshold
    hit_limit: bool  # grasped the target part and it ended at one of its joint limits
    obs: Observation  # the observation after the step
    obs_flow: np.ndarray  # (P, 3) float32 GT flow of the PREVIOUS observation's points
    attempts: int  # candidates tried (approaches run)
    candidate: int  # index of the candidate that made contact, -1 if none
    contact_link: int | None  # object link touched (-1 base), None without contact
    contact_point: np.ndarray | None  # (3,) world contact point at grasp time
    on_part: bool  # the contact link belongs to the target part
    step: int  # number of steps taken in this episode, this one included


@dataclass(frozen=True, eq=False)
class EnvState:
    """Handle from :meth:`ArticulatedEnv.save`; free it with :meth:`ArticulatedEnv.discard`."""

    state_id: int
    obs: Observation
    steps: int
    rng_state: dict
    object_id: str
    joint: str


_LIBC = ctypes.CDLL(None)


@contextlib.contextmanager
def _quiet_stdout():
    """Silence C-level prints on fd 1 (URDF_MERGE_FIXED_LINKS chats about every link), so that
    e.g. ``have rollout --json`` prints exactly one JSON object."""
    sys.stdout.flush()
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # stdout replaced by a non-file
        fd = 1
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
        yield
    finally:
        _LIBC.fflush(None)  # C stdio buffers when stdout is not a tty: drain into /dev/null
        os.dup2(saved, fd)
        os.close(saved)


class ArticulatedEnv:
    """Suction-gripper environment for one articulated object at a time. See module doc."""

    def __init__(self, cfg: EnvConfig | None = None):
        self.cfg = cfg if cfg is not None else EnvConfig()
        self.client = p.connect(p.DIRECT)
        self.body: int | None = None
        self.object: ArticulatedObject | None = None
        self.joint: JointInfo | None = None
        self.gripper: SuctionGripper | None = None
        self.camera: Camera | None = None
        self._urdf: str | None = None
        self._obs: Observation | None = None
        self._steps = 0
        self._rng = np.random.default_rng(0)
        self._saved: set[int] = set()

    # -- lifetime -----------------------------------------------------------------------------
    def close(self) -> None:
        """Disconnect the physics client (idempotent)."""
        if self.client is not None and self.client >= 0:
            with contextlib.suppress(p.error):
                p.disconnect(physicsClientId=self.client)
        self.client = -1

    def __enter__(self) -> "ArticulatedEnv":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):  # best effort; close() is the contract
        with contextlib.suppress(Exception):
            self.close()

    # -- loading ------------------------------------------------------------------------------
    def _load(self, obj: ArticulatedObject) -> None:
        c = self.client
        p.resetSimulation(physicsClientId=c)
        self._saved.clear()  # resetSimulation drops saved states
        p.setPhysicsEngineParameter(deterministicOverlappingPairs=1, physicsClientId=c)
        p.setGravity(0, 0, 0, physicsClientId=c)
        p.setTimeStep(self.cfg.time_step, physicsClientId=c)
        flags = p.URDF_MERGE_FIXED_LINKS if self.cfg.merge_fixed_links else 0
        if not obj.urdf.is_file():
            raise FileNotFoundError(f"object {obj.id!r}: URDF not found: {obj.urdf}")
        with _quiet_stdout():
            try:
                body = p.loadURDF(str(obj.urdf), useFixedBase=True, flags=flags, physicsClientId=c)
            except p.error as e:
                raise ValueError(f"object {obj.id!r}: PyBullet cannot load {obj.urdf}: {e}") from e
        self.body = body
        n = p.getNumJoints(body, physicsClientId=c)
        self._n_links = n
        self._joint_index: dict[str, int] = {}
        self._link_index: dict[str, int] = {}
        self._parent = np.full(n, -1, dtype=np.int64)
        self._axis_local = np.zeros((n, 3))
        self._movable: list[int] = []
        self._limits = np.zeros((n, 2))
        for j in range(n):
            info = p.getJointInfo(body, j, physicsClientId=c)
            self._joint_index[info[1].decode()] = j
            self._link_index[info[12].decode()] = j
            self._parent[j] = info[16]
            self._axis_local[j] = info[13]
            self._limits[j] = info[8], info[9]
            if info[2] in (p.JOINT_REVOLUTE, p.JOINT_PRISMATIC):
                self._movable.append(j)
        # Without this PyBullet's default motor holds every joint in place.
        p.setJointMotorControlArray(
            body, self._movable, p.VELOCITY_CONTROL, forces=[0.0] * len(self._movable),
            physicsClientId=c,
        )
        self.gripper = SuctionGripper(c, self.cfg.suction, self.cfg.time_step)
        self._urdf = str(obj.urdf)

    def _resolve_joint(self, obj: ArticulatedObject, name: str | None) -> tuple[JointInfo, int]:
        info = obj.joint(name)
        if info.name not in self._joint_index:
            have = ", ".join(self._joint_index) or "(none)"
            raise KeyError(f"object {obj.id!r}: joint {info.name!r} not in the URDF ({have})")
        j = self._joint_index[info.name]
        if j not in self._movable:
            raise ValueError(f"object {obj.id!r}: joint {info.name!r} is not revolute/prismatic")
        return info, j

    def _subtree(self, j: int) -> np.ndarray:
        """Link ids that move with joint j: its child link and every descendant."""
        inside = np.zeros(self._n_links, dtype=bool)
        inside[j] = True
        for k in range(j + 1, self._n_links):  # PyBullet orders links parent-first
            if self._parent[k] >= 0 and inside[self._parent[k]]:
                inside[k] = True
        return np.flatnonzero(inside).astype(np.int32)

    # -- reset --------------------------------------------------------------------------------
    def reset(
        self,
        obj: ArticulatedObject,
        joint: str | None = None,
        seed: int = 0,
        viewpoint: ViewpointKind = "random",
        start_fraction: float = 0.0,
    ) -> Observation:
        """Start an episode on `obj`'s joint `joint` (None: its first) and return the first view.

        Every listed joint starts closed (JointInfo.closed); the target joint starts at
        ``closed + start_fraction * (open - closed)``. `seed` fixes the random viewpoint and the
        point subsampling of every render of the episode. The object is reloaded only when its
        URDF changes (which invalidates saved states).
        """
        if viewpoint not in ("random", "fixed"):
            raise ValueError(f"viewpoint must be 'random' or 'fixed', got {viewpoint!r}")
        if self._urdf != str(obj.urdf) or self.body is None:
            self._load(obj)
        self.object = obj
        self.joint, self._j = self._resolve_joint(obj, joint)
        self._moving_links = self._subtree(self._j)
        c, b = self.client, self.body
        # Everything movable at rest: listed joints closed, unlisted ones at 0 clipped to limits.
        closed = {self._joint_index[ji.name]: ji.closed for ji in obj.joints
                  if ji.name in self._joint_index}
        for j in self._movable:
            lo, hi = self._limits[j]
            q = closed.get(j, float(np.clip(0.0, lo, hi)) if hi > lo else 0.0)
            p.resetJointState(b, j, q, 0.0, physicsClientId=c)
        self.gripper.release()
        target = self._object_center() + np.asarray(self.cfg.camera.target_offset)
        if start_fraction:
            ji = self.joint
            p.resetJointState(b, self._j, ji.closed + start_fraction * (ji.open - ji.closed), 0.0,
                              physicsClientId=c)
        ss = np.random.SeedSequence(int(seed))
        view_seq, sample_seq = ss.spawn(2)
        vp = (sample_viewpoint(np.random.default_rng(view_seq), self.cfg.camera)
              if viewpoint == "random" else fixed_viewpoint(self.cfg.camera))
        self.camera = Camera(vp.eye(target), target, self.cfg.image_size, self.cfg.camera)
        self.viewpoint = vp
        self._rng = np.random.default_rng(sample_seq)
        self._steps = 0
        self._obs = self.render()
        return self._obs

    def _object_center(self) -> np.ndarray:
        c, b = self.client, self.body
        boxes = [p.getAABB(b, -1, physicsClientId=c)]
        boxes += [p.getAABB(b, j, physicsClientId=c) for j in range(self._n_links)]
        lo = np.min([bx[0] for bx in boxes], axis=0)
        hi = np.max([bx[1] for bx in boxes], axis=0)
        return (lo + hi) / 2.0

    # -- state queries ------------------------------------------------------------------------
    @property
    def obs(self) -> Observation:
        """The current observation."""
        return self._obs

    @property
    def steps(self) -> int:
        """Steps taken in this episode."""
        return self._steps

    @property
    def q(self) -> float:
        """Current value of the target joint."""
        return float(p.getJointState(self.body, self._j, physicsClientId=self.client)[0])

    @property
    def opened_fraction(self) -> float:
        return self.joint.opened_fraction(self.q)

    def link_poses(self) -> np.ndarray:
        """(L+1, 4, 4) world-from-link poses now (row 0 base COM frame, row l+1 URDF link l)."""
        c, b = self.client, self.body
        pos, orn = p.getBasePositionAndOrientation(b, physicsClientId=c)
        poses = [F.pose_matrix(pos, orn)]
        if self._n_links:
            states = p.getLinkStates(b, list(range(self._n_links)), computeForwardKinematics=1,
                                     physicsClientId=c)
            poses += [F.pose_matrix(s[4], s[5]) for s in states]
        return np.stack(poses)

    def render(self) -> Observation:
        """Render the current state (consumes the episode's subsampling stream)."""
        pts, links = self.camera.render(self.client, self.body)
        idx = subsample(len(pts), self.cfg.points, self._rng)
        points = pts[idx].astype(np.float32)
        link_ids = links[idx]
        q = self.q
        return Observation(
            points=points,
            link_ids=link_ids,
            part_mask=np.isin(link_ids, self._moving_links),
            link_poses=self.link_poses(),
            q=q,
            opened_fraction=self.joint.opened_fraction(q),
            eye=self.camera.eye.copy(),
            target=self.camera.target.copy(),
            visible_pixels=int(len(pts)),
            visible_part_pixels=int(np.isin(links, self._moving_links).sum()),
        )

    # -- ground truth -------------------------------------------------------------------------
    def _opening_sign(self, ji: JointInfo) -> float:
        return 1.0 if ji.open >= ji.closed else -1.0

    def gt_flow(self, obs: Observation | None = None, joints: str = "target") -> np.ndarray:
        """GT 3DAF (P, 3) float32 of `obs` (default: the current one), at the state it was taken.

        Per point: displacement under +0.01 (rad or m) of the joint in its opening direction,
        normalised so the largest norm is 1; zero on links that do not move with the joint.
        joints: "target" (the episode's joint) or "all" (every listed joint, FlowBot3D style:
        a point moves with each joint it hangs from; normalised once over the sum).
        """
        obs = self._obs if obs is None else obs
        if joints == "target":
            names = [self.joint.name]
        elif joints == "all":
            names = [ji.name for ji in self.object.joints if ji.name in self._joint_index]
        else:
            raise ValueError(f"joints must be 'target' or 'all', got {joints!r}")
        disp = np.zeros((len(obs.points), 3))
        for name in names:
            ji = self.object.joint(name)
            j = self._joint_index[name]
            origin, axis = F.joint_axis_world(obs.link_poses[j + 1], self._axis_local[j])
            moving = np.isin(obs.link_ids, self._subtree(j))
            disp += F.articulation_displacement(
                obs.points, moving, ji.kind, origin, axis, self._opening_sign(ji) * F.FLOW_EPS
            )
        return F.normalize_flow(disp)

    def gt_candidates(
        self, obs: Observation | None = None, k: int | None = None, probe: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """Up to k GT contact candidates on the visible target part: (points (k', 3), dirs (k', 3)).

        Ordered by flow magnitude (bins of 0.02 of the max), ties broken by how far forward the
        point sits along its pull direction (the first thing a gripper coming back along the flow
        would touch: e.g. a handle's front face). With `probe` (and `obs` the current
        observation), candidates are dry-run with the kinematic approach (no physics, nothing
        moves) and only those whose approach lands on the target part are kept, trying at most
        cfg.oracle_probes of them; if none does, the unprobed order is returned. This is
        privileged information, like the flow itself: it stops the oracle from pulling where the
        approach is blocked (e.g. a lid folding against a backrest). k' = 0 when no part point is
        visible. k defaults to cfg.top_k.
        """
        obs = self._obs if obs is None else obs
        k = self.cfg.top_k if k is None else k
        flow = self.gt_flow(obs).astype(np.float64)
        norms = np.linalg.norm(flow, axis=1)
        idx = np.flatnonzero(obs.part_mask & (norms > 1e-6))
        if idx.size == 0:
            return np.zeros((0, 3)), np.zeros((0, 3))
        dirs = flow[idx] / norms[idx, None]
        pts = obs.points[idx].astype(np.float64)
        forward = np.einsum("pi,pi->p", pts, dirs)
        order = np.lexsort((-forward, np.floor((1.0 - norms[idx]) / 0.02)))
        # Drop repeats (points sampled with replacement), keep order.
        _, first = np.unique(pts[order], axis=0, return_index=True)
        order = order[np.sort(first)]
        if probe and obs is self._obs and self.cfg.oracle_probes > 0:
            good = []
            for i in order[: self.cfg.oracle_probes]:
                ct = self.gripper.approach(self.body, pts[i], dirs[i])
                if ct is not None and ct.link in self._moving_links:
                    good.append(i)
                    if len(good) == k:
                        break
            self.gripper.park()
            if good:
                order = np.asarray(good)
        order = order[:k]
        return pts[order], dirs[order]

    def gt_action(self, obs: Observation | None = None) -> tuple[np.ndarray, np.ndarray] | None:
        """The GT action (point (3,), unit direction (3,)), or None when no part point is visible."""
        pts, dirs = self.gt_candidates(obs, k=1)
        return (pts[0], dirs[0]) if len(pts) else None

    # -- acting -------------------------------------------------------------------------------
    def oracle_step(self) -> StepResult:
        """One step of the GT policy (top-k GT candidates; a no-op if the part is not visible)."""
        pts, dirs = self.gt_candidates()
        if len(pts) == 0:
            return self.noop_step(NO_VISIBLE_PART)
        return self.step(pts, dirs)

    def noop_step(self, reason: str) -> StepResult:
        """Count a step in which nothing was executed (e.g. the policy found no visible part)."""
        self._steps += 1
        return self._result(False, reason, self._obs, self._obs, 0, -1, None)

    def step(self, point: np.ndarray, direction: np.ndarray) -> StepResult:
        """Execute one suction action; candidates are tried in order until one touches.

        point, direction: (3,) or (k, 3) world frame; at most cfg.top_k rows are used; a
        direction need not be unit length. Never raises for a bad action or a physics blow-up:
        see StepResult.reason.
        """
        pts = np.atleast_2d(np.asarray(point, dtype=np.float64))[: self.cfg.top_k]
        dirs = np.atleast_2d(np.asarray(direction, dtype=np.float64))[: len(pts)]
        self._steps += 1
        prev = self._obs
        contact: Contact | None = None
        attempts, used, d_hat = 0, -1, None
        for i in range(min(len(pts), len(dirs))):
            g, d = pts[i], dirs[i]
            norm = float(np.linalg.norm(d))
            if not (np.all(np.isfinite(g)) and np.isfinite(norm) and norm > 1e-9):
                continue
            attempts += 1
            d_hat = d / norm
            contact = self.gripper.approach(self.body, g, d_hat)
            if contact is not None:
                used = i
                break
        if contact is None:
            self.gripper.park()
            reason = NO_CONTACT if attempts else INVALID_ACTION
            return self._result(False, reason, prev, prev, attempts, -1, None)

        q_before = self._joint_values()
        self.gripper.attach(self.body, contact)
        self.gripper.pull(d_hat)
        self.gripper.release()
        q_after, stable = self._settle()
        if not stable:
            for j, q in zip(self._movable, q_before):
                p.resetJointState(self.body, j, q, 0.0, physicsClientId=self.client)
            return self._result(True, SIM_UNSTABLE, prev, prev, attempts, used, contact)
        obs = self.render()
        self._obs = obs
        return self._result(True, OK, prev, obs, attempts, used, contact)

    def _joint_values(self) -> list[float]:
        states = p.getJointStates(self.body, self._movable, physicsClientId=self.client)
        return [s[0] for s in states]

    def _settle(self) -> tuple[list[float], bool]:
        """Stop every joint, clamp small limit overshoots; report whether the state is sane."""
        c, b = self.client, self.body
        qs = self._joint_values()
        stable = True
        out = []
        for j, q in zip(self._movable, qs):
            lo, hi = self._limits[j]
            if not np.isfinite(q):
                stable = False
                out.append(q)
                continue
            if hi > lo:
                slack = self.cfg.unstable_overshoot * (hi - lo)
                if q < lo - slack or q > hi + slack:
                    stable = False
                q = float(np.clip(q, lo, hi))
            out.append(q)
            p.resetJointState(b, j, q, 0.0, physicsClientId=c)
        if stable:
            pos = self.link_poses()[:, :3, 3]
            stable = bool(np.all(np.isfinite(pos))) and float(
                np.abs(pos - pos[0]).max()) < 100.0
        return out, stable

    def _result(self, contact: bool, reason: str, prev: Observation, obs: Observation,
                attempts: int, used: int, ct: Contact | None) -> StepResult:
        ji = self.joint
        on_part = ct is not None and ct.link in self._moving_links
        lo, hi = min(ji.lower, ji.upper), max(ji.lower, ji.upper)
        tol = 1e-3 * max(hi - lo, 1e-9)
        at_limit = obs.q <= lo + tol or obs.q >= hi - tol
        flow = (F.observation_flow(prev.points, prev.link_ids, prev.link_poses, obs.link_poses)
                if obs is not prev else np.zeros_like(prev.points))
        return StepResult(
            contact=contact,
            reason=reason,
            delta_q=obs.q - prev.q,
            progress=obs.opened_fraction - prev.opened_fraction,
            opened_fraction=obs.opened_fraction,
            success=obs.opened_fraction >= self.cfg.success_threshold,
            hit_limit=bool(on_part and reason == OK and at_limit),
            obs=obs,
            obs_flow=flow,
            attempts=attempts,
            candidate=used,
            contact_link=None if ct is None else ct.link,
            contact_point=None if ct is None else ct.point.copy(),
            on_part=bool(on_part),
            step=self._steps,
        )

    # -- history actions ----------------------------------------------------------------------
    def link_of_point(self, point: np.ndarray, obs: Observation) -> int:
        """Link id of the point of `obs` nearest to `point` (3,)."""
        d = np.linalg.norm(obs.points - np.asarray(point, dtype=np.float32), axis=1)
        return int(obs.link_ids[int(np.argmin(d))])

    def transform_action(
        self,
        point: np.ndarray,
        direction: np.ndarray,
        source: Observation | np.ndarray,
        link: int | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Map an action recorded in an earlier state to the current state.

        source: the Observation the action was chosen on, or its link poses (L+1, 4, 4);
        link: the link the point belongs to (default: that of the nearest point of `source`,
        which then must be an Observation). Returns (point (3,), direction (3,)): the point moved
        with its link, the direction rotated with it.
        """
        if isinstance(source, Observation):
            poses = source.link_poses
            if link is None:
                link = self.link_of_point(point, source)
        else:
            poses = np.asarray(source)
            if link is None:
                raise ValueError("link is required when source is a pose array")
        return F.transform_action(point, direction, link, poses, self.link_poses())

    def image(self, size: int = 256) -> np.ndarray:
        """The scene in colour from the episode's camera: (size, size, 3) uint8 (videos, figures)."""
        if self.camera is None:
            raise RuntimeError("ArticulatedEnv.image needs a reset env (no camera yet)")
        return self.camera.image(self.client, size)

    # -- save / restore -----------------------------------------------------------------------
    def save(self) -> EnvState:
        """Snapshot physics (p.saveState) and the env's own state (observation, step count,
        subsampling stream). Valid until the object's URDF changes; free with discard()."""
        sid = p.saveState(physicsClientId=self.client)
        self._saved.add(sid)
        return EnvState(sid, self._obs, self._steps, self._rng.bit_generator.state,
                        self.object.id, self.joint.name)

    def restore(self, state: EnvState) -> None:
        """Return to a saved state (same object and joint as when saved)."""
        if state.state_id not in self._saved:
            raise ValueError("this saved state belongs to a previous object load (or was discarded)")
        if state.object_id != self.object.id or state.joint != self.joint.name:
            raise ValueError(f"state saved on {state.object_id}/{state.joint}, env is on "
                             f"{self.object.id}/{self.joint.name}")
        p.restoreState(stateId=state.state_id, physicsClientId=self.client)
        self.gripper.release()
        self._obs = state.obs
        self._steps = state.steps
        self._rng.bit_generator.state = state.rng_state

    def discard(self, state: EnvState) -> None:
        """Free a saved state's memory."""
        if state.state_id in self._saved:
            p.removeState(state.state_id, physicsClientId=self.client)
            self._saved.discard(state.state_id)
