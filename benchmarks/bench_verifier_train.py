"""CPU benchmark of one verifier training step, by optimiser implementation.

One step = forward, the three losses, backward, gradient clipping and the AdamW update, on a batch
shaped like the default training (params.yaml ``verifier``: B 16 decisions, P 64 points per cloud,
M 8 proposals, K <= 8 history steps), with the default HAVE architecture. AdamW runs as

  for-loop   ``torch.optim.AdamW`` with ``foreach=False, fused=False`` (one kernel per parameter),
  foreach    ``foreach=True`` (multi-tensor kernels),
  fused      ``fused=True`` (one fused kernel; what have.train.loop uses),

timed side by side in one run (interleaved, best of ``--reps``), with the optimiser update alone
and the whole step reported in ms and as a ratio to the for-loop.

    python benchmarks/bench_verifier_train.py              # 1 thread, the training stages' setting
    python benchmarks/bench_verifier_train.py --threads 2 --batch 32
"""

from __future__ import annotations

import argparse
import time

import torch

from have.config import load_params
from have.models.verifier import build_verifier
from have.train.toy import toy_verifier_batch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--reps", type=int, default=20)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    p = load_params(a.params).verifier
    data = toy_verifier_batch(a.batch, p.train.points, p.train.proposals, p.train.max_history)
    kinds = {"for-loop": {"foreach": False, "fused": False}, "foreach": {"foreach": True}, "fused": {"fused": True}}
    runs = {}
    for name, kw in kinds.items():
        torch.manual_seed(0)
        model = build_verifier(p.model).train()
        runs[name] = (model, torch.optim.AdamW(model.parameters(), lr=p.train.lr, weight_decay=p.train.weight_decay, **kw))
    step_t = {n: [] for n in kinds}
    opt_t = {n: [] for n in kinds}
    for rep in range(a.reps + 2):  # two warm-up rounds
        for name, (model, opt) in runs.items():
            t0 = time.perf_counter()
            opt.zero_grad(set_to_none=True)
            loss, _ = model.loss(data)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), p.train.grad_clip or float("inf"))
            t1 = time.perf_counter()
            opt.step()
            t2 = time.perf_counter()
            if rep >= 2:
                step_t[name].append(t2 - t0)
                opt_t[name].append(t2 - t1)
    base_s, base_o = min(step_t["for-loop"]), min(opt_t["for-loop"])
    print(f"verifier training step, B {a.batch}, P {p.train.points}, M {p.train.proposals}, K <= {p.train.max_history}, "
          f"{a.threads} thread(s), best of {a.reps}")
    print(f"{'AdamW':10s}{'step ms':>10s}{'ratio':>8s}{'update ms':>11s}{'ratio':>8s}")
    for name in kinds:
        s, o = min(step_t[name]), min(opt_t[name])
        print(f"{name:10s}{1000 * s:10.1f}{s / base_s:8.2f}{1000 * o:11.2f}{o / base_o:8.2f}")


if __name__ == "__main__":
    main()
