"""How a policy scores proposals: the verifier's inputs built from an episode, and the two scorers.

* :func:`decision_seed` the seed of one decision of an episode; :func:`cloud_subsample` the
  verifier's cloud of that decision; :func:`combine_max_history` how much history it sees.
* :func:`history_fields` an episode's steps as the tensors of a :class:`have.models.verifier.History`.
* :class:`VerifierScorer` a trained verifier's scores of N proposals given the history;
  :class:`OracleScorer` the Oracle Verifier's (GT flow at the contact point, dotted with the direction).

Shared by the policies (:mod:`have.eval.policies`), classifier guidance (:mod:`have.eval.guidance`)
and the proposal-ranking measurement (:mod:`have.eval.proposal_ranking`).
"""

from __future__ import annotations

import hashlib
from typing import Any, Literal, Protocol, Sequence

import numpy as np
import torch

from have.eval.flow_estimate import estimate_flow
from have.eval.interface import Proposals, Step
from have.executor import derive_seed

__all__ = ["decision_seed", "combine_max_history", "cloud_subsample", "history_fields", "Scorer", "VerifierScorer",
           "OracleScorer"]

def decision_seed(episode_seed: int, step: int) -> int:
    """The seed of the decision at ``step`` (= len(history)) of the episode seeded ``episode_seed``."""
    return derive_seed(int(episode_seed), "decision", int(step))


def combine_max_history(requested: int, trained: int) -> int:
    """The history length a verifier sees: the smaller of the requested and the trained one,
    0 meaning "all" for either."""
    vals = [int(v) for v in (requested, trained) if int(v) > 0]
    return min(vals) if vals else 0


def cloud_subsample(num: int, n: int, seed: int) -> np.ndarray:
    """Sorted indices of ``n`` of ``num`` points without replacement (all when num <= n or
    n <= 0), deterministic in ``seed``."""
    if n <= 0 or num <= n:
        return np.arange(num)
    return np.sort(np.random.default_rng(int(seed)).choice(num, size=n, replace=False))


def _as_np(x: torch.Tensor) -> np.ndarray:
    return x.detach().cpu().numpy().astype(np.float32)


def history_fields(steps: Sequence[Step], device: torch.device | str = "cpu") -> dict[str, torch.Tensor] | None:
    """The hist_* fields (have.models.cond_generator.HISTORY_FIELDS) of one cloud's history, batch 1,
    GT observation flows; None for no steps. Clouds of different sizes are cut to the smallest
    (evenly strided points)."""
    if not steps:
        return None
    P = min(len(s.points_before) for s in steps)

    def cut(a: np.ndarray) -> np.ndarray:
        a = np.asarray(a, np.float32)
        if len(a) == P:
            return a
        return a[np.linspace(0, len(a) - 1, P).round().astype(int)]

    t = lambda a: torch.as_tensor(np.stack(a), dtype=torch.float32, device=device)[None]  # noqa: E731
    K = len(steps)
    return {
        "hist_points_before": t([cut(s.points_before) for s in steps]),
        "hist_flow": t([cut(s.flow) for s in steps]),
        "hist_action_point": t([np.asarray(s.action_point, np.float32) for s in steps]),
        "hist_action_dir": t([np.asarray(s.action_dir, np.float32) for s in steps]),
        "hist_mask": torch.ones(1, K, dtype=torch.bool, device=device),
    }


# -----------------------------------------------------------------------------
# scorers


class Scorer(Protocol):
    """Scores the N proposals of one decision (higher = better)."""

    def reset(self, env: Any, seed: int) -> None:
        """Start an episode (the oracle keeps the env; caches are cleared)."""

    def score(self, obs: Any, proposals: Proposals, history: Sequence[Step], seed: int) -> np.ndarray:
        """(N,) scores of ``proposals`` on observation ``obs`` given the steps so far."""


class VerifierScorer:
    """A trained verifier (``HAVEVerifier.score``) given the episode history.

    The verifier's input, built from the Steps (:meth:`inputs`):

    * every cloud o_j of the episode (o_0 = the first step's points_before, o_j = step j's
      points_after = step j+1's points_before, the current observation last) is subsampled to
      ``points`` points (0 = all) with indices seeded by (episode seed, j), so a cloud has the
      same subset at every decision, and a step's points_before and flow share the indices of
      o_{i-1} while its points_after has those of o_i - exactly how the training data pairs
      them (have.train.verifier_train.PreparedVerifierData);
    * only the last ``max_history`` steps (0 = all);
    * flows: the GT observation flow (``flow_source="gt"``) or :func:`estimate_flow` on the two
      full clouds (``"estimated"``, cached per step), plus Gaussian noise of std
      ``flow_noise`` m on every vector (seeded by the decision seed) when > 0.
    """

    def __init__(self, model, points: int = 0, max_history: int = 0, flow_source: Literal["gt", "estimated"] = "gt",
                 flow_noise: float = 0.0):
        if flow_source not in ("gt", "estimated"):
            raise ValueError(f"flow_source must be 'gt' or 'estimated', got {flow_source!r}")
        self.model = model
        self.points, self.max_history = int(points), int(max_history)
        self.flow_source, self.flow_noise = flow_source, float(flow_noise)
        self.episode_seed = 0
        self._est: dict[tuple[int, str], np.ndarray] = {}

    def reset(self, env: Any, seed: int) -> None:
        self.episode_seed = int(seed)
        self._est.clear()

    def _idx(self, j: int, num: int) -> np.ndarray:
        return cloud_subsample(num, self.points, derive_seed(self.episode_seed, "verifier_cloud", j))

    def _flow(self, i: int, step: Step) -> np.ndarray:
        if self.flow_source == "gt":
            return np.asarray(step.flow, np.float32)
        key = (i, hashlib.sha1(np.ascontiguousarray(step.points_before).tobytes()).hexdigest())
        if key not in self._est:
            self._est[key] = estimate_flow(step.points_before, step.points_after)
        return self._est[key]

    def inputs(self, obs: Any, history: Sequence[Step], seed: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(current cloud (P, 3), history dict of have.models.verifier.History fields, (K, P_h, 3) /
        (K, 3)) as the verifier sees them at the decision seeded ``seed``."""
        n = len(history)
        cur = np.asarray(obs.points, np.float32)
        cur = cur[self._idx(n, len(cur))]
        first = n - self.max_history if 0 < self.max_history < n else 0
        pb, fl, pa, ap, ad = [], [], [], [], []
        for i in range(first, n):
            s = history[i]
            ib = self._idx(i, len(s.points_before))
            ia = self._idx(i + 1, len(s.points_after))
            pb.append(np.asarray(s.points_before, np.float32)[ib])
            fl.append(self._flow(i, s)[ib])
            pa.append(np.asarray(s.points_after, np.float32)[ia])
            ap.append(np.asarray(s.action_point, np.float32))
            ad.append(np.asarray(s.action_dir, np.float32))
        P = len(cur)
        if pb and len({len(x) for x in pb + pa}) > 1:
            raise ValueError("history clouds differ in size after subsampling; give every Step the same "
                             "number of points or set the verifier's points")
        K = len(pb)
        hist = {
            "points_before": np.stack(pb) if K else np.zeros((0, P, 3), np.float32),
            "flow": np.stack(fl).astype(np.float32) if K else np.zeros((0, P, 3), np.float32),
            "points_after": np.stack(pa) if K else np.zeros((0, P, 3), np.float32),
            "action_point": np.stack(ap) if K else np.zeros((0, 3), np.float32),
            "action_dir": np.stack(ad) if K else np.zeros((0, 3), np.float32),
        }
        if self.flow_noise > 0 and K:
            rng = np.random.default_rng(derive_seed(int(seed), "flow_noise"))
            hist["flow"] = (hist["flow"] + rng.normal(0.0, self.flow_noise, hist["flow"].shape)).astype(np.float32)
        return cur, hist

    def score(self, obs, proposals: Proposals, history, seed) -> np.ndarray:
        from have.models.verifier import History

        cur, hist = self.inputs(obs, history, seed)
        h = History(**{k: torch.from_numpy(v) for k, v in hist.items()})
        out = self.model.score(torch.from_numpy(cur), torch.from_numpy(np.asarray(proposals.points, np.float32)),
                               torch.from_numpy(np.asarray(proposals.dirs, np.float32)), h)
        return out.detach().cpu().numpy().astype(np.float64)


class OracleScorer:
    """The Oracle Verifier's score of a proposal (privileged): the GT 3DAF (``env.gt_flow``,
    max-norm 1) at the observation point nearest to the proposal's contact point, dotted with
    the proposal's unit direction. It is 1 for the GT action, grows with articulation leverage
    and alignment, and is <= 0 off the moving part or against the opening direction, so the
    argmax is the proposal closest to the ground truth in this sense."""

    def __init__(self):
        self.env = None

    def reset(self, env: Any, seed: int) -> None:
        self.env = env

    @staticmethod
    def scores_from(obs_points: np.ndarray, gt_flow: np.ndarray, proposals: Proposals) -> np.ndarray:
        """obs_points (P, 3), gt_flow (P, 3) -> (N,) scores of the proposals (see the class doc)."""
        pts = np.asarray(obs_points, np.float64)
        pp = np.asarray(proposals.points, np.float64)
        nn = np.argmin(((pp[:, None, :] - pts[None]) ** 2).sum(-1), axis=1)  # (N,)
        d = np.asarray(proposals.dirs, np.float64)
        d = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
        return np.einsum("ni,ni->n", np.asarray(gt_flow, np.float64)[nn], d)

    def score(self, obs, proposals, history, seed) -> np.ndarray:
        if self.env is None:
            raise RuntimeError("OracleScorer.reset(env, seed) must be called before score")
        return self.scores_from(obs.points, self.env.gt_flow(obs), proposals)
