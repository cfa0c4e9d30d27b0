"""have.config: the real params.yaml validates, and bad files fail naming the key."""

import dataclasses
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import pytest
import yaml

from have.config import TASKS, ConfigError, TaskOverrides, flatten, load_params, parse, to_dict

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class Inner:
    rate: float  # a float; ints are accepted
    mode: Literal["a", "b"]  # one of two strings


@dataclass
class Outer:
    steps: int  # an int; bools are not
    flag: bool  # true/false
    grid: list[int]  # a list of ints
    inner: Inner  # a nested section


GOOD = {"steps": 3, "flag": True, "grid": [1, 2], "inner": {"rate": 1, "mode": "a"}}


def test_parse_good_values_and_roundtrip():
    cfg = parse(Outer, GOOD)
    assert cfg == Outer(3, True, [1, 2], Inner(1.0, "a"))
    assert isinstance(cfg.inner.rate, float)
    assert to_dict(cfg) == {**GOOD, "inner": {"rate": 1.0, "mode": "a"}}
    assert flatten(to_dict(cfg))["inner.mode"] == "a"


def test_unknown_key_is_named_with_valid_keys():
    bad = {**GOOD, "inner": {"rate": 1, "mode": "a", "no_such_key": 1}}
    with pytest.raises(ConfigError) as e:
        parse(Outer, bad)
    assert "inner.no_such_key" in str(e.value)
    assert "rate" in str(e.value) and "mode" in str(e.value)


def test_missing_key_is_named():
    bad = {k: v for k, v in GOOD.items() if k != "grid"}
    with pytest.raises(ConfigError, match=r"missing key grid"):
        parse(Outer, bad)


@pytest.mark.parametrize(
    "key, value, expect",
    [
        ("steps", "3", "steps: expected an integer"),
        ("steps", True, "steps: expected an integer"),
        ("steps", 2.5, "steps: expected an integer"),
        ("flag", 1, "flag: expected true/false"),
        ("grid", [1, "x"], r"grid\[1\]: expected an integer"),
    ],
)
def test_wrong_type_is_named(key, value, expect):
    with pytest.raises(ConfigError, match=expect):
        parse(Outer, {**GOOD, key: value})


def test_literal_rejects_other_values():
    with pytest.raises(ConfigError, match="inner.mode"):
        parse(Outer, {**GOOD, "inner": {"rate": 1.0, "mode": "c"}})


def test_repo_params_yaml_is_valid():
    params = load_params(ROOT / "params.yaml")
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    # every section of the file is typed, and nothing typed is missing from the file
    assert set(raw) == set(to_dict(params))


def test_load_params_imports_neither_torch_nor_pybullet():
    """Every stage checks params.yaml first: that needs the config dataclasses only (the light
    ``config`` modules of have.nn, have.models, have.train, have.sim, have.eval), not the networks
    or the simulator."""
    code = ("import have.config, sys; have.config.load_params('params.yaml'); "
            "print('torch' in sys.modules, 'pybullet' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False False"


def test_light_config_modules_import_neither_torch_nor_pybullet():
    modules = ["have.nn.config", "have.models.configs", "have.train.config", "have.sim.config", "have.eval.config",
               "have.data.config"]
    code = (f"import importlib, sys; [importlib.import_module(m) for m in {modules!r}]; "
            "print('torch' in sys.modules, 'pybullet' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False False"


MOVED = {  # old module (still re-exports them) -> the light module that defines them
    "have.nn.pointnet2": ("have.nn.config", ["PointNet2Config"]),
    "have.models.verifier": ("have.models.configs", ["VerifierConfig", "PRESETS", "_PRESET_OVERRIDES", "variant_config"]),
    "have.models.action_field": ("have.models.configs", ["DEFAULT_C"]),
    "have.train.loop": ("have.train.config", ["TrainConfig"]),
    "have.train.verifier_train": ("have.train.config", ["VerifierTrainConfig", "VerifierParams"]),
    "have.train.generator_eval": ("have.train.config", ["GeneratorDataConfig", "CondGeneratorDataConfig",
                                                        "GeneratorEvalConfig", "GeneratorStageSection",
                                                        "CondGeneratorStageSection", "FlowBot3DStageSection"]),
    "have.sim.camera": ("have.sim.config", ["CameraConfig"]),
    "have.sim.suction": ("have.sim.config", ["SuctionConfig"]),
    "have.sim.articulated": ("have.sim.config", ["EnvConfig"]),
    "have.sim.assets": ("have.sim.config", ["AssetsConfig", "HeldoutConfig", "DoorsConfig", "validate"]),
    "have.sim.oracle": ("have.sim.config", ["OracleConfig"]),
    "have.eval.policies": ("have.eval.config", ["PolicyParams", "POLICY_NAMES"]),
    "have.eval.analysis": ("have.eval.config", ["AnalysisConfig", "ANALYSES"]),
}


@pytest.mark.parametrize("old", sorted(MOVED))
def test_moved_config_names_keep_their_old_import_paths(old):
    import importlib

    new, names = MOVED[old]
    for name in names:
        assert getattr(importlib.import_module(old), name) is getattr(importlib.import_module(new), name), name


def test_typo_in_repo_params_fails_naming_it(tmp_path):
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    raw["theory"]["no_such_key"] = 1
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(raw))
    with pytest.raises(ConfigError, match="theory.no_such_key"):
        load_params(tmp_path / "params.yaml")


def test_unknown_section_and_missing_file(tmp_path):
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    raw["verifer"] = {"samples": 30}
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(raw))
    with pytest.raises(ConfigError, match="unknown key verifer"):
        load_params(tmp_path / "params.yaml")
    with pytest.raises(ConfigError, match="not found"):
        load_params(tmp_path / "nope.yaml")


# ---------------------------------------------------------------------------------------------
# per-task overrides (dataset.verifier_overrides, verifier.train_overrides)


def _with(tmp_path, edit) -> Path:
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    edit(raw)
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(raw))
    return tmp_path / "params.yaml"


def test_task_override_reaches_that_task_only(tmp_path):
    def edit(raw):
        raw["dataset"]["verifier_overrides"]["doors"] = {"trajectories_per_joint": 30, "gt_last_prob": 0.5}
        raw["verifier"]["train_overrides"]["doors"] = {"lr": 1e-3, "batch_size": 16}

    params = load_params(_with(tmp_path, edit))
    base_data, base_train = params.dataset.verifier, params.verifier.train
    doors_data, doors_train = params.dataset.verifier_for("doors"), params.verifier.train_for("doors")
    assert (doors_data.trajectories_per_joint, doors_data.gt_last_prob) == (30, 0.5)
    assert (doors_train.lr, doors_train.batch_size) == (1e-3, 16)
    # every other key is the shared section's, and the other tasks get the shared section itself
    assert to_dict(doors_data) == {**to_dict(base_data), "trajectories_per_joint": 30, "gt_last_prob": 0.5}
    assert to_dict(doors_train) == {**to_dict(base_train), "lr": 1e-3, "batch_size": 16}
    for task in ("fullset", "heldout"):
        assert params.dataset.verifier_for(task) == base_data and params.verifier.train_for(task) == base_train
    assert params.dataset.for_task("verifier", "doors") == doors_data
    assert params.dataset.for_task("generator", "doors") == params.dataset.generator


@pytest.mark.parametrize("section, entry, match", [
    ("verifier", {"lrr": 1e-3}, "unknown key verifier.train_overrides.doors.lrr; valid keys of "
                                "verifier.train_overrides.doors: seed"),
    ("verifier", {"batch_size": "big"}, "verifier.train_overrides.doors.batch_size: expected an integer"),
    ("verifier", {"batch_size": 0}, "batch_size must be >= 1"),  # the section's own range checks apply
    ("dataset", {"gt_last_prob": 2.0}, "gt_last_prob must be in \\[0, 1\\]"),
    ("dataset", {"viewpoint": "top"}, "dataset.verifier_overrides.doors.viewpoint: 'top' is not one of"),
])
def test_bad_task_override_fails_at_load_naming_it(tmp_path, section, entry, match):
    key = "train_overrides" if section == "verifier" else "verifier_overrides"
    path = _with(tmp_path, lambda raw: raw[section][key].__setitem__("doors", entry))
    with pytest.raises(ConfigError, match=match):
        load_params(path)


def test_task_overrides_name_every_task_and_no_other(tmp_path):
    with pytest.raises(ConfigError, match="missing key verifier.train_overrides.heldout"):
        load_params(_with(tmp_path, lambda raw: raw["verifier"]["train_overrides"].pop("heldout")))
    with pytest.raises(ConfigError, match="unknown key dataset.verifier_overrides.door;"):
        load_params(_with(tmp_path, lambda raw: raw["dataset"]["verifier_overrides"].__setitem__("door", {})))
    params = load_params(ROOT / "params.yaml")
    with pytest.raises(ConfigError, match="unknown task 'pickup'"):
        params.verifier.train_for("pickup")
    # one field per pipeline task, so the dvc.yaml matrices and every per-task section agree
    assert tuple(f.name for f in dataclasses.fields(TaskOverrides)) == TASKS
    dvc = yaml.safe_load((ROOT / "dvc.yaml").read_text())
    (tasks,) = [v["tasks"] for v in dvc["vars"] if "tasks" in v]
    assert tuple(tasks) == TASKS
    per_task = [s["foreach"] for s in dvc["stages"].values() if s.get("foreach") != "${hier_tasks}" and "foreach" in s]
    assert len(per_task) == 7 and all(t == "${tasks}" for t in per_task)
    # each task's stages read its own environment's section and asset folder
    assert {t: v["env"] for t, v in tasks.items()} == {t: "uneven.env" if t == "uneven" else "env" for t in TASKS}


def test_evaluation_trials_per_task_or_one_number(tmp_path):
    per_task = load_params(_with(tmp_path, lambda raw: raw["evaluate"].__setitem__("trials", {"doors": 4})))
    assert [per_task.evaluate.trials_for(t) for t in TASKS] == [1, 1, 4, 1]  # a task not listed: 1
    one = load_params(_with(tmp_path, lambda raw: raw["evaluate"].__setitem__("trials", 5)))  # `-S evaluate.trials=5`
    assert [one.evaluate.trials_for(t) for t in TASKS] == [5, 5, 5, 5]
    with pytest.raises(ConfigError, match="trials: unknown task"):
        load_params(_with(tmp_path, lambda raw: raw["evaluate"].__setitem__("trials", {"door": 2})))
    with pytest.raises(ConfigError, match=r"trials \(doors\) must be >= 1"):
        load_params(_with(tmp_path, lambda raw: raw["evaluate"].__setitem__("trials", {"doors": 0})))


def test_cli_fallback_defaults_equal_params_yaml():
    """`have rollout` without a params file builds these sections from their defaults: they must
    be the pipeline's values, or the CLI and `dvc repro` run different policies."""
    from have.config import load_params, to_dict
    from have.eval.config import PolicyParams
    from have.sim.config import EnvConfig

    params = load_params(ROOT / "params.yaml")
    for cls, section in ((PolicyParams, params.evaluate.policy), (EnvConfig, params.env)):
        defaults, values = to_dict(cls()), to_dict(section)
        drift = {k: (defaults[k], values[k]) for k in defaults if defaults[k] != values[k]}
        assert not drift, f"{cls.__name__} defaults differ from params.yaml: {drift}"
    from have.cli import DEFAULT_SAMPLES
    assert DEFAULT_SAMPLES == {t: params.verifier.samples_for(t) for t in TASKS}


def test_proposals_per_task_or_one_number(tmp_path):
    """verifier.samples: one N per task (`-S verifier.samples.uneven=20`, the paper's pick-up protocol)
    or one for all (`-S verifier.samples=30`); a per-task N must name every task."""
    per_task = load_params(_with(tmp_path, lambda raw: raw["verifier"]["samples"].__setitem__("uneven", 20)))
    assert [per_task.verifier.samples_for(t) for t in TASKS] == [10, 10, 10, 20]
    one = load_params(_with(tmp_path, lambda raw: raw["verifier"].__setitem__("samples", 30)))
    assert [one.verifier.samples_for(t) for t in TASKS] == [30, 30, 30, 30]
    with pytest.raises(ConfigError, match="missing: uneven"):
        load_params(_with(tmp_path, lambda raw: raw["verifier"]["samples"].pop("uneven")))
    with pytest.raises(ConfigError, match="unknown: door"):
        load_params(_with(tmp_path, lambda raw: raw["verifier"]["samples"].__setitem__("door", 3)))
    with pytest.raises(ConfigError, match=r"samples \(doors\) must be >= 1"):
        load_params(_with(tmp_path, lambda raw: raw["verifier"]["samples"].__setitem__("doors", 0)))
