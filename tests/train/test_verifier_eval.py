"""Verifier metrics, early stopping, the summary table, and the training stage's helpers."""

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from have.reporting.verifier_report import variant_table_latex
from have.train.verifier_eval import (aggregate, decision_stats, group_metrics, history_bucket,
                                      history_has_failure)
from have.train.verifier_train import (PreparedVerifierData, VerifierParams, VerifierTrainConfig, early_stop_state,
                                       split_indices)

# ---------------------------------------------------------------------------------------------
# metrics on hand-made sets


def test_pairwise_counts_only_pairs_with_different_targets():
    # targets: 1, 0, 0, -1 -> pairs with different targets: (0,1) (0,2) (0,3) (1,3) (2,3) = 5
    t = [1.0, 0.0, 0.0, -1.0]
    s = [0.9, 0.5, -0.8, -0.5]  # (0,1) ok (0,2) ok (0,3) ok (1,3) ok (2,3) wrong
    st = decision_stats(s, t)
    assert st["pairs"] == 5
    assert st["pairs_correct"] == 4
    assert aggregate([st])["pairwise"] == pytest.approx(0.8)


def test_pairwise_score_tie_counts_half_and_perfect_ranking_is_one():
    st = decision_stats([0.2, 0.2], [1.0, -1.0])
    assert st["pairs"] == 1 and st["pairs_correct"] == 0.5
    perfect = decision_stats([3.0, 2.0, 1.0], [0.5, 0.0, -1.0])
    assert aggregate([perfect])["pairwise"] == 1.0
    reversed_ = decision_stats([1.0, 2.0, 3.0], [0.5, 0.0, -1.0])
    assert aggregate([reversed_])["pairwise"] == 0.0


def test_top1_hits_any_best_labelled_proposal_and_skips_degenerate_sets():
    # two proposals share the best target 1.0: picking either is a hit
    assert decision_stats([0.1, 0.9, 0.3], [1.0, 1.0 - 1e-8, -1.0])["top1"] == 1.0
    assert decision_stats([0.1, 0.2, 0.9], [1.0, 1.0, -1.0])["top1"] == 0.0
    # all targets equal: not informative (NaN), but counted by top1_all
    deg = decision_stats([0.1, 0.9], [-1.0, -1.0])
    assert math.isnan(deg["top1"]) and deg["top1_all"] == 1.0
    agg = aggregate([deg, decision_stats([0.1, 0.2, 0.9], [1.0, 1.0, -1.0])])
    assert agg["top1"] == 0.0 and agg["informative"] == 1 and agg["top1_all"] == 0.5 and agg["decisions"] == 2


def test_near_best_top1_accepts_an_almost_best_pick_that_strict_top1_rejects():
    # the argmax has target 0.98 against a best of 1.0: a strict miss, a near-best hit
    st = decision_stats([0.9, 0.1, 0.0], [0.98, 1.0, -1.0])
    assert st["top1"] == 0.0 and st["top1_near"] == 1.0
    far = decision_stats([0.9, 0.1, 0.0], [0.5, 1.0, -1.0])
    assert far["top1"] == 0.0 and far["top1_near"] == 0.0
    assert math.isnan(decision_stats([0.1, 0.9], [-1.0, -1.0])["top1_near"])
    assert aggregate([st, far])["top1_near"] == 0.5
    # best 1.0 once, near-best {1.0, 0.98}: a random pick among the near-best is strictly right half the time
    assert st["top1_near_random"] == 0.5 and far["top1_near_random"] == 1.0


def test_mse_is_pooled_over_proposals():
    a = decision_stats([0.0, 0.0], [1.0, -1.0])  # sq err 2 over 2
    b = decision_stats([1.0], [0.0])  # single proposal: no pairs, sq err 1
    agg = aggregate([a, b])
    assert agg["mse"] == pytest.approx(3.0 / 3.0)
    assert agg["pairs"] == 1


def test_buckets_and_failure_groups():
    assert [history_bucket(n) for n in (0, 1, 5, 6, 30)] == ["hist_0", "hist_1_5", "hist_1_5", "hist_gt5", "hist_gt5"]
    targets = np.array([[-1.0, 0.5, 0.0], [0.2, 1.0, -1.0], [-0.9, 0.0, 0.0]])
    mask = np.array([[True, True, False], [True, True, False], [True, True, True]])
    # row 1's -1 lies in padding; row 2 has -0.9 (progress, not a failure)
    assert history_has_failure(targets, mask).tolist() == [True, False, False]
    good, bad = decision_stats([1.0, 0.0], [1.0, -1.0]), decision_stats([0.0, 1.0], [1.0, -1.0])
    g = group_metrics([(good, 0, False), (bad, 3, True), (good, 7, True)])
    assert g["all"]["pairwise"] == pytest.approx(2 / 3)
    assert g["hist_0"]["pairwise"] == 1.0 and g["hist_1_5"]["pairwise"] == 0.0 and g["hist_gt5"]["decisions"] == 1
    assert g["failure"]["pairwise"] == 0.5 and g["no_failure"]["pairwise"] == 1.0
    empty = group_metrics([(good, 2, False)])["hist_0"]
    assert empty["decisions"] == 0 and math.isnan(empty["pairwise"])


# ---------------------------------------------------------------------------------------------
# early stopping and config


def test_early_stop_on_a_fake_loss_sequence():
    losses = [1.0, 0.8, 0.85, 0.7, 0.71, 0.72, 0.9]
    assert early_stop_state(losses[:4], patience=3) == (4, False)
    assert early_stop_state(losses[:6], patience=3) == (4, False)  # two epochs without improvement
    assert early_stop_state(losses, patience=3) == (4, True)  # the third one stops
    assert early_stop_state(losses, patience=0) == (4, False)  # patience 0: never stops early
    # min_delta: 0.85 -> 0.84 is no improvement
    assert early_stop_state([0.85, 0.84, 0.845], patience=2, min_delta=0.05) == (1, True)
    assert early_stop_state([float("nan"), 0.5], patience=1) == (2, False)


def test_train_config_and_params_validation():
    with pytest.raises(ValueError):
        VerifierTrainConfig(proposals=1)
    with pytest.raises(ValueError):
        VerifierTrainConfig(val_fraction=1.0)
    from have.config import TaskOverrides
    from have.models.verifier import VerifierConfig

    with pytest.raises(ValueError, match="variants"):
        VerifierParams(samples=10, model=VerifierConfig(), train=VerifierTrainConfig(),
                       train_overrides=TaskOverrides({}, {}, {}, {}), variants=["have", "nope"], task_variants={})
    with pytest.raises(ValueError, match="task_variants.uneven"):
        VerifierParams(samples=10, model=VerifierConfig(), train=VerifierTrainConfig(),
                       train_overrides=TaskOverrides({}, {}, {}, {}), variants=["have"],
                       task_variants={"uneven": ["nope"]})
    vp = VerifierParams(samples=10, model=VerifierConfig(), train=VerifierTrainConfig(),
                        train_overrides=TaskOverrides({}, {}, {}, {}), variants=["have", "big"],
                        task_variants={"doors": [], "uneven": ["have"]})
    assert vp.variants_for("doors") == ["have", "big"] and vp.variants_for("uneven") == ["have"]


def test_split_indices_disjoint_and_deterministic():
    tr, va = split_indices(50, 0.2, seed=3)
    assert len(va) == 10 and not set(tr) & set(va) and sorted(tr + va) == list(range(50))
    assert split_indices(50, 0.2, seed=3) == (tr, va)
    assert split_indices(50, 0.2, seed=4) != (tr, va)


def test_train_verifier_stage_declares_what_it_reads():
    import yaml

    root = Path(__file__).resolve().parents[2]
    from have.config import TASKS

    stages = yaml.safe_load((root / "dvc.yaml").read_text())["stages"]
    stage = stages["train_verifier"]
    assert stage["foreach"] == "${tasks}"
    # not verifier.samples, and only the stage's own task's overrides; the variant list it trains
    assert sorted(stage["do"]["params"]) == ["verifier.model", "verifier.task_variants.${key}", "verifier.train",
                                             "verifier.train_overrides.${key}", "verifier.variants"]
    assert "have/train/verifier_stage.py" in stage["do"]["deps"] and "have/executor.py" in stage["do"]["deps"]
    summary_deps = stages["verifier_summary"]["deps"]
    for task in TASKS:  # the variant table compares the ablations; the pick-up task trains HAVE only
        assert (f"metrics/train_verifier_{task}.json" in summary_deps) == (task != "uneven")


def test_variants_run_most_expensive_first():
    from have.train.verifier_stage import by_cost

    assert by_cost(["have", "big", "small", "pcd_as_result"]) == ["big", "pcd_as_result", "have", "small"]


# ---------------------------------------------------------------------------------------------
# the summary table


def _fake_results():
    res = {}
    for task, shift in (("fullset", 0.0), ("doors", 0.1)):
        for v, val in (("have", 0.8), ("no_history_loss", 0.6), ("big", 0.85)):
            res.setdefault(task, {})[v] = {"test": {"failure": {"top1": val + shift, "pairwise": val - shift}}}
    return res


def test_summary_table_bold_best_and_deltas():
    tex = variant_table_latex(_fake_results(), ["fullset", "doors"], ["have", "no_history_loss", "big"])
    rows = {line.split(" & ")[0]: line for line in tex.splitlines() if " & " in line and "\\\\" in line}
    # the paper's names (Sec. 6.1, App. E), the strictly best value of a column in bold
    assert r"\textbf{0.850}" in rows["Bigger"] and r"\textbf" not in rows["w/o History Score Loss"]
    assert "(-0.200)" in rows["w/o History Score Loss"] and "(+0.050)" in rows["Bigger"]
    assert "HAVE (Ours)" in rows and r"\toprule" in tex and r"\bottomrule" in tex
    tie = _fake_results()
    for task in tie:
        tie[task]["no_history_loss"]["test"]["failure"]["top1"] = tie[task]["big"]["test"]["failure"]["top1"]
    tied = variant_table_latex(tie, ["fullset", "doors"], ["have", "no_history_loss", "big"])
    bold_cells = [c for line in tied.splitlines() if "\\\\" in line for c in line.split(" & ")[1:] if "textbf" in c]
    assert len(bold_cells) == 2  # the two tied top-1 columns bold nothing; the pairwise ones keep their best


@pytest.mark.skipif(shutil.which("pdflatex") is None, reason="pdflatex not installed")
def test_summary_table_compiles(tmp_path):
    from have.reporting.report import LATEX_PREAMBLE, compile_latex

    table = tmp_path / "variants.tex"
    table.write_text(variant_table_latex(_fake_results(), ["fullset", "doors"], ["have", "no_history_loss", "big"]))
    doc = tmp_path / "doc.tex"
    doc.write_text(LATEX_PREAMBLE + "\\input{variants}\n\\end{document}\n")
    assert compile_latex(doc, tmp_path / "latex").stat().st_size > 0


# ---------------------------------------------------------------------------------------------
# the prepared data on a tiny store


def _tiny_store(root: Path):
    """Two verifier trajectories (L = 3 and 6) in the shard layout of have.data.schema."""
    from have.data.schema import SCHEMA_VERSION
    from have.data.shards import ShardData, ShardStore

    store = ShardStore(root)
    rng = np.random.default_rng(0)
    arrays, attrs = {}, {"": {"kind": "verifier", "schema_version": SCHEMA_VERSION, "split": "train",
                              "object_id": "obj", "category": "door", "num_samples": 2}}
    for t, L in enumerate((3, 6)):
        g, M = f"data/traj_{t:04d}", 6
        arrays[f"{g}/obs/points"] = rng.normal(size=(L + 1, 32, 3)).astype(np.float32)
        arrays[f"{g}/hist/flow"] = rng.normal(size=(L, 32, 3)).astype(np.float32)
        arrays[f"{g}/hist/action_point"] = rng.normal(size=(L, 3)).astype(np.float32)
        arrays[f"{g}/hist/action_dir"] = rng.normal(size=(L, 3)).astype(np.float32)
        arrays[f"{g}/hist/target"] = np.linspace(-1, 1, L).astype(np.float32)
        arrays[f"{g}/prop/action_point"] = rng.normal(size=(M, 3)).astype(np.float32)
        arrays[f"{g}/prop/action_dir"] = rng.normal(size=(M, 3)).astype(np.float32)
        arrays[f"{g}/prop/target"] = np.linspace(-1, 1, M).astype(np.float32)
        # which history step each proposal re-proposes (-1: none); proposal 1 is the GT action
        arrays[f"{g}/prop/history_index"] = np.array([-1, -1, 0, 1, 2, -1] if L == 3 else [0, -1, 1, 2, 3, 4], np.int16)
        attrs[g] = {"gt_proposal": 1}
    store.write("train.obj.j.c000", ShardData(arrays=arrays, attrs=attrs))
    return store


def test_prepared_data_subsamples_and_truncates(tmp_path):
    _tiny_store(tmp_path)
    ds = PreparedVerifierData(tmp_path, "train", points=8, max_history=4, proposals=3, seed=0)
    assert len(ds) == 2
    a, b = ds.items
    assert a["points"].shape == (8, 3) and a["hist_points_before"].shape == (3, 8, 3)
    assert b["hist_points_before"].shape == (4, 8, 3) and b["hist_len_full"] == 6
    # the cloud after step i is the cloud before step i + 1 (same subsample of o_i)
    assert torch.equal(b["hist_points_after"][0], b["hist_points_before"][1])
    assert torch.equal(b["hist_points_after"][-1], b["points"])
    torch.manual_seed(0)
    it = ds[0]
    for _ in range(5):  # the GT proposal (index 1, target -0.6) is always kept
        it = ds[0]
        assert it["prop_target"].shape == (3,) and np.isclose(it["prop_target"].numpy(), -0.6).any()
    assert ds.view([0], proposals=0)[0]["prop_target"].shape == (6,)


def test_prepared_data_drops_reproposals_of_cut_steps(tmp_path):
    _tiny_store(tmp_path)
    # max_history 4 cuts steps 0 and 1 of the 6-step history: their re-proposals (proposals 0 and 2)
    # go, the GT action (proposal 1, target -0.6) moves to index 0
    b = PreparedVerifierData(tmp_path, "train", points=8, max_history=4, seed=0).items[1]
    assert b["prop_target"].numpy() == pytest.approx(np.linspace(-1, 1, 6)[[1, 3, 4, 5]])
    assert b["gt_proposal"] == 0
    whole = PreparedVerifierData(tmp_path, "train", points=8, max_history=0, seed=0).items[1]
    assert whole["prop_target"].shape == (6,) and whole["gt_proposal"] == 1


def _tiny_verifier_setup(tmp_path):
    from have.models.verifier import VerifierConfig, build_verifier
    from have.train.verifier_train import VerifierTrainModule

    _tiny_store(tmp_path / "data")
    ds = PreparedVerifierData(tmp_path / "data", "train", points=16, max_history=3, proposals=3, seed=0)
    cfg = VerifierConfig(d_model=8, heads=2, layers=1, ffn=8, pn_ratios=(0.5,), pn_radii=(1.0,), pn_k=(4,),
                         pn_sa_mlps=((8,),), pn_global_mlp=(8,))
    torch.manual_seed(0)
    return VerifierTrainModule(build_verifier(cfg), {"test": 1}), ds.view([0]), ds.view([1], proposals=0)


def test_early_stopping_run_resumes_to_the_same_result(tmp_path):
    from have.models.verifier import load_verifier
    from have.train.loop import load_training_checkpoint
    from have.train.verifier_train import train_with_early_stopping

    tc = VerifierTrainConfig(epochs=4, patience=0, batch_size=1, lr=1e-2, threads=1, device="cpu")
    m, tr, va = _tiny_verifier_setup(tmp_path)
    h_full, info = train_with_early_stopping(m, tr, va, tc, tmp_path / "a.pt", tmp_path / "a_best.pt")
    assert len(h_full) == 4 and info["epochs_run"] == 4 and not info["stopped_early"]
    losses = [r["val_loss"] for r in h_full]
    assert info["best_epoch"] == int(np.argmin(losses)) + 1
    best = torch.load(tmp_path / "a_best.pt", weights_only=True)
    assert best["extra"]["epoch"] == info["best_epoch"]
    load_verifier(tmp_path / "a_best.pt")  # loads as a verifier
    # the same run killed after 2 epochs, then resumed
    m2, tr2, va2 = _tiny_verifier_setup(tmp_path / "b")
    train_with_early_stopping(m2, tr2, va2, VerifierTrainConfig(**{**tc.__dict__, "epochs": 2}),
                              tmp_path / "b.pt", tmp_path / "b_best.pt")
    m3, tr3, va3 = _tiny_verifier_setup(tmp_path / "c")
    h_res, info_res = train_with_early_stopping(m3, tr3, va3, tc, tmp_path / "b.pt", tmp_path / "b_best.pt")
    assert info_res["resumed_from"] == 2 and [r["val_loss"] for r in h_res] == pytest.approx(losses)
    a, b = load_training_checkpoint(tmp_path / "a.pt")["model"], load_training_checkpoint(tmp_path / "b.pt")["model"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    # other settings: the checkpoint is not resumed but started over
    m4, tr4, va4 = _tiny_verifier_setup(tmp_path / "d")
    _, info4 = train_with_early_stopping(m4, tr4, va4, VerifierTrainConfig(**{**tc.__dict__, "lr": 5e-3}),
                                         tmp_path / "b.pt", tmp_path / "b_best.pt")
    assert info4["resumed_from"] == 0 and info4["epochs_run"] == 4


def test_variant_summary_and_its_inputs(tmp_path):
    import json

    from have.reporting.verifier_report import load_variant_metrics, variant_summary

    def m(top1, pw):
        return {"test": {"failure": {"top1": top1, "top1_near": top1 + 0.1, "pairwise": pw, "top1_near_random": 0.3}}}

    (tmp_path / "train_verifier_doors.json").write_text(json.dumps({"variants": {"have": m(0.85, 0.9), "small": m(0.5, 0.7)}}))
    res = load_variant_metrics(tmp_path, ["doors"], ["have", "small"])
    s = variant_summary(res, ["doors"], ["have", "small"])
    assert s["doors.small.loss_vs_have_top1"] == pytest.approx(0.35)
    assert s["doors.have.failure_top1_near"] == pytest.approx(0.95) and s["doors.failure_top1_near_random"] == 0.3
    assert s["doors_have_meets_target"] is True
    with pytest.raises(KeyError, match="no big"):
        load_variant_metrics(tmp_path, ["doors"], ["have", "big"])
    with pytest.raises(FileNotFoundError, match="train_verifier@fullset"):
        load_variant_metrics(tmp_path, ["fullset"], ["have"])
