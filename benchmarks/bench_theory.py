"""Cost of one Monte Carlo point of the theory stage, per reward model.

    python benchmarks/bench_theory.py [--n 50] [--trials 10000] [--repeats 3]

For each kind of `have.theory.simulate` (binary, binary_dependent, gaussian, gmm, uniform,
pairwise): the best of `repeats` timed runs of `simulate(kind, n, trials, seed 0)` at the paper's
largest N (50) and trial count (10k). The goal is < 0.2 s per point (the theory stage simulates
~150 points); the ratio column is the time over that goal.
"""

from __future__ import annotations

import argparse
import time

from have.theory import simulate

# arguments of each kind (one representative point; the cost does not depend on the values)
KINDS = {
    "binary": dict(p_g=0.4, p_v=0.7),
    "binary_dependent": dict(p_g=0.4, p_v1=0.7, p_v0=0.6),
    "gaussian": dict(sigma_g=1.0, sigma_v=0.5),
    "gmm": dict(sigma_g=1.0, sigma_v=0.5),
    "uniform": dict(sigma_v=0.5),
    "pairwise": dict(p_v=0.8),
}
GOAL_S = 0.2


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=50, help="samples per trial (N)")
    ap.add_argument("--trials", type=int, default=10_000, help="Monte Carlo trials")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per kind (best kept)")
    args = ap.parse_args()
    print(f"{'kind':<18} {'best s':>8} {'/ goal':>7}")
    for kind, kw in KINDS.items():
        best = float("inf")
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            simulate(kind, args.n, args.trials, 0, **kw)
            best = min(best, time.perf_counter() - t0)
        print(f"{kind:<18} {best:8.4f} {best / GOAL_S:7.2f}")


if __name__ == "__main__":
    main()
