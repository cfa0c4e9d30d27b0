"""The training loop: history and logging, checkpoint save / kill / resume == straight run,
weights_only loading, atomicity, other models, and DDP under torchrun (slow)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import torch.nn as nn
from torch.utils.data import DataLoader, Dataset

from have.models.cond_generator import CondFlowGenerator
from have.models.configs import CondGeneratorConfig, FlowBot3DConfig, GeneratorConfig
from have.models.flowbot3d import FlowBot3D
from have.models.generator import FlowGenerator
from have.train.loop import NonFiniteLoss, TrainConfig, load_training_checkpoint, train, write_history_csv
from have.train.toy import ToyFlowDataset

REPO = Path(__file__).resolve().parents[2]
P = 32


def tiny_gen(seed=0):
    torch.manual_seed(seed)
    return FlowGenerator(GeneratorConfig(points=P, encoder="tiny", feat_dim=16, hidden=16, depth=1, heads=2,
                                         learn_sigma=True, sample_steps=3))


def tcfg(**kw):
    base = dict(seed=3, epochs=4, batch_size=4, lr=1e-3, weight_decay=1e-5, grad_clip=1.0, val_every=2, wta_k=2,
                threads=1)  # tiny models: one thread is fastest (and the test machine is shared)
    base.update(kw)
    return TrainConfig(**base)


TRAIN, VAL = ToyFlowDataset(8, P, 0), ToyFlowDataset(2, P, 1)


class Crash(RuntimeError):
    pass


class CrashAfter(Dataset):
    """The toy dataset that raises after `limit` item reads (a killed run)."""

    def __init__(self, ds, limit):
        self.ds, self.limit, self.reads = ds, limit, 0

    def __len__(self):
        return len(self.ds)

    def __getitem__(self, i):
        self.reads += 1
        if self.reads > self.limit:
            raise Crash("killed")
        return self.ds[i]


def test_history_logging_and_checkpoint(tmp_path):
    logged = []
    ck = tmp_path / "gen.pt"
    hist = train(tiny_gen(), TRAIN, VAL, tcfg(epochs=2), ck, log_fn=logged.append)
    assert [r["epoch"] for r in hist] == [1, 2] and logged == hist
    assert {"train_loss", "train_mse", "train_vlb", "lr", "time_s"} <= set(hist[0])
    assert "val_loss" not in hist[0]  # val_every 2
    assert {"val_loss", "val_mse", "val_wta_cos_err"} <= set(hist[1])
    assert 0.0 <= hist[1]["val_wta_cos_err"] <= 2.0
    # weights_only load, plain config dicts, nothing half-written left behind
    d = torch.load(ck, weights_only=True)
    assert d["epoch"] == 2 and d["model_class"] == "FlowGenerator" and d["world_size"] == 1
    assert d["model_config"]["hidden"] == 16 and d["train_config"]["lr"] == 1e-3
    assert d["history"][1]["val_wta_cos_err"] == hist[1]["val_wta_cos_err"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gen.pt"]  # no temporary file left
    # the rebuilt model samples exactly like the trained one
    m = FlowGenerator.from_checkpoint(ck)
    trained = tiny_gen()
    trained.load_state_dict(d["model"])
    pts = VAL[0]["points"][None]
    a = m.sample(pts, 2, generator=torch.Generator().manual_seed(0))
    b = trained.sample(pts, 2, generator=torch.Generator().manual_seed(0))
    assert torch.equal(a, b)
    with pytest.raises(ValueError):
        FlowBot3D.from_checkpoint(ck)
    # resuming with another architecture fails naming the field
    other = FlowGenerator(GeneratorConfig(points=P, encoder="tiny", feat_dim=16, hidden=32, depth=1, heads=2,
                                          learn_sigma=True, sample_steps=3))
    with pytest.raises(ValueError, match="hidden"):
        train(other, TRAIN, VAL, tcfg(epochs=3), ck)
    # loss curves as a CSV for DVC plots
    write_history_csv(hist, tmp_path / "curves.csv")
    lines = (tmp_path / "curves.csv").read_text().splitlines()
    assert lines[0].split(",")[:2] == ["epoch", "train_loss"] and "val_wta_cos_err" in lines[0]
    assert len(lines) == 3 and lines[1].split(",")[0] == "1"


class NaNAfter(nn.Module):
    """tiny_gen whose loss turns NaN from the `limit`-th call on (a diverging run)."""

    def __init__(self, limit):
        super().__init__()
        self.inner, self.limit, self.calls = tiny_gen(), limit, 0

    def loss(self, batch):
        self.calls += 1
        loss, parts = self.inner.loss(batch)
        return (loss * float("nan"), parts) if self.calls > self.limit else (loss, parts)


def test_a_nan_loss_stops_training_naming_the_step_and_keeps_the_checkpoint(tmp_path):
    ck = tmp_path / "gen.pt"
    model = NaNAfter(limit=3)  # 8 examples, batch 4: two steps an epoch, so epoch 2's second step
    with pytest.raises(NonFiniteLoss, match=r"loss is nan at epoch 2, step 2 .*last good checkpoint is kept: .*gen.pt"):
        train(model, TRAIN, None, tcfg(epochs=3, ckpt_every=1), ck)
    kept = torch.load(ck, weights_only=True)
    assert kept["epoch"] == 1 and all(torch.isfinite(v).all() for v in kept["model"].values())
    with pytest.raises(NonFiniteLoss, match="no checkpoint was written before it"):
        train(NaNAfter(limit=0), TRAIN, None, tcfg(epochs=1), tmp_path / "none.pt")


def test_kill_and_resume_equals_straight_run(tmp_path):
    straight = tiny_gen()
    h_straight = train(straight, TRAIN, VAL, tcfg(), tmp_path / "a.pt")

    ck = tmp_path / "b.pt"
    crashing = CrashAfter(TRAIN, limit=2 * len(TRAIN) + 3)  # dies inside epoch 3
    with pytest.raises(Crash):
        train(tiny_gen(), crashing, VAL, tcfg(), ck)
    assert load_training_checkpoint(ck)["epoch"] == 2  # the last complete epoch survived the crash
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.pt", "b.pt"]
    resumed = tiny_gen(seed=99)  # different init: everything must come from the checkpoint
    h_resumed = train(resumed, TRAIN, VAL, tcfg(), ck)

    sa, sb = straight.state_dict(), resumed.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    keys = [k for k in h_straight[0] if k != "time_s"]
    assert [[r[k] for k in keys] for r in h_straight] == [[r[k] for k in keys] for r in h_resumed]
    oa, ob = load_training_checkpoint(tmp_path / "a.pt")["optimizer"], load_training_checkpoint(ck)["optimizer"]
    assert all(torch.equal(oa["state"][i]["exp_avg_sq"], ob["state"][i]["exp_avg_sq"]) for i in oa["state"])
    assert "time_s" not in load_training_checkpoint(ck)["history"][0] and "time_s" in h_resumed[-1]
    # a second straight run writes the same bytes, whatever the file's name and the epochs' wall
    # times: DVC then re-runs nothing downstream; so does the resumed one (its strings, read back
    # from the checkpoint, are interned like the straight run's before pickling)
    train(tiny_gen(), TRAIN, VAL, tcfg(), tmp_path / "c.pt")
    assert (tmp_path / "a.pt").read_bytes() == (tmp_path / "c.pt").read_bytes() == ck.read_bytes()
    # a finished run resumes to a no-op
    again = train(tiny_gen(seed=5), TRAIN, VAL, tcfg(), ck)
    assert len(again) == 4


def test_training_reduces_loss_and_seed_matters(tmp_path):
    h = train(tiny_gen(), TRAIN, None, tcfg(epochs=6, lr=3e-3), tmp_path / "c.pt")
    assert h[-1]["train_loss"] < 0.7 * h[0]["train_loss"]
    h2 = train(tiny_gen(), TRAIN, None, tcfg(epochs=1, lr=3e-3, seed=4), tmp_path / "d.pt")
    assert h2[0]["train_loss"] != h[0]["train_loss"]


def test_other_models_and_dataloader_input(tmp_path):
    torch.manual_seed(0)
    fb = FlowBot3D(FlowBot3DConfig(points=P, encoder="tiny", feat_dim=16))
    h = train(fb, DataLoader(TRAIN, batch_size=4), VAL, tcfg(epochs=2, val_every=1), tmp_path / "fb.pt")
    assert {"train_l2", "train_cos", "val_wta_cos_err"} <= set(h[-1])
    assert FlowBot3D.from_checkpoint(tmp_path / "fb.pt").cfg.feat_dim == 16

    cc = CondGeneratorConfig(points=P, encoder="tiny", feat_dim=16, hidden=16, depth=1, heads=2, learn_sigma=False,
                             sample_steps=2, hist_encoder="tiny", hist_dim=8, hist_layers=1, hist_heads=2, hist_ff=16,
                             history_len=2, p_drop_history=0.5)
    torch.manual_seed(0)
    hist_ds = ToyFlowDataset(6, P, 0, max_history=3)  # ragged histories: padded by dataset.collate_fn
    h = train(CondFlowGenerator(cc), hist_ds, ToyFlowDataset(2, P, 1, max_history=2), tcfg(epochs=1, val_every=1),
              tmp_path / "cond.pt")
    assert "val_wta_cos_err" in h[0]
    m = CondFlowGenerator.from_checkpoint(tmp_path / "cond.pt")
    assert m.cfg.history_len == 2 and m.cfg.p_drop_history == 0.5


def test_threads_setting_is_restored(tmp_path):
    n = torch.get_num_threads()
    train(tiny_gen(), ToyFlowDataset(2, P, 0), None, tcfg(epochs=1, threads=1 if n != 1 else 2), tmp_path / "t.pt")
    assert torch.get_num_threads() == n


def test_val_examples_subset(tmp_path):
    val = ToyFlowDataset(6, P, 1)
    h_all = train(tiny_gen(), TRAIN, val, tcfg(epochs=1, val_every=1, val_examples=0), tmp_path / "a.pt")
    h_two = train(tiny_gen(), TRAIN, val, tcfg(epochs=1, val_every=1, val_examples=2), tmp_path / "b.pt")
    h_two_b = train(tiny_gen(), TRAIN, val, tcfg(epochs=1, val_every=1, val_examples=2), tmp_path / "c.pt")
    assert h_all[0]["train_loss"] == h_two[0]["train_loss"]  # validation never touches the training stream
    assert h_all[0]["val_loss"] != h_two[0]["val_loss"] and h_two[0]["val_loss"] == h_two_b[0]["val_loss"]


def test_train_config_validation():
    with pytest.raises(ValueError):
        TrainConfig(epochs=0)
    with pytest.raises(ValueError):
        TrainConfig(grad_clip=0.0)
    from have.config import parse, to_dict

    assert parse(TrainConfig, to_dict(TrainConfig())) == TrainConfig()


@pytest.mark.slow
def test_torchrun_ddp_two_processes(tmp_path):
    ck = tmp_path / "ddp.pt"
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(REPO))
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           "-m", "have.train.toy", "--out", str(ck), "--epochs", "2", "--examples", "8", "--points", "48", "--batch", "4"]
    r = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    d = torch.load(ck, weights_only=True)
    assert d["world_size"] == 2 and d["epoch"] == 2 and d["model_class"] == "FlowGenerator"
    assert [h["epoch"] for h in d["history"]] == [1, 2] and "val_wta_cos_err" in d["history"][-1]
    # both ranks ended with identical parameters (gradients were all-reduced) and loss records
    s0, s1 = (Path(f"{ck}.rank{r}.sum").read_text() for r in (0, 1))
    assert s0 == s1
    m = FlowGenerator.from_checkpoint(ck)
    assert m.sample(torch.rand(1, 48, 3), 2).shape == (1, 2, 48, 3)
    # the single-process entry writes the same kind of checkpoint
    ck1 = tmp_path / "single.pt"
    r = subprocess.run([sys.executable, "-m", "have.train.toy", "--out", str(ck1), "--epochs", "1", "--points", "48"],
                       cwd=REPO, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    d1 = torch.load(ck1, weights_only=True)
    assert d1.keys() == d.keys() and d1["model"].keys() == d["model"].keys() and d1["world_size"] == 1
