"""Verifier training data of the pick-up task: histories of failed lifts and a labelled proposal set
(docs/uneven.md, "Training data"; layout: :mod:`have.data.schema`, "Uneven objects").

One trajectory on an uneven object, from a pure function of its seed (as
:func:`have.data.verifier_data.simulate_trajectory`, which calls this for an uneven object):

1. Reset at rest under a random viewpoint (``viewpoint``).
2. History length L drawn as the articulated data's (``long_history_prob`` ...; the
   pick-up task's entry of ``dataset.verifier_overrides`` gives 1..10, paper App. B.2).
3. Each history step lifts at a uniform visible point of the object or, with probability
   ``informed_history_prob``, at a uniform visible point inside the CoM interval that the
   trajectory's earlier lifts allow (:func:`have.uneven.interval.com_intervals`): the lifts of a
   policy that reads the tilts, so that the data also holds histories closing in on the CoM, the
   states HAVE's own episodes reach. A lift that comes out level
   is drawn again (up to ``_REDRAWS`` times): an episode ends at its first level lift, so a policy
   only ever decides after failures, and the data holds just those states. Every lift is simulated;
   its history target is :func:`have.uneven.interval.history_target` (the signed offset of the lift
   from the CoM, -1 if the object dropped) and its observation flow shows the tilt.
4. The proposal set: the L history lifts (the object is at rest again, so they apply unchanged),
   the GT lift (the visible point nearest the CoM) and ``curated_proposals + uniform_proposals``
   uniform visible points, each labelled :func:`have.uneven.interval.proposal_target`
   (1 at the CoM, linear in the distance from it). The label is a function of the lift point and
   the CoM, so proposals are not simulated.
"""

from __future__ import annotations

import numpy as np

from have.data.config import VerifierDataConfig
from have.data.schema import KIND, observation_arrays
from have.executor import derive_seed
from have.sim.articulated import OK, REASONS
from have.sim.objects import ArticulatedObject
from have.uneven.env import UP, UnevenEnv
from have.uneven.interval import com_intervals, history_target, inside, proposal_target

__all__ = ["simulate_lift_trajectory"]

_REDRAWS = 20  # attempts to draw a failing history lift before keeping a level one
_REASON = {r: i for i, r in enumerate(REASONS)}


def simulate_lift_trajectory(env: UnevenEnv, obj: ArticulatedObject, joint: str, cfg: VerifierDataConfig,
                             seed: int) -> tuple[dict[str, np.ndarray], dict]:
    """One pick-up trajectory: (arrays by path relative to its group, group attributes). See module doc."""
    rng = np.random.default_rng(derive_seed(seed, "actions"))
    obs0 = env.reset(obj, joint, seed=derive_seed(seed, "env", bits=32), viewpoint=cfg.viewpoint)
    length = cfg.draw_history_length(rng)  # as the articulated data's (1..10 here)
    com_x, size = float(obj.meta["com"][0]), float(obj.meta["length"])

    def uniform_point(interval: np.ndarray | None = None) -> np.ndarray:
        """A uniform visible point; inside `interval` (lo, hi) along the object when any point is."""
        pts = env.obs.points
        if interval is not None:
            idx = np.flatnonzero(inside(env.lift_coordinate(pts), interval))
            if idx.size:
                return pts[int(rng.choice(idx))].astype(np.float64)
        return pts[int(rng.integers(len(pts)))].astype(np.float64)

    observations = [obs0]
    h: dict[str, list] = {k: [] for k in ("point", "x", "tilt", "flow", "contact", "reason", "rise", "progress",
                                          "dropped")}
    for _ in range(length):
        # no draw at 0, so that setting's data does not change
        informed = cfg.informed_history_prob > 0 and rng.random() < cfg.informed_history_prob
        known = (com_intervals(size, zip(h["x"], h["tilt"], h["dropped"]), env.cfg.tilt_threshold)[-1]
                 if informed and h["x"] else None)  # the CoM interval the lifts so far allow
        for _ in range(_REDRAWS):
            point = uniform_point(known)
            res = env.step(point, UP)
            if not res.success:
                break
        observations.append(res.obs)
        h["point"].append(point)
        h["x"].append(res.lift_x)
        h["flow"].append(res.obs_flow)
        h["contact"].append(res.contact)
        h["reason"].append(_REASON[res.reason])
        h["rise"].append(res.rise)
        h["progress"].append(res.progress)
        h["dropped"].append(res.dropped)
        h["tilt"].append(res.tilt)

    props: list[tuple[np.ndarray, str, int]] = [(h["point"][i], "history", i) for i in range(length)]
    gt_index = len(props)
    props.append((env.gt_action()[0], "gt", -1))
    props += [(uniform_point(), "uniform", -1) for _ in range(cfg.curated_proposals + cfg.uniform_proposals)]
    prop_x = env.lift_coordinate(np.asarray([pt for pt, _, _ in props]))

    h_target = history_target(np.asarray(h["x"]), com_x, size, np.asarray(h["dropped"]))
    p_target = proposal_target(prop_x, com_x, size)
    m = len(props)
    up = np.tile(UP, (length, 1))
    arrays = {
        **observation_arrays(observations, [env.gt_flow(o) for o in observations]),
        "hist/action_point": np.asarray(h["point"], dtype=np.float32),
        "hist/action_dir": up.astype(np.float32),
        "hist/action_link": np.full(length, -1, dtype=np.int16),
        "hist/action_kind": np.full(length, KIND["uniform"], dtype=np.int8),
        "hist/flow": np.stack(h["flow"]).astype(np.float32),
        "hist/contact": np.asarray(h["contact"], dtype=bool),
        "hist/reason": np.asarray(h["reason"], dtype=np.int8),
        "hist/delta_q": np.asarray(h["rise"], dtype=np.float64),
        "hist/progress": np.asarray(h["progress"], dtype=np.float64),
        "hist/score": h_target,
        "hist/target": h_target,
        "prop/action_point": np.asarray([pt for pt, _, _ in props], dtype=np.float32),
        "prop/action_dir": np.tile(UP, (m, 1)).astype(np.float32),
        "prop/kind": np.asarray([KIND[k] for _, k, _ in props], dtype=np.int8),
        "prop/history_index": np.asarray([i for _, _, i in props], dtype=np.int16),
        "prop/contact": np.ones(m, dtype=bool),
        "prop/reason": np.full(m, _REASON[OK], dtype=np.int8),
        "prop/delta_q": np.abs(prop_x - com_x),
        "prop/progress": np.full(m, np.nan),
        "prop/score": p_target,
        "prop/target": p_target,
    }
    attrs = {"seed": int(seed), "history_length": length, "num_proposals": m, "gt_proposal": gt_index,
             "eye": obs0.eye.astype(np.float32), "look_at": obs0.target.astype(np.float32)}
    return arrays, attrs
