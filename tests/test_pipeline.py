"""End to end: `dvc repro` in a fresh copy of the repo on tiny params, and re-run economy.

The copy holds exactly what git would commit (tracked plus untracked-but-not-ignored files), so a
file the pipeline needs but git ignores fails here as it would in a fresh clone.
"""

import copy
import csv
import json
import os
import re
import shutil
import subprocess
import sys
import time
from collections import Counter
from contextlib import contextmanager
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]

# The first `dvc repro` of every stage takes ~8 min on 2 idle cores; leave room for a busy machine.
pytestmark = pytest.mark.timeout(2400)

# Overrides that shrink every stage to seconds; merged into the repo's own params.yaml.
TINY = {
    "theory": {
        "trials": 300,
        "binary": {"n_grid": [1, 2, 4]},
        "gaussian": {"n_grid": [1, 5], "sigma_g_grid": [0.5, 1.0], "sigma_v_grid": [0.5]},
        "gmm": {"n_grid": [1, 5], "sigma_g_grid": [0.5], "sigma_v_grid": [0.5]},
        "uniform": {"n_grid": [1, 5], "sigma_v_grid": [0.5]},
        "pairwise": {"n_grid": [1, 5], "p_v_grid": [0.8]},
    },
    "assets": {"instances_per_category": 2, "doors": {"geometries": 2}},
    "oracle": {"steps": 3},
    "dataset": {"generator": {"samples_per_joint": 2, "extra_closed": 1},
                "verifier": {"trajectories_per_joint": 1, "long_history_max": 3, "short_history_max": 2,
                             "uniform_proposals": 2},
                # the default doors entries ask for more data and steps: tiny ones here
                "verifier_overrides": {"doors": {"trajectories_per_joint": 1},
                                       "uneven": {"trajectories_per_joint": 1, "test_trajectories_per_joint": 1,
                                                  "short_history_max": 2}}},
    # generator-type models (stages/train_generator.py): tiny networks, one epoch, a few evaluation draws
    **{m: {"model": {"points": 32, "encoder": "tiny", "feat_dim": 16, "hidden": 16, "depth": 1, "heads": 2, "sample_steps": 3}, "train": {"epochs": 1, "val_examples": 8},
           "data": {"min_epoch_examples": 0}, "eval": {"wta_ks": [1, 2], "wta_examples": 4, "success_trials": 1,
                                                    "mode_samples": 4}}
       for m in ("generator", "cond_generator")},
    "flowbot3d": {"model": {"points": 32, "encoder": "tiny", "feat_dim": 16}, "train": {"epochs": 1, "val_examples": 8},
                  "data": {"min_epoch_examples": 0}, "eval": {"wta_examples": 4, "success_trials": 1, "mode_samples": 4}},
    # verifiers (stages/train_verifier.py): every one of the 24 matrix runs, one step on tiny clouds
    "verifier": {"train": {"epochs": 1, "steps_per_epoch": 1, "batch_size": 2, "points": 32, "max_history": 3,
                           "proposals": 4},
                 "train_overrides": {"doors": {"epochs": 1, "steps_per_epoch": 1},
                                     "uneven": {"epochs": 1, "steps_per_epoch": 1}}},
    # closed-loop evaluation (stages/evaluate.py): two-step episodes, one object per category; fullset builds
    # every table policy from the tiny checkpoints, the other tasks two policies each
    "evaluate": {"steps": 2, "trials": 1, "bootstrap": 20,
                 "max_objects_per_category": {"fullset": 1, "heldout": 1, "doors": 1, "uneven": 0},
                 "policies": {"fullset": ["flowbot3d", "generator_only", "have", "oracle_verifier"],
                              "heldout": ["generator_only", "have"], "doors": ["flowbothd_cc", "have"],
                              "uneven": ["flowbothd", "cond_diffusion", "have_cond"]},
                 "extra_splits": {"uneven": {"train": 1}}},
    # the pick-up task: 3 rods and one unseen object of each category
    "uneven": {"objects": {"rod_alphas": [-0.3, 0.3, 0.0],
                           "unseen_counts": {"rod": 1, "complex_bookmark": 1, "irregular_bookmark": 1, "knife": 1}},
               "analysis": {"example": "rod_a+0.3"}},
    # hierarchical demos: one successful episode, small clouds (the fixture keeps one task, see below)
    # hierarchical task: one successful demo (a file without a validation demo validates on its last train
    # demo), small clouds and models, one training seed, one episode per policy (the fixture keeps one task)
    "hier": {"demos": {"episodes": 1, "max_attempts": 3, "scene_points": 32, "gripper_points": 16},
             "generator": {"scene_points": 32, "gripper_points": 16, "feat_dim": 16, "hidden": 16, "depth": 1,
                           "heads": 2, "diffusion_steps": 30, "sample_steps": 2},
             "verifier": {"scene_points": 32, "gripper_points": 16, "width": 16, "hidden": 16},
             "low_level": {"scene_points": 32, "gripper_points": 16, "width": 16, "hidden": 16, "depth": 1,
                           "diffusion_steps": 30, "sample_steps": 2},
             "train": {"seeds": [0], "stride": 20, "generator_epochs": 1, "verifier_epochs": 1, "low_level_epochs": 1},
             "eval": {"episodes": 1, "dp3_episodes": 1, "samples": 2, "max_subgoals": 2, "max_steps": 150}},
    # analyses (stages/analysis.py): two-point grids, one-step episodes, a few valid-rate histories
    "analysis": {"n_grid": [1, 2], "timing_n_grid": [2], "k_grid": [0], "noise_grid": [0.0], "cfg_grid": [1.0],
                 "steps": 1, "timing_repeats": 1, "valid_samples_per_mode": 2, "valid_histories": 2},
}


HIER_LINE = "  - hier_tasks: [square_d2, nut_assembly_d0, threading_d2]"  # dvc.yaml's list of the robosuite tasks

# Folders that only hold pipeline outputs (declared in dvc.yaml).
GENERATED = {"data", "models", "metrics", "reports"}


def merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def run(cmd: list[str], cwd: Path, **kw) -> subprocess.CompletedProcess:
    # No MLFLOW_TRACKING_URI: the default store must resolve to the workspace root.
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, env=env, timeout=2400, **kw)


ALWAYS = {"check_params"}  # runs on every repro by design (dvc.yaml: always_changed)


def ran_stages(output: str) -> set[str]:
    """The stages a repro ran, besides the params check that runs every time."""
    return set(re.findall(r"Running stage '([^']+)'", output)) - ALWAYS


def stale_stages(ws: Path) -> set[str]:
    """The stages that `dvc status` reports changed (deps, params or outputs)."""
    status = run(["dvc", "status", "--json"], ws)
    assert status.returncode == 0, status.stderr
    return set(json.loads(status.stdout)) - ALWAYS


def restore_committed(ws: Path) -> None:
    """Back to the fixture's commit: params, dvc.lock and outputs (an experiment leaves its own)."""
    for cmd in (["git", "checkout", "--", "."], ["dvc", "checkout", "--force"]):
        out = run(cmd, ws)
        assert out.returncode == 0, out.stdout + out.stderr


@contextmanager
def params_edited(ws: Path, over: dict):
    """ws/params.yaml with `over` merged in for the block, then the file as it was."""
    before = (ws / "params.yaml").read_text()
    (ws / "params.yaml").write_text(yaml.safe_dump(merge(yaml.safe_load(before), over), sort_keys=False))
    try:
        yield
    finally:
        (ws / "params.yaml").write_text(before)


def all_stages(ws: Path) -> set[str]:
    """Every stage name, foreach/matrix ones expanded (e.g. ``dataset_generator@doors``)."""
    out = subprocess.run(["dvc", "stage", "list", "--name-only"], cwd=ws, capture_output=True, text=True, check=True)
    return set(out.stdout.split()) - ALWAYS


def make_workspace(ws: Path, over: dict) -> Path:
    """A git+DVC copy of the repo in `ws` with the repo's params, `over` merged in, committed."""
    files = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT, capture_output=True, check=True
    ).stdout.decode().split("\0")
    for rel in filter(None, files):
        if rel.split("/")[0] in GENERATED or rel == "dvc.lock":
            continue  # pipeline outputs: a fresh clone has none, and the copy must rebuild them
        src = ROOT / rel
        if src.is_file():
            (ws / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, ws / rel)
    params = merge(yaml.safe_load((ROOT / "params.yaml").read_text()), over)
    (ws / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    # one hierarchical task (its script is the shortest) stands for the three
    dvc_yaml = (ws / "dvc.yaml").read_text()
    assert HIER_LINE in dvc_yaml
    dvc_yaml = dvc_yaml.replace(HIER_LINE, "  - hier_tasks: [threading_d2]")
    for t in ("square_d2", "nut_assembly_d0"):  # the summary's and the report's inputs of the tasks dropped
        dvc_yaml = dvc_yaml.replace(f"      - metrics/hier_eval_{t}.json\n", "").replace(f" metrics/hier_eval_{t}.json", "")
    (ws / "dvc.yaml").write_text(dvc_yaml)
    for cmd in (["git", "init", "-q"], ["git", "add", "-A"],
                ["git", "-c", "user.email=t@t", "-c", "user.name=t", "commit", "-qm", "tiny"]):
        subprocess.run(cmd, cwd=ws, check=True, capture_output=True)
    return ws


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> Path:
    """A git+DVC copy of the repo with tiny params, after one full `dvc repro`."""
    ws = make_workspace(tmp_path_factory.mktemp("ws"), TINY)
    out = run(["dvc", "repro"], ws)
    assert out.returncode == 0, out.stdout + out.stderr
    ws.joinpath("first_repro.log").write_text(out.stdout)
    # the runs of this repro alone: later tests add experiment runs to the same store
    ws.joinpath("first_repro_runs.json").write_text(json.dumps(stage_run_counts(ws)))
    # Experiments start from a commit: commit dvc.lock so they restore outputs from the cache.
    for cmd in (["git", "add", "-A"], ["git", "-c", "user.email=t@t", "-c", "user.name=t", "commit", "-qm", "repro"]):
        subprocess.run(cmd, cwd=ws, check=True, capture_output=True)
    return ws


# The full-set and held-out objects from the PartNet-layout fixture folders (docs/partnet.md)
PARTNET = {"assets": {"source": "partnet", "partnet_root": "tests/sim/fixtures/partnet_root", "instances_per_category": 0,
                      "categories": ["storage_furniture", "microwave", "washing_machine", "dishwasher"],
                      "heldout": {"train_categories": ["storage_furniture", "microwave"],
                                  "test_categories": ["washing_machine", "dishwasher"]}}}


@pytest.mark.slow
def test_the_dag_runs_on_partnet_mobility_folders(tmp_path):
    """`dvc repro` to the report with ``assets.source: partnet``: every dataset, training, evaluation and
    analysis stage unchanged on real-layout objects (the doors stay procedural)."""
    ws = make_workspace(tmp_path, merge(TINY, PARTNET))
    out = run(["dvc", "repro", "report"], ws)
    assert out.returncode == 0, out.stdout + out.stderr
    index = json.loads((ws / "data/assets/index.json").read_text())
    real = {o["id"]: o for o in index["objects"] if o["source"] == "partnet"}
    assert len(real) == 9 and index["config"]["partnet"]["skipped"] == {}
    assert set(index["tasks"]["fullset"]["test"]) <= set(real) and set(index["tasks"]["heldout"]["test"]) <= set(real)
    for task in ("fullset", "heldout"):
        ev = json.loads((ws / f"metrics/eval_{task}.json").read_text())
        assert set(ev["categories"]) <= {o["category"] for o in real.values()} and ev["policies"]
        with open(ws / f"reports/eval/episodes_{task}.csv") as f:
            objects = {row["object"] for row in csv.DictReader(f)}
        assert objects and objects <= set(real), objects
    assert (ws / "reports/tables/eval/fullset.tex").is_file() and (ws / "reports/tables/eval/heldout.tex").is_file()


def test_repro_produces_every_artifact(workspace):
    first = workspace.joinpath("first_repro.log").read_text()
    assert ran_stages(first) == all_stages(workspace)
    assert len(list((workspace / "reports/figures/theory").glob("*.png"))) == 5
    assert (workspace / "reports/tables/theory/theory_examples.tex").exists()
    metrics = json.loads((workspace / "metrics/theory.json").read_text())
    assert metrics["example0_closed_form"] == pytest.approx(0.972)
    assets = json.loads((workspace / "metrics/assets.json").read_text())
    assert assets["objects"] == len(json.loads((workspace / "data/assets/index.json").read_text())["objects"])
    readme = (workspace / "reports/README.md").read_text()
    assert "tables/theory/theory_examples.tex" in readme and "theory_binary.png" in readme


def test_repro_runs_the_pickup_task(workspace):
    """The uneven-object task goes through the same stages: its objects, data, models, evaluation
    of the rod set and the unseen set, the CoM-interval analysis and the paper's table."""
    objects = json.loads((workspace / "metrics/uneven_assets.json").read_text())
    assert objects["objects"] == 7 and objects["oracle_success"] == 1.0
    ev = json.loads((workspace / "metrics/eval_uneven.json").read_text())
    assert ev["split"] == "test" and set(ev["splits"]) == {"train"} and ev["steps"] == 2
    assert set(ev["policies"]) == set(ev["splits"]["train"]["policies"]) == {"flowbothd", "cond_diffusion", "have_cond"}
    assert ev["paired"]["reference"] == "have_cond"
    assert set(json.loads((workspace / "metrics/train_verifier_uneven.json").read_text())["variants"]) == {"have"}
    inside = json.loads((workspace / "metrics/analysis_uneven.json").read_text())["inside_interval"]
    assert set(inside) == {"flowbothd", "cond_diffusion", "have_cond"}
    assert (workspace / "reports/figures/analysis_uneven/com_interval.png").stat().st_size > 0
    table = (workspace / "reports/tables/eval/uneven.tex").read_text()
    assert "HAVE + Cond (Ours)" in table and r"\textbf{Rod}" in table and r"\textbf{Unseen}" in table
    assert "Uneven" in (workspace / "reports/tables/eval/overfitting.tex").read_text()


def test_repro_runs_the_hierarchical_task(workspace, tmp_path):
    """The robosuite task of the tiny DAG: its scripted demo file, the trained sub-goal models and low
    level, the closed-loop evaluation of every row, the MimicGen table and headline numbers, and
    `have rollout` on it."""
    from have.hier.config import HIER_POLICIES
    from have.hier.demos import read_demos

    m = json.loads((workspace / "metrics/hier_demos_threading_d2.json").read_text())
    assert m["demos"] == 1 and 1 <= m["attempts"] <= 3 and m["subgoals_mean"] >= 2
    demos, attrs = read_demos(workspace / "data/hier/demos/threading_d2.hdf5")
    assert len(demos) == 1 and attrs["task"] == "threading_d2"
    assert demos[0].scene_points.shape[1:] == (32, 3) and demos[0].gripper_points.shape[1:] == (16, 3)
    trained = json.loads((workspace / "metrics/hier_train_threading_d2.json").read_text())
    assert set(trained["seeds"]) == {"0"} and (workspace / "models/hier/threading_d2/seed_0/models.pt").is_file()
    ev = json.loads((workspace / "metrics/hier_eval_threading_d2.json").read_text())
    assert {p: v["episodes"] for p, v in ev["policies"].items()} == {p: 1 for p in HIER_POLICIES}
    assert [len(s) for s in next(r for r in ev["episodes"] if r["policy"] == "tax3d_verifier")["scores"]][0] == 2
    table = (workspace / "reports/tables/eval/mimicgen.tex").read_text()
    assert "Threading D2" in table and "TAX3D + Verifier" in table and "Square D2" not in table
    assert "DP3-like learned low level" in table
    summary = json.loads((workspace / "metrics/summary.json").read_text())
    assert "hier.threading_d2.tax3d_verifier.success" in summary and "hier.threading_d2.verifier_gain" in summary

    out = run(["have", "rollout", "--task", "threading_d2", "--policy", "tax3d_verifier", "--trial", "1",
               "--video", str(tmp_path / "episode.gif")], workspace)
    # where MuJoCo cannot render offscreen (no OpenGL library) the command says so and what to install
    if out.returncode == 0:
        assert "sub-goal 1: verifier score" in out.stdout and "wrote" in out.stdout, out.stdout
        assert (tmp_path / "episode.gif").stat().st_size > 1000
    else:
        assert "cannot render offscreen" in out.stderr and "libosmesa6" in out.stderr, out.stderr
        out = run(["have", "rollout", "--task", "threading_d2", "--trial", "1"], workspace)
        assert out.returncode == 0 and "sub-goal 1: verifier score" in out.stdout, out.stdout + out.stderr
    assert ("success after" in out.stdout) != ("failure after" in out.stdout)


def test_plots_show_renders_offline(workspace, tmp_path):
    """`dvc plots show` writes every top-level plot into the offline page (.dvc/plots/offline.html:
    Vega inlined, nothing fetched), and headless Chromium with the network cut draws each one."""
    shown = run(["dvc", "plots", "show", "-o", str(tmp_path / "plots")], workspace)
    assert shown.returncode == 0 and "failed to load" not in shown.stdout + shown.stderr, shown.stdout + shown.stderr
    page = (tmp_path / "plots/index.html").read_text()
    assert "cdn.jsdelivr" not in page and 'src="http' not in page
    plots = yaml.safe_load((workspace / "dvc.yaml").read_text())["plots"]
    data_plots = [next(iter(p)) for p in plots if isinstance(p, dict)]
    images = [p for p in plots if isinstance(p, str)]
    assert all(f"vegaEmbed('#{i}'" in page for i in data_plots)
    assert page.count("<img") >= len(images)
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("chromium not installed (CI installs it; see .ci/run)")
    dom = subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--proxy-server=127.0.0.1:9",
                          "--proxy-bypass-list=<-loopback>", "--virtual-time-budget=20000", "--dump-dom",
                          (tmp_path / "plots/index.html").as_uri()], capture_output=True, text=True, timeout=120).stdout
    drawn = re.findall(r'<div id="([^"]+)"[^>]*class="vega-embed[^"]*"', dom)
    assert sorted(drawn) == sorted(data_plots), (sorted(drawn), dom[:2000])


def test_headline_summary_is_the_only_dvc_metric(workspace):
    """`dvc exp show` lists the headline numbers (metrics/summary.json, at most ~75), not every
    stage's full metrics file."""
    summary = json.loads((workspace / "metrics/summary.json").read_text())
    assert 0 < len(summary) <= 75 and "doors.have.failure_rate" in summary and "doors.have.valid_rate_1" in summary
    shown = run(["dvc", "metrics", "show", "--json"], workspace)
    assert shown.returncode == 0, shown.stderr
    files = {f for ws in json.loads(shown.stdout).values() for f in ws.get("data", {})}
    assert files == {"metrics/summary.json"}, files


@pytest.mark.skipif(shutil.which("pdflatex") is None, reason="pdflatex not installed")
def test_publish_results_snapshots_figures_and_tables(workspace, tmp_path):
    """`have publish-results` copies the run's headline figures (downscaled) and compiled tables,
    with the commit they came from, for the README of a fresh clone."""
    from PIL import Image

    out = run([sys.executable, "-m", "have.cli", "publish-results", "--out", str(tmp_path / "results"),
               "--max-width", "300"], workspace)
    assert out.returncode == 0, out.stdout + out.stderr
    res = tmp_path / "results"
    assert (res / "tables.pdf").read_bytes().startswith(b"%PDF")
    with Image.open(res / "eval_doors.png") as im:
        assert im.width <= 300
    readme = (res / "README.md").read_text()
    commit = run(["git", "rev-parse", "--short", "HEAD"], workspace).stdout.strip()
    assert f"commit `{commit}`" in readme and "eval_doors.png" in readme and "`doors.have.failure_rate`" in readme


def test_seed_sweep_reproduces_the_pipelines_verifier(workspace, tmp_path):
    """The documented seed sweep: seed 0 is the pipeline's own doors HAVE (same function, same
    data), other seeds are other trainings, every seed gets the valid rate of each action sampler."""
    out = run([sys.executable, "-m", "have.cli", "seed-sweep", "--task", "doors", "--seeds", "0", "1",
               "--out", str(tmp_path / "sweep")], workspace)
    assert out.returncode == 0, out.stdout + out.stderr
    sweep = json.loads((tmp_path / "sweep/seed_sweep.json").read_text())["seeds"]
    own = json.loads((workspace / "metrics/train_verifier_doors.json").read_text())["variants"]["have"]["test"]["failure"]
    assert {k: sweep["0"][k] for k in ("top1", "top1_near", "pairwise")} == \
        {k: own[k] for k in ("top1", "top1_near", "pairwise")}
    assert set(sweep["0"]["valid"]) == {"distinct", "flow_weighted", "gt_top"}
    assert all(set(v) == {"1", "2", "3"} for r in sweep.values() for v in r["valid"].values())
    assert (tmp_path / "sweep/seed_1/model.pt").is_file() and "| seed | top-1" in out.stdout


def test_evaluate_objects_scores_a_partnet_root_into_the_tables(workspace, tmp_path):
    """`have evaluate-objects`: the full set's trained policies on the PartNet-layout fixture root,
    the GT oracle as the reference row, written as the evaluation's CSV, metrics and table."""
    out = run([sys.executable, "-m", "have.cli", "evaluate-objects", str(ROOT / "tests/sim/fixtures/partnet_root"),
               "--task", "fullset", "--policy", "generator_only", "--policy", "have", "--out", str(tmp_path / "ext")],
              workspace)
    assert out.returncode == 0, out.stdout + out.stderr
    with open(tmp_path / "ext/episodes.csv") as f:
        rows = list(csv.DictReader(f))
    assert {r["policy"] for r in rows} == {"oracle", "generator_only", "have"}
    assert len(rows) == 3 * 10  # 9 objects, 10 target joints (the cabinet's door and drawer), one trial
    metrics = json.loads((tmp_path / "ext/metrics.json").read_text())
    assert metrics["policy_order"][0] == "oracle" and set(metrics["categories"]) == {
        "storage_furniture", "microwave", "washing_machine", "dishwasher"}
    table = (tmp_path / "ext/table.tex").read_text()
    assert "Oracle (GT action)" in table and "Generator Only" in table


@pytest.mark.parametrize("policy, kinds", [("have", {"generator", "verifier:have"}), ("cond_diffusion", {"cond_generator"}),
                                           ("flowbot3d", {"flowbot3d"})])
def test_trained_policy_rolls_out_on_a_partnet_folder(workspace, capsys, policy, kinds):
    """`have rollout` runs a policy of the pipeline's trained checkpoints on a PartNet-Mobility folder
    (the SAPIEN-layout fixture: no real download can be fetched here), every movable joint."""
    from have.cli import main

    folder = ROOT / "tests/sim/fixtures/partnet_cabinet"
    models = workspace / "models"
    rc = main(["rollout", "--object", str(folder), "--policy", policy, "--models", str(models),
               "--params", str(workspace / "params.yaml"), "--steps", "2", "--json"])
    report = json.loads(capsys.readouterr().out)
    assert rc == 0 and report["object"] == "partnet_cabinet" and report["policy"] == policy
    assert set(report["checkpoints"]) == kinds
    assert all(Path(p).is_relative_to(models) for p in report["checkpoints"].values())
    assert [e["joint"] for e in report["episodes"]] == ["joint_0", "joint_1", "joint_3"]
    assert all(1 <= e["steps"] == len(e["opened"]) <= 2 for e in report["episodes"])


def test_nothing_reruns_when_nothing_changed(workspace):
    # byte code that Python writes next to the sources (stage deps) on a machine without
    # PYTHONDONTWRITEBYTECODE is not a change (.dvcignore)
    pyc = workspace / "have" / "sim" / "__pycache__" / "objects.cpython-311.pyc"
    pyc.parent.mkdir(exist_ok=True)
    pyc.write_bytes(b"not a change")
    out = run(["dvc", "repro"], workspace)
    assert out.returncode == 0 and ran_stages(out.stdout) == set(), out.stdout


def test_theory_param_reruns_only_dependents(workspace):
    try:
        out = run(["dvc", "exp", "run", "-S", "theory.trials=200"], workspace)
        assert out.returncode == 0, out.stdout + out.stderr
        assert ran_stages(out.stdout) == {"theory", "report"}, out.stdout
    finally:
        restore_committed(workspace)  # the experiment leaves its params, dvc.lock and outputs


def test_samples_changes_only_evaluation_params(workspace):
    """A new verifier.samples (the N of every decision) changes the params of the evaluation and
    analysis stages and of no dataset or training stage (the report follows their outputs)."""
    with params_edited(workspace, {"verifier": {"samples": 3}}):
        evals = {s for s in all_stages(workspace) if s.startswith("evaluate@")}
        assert len(evals) == 4 and stale_stages(workspace) == evals | {"analysis"}


# slow: the dvc status check above is the default one; this runs the experiment (~2-3 min)
@pytest.mark.slow
def test_samples_reruns_only_evaluation(workspace):
    """`-S verifier.samples=...` re-runs evaluation, analysis and report, no dataset or training
    stage; `dvc exp show` then lists the new evaluation metrics."""
    try:
        out = run(["dvc", "exp", "run", "-n", "samples3", "-S", "verifier.samples=3"], workspace)
        assert out.returncode == 0, out.stdout + out.stderr
        evals = {s for s in all_stages(workspace) if s.startswith("evaluate@")}
        assert len(evals) == 4 and ran_stages(out.stdout) == evals | {"analysis", "analysis_uneven", "summary", "report"}, \
            out.stdout
        shown = run(["dvc", "exp", "show", "--no-pager", "--md"], workspace)
        assert shown.returncode == 0 and "samples3" in shown.stdout
        assert "doors.have.failure_rate" in shown.stdout, shown.stdout[:2000]
    finally:
        restore_committed(workspace)


# a doors entry of dataset.verifier_overrides and of verifier.train_overrides
DOORS_OVERRIDES = {"dataset": {"verifier_overrides": {"doors": {"gt_last_prob": 0.25}}},
                   "verifier": {"train_overrides": {"doors": {"lr": 0.002}}}}


def test_task_override_changes_that_task_only(workspace):
    """A doors override changes the params of the doors data and verifier stages and of no other
    stage (DVC re-runs what reads their outputs)."""
    with params_edited(workspace, DOORS_OVERRIDES):
        assert stale_stages(workspace) == {"train_verifier@doors", "dataset_verifier@doors"}


# slow: the dvc status check above is the default one; this runs two of the stages (~30-60 s)
@pytest.mark.slow
def test_task_override_reaches_its_stages(workspace):
    """The doors data and verifier stages run with the override, the other tasks' without it."""
    try:
        with params_edited(workspace, DOORS_OVERRIDES):
            for stage in ("dataset_verifier@doors", "train_verifier@doors"):
                out = run(["dvc", "repro", "--single-item", stage], workspace)
                assert out.returncode == 0, out.stdout + out.stderr
    finally:
        restore_committed(workspace)  # the committed doors data, checkpoints and dvc.lock
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=f"sqlite:///{workspace / 'mlflow.db'}")
    runs = client.search_runs([client.get_experiment_by_name("have").experiment_id], order_by=["start_time DESC"])
    latest = {}
    for r in runs:
        latest.setdefault(r.data.tags["stage"], r.data.params)
    assert latest["dataset_verifier@doors"]["dataset.verifier.gt_last_prob"] == "0.25"
    assert latest["dataset_verifier@doors"]["dataset.verifier.seed"] == "0"  # the rest is the shared section
    assert latest["train_verifier@doors-have"]["verifier.train.lr"] == "0.002"  # one run per variant
    assert latest["train_verifier@doors-big"]["verifier.train.lr"] == "0.002"
    assert latest["train_verifier@fullset-have"]["verifier.train.lr"] == "0.001"
    assert stale_stages(workspace) == set()


def test_params_typo_fails_repro_with_every_stage_up_to_date(workspace):
    """A misspelt section read by no stage, or a bad value in a section whose stages are up to date:
    DVC would skip every stage, the params check fails the repro naming it."""
    before = (workspace / "params.yaml").read_text()
    try:
        for text, named in (("thoery: {trials: 3}\n" + before, "thoery"),
                            (before.replace("bootstrap:", "bootstrap: -1 #", 1), "bootstrap")):
            (workspace / "params.yaml").write_text(text)
            out = run(["dvc", "repro"], workspace)
            assert out.returncode != 0 and named in out.stdout + out.stderr, out.stdout + out.stderr
        (workspace / "params.yaml").write_text(before)
        out = run(["dvc", "repro"], workspace)
        assert out.returncode == 0 and "Running stage 'check_params'" in out.stdout and ran_stages(out.stdout) == set()
    finally:
        (workspace / "params.yaml").write_text(before)


def test_misspelled_key_fails_naming_it(workspace):
    before = (workspace / "params.yaml").read_text()
    try:
        out = run(["dvc", "exp", "run", "-S", "+theory.no_such_key=1"], workspace)
        assert out.returncode != 0
        assert "theory.no_such_key" in out.stdout + out.stderr
    finally:
        (workspace / "params.yaml").write_text(before)


# slow: the store mapping of --temp copies is unit-tested in tests/test_tracking.py; this is the
# end-to-end check of it (~1 min)
@pytest.mark.slow
def test_temp_experiment_lands_in_workspace_store(workspace):
    before = (workspace / "params.yaml").read_text()
    try:
        out = run(["dvc", "exp", "run", "--temp", "-n", "tmp-exp", "-S", "theory.trials=250"], workspace)
        assert out.returncode == 0, out.stdout + out.stderr
    finally:
        (workspace / "params.yaml").write_text(before)
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=f"sqlite:///{workspace / 'mlflow.db'}")
    runs = client.search_runs([client.get_experiment_by_name("have").experiment_id])
    temp = [r for r in runs if r.data.tags.get("dvc_exp") == "tmp-exp"]
    assert {r.data.tags["stage"] for r in temp} == {"theory", "report"}
    assert not list((workspace / ".dvc" / "tmp" / "exps").rglob("mlflow.db"))


def _shard_bytes(folder: Path) -> dict[str, bytes]:
    return {f.name: f.read_bytes() for f in sorted(folder.glob("*.h5"))}


def _episodes(csv_path: Path) -> list[dict]:
    """The episode rows without their wall times (the only fields a backend may change)."""
    with open(csv_path) as f:
        return [{k: v for k, v in r.items() if not k.endswith("_s")} for r in csv.DictReader(f)]


@contextmanager
def ray_cluster(port: int):
    """A Ray head and a second Ray node, each started by `ray start` as its own processes on
    loopback (README, "Running on a Ray cluster"); both stopped after the block."""
    ray_cli = Path(sys.executable).with_name("ray")
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    common = ["--num-cpus", "1", "--disable-usage-stats"]
    subprocess.run([ray_cli, "start", "--head", "--node-ip-address", "127.0.0.1", "--port", str(port),
                    "--include-dashboard", "false", *common], check=True, capture_output=True, env=env, timeout=180)
    try:
        subprocess.run([ray_cli, "start", "--address", f"127.0.0.1:{port}", "--node-ip-address", "127.0.0.1", *common],
                       check=True, capture_output=True, env=env, timeout=180)
        yield f"127.0.0.1:{port}"
    finally:
        subprocess.run([ray_cli, "stop", "--force"], capture_output=True, env=env, timeout=180)


def _kill_second_node() -> int:
    """Kill the newest raylet (the node that joined second) and every process under it; returns how many."""
    procs = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            argv0 = (d / "cmdline").read_bytes().split(b"\0")[0].decode()
        except (OSError, ValueError):
            continue
        fields = stat.rsplit(")", 1)[1].split()
        procs[int(d.name)] = (int(fields[1]), int(fields[19]), argv0)  # ppid, start time, argv[0]
    raylets = [pid for pid, (_, _, argv0) in procs.items() if argv0.endswith("raylet")]
    victim = max(raylets, key=lambda pid: procs[pid][1])
    doomed, frontier = {victim}, [victim]
    while frontier:
        parent = frontier.pop()
        kids = [pid for pid, (ppid, _, _) in procs.items() if ppid == parent and pid not in doomed]
        doomed.update(kids)
        frontier += kids
    for pid in doomed:
        try:
            os.kill(pid, 9)
        except ProcessLookupError:
            pass
    return len(doomed)


@pytest.mark.slow
def test_ray_cluster_of_two_nodes_gives_the_local_bytes(workspace, tmp_path):
    """A dataset stage and an evaluation stage with ``executor.backend: ray`` against a two-node Ray
    cluster give the local backend's outputs; the worker node killed mid-stage loses nothing."""
    pytest.importorskip("ray")
    dataset = [sys.executable, "-m", "stages.dataset", "--kind", "verifier", "--task", "fullset",
               "--assets", "data/assets", "--figures", str(tmp_path / "fig"), "--metrics", str(tmp_path / "m.json")]
    with ray_cluster(6391) as address, params_edited(workspace, {"executor": {"backend": "ray", "ray_address": address}}):
        out = run(dataset + ["--out", str(tmp_path / "ray")], workspace)
        assert out.returncode == 0, out.stdout + out.stderr
        ev = run([sys.executable, "-m", "stages.evaluate", "--task", "doors", "--assets", "data/assets",
                  "--models", "models", "--episodes", str(tmp_path / "ep.csv"), "--metrics", str(tmp_path / "ev.json"),
                  "--figures", str(tmp_path / "evfig")], workspace)
        assert ev.returncode == 0, ev.stdout + ev.stderr
        # the drill: the second node dies while the stage runs
        env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
        proc = subprocess.Popen(dataset + ["--out", str(tmp_path / "killed")], cwd=workspace, env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        deadline = time.time() + 300
        while len(list((tmp_path / "killed").glob("*.h5"))) < 3 and proc.poll() is None and time.time() < deadline:
            time.sleep(0.2)
        assert proc.poll() is None, "the stage ended before the node could be killed"
        killed = _kill_second_node()
        log = proc.communicate(timeout=600)[0]
        if proc.returncode != 0:  # Ray gave up on the tasks: the stage's resume keeps what was written
            again = run(dataset + ["--out", str(tmp_path / "killed")], workspace)
            assert again.returncode == 0, log + again.stdout + again.stderr
    assert killed >= 1
    local = _shard_bytes(workspace / "data/datasets/verifier/fullset")
    assert local and _shard_bytes(tmp_path / "ray") == local
    assert _shard_bytes(tmp_path / "killed") == local
    assert _episodes(tmp_path / "ep.csv") == _episodes(workspace / "reports/eval/episodes_doors.csv")


@pytest.mark.slow
def test_queued_grid_logs_to_one_mlflow_server(workspace, tmp_path):
    """`dvc exp run --queue` of a two-point grid, `dvc queue start -j 2`, every stage logging to one
    `mlflow server` through MLFLOW_TRACKING_URI: `dvc exp show` and the server list the same
    experiments with the same headline metrics (README, "Experiment grids with one tracking server")."""
    import socket

    from mlflow.tracking import MlflowClient

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    uri = f"http://127.0.0.1:{port}"
    server = subprocess.Popen([sys.executable, "-m", "mlflow", "server", "--host", "127.0.0.1", "--port", str(port),
                               "--workers", "1", "--backend-store-uri", f"sqlite:///{tmp_path / 'server.db'}",
                               "--default-artifact-root", str(tmp_path / "artifacts")],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    env = {**os.environ, "MLFLOW_TRACKING_URI": uri}
    try:
        deadline = time.time() + 120
        while time.time() < deadline:
            try:
                MlflowClient(tracking_uri=uri).search_experiments()
                break
            except Exception:  # noqa: BLE001 - not up yet
                time.sleep(1)
        names = []
        for n in (3, 4):
            names.append(f"grid-n{n}")
            q = subprocess.run(["dvc", "exp", "run", "--queue", "-n", names[-1], "-S", f"verifier.samples={n}"],
                               cwd=workspace, capture_output=True, text=True, env=env, timeout=300)
            assert q.returncode == 0, q.stdout + q.stderr
        # no pipes: the queue's workers outlive the command and would hold them open
        start = subprocess.run(["dvc", "queue", "start", "-j", "2"], cwd=workspace, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL, env=env, timeout=300)
        assert start.returncode == 0
        deadline = time.time() + 1800
        while time.time() < deadline:
            status = subprocess.run(["dvc", "queue", "status"], cwd=workspace, capture_output=True, text=True,
                                    env=env, timeout=300).stdout
            if all(f"{n}" in status for n in names) and not re.search(r"\b(Queued|Running)\b", status):
                break
            time.sleep(5)
        assert all(re.search(rf"{n}\s.*Success", status) for n in names), status
        shown = json.loads(run(["dvc", "exp", "show", "--json"], workspace).stdout)
        exps = {e["name"]: e for rev in shown for exp in rev.get("experiments") or [] for e in exp.get("revs", [])}
        client = MlflowClient(tracking_uri=uri)
        runs = client.search_runs([client.get_experiment_by_name("have").experiment_id], max_results=1000)
        for n in names:
            summary = exps[n]["data"]["metrics"]["metrics/summary.json"]["data"]
            logged = [r for r in runs if r.data.tags.get("dvc_exp") == n and r.data.tags.get("stage") == "summary"]
            assert len(logged) == 1, (n, [r.data.tags for r in runs][:5])
            # MLflow's own context tags on every run of the experiment ("Created by", "Source" in the UI)
            mine = [r for r in runs if r.data.tags.get("dvc_exp") == n]
            assert mine and all(r.data.tags.get("mlflow.user") and r.data.tags.get("mlflow.source.name") for r in mine)
            flat = {k: v for k, v in summary.items() if isinstance(v, (int, float))}
            assert flat and all(logged[0].data.metrics[k] == pytest.approx(v) for k, v in flat.items())
    finally:
        server.terminate()
        server.wait(timeout=60)
        subprocess.run(["dvc", "queue", "stop", "--kill"], cwd=workspace, capture_output=True, timeout=120)
        restore_committed(workspace)


def _killed_mid_run(ws: Path, cmd: list[str], ready) -> None:
    """Start ``cmd`` in ``ws`` as its own process group, SIGKILL the whole group (DVC, the stage and its
    workers) as soon as ``ready()`` holds, and fail if the command ended before that."""
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    proc = subprocess.Popen(cmd, cwd=ws, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    deadline = time.time() + 600
    while proc.poll() is None and time.time() < deadline and not ready():
        time.sleep(0.05)
    assert proc.poll() is None, "the stage ended before it could be killed"
    os.killpg(proc.pid, 9)
    proc.wait(timeout=60)


@pytest.mark.slow
def test_a_killed_training_stage_resumes_to_the_uninterrupted_bytes(workspace):
    """kill -9 of `dvc repro` while a generator trains, after some epochs' checkpoints: the next `dvc repro`
    resumes at the checkpoint's epoch and ends with the checkpoint bytes of a run that never stopped."""
    import torch

    stage = ["dvc", "repro", "-s", "-f", "train_generator@doors"]
    ckpt = workspace / "models/generator/doors/checkpoint.pt"
    epochs = 12

    def epoch_on_disk() -> int:
        try:
            return int(torch.load(ckpt, weights_only=True)["epoch"])
        except (FileNotFoundError, EOFError, RuntimeError):
            return 0

    try:
        with params_edited(workspace, {"generator": {"train": {"epochs": epochs}, "data": {"min_epoch_examples": 1000}}}):
            straight = run(stage, workspace)
            assert straight.returncode == 0, straight.stdout + straight.stderr
            expected = ckpt.read_bytes()
            ckpt.unlink()
            _killed_mid_run(workspace, stage, lambda: epoch_on_disk() >= 2)
            done = epoch_on_disk()
            assert 2 <= done < epochs
            again = run(stage[:3] + stage[4:], workspace)  # no -f: the stage is changed by the kill
            assert again.returncode == 0, again.stdout + again.stderr
            m = json.loads((workspace / "metrics/train_generator_doors.json").read_text())
            assert m["checkpoint"] == "resume" and m["epochs_run"] == epochs - done and m["epochs"] == epochs
            assert ckpt.read_bytes() == expected
    finally:
        restore_committed(workspace)


@pytest.mark.slow
def test_a_killed_evaluation_resumes_without_replaying_finished_episodes(workspace):
    """kill -9 of `dvc repro` while the doors evaluation runs: the next `dvc repro` takes the episodes
    finished before the kill from the journal (have/eval/journal.py) and writes the CSV of a run that
    never stopped (wall times aside); the journal is gone afterwards."""
    stage = ["dvc", "repro", "-s", "-f", "evaluate@doors"]
    csv_path = workspace / "reports/eval/episodes_doors.csv"
    journal = csv_path.with_name(csv_path.name + ".journal")
    more = {"evaluate": {"trials": 2, "steps": 3, "max_objects_per_category": {"doors": 0},
                         "policies": {"doors": ["flowbothd_cc", "have", "generator_only", "random"]}}}
    try:
        with params_edited(workspace, more):
            straight = run(stage, workspace)
            assert straight.returncode == 0, straight.stdout + straight.stderr
            expected = _episodes(csv_path)

            def finished_groups() -> int:
                return max(0, len(journal.read_text().splitlines()) - 1) if journal.exists() else 0

            _killed_mid_run(workspace, stage, lambda: finished_groups() >= 2)
            kept = finished_groups()
            assert not csv_path.exists() and kept >= 2
            again = run(stage[:3] + stage[4:], workspace)
            assert again.returncode == 0, again.stdout + again.stderr
            taken = re.search(r"(\d+) of (\d+) episodes taken from", again.stdout)
            assert taken and 0 < int(taken[1]) < int(taken[2]) == len(expected), again.stdout
            assert _episodes(csv_path) == expected
            assert not journal.exists()
    finally:
        restore_committed(workspace)


def stage_run_counts(ws: Path) -> dict[str, int]:
    """stage tag -> number of MLflow runs with it in the workspace's store."""
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=f"sqlite:///{ws / 'mlflow.db'}")
    runs = client.search_runs([client.get_experiment_by_name("have").experiment_id], max_results=5000)
    return dict(Counter(r.data.tags.get("stage") for r in runs))


def test_every_stage_logged_one_mlflow_run(workspace):
    from mlflow.tracking import MlflowClient

    counts = json.loads((workspace / "first_repro_runs.json").read_text())
    variants = yaml.safe_load((workspace / "params.yaml").read_text())["verifier"]["variants"]
    expected = all_stages(workspace) | {f"train_verifier@{t}-{v}" for t in ("fullset", "heldout", "doors")
                                        for v in variants} | {"train_verifier@uneven-have"}
    # exactly one run per stage and per verifier variant (the pick-up task trains HAVE only), no other
    assert counts == {s: 1 for s in expected}
    client = MlflowClient(tracking_uri=f"sqlite:///{workspace / 'mlflow.db'}")
    runs = client.search_runs([client.get_experiment_by_name("have").experiment_id])
    theory = next(r for r in runs if r.data.tags["stage"] == "theory")
    assert theory.data.params["theory.trials"] in {"300", "200", "250"}
    assert "wall_time_s" in theory.data.metrics and theory.data.tags.get("git_commit")
    # a worked example's inputs are params, its results metrics
    assert theory.data.params["example1_p_g"] == "0.2" and "example1_p_g" not in theory.data.metrics
    assert "example1_closed_form" in theory.data.metrics
