"""CPU benchmark of the generator's building blocks (PointNet2Dense + DiTDenoiser + DDIM).

Measures, in one run and with torch.set_num_threads(2) by default:
  (a) one training step (forward + backward + AdamW) at batch 32,
  (b) one sampling decision: N = 1, 10, 30 flows for one point cloud with DDIM ``--steps``,
      with the PointNet++ grouping planned once per decision vs re-planned every step (for
      the one cloud, broadcast) vs naively re-planned for every sample every step,
  (c) fp32 matmul throughput (torch.mm, square 1024 and 2048),
and prints ms per call, the achieved GFLOP/s (FLOPs counted with torch's FlopCounterMode)
as a fraction of the matmul throughput, and the grouping's share of the decision time.

    python benchmarks/bench_nn.py                      # proposed CPU defaults
    python benchmarks/bench_nn.py --points 512 --hidden 128 --depth 5   # other sizes
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

import torch
import torch.nn as nn
from torch.utils.flop_counter import FlopCounterMode

from have.nn.config import PointNet2Config
from have.nn.diffusion import GaussianDiffusion
from have.nn.dit import DiTDenoiser
from have.nn.pointnet2 import PointNet2Dense


class FlowDenoiser(nn.Module):
    """eps(x_t) for a noisy 3D articulation flow x_t (B', P, 3) on points xyz (B, P, 3)."""

    def __init__(self, feat: int, hidden: int, depth: int, heads: int, pn_cfg: PointNet2Config):
        super().__init__()
        self.enc = PointNet2Dense(3, feat, pn_cfg)  # positions + 3 noisy-flow channels
        self.dit = DiTDenoiser(feat, hidden, depth, heads, 3)

    def forward(self, xyz, flow_t, t, grouping=None):
        return self.dit(self.enc(xyz, flow_t, grouping), t)  # (B', P, 3)


def timeit(fn, reps: int, warmup: int = 1) -> float:
    """Best-of-``reps`` seconds per call: the machine is shared, and the minimum is the
    least disturbed estimate of what the code itself costs."""
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return min(ts)


def count_flops(fn) -> float:
    with FlopCounterMode(display=False) as fc:
        fn()
    return float(fc.get_total_flops())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--points", type=int, default=256, help="points per cloud")
    p.add_argument("--feat", type=int, default=128, help="PointNet++ per-point feature dim (DiT input)")
    p.add_argument("--hidden", type=int, default=64, help="DiT hidden size")
    p.add_argument("--depth", type=int, default=3, help="DiT blocks")
    p.add_argument("--heads", type=int, default=4, help="DiT heads")
    p.add_argument("--k", type=int, default=16, help="ball-query neighbours")
    p.add_argument("--sa-width", type=int, default=64, help="SA MLP width (output = 2x)")
    p.add_argument("--steps", type=int, default=10, help="DDIM steps per decision")
    p.add_argument("--batch", type=int, default=32, help="training batch")
    p.add_argument("--samples", type=int, nargs="+", default=[1, 10, 30], help="N flows per decision")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--reps", type=int, default=3)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    w = a.sa_width
    # PointNet2Config.dense_cpu() at the defaults (sa-width 64, k 16, feat 128)
    cfg = dataclasses.replace(
        PointNet2Config.dense_cpu(), k=(a.k,), sa_mlps=((w, w, 2 * w),),
        global_mlp=(2 * w, 4 * w), fp_mlps=((2 * w, 2 * w), (a.feat, a.feat)),
    )
    model = FlowDenoiser(a.feat, a.hidden, a.depth, a.heads, cfg)
    diff = GaussianDiffusion(num_steps=100)
    nparam = sum(q.numel() for q in model.parameters())
    print(f"config: points={a.points} feat={a.feat} DiT hidden={a.hidden} depth={a.depth} heads={a.heads} "
          f"SA ratio 0.25 r 0.2 k {a.k} mlp ({w},{w},{2*w}) + global; DDIM steps={a.steps}; "
          f"threads={torch.get_num_threads()}; params={nparam / 1e6:.3f} M; "
          f"load average {os.getloadavg()[0]:.2f} (shared machine: timings are best of {a.reps})")

    # (c) matmul throughput first: the reference for every fraction below
    peak = 0.0
    for n in (1024, 2048):
        A, B = torch.randn(n, n), torch.randn(n, n)
        s = timeit(lambda: torch.mm(A, B), reps=a.reps)
        gf = 2 * n**3 / s / 1e9
        peak = max(peak, gf)
        print(f"(c) torch.mm {n}x{n}: {s * 1e3:8.1f} ms  {gf:6.1f} GFLOP/s")

    # (a) training step
    xyz = torch.rand(a.batch, a.points, 3) - 0.5  # (B, P, 3) in an object-sized 1 m cube
    x0 = torch.randn(a.batch, a.points, 3) * 0.5
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4, weight_decay=1e-5)
    gen = torch.Generator().manual_seed(0)

    def train_step(grouping=None):
        g = grouping if grouping is not None else model.enc.plan(xyz)
        loss = diff.training_loss(lambda x, t: model(xyz, x, t, g), x0, generator=gen)["loss"]
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    s_plan_b = timeit(lambda: model.enc.plan(xyz), reps=3 * a.reps)  # cheap: more reps
    s_train = timeit(train_step, reps=a.reps)
    g_cached = model.enc.plan(xyz)
    flops_train = count_flops(lambda: train_step(g_cached))
    print(f"(a) train step batch {a.batch}: {s_train * 1e3:8.1f} ms (grouping {s_plan_b * 1e3:.1f} ms of it, "
          f"{s_plan_b / s_train:.0%}; cacheable per example); {flops_train / 1e9:.2f} GFLOP -> "
          f"{flops_train / s_train / 1e9:.1f} GFLOP/s = {flops_train / s_train / 1e9 / peak:.0%} of mm")

    # (b) one decision: N flows for one cloud
    model.eval()
    cloud = xyz[:1]  # (1, P, 3)
    s_plan1 = timeit(lambda: model.enc.plan(cloud), reps=5 * a.reps)
    print(f"(b) DDIM {a.steps} steps; grouping of one cloud: {s_plan1 * 1e3:.1f} ms")
    for N in a.samples:
        shape = (N, a.points, 3)

        def once():  # plan once per decision, broadcast to the N samples
            g = model.enc.plan(cloud)
            return diff.ddim_sample_loop(lambda x, t: model(cloud, x, t, g), shape, steps=a.steps,
                                         generator=torch.Generator().manual_seed(1))

        def per_step():  # re-plan the one cloud at every step
            return diff.ddim_sample_loop(lambda x, t: model(cloud, x, t, model.enc.plan(cloud)), shape,
                                         steps=a.steps, generator=torch.Generator().manual_seed(1))

        def naive():  # every sample re-planned at every step (no sharing at all)
            xyzN = cloud.expand(N, -1, -1)
            return diff.ddim_sample_loop(lambda x, t: model(xyzN, x, t), shape, steps=a.steps,
                                         generator=torch.Generator().manual_seed(1))

        with torch.inference_mode():
            s_once = timeit(once, reps=a.reps)
            s_step = timeit(per_step, reps=a.reps)
            s_naive = timeit(naive, reps=max(1, a.reps - 1))
            g1 = model.enc.plan(cloud)
            fl = count_flops(lambda: model(cloud, torch.randn(shape), torch.zeros(N, dtype=torch.long), g1))
        fl_dec = fl * a.steps
        print(f"    N={N:3d}: once/decision {s_once * 1e3:8.1f} ms | re-plan per step {s_step * 1e3:8.1f} ms | "
              f"naive per sample+step {s_naive * 1e3:8.1f} ms | grouping share: once {s_plan1 / s_once:5.1%}, "
              f"per step {a.steps * s_plan1 / s_step:5.1%} | {fl_dec / 1e9:.2f} GFLOP -> "
              f"{fl_dec / s_once / 1e9:.1f} GFLOP/s = {fl_dec / s_once / 1e9 / peak:.0%} of mm")
        if N == max(a.samples):
            goal = "MEETS" if s_once < 1.5 else "MISSES"
            print(f"    goal N={N} in < 1.5 s: {goal} ({s_once:.2f} s)")


if __name__ == "__main__":
    main()
