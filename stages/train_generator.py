"""Stages `train_generator@{task}`, `train_cond_generator@{task}`, `train_flowbot3d@{task}`: train a
3DAF model (AdamW, have.train.loop), then evaluate it (have.train.generator_eval): WTA error vs K,
one-step success per category on the task's test objects, and door mode coverage (doors task).

Resume: the checkpoint (state dicts, weights_only=True, written atomically every epoch) is a
persistent DVC output. Next to it, ``<ckpt>.json`` records what the checkpoint was trained with
(model config, the optimisation settings that change the result, the data settings, a digest
of the training shards and one of the training code: models, nn blocks, loop, datasets); a run
whose record matches resumes (a killed run, or more epochs), any
other starts over (the old checkpoint is deleted, saying why).
"""

import argparse
import hashlib
import json
import time
from pathlib import Path

import torch

from have.config import load_params, to_dict
from have.io import write_json
from have.tracking import stage_run

MODELS = ("generator", "cond_generator", "flowbot3d")
# TrainConfig fields that do not change the trained weights (a changed one keeps the checkpoint).
_NEUTRAL_TRAIN = ("epochs", "val_every", "wta_k", "val_examples", "ckpt_every", "num_workers", "device", "threads")


def build(model_name: str, section, data_dir: Path):
    """(model, train dataset, validation dataset, eval dataset) of one model type."""
    from have.data.datasets import CondGeneratorDataset, GeneratorDataset
    from have.train.generator_eval import RepeatDataset

    if model_name == "generator":
        from have.models.generator import FlowGenerator

        model = FlowGenerator(section.model)
    elif model_name == "flowbot3d":
        from have.models.flowbot3d import FlowBot3D

        model = FlowBot3D(section.model)
    else:
        from have.models.cond_generator import CondFlowGenerator

        model = CondFlowGenerator(section.model)
    if model_name == "cond_generator":
        h = section.model.history_len or None
        mk = lambda split: CondGeneratorDataset(data_dir, split, section.data.history_prefixes, max_history=h)  # noqa: E731
    else:
        mk = lambda split: GeneratorDataset(data_dir, split)  # noqa: E731
    train_base, test = mk("train"), mk("test")
    return model, train_base, RepeatDataset.at_least(train_base, section.data.min_epoch_examples), test


def code_digest() -> str:
    """SHA-256 of the code that determines the trained weights (models, nn blocks, loop, datasets)."""
    import have

    root = Path(have.__file__).resolve().parent
    files = [root / "models" / f for f in ("configs.py", "generator.py", "cond_generator.py", "flowbot3d.py")]
    files += sorted((root / "nn").glob("*.py")) + [root / "train" / "loop.py", root / "data" / "datasets.py",
                                                   root / "data" / "batch.py"]
    h = hashlib.sha256()
    for f in files:
        if f.is_file():
            h.update(f"{f.relative_to(root)}\0".encode() + f.read_bytes())
    return h.hexdigest()


def fingerprint(model, section, train_base) -> dict:
    """What the checkpoint depends on (see the module doc)."""
    h = hashlib.sha256()
    for name in sorted(train_base.reader.names):
        h.update(f"{name}\0{train_base.reader.attrs[name].get('content_sha256', '')}\0".encode())
    tcfg = {k: v for k, v in to_dict(section.train).items() if k not in _NEUTRAL_TRAIN}
    return {"model_class": type(model).__name__, "model": model.config_dict(), "train": tcfg,
            "data": to_dict(section.data), "train_shards_sha256": h.hexdigest(), "train_examples": len(train_base),
            "code_sha256": code_digest()}


def prepare_checkpoint(ckpt: Path, fp: dict) -> str:
    """Keep a checkpoint whose record matches ``fp`` ("resume"), else delete it ("fresh")."""
    rec = ckpt.with_suffix(".json")
    if ckpt.exists():
        old = json.loads(rec.read_text()) if rec.exists() else None
        if old == fp:
            return "resume"
        diff = sorted(k for k in fp if old is None or old.get(k) != fp.get(k))
        print(f"{ckpt}: trained with other settings ({', '.join(diff) or 'no record'}); starting over")
        ckpt.unlink()
    write_json(rec, fp)
    return "fresh"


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
    t0 = time.perf_counter()

    from have.sim.index import load_index
    from have.train import generator_eval as E
    from have.train.loop import train, write_history_csv

    params = load_params()
    section = getattr(params, args.model)
    stage = f"train_{args.model}@{args.task}"
    with stage_run(stage, {args.model: section, "env": params.env}) as run:
        if section.train.threads > 0:
            torch.set_num_threads(section.train.threads)
        model, train_base, train_ds, test_ds = build(args.model, section, args.data)
        mode = prepare_checkpoint(args.ckpt, fingerprint(model, section, train_base))
        logged: set[int] = set()

        def log(rec: dict) -> None:
            logged.add(int(rec["epoch"]))
            run.log_metrics({k: v for k, v in rec.items() if k != "epoch"}, step=int(rec["epoch"]))

        t_train = time.perf_counter()
        history = train(model, train_ds, test_ds, section.train, args.ckpt, log)
        train_s = time.perf_counter() - t_train
        new_epochs = len(logged)
        for rec in history:  # epochs of an earlier (resumed) run: the MLflow curve stays complete
            if int(rec["epoch"]) not in logged:
                log(rec)
        write_history_csv(history, args.history)
        model = type(model).from_checkpoint(args.ckpt).to(E.device_of(section.train))

        t_eval = time.perf_counter()
        ev, env, dev = section.eval, params.env, E.device_of(section.train)
        wta = E.wta_curve(model, test_ds, ev.wta_ks, ev.wta_examples, ev.seed, ev.batch_size, dev)
        test_objects = load_index(args.assets).split(args.task, "test")
        success = E.one_step_success(E.model_policy(model, env.top_k, dev), test_objects, env, ev.success_trials, ev.seed)
        doors = [o for o in test_objects if o.source == "door"]
        modes = (E.door_mode_coverage(model, doors, env, ev.mode_samples, ev.seed, ev.min_mode_fraction, dev)
                 if doors and ev.mode_samples else None)
        eval_s = time.perf_counter() - t_eval

        last = history[-1] if history else {}
        curve = wta["wta_cos_err"]
        metrics = {
            "model": args.model, "task": args.task, "checkpoint": mode,
            "epochs": len(history), "train_examples": len(train_base), "epoch_examples": len(train_ds),
            "test_examples": len(test_ds),
            "train_loss": last.get("train_loss"), "val_loss": last.get("val_loss"),
            "wta_cos_err": {str(k): v for k, v in curve.items()},
            "wta_gain": curve[min(curve)] - curve[max(curve)],  # error drop from K_min to K_max samples
            "per_sample_cos_err": wta["per_sample_cos_err"],
            "one_step_success": success["success_rate"],
            "one_step_mean_progress": success["mean_progress"],
            "one_step_trials": success["trials"],
            "one_step_success_per_category": success["per_category"],
            "epochs_run": new_epochs, "train_s": train_s, "eval_s": eval_s,
            "train_s_all_epochs": sum(float(r.get("time_s", 0.0)) for r in history),  # incl. epochs before a resume
        }
        if modes is not None:
            metrics["door_modes"] = modes
        metrics["wall_time_s"] = time.perf_counter() - t0
        write_json(args.metrics, metrics)
        E.plot_wta_curve(curve, args.figures / "wta_vs_k.png", f"{stage}: WTA cosine error vs K")
        run.log_metrics({k: v for k, v in metrics.items() if isinstance(v, (int, float, dict))
                         and not isinstance(v, bool) and k != "door_modes"}, step=len(history))
        if modes is not None:
            run.log_metrics({"door_modes.min_fraction": modes["min_fraction"],
                             "door_modes.classifier_gt_accuracy": modes["classifier_gt_accuracy"]}, step=len(history))
        run.log_artifact(args.metrics)
        run.log_artifact(args.history)
        run.log_artifact(args.figures)
        print(json.dumps({k: metrics[k] for k in ("wta_cos_err", "one_step_success", "train_s", "eval_s")}))


if __name__ == "__main__":
    main()
