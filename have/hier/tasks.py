"""The hierarchical tasks on robosuite 1.5 (paper App. "Generation-Verification for Hierarchical
Policy Learning"; docs/hierarchical.md, "Tasks"): Square D2, Nut Assembly D0 and Threading D2.

Our own task code on robosuite's ``ManipulationEnv`` (MimicGen's targets robosuite 1.4 and is
licensed for non-commercial use only). Every task:

* resets reproducibly for a seed: :meth:`HierTask.reset` reseeds the env's generator (robot joint
  noise) and every placement sampler from that one seed;
* counts success only once the gripper has let go (robosuite's nut success fires while the nut is
  still held): the nut tasks need every nut on its peg and no contact between gripper and nut;
* names the bodies of its scene cloud (the task objects) and of its gripper cloud.

Placement ranges, x / y relative to the table centre (m), yaw (rad); "D0" = robosuite's defaults:

=============  ==========================================================================
square_d2      nut x [-0.25, 0.10], y [-0.25, 0.25]; peg x [-0.25, 0.10], y [-0.25, 0.25], yaw
               [0, pi/2]; nut and peg at least ``PEG_CLEARANCE`` apart. MimicGen's x range is
               [-0.25, 0.25]: beyond x ~ 0.18 a top-down Panda grasp is out of reach (the elbow
               locks straight and OSC stalls), so x is narrowed to 0.10 (docs/hierarchical.md).
nut_assembly   robosuite's NutAssembly: square nut x [-0.115, -0.11], y [0.11, 0.225], round nut
_d0            y [-0.225, -0.11]; pegs fixed at (0.23, +-0.10). Both nuts must be placed.
threading_d2   needle x [-0.2, 0.05], y [-0.25, -0.15], yaw [-7pi/6, pi/6]; tripod x [-0.1, 0.15],
               y [0.1, 0.2], yaw [-5pi/6, -pi/6]; success: the needle tip within 0.012 m of the
               ring centre.
=============  ==========================================================================
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from robosuite.controllers import load_composite_controller_config
from robosuite.environments.manipulation.manipulation_env import ManipulationEnv
from robosuite.environments.manipulation.nut_assembly import NutAssembly, NutAssemblySquare
from robosuite.models.arenas import TableArena
from robosuite.models.tasks import ManipulationTask
from robosuite.utils.placement_samplers import SequentialCompositeSampler, UniformRandomSampler

from have.hier.objects import NeedleObject, TripodObject

__all__ = ["TASKS", "HierTask", "make_task", "SquareD2", "NutAssemblyD0", "ThreadingD2", "yaw_quat"]

PEG_CLEARANCE = 0.15  # m, square_d2: nut centre to peg centre at reset, so the nut never starts on the peg
SETTLE_STEPS = 10  # control steps (0.5 s) with the arm still after a reset, part of the reset
GRIPPER_BODIES = ["gripper0_right_right_gripper"]  # the Panda hand and both fingers below it


def yaw_quat(yaw: float) -> np.ndarray:
    """(w, x, y, z) quaternion of a rotation by ``yaw`` about z (MuJoCo's order)."""
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def _seed_samplers(sampler, rng: np.random.Generator) -> None:
    sampler.rng = rng
    for s in getattr(sampler, "samplers", {}).values():
        _seed_samplers(s, rng)


class HierTask:
    """What the demos, policies and evaluation need of a task (mixed into the robosuite env)."""

    name: str
    scene_bodies: list[str]  # bodies of the scene cloud (task objects; the table and robot excluded)
    gripper_bodies: list[str] = GRIPPER_BODIES

    def reset(self, seed: int) -> dict:
        """Reset to the initial state of episode ``seed``; returns robosuite's observation dict."""
        rng = np.random.default_rng(seed)
        self.rng = rng
        _seed_samplers(self.placement_initializer, rng)
        obs = super().reset()
        # the samplers drop objects from a few cm: let them come to rest before the episode starts
        hold = np.zeros(self.action_dim)
        hold[-1] = -1.0
        for _ in range(SETTLE_STEPS):
            obs, *_ = self.step(hold)
        return obs

    def gripper_touches(self, obj) -> bool:
        return bool(self.check_contact(self.robots[0].gripper["right"], obj))

    def success(self) -> bool:
        raise NotImplementedError


def _nut_on_peg(env: NutAssembly, i: int) -> bool:
    pos = env.sim.data.body_xpos[env.obj_body_id[env.nuts[i].name]]
    return bool(env.on_peg(pos, i))


class SquareD2(HierTask, NutAssemblySquare):
    """The square nut onto the square peg; nut and peg placed over most of the table."""

    name = "square_d2"
    scene_bodies = ["SquareNut_main", "peg1"]
    NUT_X, NUT_Y = (-0.25, 0.10), (-0.25, 0.25)
    PEG_X, PEG_Y, PEG_YAW = (-0.25, 0.10), (-0.25, 0.25), (0.0, np.pi / 2)

    def _load_model(self):
        super()._load_model()
        nut = self.placement_initializer.samplers["SquareNutSampler"]
        nut.x_range, nut.y_range = list(self.NUT_X), list(self.NUT_Y)
        # the round nut is removed from the scene after placement: it must not block the square one's
        self.placement_initializer.samplers["RoundNutSampler"].ensure_valid_placement = False

    def _reset_internal(self):
        super()._reset_internal()
        nut = self.sim.data.body_xpos[self.obj_body_id["SquareNut"]][:2]
        centre = np.asarray(self.table_offset[:2])
        while True:
            xy = centre + np.array([self.rng.uniform(*self.PEG_X), self.rng.uniform(*self.PEG_Y)])
            if np.linalg.norm(xy - nut) >= PEG_CLEARANCE:
                break
        m = self.sim.model
        m.body_pos[self.peg1_body_id][:2] = xy
        m.body_quat[self.peg1_body_id] = yaw_quat(self.rng.uniform(*self.PEG_YAW))
        # the round peg is not part of the task: parked below the table, out of every contact
        m.body_pos[self.peg2_body_id] = [centre[0], centre[1], 0.1]
        self.sim.forward()

    def success(self) -> bool:
        return _nut_on_peg(self, self.nut_id) and not self.gripper_touches(self.nuts[self.nut_id])


class NutAssemblyD0(HierTask, NutAssembly):
    """Both nuts onto their pegs, robosuite's default placements."""

    name = "nut_assembly_d0"
    scene_bodies = ["SquareNut_main", "RoundNut_main", "peg1", "peg2"]

    def success(self) -> bool:
        return all(_nut_on_peg(self, i) and not self.gripper_touches(self.nuts[i]) for i in range(len(self.nuts)))


class ThreadingD2(HierTask, ManipulationEnv):
    """Thread the needle through the tripod's ring (both built from primitives, :mod:`have.hier.objects`)."""

    name = "threading_d2"
    scene_bodies = ["needle_root", "tripod_root"]
    NEEDLE_X, NEEDLE_Y, NEEDLE_YAW = (-0.2, 0.05), (-0.25, -0.15), (-7 * np.pi / 6, np.pi / 6)
    TRIPOD_X, TRIPOD_Y, TRIPOD_YAW = (-0.1, 0.15), (0.1, 0.2), (-5 * np.pi / 6, -np.pi / 6)
    SUCCESS_RADIUS = 0.012  # m, needle tip to ring centre

    def __init__(self, robots="Panda", table_full_size=(0.8, 0.8, 0.05), table_friction=(1.0, 5e-3, 1e-4),
                 reward_shaping: bool = False, **kwargs):
        self.reward_shaping = reward_shaping  # accepted like robosuite's tasks; the reward is success only
        self.table_full_size = table_full_size
        self.table_friction = table_friction
        self.table_offset = np.array((0, 0, 0.8))
        self.placement_initializer = None
        super().__init__(robots=robots, **kwargs)

    def _load_model(self):
        super()._load_model()
        self.robots[0].robot_model.set_base_xpos(self.robots[0].robot_model.base_xpos_offset["table"](self.table_full_size[0]))
        arena = TableArena(table_full_size=self.table_full_size, table_friction=self.table_friction,
                           table_offset=self.table_offset)
        arena.set_origin([0, 0, 0])
        self.needle, self.tripod = NeedleObject("needle"), TripodObject("tripod")
        sampler = SequentialCompositeSampler(name="ObjectSampler")
        for obj, x, y, yaw in ((self.needle, self.NEEDLE_X, self.NEEDLE_Y, self.NEEDLE_YAW),
                               (self.tripod, self.TRIPOD_X, self.TRIPOD_Y, self.TRIPOD_YAW)):
            sampler.append_sampler(UniformRandomSampler(
                name=f"{obj.name}Sampler", mujoco_objects=obj, x_range=list(x), y_range=list(y), rotation=list(yaw),
                rotation_axis="z", ensure_object_boundary_in_range=False, ensure_valid_placement=True,
                reference_pos=self.table_offset, z_offset=0.001))
        self.placement_initializer = sampler
        self.model = ManipulationTask(mujoco_arena=arena, mujoco_robots=[r.robot_model for r in self.robots],
                                      mujoco_objects=[self.needle, self.tripod])

    def _setup_references(self):
        super()._setup_references()
        self.tip_site = self.sim.model.site_name2id(self.needle.important_sites["tip"])
        self.ring_site = self.sim.model.site_name2id(self.tripod.important_sites["ring"])

    def _reset_internal(self):
        super()._reset_internal()
        if not self.deterministic_reset:
            for pos, quat, obj in self.placement_initializer.sample().values():
                self.sim.data.set_joint_qpos(obj.joints[0], np.concatenate([np.asarray(pos), np.asarray(quat)]))

    def reward(self, action=None) -> float:
        return float(self.success())

    def tip_to_ring(self) -> float:
        return float(np.linalg.norm(self.sim.data.site_xpos[self.tip_site] - self.sim.data.site_xpos[self.ring_site]))

    def success(self) -> bool:
        return self.tip_to_ring() < self.SUCCESS_RADIUS

    def _check_success(self):
        return self.success()


TASKS: dict[str, Callable[..., HierTask]] = {c.name: c for c in (SquareD2, NutAssemblyD0, ThreadingD2)}


def make_task(name: str, control_freq: int = 20, horizon: int = 1000) -> HierTask:
    """One env of task ``name`` with the OSC_POSE delta arm (7-d action: dx dy dz, axis-angle, gripper)
    and no rendering; ``hard_reset=False`` (resets ~25x cheaper than rebuilding the model)."""
    if name not in TASKS:
        raise KeyError(f"unknown hierarchical task {name!r}; valid: {', '.join(TASKS)}")
    controller = load_composite_controller_config(controller="BASIC")
    # the Panda has one arm: the other body parts of the composite config would each log a warning
    controller["body_parts"] = {"right": controller["body_parts"]["right"]}
    return TASKS[name](robots="Panda", controller_configs=controller, has_renderer=False,
                       has_offscreen_renderer=False, use_camera_obs=False, hard_reset=False,
                       control_freq=control_freq, horizon=horizon, ignore_done=True, reward_shaping=False)
