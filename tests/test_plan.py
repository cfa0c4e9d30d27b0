"""`have plan`: the paper-scale file parses, the scaling arithmetic, the worker count, bad input."""

from pathlib import Path

import pytest

from have.cli import main
from have.config import ConfigError, Params, parse, read_yaml
from have.plan import GENERATOR_KINDS, StageCost, merge_overrides, plan, render, step_seconds, workers_for

ROOT = Path(__file__).resolve().parents[1]
BASE = read_yaml(ROOT / "params.yaml")


def params(over: dict | None = None) -> Params:
    return parse(Params, merge_overrides(BASE, over or {}))


def fake_step(kind: str, p: Params, task: str) -> float:
    """A step time that follows the batch size (real ones are measured; here the arithmetic is tested)."""
    if kind == "verifier":
        return 0.01 * p.verifier.train_for(task).batch_size
    return 0.01 * getattr(p, kind).train.batch_size


def test_the_paper_scale_file_parses_and_sets_the_paper_values():
    paper = params(read_yaml(ROOT / "docs/paper_scale.yaml"))
    assert paper.env.points == 1200 and paper.generator.train.epochs == 400 and paper.evaluate.trials_for("doors") == 5
    assert paper.verifier.samples_for("fullset") == 30
    # the CPU defaults' doors extras are replaced, so the doors data is the paper's too
    assert paper.dataset.verifier_for("doors").trajectories_per_joint == 200
    assert paper.verifier.train_for("doors").epochs == 50


def test_merge_overrides_merges_mappings_and_an_empty_one_replaces():
    base = {"a": {"x": 1, "y": {"z": 2}}, "b": {"k": 1}}
    assert merge_overrides(base, {"a": {"y": {"z": 3}}, "b": {}}) == {"a": {"x": 1, "y": {"z": 3}}, "b": {}}
    assert base == {"a": {"x": 1, "y": {"z": 2}}, "b": {"k": 1}}  # not modified


def test_the_run_planned_again_costs_what_it_cost():
    """With the run's own params every factor is 1: each stage costs its measured time (x2 CPUs where
    the run spread it over two workers)."""
    run = params()
    costs = plan(run, run, ROOT / "metrics", ("fullset", "doors"), fake_step, progress=lambda m: None)
    names = {c.stage for c in costs}
    assert {"theory", "dataset_verifier@doors", "train_verifier@doors", "evaluate@fullset",
            *(f"train_{k}@fullset" for k in GENERATOR_KINDS)} <= names
    for c in costs:
        assert c.cpu_s == pytest.approx(c.measured_s * (2 if c.parallel else 1), rel=1e-6), c


def test_more_trajectories_trials_and_batch_scale_their_stages():
    run = params()
    new = params({"dataset": {"verifier_overrides": {"doors": {"trajectories_per_joint": 60}}},
                  "evaluate": {"trials": {"fullset": 1, "heldout": 1, "doors": 6, "uneven": 1}},
                  "verifier": {"train_overrides": {"doors": {"batch_size": 32}}}})
    before = {c.stage: c for c in plan(run, run, ROOT / "metrics", ("doors",), fake_step, progress=lambda m: None)}
    after = {c.stage: c for c in plan(run, new, ROOT / "metrics", ("doors",), fake_step, progress=lambda m: None)}
    assert after["dataset_verifier@doors"].cpu_s == pytest.approx(2 * before["dataset_verifier@doors"].cpu_s)
    assert after["evaluate@doors"].cpu_s == pytest.approx(2 * before["evaluate@doors"].cpu_s)
    # the same steps at twice the batch: twice the step time
    assert after["train_verifier@doors"].cpu_s == pytest.approx(2 * before["train_verifier@doors"].cpu_s)
    assert after["train_generator@doors"].cpu_s == pytest.approx(before["train_generator@doors"].cpu_s)


def test_workers_for_a_goal():
    costs = [StageCost("data", 0, 10 * 3600, True, False, ""), StageCost("one", 0, 2 * 3600, False, False, ""),
             StageCost("train", 0, 30 * 3600, True, True, "", jobs=3)]
    # trainings: 30 CPU-h / speed-up 10 = 3 GPU-h in 3 jobs of 1 h; 2 h in one process; 10 CPU-h to spread
    assert workers_for(costs, 12, 10, gpus=3) == 2  # 1 h + 2 h, then 10 CPU-h in the 9 h left
    assert workers_for(costs, 15, 10, gpus=1) == 1  # 3 h + 2 h, 10 h left
    assert workers_for(costs, 4, 10, gpus=1) is None  # 5 h before any spreading
    assert "worker" in render(costs, 10, 24, "test machine")


def test_step_seconds_measures_a_real_step():
    p = params({"verifier": {"train": {"points": 32, "batch_size": 4}}})
    assert step_seconds("verifier", p, "fullset", reps=1) > 0
    assert step_seconds("flowbot3d", p, "fullset", reps=1) > 0


def test_a_misspelt_override_fails_naming_it(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("verifier: {trian: {epochs: 3}}\n")
    assert main(["plan", "--params", str(ROOT / "params.yaml"), "--overrides", str(bad)]) != 0
    assert "trian" in capsys.readouterr().err
    with pytest.raises(ConfigError):
        params({"verifier": {"trian": {}}})


def test_the_robosuite_stages_scale_with_demos_and_episodes():
    from have.hier.config import HIER_TASKS

    run = params()
    e, d = run.hier.eval, run.hier.eval.dp3_episodes
    new = params({"hier": {"demos": {"episodes": 2 * run.hier.demos.episodes, "max_attempts": 4 * run.hier.demos.episodes},
                           "eval": {"episodes": 2 * e.episodes}}})
    before = {c.stage: c for c in plan(run, run, ROOT / "metrics", (), fake_step, progress=lambda m: None)}
    after = {c.stage: c for c in plan(run, new, ROOT / "metrics", (), fake_step, progress=lambda m: None)}
    seeds = len(run.hier.train.seeds)
    rows = lambda n: 2 * seeds * n + n + 2 * seeds * d  # noqa: E731  goal-reaching rows, the demo sub-goals, DP3 rows
    for t in HIER_TASKS:
        assert after[f"hier_demos@{t}"].cpu_s == pytest.approx(2 * before[f"hier_demos@{t}"].cpu_s)
        assert after[f"hier_train@{t}"].cpu_s == pytest.approx(2 * before[f"hier_train@{t}"].cpu_s)
        assert after[f"hier_eval@{t}"].cpu_s == pytest.approx(rows(2 * e.episodes) / rows(e.episodes)
                                                              * before[f"hier_eval@{t}"].cpu_s)
