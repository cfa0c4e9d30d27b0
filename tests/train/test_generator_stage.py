"""The library side of the generator training stages (have.train.generator_stage): model and data
building, the checkpoint record (resume only on a match), the code digest, rank handling; and
(slow) the stage script itself under ``torchrun --nproc_per_node 2``."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml

from have.data import generator_data as gd
from have.data.config import GeneratorDataConfig as ShardConfig
from have.data.shards import ShardStore
from have.executor import ExecutorConfig
from have.models.configs import FlowBot3DConfig, GeneratorConfig
from have.sim.articulated import EnvConfig
from have.sim.fixtures import write_cabinet
from have.sim.index import write_index
from have.train.generator_eval import FlowBot3DStageSection, GeneratorDataConfig, GeneratorEvalConfig, \
    GeneratorStageSection
from have.train.generator_stage import (Ranks, build, model_code_digest, distributed, fingerprint, prepare_checkpoint,
                                        stage_metrics)
from have.train.loop import TrainConfig

REPO = Path(__file__).resolve().parents[2]
ENV = EnvConfig(points=64, image_size=64)
SHARDS = ShardConfig(seed=1, samples_per_joint=3, closed_fraction=0.5, extra_closed=1, samples_per_shard=3,
                     viewpoint="random", flow_joints="target")


def write_task(root: Path) -> tuple[Path, Path]:
    """A two-cabinet task "t" (train: cabinet, test: cabinet_b): (assets folder, generator shards)."""
    cab = write_cabinet(root / "assets")
    other = dataclasses.replace(cab, id="cabinet_b")
    write_index(root / "assets" / "index.json", [cab, other], {"t": {"train": [cab.id], "test": [other.id]}})
    store = ShardStore(root / "generator")
    gd.build(store, [(cab, "train"), (other, "test")], SHARDS, ENV, ExecutorConfig(workers=1), {"task": "t"},
             progress=False)
    return root / "assets", store.root


@pytest.fixture(scope="module")
def task(tmp_path_factory):
    return write_task(tmp_path_factory.mktemp("task"))


def section(**train) -> GeneratorStageSection:
    model = GeneratorConfig(points=32, encoder="tiny", feat_dim=16, hidden=16, depth=1, heads=2, sample_steps=3)
    return GeneratorStageSection(model=model, train=TrainConfig(**{"epochs": 1, "batch_size": 4, **train}),
                                 data=GeneratorDataConfig(min_epoch_examples=10), eval=GeneratorEvalConfig())


# -- build -----------------------------------------------------------------------------------------

def test_build_model_and_datasets(task):
    _, data = task
    s = build("generator", section(), data)
    assert type(s.model).__name__ == "FlowGenerator" and s.model.cfg.points == 32
    assert len(s.train_base) == 8 and len(s.test) == 8  # 2 joints x (3 samples + 1 extra closed) per object
    assert len(s.train) == 16  # whole passes over the train split up to >= min_epoch_examples 10
    fb = FlowBot3DStageSection(model=FlowBot3DConfig(points=32, encoder="tiny", feat_dim=16), train=TrainConfig(),
                               data=GeneratorDataConfig(), eval=GeneratorEvalConfig())
    f = build("flowbot3d", fb, data)
    assert type(f.model).__name__ == "FlowBot3D" and len(f.train) == len(f.train_base) == 8
    with pytest.raises(ValueError, match="unknown model kind 'nope'"):
        build("nope", section(), data)


def test_stage_metrics_record(task):
    s = build("generator", section(), task[1])
    history = [{"epoch": 1, "train_loss": 2.0, "time_s": 1.5}, {"epoch": 2, "train_loss": 1.0, "val_loss": 1.2,
                                                                  "time_s": 2.5}]
    evaluation = {"wta": {"wta_cos_err": {1: 0.9, 4: 0.3}, "per_sample_cos_err": 0.8},
                  "success": {"success_rate": 0.5, "mean_progress": 0.2, "trials": 4, "per_category": {"a": 0.5}},
                  "door_modes": None}
    m = stage_metrics("generator", "t", "resume", history, s, evaluation, 1, 3.0, 4.0)
    assert m["epochs"] == 2 and m["epochs_run"] == 1 and m["train_loss"] == 1.0 and m["val_loss"] == 1.2
    assert m["wta_cos_err"] == {"1": 0.9, "4": 0.3} and m["wta_gain"] == pytest.approx(0.6)
    assert m["train_s_all_epochs"] == 4.0 and (m["train_s"], m["eval_s"]) == (3.0, 4.0)
    assert (m["train_examples"], m["epoch_examples"], m["test_examples"]) == (8, 16, 8) and "door_modes" not in m


# -- checkpoint record -----------------------------------------------------------------------------

def test_fingerprint_ignores_neutral_settings_only(task):
    _, data = task
    s = build("generator", section(), data)
    fp = fingerprint(s.model, section(), s.train_base)
    assert fp["code_sha256"] == model_code_digest() and fp["train_examples"] == 8 and fp["model_class"] == "FlowGenerator"
    # more epochs / other validation or thread settings keep the checkpoint (a resume)...
    assert fingerprint(s.model, section(epochs=9, val_examples=3, threads=2), s.train_base) == fp
    # ...settings that change the weights do not
    assert fingerprint(s.model, section(lr=3e-4), s.train_base)["train"] != fp["train"]
    assert fingerprint(s.model, section(seed=1), s.train_base) != fp
    other = build("generator", dataclasses.replace(section(), model=dataclasses.replace(section().model, hidden=8)),
                  data)
    assert fingerprint(other.model, section(), other.train_base)["model"] != fp["model"]


def test_prepare_checkpoint_resumes_only_on_a_matching_record(tmp_path, capsys):
    ckpt = tmp_path / "m" / "checkpoint.pt"
    ckpt.parent.mkdir()
    fp = {"model": {"hidden": 16}, "train": {"lr": 1e-4}, "code_sha256": "abc"}
    assert prepare_checkpoint(ckpt, fp) == "fresh"  # no checkpoint yet: the record is written
    assert json.loads(ckpt.with_suffix(".json").read_text()) == fp
    ckpt.write_bytes(b"weights")
    assert prepare_checkpoint(ckpt, fp) == "resume" and ckpt.read_bytes() == b"weights"
    changed = {**fp, "code_sha256": "def"}
    assert prepare_checkpoint(ckpt, changed) == "fresh"
    assert not ckpt.exists() and json.loads(ckpt.with_suffix(".json").read_text()) == changed
    said = capsys.readouterr().out
    assert "code_sha256" in said and "starting over" in said
    ckpt.write_bytes(b"weights")
    ckpt.with_suffix(".json").unlink()  # a checkpoint without a record is not trusted
    assert prepare_checkpoint(ckpt, fp) == "fresh" and not ckpt.exists()
    assert "(code_sha256, model, train); starting over" in capsys.readouterr().out  # every field counts as changed


def test_code_digest_follows_the_training_code_only(tmp_path):
    import have

    pkg = Path(have.__file__).resolve().parent
    root = tmp_path / "have"
    shutil.copytree(pkg, root, ignore=shutil.ignore_patterns("__pycache__"))
    d0 = model_code_digest(root)
    assert d0 == model_code_digest(root) == model_code_digest()  # deterministic; the default root is the installed package
    (root / "sim" / "index.py").write_text((root / "sim" / "index.py").read_text() + "\n# not training code\n")
    assert model_code_digest(root) == d0
    for rel in ("models/generator.py", "models/configs.py", "nn/dit.py", "nn/config.py", "train/loop.py",
                "train/config.py", "train/generator_stage.py", "data/datasets.py"):
        f = root / rel
        before = f.read_text()
        f.write_text(before + "\n# changed\n")
        assert model_code_digest(root) != d0, rel
        f.write_text(before)
    assert model_code_digest(root) == d0
    (root / "nn" / "extra_block.py").write_text("X = 1\n")  # a new nn module is training code too
    assert model_code_digest(root) != d0


def test_plain_run_is_rank_zero_of_one(monkeypatch):
    monkeypatch.delenv("WORLD_SIZE", raising=False)
    with distributed("cpu") as r:
        assert r == Ranks(0, 1) and r.is_main
        r.barrier()  # a no-op without a process group
        assert not torch.distributed.is_initialized()
    assert not Ranks(1, 2).is_main


# -- the stage under torchrun (slow) ---------------------------------------------------------------

TINY_GENERATOR = {"model": {"points": 32, "encoder": "tiny", "feat_dim": 16, "hidden": 16, "depth": 1, "heads": 2,
                            "sample_steps": 3},
                  "train": {"epochs": 2, "batch_size": 4, "val_examples": 4, "threads": 1, "device": "cpu"},
                  "data": {"min_epoch_examples": 0},
                  "eval": {"wta_ks": [1, 2], "wta_examples": 4, "success_trials": 1, "mode_samples": 4}}


@pytest.mark.slow
def test_stage_under_torchrun_two_ranks(tmp_path):
    from mlflow.tracking import MlflowClient

    from have.models.generator import FlowGenerator

    assets, data = write_task(tmp_path)
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    params["generator"] = {k: {**params["generator"][k], **v} for k, v in TINY_GENERATOR.items()}
    params["env"].update(points=64, image_size=64)
    ws = tmp_path / "ws"
    ws.mkdir()
    (ws / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    db = tmp_path / "mlflow.db"
    env = dict(os.environ, OMP_NUM_THREADS="1", MLFLOW_TRACKING_URI=f"sqlite:///{db}")
    out = ws / "out"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           str(REPO / "stages" / "train_generator.py"), "--model", "generator", "--task", "t", "--data", str(data),
           "--assets", str(assets), "--ckpt", str(out / "ckpt" / "checkpoint.pt"), "--history", str(out / "h.csv"),
           "--metrics", str(out / "m" / "metrics.json"), "--figures", str(out / "fig")]
    r = subprocess.run(cmd, cwd=ws, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    # rank 0 alone evaluated and wrote: one summary line, one metrics file, one MLflow run
    assert sum(line.startswith('{"wta_cos_err"') for line in r.stdout.splitlines()) == 1, r.stdout
    assert [p.name for p in (out / "m").iterdir()] == ["metrics.json"]
    m = json.loads((out / "m" / "metrics.json").read_text())
    assert m["epochs"] == m["epochs_run"] == 2 and m["checkpoint"] == "fresh" and m["train_examples"] == 8
    client = MlflowClient(tracking_uri=f"sqlite:///{db}")
    runs = client.search_runs([client.get_experiment_by_name("have").experiment_id])
    assert [x.data.tags["stage"] for x in runs] == ["train_generator@t"] and runs[0].info.status == "FINISHED"
    assert sorted({s.step for s in client.get_metric_history(runs[0].info.run_id, "train_loss")}) == [1, 2]
    # the same kind of checkpoint as a plain run, loadable with weights_only
    d = torch.load(out / "ckpt" / "checkpoint.pt", weights_only=True)
    assert d["world_size"] == 2 and d["epoch"] == 2 and d["model_class"] == "FlowGenerator"
    assert json.loads((out / "ckpt" / "checkpoint.json").read_text())["model_class"] == "FlowGenerator"
    model = FlowGenerator.from_checkpoint(d)
    assert model.sample(torch.rand(1, 32, 3), 2).shape == (1, 2, 32, 3)
    assert (out / "fig" / "wta_vs_k.png").is_file() and len((out / "h.csv").read_text().splitlines()) == 3
