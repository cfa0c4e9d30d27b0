"""The rollout engine: one episode's record, determinism per seed and across worker counts."""

import pytest

from have.eval.policies import PolicyConfig, PolicyParams, build_policy
from have.eval.model_store import ModelStore
from have.eval.outputs import CSV_COLUMNS
from have.eval.rollout import (RECORD_FIELDS, TIMING_FIELDS, EpisodeSpec, build_specs, episode_seed,
                               run_episode, run_episodes, select_objects)
from have.executor import ExecutorConfig
from have.sim.articulated import ArticulatedEnv, EnvConfig
from have.sim.objects import ArticulatedObject

ENV = EnvConfig(points=256, image_size=96)


@pytest.fixture(scope="module")
def env():
    with ArticulatedEnv(ENV) as e:
        yield e


@pytest.fixture(scope="module")
def cfg():
    params = PolicyParams(max_history=0, flow_noise=0.0, cc_cosine=0.8, cc_max_resamples=2, cc_min_move=0.01,
                          switch_threshold=0.2, hd_history_len=1, cfg_scale=None, cg_scale=1.0, device="cpu")
    return PolicyConfig(samples=4, top_k=ENV.top_k, params=params)


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    # oracle / random load nothing: an empty root is a real store that would fail on any load
    return ModelStore(tmp_path_factory.mktemp("no_models"), "fullset")


def without_timing(rec: dict) -> dict:
    return {k: v for k, v in rec.items() if k not in TIMING_FIELDS}


def test_oracle_opens_the_tiny_cabinet_and_record_is_complete(env, cabinet, models, cfg):
    policy = build_policy("oracle", models, cfg)
    for joint in ("door_hinge", "drawer_slide"):
        rec = run_episode(env, policy, cabinet, joint, steps=30, seed=episode_seed(0, cabinet.id, joint, 0),
                          trial=0, label="x")
        assert tuple(rec) == RECORD_FIELDS
        assert rec["success"] is True and rec["final_opened_fraction"] >= ENV.success_threshold
        assert 1 <= rec["steps"] < 30 and len(rec["opened"]) == rec["steps"]
        # stops at the first success: only the last step is past the threshold
        assert all(f < ENV.success_threshold for f in rec["opened"][:-1])
        first = next(i + 1 for i, f in enumerate(rec["opened"]) if f > ENV.steps_to_open_threshold)
        assert rec["steps_to_open"] == first
        assert rec["normalized_distance"] == min(1.0, rec["final_opened_fraction"])
        assert (rec["policy"], rec["object"], rec["category"], rec["joint"], rec["label"]) == \
            ("oracle", "cabinet", "storage", joint, "x")
        assert rec["kind"] == cabinet.joint(joint).kind
        assert sum(rec["reasons"].values()) == rec["steps"]
        assert all(rec[k] >= 0.0 for k in TIMING_FIELDS)


def test_episode_is_deterministic_for_a_seed(env, cabinet, models, cfg):
    policy = build_policy("random", models, cfg)
    a = run_episode(env, policy, cabinet, "door_hinge", steps=6, seed=11)
    run_episode(env, policy, cabinet, "drawer_slide", steps=3, seed=5)  # state left by another episode
    b = run_episode(env, policy, cabinet, "door_hinge", steps=6, seed=11)
    with ArticulatedEnv(ENV) as fresh:  # and a fresh env
        c = run_episode(fresh, build_policy("random", models, cfg), cabinet, "door_hinge", steps=6, seed=11)
    assert without_timing(a) == without_timing(b) == without_timing(c)
    assert a["steps"] >= 3  # several steps (random pulls rarely open the door at once): a non-trivial check


def test_episode_seed_depends_on_identity_not_order():
    s = episode_seed(0, "obj", "j", 0)
    assert s == episode_seed(0, "obj", "j", 0)
    assert len({s, episode_seed(0, "obj", "j", 1), episode_seed(0, "obj", "k", 0), episode_seed(0, "obj2", "j", 0),
                episode_seed(1, "obj", "j", 0)}) == 5
    assert 0 <= s < 2**32


def test_learned_policy_episode_is_deterministic_for_a_seed(tiny_models, tiny_objects, tiny_env_cfg, tiny_cfg):
    models = ModelStore(tiny_models, "fullset")
    obj = tiny_objects[0]
    joint = obj.joints[0].name
    with ArticulatedEnv(tiny_env_cfg) as env:
        policy = build_policy("have", models, tiny_cfg)
        a = run_episode(env, policy, obj, joint, steps=4, seed=7)
        b = run_episode(env, build_policy("have", models, tiny_cfg), obj, joint, steps=4, seed=7)
        c = run_episode(env, policy, obj, joint, steps=4, seed=8)
    assert without_timing(a) == without_timing(b)
    assert a["steps"] >= 2 and a["generator_s"] > 0 and a["verifier_s"] > 0  # step 1 on used the verifier
    assert a["seed"] != c["seed"]


def test_serial_and_two_workers_give_identical_records(tiny_models, tiny_objects, tiny_env_cfg, tiny_cfg):
    cabinet, door = tiny_objects
    specs = build_specs(["have", "random"], [cabinet, door], trials=2, cfg=tiny_cfg, label="t")
    specs.append(EpisodeSpec("oracle", door, door.joints[0].name, 5, tiny_cfg, label="extra"))
    kw = dict(env_cfg=tiny_env_cfg, models_root=tiny_models, task="fullset", steps=3, seed=3)
    serial = run_episodes(specs, executor=ExecutorConfig(workers=1), **kw)
    pooled = run_episodes(specs, executor=ExecutorConfig(workers=2), **kw)
    assert [without_timing(r) for r in serial] == [without_timing(r) for r in pooled]
    # one record per spec, in spec order, seeded by the episode's identity
    assert [(r["policy"], r["object"], r["joint"], r["trial"], r["label"]) for r in serial] == \
        [(s.policy, s.object.id, s.joint, s.trial, s.label) for s in specs]
    assert all(r["seed"] == episode_seed(3, r["object"], r["joint"], r["trial"]) for r in serial)
    assert all(tuple(r) == RECORD_FIELDS for r in serial)
    # the same episode under two policies saw the same seed; two trials did not
    have = {(r["object"], r["trial"]): r for r in serial if r["policy"] == "have"}
    rnd = {(r["object"], r["trial"]): r for r in serial if r["policy"] == "random"}
    assert all(have[k]["seed"] == rnd[k]["seed"] for k in have)
    assert have[(cabinet.id, 0)]["seed"] != have[(cabinet.id, 1)]["seed"]


def test_run_episodes_rejects_unknown_joint(cabinet, cfg, tmp_path):
    with pytest.raises(ValueError, match="no joint 'nope'"):
        run_episodes([EpisodeSpec("oracle", cabinet, "nope", 0, cfg)], env_cfg=ENV, models_root=tmp_path,
                     task="fullset", steps=2, seed=0, executor=ExecutorConfig(workers=1))


def test_select_objects_and_build_specs(cabinet, cfg):
    def obj(i, cat):
        return ArticulatedObject(id=i, category=cat, urdf=cabinet.urdf, joints=cabinet.joints, source="urdf")

    objs = [obj("b2", "b"), obj("a1", "a"), obj("b1", "b"), obj("a0", "a"), obj("c0", "c")]
    assert [o.id for o in select_objects(objs, 1)] == ["a0", "b1", "c0"]
    assert [o.id for o in select_objects(objs, 0)] == ["a0", "a1", "b1", "b2", "c0"]
    specs = build_specs(["p", "q"], select_objects(objs, 1), trials=2, cfg=cfg)
    assert len(specs) == 2 * 3 * 2 * 2  # policies x objects x joints x trials
    assert [(s.policy, s.object.id, s.joint, s.trial) for s in specs[:3]] == \
        [("p", "a0", "door_hinge", 0), ("p", "a0", "door_hinge", 1), ("p", "a0", "drawer_slide", 0)]
    with pytest.raises(ValueError):
        select_objects(objs, -1)


def test_evaluate_stage_writes_csv_metrics_and_figure(tiny_models, tiny_objects, tmp_path, monkeypatch):
    """stages/evaluate.py on the tiny checkpoints and objects: every output, with the contract's schema."""
    import csv
    import json
    import os
    import runpy
    from pathlib import Path

    import yaml

    from have.sim.index import write_index

    repo = Path(__file__).resolve().parents[2]
    root = Path(os.path.commonpath([str(o.urdf) for o in tiny_objects]))
    index = write_index(root / "h2_evaluate_index.json", tiny_objects,
                        {"fullset": {"test": [o.id for o in tiny_objects]}})
    params = yaml.safe_load((repo / "params.yaml").read_text())
    params["env"].update(points=256, image_size=96, top_k=3)
    params["executor"]["workers"] = 1
    params["verifier"]["samples"] = 3
    params["evaluate"].update(steps=2, trials=2, bootstrap=50, max_objects_per_category={"fullset": 0},
                              policies={"fullset": ["have", "flowbot3d"]})
    params["evaluate"]["policy"]["device"] = "cpu"
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    monkeypatch.chdir(tmp_path)
    # no MLflow store here (tests/test_pipeline.py checks the logging): a refused port fails fast, and the
    # stage must go on without tracking
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "http://127.0.0.1:9")
    stage = runpy.run_path(str(repo / "stages" / "evaluate.py"))
    out = tmp_path / "out"
    stage["main"](["--task", "fullset", "--assets", str(index), "--models", str(tiny_models),
                   "--episodes", str(out / "episodes.csv"), "--metrics", str(out / "eval.json"),
                   "--figures", str(out / "figures")])

    rows = list(csv.DictReader((out / "episodes.csv").open()))
    joints = sum(len(o.joints) for o in tiny_objects)
    assert len(rows) == 2 * joints * 2  # policies x joints x trials
    assert tuple(rows[0]) == CSV_COLUMNS
    assert not (out / "episodes.csv.journal").exists()  # kept only while the stage runs
    assert {r["policy"] for r in rows} == {"have", "flowbot3d"}
    m = json.loads((out / "eval.json").read_text())
    assert (m["task"], m["steps"], m["trials"], m["samples"]) == ("fullset", 2, 2, 3)
    assert m["categories"] == sorted({o.category for o in tiny_objects})
    assert m["policy_order"] == ["have", "flowbot3d"]
    have = m["policies"]["have"]
    assert have["label"] == "HAVE (Ours) + GT obs flow" and have["group"] == "Ours"
    assert have["episodes"] == 2 * joints and have["objects"] == len(tiny_objects)
    assert set(have["failure_rate"]) == {"avg_c", "avg_s", "avg_c_ci", "avg_s_ci"}
    assert set(have["per_category"]) == set(m["categories"])
    assert set(have["decision_s"]) == {"generator", "verifier", "total"} and have["decision_s"]["verifier"] > 0
    fails = [r["success"] == "False" for r in rows if r["policy"] == "have"]
    assert have["failure_rate"]["avg_s"] == sum(fails) / len(fails)
    assert m["wall_time_s"] > 0
    assert (out / "figures" / "failure_rate.png").stat().st_size > 1000


def test_a_broken_object_is_reported_and_left_out(tmp_path):
    """loadable_objects: an object whose URDF no longer loads (a truncated file, a missing mesh)
    is named with the reason; the others stay, in order."""
    import shutil
    from pathlib import Path

    from have.eval.rollout import loadable_objects
    from have.sim.partnet import load_partnet

    fixtures = Path(__file__).resolve().parents[1] / "sim/fixtures/partnet_root"
    for oid in ("7001", "7002", "11001"):
        shutil.copytree(fixtures / oid, tmp_path / oid)
    objs = [load_partnet(tmp_path / oid) for oid in ("7001", "7002", "11001")]
    (tmp_path / "7002/mobility.urdf").write_text("<robot><link")  # broken after it was indexed
    (tmp_path / "11001/textured_objs/original-2.obj").unlink()  # a mesh gone
    ok, bad = loadable_objects(objs, EnvConfig(), ExecutorConfig(workers=1))
    assert [o.id for o in ok] == ["7001"]
    assert sorted(bad) == ["11001", "7002"]
    assert all(f"object '{oid}': PyBullet cannot load {tmp_path / oid / 'mobility.urdf'}" in why for oid, why in bad.items())


def test_a_journal_keeps_finished_groups_and_a_resumed_run_gives_the_same_records(tiny_models, tiny_objects,
                                                                                 tiny_env_cfg, tiny_cfg, tmp_path,
                                                                                 capsys):
    """run_episodes(journal=...): what a kill leaves (some groups, a torn line) is taken, not re-run, and
    the records equal a straight run's; other checkpoints start the journal afresh."""
    import json
    import shutil

    cabinet, door = tiny_objects
    specs = build_specs(["oracle", "random"], [cabinet, door], trials=2, cfg=tiny_cfg)
    models = tmp_path / "models"
    shutil.copytree(tiny_models, models)
    kw = dict(env_cfg=tiny_env_cfg, models_root=models, task="fullset", steps=2, seed=1,
              executor=ExecutorConfig(workers=1))
    straight = run_episodes(specs, **kw)
    journal = tmp_path / "episodes.csv.journal"
    run_episodes(specs, journal=journal, **kw)
    lines = journal.read_text().splitlines()
    assert len(lines) == 1 + 4  # the key, then one line per (policy, object) group
    # a kill after two groups, in the middle of writing the third
    journal.write_text("\n".join(lines[:3]) + "\n" + lines[3][:40])
    capsys.readouterr()
    resumed = run_episodes(specs, journal=journal, **kw)
    kept = [r for line in lines[1:3] for r in json.loads(line)["records"]]
    assert f"{len(kept)} of {len(specs)} episodes taken from" in capsys.readouterr().out
    assert [without_timing(r) for r in resumed] == [without_timing(r) for r in straight]
    assert [r for r in resumed if r in kept] == kept  # journalled records come back bit for bit, timings too
    assert len(journal.read_text().splitlines()) == 1 + 4
    # another file among the task's checkpoints (a retraining): nothing is taken
    (models / "generator" / "fullset" / "notes.txt").write_text("retrained")
    capsys.readouterr()
    again = run_episodes(specs, journal=journal, **kw)
    out = capsys.readouterr().out
    assert "its episodes are run again" in out and "taken from" not in out
    assert [without_timing(r) for r in again] == [without_timing(r) for r in straight]
