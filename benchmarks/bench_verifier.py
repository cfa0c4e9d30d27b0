"""CPU benchmark of one verifier decision: batched ``score`` vs one proposal at a time.

For each cloud size P (default 512, the env default, and 256) and N = 1, 10, 30 proposals with
a history of K = 5 steps, times side by side in one run (torch.set_num_threads(2) by default):

  batched   one ``model.score(points, N proposals, history)`` call: the history (both
            PointNet++ encoders, observation transformer) is encoded once and the N proposal
            fields share one grouping of the current cloud;
  one-by-one  N calls of ``model.score`` with one proposal each (what a naive policy does:
            the history is re-encoded N times);

and prints ms per decision, the speed-up ratio, and the share of the history encoding.

    python benchmarks/bench_verifier.py                    # paper-size HAVE, P 512 and 256
    python benchmarks/bench_verifier.py --variant vanilla_transformer --points 512
"""

from __future__ import annotations

import argparse
import os
import time

import torch
import torch.nn.functional as F

from have.models.verifier import History, VerifierConfig, build_verifier, variant_config


def timeit_interleaved(fns, reps: int, warmup: int = 1) -> list[float]:
    """Best-of-``reps`` seconds per call of each function, the functions run in turn (A, B, C,
    A, B, C, ...) so that load from other processes on a shared machine hits all alike; the
    minimum is the least disturbed estimate of what the code itself costs."""
    for fn in fns:
        for _ in range(warmup):
            fn()
    ts = [[] for _ in fns]
    for _ in range(reps):
        for t, fn in zip(ts, fns):
            t0 = time.perf_counter()
            fn()
            t.append(time.perf_counter() - t0)
    return [min(t) for t in ts]


def make_decision(P: int, K: int, N: int, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    pts = torch.rand(P, 3, generator=g) - 0.5  # a ~1 m object
    hb = torch.rand(K, P, 3, generator=g) - 0.5
    flow = torch.randn(K, P, 3, generator=g) * 0.02
    hist = History(
        points_before=hb,
        flow=flow,
        action_point=hb[:, 0],
        action_dir=F.normalize(torch.randn(K, 3, generator=g), dim=-1),
        points_after=hb + flow,
    )
    idx = torch.randint(0, P, (N,), generator=g)
    return pts, pts[idx], F.normalize(torch.randn(N, 3, generator=g), dim=-1), hist


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, nargs="+", default=[512, 256])
    ap.add_argument("--samples", type=int, nargs="+", default=[1, 10, 30])
    ap.add_argument("--history", type=int, default=5)
    ap.add_argument("--variant", default="have", help="a verifier preset name (have, vanilla_transformer, ...)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    cfg = variant_config(args.variant, VerifierConfig())
    model = build_verifier(cfg).eval()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"verifier {args.variant}: d {cfg.d_model}, heads {cfg.heads}, layers {cfg.layers}, ffn {cfg.ffn}, "
        f"PointNet++ k {cfg.pn_k}, {sum(p.numel() for p in model.parameters()) / 1e6:.2f} M params; "
        f"K = {args.history}, threads {torch.get_num_threads()}, load average {load:.1f} on {os.cpu_count()} cores"
    )
    print(f"{'P':>5} {'N':>4} {'batched ms':>11} {'one-by-one ms':>14} {'ratio':>7} {'history ms':>11} {'hist share':>10}")
    for P in args.points:
        for N in args.samples:
            pts, pp, pd, hist = make_decision(P, args.history, N)
            with torch.no_grad():
                batched = model.score(pts, pp, pd, hist)
                single = torch.cat([model.score(pts, pp[i : i + 1], pd[i : i + 1], hist) for i in range(N)])
            assert torch.allclose(batched, single, atol=1e-4), (batched - single).abs().max()
            def enc():
                with torch.no_grad():
                    model.encode_history(
                        hist.points_before[None], hist.flow[None], hist.action_point[None],
                        hist.action_dir[None], torch.ones(1, args.history, dtype=torch.bool),
                        hist.points_after[None],
                    )

            t_b, t_s, t_h = timeit_interleaved(
                [
                    lambda: model.score(pts, pp, pd, hist),
                    lambda: [model.score(pts, pp[i : i + 1], pd[i : i + 1], hist) for i in range(N)],
                    enc,
                ],
                args.reps,
            )
            print(
                f"{P:>5} {N:>4} {t_b * 1e3:>11.1f} {t_s * 1e3:>14.1f} {t_s / t_b:>6.1f}x "
                f"{t_h * 1e3:>11.1f} {t_h / t_b:>9.0%}"
            )


if __name__ == "__main__":
    main()
