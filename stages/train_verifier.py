"""Stage `train_verifier@{task}-{variant}`: train one verifier variant on a task's verifier data.

The train split's trajectories are split (verifier.train.seed, val_fraction) into training and
validation parts; AdamW with early stopping on the validation loss
(have.train.verifier_train.train_with_early_stopping). ``checkpoint.pt`` is the last epoch (the
resume point of a killed run), ``model.pt`` the best epoch's verifier (have.models.verifier
format; load with ``have.models.verifier.load_checkpoint``). Metrics of the best model on the
validation part and on the test split (have.train.verifier_eval): MSE, pairwise and top-1
accuracy, by history length and by failure in history.
"""

import argparse
import math
import time
from pathlib import Path

import torch

from have.config import load_params
from have.io import write_json
from have.models.verifier import PRESETS, build_verifier, load_checkpoint, variant_config
from have.tracking import stage_run
from have.train.loop import derive_seed, write_history_csv
from have.train.verifier_eval import evaluate_verifier
from have.train.verifier_train import (PreparedVerifierData, VerifierTrainModule, split_indices,
                                       train_with_early_stopping)


def _clean(x):
    """NaN -> None (strict JSON), recursively."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--task", required=True, help="fullset, heldout or doors")
    ap.add_argument("--variant", required=True, help=f"one of {', '.join(PRESETS)}")
    ap.add_argument("--data", type=Path, required=True, help="the task's verifier shard folder")
    ap.add_argument("--out", type=Path, required=True, help="folder for checkpoint.pt (last) and model.pt (best)")
    ap.add_argument("--metrics", type=Path, required=True, help="JSON metrics file")
    ap.add_argument("--history", type=Path, required=True, help="per-epoch CSV (DVC plots)")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()

    params = load_params()
    vp = params.verifier
    if args.variant not in vp.variants:
        raise SystemExit(f"train_verifier: variant {args.variant!r} is not in verifier.variants {vp.variants} "
                         f"(known variants: {', '.join(PRESETS)})")
    cfg = variant_config(args.variant, vp.model)
    tc = vp.train_for(args.task)
    stage = f"train_verifier@{args.task}-{args.variant}"
    with stage_run(stage, {"verifier": {"model": cfg, "train": tc}, "task": args.task,
                           "variant": args.variant}) as run:
        torch.set_num_threads(tc.threads)
        t0 = time.perf_counter()
        data = PreparedVerifierData.load_splits(args.data, ("train", "test"), points=tc.points,
                                                max_history=tc.max_history, seed=tc.seed)
        full, test = data["train"], data["test"]
        tr_idx, val_idx = split_indices(len(full), tc.val_fraction, tc.seed)
        train_ds, val_ds = full.view(tr_idx, proposals=tc.proposals), full.view(val_idx, proposals=0)
        load_s = time.perf_counter() - t0
        print(f"[{stage}] {len(train_ds)} train / {len(val_ds)} val / {len(test)} test trajectories "
              f"(loaded in {load_s:.1f} s)", flush=True)
        if len(train_ds) == 0 or len(val_ds) == 0:
            raise SystemExit(f"{stage}: too few train-split trajectories in {args.data} ({len(full)})")

        torch.manual_seed(derive_seed(tc.seed, 17))
        verifier = build_verifier(cfg)
        # the data's hash too: a checkpoint trained on other data (e.g. rebuilt shards) is started over
        fingerprint = {"task": args.task, "model": cfg.to_dict(), "data_sha256": full.data_sha256,
                       "data": {k: getattr(tc, k) for k in ("points", "max_history", "proposals", "val_fraction",
                                                            "steps_per_epoch", "patience", "min_delta")}}
        module = VerifierTrainModule(verifier, fingerprint)
        args.out.mkdir(parents=True, exist_ok=True)
        t1 = time.perf_counter()
        history, info = train_with_early_stopping(
            module, train_ds, val_ds, tc, args.out / "checkpoint.pt", args.out / "model.pt",
            log_fn=lambda r: run.log_metrics({k: v for k, v in r.items() if k != "epoch"}, step=int(r["epoch"])))
        train_s = time.perf_counter() - t1

        t2 = time.perf_counter()
        device = "cuda" if tc.device != "cpu" and torch.cuda.is_available() else "cpu"
        best = load_checkpoint(args.out / "model.pt", map_location=device)
        val_m = evaluate_verifier(best, val_ds, tc.batch_size, device)
        test_m = evaluate_verifier(best, test, tc.batch_size, device)
        eval_s = time.perf_counter() - t2
        steps = sum(math.ceil(min(len(train_ds), tc.steps_per_epoch * tc.batch_size or len(train_ds)) / tc.batch_size)
                    for _ in range(info["epochs_run"]))
        metrics = {
            "task": args.task,
            "variant": args.variant,
            "train": {**info, "steps": steps, "train_trajectories": len(train_ds), "val_trajectories": len(val_ds),
                      "test_trajectories": len(test), "parameters": sum(p.numel() for p in verifier.parameters()),
                      "load_s": load_s, "train_s": train_s, "eval_s": eval_s,
                      "final_train_loss": history[-1].get("train_loss") if history else None},
            "val": val_m,
            "test": test_m,
            "wall_time_s": time.perf_counter() - t_start,
        }
        write_json(args.metrics, _clean(metrics))
        write_history_csv(history, args.history)
        run.log_metrics({k: v for k, v in _clean(metrics).items() if k not in ("task", "variant")})
        run.log_artifact(args.metrics)
        t = test_m["failure"]
        print(f"[{stage}] best epoch {info['best_epoch']}/{info['epochs_run']} (val loss {info['best_val_loss']:.4f}); "
              f"test, history with a failure: top-1 {t['top1']:.3f} (near-best {t['top1_near']:.3f}; {t['informative']} sets), "
              f"pairwise {t['pairwise']:.3f} ({t['pairs']} pairs); train {train_s:.1f} s, "
              f"total {time.perf_counter() - t_start:.1f} s", flush=True)


if __name__ == "__main__":
    main()
