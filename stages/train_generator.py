"""Stages `train_generator@{task}`, `train_cond_generator@{task}`, `train_flowbot3d@{task}`: train a
3DAF model (AdamW, have.train.loop), then evaluate it (have.train.generator_eval): WTA error vs K,
one-step success per category on the task's test objects, and door mode coverage (doors task).

Resume: the checkpoint (state dicts, weights_only=True, written atomically every epoch) is a
persistent DVC output; next to it ``<ckpt>.json`` records what it was trained with, and only a
matching record resumes (have.train.generator_stage).

Distributed: ``torchrun --standalone --nproc_per_node 2 stages/train_generator.py <same args>``
trains with DDP on every rank (gloo on CPU); rank 0 alone evaluates, writes the outputs and logs
the MLflow run, the other ranks wait for it and exit.
"""

import argparse
import json
from contextlib import nullcontext
from pathlib import Path

import torch

from have.config import load_params
from have.io import write_json
from have.tracking import StageRun, stage_run
from have.train.generator_stage import (MODELS, build, distributed, evaluate, fingerprint, prepare_checkpoint,
                                        stage_metrics)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--model", required=True, choices=MODELS, help="params.yaml section / model type")
    ap.add_argument("--task", required=True, help="asset task: fullset, heldout or doors")
    ap.add_argument("--data", type=Path, required=True, help="training shards (generator data; verifier data for cond_generator)")
    ap.add_argument("--assets", type=Path, required=True, help="folder of index.json (test objects for the simulation checks)")
    ap.add_argument("--ckpt", type=Path, required=True, help="checkpoint file (resumed if its record matches)")
    ap.add_argument("--history", type=Path, required=True, help="per-epoch history CSV (DVC plots)")
    ap.add_argument("--metrics", type=Path, required=True, help="JSON metrics file")
    ap.add_argument("--figures", type=Path, required=True, help="folder for the WTA-vs-K figure")
    args = ap.parse_args(argv)

    from have.sim.index import load_index
    from have.train import generator_eval as E
    from have.train.loop import train, write_history_csv

    params = load_params()
    section = getattr(params, args.model)
    stage = f"train_{args.model}@{args.task}"
    with distributed(section.train.device) as ranks:
        # One MLflow run per stage: rank 0 logs; the other ranks get a handle that records nothing.
        logged_params = {args.model: section, "env": params.env_for(args.task)}
        tracking = stage_run(stage, logged_params) if ranks.is_main else nullcontext(StageRun(stage))
        with tracking as run:
            if section.train.threads > 0:
                torch.set_num_threads(section.train.threads)
            setup = build(args.model, section, args.data)
            if ranks.is_main:
                mode = prepare_checkpoint(args.ckpt, fingerprint(setup.model, section, setup.train_base))
            ranks.barrier()  # no rank reads the checkpoint before rank 0 has kept or deleted it
            logged: set[int] = set()

            def log(rec: dict) -> None:  # called on rank 0 only
                logged.add(int(rec["epoch"]))
                run.log_metrics({k: v for k, v in rec.items() if k != "epoch"}, step=int(rec["epoch"]))

            t_train = run.elapsed
            history = train(setup.model, setup.train, setup.test, section.train, args.ckpt, log)
            train_s = run.elapsed - t_train
            if not ranks.is_main:
                return  # distributed() holds this rank at its final barrier until rank 0 is done
            new_epochs = len(logged)
            for rec in history:  # epochs of an earlier (resumed) run: the MLflow curve stays complete
                if int(rec["epoch"]) not in logged:
                    log(rec)
            write_history_csv(history, args.history)
            dev = E.device_of(section.train)
            model = type(setup.model).from_checkpoint(args.ckpt).to(dev)

            t_eval = run.elapsed
            test_objects = load_index(args.assets).split(args.task, "test")
            evaluation = evaluate(model, setup.test, test_objects, section, params.env_for(args.task), dev)
            eval_s = run.elapsed - t_eval

            metrics = stage_metrics(args.model, args.task, mode, history, setup, evaluation, new_epochs,
                                    train_s, eval_s)
            metrics["wall_time_s"] = run.elapsed
            curve = evaluation["wta"]["wta_cos_err"]
            write_json(args.metrics, metrics)
            E.plot_wta_curve(curve, args.figures / "wta_vs_k.png", f"{stage}: WTA cosine error vs K")
            run.log_metrics({k: v for k, v in metrics.items() if isinstance(v, (int, float, dict))
                             and not isinstance(v, bool) and k != "door_modes"}, step=len(history))
            modes = evaluation["door_modes"]
            if modes is not None:
                run.log_metrics({"door_modes.min_fraction": modes["min_fraction"],
                                 "door_modes.classifier_gt_accuracy": modes["classifier_gt_accuracy"]},
                                step=len(history))
            run.log_artifact(args.metrics)
            run.log_artifact(args.history)
            run.log_artifact(args.figures)
            print(json.dumps({k: metrics[k] for k in ("wta_cos_err", "one_step_success", "train_s", "eval_s")}))


if __name__ == "__main__":
    main()
