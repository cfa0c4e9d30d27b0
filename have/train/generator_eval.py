"""Evaluation of the generator-type models after training (stages ``train_generator@{task}``,
``train_cond_generator@{task}``, ``train_flowbot3d@{task}``).

Three measurements, each defined here once:

* **Winner-take-all error vs K** (:func:`wta_curve`): on evenly spaced test-split clouds, draw
  ``K_max = max(ks)`` flows per cloud and report, for every K in ``ks``, the mean over clouds of
  the smallest cosine error (:func:`have.models.flow_metrics.cosine_error`, moving points only) among
  the *first* K of them. Using prefixes of one draw makes the curve non-increasing in K by
  construction (the min over a superset), so a flat curve means the samples do not differ and a
  falling one that some other sample is closer to the truth. FlowBot3D's K "samples" are one
  deterministic prediction repeated: its curve is flat.
* **One-step success** (:func:`one_step_success`): for every test (object, joint) and trial t,
  reset the environment to the closed joint at the fixed evaluation viewpoint (seeded per trial:
  point subsampling), draw *one* flow on the observation (subsampled to the model's points), turn
  it into the top-``env.top_k`` contact candidates with :func:`have.models.flow_action.flow_to_actions`
  (the environment tries them in order until one touches, as in every policy), execute one step,
  and count a success when the opened fraction after the step exceeds
  ``env.steps_to_open_threshold`` (the doors' "steps to open" criterion: the part was really
  moved open, not merely touched). History-conditioned models act with an empty history (a
  fresh episode: the unconditional branch). Reported overall and per category.
* **Door mode coverage** (:func:`door_mode_coverage`, doors task): for every handle-less test door
  geometry (4 modes whose closed observations are identical), draw ``mode_samples`` flows on the
  closed observation of one variant, take each flow's action (top-1 point, its direction) and
  classify the mode it would open by geometry (:func:`classify_door_mode`): push/pull from the
  sign of the direction's x component (push = +x, away from the camera), the hinge side as the
  side of the door panel's centre line *opposite* the contact point (a door is opened far from
  its hinge; left = +y as the viewer sees it). The classifier is checked on every variant's GT
  action (``classifier_gt_accuracy``, 1.0 expected). A geometry is covered when every mode gets
  at least ``min_mode_fraction`` of its samples.
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import torch
from torch import Tensor

from have.models.flow_action import flow_to_actions
from have.sim.doors import UNHANDLED_MODES
from have.train.config import (CondGeneratorDataConfig, CondGeneratorStageSection, FlowBot3DStageSection,
                               GeneratorDataConfig, GeneratorEvalConfig, GeneratorStageSection)
from have.train.loop import train_seed
from have.models.flow_metrics import cosine_error, nan_mean

__all__ = [
    "GeneratorDataConfig", "CondGeneratorDataConfig", "GeneratorEvalConfig",
    "GeneratorStageSection", "CondGeneratorStageSection", "FlowBot3DStageSection",
    "RepeatDataset", "device_of", "wta_curve_from_errors", "wta_curve", "model_policy", "one_step_success",
    "classify_door_mode", "door_mode_coverage", "plot_wta_curve",
]


class RepeatDataset(torch.utils.data.Dataset):
    """``times`` whole passes over ``base`` as one dataset (keeps ``collate_fn``)."""

    def __init__(self, base, times: int):
        self.base, self.times = base, max(1, int(times))
        if hasattr(base, "collate_fn"):
            self.collate_fn = base.collate_fn

    @classmethod
    def at_least(cls, base, n: int):
        """``base`` itself, or repeated until it has >= n examples."""
        if n <= len(base) or len(base) == 0:
            return base
        return cls(base, math.ceil(n / len(base)))

    def __len__(self) -> int:
        return self.times * len(self.base)

    def __getitem__(self, i: int):
        return self.base[i % len(self.base)]


def device_of(train_cfg) -> torch.device:
    """The device a TrainConfig trains on (``auto``: CUDA when available), for the evaluation too."""
    use_cuda = torch.cuda.is_available() and train_cfg.device in ("auto", "cuda")
    return torch.device("cuda" if use_cuda else "cpu")


# -- winner-take-all vs K ------------------------------------------------------------------------

def wta_curve_from_errors(errors: Tensor, ks: Sequence[int]) -> dict[int, float]:
    """errors (N, K_max): cosine error of sample j of cloud i (NaN = undefined cloud) ->
    {K: mean over clouds of min_{j < K} errors[i, j]} (NaN clouds skipped). Non-increasing in K."""
    if errors.ndim != 2 or max(ks) > errors.shape[1]:
        raise ValueError(f"need errors (N, K_max >= {max(ks)}), got {tuple(errors.shape)}")
    out = {}
    for k in sorted(set(int(k) for k in ks)):
        vals = errors[:, :k].amin(dim=1)
        out[k] = nan_mean([float(v) for v in vals])
    return out


def _subset_indices(n: int, examples: int) -> list[int]:
    if examples <= 0 or examples >= n:
        return list(range(n))
    return sorted(set(torch.linspace(0, n - 1, examples, dtype=torch.float64).round().long().tolist()))


@torch.no_grad()
def wta_curve(model, dataset, ks: Sequence[int], examples: int = 32, seed: int = 0, batch_size: int = 8,
              device: torch.device | str = "cpu") -> dict[str, Any]:
    """WTA cosine error vs K of ``model`` on ``dataset`` (items with points / flow / part_mask,
    and the hist_* fields for a history-conditioned model; its ``collate_fn`` or default_collate).
    Clouds are subsampled to ``model.cfg.points``. Returns {"wta_cos_err": {K: err}, "examples": n,
    "per_sample_cos_err": mean error of a single sample}."""
    from torch.utils.data import default_collate

    from have.models.generator import batch_field, batch_mask, subsample_clouds
    from have.train.loop import to_device

    collate = getattr(dataset, "collate_fn", None) or default_collate
    idx = _subset_indices(len(dataset), examples)
    kmax = max(ks)
    gen = torch.Generator(device=device).manual_seed(train_seed(seed, 11))
    torch.manual_seed(train_seed(seed, 12))
    errs = []
    model.eval()
    for s in range(0, len(idx), batch_size):
        batch = to_device(collate([dataset[i] for i in idx[s:s + batch_size]]), torch.device(device))
        points, flow, mask = subsample_clouds(model.cfg.points, batch_field(batch, "points"), batch_field(batch, "flow"),
                                              batch_mask(batch), generator=gen)
        if hasattr(model, "sample_batch"):
            samples = model.sample_batch(batch, points, kmax, gen)
        else:
            samples = model.sample(points, kmax)
        m = None if mask is None else mask.unsqueeze(1)
        errs.append(cosine_error(samples, flow.unsqueeze(1), m).cpu())  # (B, K_max)
    errors = torch.cat(errs) if errs else torch.zeros(0, kmax)
    return {"wta_cos_err": wta_curve_from_errors(errors, ks), "examples": int(errors.shape[0]),
            "per_sample_cos_err": nan_mean([float(v) for v in errors.reshape(-1)])}


# -- one-step success ----------------------------------------------------------------------------

Policy = Callable[[Any, Any, int], tuple[np.ndarray, np.ndarray]]  # (env, obs, seed) -> (points (k, 3), dirs (k, 3))


def model_policy(model, top_k: int, device: torch.device | str = "cpu", rule: dict | None = None) -> Policy:
    """The policy of one sample: subsample the observation to ``model.cfg.points`` points, draw one
    flow (no history), return its top-k contact candidates (flow_to_actions with the keywords
    `rule`: the pick-up task's smallest-flow point, lifted up)."""

    @torch.no_grad()
    def act(env, obs, seed: int) -> tuple[np.ndarray, np.ndarray]:
        from have.models.generator import subsample_clouds

        gen = torch.Generator(device=device).manual_seed(int(seed))
        pts = torch.as_tensor(np.asarray(obs.points), dtype=torch.float32, device=device)[None]
        (pts,) = subsample_clouds(model.cfg.points, pts, generator=gen)
        flow = model.sample(pts, 1, generator=gen)[0, 0]  # FlowBot3D ignores the generator
        p, d = flow_to_actions(pts[0], flow, k=top_k, **(rule or {}))
        return p.cpu().numpy(), d.cpu().numpy()

    return act


def one_step_success(policy: Policy, objects: Sequence, env_cfg, trials: int = 2, seed: int = 0) -> dict[str, Any]:
    """Success rate of one action from the closed state, see the module doc. objects:
    ArticulatedObjects (every listed joint is a target). Returns {"success_rate", "mean_progress",
    "per_category": {cat: rate}, "trials": n, "episodes": [per-trial records]}."""
    from have.envs import make_env

    records = []
    with make_env(env_cfg) as env:
        for oi, obj in enumerate(objects):
            for ji, joint in enumerate(obj.joints):
                for t in range(trials):
                    s = train_seed(seed, oi, ji, t)
                    obs = env.reset(obj, joint.name, seed=s % 2**31, viewpoint="fixed")
                    pts, dirs = policy(env, obs, s)
                    res = env.step(pts, dirs)
                    records.append({
                        "object_id": obj.id, "category": obj.category, "joint": joint.name, "trial": t,
                        "progress": float(res.progress), "opened_fraction": float(res.opened_fraction),
                        "reason": res.reason, "on_part": bool(res.on_part),
                        "success": bool(res.opened_fraction > env_cfg.steps_to_open_threshold),
                    })
    by_cat: dict[str, list[bool]] = defaultdict(list)
    for r in records:
        by_cat[r["category"]].append(r["success"])
    n = len(records)
    return {
        "success_rate": sum(r["success"] for r in records) / n if n else float("nan"),
        "mean_progress": sum(r["progress"] for r in records) / n if n else float("nan"),
        "per_category": {c: sum(v) / len(v) for c, v in sorted(by_cat.items())},
        "trials": n,
        "episodes": records,
    }


# -- door modes ----------------------------------------------------------------------------------

def classify_door_mode(point: np.ndarray, direction: np.ndarray, part_points: np.ndarray) -> str:
    """The door mode an action (contact point (3,), direction (3,)) would open, by geometry: push
    when the direction points away from the camera (+x), else pull; the hinge on the side of the
    panel's centre line (mid of its y extent) opposite the contact point; left = +y."""
    part_points = np.asarray(part_points, dtype=np.float64).reshape(-1, 3)
    centre_y = 0.5 * (part_points[:, 1].min() + part_points[:, 1].max())
    push = float(direction[0]) > 0.0
    hinge = "right" if float(point[1]) > centre_y else "left"
    return f"{'push' if push else 'pull'}-{hinge}"


def door_mode_coverage(model, door_objects: Sequence, env_cfg, samples: int = 40, seed: int = 0,
                       min_fraction: float = 0.1, device: torch.device | str = "cpu") -> dict[str, Any]:
    """Mode shares of ``samples`` flows per handle-less door geometry (see the module doc).
    door_objects: the task's test doors (handled ones are ignored). Returns {"geometries": {g:
    {"fractions": {mode: share}, "min_fraction", "covered"}}, "all_covered", "min_fraction",
    "classifier_gt_accuracy"}; empty geometries -> all_covered None."""
    from have.models.generator import subsample_clouds
    from have.sim.articulated import ArticulatedEnv

    groups: dict[str, list] = defaultdict(list)
    for o in door_objects:
        if o.mode in UNHANDLED_MODES:
            groups[o.geometry].append(o)
    out: dict[str, Any] = {"geometries": {}}
    gt_hits, gt_n = 0, 0
    with ArticulatedEnv(env_cfg) as env, torch.no_grad():
        for gi, (geom, variants) in enumerate(sorted(groups.items())):
            for v in variants:  # the classifier on the GT action of each variant
                obs = env.reset(v, None, seed=0, viewpoint="fixed")
                gt = env.gt_action(obs)
                if gt is not None:
                    gt_n += 1
                    gt_hits += classify_door_mode(gt[0], gt[1], obs.points[obs.part_mask]) == v.mode
            s = train_seed(seed, 21, gi)
            obs = env.reset(sorted(variants, key=lambda o: o.id)[0], None, seed=s % 2**31, viewpoint="fixed")
            gen = torch.Generator(device=device).manual_seed(s)
            pts = torch.as_tensor(obs.points, dtype=torch.float32, device=device)[None]
            (pts,) = subsample_clouds(model.cfg.points, pts, generator=gen)
            flows = model.sample(pts, samples, generator=gen)[0]  # (samples, P, 3)
            p, d = flow_to_actions(pts[0].expand_as(flows), flows, k=1)
            part = obs.points[obs.part_mask]
            modes = [classify_door_mode(p[i, 0].cpu().numpy(), d[i, 0].cpu().numpy(), part) for i in range(samples)]
            fr = {m: modes.count(m) / max(samples, 1) for m in UNHANDLED_MODES}
            out["geometries"][geom] = {"fractions": fr, "min_fraction": min(fr.values()),
                                       "covered": bool(min(fr.values()) >= min_fraction)}
    g = out["geometries"]
    out["all_covered"] = all(v["covered"] for v in g.values()) if g else None
    out["min_fraction"] = min(v["min_fraction"] for v in g.values()) if g else float("nan")
    out["classifier_gt_accuracy"] = gt_hits / gt_n if gt_n else float("nan")
    return out


# -- figures -------------------------------------------------------------------------------------

def plot_wta_curve(curve: dict[int, float], path: str | Path, title: str) -> None:
    """WTA cosine error vs K (log-x), written atomically as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from have.io import atomic_path

    ks = sorted(curve)
    fig, ax = plt.subplots(figsize=(4.5, 3.2))
    ax.plot(ks, [curve[k] for k in ks], "o-")
    ax.set_xscale("log", base=2)
    ax.set_xticks(ks, [str(k) for k in ks])
    ax.set_xlabel("K (samples per cloud)")
    ax.set_ylabel("WTA cosine error (test)")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=120)
    plt.close(fig)
