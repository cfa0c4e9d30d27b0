"""Evaluation of the generator-type models (have.train.generator_eval): WTA vs K, one-step success
in simulation, door mode classification and coverage, and the data helpers of the stages."""

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from have.data.datasets import CondGeneratorDataset
from have.sim.articulated import EnvConfig
from have.sim.doors import DoorGeometry, build_door_variants
from have.train.generator_eval import (RepeatDataset, classify_door_mode, door_mode_coverage, one_step_success,
                                       wta_curve, wta_curve_from_errors)


# -- WTA vs K ------------------------------------------------------------------------------------

def test_wta_curve_from_errors_is_the_prefix_minimum_and_non_increasing():
    g = torch.Generator().manual_seed(0)
    errors = torch.rand(50, 8, generator=g) * 2
    errors[3] = float("nan")  # a cloud without moving points is skipped
    curve = wta_curve_from_errors(errors, [1, 2, 4, 8])
    keep = torch.ones(50, dtype=torch.bool)
    keep[3] = False
    for k, v in curve.items():
        assert v == pytest.approx(float(errors[keep, :k].amin(1).mean()), rel=1e-6)
    vals = [curve[k] for k in (1, 2, 4, 8)]
    assert all(a >= b for a, b in zip(vals, vals[1:])) and vals[0] > vals[-1]
    with pytest.raises(ValueError):
        wta_curve_from_errors(errors, [16])


class _ModeModel(torch.nn.Module):
    """Fake generator: sample j of every cloud is -x everywhere, except sample 3, which is +x."""

    def __init__(self, points):
        super().__init__()
        self.cfg = SimpleNamespace(points=points)

    def sample(self, points, n=1, generator=None, **_):
        B, P, _ = points.shape
        out = torch.zeros(B, n, P, 3)
        out[..., 0] = -1.0
        if n > 3:
            out[:, 3, :, 0] = 1.0
        return out


def test_wta_curve_finds_the_one_good_sample_only_when_k_reaches_it():
    P = 16
    items = []
    for i in range(5):
        flow = torch.zeros(P, 3)
        flow[: P // 2, 0] = 1.0  # half the points move along +x
        items.append({"points": torch.rand(P, 3), "flow": flow, "part_mask": flow.norm(dim=-1) > 0})
    res = wta_curve(_ModeModel(P), items, [1, 2, 4, 8], examples=0, batch_size=2)
    assert res["examples"] == 5
    c = res["wta_cos_err"]
    assert c[1] == pytest.approx(2.0) and c[2] == pytest.approx(2.0)  # opposite direction: 1 - cos = 2
    assert c[4] == pytest.approx(0.0, abs=1e-6) and c[8] == pytest.approx(0.0, abs=1e-6)
    assert res["per_sample_cos_err"] == pytest.approx((7 * 2.0 + 0.0) / 8)


# -- door modes ----------------------------------------------------------------------------------

def test_classify_door_mode_of_hand_made_actions():
    panel = np.stack(np.meshgrid(np.zeros(1), np.linspace(-0.4, 0.4, 9), np.linspace(0, 2, 5)), -1).reshape(-1, 3)
    # contact on the left (+y) half: the hinge is on the right
    assert classify_door_mode(np.array([-0.02, 0.35, 1.0]), np.array([-1.0, 0.0, 0.0]), panel) == "pull-right"
    assert classify_door_mode(np.array([-0.02, 0.35, 1.0]), np.array([0.9, 0.1, 0.0]), panel) == "push-right"
    assert classify_door_mode(np.array([-0.02, -0.3, 1.0]), np.array([-0.5, 0.5, 0.0]), panel) == "pull-left"
    assert classify_door_mode(np.array([-0.02, -0.3, 1.0]), np.array([1.0, 0.0, 0.0]), panel) == "push-left"
    shifted = panel + np.array([0.0, 1.0, 0.0])  # the centre line follows the panel
    assert classify_door_mode(np.array([0.0, 0.9, 1.0]), np.array([1.0, 0, 0]), shifted) == "push-left"


@pytest.fixture(scope="module")
def doors(tmp_path_factory):
    g = DoorGeometry(width=0.8, height=2.0, thickness=0.04, frame_width=0.08, frame_depth=0.08, mass=15.0,
                     travel=1.6, handle="none", handle_side="", detail_seed=1)
    return build_door_variants(g, "tdoor", tmp_path_factory.mktemp("doors"))


class _ConstModel(torch.nn.Module):
    """Fake generator whose every flow is +x at every point: top-1 is point 0, a push."""

    def __init__(self, points):
        super().__init__()
        self.cfg = SimpleNamespace(points=points)

    def sample(self, points, n=1, generator=None, **_):
        out = torch.zeros(points.shape[0], n, points.shape[1], 3)
        out[..., 0] = 1.0
        return out


def test_door_mode_coverage_classifies_gt_actions_and_flags_a_single_mode(doors):
    assert len(doors) == 4
    res = door_mode_coverage(_ConstModel(64), doors, EnvConfig(points=256), samples=6, seed=0)
    assert res["classifier_gt_accuracy"] == 1.0  # the GT action of each variant classifies as its mode
    fr = res["geometries"]["tdoor"]["fractions"]
    assert sum(fr.values()) == pytest.approx(1.0)
    assert max(fr.values()) == 1.0 and list(fr.values()).count(0.0) == 3
    assert sum(v for m, v in fr.items() if m.startswith("push")) == 1.0
    assert res["all_covered"] is False and res["min_fraction"] == 0.0


# -- one-step success ----------------------------------------------------------------------------

def _gt_policy(sign):
    def act(env, obs, seed):
        pts, dirs = env.gt_candidates(obs)
        return pts, sign * dirs

    return act


def test_one_step_success_of_gt_and_reversed_actions(cabinet):
    cfg = EnvConfig(points=256)
    good = one_step_success(_gt_policy(1.0), [cabinet], cfg, trials=1)
    assert good["trials"] == 2  # door + drawer
    assert good["success_rate"] == 1.0 and good["per_category"] == {cabinet.category: 1.0}
    assert all(e["opened_fraction"] > cfg.steps_to_open_threshold for e in good["episodes"])
    bad = one_step_success(_gt_policy(-1.0), [cabinet], cfg, trials=1)  # pushes the closed parts shut
    assert bad["success_rate"] == 0.0 and bad["mean_progress"] <= 1e-6


# -- data helpers --------------------------------------------------------------------------------

def test_prefix_lengths_and_repeat_dataset():
    assert CondGeneratorDataset.prefix_lengths(10, 3) == [0, 5, 10]
    assert CondGeneratorDataset.prefix_lengths(9, 4) == [0, 3, 6, 9]
    assert CondGeneratorDataset.prefix_lengths(7, 1) == [7]
    assert CondGeneratorDataset.prefix_lengths(2, 3) == [0, 1, 2]
    assert CondGeneratorDataset.prefix_lengths(5, 0) == list(range(6))
    base = list(range(7))
    assert RepeatDataset.at_least(base, 5) is base
    rep = RepeatDataset.at_least(base, 20)
    assert len(rep) == 21 and [rep[i] for i in (0, 7, 20)] == [0, 0, 6]


def test_stage_checkpoint_record_resumes_only_the_same_settings(tmp_path):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "stages" / "train_generator.py"
    spec = importlib.util.spec_from_file_location("train_generator_stage", path)
    stage = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(stage)
    ckpt = tmp_path / "checkpoint.pt"
    fp = {"model": {"hidden": 64}, "train": {"lr": 1e-4}, "train_shards_sha256": "abc"}
    assert stage.prepare_checkpoint(ckpt, fp) == "fresh" and ckpt.with_suffix(".json").exists()
    ckpt.write_bytes(b"weights")
    assert stage.prepare_checkpoint(ckpt, dict(fp)) == "resume" and ckpt.exists()
    assert stage.prepare_checkpoint(ckpt, {**fp, "train_shards_sha256": "new data"}) == "fresh"
    assert not ckpt.exists()  # trained on other data: deleted, the next run starts over
