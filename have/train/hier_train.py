"""Training of the sub-goal generator and the sub-goal verifier of one hierarchical task
(docs/hierarchical.md, "High level", "Sub-goal verifier"; ``have hier-train``).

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

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
from torch.utils.data import Dataset

from have.executor import derive_seed
from have.hier.config import HierConfig
from have.hier.demos import Demo, critical_frames, read_demos, subgoal_targets
from have.models.configs import SubgoalConfig, SubgoalVerifierConfig
from have.models.subgoal import SubgoalGenerator, SubgoalVerifier
from have.train.config import TrainConfig
from have.train.loop import train, write_history_csv

__all__ = ["point_subsets", "SubgoalExamples", "VerifierExamples", "HierTrainJob", "train_hier_models", "subgoal_error",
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


@dataclass(frozen=True)
class HierTrainJob:
    """One training seed of one task (an executor item)."""

    task: str
    seed: int
    cfg: HierConfig
    demos: str  # the demo file
    out: str  # folder: models.pt (both models) and their history CSVs


def _train_cfg(cfg: HierConfig, seed: int, epochs: int) -> TrainConfig:
    tc = cfg.train
    return TrainConfig(seed=seed, epochs=epochs, batch_size=tc.batch_size, lr=tc.lr, weight_decay=tc.weight_decay,
                       val_every=1, wta_k=0, val_examples=0, ckpt_every=epochs, device="cpu", threads=tc.threads)


def train_hier_models(job: HierTrainJob) -> dict:
    """Train both models of ``job`` and write ``<out>/models.pt`` (both state dicts, configs and point
    subsets); returns {generator: {train_loss, val_loss}, verifier: {..., val_accuracy}, examples,
    subgoal_error: :func:`subgoal_error` on the validation demos}."""
    cfg = job.cfg
    torch.set_num_threads(cfg.train.threads)
    train_demos, _ = read_demos(job.demos, "train")
    valid_demos, _ = read_demos(job.demos, "valid")
    if not valid_demos:
        valid_demos = train_demos[-1:]
    out = Path(job.out)
    out.mkdir(parents=True, exist_ok=True)
    scene_total, gripper_total = train_demos[0].scene_points.shape[1], train_demos[0].gripper_points.shape[1]
    result: dict = {}
    trained: dict = {}
    for name, mcfg, epochs in (("generator", cfg.generator, cfg.train.generator_epochs),
                               ("verifier", cfg.verifier, cfg.train.verifier_epochs)):
        si, gi = point_subsets(job.task, mcfg.scene_points, mcfg.gripper_points, scene_total, gripper_total)
        torch.manual_seed(derive_seed(job.seed, name, "init"))
        aug = (cfg.train.augment_shift, cfg.train.augment_yaw)
        if name == "generator":
            model = SubgoalGenerator(mcfg)
            tr = SubgoalExamples(train_demos, cfg.train.stride, si, gi, aug, cfg.train.subgoal_every)
            va = SubgoalExamples(valid_demos, cfg.train.stride, si, gi, every=cfg.train.subgoal_every)
        else:
            model = SubgoalVerifier(mcfg)
            tr = VerifierExamples(train_demos, cfg.train.stride, si, gi, cfg, job.seed, aug)
            va = VerifierExamples(valid_demos, cfg.train.stride, si, gi, cfg, job.seed + 1)
        ckpt = out / f"{name}_training.pt"
        history = train(model, tr, va, _train_cfg(cfg, job.seed, epochs), ckpt)
        write_history_csv(history, out / f"{name}_history.csv")
        last = history[-1]
        result[name] = {k: float(v) for k, v in last.items() if k.startswith(("train_", "val_"))}
        trained[name] = (model, (si, gi))
        ckpt.unlink(missing_ok=True)  # the training checkpoint was only the resume point
        result[f"{name}_examples"] = len(tr)
    save_hier_models(out / "models.pt", job.task, job.seed, trained["generator"], trained["verifier"])
    result["subgoal_error"] = subgoal_error(trained["generator"][0], trained["generator"][1], valid_demos,
                                            cfg.train.subgoal_every, seed=job.seed)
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


def save_hier_models(path: str | Path, task: str, seed: int, generator: tuple, verifier: tuple) -> None:
    """Write both models atomically; ``generator`` / ``verifier``: (model, (scene_idx, gripper_idx))."""
    from have.io import write_torch

    state: dict = {"format": CHECKPOINT_FORMAT, "task": task, "seed": seed}
    for name, (model, (si, gi)) in (("generator", generator), ("verifier", verifier)):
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


def load_hier_models(path: str | Path) -> HierModels:
    """The models of a ``models.pt`` written by :func:`train_hier_models`, in eval mode."""
    from have.io import read_torch

    state = read_torch(path)
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path}: not a {CHECKPOINT_FORMAT} checkpoint (`have hier-train` writes one)")
    g = SubgoalGenerator(SubgoalConfig(**state["generator"]["config"]))
    g.load_state_dict(state["generator"]["state_dict"])
    v = SubgoalVerifier(SubgoalVerifierConfig(**state["verifier"]["config"]))
    v.load_state_dict(state["verifier"]["state_dict"])
    idx = {k: (np.asarray(state[k]["scene_idx"]), np.asarray(state[k]["gripper_idx"])) for k in ("generator", "verifier")}
    return HierModels(g.eval(), v.eval(), idx["generator"], idx["verifier"])


def train_seeds(cfg: HierConfig, task: str, demos: str | Path, out: str | Path, executor) -> dict:
    """Every seed of ``cfg.train.seeds`` through the executor: {seed: train_hier_models result};
    ``<out>/seed_<s>/models.pt``."""
    import dataclasses

    from have.executor import run_tasks

    jobs = [HierTrainJob(task, s, cfg, str(demos), str(Path(out) / f"seed_{s}")) for s in cfg.train.seeds]
    executor = dataclasses.replace(executor, threads_per_worker=cfg.train.threads)
    done = {jobs[i].seed: r for i, r in run_tasks(train_hier_models, jobs, executor, desc=f"hier-train {task}")}
    return {str(s): done[s] for s in sorted(done)}
