"""Verifier training data: history trajectories with a simulated, labelled proposal set (docs/method.md, "Training data").

One trajectory on (object, joint), from a pure function of its seed
``derive_seed(seed, object, joint, "trajectory", t)``:

1. Reset the joint fully closed under a random viewpoint (``viewpoint: random``).
2. History length L: with probability ``long_history_prob`` uniform in [1, long_history_max], else
   uniform in [1, short_history_max].
   A *failure history* (probability ``failure_history_prob``, 0 in the reference) instead has L
   uniform in [1, short_history_max] and never the GT action: its first steps are the three
   curated failures in a random order, each once, later steps random actions as below. The
   proposal set is then labelled at a closed or barely opened state after distinct failed
   attempts, the case in which only the history tells the opening modes apart (on a handle-less
   door the three curated failures are the other three modes: the other hinge side, push instead
   of pull, both). In the reference data that case is rare: every history ends with the GT action,
   so the part is open and its state shows the mode.
3. Steps 1..L-1: a random action with probability ``random_prob_closed`` while the opened fraction
   is < ``open_threshold``, ``random_prob_open`` after; otherwise the GT action. Step L is the GT
   action with probability ``gt_last_prob`` (the reference: always), else drawn like the others. A random action is a curated failure with probability ``curated_fraction`` (one
   of: smallest-flow part point with the GT direction; the GT point with the direction reversed;
   smallest-flow point reversed, chosen uniformly), else a uniform visible point of the part with a
   uniform random unit direction. Every action is simulated; its step score is
   ``s = progress / score_scale`` (progress = change of the opened fraction, i.e. delta_q / range)
   and its history target ``clip(s, 0, 1) * 2 - 1``.
4. At the state after step L, the proposal set: the L history actions transformed to the current
   state (``env.transform_action`` with the observation each was chosen on: the point moves with
   its link, the direction rotates with it), the GT action, ``curated_proposals`` curated failures
   (the three kinds in turn), ``uniform_proposals`` uniform random actions, and two kinds the
   reference does not have (0 by default in code): ``object_proposals`` uniform points of the whole
   object with random directions and ``flow_proposals`` part points with their GT flow direction
   perturbed by noise of std ``flow_proposal_noise``, so that the verifier is trained on proposals
   like a generator's (off the part, or on it in a roughly right direction); and
   ``moved_proposals``, each the direction of a random history action (as carried to this state)
   at a uniform part point, so that whether a failure is tied to where it pulled, or to the
   direction alone, is in the labels. Each proposal is
   simulated from the saved current state (``env.save`` / ``env.restore``) for its score, and
   labelled ``clip(s / max(s_ref, min_best_score), 0, 1) * 2 - 1``. s_ref is the GT action's score
   (``target_reference: gt``: the paper's "relative amount the action opens the door against the
   ground-truth action at the same state", App. B.2) or the best score of the set (``best``); the two
   differ in this environment because a pull is a fixed 0.17 m
   displacement, so grasping a revolute part near its hinge turns it further than the GT
   (largest-flow) grasp does. Every score is stored, so either target can be recomputed.

Deviation, off by default (``truncate_at_success: false``): with these pulls (~0.17 m each) most
long histories end with the part already opened past the success threshold, a state a policy never
acts in (the episode is over), where every proposal scores 0. ``truncate_at_success: true`` ends such
a history at its last GT step that left the part short of the threshold (the state is restored
there; later steps are dropped), so the last step is still the GT action; a history with no such
step is kept whole. The metric ``current_state_success_fraction`` reports how many sets start at a
success state.

When no point of the part is visible (or the part has no GT flow), the GT action does not exist:
a history step falls back to a uniform point of the whole object with a random direction (kind
"fallback"), and the proposal set goes without the GT action. Layout: :mod:`have.data.schema`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from have.data.config import VerifierDataConfig
from have.data.schema import CURATED, KIND, SCHEMA_VERSION, chunk_units, object_attrs, observation_arrays, traj_group
from have.data.lift_data import simulate_lift_trajectory
from have.data.shards import BuildReport, ShardData, ShardStore, build_shards
from have.envs import AnyEnvConfig, make_env
from have.executor import ExecutorConfig, derive_seed
from have.sim.articulated import REASONS, ArticulatedEnv, Observation
from have.sim.objects import ArticulatedObject

_REASON = {r: i for i, r in enumerate(REASONS)}


@dataclass(frozen=True)
class VerifierUnit:
    """One shard's work: trajectories [start, stop) of (obj, joint). Picklable."""

    obj: ArticulatedObject
    joint: str
    split: str
    chunk: int
    start: int
    stop: int
    cfg: VerifierDataConfig
    env: AnyEnvConfig  # the task's environment (EnvConfig; UnevenEnvConfig for the pick-up task)


# --------------------------------------------------------------------------------------------
# labels
# --------------------------------------------------------------------------------------------


def step_score(progress: np.ndarray | float, cfg: VerifierDataConfig) -> np.ndarray:
    """s = progress / score_scale (progress: change of the opened fraction, signed)."""
    return np.asarray(progress, dtype=np.float64) / cfg.score_scale


def history_target(score: np.ndarray) -> np.ndarray:
    """clip(s, 0, 1) * 2 - 1."""
    return (np.clip(score, 0.0, 1.0) * 2.0 - 1.0).astype(np.float32)


def reference_score(score: np.ndarray, gt_index: int, cfg: VerifierDataConfig) -> float:
    """The score proposal targets are relative to: the GT action's (``target_reference: gt``, paper
    App. B.2) or the best of the set (``best``, docs/method.md, "Training data"); the best of the set when no GT exists."""
    score = np.asarray(score, dtype=np.float64)
    if cfg.target_reference == "gt" and gt_index >= 0:
        return float(score[gt_index])
    return float(score.max()) if score.size else 0.0


def proposal_target(score: np.ndarray, cfg: VerifierDataConfig, gt_index: int = -1) -> np.ndarray:
    """clip(s / max(s_ref, min_best_score), 0, 1) * 2 - 1 over one proposal set (s_ref: :func:`reference_score`)."""
    score = np.asarray(score, dtype=np.float64)
    ref = max(reference_score(score, gt_index, cfg), cfg.min_best_score)
    return (np.clip(score / ref, 0.0, 1.0) * 2.0 - 1.0).astype(np.float32)


# --------------------------------------------------------------------------------------------
# actions
# --------------------------------------------------------------------------------------------


def _unit(rng: np.random.Generator) -> np.ndarray:
    while True:
        d = rng.normal(size=3)
        n = float(np.linalg.norm(d))
        if n > 1e-9:
            return d / n


class ActionSampler:
    """The actions of docs/method.md, "Training data" on the env's current observation (GT, curated, uniform)."""

    def __init__(self, env: ArticulatedEnv, rng: np.random.Generator, curated_spread: float = 0.0) -> None:
        self.env = env
        self.rng = rng
        self.curated_spread = curated_spread
        self._cache: tuple[Observation, tuple | None, np.ndarray, np.ndarray] | None = None

    def _gt(self, obs: Observation) -> tuple[tuple[np.ndarray, np.ndarray] | None, np.ndarray]:
        """(GT action or None, GT 3DAF norms) of the current observation, computed once per observation."""
        if self._cache is None or self._cache[0] is not obs:
            flow = self.env.gt_flow(obs)
            self._cache = (obs, self.env.gt_action(), np.linalg.norm(flow, axis=1), flow)
        return self._cache[1], self._cache[2]

    def gt(self) -> tuple[np.ndarray, np.ndarray, str]:
        obs = self.env.obs
        gt, _ = self._gt(obs)
        if gt is None:
            return self.fallback()
        return gt[0], gt[1], "gt"

    def fallback(self) -> tuple[np.ndarray, np.ndarray, str]:
        obs = self.env.obs
        i = int(self.rng.integers(len(obs.points)))
        return obs.points[i].astype(np.float64), _unit(self.rng), "fallback"

    def uniform(self) -> tuple[np.ndarray, np.ndarray, str]:
        obs = self.env.obs
        idx = np.flatnonzero(obs.part_mask)
        if idx.size == 0:
            return self.fallback()
        i = int(self.rng.choice(idx))
        return obs.points[i].astype(np.float64), _unit(self.rng), "uniform"

    def curated(self, which: str) -> tuple[np.ndarray, np.ndarray, str]:
        obs = self.env.obs
        gt, norms = self._gt(obs)
        idx = np.flatnonzero(obs.part_mask & (norms > 1e-6))
        if gt is None or idx.size == 0:
            return self.fallback()
        g_point, g_dir = gt
        if self.curated_spread > 0:
            return self._curated_spread(which, idx, norms, g_dir)
        if which == "curated_large_rev":
            return g_point, -g_dir, which
        # Smallest flow: ties (a prismatic part: every point has norm 1) broken uniformly.
        low = idx[norms[idx] <= norms[idx].min() + 0.02]
        i = int(self.rng.choice(low))
        d = g_dir if which == "curated_small_gt" else -g_dir
        return obs.points[i].astype(np.float64), d, which

    def _curated_spread(self, which: str, idx: np.ndarray, norms: np.ndarray, g_dir: np.ndarray):
        """The curated failure `which` at a point drawn uniformly from the lowest (small) or highest
        (large) `curated_spread` quantile of the part's GT flow norms. A failed mode then has many
        contact points in the data, as a generator proposes it, instead of one strip."""
        obs = self.env.obs
        n = norms[idx]
        if which == "curated_large_rev":
            pool = idx[n >= np.quantile(n, 1.0 - self.curated_spread)]
            i = int(self.rng.choice(pool))
            return obs.points[i].astype(np.float64), -self._cache[3][i] / norms[i], which
        pool = idx[n <= np.quantile(n, self.curated_spread)]
        i = int(self.rng.choice(pool))
        d = g_dir if which == "curated_small_gt" else -g_dir
        return obs.points[i].astype(np.float64), d, which

    def anywhere(self) -> tuple[np.ndarray, np.ndarray, str]:
        """A uniform visible point of the whole object (any link), a uniform random unit direction."""
        obs = self.env.obs
        i = int(self.rng.integers(len(obs.points)))
        return obs.points[i].astype(np.float64), _unit(self.rng), "object"

    def flow(self, noise: float) -> tuple[np.ndarray, np.ndarray, str]:
        """A uniform visible part point with GT flow, that point's GT flow direction + N(0, noise^2) per axis."""
        obs = self.env.obs
        _, norms = self._gt(obs)
        idx = np.flatnonzero(obs.part_mask & (norms > 1e-6))
        if idx.size == 0:
            return self.fallback()
        i = int(self.rng.choice(idx))
        f = self._cache[3][i] / norms[i]
        while True:
            d = f + noise * self.rng.normal(size=3)
            n = float(np.linalg.norm(d))
            if n > 1e-9:
                return obs.points[i].astype(np.float64), d / n, "flow"

    def random(self, curated_fraction: float) -> tuple[np.ndarray, np.ndarray, str]:
        if self.rng.random() < curated_fraction:
            return self.curated(CURATED[int(self.rng.integers(len(CURATED)))])
        return self.uniform()


# --------------------------------------------------------------------------------------------
# one trajectory
# --------------------------------------------------------------------------------------------


def simulate_trajectory(env: ArticulatedEnv, obj: ArticulatedObject, joint: str, cfg: VerifierDataConfig,
                        seed: int) -> tuple[dict[str, np.ndarray], dict]:
    """One trajectory: (arrays by path relative to its group, group attributes). See module doc.

    Phases: the history (executed steps), the proposal set at the state it ends in, each proposal
    simulated from that state, the arrays. One ``rng`` feeds them in this order."""
    rng = np.random.default_rng(derive_seed(seed, "actions"))
    obs0 = env.reset(obj, joint, seed=derive_seed(seed, "env", bits=32), viewpoint=cfg.viewpoint)
    sampler = ActionSampler(env, rng, cfg.curated_spread)
    observations, h = _run_history(env, sampler, rng, cfg)
    current = env.obs
    props, gt_index = _proposal_set(env, sampler, rng, cfg, observations, h)
    p_out = _simulate_proposals(env, props)
    assert env.obs is current

    h_score = step_score(h["progress"], cfg)
    p_score = step_score(p_out["progress"], cfg)
    arrays = {
        **observation_arrays(observations, [env.gt_flow(o) for o in observations]),
        "hist/action_point": np.asarray(h["action_point"], dtype=np.float32),
        "hist/action_dir": np.asarray(h["action_dir"], dtype=np.float32),
        "hist/action_link": np.asarray(h["action_link"], dtype=np.int16),
        "hist/action_kind": np.asarray(h["action_kind"], dtype=np.int8),
        "hist/flow": np.stack(h["flow"]).astype(np.float32),
        "hist/contact": np.asarray(h["contact"], dtype=bool),
        "hist/reason": np.asarray(h["reason"], dtype=np.int8),
        "hist/delta_q": np.asarray(h["delta_q"], dtype=np.float64),
        "hist/progress": np.asarray(h["progress"], dtype=np.float64),
        "hist/score": h_score.astype(np.float32),
        "hist/target": history_target(h_score),
        "prop/action_point": np.asarray([p[0] for p in props], dtype=np.float32),
        "prop/action_dir": np.asarray([p[1] for p in props], dtype=np.float32),
        "prop/kind": np.asarray([KIND[p[2]] for p in props], dtype=np.int8),
        "prop/history_index": np.asarray([p[3] for p in props], dtype=np.int16),
        "prop/contact": np.asarray(p_out["contact"], dtype=bool),
        "prop/reason": np.asarray(p_out["reason"], dtype=np.int8),
        "prop/delta_q": np.asarray(p_out["delta_q"], dtype=np.float64),
        "prop/progress": np.asarray(p_out["progress"], dtype=np.float64),
        "prop/score": p_score.astype(np.float32),
        "prop/target": proposal_target(p_score, cfg, gt_index),
    }
    attrs = {"seed": int(seed), "history_length": len(h["progress"]), "num_proposals": len(props),
             "gt_proposal": gt_index, "eye": obs0.eye.astype(np.float32), "look_at": obs0.target.astype(np.float32)}
    return arrays, attrs


def _run_history(env: ArticulatedEnv, sampler: ActionSampler, rng: np.random.Generator,
                 cfg: VerifierDataConfig) -> tuple[list, dict[str, list]]:
    """Execute the history's steps from the reset state: (observations o_0..o_K, per-step lists).
    With ``truncate_at_success`` the env is left at the cut, and both are cut back to it."""
    # no draw at 0, so the reference's data stays byte-identical
    failures_only = cfg.failure_history_prob > 0 and rng.random() < cfg.failure_history_prob
    length = int(rng.integers(1, cfg.short_history_max + 1)) if failures_only else cfg.draw_history_length(rng)
    curated_order = [CURATED[int(k)] for k in rng.permutation(len(CURATED))] if failures_only else []

    observations = [env.obs]
    h: dict[str, list] = {k: [] for k in ("action_point", "action_dir", "action_link", "action_kind", "flow",
                                          "contact", "reason", "delta_q", "progress")}
    threshold = env.cfg.success_threshold
    cut = None  # truncate_at_success: (steps kept, saved state) after the last GT step short of success
    for i in range(length):
        obs = env.obs
        p_random = cfg.random_prob_closed if obs.opened_fraction < cfg.open_threshold else cfg.random_prob_open
        # the reference's last step is always GT (gt_last_prob 1: no draw, so its data is unchanged)
        gt_forced = not failures_only and i == length - 1 and (cfg.gt_last_prob >= 1.0 or rng.random() < cfg.gt_last_prob)
        if failures_only:
            point, direction, kind = (sampler.curated(curated_order[i]) if i < len(curated_order)
                                      else sampler.random(cfg.curated_fraction))
        else:
            point, direction, kind = (sampler.random(cfg.curated_fraction) if not gt_forced and rng.random() < p_random
                                      else sampler.gt())
        direction = direction / np.linalg.norm(direction)
        res = env.step(point, direction)
        observations.append(res.obs)
        h["action_point"].append(point)
        h["action_dir"].append(direction)
        h["action_link"].append(env.link_of_point(point, obs))
        h["action_kind"].append(KIND[kind])
        h["flow"].append(res.obs_flow)
        h["contact"].append(res.contact)
        h["reason"].append(_REASON[res.reason])
        h["delta_q"].append(res.delta_q)
        h["progress"].append(res.progress)
        if cfg.truncate_at_success:
            if res.opened_fraction >= threshold:
                if cut is not None:
                    break  # the episode would have ended here: go back to the cut
            elif kind == "gt":
                if cut is not None:
                    env.discard(cut[1])
                cut = (i + 1, env.save())
    if cut is not None:
        keep, state = cut
        if env.obs.opened_fraction >= threshold:
            env.restore(state)
            observations = observations[: keep + 1]
            h = {k: v[:keep] for k, v in h.items()}
        env.discard(state)
    return observations, h


def _proposal_set(env: ArticulatedEnv, sampler: ActionSampler, rng: np.random.Generator, cfg: VerifierDataConfig,
                  observations: list, h: dict[str, list]) -> tuple[list[tuple[np.ndarray, np.ndarray, str, int]], int]:
    """The proposals at the current state, as (point, unit direction, kind, history index or -1),
    and the GT proposal's index (-1: none)."""
    length = len(h["progress"])
    props: list[tuple[np.ndarray, np.ndarray, str, int]] = []
    for i in range(length):
        pt, d = env.transform_action(h["action_point"][i], h["action_dir"][i], observations[i],
                                     link=h["action_link"][i])
        props.append((pt, d / np.linalg.norm(d), "history", i))
    gt_index = -1
    point, direction, kind = sampler.gt()
    if kind == "gt":
        gt_index = len(props)
        props.append((point, direction, "gt", -1))
    for j in range(cfg.curated_proposals):
        point, direction, kind = sampler.curated(CURATED[j % len(CURATED)])
        props.append((point, direction / np.linalg.norm(direction), kind, -1))
    for _ in range(cfg.uniform_proposals):
        point, direction, kind = sampler.uniform()
        props.append((point, direction, kind, -1))
    for _ in range(cfg.object_proposals):  # drawn last, so the reference's sets are unchanged at 0
        point, direction, kind = sampler.anywhere()
        props.append((point, direction, kind, -1))
    for _ in range(cfg.flow_proposals):
        point, direction, kind = sampler.flow(cfg.flow_proposal_noise)
        props.append((point, direction, kind, -1))
    for _ in range(cfg.moved_proposals if length else 0):
        direction = props[int(rng.integers(length))][1]  # a history action as carried to this state
        point, _, kind = sampler.uniform()
        props.append((point, direction, "moved" if kind == "uniform" else kind, -1))
    return props, gt_index


def _simulate_proposals(env: ArticulatedEnv, props: list) -> dict[str, list]:
    """Each proposal executed from the current state, which is restored after each."""
    saved = env.save()
    p_out: dict[str, list] = {k: [] for k in ("contact", "reason", "delta_q", "progress")}
    try:
        for point, direction, _, _ in props:
            env.restore(saved)
            res = env.step(point, direction)
            p_out["contact"].append(res.contact)
            p_out["reason"].append(_REASON[res.reason])
            p_out["delta_q"].append(res.delta_q)
            p_out["progress"].append(res.progress)
        env.restore(saved)
    finally:
        env.discard(saved)
    return p_out


def trajectory_seed(cfg: VerifierDataConfig, obj_id: str, joint: str, index: int) -> int:
    """Seed of trajectory `index` of (object, joint): depends on nothing else (not the chunking)."""
    return derive_seed(cfg.seed, obj_id, joint, "trajectory", index)


# --------------------------------------------------------------------------------------------
# shards
# --------------------------------------------------------------------------------------------


def units(objects: Sequence[tuple[ArticulatedObject, str]], cfg: VerifierDataConfig,
          env: AnyEnvConfig) -> list[tuple[str, VerifierUnit]]:
    """Shard units ``(name, unit)`` of every target joint of (object, split) pairs, in input order."""
    return chunk_units(objects, cfg.trajectories_for, cfg.trajectories_per_shard,
                       lambda *where: VerifierUnit(*where, cfg, env))


def make_shard(unit: VerifierUnit) -> ShardData:
    """Simulate one shard of trajectories (worker side; pure function of the unit)."""
    arrays: dict[str, np.ndarray] = {}
    attrs: dict[str, dict] = {"": object_attrs(unit.obj, unit.joint, unit.split, unit.chunk, unit.stop - unit.start)}
    simulate = simulate_lift_trajectory if unit.obj.source == "uneven" else simulate_trajectory
    with make_env(unit.env) as env:
        for t in range(unit.start, unit.stop):
            seed = trajectory_seed(unit.cfg, unit.obj.id, unit.joint, t)
            traj, traj_attrs = simulate(env, unit.obj, unit.joint, unit.cfg, seed)
            group = traj_group(t)
            arrays.update({f"{group}/{k}": v for k, v in traj.items()})
            attrs[group] = {"traj_index": t, **traj_attrs}
    return ShardData(arrays=arrays, attrs=attrs)


def shard_attrs(cfg, attrs: dict) -> dict:
    """The root attributes every shard of a build carries (and a resumed build checks): `attrs` plus
    kind, schema version and seed (build_shards adds have_version)."""
    return {**attrs, "kind": "verifier", "schema_version": SCHEMA_VERSION, "seed": cfg.seed}


def build(store: ShardStore, objects: Sequence[tuple[ArticulatedObject, str]], cfg: VerifierDataConfig,
          env: AnyEnvConfig, executor: ExecutorConfig, attrs: dict, progress: bool = True) -> BuildReport:
    """Build (or resume) every verifier shard of `objects` ((object, split) pairs) into `store`."""
    return build_shards(store, units(objects, cfg, env), make_shard, executor, shard_attrs(cfg, attrs),
                        desc="verifier shards", progress=progress)


def summarize(store: ShardStore, success_threshold: float = 0.9) -> dict:
    """Label statistics of a built verifier store (for the stage's metrics and figure)."""
    import h5py

    per_category: dict[str, list[int]] = {}  # category -> [proposals, positive proposals]
    prop_targets, hist_targets, lengths = [], [], []
    gt_best = gt_best_score = gt_sets = 0
    ends: list[float] = []
    trajectories = 0
    for name in store.names():
        with h5py.File(store.path(name), "r") as f:
            cat = f.attrs["category"]
            counts = per_category.setdefault(cat, [0, 0])
            for key in sorted(f["data"]):
                g = f["data"][key]
                pt = g["prop/target"][()]
                prop_targets.append(pt)
                hist_targets.append(g["hist/target"][()])
                lengths.append(int(g.attrs["history_length"]))
                counts[0] += len(pt)
                counts[1] += int((pt > 0).sum())
                gi = int(g.attrs["gt_proposal"])
                if gi >= 0:
                    sc = g["prop/score"][()]
                    gt_sets += 1
                    gt_best += int(pt[gi] >= pt.max())
                    gt_best_score += int(sc[gi] >= sc.max() - 1e-6)
                ends.append(float(g["obs/opened_fraction"][-1]))
                trajectories += 1
    pt_all = np.concatenate(prop_targets) if prop_targets else np.zeros(0, np.float32)
    ht_all = np.concatenate(hist_targets) if hist_targets else np.zeros(0, np.float32)
    return {
        "samples": trajectories,
        "proposals": int(pt_all.size),
        "history_steps": int(ht_all.size),
        "mean_history_length": float(np.mean(lengths)) if lengths else 0.0,
        "positive_proposal_fraction": float((pt_all > 0).mean()) if pt_all.size else 0.0,
        "positive_history_fraction": float((ht_all > 0).mean()) if ht_all.size else 0.0,
        "gt_is_best_fraction": gt_best / gt_sets if gt_sets else 0.0,  # GT target = max target of its set
        "gt_best_score_fraction": gt_best_score / gt_sets if gt_sets else 0.0,  # GT's raw score is the set's best
        "no_gt_fraction": 1.0 - gt_sets / trajectories if trajectories else 0.0,  # sets without a GT action
        # trajectories whose current state is already a success (the part opened >= success_threshold)
        "current_state_success_fraction": float(np.mean(np.asarray(ends) >= success_threshold)) if ends else 0.0,
        "per_category_positive_fraction": {c: (v[1] / v[0] if v[0] else 0.0)
                                           for c, v in sorted(per_category.items())},
        "prop_targets": pt_all,
        "hist_targets": ht_all,
    }


def write_histogram(prop_targets: np.ndarray, hist_targets: np.ndarray, path: Path, title: str) -> None:
    """Histogram of proposal and history targets in [-1, 1]."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(8, 3.2))
    for ax, values, label in ((axes[0], prop_targets, "proposal targets"), (axes[1], hist_targets, "history targets")):
        ax.hist(values, bins=20, range=(-1, 1), color="tab:orange" if "prop" in label else "tab:green")
        ax.set_xlabel(label)
        ax.set_ylabel("count")
        ax.set_yscale("log")
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, metadata={"Software": None})
    plt.close(fig)
