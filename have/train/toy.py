"""A synthetic 3DAF dataset and a tiny training entry, for tests, smoke runs and the DDP check.

``ToyFlowDataset``: clouds of P points in a unit box; the half x > 0 is a revolute "door" whose
vertical hinge is on its left or right edge (two modes, by sample parity), and the GT flow is
the normalised 3DAF of that door (max norm 1, zero on the fixed half). With ``max_history > 0``
each sample also carries a random-length history (hist_* fields, VerifierBatch names) whose
observation flow reveals the hinge side; ``collate_fn`` pads it.

    python -m have.train.toy --out /tmp/toy.pt --epochs 2            # one process
    torchrun --nproc_per_node 2 -m have.train.toy --out /tmp/toy.pt  # DDP, same checkpoint kind
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import torch
from torch.utils.data import Dataset

from have.models.cond_generator import collate_history
from have.train.loop import train_seed

__all__ = ["ToyFlowDataset", "toy_flow", "toy_verifier_batch", "main"]


def toy_flow(points: torch.Tensor, mode: int) -> tuple[torch.Tensor, torch.Tensor]:
    """(flow (P, 3), mask (P,)) of the door x > 0 hinged at y = -0.5 (mode 0) or +0.5 (mode 1)."""
    mask = points[:, 0] > 0
    hinge = torch.tensor([0.0, -0.5 if mode == 0 else 0.5, 0.0])
    r = points - hinge
    flow = torch.stack([-r[:, 1], r[:, 0], torch.zeros_like(r[:, 0])], -1)  # z x r
    if mode == 1:
        flow = -flow  # opens the other way round
    flow = flow * mask[:, None]
    return flow / flow.norm(dim=-1).max().clamp_min(1e-9), mask


class ToyFlowDataset(Dataset):
    def __init__(self, n: int = 8, points: int = 64, seed: int = 0, max_history: int = 0):
        self.n, self.points, self.seed, self.max_history = int(n), int(points), int(seed), int(max_history)

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        g = torch.Generator().manual_seed(train_seed(self.seed, i))
        pts = torch.rand(self.points, 3, generator=g) - 0.5
        flow, mask = toy_flow(pts, i % 2)
        out = {"points": pts, "flow": flow, "mask": mask}
        if self.max_history > 0:
            k = i % (self.max_history + 1)  # 0 .. max_history steps, some samples without history
            before = pts.expand(k, -1, -1) + 0.01 * torch.randn(k, self.points, 3, generator=g)
            idx = torch.randint(0, self.points, (k,), generator=g)
            d = torch.randn(k, 3, generator=g)
            out.update(
                hist_points_before=before,
                hist_flow=0.05 * flow.expand(k, -1, -1).clone(),
                hist_action_point=before[torch.arange(k), idx],
                hist_action_dir=d / d.norm(dim=-1, keepdim=True),
                hist_mask=torch.ones(k, dtype=torch.bool),
            )
        return out

    @staticmethod
    def collate_fn(samples):
        return collate_history(samples)


def toy_verifier_batch(B: int, P: int, M: int, K: int, seed: int = 0):
    """A :class:`have.models.batch.VerifierBatch` of B random decisions shaped like a training batch:
    P points per cloud, M proposals, 0..K history steps (random per decision), random targets."""
    from have.data.datasets import collate_verifier

    g = torch.Generator().manual_seed(seed)
    items = []
    for _ in range(B):
        k = int(torch.randint(0, K + 1, (1,), generator=g))

        def r(*shape):
            return torch.rand(*shape, generator=g) - 0.5

        def unit(n):
            return torch.nn.functional.normalize(torch.randn(n, 3, generator=g), dim=1)

        items.append({"points": r(P, 3), "hist_points_before": r(k, P, 3), "hist_points_after": r(k, P, 3),
                      "hist_flow": 0.05 * r(k, P, 3), "hist_action_point": r(k, 3), "hist_action_dir": unit(k),
                      "hist_target": 2 * r(k), "prop_action_point": r(M, 3), "prop_action_dir": unit(M),
                      "prop_target": 2 * r(M), "gt_proposal": -1, "hist_len_full": k})
    return collate_verifier(items)


def tiny_generator_config(points: int = 64):
    """A generator small enough for seconds-long CPU tests."""
    from have.models.configs import GeneratorConfig

    return GeneratorConfig(points=points, feat_dim=16, hidden=16, depth=1, heads=2, learn_sigma=False, sample_steps=4)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description="tiny generator training on the toy dataset (DDP-ready)")
    p.add_argument("--out", required=True, help="checkpoint path")
    p.add_argument("--epochs", type=int, default=2)
    p.add_argument("--examples", type=int, default=8, help="training examples")
    p.add_argument("--points", type=int, default=64)
    p.add_argument("--batch", type=int, default=4, help="global batch size")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    from have.models.generator import FlowGenerator
    from have.train.loop import TrainConfig, train

    torch.manual_seed(a.seed)
    model = FlowGenerator(tiny_generator_config(a.points))
    cfg = TrainConfig(seed=a.seed, epochs=a.epochs, batch_size=a.batch, lr=1e-3, val_every=1, wta_k=2, threads=1)
    hist = train(model, ToyFlowDataset(a.examples, a.points, a.seed), ToyFlowDataset(2, a.points, a.seed + 1), cfg, a.out)
    # every rank writes a checksum of its final parameters: DDP ranks must agree exactly
    rank = int(os.environ.get("RANK", "0"))
    total = sum(float(v.double().sum()) for v in model.state_dict().values())
    Path(f"{a.out}.rank{rank}.sum").write_text(f"{total!r} {hist[-1]['train_loss']!r}\n")


if __name__ == "__main__":
    main()
