"""The analyses (have.eval.analysis*): valid-rate counting, the tiny door end to end, the sweep
specs, and the analysis.json schema of a tiny run on tiny real checkpoints."""

from __future__ import annotations

import dataclasses
import itertools
import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from have.eval.analysis import (ANALYSES, CAPACITY_POLICIES, GENERATOR_POLICIES, GUIDANCE_POLICIES, AnalysisConfig,
                                run_analyses, sweep_specs, vary)
from have.eval.rollout import select_objects
from have.eval.analysis_valid import door_mode_actions, history_plan, valid_mask, valid_rate


@pytest.fixture(scope="module")
def door_variants(tmp_path_factory):
    """The 4 variants of one handle-less door geometry."""
    from have.sim.doors import DoorGeometry, build_door_variants

    g = DoorGeometry(width=0.8, height=2.0, thickness=0.04, frame_width=0.07, frame_depth=0.08, mass=20.0,
                     travel=1.6, handle="none", handle_side="", detail_seed=1)
    return build_door_variants(g, "door_g9", tmp_path_factory.mktemp("doors"))


# -- valid rate ---------------------------------------------------------------------------------


def test_valid_mask_known_answer():
    mode = np.array([0, 0, 1, 1, 2, 3])
    scores = np.array([
        [0.9, 0.1, 0.2, 0.3, 0.4, 0.5],  # top: action 0, mode 0
        [0.9, 0.1, 0.2, 0.3, 0.4, 0.5],
        [0.1, 0.1, 0.2, 0.8, 0.4, 0.5],  # top: mode 1
        [0.1, 0.1, 0.2, 0.3, 0.4, 0.95],  # top: mode 3
        [0.5, 0.5, 0.5, 0.5, 0.5, 0.5],  # tie: the first maximum (mode 0)
    ])
    failed = [[0], [1, 2], [0, 3], [0, 1, 2], [1]]
    np.testing.assert_array_equal(valid_mask(scores, mode, failed), [False, True, True, True, True])
    with pytest.raises(ValueError, match="scores must be"):
        valid_mask(scores[:, :5], mode, failed)


def test_history_plan_cycles_distinct_mode_sequences():
    rng = np.random.default_rng(0)
    plan = history_plan(4, 2, 30, rng)
    assert len(plan) == 30 and all(len(set(s)) == 2 for s in plan)
    assert set(plan[:12]) == set(itertools.permutations(range(4), 2))  # the first cycle holds each sequence once
    assert history_plan(4, 5, 3, rng) == []  # more failed steps than modes: no distinct sequence


def test_valid_rate_tiny_verifier_on_tiny_door(door_variants, tiny_models, tiny_env_cfg):
    from have.eval.model_store import ModelStore

    doors = door_mode_actions(door_variants, tiny_env_cfg, per_mode=5, seed=0)
    assert len(doors) == 1
    d = doors[0]
    assert d.modes == tuple(sorted(o.mode for o in door_variants))
    np.testing.assert_array_equal(np.bincount(d.mode), [5, 5, 5, 5])
    # push modes swing away from the viewer (+x), pull modes towards it: the GT actions say so
    for m, name in enumerate(d.modes):
        sign = 1.0 if name.startswith("push") else -1.0
        assert np.all(sign * d.dirs[d.mode == m, 0] > 0.5), name
    store = ModelStore(tiny_models, "fullset")
    verifier, pts = store.verifier("have"), store.verifier_inputs("have")["points"]
    r = valid_rate(verifier, doors, (1, 2, 3), max_histories=6, seed=0, verifier_points=pts)
    assert r["trials"] == {"1": 6, "2": 6, "3": 6}
    for k in ("1", "2", "3"):
        assert 0.0 <= r["rows"][k] <= 1.0 and r["rows"][k] * 6 == pytest.approx(round(r["rows"][k] * 6))
        assert 0.0 <= r["score_failed"][k] <= 1.0 and 0.0 <= r["score_other"][k] <= 1.0
    assert valid_rate(verifier, doors, (1, 2, 3), 6, 0, pts) == r  # deterministic given the seed


def test_distinct_sampler_keeps_only_actions_of_one_mode(door_variants, tiny_env_cfg):
    """Every "distinct" action moves its own variant's door >= DISTINCT_RATIO x as much as any other
    variant's; "flow_weighted" draws some that move two variants alike (mid-panel pulls)."""
    from have.eval.analysis_valid import DISTINCT_RATIO
    from have.executor import derive_seed
    from have.sim.articulated import ArticulatedEnv

    def worst_ratio(doors):
        view_seed = derive_seed(0, doors[0].geometry, "view", bits=32)  # mode_actions' view of the geometry
        with ArticulatedEnv(tiny_env_cfg) as env:
            flows = []
            for obj in sorted(door_variants, key=lambda o: str(o.mode)):  # the modes' order
                obs = env.reset(obj, obj.joints[0].name, seed=view_seed, viewpoint="fixed")
                flows.append(env.gt_flow(obs).astype(np.float64))
            cloud = obs.points
        d = doors[0]
        idx = np.array([np.flatnonzero(np.all(np.isclose(cloud, p, atol=1e-5), axis=1))[0] for p in d.points])
        along = np.stack([np.einsum("pi,pi->p", f[idx], d.dirs) for f in flows])  # (modes, M)
        own = along[d.mode, np.arange(len(d.mode))]
        along[d.mode, np.arange(len(d.mode))] = -np.inf
        return float(np.min(own / np.maximum(along.max(0), 1e-12)))

    distinct = door_mode_actions(door_variants, tiny_env_cfg, per_mode=5, seed=0, sampler="distinct")
    flow_weighted = door_mode_actions(door_variants, tiny_env_cfg, per_mode=5, seed=0, sampler="flow_weighted")
    np.testing.assert_array_equal(np.bincount(distinct[0].mode), [5, 5, 5, 5])
    assert worst_ratio(distinct) >= DISTINCT_RATIO - 1e-6
    assert worst_ratio(flow_weighted) < DISTINCT_RATIO
    with pytest.raises(ValueError, match="unknown sampler"):
        door_mode_actions(door_variants, tiny_env_cfg, per_mode=5, seed=0, sampler="nearest")


def test_valid_rate_counts_the_verifiers_choice(door_variants, tiny_env_cfg):
    """A scorer that always prefers mode 0 makes exactly the histories without mode 0 valid."""
    doors = door_mode_actions(door_variants, tiny_env_cfg, per_mode=3, seed=1)

    class PrefersMode0:  # a stand-in for the network, not for the counting under test
        def score(self, points, p, d, history):
            return torch.as_tensor((doors[0].mode == 0).astype(np.float32))

    r = valid_rate(PrefersMode0(), doors, (1, 2, 3), max_histories=24, seed=0)
    # with every sequence of distinct modes once: P(mode 0 not failed) = 1 - L / 4
    assert r["rows"] == {"1": pytest.approx(0.75), "2": pytest.approx(0.5), "3": pytest.approx(0.25)}


@pytest.fixture
def doors_workspace(tmp_path, door_variants):
    """(assets, params): an asset index whose doors test split is the tiny door (next to its URDFs),
    and a params file with tiny draws."""
    from have.sim.index import write_index

    assets = door_variants[0].urdf.parent
    write_index(assets / "index.json", door_variants, {"doors": {"train": [], "test": [o.id for o in door_variants]}})
    params = yaml.safe_load((Path(__file__).resolve().parents[2] / "params.yaml").read_text())
    params["env"].update(points=256, image_size=96, top_k=3)
    params["analysis"].update(valid_samples_per_mode=2, valid_histories=2, valid_sampler="gt_top")
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    return assets, tmp_path / "params.yaml"


def test_valid_rate_cli_scores_each_variant_as_the_library_does(doors_workspace, tiny_models, capsys):
    from have.cli import main
    from have.config import load_params
    from have.eval.model_store import ModelStore
    from have.models.verifier import PRESETS
    from have.sim.index import load_index

    assets, params = doors_workspace
    argv = ["valid-rate", "--task", "fullset", "--models", str(tiny_models), "--assets", str(assets),
            "--params", str(params)]
    assert main([*argv, "--json", "--variant", "have", "--variant", "small"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert list(got["variants"]) == ["have", "small"] and got["split"] == "test"
    p = load_params(params)
    doors = door_mode_actions(load_index(assets).split("doors", "test"), p.env, 2, p.analysis.seed, "gt_top")
    store = ModelStore(tiny_models, "fullset", device="cpu")
    for v in ("have", "small"):
        want = valid_rate(store.verifier(v), doors, (1, 2, 3), 2, p.analysis.seed, store.verifier_inputs(v)["points"])
        assert got["variants"][v] == {"rows": want["rows"], "trials": want["trials"]}
    assert main(argv) == 0  # no --variant: every trained one, as a table
    rows = capsys.readouterr().out.splitlines()[2:]
    assert [r.split()[0] for r in rows] == list(PRESETS)


@pytest.mark.parametrize("extra,needle", [(["--variant", "nope"], "unknown verifier variant(s) nope; valid: have"),
                                          (["--task", "doors"], "no trained verifier under")])
def test_valid_rate_cli_bad_input_is_one_line(extra, needle, doors_workspace, tiny_models, capsys):
    from have.cli import main

    assets, params = doors_workspace
    argv = ["valid-rate", "--models", str(tiny_models), "--assets", str(assets), "--params", str(params)]
    assert main([*argv, *extra]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


# -- sweeps ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("field,values", [("samples", [1, 4]), ("max_history", [1, 0]), ("flow_noise", [0.0, 0.05]),
                                          ("cfg_scale", [0.0, 1.5])])
def test_sweep_specs_vary_exactly_one_field(field, values, tiny_objects, tiny_cfg):
    items = sweep_specs(("have", "oracle_verifier"), tiny_objects, 2, tiny_cfg, field, values)
    n_joints = sum(len(o.joints) for o in tiny_objects)
    assert len(items) == 2 * len(values) * n_joints * 2
    flat = lambda c: {"samples": c.samples, "top_k": c.top_k, **dataclasses.asdict(c.params)}
    base = flat(tiny_cfg)
    for pol, v, spec in items:
        assert spec.policy == pol and spec.label == f"{field}={v}"
        got = flat(spec.cfg)
        assert got[field] == v
        assert {k: x for k, x in got.items() if k != field} == {k: x for k, x in base.items() if k != field}


def test_vary_rejects_unknown_field(tiny_cfg):
    with pytest.raises(ValueError, match="unknown policy config field 'nope'"):
        vary(tiny_cfg, "nope", 1)


def test_select_objects_per_category_and_door_mode(door_variants, tiny_objects):
    objs = [*door_variants, tiny_objects[0]]
    assert {o.id for o in select_objects(objs, 1)} == {o.id for o in objs}  # each door mode is its own group
    assert select_objects(objs, 0) == sorted(objs, key=lambda o: o.id)


def test_plan_shares_the_base_episode_between_sweeps(door_variants, tiny_cfg):
    from have.eval.analysis import Episodes, plan_episodes
    from have.sim.index import Index

    index = Index(Path("."), {o.id: o for o in door_variants},
                  {"doors": {"train": [door_variants[0].id], "test": [o.id for o in door_variants[1:]]}}, {})
    cfg = AnalysisConfig(seed=0, task="doors", analyses=["n_sweep", "k_sweep", "noise"], n_grid=[1, tiny_cfg.samples],
                         timing_n_grid=[], k_grid=[2, 0], noise_grid=[0.0, 0.1], cfg_grid=[], trials=1, bootstrap=10, steps=1,
                         sweep_objects=0, max_objects_per_category=0, overfit_tasks=[], timing_repeats=1,
                         timing_history=1, valid_samples_per_mode=1, valid_histories=1, valid_sampler="gt_top")
    plan = plan_episodes(cfg, index, tiny_cfg)
    assert set(plan) == {"n_sweep", "k_sweep", "noise"}
    specs = [s for parts in plan.values() for t, items in parts for _, _, s in items]
    assert len(specs) == 3 * (4 + 2 + 4)  # 3 test doors x (2 policies x 2 N, 2 K, 2 policies x 2 sigma)
    # HAVE at N = samples, K = 0 (all), sigma = 0 is the same episode in all three sweeps: it runs once
    assert len({Episodes.key("doors", s) for s in specs}) == len(specs) - 3 * 2


def test_plan_uses_each_tasks_own_n(door_variants, tiny_cfg):
    """Episodes on a task draw that task's N (verifier.samples per task); the sweeps vary it on the sweep task."""
    from have.eval.analysis import plan_episodes
    from have.sim.index import Index

    ids = [o.id for o in door_variants]
    index = Index(Path("."), {o.id: o for o in door_variants},
                  {"doors": {"train": ids[:2], "test": ids[2:]}, "fullset": {"train": ids[2:], "test": ids[:2]}}, {})
    cfg = AnalysisConfig(seed=0, task="doors", analyses=["k_sweep", "overfitting"], n_grid=[1], timing_n_grid=[],
                         k_grid=[2, 0], noise_grid=[0.0], cfg_grid=[], trials=1, bootstrap=10, steps=1, sweep_objects=0,
                         max_objects_per_category=0, overfit_tasks=["doors", "fullset"], timing_repeats=1,
                         timing_history=1, valid_samples_per_mode=1, valid_histories=1, valid_sampler="gt_top")
    plan = plan_episodes(cfg, index, tiny_cfg, task_samples={"doors": 7, "fullset": 3})
    n = {(name, t): {s.cfg.samples for _, _, s in items} for name, parts in plan.items() for t, items in parts}
    assert n == {("k_sweep", "doors"): {7}, ("overfitting", "doors"): {7}, ("overfitting", "fullset"): {3}}


def test_config_rejects_bad_values():
    good = dict(seed=0, task="doors", analyses=["valid_rate"], n_grid=[1], timing_n_grid=[1], k_grid=[0],
                noise_grid=[0.0], cfg_grid=[1.0], trials=1, bootstrap=10, steps=1, sweep_objects=0, max_objects_per_category=1,
                overfit_tasks=["doors"], timing_repeats=1, timing_history=1, valid_samples_per_mode=2,
                valid_histories=1, valid_sampler="flow_weighted")
    AnalysisConfig(**good)
    for bad, match in (({"analyses": ["nope"]}, "unknown nope"), ({"n_grid": [5, 5]}, "twice"),
                       ({"task": "x"}, "task must be")):
        with pytest.raises(ValueError, match=match):
            AnalysisConfig(**{**good, **bad})


# -- the whole thing, tiny ----------------------------------------------------------------------


SCHEMA = {
    "n_sweep": {"task", "n", "decision_s", "failure_rate", "failure_rate_ci"},
    "k_sweep": {"task", "k", "failure_rate", "failure_rate_ci"},
    "noise": {"task", "sigma", "failure_rate", "failure_rate_ci"},
    "valid_rate": {"task", "rows", "trials"},
    "cfg_sweep": {"task", "scale", "normalized_distance", "normalized_distance_ci", "reference"},
    "overfitting": {"train", "test", "train_ci", "test_ci"},
    "capacity": {"task", "train", "test", "train_ci", "test_ci"},
    "guidance": {"sources", "ci"},
    "generators": {"sources", "ci"},
}


@pytest.fixture(scope="module")
def task_models(tmp_path_factory, tiny_models):
    """A models root where every task's checkpoints are the tiny fullset ones."""
    root = tmp_path_factory.mktemp("task_models")
    for kind in ("generator", "cond_generator", "flowbot3d", "verifier"):
        for task in ("fullset", "heldout", "doors"):
            (root / kind).mkdir(parents=True, exist_ok=True)
            os.symlink(tiny_models / kind / "fullset", root / kind / task)
    return root


def test_run_analyses_tiny_schema_and_figures(tmp_path, door_variants, task_models, tiny_env_cfg, tiny_cfg):
    from have.eval.analysis_figures import draw
    from have.executor import ExecutorConfig
    from have.sim.index import Index

    root = task_models
    one = door_variants[0]
    objects = {o.id: o for o in door_variants}
    tasks = {"doors": {"train": [one.id], "test": [o.id for o in door_variants]},
             "fullset": {"train": [one.id], "test": [one.id]},
             "heldout": {"train": [one.id], "test": [door_variants[1].id]}}
    index = Index(tmp_path, objects, tasks, {})
    cfg = AnalysisConfig(seed=0, task="fullset", analyses=list(ANALYSES), n_grid=[1, 2], timing_n_grid=[3],
                         k_grid=[1, 0], noise_grid=[0.0, 0.05], cfg_grid=[0.0, 1.0], trials=1, bootstrap=50, steps=1,
                         sweep_objects=0, max_objects_per_category=1, overfit_tasks=["fullset", "doors"],
                         timing_repeats=1, timing_history=2, valid_samples_per_mode=2, valid_histories=2,
                         valid_sampler="gt_top")
    evals = {"heldout": {"policies": {"have": {"failure_rate": {"avg_c": 0.25, "avg_s": 0.2}}}},
             "fullset": {"policies": {"have": {"failure_rate": {"avg_c": 0.5}, "normalized_distance": {"mean": 0.7}}}}}
    out, walls = run_analyses(cfg, index=index, base_cfg=dataclasses.replace(tiny_cfg, samples=2), env_cfg=tiny_env_cfg,
                              models_root=root, evals=evals, executor=ExecutorConfig(workers=0), device="cpu",
                              log=lambda s: None)
    assert set(walls) == {"episodes_fullset", "episodes_heldout", "episodes_doors", "timing", "valid_rate"}
    for name, keys in SCHEMA.items():
        assert keys <= set(out[name]), name
    n = out["n_sweep"]
    assert set(n["failure_rate"]) == {"have", "oracle_verifier"} and len(n["failure_rate"]["have"]) == 2
    assert len(n["decision_s"]["generator"]) == 2 and n["timing"]["n"] == [1, 2, 3]
    assert all(0.0 <= v <= 1.0 for v in n["failure_rate"]["have"])
    # every swept point with its 95% interval over objects, which holds the point
    for v, (lo, hi) in zip(n["failure_rate"]["have"], n["failure_rate_ci"]["have"]):
        assert lo <= v <= hi
    assert len(out["k_sweep"]["failure_rate_ci"]) == 2 and set(out["noise"]["failure_rate_ci"]) == {"have", "have_vanilla_transformer"}
    assert len(out["k_sweep"]["failure_rate"]) == 2
    assert set(out["noise"]["failure_rate"]) == {"have", "have_vanilla_transformer"}
    assert len(out["cfg_sweep"]["normalized_distance"]) == 2
    assert out["cfg_sweep"]["reference"] == {"have": 0.7, "flowbot3d": None}  # missing policy -> None
    assert out["valid_rate"]["trials"] == {"1": 2, "2": 2, "3": 2}
    assert set(out["overfitting"]["train"]) == {"fullset", "doors"}
    assert out["overfitting"]["test"] == {"fullset": 0.5, "doors": None}
    assert set(out["capacity"]["train"]) == {"have", "have_small", "have_big"}
    # eval_heldout lacks have_small / have_big: the whole unseen-category row runs here, have too
    cap = out["capacity"]
    assert set(cap["test"]) == {"have", "have_small", "have_big"}
    assert all(v in (0.0, 1.0) for p in cap["test"].values() for v in p.values())  # one 1-step episode each
    assert cap["sources"]["test"] == {"source": "analysis", "task": "heldout", "split": "test", "steps": 1,
                                      "trials": 1, "objects": 1, "object_ids": [door_variants[1].id]}
    assert cap["sources"]["train"]["source"] == "analysis" and cap["steps"] == {"train": 1, "test": 1}
    # the sweep task's file lacks classifier_guidance / have_cond: all bars of fullset from episodes here
    # (have included, not the file's 0.5), the other tasks from their (missing) files
    for name, pols in (("guidance", GUIDANCE_POLICIES), ("generators", GENERATOR_POLICIES)):
        assert set(out[name]["fullset"]) == set(pols) and all(v in (0.0, 1.0) for v in out[name]["fullset"].values())
        assert out[name]["sources"]["fullset"]["source"] == "analysis"
        assert out[name]["sources"]["fullset"]["object_ids"] == [one.id]
        assert out[name]["sources"]["doors"]["source"] is None and out[name]["doors"]["have"] is None
    assert out["guidance"]["fullset"]["have"] == out["generators"]["fullset"]["have"]  # the same shared episode
    # every bar with its interval: from these episodes, or None where a file has no such policy
    assert out["guidance"]["ci"]["doors"]["have"] is None
    lo, hi = out["generators"]["ci"]["fullset"]["have"]
    assert lo <= out["generators"]["fullset"]["have"] <= hi
    assert set(cap["train_ci"]["have"]) == {"avg_s", "avg_c"} and out["overfitting"]["test_ci"]["doors"] is None
    paths = draw(out, tmp_path / "figures")
    assert sorted(p.name for p in paths) == sorted(f"{a}.png" for a in ANALYSES)
    assert all(p.stat().st_size > 1000 for p in paths)


def _eval_file(values: dict[str, float], steps: int = 30, objects: int = 8) -> dict:
    """A minimal eval_<task>.json: each policy's AVG_c = AVG_s = its value."""
    return {"steps": steps, "trials": 5, "policies": {
        p: {"objects": objects, "failure_rate": {"avg_c": v, "avg_s": v, "avg_c_ci": [v / 2, 2 * v],
                                                 "avg_s_ci": [v / 3, 3 * v]}} for p, v in values.items()}}


def test_evaluated_policies_are_read_not_rerun(tmp_path, door_variants, task_models, tiny_env_cfg, tiny_cfg):
    """With every needed policy in the files, guidance / generators / the capacity test row are read
    from them (source "evaluate", their budget) and plan no episodes; the capacity train row still runs."""
    from have.eval.analysis import plan_episodes
    from have.executor import ExecutorConfig
    from have.sim.index import Index

    train, test = door_variants[0], door_variants[1]
    index = Index(tmp_path, {o.id: o for o in (train, test)},
                  {t: {"train": [train.id], "test": [test.id]} for t in ("fullset", "heldout", "doors")}, {})
    cfg = AnalysisConfig(seed=0, task="doors", analyses=["guidance", "generators", "capacity"], n_grid=[1],
                         timing_n_grid=[], k_grid=[], noise_grid=[], cfg_grid=[], trials=1, bootstrap=10, steps=1, sweep_objects=0,
                         max_objects_per_category=1, overfit_tasks=[], timing_repeats=1, timing_history=1,
                         valid_samples_per_mode=1, valid_histories=1, valid_sampler="gt_top")
    values = {p: 0.01 * (i + 1) for i, p in enumerate(dict.fromkeys(
        [*GUIDANCE_POLICIES, *GENERATOR_POLICIES, *CAPACITY_POLICIES]))}  # distinct, not 0 / 1: cannot be an episode's
    evals = {"doors": _eval_file(values), "heldout": _eval_file(values, steps=25, objects=6)}
    assert set(plan_episodes(cfg, index, tiny_cfg, evals)) == {"capacity"}
    lacking = {"doors": _eval_file({p: values[p] for p in GUIDANCE_POLICIES})}  # no have_cond / cond_diffusion
    assert set(plan_episodes(cfg, index, tiny_cfg, lacking)) == {"generators", "capacity", "capacity:test"}

    out, _ = run_analyses(cfg, index=index, base_cfg=tiny_cfg, env_cfg=tiny_env_cfg, models_root=task_models,
                          evals=evals, executor=ExecutorConfig(workers=0), device="cpu", log=lambda s: None)
    for name, pols in (("guidance", GUIDANCE_POLICIES), ("generators", GENERATOR_POLICIES)):
        assert out[name]["doors"] == {p: values[p] for p in pols}
        assert out[name]["sources"]["doors"] == {"source": "evaluate", "task": "doors", "split": "test", "steps": 30,
                                                 "trials": 5, "objects": 8}
        assert out[name]["heldout"] == {p: values.get(p) for p in pols}
        assert out[name]["sources"]["fullset"]["source"] is None
        assert out[name]["ci"]["doors"] == {p: [values[p] / 2, 2 * values[p]] for p in pols}  # the file's intervals
    cap = out["capacity"]
    assert cap["test"] == {p: {"avg_s": values[p], "avg_c": values[p]} for p in CAPACITY_POLICIES}
    assert cap["test_ci"] == {p: {"avg_s": [values[p] / 3, 3 * values[p]], "avg_c": [values[p] / 2, 2 * values[p]]}
                              for p in CAPACITY_POLICIES}
    assert cap["sources"]["test"]["source"] == "evaluate" and cap["steps"] == {"train": 1, "test": 25}
    assert cap["sources"]["train"]["object_ids"] == [train.id]
    assert all(v in (0.0, 1.0) for p in cap["train"].values() for v in p.values())


def test_every_analysis_has_its_result_function():
    from have.eval.analysis import _RESULTS

    assert list(_RESULTS) == list(ANALYSES)
