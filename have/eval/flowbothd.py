"""FlowBotHD (Li et al. 2024), the switch-grasp baseline: the history-conditioned generator's flow
at the grasped point while the part keeps moving, a fresh grasp when it stops; with its consistency
check (CC), re-sampled rounds until a flow agrees with the last motion (paper's FlowBotHD w/ CC).

:func:`held_point` and :func:`contact_displacement` carry a history step's contact to the current
state through the links' poses.
"""

from __future__ import annotations

import time
from typing import Any, Sequence

import numpy as np
import torch

from have.eval.config import PolicyConfig
from have.eval.interface import Decision, Step, no_action
from have.eval.samplers import CondSampler
from have.eval.scoring import _as_np, decision_seed
from have.executor import derive_seed
from have.models.flow_action import flow_to_actions

__all__ = ["FlowBotHDPolicy", "held_point", "contact_displacement"]


def _after_poses(history: Sequence[Step], i: int, obs: Any) -> np.ndarray:
    """Link poses after step i: the next step's poses before, or the current observation's."""
    return history[i + 1].link_poses_before if i + 1 < len(history) else np.asarray(obs.link_poses)


def held_point(history: Sequence[Step], obs: Any) -> np.ndarray | None:
    """Where the gripper holds the object now: the last step's contact point moved with its
    link from that step's poses to ``obs.link_poses``; None when the last step made no contact."""
    from have.sim.flow import transform_action

    if not history or history[-1].contact_point is None or history[-1].contact_link is None:
        return None
    s = history[-1]
    p, _ = transform_action(s.contact_point, np.zeros(3), int(s.contact_link), s.link_poses_before,
                            np.asarray(obs.link_poses))
    return p.astype(np.float32)


def contact_displacement(history: Sequence[Step], i: int, obs: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """(displacement (3,) of step i's contact point during that step, the same vector rotated with
    the contact link to the current state (3,)); None without contact. The displacement is the
    GT observation flow at the contact point (the link's pose change applied to it)."""
    from have.sim.flow import transform_action

    s = history[i]
    if s.contact_point is None or s.contact_link is None:
        return None
    link = int(s.contact_link)
    after = _after_poses(history, i, obs)
    moved, _ = transform_action(s.contact_point, np.zeros(3), link, s.link_poses_before, after)
    disp = moved - np.asarray(s.contact_point, np.float64)
    # in the link frame, then to now: rotate with the link from after-step-i to the current poses
    _, now = transform_action(np.zeros(3), disp, link, after, np.asarray(obs.link_poses))
    return disp, now


class FlowBotHDPolicy:
    """FlowBotHD (docs/method.md, "Generator"): the conditional generator given the last ``hd_history_len`` steps,
    the switch-grasp policy, and optionally the consistency check (CC).

    Switch-grasp: with a held point h (:func:`held_point`), a sampled flow F keeps the grasp -
    candidates [h, then F's top-(k-1)], direction at h = F at the cloud point nearest h - unless
    ``max ||F|| - ||F(nearest h)|| > switch_threshold``, the last pull hit a joint limit, or F is
    zero at h; then (and without a held point) it acts on F's top-k.

    CC: the reference is the last successful pull's contact displacement (moved >
    ``cc_min_move``; :func:`contact_displacement`, rotated with its link to now). Each round
    draws N = ``cfg.samples`` flows; the first whose executed direction has cosine >
    ``cc_cosine`` to the reference is taken; after the first round and ``cc_max_resamples``
    re-sampling rounds without one, the first flow of the first round is executed unfiltered.
    With CC the diffuser's history holds only the successful pulls (contact moved >
    ``cc_min_move``). Without CC: one flow per step, the whole history.
    """

    def __init__(self, name: str, sampler: CondSampler, cfg: PolicyConfig, cc: bool):
        self.name, self.sampler, self.cfg, self.cc = name, sampler, cfg, bool(cc)
        self.seed = 0

    def reset(self, env, seed):
        self.seed = int(seed)

    def _moved(self, history, obs) -> list[int]:
        out = []
        for i in range(len(history)):
            d = contact_displacement(history, i, obs)
            if d is not None and float(np.linalg.norm(d[0])) > self.cfg.params.cc_min_move:
                out.append(i)
        return out

    def grasp_action(self, cloud: np.ndarray, flow: np.ndarray, held: np.ndarray | None,
                     hit_limit: bool) -> tuple[np.ndarray, np.ndarray, bool]:
        """(candidates (k, 3), dirs (k, 3), kept) of one flow (P', 3) on cloud (P', 3): see the class doc."""
        k = self.cfg.top_k
        c, d = flow_to_actions(torch.as_tensor(cloud), torch.as_tensor(flow), k=k, **self.cfg.rule)
        c, d = c.numpy().astype(np.float32), d.numpy().astype(np.float32)
        if held is None or hit_limit:
            return c, d, False
        mags = np.linalg.norm(flow, axis=1)
        j = int(np.argmin(((cloud - held) ** 2).sum(1)))
        if mags[j] <= 1e-9 or float(mags.max() - mags[j]) > self.cfg.params.switch_threshold:
            return c, d, False
        hd = (flow[j] / mags[j]).astype(np.float32)
        return (np.concatenate([held[None].astype(np.float32), c[: k - 1]]),
                np.concatenate([hd[None], d[: k - 1]]), True)

    def act(self, obs, history):
        if len(obs.points) == 0:
            return no_action()
        p = self.cfg.params
        ds = decision_seed(self.seed, len(history))
        moved = self._moved(history, obs) if self.cc else []
        cond_hist = [history[i] for i in moved] if self.cc else list(history)
        held = held_point(history, obs)
        hit = bool(history and history[-1].hit_limit)
        ref = None
        if self.cc and moved:
            r = contact_displacement(history, moved[-1], obs)[1]
            ref = r / max(float(np.linalg.norm(r)), 1e-12)
        n = self.cfg.samples if (self.cc and ref is not None) else 1
        rounds = 1 + (p.cc_max_resamples if ref is not None else 0)
        t0 = time.perf_counter()
        first, chosen, used_rounds = None, None, 0
        pts = np.asarray(obs.points, np.float32)
        for r in range(rounds):
            used_rounds = r + 1
            cloud, flows = self.sampler.sample_flows(pts, n, cond_hist, derive_seed(ds, "round", r))
            cloud, flows = _as_np(cloud), _as_np(flows)
            for f in flows:
                act = self.grasp_action(cloud, f, held, hit)
                if first is None:
                    first = act
                if ref is None:
                    chosen = act
                    break
                if float(act[1][0] @ ref) > p.cc_cosine:
                    chosen = act
                    break
            if chosen is not None:
                break
        consistent = chosen is not None and ref is not None
        c, d, kept = chosen if chosen is not None else first
        return Decision(c, d, time.perf_counter() - t0, 0.0,
                        {"rounds": used_rounds, "kept_grasp": kept, "consistent": consistent,
                         "filtered": ref is not None})
