"""CPU benchmark of the generator models as the pipeline uses them.

In one run (torch.set_num_threads(2) by default):
  (c) fp32 matmul throughput (torch.mm, 1024 and 2048): the reference for every fraction;
  (a) one training step (loss + backward + AdamW) of the default FlowGenerator at batch 32,
      with the PointNet++ grouping's share of it;
  (b) one sampling decision of FlowGenerator.sample: N = 1, 10, 30 flows for one cloud with
      the default DDIM steps (the grouping is planned once per decision; its share is shown);
  (d) the same for the history-conditioned generator (history of ``--history`` steps): one
      training step at batch 32 and N = 30 at guidance scale 1 (one branch) and 0.5 (both
      branches in one batched forward);
  (e) FlowBot3D: one training step at batch 32 and one prediction.
Times are best-of-``--reps`` (the machine is shared); achieved GFLOP/s use torch's
FlopCounterMode and are given as a fraction of the matmul throughput.

    python benchmarks/bench_generator.py
    python benchmarks/bench_generator.py --points 1200 --encoder paper --hidden 128 --depth 5   # paper scale
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

import torch
from torch.utils.flop_counter import FlopCounterMode

from have.models.cond_generator import CondFlowGenerator
from have.models.configs import CondGeneratorConfig, FlowBot3DConfig, GeneratorConfig
from have.models.flowbot3d import FlowBot3D
from have.models.generator import FlowGenerator
from have.train.toy import toy_flow


def timeit(fn, reps: int, warmup: int = 1) -> float:
    for _ in range(warmup):
        fn()
    best = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def flops(fn) -> float:
    with FlopCounterMode(display=False) as fc:
        fn()
    return float(fc.get_total_flops())


def cloud_batch(B: int, P: int, K: int = 0, seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    pts = torch.rand(B, P, 3, generator=g) - 0.5
    flow = torch.stack([toy_flow(pts[b], b % 2)[0] for b in range(B)])
    out = {"points": pts, "flow": flow, "mask": flow.norm(dim=-1) > 0}
    if K:
        d = torch.randn(B, K, 3, generator=g)
        out.update(hist_points_before=pts[:, None].expand(B, K, P, 3).contiguous(), hist_flow=0.05 * flow[:, None].expand(B, K, P, 3).contiguous(),
                   hist_action_point=pts[:, :K], hist_action_dir=d / d.norm(dim=-1, keepdim=True),
                   hist_mask=torch.ones(B, K, dtype=torch.bool))
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    d = GeneratorConfig()
    p.add_argument("--points", type=int, default=d.points)
    p.add_argument("--encoder", default=d.encoder)
    p.add_argument("--feat", type=int, default=d.feat_dim)
    p.add_argument("--hidden", type=int, default=d.hidden)
    p.add_argument("--depth", type=int, default=d.depth)
    p.add_argument("--heads", type=int, default=d.heads)
    p.add_argument("--steps", type=int, default=d.sample_steps, help="DDIM steps per decision")
    p.add_argument("--batch", type=int, default=32)
    p.add_argument("--samples", type=int, nargs="+", default=[1, 10, 30])
    p.add_argument("--history", type=int, default=CondGeneratorConfig().history_len, help="history steps (cond generator)")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--reps", type=int, default=3)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    cfg = dataclasses.replace(d, points=a.points, encoder=a.encoder, feat_dim=a.feat, hidden=a.hidden, depth=a.depth,
                              heads=a.heads, sample_steps=a.steps)
    model = FlowGenerator(cfg)
    print(f"FlowGenerator {cfg}")
    print(f"params {sum(q.numel() for q in model.parameters()) / 1e6:.3f} M; threads {torch.get_num_threads()}; "
          f"load average {os.getloadavg()[0]:.2f} (best of {a.reps})")

    # (c) matmul throughput first
    peak = 0.0
    for n in (1024, 2048):
        A, B = torch.randn(n, n), torch.randn(n, n)
        s = timeit(lambda: torch.mm(A, B), a.reps)
        peak = max(peak, 2 * n**3 / s / 1e9)
        print(f"(c) torch.mm {n}x{n}: {s * 1e3:8.1f} ms  {2 * n**3 / s / 1e9:6.1f} GFLOP/s")

    def frac(fl: float, s: float) -> str:
        return f"{fl / 1e9:.2f} GFLOP -> {fl / s / 1e9:.1f} GFLOP/s = {fl / s / 1e9 / peak:.0%} of mm"

    def train_step_fn(m, batch):
        opt = torch.optim.AdamW(m.parameters(), lr=1e-4, weight_decay=1e-5)

        def step():
            loss, _ = m.loss(batch)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()

        return step

    # (a) training step
    batch = cloud_batch(a.batch, a.points)
    step = train_step_fn(model, batch)
    s_train = timeit(step, a.reps)
    s_plan = timeit(lambda: model.plan(batch["points"]), 3 * a.reps)
    fl = flops(step)
    print(f"(a) train step batch {a.batch}: {s_train * 1e3:8.1f} ms (grouping {s_plan * 1e3:.1f} ms = "
          f"{s_plan / s_train:.0%}); {frac(fl, s_train)}")

    # (b) sampling decisions
    model.eval()
    cloud = batch["points"][:1]
    s_plan1 = timeit(lambda: model.plan(cloud), 5 * a.reps)
    print(f"(b) FlowGenerator.sample, DDIM {a.steps} steps; grouping of one cloud {s_plan1 * 1e3:.1f} ms (once per decision)")
    for N in a.samples:
        gen = lambda: torch.Generator().manual_seed(1)  # noqa: E731
        s = timeit(lambda: model.sample(cloud, N, generator=gen()), a.reps)
        fl = flops(lambda: model.sample(cloud, N, generator=gen()))
        print(f"    N={N:3d}: {s * 1e3:8.1f} ms per decision | grouping share {s_plan1 / s:5.1%} | {frac(fl, s)}")
        if N == max(a.samples):
            print(f"    goal N={N} in < 1.5 s: {'MEETS' if s < 1.5 else 'MISSES'} ({s:.2f} s)")

    # (d) conditional generator
    ccfg = CondGeneratorConfig(**{**dataclasses.asdict(cfg), "history_len": a.history})
    cm = CondFlowGenerator(ccfg)
    K = max(1, a.history)
    hb = cloud_batch(a.batch, a.points, K)
    step = train_step_fn(cm, hb)
    s_ct = timeit(step, a.reps)
    print(f"(d) CondFlowGenerator (history {K} steps, hist_dim {ccfg.hist_dim}, {ccfg.hist_layers} layers; "
          f"params {sum(q.numel() for q in cm.parameters()) / 1e6:.3f} M): train step batch {a.batch} {s_ct * 1e3:8.1f} ms "
          f"(p_drop {ccfg.p_drop_history}); {frac(flops(step), s_ct)}")
    cm.eval()
    h1 = {k: v[:1] for k, v in hb.items()}
    N = max(a.samples)
    for scale in (1.0, 0.5):
        s = timeit(lambda: cm.sample(h1["points"], N, history=h1, guidance_scale=scale), a.reps)
        print(f"    N={N} guidance {scale}: {s * 1e3:8.1f} ms per decision")

    # (e) FlowBot3D
    fb = FlowBot3D(FlowBot3DConfig(points=a.points, encoder=a.encoder, feat_dim=a.feat))
    step = train_step_fn(fb, batch)
    s_ft = timeit(step, a.reps)
    fb.eval()
    s_fp = timeit(lambda: fb.sample(cloud, 1), a.reps)
    print(f"(e) FlowBot3D: train step batch {a.batch} {s_ft * 1e3:8.1f} ms; prediction {s_fp * 1e3:.1f} ms; "
          f"{frac(flops(step), s_ft)}")


if __name__ == "__main__":
    main()
