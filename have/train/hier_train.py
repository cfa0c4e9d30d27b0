"""Training of the sub-goal generator, the sub-goal verifier and the DP3-like low level of one
hierarchical task (docs/hierarchical.md, "High level", "Sub-goal verifier", "Learned low level";
stage ``hier_train@{task}``, ``have hier-train``).

Examples come from the train demos: every ``stride``-th step t gives (scene_t, gripper_t, and the
gripper cloud at its sub-goal frame). Each model sees a fixed subset of the demo clouds' points,
drawn once per task (:func:`point_subsets`) and stored in its checkpoint, so that training and the
closed loop feed it the same material points.

Verifier examples: the sub-goal (label 1) and one negative (label 0): with probability
``other_frame_prob`` the gripper at another critical frame of the same demo (a sub-goal of the
wrong phase), else the sub-goal turned about the vertical through its centroid by
N(0, negative_yaw^2) and shifted by N(0, negative_translation^2) per axis (half along z).
Negatives are drawn once, from the training seed.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
from torch.utils.data import Dataset

from have.executor import derive_seed
from have.hier.config import HierConfig
from have.hier.demos import Demo, critical_frames, read_demos, subgoal_targets
from have.models.chunk_policy import ChunkPolicy
from have.models.configs import ChunkPolicyConfig, SubgoalConfig, SubgoalVerifierConfig
from have.models.subgoal import SubgoalGenerator, SubgoalVerifier
from have.train.config import TrainConfig
from have.train.loop import train, write_history_csv

__all__ = ["point_subsets", "SubgoalExamples", "VerifierExamples", "ChunkExamples", "HierTrainJob", "train_hier_model", "subgoal_error",
           "train_seeds", "save_hier_models", "load_hier_models", "CHECKPOINT_FORMAT"]

CHECKPOINT_FORMAT = "have.hier.models/1"


def point_subsets(task: str, n_scene: int, n_gripper: int, scene_total: int, gripper_total: int) -> tuple[np.ndarray, np.ndarray]:
    """Sorted indices of the scene and gripper points a model sees, fixed per task."""
    if n_scene > scene_total or n_gripper > gripper_total:
        raise ValueError(f"the models want {n_scene} scene / {n_gripper} gripper points, the demos hold "
                         f"{scene_total} / {gripper_total} (hier.demos.scene_points / gripper_points)")
    rng = np.random.default_rng(derive_seed(0, task, "points"))
    return (np.sort(rng.choice(scene_total, n_scene, replace=False)),
            np.sort(rng.choice(gripper_total, n_gripper, replace=False)))


def _examples(demos: Sequence[Demo], stride: int, every: int = 0) -> list[tuple[int, int, int]]:
    """(demo, step, sub-goal frame) of every stride-th step; sub-goals at the gripper's switches and,
    with ``every`` > 0, every that many steps (hier.train.subgoal_every)."""
    out = []
    for i, d in enumerate(demos):
        targets = subgoal_targets(critical_frames(d.gripper_closed, every), len(d.actions))
        out += [(i, t, int(targets[t])) for t in range(0, len(d.actions), stride)]
    return out


def _augment(scene: np.ndarray, targets: list[np.ndarray], shift: float, yaw: float) -> tuple[np.ndarray, list[np.ndarray]]:
    """The scene and the sub-goal clouds turned together about the vertical through the scene's
    centroid by U(-yaw, yaw) and shifted by U(-shift, shift) in x and y; the current gripper is
    left where it is. Where the objects are decides where the gripper must go, so the moved pair
    is as valid an example (reach and joint limits aside); 20 demos are 20 placements, and this is
    what lets the generator place a sub-goal on an unseen one. Draws from torch's global RNG (the
    training loop seeds it per epoch)."""
    if shift == 0 and yaw == 0:
        return scene, targets
    a, dx, dy = ((torch.rand(3) * 2 - 1) * torch.tensor([yaw, shift, shift])).tolist()
    rot = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]], np.float32)
    c = scene.mean(0)
    move = lambda x: ((x - c) @ rot.T + c + np.array([dx, dy, 0.0], np.float32)).astype(np.float32)  # noqa: E731
    return move(scene), [move(t) for t in targets]


class SubgoalExamples(Dataset):
    """Generator examples: dicts of scene (Ps, 3), gripper (Pg, 3), goal (Pg, 3), float32;
    ``augment`` (shift m, yaw rad): the random placement change of :func:`_augment`."""

    def __init__(self, demos: Sequence[Demo], stride: int, scene_idx: np.ndarray, gripper_idx: np.ndarray,
                 augment: tuple[float, float] = (0.0, 0.0), every: int = 0):
        self.demos, self.items = demos, _examples(demos, stride, every)
        self.si, self.gi = scene_idx, gripper_idx
        self.augment = augment

    def __len__(self) -> int:
        return len(self.items)

    def _clouds(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, Demo, int]:
        d_i, t, g = self.items[i]
        d = self.demos[d_i]
        return d.scene_points[t][self.si], d.gripper_points[t][self.gi], d.gripper_points[g][self.gi], d, t

    def __getitem__(self, i: int) -> dict:
        scene, gripper, goal, _, _ = self._clouds(i)
        scene, (goal,) = _augment(scene, [goal], *self.augment)
        return {"scene": torch.from_numpy(scene), "gripper": torch.from_numpy(gripper), "goal": torch.from_numpy(goal)}


def _perturb(goal: np.ndarray, rng: np.random.Generator, translation: float, yaw_std: float) -> np.ndarray:
    c = goal.mean(0)
    a = rng.normal(0.0, yaw_std)
    rot = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
    shift = rng.normal(0.0, translation, 3) * np.array([1.0, 1.0, 0.5])
    return ((goal - c) @ rot.T + c + shift).astype(np.float32)


class VerifierExamples(SubgoalExamples):
    """Verifier examples: 2 per generator example (the sub-goal, label 1; a negative, label 0)."""

    def __init__(self, demos, stride, scene_idx, gripper_idx, cfg: HierConfig, seed: int,
                 augment: tuple[float, float] = (0.0, 0.0)):
        super().__init__(demos, stride, scene_idx, gripper_idx, augment, cfg.train.subgoal_every)
        rng = np.random.default_rng(derive_seed(seed, "negatives"))
        tc = cfg.train
        self.negatives = []
        frames = [critical_frames(d.gripper_closed, tc.subgoal_every) for d in demos]  # each demo's, once
        for i in range(len(self.items)):
            _, _, goal, d, _ = self._clouds(i)
            others = [f for f in frames[self.items[i][0]] if f != self.items[i][2]]
            if others and rng.random() < tc.other_frame_prob:
                self.negatives.append(d.gripper_points[int(rng.choice(others))][self.gi])
            else:
                self.negatives.append(_perturb(goal, rng, tc.negative_translation, tc.negative_yaw))

    def __len__(self) -> int:
        return 2 * len(self.items)

    def __getitem__(self, i: int) -> dict:
        scene, gripper, goal, _, _ = self._clouds(i // 2)
        positive = i % 2 == 0
        scene, (cand,) = _augment(scene, [goal if positive else self.negatives[i // 2]], *self.augment)
        return {"scene": torch.from_numpy(scene), "gripper": torch.from_numpy(gripper), "goal": torch.from_numpy(cand),
                "label": torch.tensor(1.0 if positive else 0.0)}


class ChunkExamples(SubgoalExamples):
    """Low-level examples: dicts of scene (k, Ps, 3) and gripper (k, Pg, 3) at steps t-k+1..t (the
    first frame repeated before the demo starts), goal (Pg, 3) at t's sub-goal frame, and actions
    (H, 7), the demo's actions t..t+H-1 (the last one repeated past its end); k = ``obs_steps``.
    Not augmented: the actions are world-frame deltas, so a turned scene would need turned actions."""

    def __init__(self, demos, stride, scene_idx, gripper_idx, horizon: int, obs_steps: int, every: int = 0):
        super().__init__(demos, stride, scene_idx, gripper_idx, every=every)
        self.horizon, self.obs_steps = horizon, obs_steps

    def __getitem__(self, i: int) -> dict:
        d_i, t, g = self.items[i]
        d = self.demos[d_i]
        frames = np.clip(np.arange(t - self.obs_steps + 1, t + 1), 0, None)
        acts = np.clip(np.arange(t, t + self.horizon), None, len(d.actions) - 1)
        return {"scene": torch.from_numpy(d.scene_points[frames][:, self.si]),
                "gripper": torch.from_numpy(d.gripper_points[frames][:, self.gi]),
                "goal": torch.from_numpy(d.gripper_points[g][self.gi]),
                "actions": torch.from_numpy(np.asarray(d.actions[acts], np.float32))}


@dataclass(frozen=True)
class HierTrainJob:
    """One model of one training seed of one task (an executor item)."""

    task: str
    seed: int
    model: str  # generator | verifier | low_level
    cfg: HierConfig
    demos: str  # the demo file
    out: str  # the seed's folder: <model>.pt until merged into models.pt, <model>_history.csv


# model name -> (model class, its config class); the order models.pt lists them in
_MODELS = {"generator": (SubgoalGenerator, SubgoalConfig), "verifier": (SubgoalVerifier, SubgoalVerifierConfig),
           "low_level": (ChunkPolicy, ChunkPolicyConfig)}


def _train_cfg(cfg: HierConfig, seed: int, epochs: int) -> TrainConfig:
    tc = cfg.train
    return TrainConfig(seed=seed, epochs=epochs, batch_size=tc.batch_size, lr=tc.lr, weight_decay=tc.weight_decay,
                       val_every=1, wta_k=0, val_examples=0, ckpt_every=epochs, device="cpu", threads=tc.threads)


def train_hier_model(job: HierTrainJob) -> dict:
    """Train ``job.model`` and write it to ``<out>/<model>.pt`` (state dict, config, point subsets);
    returns {<model>: {train_*, val_* (the last epoch's), seconds (its training's wall time)},
    <model>_examples} and, for the generator, ``subgoal_error``
    (:func:`subgoal_error` on the validation demos)."""
    cfg, tc, name = job.cfg, job.cfg.train, job.model
    torch.set_num_threads(tc.threads)
    train_demos, _ = read_demos(job.demos, "train")
    valid_demos, _ = read_demos(job.demos, "valid")
    if not valid_demos:
        valid_demos = train_demos[-1:]
    out = Path(job.out)
    out.mkdir(parents=True, exist_ok=True)
    mcfg = getattr(cfg, name)
    si, gi = point_subsets(job.task, mcfg.scene_points, mcfg.gripper_points, train_demos[0].scene_points.shape[1],
                           train_demos[0].gripper_points.shape[1])
    torch.manual_seed(derive_seed(job.seed, name, "init"))
    aug = (tc.augment_shift, tc.augment_yaw)
    model = _MODELS[name][0](mcfg)
    if name == "generator":
        tr = SubgoalExamples(train_demos, tc.stride, si, gi, aug, tc.subgoal_every)
        va = SubgoalExamples(valid_demos, tc.stride, si, gi, every=tc.subgoal_every)
    elif name == "verifier":
        tr = VerifierExamples(train_demos, tc.stride, si, gi, cfg, job.seed, aug)
        va = VerifierExamples(valid_demos, tc.stride, si, gi, cfg, job.seed + 1)
    else:
        tr, va = (ChunkExamples(d, tc.stride, si, gi, mcfg.horizon, mcfg.obs_steps, tc.subgoal_every)
                  for d in (train_demos, valid_demos))
    epochs = tc.epochs()[name]
    ckpt = out / f"{name}_training.pt"
    start = time.perf_counter()
    history = train(model, tr, va, _train_cfg(cfg, job.seed, epochs), ckpt)
    seconds = time.perf_counter() - start
    write_history_csv(history, out / f"{name}_history.csv")
    save_hier_models(out / f"{name}.pt", job.task, job.seed, {name: (model, (si, gi))})
    ckpt.unlink(missing_ok=True)  # the training checkpoint was only the resume point
    result = {name: {**{k: float(v) for k, v in history[-1].items() if k.startswith(("train_", "val_"))},
                     "seconds": seconds}, f"{name}_examples": len(tr)}
    if name == "generator":
        result["subgoal_error"] = subgoal_error(model, (si, gi), valid_demos, tc.subgoal_every, seed=job.seed)
    return result


def subgoal_error(generator: SubgoalGenerator, idx: tuple[np.ndarray, np.ndarray], demos: Sequence[Demo],
                  every: int = 0, stride: int = 10, samples: int = 5, seed: int = 0) -> dict:
    """How far the generator's sub-goals land from the demos': at every ``stride``-th step, the mean
    point distance (m) of its ``samples`` sub-goals to the labelled one (``every``: as
    hier.train.subgoal_every), averaged (``mean``) and of the nearest sample (``best``), beside
    ``standing_still``, the distance of the current gripper itself (a generator that learnt nothing)."""
    si, gi = idx
    gen = torch.Generator().manual_seed(derive_seed(seed, "subgoal_error"))
    mean, best, still = [], [], []
    generator.eval()
    for d in demos:
        targets = subgoal_targets(critical_frames(d.gripper_closed, every), len(d.actions))
        for t in range(0, len(d.actions), stride):
            goal, now = d.gripper_points[targets[t]][gi], d.gripper_points[t][gi]
            with torch.no_grad():
                s = generator.sample(torch.as_tensor(d.scene_points[t][si])[None], torch.as_tensor(now)[None],
                                     samples, generator=gen)[0].numpy()
            err = np.linalg.norm(s - goal[None], axis=-1).mean(-1)  # (samples,)
            mean.append(float(err.mean()))
            best.append(float(err.min()))
            still.append(float(np.linalg.norm(now - goal, axis=-1).mean()))
    return {"mean": float(np.mean(mean)), "best": float(np.mean(best)), "standing_still": float(np.mean(still)),
            "decisions": len(mean), "samples": samples}


def save_hier_models(path: str | Path, task: str, seed: int, models: dict[str, tuple]) -> None:
    """Write the models atomically; ``models``: name (generator, verifier, optionally low_level) ->
    (model, (scene_idx, gripper_idx))."""
    from have.io import write_torch

    state: dict = {"format": CHECKPOINT_FORMAT, "task": task, "seed": seed}
    for name, (model, (si, gi)) in models.items():
        state[name] = {"config": asdict(model.cfg), "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
                       "scene_idx": np.asarray(si).tolist(), "gripper_idx": np.asarray(gi).tolist()}
    write_torch(path, state)


@dataclass
class HierModels:
    """The loaded models of one training seed, with the point subsets each expects."""

    generator: SubgoalGenerator
    verifier: SubgoalVerifier
    generator_idx: tuple[np.ndarray, np.ndarray]  # (scene, gripper) point indices into the demo clouds
    verifier_idx: tuple[np.ndarray, np.ndarray]
    low_level: ChunkPolicy | None = None  # the DP3-like low level (None: trained without one)
    low_level_idx: tuple[np.ndarray, np.ndarray] | None = None


def load_hier_models(path: str | Path) -> HierModels:
    """The models of a ``models.pt`` written by :func:`train_seeds`, in eval mode."""
    from have.io import read_torch

    state = read_torch(path)
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path}: not a {CHECKPOINT_FORMAT} checkpoint (`have hier-train` writes one)")
    out: dict = {}
    for name, (cls, config) in _MODELS.items():
        if name in state:
            model = cls(config(**state[name]["config"]))
            model.load_state_dict(state[name]["state_dict"])
            out[name] = model.eval()
            out[f"{name}_idx"] = (np.asarray(state[name]["scene_idx"]), np.asarray(state[name]["gripper_idx"]))
    return HierModels(**out)


def train_seeds(cfg: HierConfig, task: str, demos: str | Path, out: str | Path, executor) -> dict:
    """Every model of every seed of ``cfg.train.seeds`` as its own executor item (the longest first,
    so that the workers finish together), then each seed's models merged into
    ``<out>/seed_<s>/models.pt``: {seed: the merged results of :func:`train_hier_model`}."""
    import dataclasses

    from have.executor import run_tasks
    from have.io import read_torch, write_torch

    names = [n for n in ("generator", "low_level", "verifier") if n != "low_level" or cfg.train.low_level_epochs > 0]
    jobs = [HierTrainJob(task, s, n, cfg, str(demos), str(Path(out) / f"seed_{s}")) for n in names for s in cfg.train.seeds]
    executor = dataclasses.replace(executor, threads_per_worker=cfg.train.threads)
    done: dict[int, dict] = {s: {} for s in cfg.train.seeds}
    for i, r in run_tasks(train_hier_model, jobs, executor, desc=f"hier-train {task}"):
        done[jobs[i].seed].update(r)
    for s in cfg.train.seeds:  # each part file is a models.pt of one model: their entries side by side
        folder = Path(out) / f"seed_{s}"
        merged = {"format": CHECKPOINT_FORMAT, "task": task, "seed": s}
        merged.update({n: read_torch(folder / f"{n}.pt")[n] for n in _MODELS if n in names})
        write_torch(folder / "models.pt", merged)
        for n in names:
            (folder / f"{n}.pt").unlink()
    return {str(s): {k: done[s][k] for k in sorted(done[s])} for s in sorted(done)}
