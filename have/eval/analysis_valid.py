"""Failure-history valid rate on multimodal doors (paper App. E.1, "Failure History" table).

Static: no episodes. The variants of one handle-less door geometry share the closed cloud and
differ only in their opening mode (push/pull x left/right, :mod:`have.sim.doors`). For each
geometry we sample ``samples_per_mode`` actions of every mode on the closed state (GT actions of
that mode's variant), then build failure histories of 1, 2 and 3 steps whose actions belong to
distinct modes and whose observation flow is zero (the paper: "observation flow is set to zeros
to represent failure results"; before and after clouds are the closed cloud). The HAVE verifier
scores all ``4 x samples_per_mode`` actions given each history; a trial is *valid* when the
top-scored action's mode is not one of the failed modes.

Histories per (geometry, length): the ordered mode sequences (4, 12 and 24 of them) are taken
in a seeded random order, repeated with freshly drawn failed actions until ``max_histories``
histories (so every length gets the same number of trials and no sequence is favoured).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Literal, Sequence

import numpy as np
import torch

from have.executor import derive_seed
from have.models.verifier import History
from have.sim.articulated import ArticulatedEnv, EnvConfig
from have.sim.objects import ArticulatedObject

__all__ = ["DoorModeActions", "door_geometries", "mode_actions", "failure_history", "history_plan",
           "valid_mask", "valid_rate"]

Sampler = Literal["gt_top", "flow_weighted", "distinct"]
DISTINCT_RATIO = 2.0  # "distinct" sampler: own-mode flow along the action >= this x any other mode's


@dataclass(frozen=True)
class DoorModeActions:
    """Actions of every mode of one door geometry on its shared closed cloud."""

    geometry: str  # geometry id, e.g. "mmdoor_000"
    cloud: np.ndarray  # (P, 3) the closed cloud (identical for every variant)
    points: np.ndarray  # (M, 3) contact points, M = modes x samples_per_mode, grouped by mode
    dirs: np.ndarray  # (M, 3) unit directions
    mode: np.ndarray  # (M,) int: index into `modes` of each action
    modes: tuple[str, ...]  # mode names, e.g. ("push-left", ...)


def door_geometries(objects: Sequence[ArticulatedObject], min_modes: int = 4) -> dict[str, list[ArticulatedObject]]:
    """Door variants grouped by geometry, keeping geometries with >= min_modes variants (the
    handle-less ones), sorted by geometry id; variants sorted by mode name."""
    by: dict[str, list[ArticulatedObject]] = {}
    for o in objects:
        if o.source == "door" and o.geometry is not None:
            by.setdefault(o.geometry, []).append(o)
    return {g: sorted(v, key=lambda o: str(o.mode)) for g, v in sorted(by.items()) if len(v) >= min_modes}


def mode_actions(env: ArticulatedEnv, variants: Sequence[ArticulatedObject], per_mode: int, seed: int,
                 sampler: Sampler = "distinct") -> DoorModeActions:
    """Sample `per_mode` GT actions of each variant on its closed state (fixed view, same seed).

    sampler "gt_top": env.gt_candidates(k=per_mode, probe=False) (largest flow first);
    "flow_weighted": points of the moving part drawn without replacement with probability
    proportional to their GT flow magnitude, direction = the unit GT flow there (more spread
    over the panel, as the paper's "different contact points");
    "distinct": the same draw among the points whose action belongs to its mode alone: it moves
    its own variant's door at least ``DISTINCT_RATIO`` times as much as any other variant's (GT
    flow there, along the action's direction). A pull at the middle of a handle-less panel opens
    the left- and the right-hinged door alike, so "flow_weighted" labels some actions with one
    mode that physically belong to two (docs/design.md, "Failure-history valid rate")."""
    if per_mode < 1:
        raise ValueError(f"per_mode must be >= 1, got {per_mode}")
    if sampler not in ("gt_top", "flow_weighted", "distinct"):
        raise ValueError(f"unknown sampler {sampler!r}; valid: gt_top, flow_weighted, distinct")
    geometry = str(variants[0].geometry)
    rng = np.random.default_rng(derive_seed(seed, geometry, "actions"))
    view_seed = derive_seed(seed, geometry, "view", bits=32)
    # per variant: its GT candidates (gt_top) or its closed observation and GT flow (the draws)
    cloud, candidates, observations, flows = None, [], [], []
    for obj in variants:
        obs = env.reset(obj, obj.joints[0].name, seed=view_seed, viewpoint="fixed")
        if cloud is None:
            cloud = obs.points.copy()
        elif cloud.shape != obs.points.shape or not np.allclose(cloud, obs.points, atol=1e-4):
            raise ValueError(f"door geometry {geometry}: variant {obj.id} renders a different closed cloud; "
                             "its variants must share one geometry")
        if sampler == "gt_top":
            candidates.append(env.gt_candidates(obs, k=per_mode, probe=False))
        else:
            observations.append(obs)
            flows.append(env.gt_flow(obs).astype(np.float64))
    pts, dirs, mode = [], [], []
    for m, obj in enumerate(variants):
        if sampler == "gt_top":
            p, d = candidates[m]
        else:
            obs, flow = observations[m], flows[m]
            mag = np.linalg.norm(flow, axis=1)
            keep = obs.part_mask & (mag > 1e-6)
            if sampler == "distinct":
                unit = flow / np.maximum(mag, 1e-12)[:, None]
                for i, f in enumerate(flows):
                    if i != m:
                        keep &= mag >= DISTINCT_RATIO * np.maximum(np.einsum("pi,pi->p", f, unit), 0.0)
            idx = np.flatnonzero(keep)
            if idx.size:
                pick = rng.choice(idx, size=min(per_mode, idx.size), replace=False, p=mag[idx] / mag[idx].sum())
                p, d = obs.points[pick].astype(np.float64), flow[pick] / mag[pick, None]
            else:
                p, d = np.zeros((0, 3)), np.zeros((0, 3))
        if len(p) < per_mode:
            raise ValueError(f"door {obj.id}: only {len(p)} visible points for {per_mode} {sampler} actions per mode")
        pts.append(p)
        dirs.append(d)
        mode += [m] * len(p)
    return DoorModeActions(geometry, cloud, np.concatenate(pts).astype(np.float32),
                           np.concatenate(dirs).astype(np.float32), np.asarray(mode, np.int64),
                           tuple(str(o.mode) for o in variants))


def failure_history(cloud: np.ndarray, points: np.ndarray, dirs: np.ndarray) -> History:
    """History of len(points) failed steps on `cloud` (P, 3): zero flow, before = after = cloud.
    points, dirs (K, 3)."""
    K = len(points)
    c = torch.as_tensor(np.repeat(cloud[None], K, axis=0), dtype=torch.float32)
    return History(points_before=c, flow=torch.zeros_like(c), action_point=torch.as_tensor(points, dtype=torch.float32),
                   action_dir=torch.as_tensor(dirs, dtype=torch.float32), points_after=c.clone())


def history_plan(n_modes: int, length: int, max_histories: int, rng: np.random.Generator) -> list[tuple[int, ...]]:
    """`max_histories` ordered sequences of `length` distinct modes: all permutations in a random
    order, cycled (each cycle reshuffled) until there are enough."""
    perms = list(itertools.permutations(range(n_modes), length))
    if not perms or max_histories < 1:
        return []
    out: list[tuple[int, ...]] = []
    while len(out) < max_histories:
        out += [perms[i] for i in rng.permutation(len(perms))]
    return out[:max_histories]


def valid_mask(scores: np.ndarray, mode: np.ndarray, failed: Sequence[Sequence[int]]) -> np.ndarray:
    """(T,) bool: trial t is valid when the mode of argmax(scores[t]) is not in failed[t].

    scores (T, M) verifier scores, mode (M,) int mode of each action, failed: T mode lists.
    Ties go to the first maximum (np.argmax)."""
    scores = np.asarray(scores)
    if scores.ndim != 2 or scores.shape[0] != len(failed) or scores.shape[1] != len(mode):
        raise ValueError(f"scores must be (T={len(failed)}, M={len(mode)}), got {scores.shape}")
    top = np.asarray(mode)[np.argmax(scores, axis=1)]
    return np.array([int(t) not in set(map(int, f)) for t, f in zip(top, failed)], dtype=bool)


def _subsample(cloud: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    if n <= 0 or n >= len(cloud):
        return cloud
    return cloud[np.sort(rng.choice(len(cloud), size=n, replace=False))]


def valid_rate(verifier, doors: Sequence[DoorModeActions], lengths: Sequence[int], max_histories: int, seed: int,
               verifier_points: int = 0) -> dict:
    """Valid rate per failure-history length over every geometry in `doors`.

    verifier: a have.models.verifier model (``score(points, p, d, history)``); verifier_points:
    the cloud size it was trained on (0 = the whole cloud). Returns (JSON-ready)
    {"rows": {"1": rate, ...}, "trials": {"1": n, ...}, "per_geometry": {geo: {"1": rate, ...}},
    "score_failed" / "score_other": {"1": mean min-max-normalised score of failed-mode / other
    actions}} (the paper's score figure)."""
    rows, trials, per_geo, s_fail, s_other = {}, {}, {}, {}, {}
    for L in lengths:
        valid_all, nf, no = [], [], []
        for door in doors:
            n_modes = len(door.modes)
            rng = np.random.default_rng(derive_seed(seed, door.geometry, "histories", L))
            cloud = _subsample(door.cloud, verifier_points, np.random.default_rng(derive_seed(seed, door.geometry, "cloud")))
            plan = history_plan(n_modes, L, max_histories, rng)
            scores = np.zeros((len(plan), len(door.mode)), np.float64)
            for t, seq in enumerate(plan):
                pick = [int(rng.choice(np.flatnonzero(door.mode == m))) for m in seq]
                hist = failure_history(cloud, door.points[pick], door.dirs[pick])
                s = verifier.score(torch.as_tensor(cloud), torch.as_tensor(door.points), torch.as_tensor(door.dirs), hist)
                scores[t] = s.detach().cpu().double().numpy()
            ok = valid_mask(scores, door.mode, plan)
            per_geo.setdefault(door.geometry, {})[str(L)] = float(ok.mean()) if len(ok) else None
            valid_all.append(ok)
            lo, hi = scores.min(1, keepdims=True), scores.max(1, keepdims=True)
            norm = (scores - lo) / np.maximum(hi - lo, 1e-12)
            failed = np.array([[door.mode[j] in seq for j in range(len(door.mode))] for seq in plan], bool)
            if len(plan):
                nf.append(norm[failed])
                no.append(norm[~failed])
        v = np.concatenate(valid_all) if valid_all else np.zeros(0, bool)
        rows[str(L)] = float(v.mean()) if len(v) else None
        trials[str(L)] = int(len(v))
        s_fail[str(L)] = float(np.concatenate(nf).mean()) if nf else None
        s_other[str(L)] = float(np.concatenate(no).mean()) if no else None
    return {"rows": rows, "trials": trials, "per_geometry": per_geo, "score_failed": s_fail, "score_other": s_other}


def door_mode_actions(objects: Sequence[ArticulatedObject], env_cfg: EnvConfig, per_mode: int, seed: int,
                      sampler: Sampler = "distinct") -> list[DoorModeActions]:
    """mode_actions of every handle-less geometry among `objects` (one env, closed after)."""
    geos = door_geometries(objects)
    if not geos:
        raise ValueError("valid rate: no door geometry with 4 opening modes among the objects")
    with ArticulatedEnv(env_cfg) as env:
        return [mode_actions(env, v, per_mode, seed, sampler) for v in geos.values()]


FAILED_STEPS = (1, 2, 3)  # failure-history lengths of the App. E.1 table


def analysis_door_actions(objects: Sequence[ArticulatedObject], env_cfg: EnvConfig, cfg) -> list[DoorModeActions]:
    """door_mode_actions with the draws of the ``analysis:`` params (cfg: have.eval.analysis.AnalysisConfig)."""
    return door_mode_actions(objects, env_cfg, cfg.valid_samples_per_mode, cfg.seed, cfg.valid_sampler)


def store_valid_rate(store, variant: str, doors: Sequence[DoorModeActions], cfg) -> dict:
    """valid_rate over FAILED_STEPS of `variant`'s verifier from a have.eval.model_store.ModelStore, at the
    cloud size it was trained on, with the draws of the ``analysis:`` params (cfg)."""
    return valid_rate(store.verifier(variant), doors, FAILED_STEPS, cfg.valid_histories, cfg.seed,
                      store.verifier_inputs(variant)["points"])


__all__ += ["door_mode_actions", "FAILED_STEPS", "analysis_door_actions", "store_valid_rate"]
