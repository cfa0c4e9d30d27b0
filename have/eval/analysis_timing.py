"""Decision time of the generator and the verifier against the number of proposals N (Fig. 5 left).

One decision of HAVE = the generator samples N 3DAFs on the current cloud (DDIM, the checkpoint's
sampler) and turns each into its action (have.models.flow_action); the verifier scores the N
actions given a K-step history (the paper times K = 5). Both are timed on the same real cloud,
single-threaded (torch threads 1), as the median of `repeats` runs after one warm-up run.
Timings are informative (machine load changes them), never asserted.
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from typing import Iterator, Sequence

import numpy as np
import torch

from have.models.flow_action import flow_to_actions
from have.models.verifier import History

__all__ = ["decision_times", "one_thread"]


@contextmanager
def one_thread() -> Iterator[None]:
    """torch.set_num_threads(1) inside the block (restored after)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _median_s(fn, repeats: int) -> float:
    fn()  # warm-up: first-call allocations and lazy init are not decision cost
    ts = []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def _subsample(cloud: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    if n <= 0 or n >= len(cloud):
        return cloud
    return cloud[np.sort(rng.choice(len(cloud), size=n, replace=False))]


def decision_times(generator, verifier, cloud: np.ndarray, n_grid: Sequence[int], history_len: int, repeats: int,
                   seed: int, generator_points: int, verifier_points: int, top_k: int = 1) -> dict[str, list[float]]:
    """Median seconds per decision for each N: {"generator": [..], "verifier": [..]} (len(n_grid)).

    generator: a have.models.generator.FlowGenerator (``sample(points (1, P, 3), n)``); verifier:
    a have.models.verifier model; cloud (P, 3) a real observation; generator_points /
    verifier_points: the cloud sizes each model runs on (its training size); history_len: K
    steps of history for the verifier (random actions and flows: the cost does not depend on
    the values)."""
    rng = np.random.default_rng(seed)
    gp = torch.as_tensor(_subsample(cloud, generator_points, rng), dtype=torch.float32)[None]
    vp_np = _subsample(cloud, verifier_points, rng)
    vp = torch.as_tensor(vp_np, dtype=torch.float32)
    K = int(history_len)
    hist_cloud = torch.as_tensor(np.repeat(vp_np[None], K, axis=0), dtype=torch.float32)
    dirs = rng.normal(size=(K, 3))
    hist = History(points_before=hist_cloud,
                   flow=torch.as_tensor(rng.normal(scale=0.01, size=hist_cloud.shape), dtype=torch.float32),
                   action_point=torch.as_tensor(vp_np[rng.integers(len(vp_np), size=K)], dtype=torch.float32),
                   action_dir=torch.as_tensor(dirs / np.linalg.norm(dirs, axis=1, keepdims=True), dtype=torch.float32),
                   points_after=hist_cloud.clone())
    out: dict[str, list[float]] = {"generator": [], "verifier": []}
    with one_thread(), torch.no_grad():
        for n in n_grid:
            n = int(n)
            g = torch.Generator().manual_seed(seed)

            def gen():
                flows = generator.sample(gp, n, generator=g)[0]  # (n, P, 3)
                return flow_to_actions(gp[0], flows, k=top_k)

            pts = torch.as_tensor(vp_np[rng.integers(len(vp_np), size=n)], dtype=torch.float32)
            d = torch.as_tensor(rng.normal(size=(n, 3)), dtype=torch.float32)
            d = d / d.norm(dim=1, keepdim=True)
            out["generator"].append(_median_s(gen, repeats))
            out["verifier"].append(_median_s(lambda: verifier.score(vp, pts, d, hist), repeats))
    return out
