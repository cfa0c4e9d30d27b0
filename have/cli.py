"""The ``have`` console script.

    have [--version] [--debug] COMMAND ...
    have rollout --object PATH_OR_ID [--policy NAME] [--steps 30] [--seed 0] [--trial 0] [--json]
                 [--video FILE.gif]
                 [--joint NAME] [--index PATH] [--viewpoint fixed|random] [--params params.yaml]
                 [--models models] [--task fullset] [--checkpoint KIND=PATH ...] [--samples N]
                 [--device auto|cpu|cuda] [--threads 1]
    have policies
    have render  --object PATH_OR_ID --out FILE.png [--joint NAME] [--seed 0] [--index PATH]
                 [--viewpoint fixed|random] [--opened FRACTION] [--params params.yaml]
    have valid-rate [--variant NAME ...] [--task doors] [--models models] [--assets data/assets]
                 [--split test] [--params params.yaml] [--device auto|cpu|cuda] [--threads 1] [--json]
    have evaluate-objects PATH [PATH ...] --out DIR [--task fullset] [--policy NAME ...] [--models models]
                 [--trials 1] [--parts WORD ...] [--params params.yaml]

PATH_OR_ID is a URDF file, a PartNet-Mobility folder (with ``mobility.urdf``) or an object id of
the asset index (``--index``, by default ./data/assets when it exists). ``--policy`` is any name of have.eval.policies.POLICY_NAMES
(``have policies`` lists them): learned policies load the pipeline's trained checkpoints of
``--task`` under ``--models`` (have.eval.model_store.ModelStore), ``--checkpoint KIND=PATH`` replaces
one (KIND: generator, cond_generator, flowbot3d, verifier, verifier:<variant>). Episodes run
through have.eval.rollout.run_episode with the evaluation's seeds (episode_seed(seed, object,
joint, trial)), so ``--seed S --trial T`` replays the evaluate stage's episode of that trial.
The params file (``--params``, else ./params.yaml when present, else built-in defaults) gives
``env:``, ``verifier.samples`` (the default of ``--samples``; DEFAULT_SAMPLES without a file) and
``evaluate.policy``. ``have rollout`` prints each step as it runs (the chosen action, the verifier's
top scores, contact and outcome, opened fraction); ``--video`` writes it as a GIF. A bad object,
joint, policy setting or a missing checkpoint prints one line on stderr and exits with 2
(``--debug`` or ``HAVE_DEBUG=1``: the full traceback instead).

``have valid-rate`` computes the failure-history valid rate (paper App. E.1) that the analysis
stage computes for HAVE, for every trained verifier variant of ``--task`` (or the ``--variant``
ones), with the ``analysis:`` and ``env:`` params of the params file: after a doors-only
``dvc exp run``, whose ``analysis`` stage would retrain the other tasks' verifiers first.

``have evaluate-objects`` runs a task's trained policies, the GT oracle first as the reference row,
on objects outside the pipeline (PartNet-Mobility roots or folders, URDF files, asset indexes) and
writes the evaluation's CSV, metrics and tables (have.reporting.external_eval; docs/partnet.md).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from have.hier.config import HIER_POLICIES, HIER_TASKS
from have.parsing import TASKS

EXIT_USER_ERROR = 2
DEFAULT_SAMPLES = {"fullset": 10, "heldout": 10, "doors": 10, "uneven": 10}  # --samples without a params file
#   (params.yaml verifier.samples; a test keeps them equal)
CHECKPOINT_KINDS = ("generator", "cond_generator", "flowbot3d", "verifier", "verifier:<variant>")


class UserError(Exception):
    """A problem with what the user asked for; reported without a traceback."""


def _policy_names() -> tuple[str, ...]:
    # imported on use: the registry imports torch, which `have render` does not need
    from have.eval.policies import POLICY_NAMES

    return POLICY_NAMES


DEFAULT_INDEX = Path("data") / "assets"  # the assets stage's output, used by --index when present
UNEVEN_INDEX = Path("data") / "uneven_assets"  # the uneven_assets stage's output (--task uneven)


def _resolve(path_or_id: str, index: str | None, task: str | None = None, closed: Sequence[str] = ()):
    from have.sim.index import resolve_object

    default = UNEVEN_INDEX if task == "uneven" else DEFAULT_INDEX
    if index is None and (default / "index.json").is_file():
        index = str(default)
    return resolve_object(path_or_id, index_path=index, closed=_parse_closed(closed))


def _parse_closed(items: Sequence[str]) -> dict[str, float]:
    """["JOINT=VALUE", ...] -> {JOINT: VALUE}; a repeated JOINT keeps the last one."""
    out: dict[str, float] = {}
    for item in items:
        joint, sep, value = item.partition("=")
        try:
            out[joint.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep or not joint.strip():
            raise UserError(f"--closed {item!r}: expected JOINT=VALUE with VALUE a number (rad or m)")
    return out


def _params_path(params: str | None) -> Path | None:
    """--params, else ./params.yaml when present, else None (built-in defaults)."""
    if params is not None:
        return Path(params)
    default = Path("params.yaml")
    return default if default.is_file() else None


def _load_params(path: Path | None):
    """The whole params file, validated (None without one)."""
    if path is None:
        return None
    from have.config import ConfigError, load_params

    try:
        return load_params(path)
    except ConfigError as e:
        raise UserError(str(e)) from e


def _env_config(params, task: str | None = None):
    """The environment section of `task` in the loaded params (``env:``; ``uneven.env:`` for the
    pick-up task), or its built-in defaults."""
    from have.sim.articulated import EnvConfig
    from have.uneven.config import UnevenEnvConfig

    if params is not None:
        return params.env_for(task or "fullset")
    return UnevenEnvConfig() if task == "uneven" else EnvConfig()


def _joints(obj, name: str | None) -> list[str]:
    if name is None:
        if not obj.joints:
            raise UserError(f"object {obj.id!r} has no movable joint")
        return [j.name for j in obj.joints]
    return [obj.joint(name).name]  # KeyError listing valid names


def _parse_checkpoints(items: Sequence[str]) -> dict[str, str]:
    """["KIND=PATH", ...] -> {KIND: PATH}; a repeated KIND keeps the last one."""
    out: dict[str, str] = {}
    for item in items:
        kind, sep, path = item.partition("=")
        kind = kind.strip()
        ok = kind in CHECKPOINT_KINDS[:4] or (kind.startswith("verifier:") and len(kind) > len("verifier:"))
        if not sep or not path or not ok:
            raise UserError(f"--checkpoint {item!r}: expected KIND=PATH with KIND one of {', '.join(CHECKPOINT_KINDS)}")
        out[kind] = path
    return out


def _tracking_store(root: str, task: str, overrides: dict[str, str], device: str):
    """A ModelStore that records which checkpoint file each loaded model came from."""
    from have.eval.model_store import ModelStore

    class TrackingStore(ModelStore):
        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            self.used: dict[str, str] = {}  # "generator" | "verifier:<variant>" ... -> file loaded

        def _load(self, key: str, kind: str, load, variant: str = "have"):
            model = load()
            self.used[key] = str(self.path(kind, variant))
            return model

        def generator(self):
            return self._load("generator", "generator", super().generator)

        def cond_generator(self):
            return self._load("cond_generator", "cond_generator", super().cond_generator)

        def flowbot3d(self):
            return self._load("flowbot3d", "flowbot3d", super().flowbot3d)

        def verifier(self, variant: str = "have"):
            return self._load(f"verifier:{variant}", "verifier", lambda: super(TrackingStore, self).verifier(variant),
                              variant)

    return TrackingStore(root, task, overrides=overrides or None, device=device)


class _TimedPolicy:
    """A policy wrapper that keeps each decision's wall time and generator / verifier share."""

    def __init__(self, policy: Any):
        self.policy, self.name = policy, policy.name
        self.times: list[dict[str, float]] = []

    def reset(self, env: Any, seed: int) -> None:
        self.times = []
        self.policy.reset(env, seed)

    def act(self, obs: Any, history: Sequence[Any]):
        t0 = time.perf_counter()
        decision = self.policy.act(obs, history)
        self.times.append({"decision_s": time.perf_counter() - t0, "generator_s": float(decision.generator_s),
                           "verifier_s": float(decision.verifier_s)})
        return decision


class _StepPrinter:
    """Prints each step of an episode as it happens (``have rollout`` without ``--json``)."""

    def __init__(self, joint: str, also: Any = None):
        self.joint, self.also = joint, also  # also: another observer (the video recorder)

    def reset(self, env: Any) -> None:
        state = "at rest" if hasattr(env, "capture_peak") else f"closed, opened {env.obs.opened_fraction:.2f}"
        print(f"  {self.joint}: {state}", flush=True)
        if self.also is not None:
            self.also.reset(env)

    def step(self, t: int, decision: Any, result: Any) -> None:
        pts = np.asarray(decision.points, dtype=np.float64).reshape(-1, 3)
        if len(pts):
            d = np.asarray(decision.dirs, dtype=np.float64).reshape(-1, 3)[0]
            action = f"at ({pts[0][0]:+.2f}, {pts[0][1]:+.2f}, {pts[0][2]:+.2f}) dir ({d[0]:+.2f}, {d[1]:+.2f}, {d[2]:+.2f})"
        else:
            action = "no action"
        scores = decision.info.get("scores") if isinstance(decision.info, dict) else None
        top = ""
        if scores is not None and len(scores):
            best = np.sort(np.asarray(scores, dtype=np.float64))[::-1][:3]
            top = "  scores " + " ".join(f"{v:+.2f}" for v in best)
        contact = "contact" if result.contact else "no contact"
        if hasattr(result, "lift_x"):  # a lift of the pick-up task
            outcome = ("dropped" if result.dropped else "lifted level" if result.success else
                       f"tilted {'+x end up' if result.tilt > 0 else '-x end up'}")
            print(f"    step {t:2d}  lift at x {result.lift_x:+.3f} m{top}  tilt {result.tilt:+.3f} rad, "
                  f"CoM rise {result.rise:+.3f} m: {outcome}", flush=True)
        else:
            print(f"    step {t:2d}  {action}{top}  {contact}, {result.reason}  opened {result.opened_fraction:5.2f}",
                  flush=True)
        if self.also is not None:
            self.also.step(t, decision, result)


def _policy_config(params, samples: int | None, device: str | None, task: str | None = None):
    """PolicyConfig of the run: N from --samples / verifier.samples / 10, top_k and the action
    rule from the task's environment, the evaluate.policy settings when the params file has them,
    --device over their device."""
    import dataclasses

    from have.eval.policies import PolicyConfig, PolicyParams

    evaluate = getattr(params, "evaluate", None)
    pp = getattr(evaluate, "policy", None) or PolicyParams()
    if device is not None:
        pp = dataclasses.replace(pp, device=device)
    if samples is None:
        task = task or "fullset"
        samples = params.verifier.samples_for(task) if params is not None else DEFAULT_SAMPLES[task]
    return PolicyConfig.for_env(int(samples), _env_config(params, task), pp)


# -- rollout --------------------------------------------------------------------------------------
def cmd_rollout(args: argparse.Namespace) -> int:
    from have.envs import make_env
    from have.eval.policies import POLICY_LABELS, build_policy
    from have.eval.rollout import episode_seed, run_episode

    overrides = _parse_checkpoints(args.checkpoint)
    if args.threads > 0:
        import torch

        torch.set_num_threads(args.threads)
    obj = _resolve(args.object, args.index, args.task, args.closed)
    if (obj.source == "uneven") != (args.task == "uneven"):
        raise UserError(f"object {obj.id!r} is {'an uneven object' if obj.source == 'uneven' else 'articulated'}: "
                        f"use --task {'uneven' if obj.source == 'uneven' else 'fullset, heldout or doors'}")
    joints = _joints(obj, args.joint)
    params_path = _params_path(args.params)
    params = _load_params(params_path)
    env_cfg = _env_config(params, args.task)
    cfg = _policy_config(params, args.samples, args.device, args.task)
    if args.steps is None:  # the evaluation's budget of the task
        args.steps = params.evaluate.steps_for(args.task) if params is not None else (5 if args.task == "uneven" else 30)
    store = _tracking_store(args.models, args.task, overrides, cfg.params.device)
    # loads the policy's checkpoints: a missing or unusable one is one error naming the file and its stage
    policy = _TimedPolicy(build_policy(args.policy, store, cfg))
    videos = _video_paths(args.video, joints)
    if not args.json:
        print(f"{obj.id} ({obj.category}), policy {args.policy} ({POLICY_LABELS.get(args.policy, args.policy)}), "
              f"seed {args.seed}, trial {args.trial}, N={cfg.samples}", flush=True)
    episodes = []
    with make_env(env_cfg) as env:
        for name in joints:
            seed = episode_seed(args.seed, obj.id, name, args.trial)
            recorder = None
            if videos:
                from have.eval.video import EpisodeRecorder

                recorder = EpisodeRecorder()
            observer = recorder if args.json else _StepPrinter(name, recorder)
            rec = run_episode(env, policy, obj, name, args.steps, seed, args.viewpoint, trial=args.trial,
                              observer=observer)
            rec["step_times"] = policy.times  # per decision: decision_s, generator_s, verifier_s
            if recorder is not None:
                rec["video"] = str(recorder.write(videos[name]))
                if not args.json:
                    print(f"    wrote {rec['video']}", flush=True)
            episodes.append(rec)
    unused = sorted(k for k in overrides if k not in store.used)
    for k in unused:
        print(f"have rollout: warning: --checkpoint {k}=... is not used by policy {args.policy}", file=sys.stderr)
    report = {
        "object": obj.id,
        "category": obj.category,
        "urdf": str(obj.urdf),
        "policy": args.policy,
        "label": POLICY_LABELS.get(args.policy, args.policy),
        "seed": args.seed,
        "trial": args.trial,
        "max_steps": args.steps,
        "viewpoint": args.viewpoint,
        "samples": cfg.samples,
        "top_k": cfg.top_k,
        "task": args.task,
        "models": str(args.models),
        "params": None if params_path is None else str(params_path),
        "device": str(store.device),
        "checkpoints": dict(sorted(store.used.items())),
        "success_rate": float(np.mean([e["success"] for e in episodes])),
        "episodes": episodes,
    }
    if args.json:
        print(json.dumps(report))
        return 0
    for k, v in report["checkpoints"].items():
        print(f"  {k}: {v}")
    for e in episodes:
        status = "success" if e["success"] else "FAIL"
        print(f"  {e['joint']:24s} {status:7s} steps {e['steps']:2d}  decision {e['decision_s']:.3f} s/step "
              f"(generator {e['generator_s']:.3f}, verifier {e['verifier_s']:.3f})")
    return 0


def _video_paths(video: str | None, joints: Sequence[str]) -> dict[str, Path]:
    """--video FILE.gif -> {joint: path}: the path itself for one joint, FILE_<joint>.gif for several."""
    if video is None:
        return {}
    out = Path(video)
    if out.suffix.lower() != ".gif":
        raise UserError(f"--video must name a .gif file, got {video!r}")
    if out.is_dir():
        raise UserError(f"--video {video!r} is a folder; give a file name such as {out / 'episode.gif'}")
    if len(joints) == 1:
        return {joints[0]: out}
    return {j: out.with_name(f"{out.stem}_{j}{out.suffix}") for j in joints}


def cmd_policies(args: argparse.Namespace) -> int:
    from have.eval.policies import POLICY_GROUPS, POLICY_LABELS, POLICY_NAMES

    for name in POLICY_NAMES:
        print(f"{name:26s} {POLICY_GROUPS.get(name, ''):14s} {POLICY_LABELS.get(name, '')}")
    return 0


# -- check-params ---------------------------------------------------------------------------------
def cmd_check_params(args: argparse.Namespace) -> int:
    """Validate the whole params file (every section, every key, every value), as every stage does."""
    import dataclasses

    from have.config import load_params
    from have.parsing import ConfigError

    try:
        params = load_params(args.params)
    except ConfigError as e:
        raise UserError(f"{args.params}: {e}") from e
    print(f"{args.params}: valid ({len(dataclasses.fields(params))} sections)")
    return 0


# -- plan ----------------------------------------------------------------------------------------
def cmd_plan(args: argparse.Namespace) -> int:
    """have.plan: validate a parameter set and estimate its cost from the committed run."""
    import platform

    from have.config import TASKS, ConfigError, Params, parse, read_yaml
    from functools import partial

    from have.plan import merge_overrides, plan, render, step_seconds

    merged = read_yaml(Path(args.params))
    try:
        run = parse(Params, merged)
    except ConfigError as e:
        raise UserError(f"{args.params}: {e}") from e
    for f in args.overrides:
        over = read_yaml(Path(f))
        if not isinstance(over, dict):
            raise UserError(f"{f}: not a mapping of params.yaml sections")
        merged = merge_overrides(merged, over)
    try:
        new = parse(Params, merged)
    except ConfigError as e:
        raise UserError(f"{args.params} with {', '.join(args.overrides) or 'no overrides'}: {e}") from e
    print(f"{args.params} with {', '.join(args.overrides) or 'no overrides'}: valid", flush=True)
    metrics = Path(args.metrics)
    if not (metrics / "theory.json").is_file():
        raise UserError(f"no stage metrics in {metrics} (the committed run's metrics/ folder)")
    costs = plan(run, new, metrics, TASKS, partial(step_seconds, reps=args.reps),
                 progress=lambda m: print(m, file=sys.stderr, flush=True))
    machine = (f"the run of {metrics} ({args.params}), step times measured now on {platform.processor() or platform.machine()}"
               f" with {os.cpu_count()} cores")
    print(render(costs, args.gpu_speedup, args.hours, machine))
    return 0


# -- seed-sweep, proposal-ranking ---------------------------------------------------------------
def cmd_seed_sweep(args: argparse.Namespace) -> int:
    """have.eval.seed_sweep: train one verifier variant per seed on a task's data, measure each."""
    import torch

    from have.config import load_params
    from have.eval.seed_sweep import markdown_table, sweep
    from have.io import write_json

    if len(set(args.seeds)) != len(args.seeds):
        raise UserError(f"--seeds lists a seed twice: {args.seeds}")
    data = Path(args.data or Path("data/datasets/verifier") / args.task)
    if not data.is_dir():
        raise UserError(f"no verifier shards at {data} (run `dvc repro dataset_verifier@{args.task}` or give --data)")
    torch.set_num_threads(1)
    params = load_params(args.params)
    out = Path(args.out)
    result = sweep(params, args.task, args.variant, args.seeds, data,
                   Path(args.assets) if args.task == "doors" else None, out)
    write_json(out / "seed_sweep.json", result)
    print(markdown_table(result, args.valid_min, args.accuracy_min))
    print(f"wrote {out / 'seed_sweep.json'}")
    return 0


def cmd_hier_train(args: argparse.Namespace) -> int:
    """have.train.hier_train: the sub-goal generator and verifier of one robosuite task, per training seed."""
    from have.config import load_params
    from have.io import write_json
    from have.train.hier_train import train_seeds

    demos = Path(args.demos or Path("data/hier/demos") / f"{args.task}.hdf5")
    if not demos.is_file():
        raise UserError(f"no demo file at {demos} (run `dvc repro hier_demos@{args.task}` or give --demos)")
    params = load_params(args.params)
    result = train_seeds(params.hier, args.task, demos, args.out, params.executor)
    write_json(Path(args.out) / "train.json", result)
    for s, r in result.items():
        e = r["subgoal_error"]
        print(f"seed {s}: generator val mse {r['generator']['val_mse']:.4f}, verifier val accuracy "
              f"{r['verifier']['val_accuracy']:.3f}; validation sub-goals {100 * e['mean']:.1f} cm off "
              f"(best of {e['samples']} {100 * e['best']:.1f}, standing still {100 * e['standing_still']:.1f})")
    print(f"wrote {Path(args.out) / 'train.json'}")
    return 0


class _SubgoalPrinter:
    """have.eval.hier_eval.HierObserver of ``have rollout --task <robosuite task>``: one line per sub-goal."""

    def __init__(self, recorder=None):
        self.recorder = recorder

    def on_step(self, env) -> None:
        if self.recorder is not None:
            self.recorder.on_step(env)

    def on_decision(self, k: int, scores: list[float], chosen: int) -> None:
        if self.recorder is not None:
            self.recorder.on_decision(k, scores, chosen)
        pick = (f"verifier score {scores[chosen]:+.3f} (best of {len(scores)}: "
                + " ".join(f"{x:+.2f}" for x in scores) + ")") if scores else "one sample, not scored"
        print(f"  sub-goal {k + 1}: {pick}", end="", flush=True)

    def on_outcome(self, k: int, steps: int, success: bool) -> None:
        if self.recorder is not None:
            self.recorder.on_outcome(k, steps, success)
        print(f"; control step {steps}; " + ("success" if success else "not done"), flush=True)


def cmd_hier_rollout(args: argparse.Namespace) -> int:
    """One episode of a hierarchical policy on a robosuite task (have.eval.hier_eval)."""
    import dataclasses
    import json

    from have.config import load_params

    if args.video:  # MuJoCo picks its GL backend at import: before anything imports it
        from have.eval.hier_video import HierRecorder, renderer_problem, use_offscreen_gl

        use_offscreen_gl()
        if (problem := renderer_problem()) is not None:
            raise UserError(problem)
    from have.eval.hier_eval import ORACLE_SEED, HierEpisodeJob, model_path, run_hier_episode

    params = load_params(_params_path(args.params) or "params.yaml")
    h = params.hier
    ev = dataclasses.replace(h.eval, **{k: v for k, v in (("samples", args.samples), ("max_steps", args.steps))
                                        if v is not None})
    oracle = args.policy == "oracle_subgoals"
    models = "" if oracle else model_path(Path(args.models) / "hier" / args.task, args.seed)
    if not oracle and not Path(models).is_file():
        raise UserError(f"no models of training seed {args.seed} at {models} (`dvc repro hier_train@{args.task}`, "
                        f"or --models <root holding hier/{args.task}/seed_<s>/models.pt>)")
    job = HierEpisodeJob(args.task, args.policy, ORACLE_SEED if oracle else args.seed, args.trial, models, h.demos, ev)
    recorder = HierRecorder() if args.video else None
    if not args.json:
        print(f"{args.task}, policy {args.policy}, initial state {args.trial}, "
              + ("" if oracle else f"training seed {args.seed}, ")
              + f"N={ev.samples_for(args.policy)}",
              flush=True)
    rec = run_hier_episode(job, recorder if args.json else _SubgoalPrinter(recorder))
    if recorder is not None:
        rec["video"] = str(recorder.write(args.video))
    if args.json:
        print(json.dumps(rec))
    else:
        print(f"{'success' if rec['success'] else 'failure'} after {rec['decisions']} sub-goals, {rec['steps']} control steps"
              + (f"; wrote {rec['video']}" if recorder is not None else ""), flush=True)
    return 0


def cmd_hier_eval(args: argparse.Namespace) -> int:
    """have.eval.hier_eval: TAX3D against TAX3D + Verifier in closed loop on one robosuite task."""
    import dataclasses

    from have.config import load_params
    from have.eval.hier_eval import evaluate
    from have.io import write_json

    params = load_params(args.params)
    h = params.hier
    if args.episodes is not None:
        h = dataclasses.replace(h, eval=dataclasses.replace(h.eval, episodes=args.episodes))
    rows, summary = evaluate(h, args.task, args.models, params.executor)
    write_json(args.out, {"task": args.task, **summary, "episodes": rows})
    for p, v in summary["policies"].items():
        print(f"{p}: success {v['mean']:.2f} +- {v['std']:.2f} over seeds {list(v['per_seed'])} ({v['episodes']} episodes)")
    print(f"wrote {args.out}")
    return 0


def cmd_proposal_ranking(args: argparse.Namespace) -> int:
    """have.eval.proposal_ranking: collect Generator-Only decisions, or rank a verifier on them."""
    import json
    import pickle

    import torch

    from have.config import load_params
    from have.eval.proposal_ranking import collect_for_task, rank_for_task

    torch.set_num_threads(1)
    params = load_params(args.params)
    if args.action == "collect":
        decisions = collect_for_task(params, args.task, args.steps, args.assets, args.models)
        Path(args.out).write_bytes(pickle.dumps(decisions))
        print(f"{len(decisions)} decisions -> {args.out}")
        return 0
    decisions = pickle.loads(Path(args.decisions).read_bytes())
    print(json.dumps(rank_for_task(params, decisions, args.models, args.task, args.variant), indent=1))
    return 0


def cmd_publish_results(args: argparse.Namespace) -> int:
    """have.reporting.publish: the figures and compiled tables of a finished run into docs/results."""
    from have.reporting.publish import publish

    written = publish(Path(args.reports), Path(args.metrics), Path(args.out), args.max_width)
    print(f"wrote {len(written)} files to {args.out}: {', '.join(written)}")
    return 0


# -- render ---------------------------------------------------------------------------------------
def cmd_render(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from have.sim.articulated import ArticulatedEnv

    if not 0.0 <= args.opened <= 1.0:
        raise UserError(f"--opened must be in [0, 1] (a fraction of the joint's range), got {args.opened}")
    out = Path(args.out)
    if out.is_dir() or args.out.endswith(("/", "\\")):
        raise UserError(f"--out {args.out!r} is a folder; give a file name such as {out / 'render.png'}")
    if out.suffix.lower() != ".png":
        raise UserError(f"--out must name a .png file, got {args.out!r}")
    obj = _resolve(args.object, args.index, closed=args.closed)
    cfg = _env_config(_load_params(_params_path(args.params)))
    names = _joints(obj, args.joint)
    fig = plt.figure(figsize=(5.5 * len(names), 5.5))
    with ArticulatedEnv(cfg) as env:
        for k, name in enumerate(names):
            obs = env.reset(obj, name, seed=args.seed, viewpoint=args.viewpoint,
                            start_fraction=args.opened)
            flow = env.gt_flow()
            action = env.gt_action()
            ax = fig.add_subplot(1, len(names), k + 1, projection="3d")
            _draw_flow(ax, obs, flow, action, env)
            ji = env.joint
            ax.set_title(f"{obj.id} ({obj.category})\n{name} [{ji.kind}], opened "
                         f"{obs.opened_fraction:.2f}, GT 3DAF", fontsize=9)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    print(f"wrote {out}")
    return 0


def _draw_flow(ax, obs, flow: np.ndarray, action, env) -> None:
    """3D scatter of the cloud (part in blue) with GT 3DAF arrows on the part; GT point in red."""
    pts = obs.points
    part = obs.part_mask
    ax.scatter(*pts[~part].T, s=2, c="0.6", depthshade=False)
    ax.scatter(*pts[part].T, s=3, c="tab:blue", depthshade=False)
    extent = float(np.ptp(pts, axis=0).max()) if len(pts) else 1.0
    idx = np.flatnonzero(part & (np.linalg.norm(flow, axis=1) > 0))
    if idx.size > 120:  # a readable number of arrows
        idx = idx[np.linspace(0, idx.size - 1, 120).astype(int)]
    if idx.size:
        ax.quiver(*pts[idx].T, *flow[idx].T, length=0.15 * extent, color="tab:orange",
                  linewidth=0.8, arrow_length_ratio=0.3)
    if action is not None:
        g, d = action
        ax.scatter(*g, s=40, c="red", marker="*")
        ax.quiver(*g, *d, length=0.25 * extent, color="red", linewidth=2)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    mid, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 1e-3)
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")
    # Look from beside and below the camera: flow along the camera axis would otherwise read as dots.
    d = obs.eye - obs.target
    elev = float(np.degrees(np.arcsin(d[2] / np.linalg.norm(d))))
    ax.view_init(elev=min(elev, 25.0), azim=float(np.degrees(np.arctan2(d[1], d[0]))) - 40.0)


# -- evaluate-objects -----------------------------------------------------------------------------
def cmd_evaluate_objects(args: argparse.Namespace) -> int:
    """have.reporting.external_eval: a task's trained policies on the user's own objects."""
    from have.config import load_params
    from have.eval.policies import POLICY_LABELS
    from have.reporting.external_eval import collect_objects, evaluate_objects

    params = load_params(args.params)
    names = _policy_names()
    policies = args.policy or ["generator_only", "have"]
    bad = [p for p in policies if p not in names]
    if bad:
        raise UserError(f"unknown policy {', '.join(map(repr, bad))}; valid policies: {', '.join(names)}")
    if args.trials < 1:
        raise UserError("--trials must be >= 1")
    parts = params.assets.partnet_parts if args.parts is None else args.parts
    objects = collect_objects(args.objects, parts)
    print(f"{len(objects)} objects ({sum(len(o.joints) for o in objects)} joints), policies "
          f"{', '.join(['oracle'] + [p for p in policies if p != 'oracle'])}, {args.task} models under {args.models}",
          flush=True)
    m = evaluate_objects(objects, params, args.task, Path(args.models), policies, args.trials, Path(args.out))
    for p in m["policy_order"]:
        r = m["policies"][p]
        print(f"  {POLICY_LABELS.get(p, p):<34} failure AVG_c {r['failure_rate']['avg_c']:.3f}  "
              f"steps to open {r['steps_to_open']['mean']:.2f}")
    print(f"wrote {args.out}/: episodes.csv, metrics.json, table.tex, failure_rate.png")
    return 0


# -- valid-rate -----------------------------------------------------------------------------------
def cmd_valid_rate(args: argparse.Namespace) -> int:
    import torch

    from have.eval.analysis_valid import FAILED_STEPS, analysis_door_actions, store_valid_rate
    from have.eval.model_store import ModelStore
    from have.models.verifier import PRESETS
    from have.sim.index import load_index

    bad = [v for v in args.variant if v not in PRESETS]
    if bad:
        raise UserError(f"unknown verifier variant(s) {', '.join(bad)}; valid: {', '.join(PRESETS)}")
    params_path = _params_path(args.params)
    if params_path is None:
        raise UserError("no params file: give --params (its analysis: section sets the draws)")
    params = _load_params(params_path)
    cfg = params.analysis
    if args.threads > 0:
        torch.set_num_threads(args.threads)
    store = ModelStore(args.models, args.task, device=args.device or params.evaluate.policy.device)
    variants = args.variant or [v for v in PRESETS if store.path("verifier", v).is_file()]
    if not variants:
        raise UserError(f"no trained verifier under {Path(args.models) / 'verifier' / args.task} "
                        f"(run `dvc repro train_verifier@{args.task}`, or give --models / --task)")
    objects = load_index(args.assets).split("doors", args.split)
    doors = analysis_door_actions(objects, params.env, cfg)
    out = {}
    for v in variants:
        r = store_valid_rate(store, v, doors, cfg)
        out[v] = {"rows": r["rows"], "trials": r["trials"]}
    report = {"task": args.task, "models": str(args.models), "split": args.split, "params": str(params_path),
              "geometries": [d.geometry for d in doors], "variants": out}
    if args.json:
        print(json.dumps(report))
        return 0
    print(f"valid rate (App. E.1) of the {args.task} verifiers in {args.models}, on the {len(doors)} handle-less "
          f"door geometries of the doors {args.split} split")
    print(f"{'variant':22s}" + "".join(f"{f'{n} failed':>10s}" for n in FAILED_STEPS) + "  trials")
    for v, r in out.items():
        rates = [r["rows"][str(n)] for n in FAILED_STEPS]  # None: no history of that length (fewer modes)
        cells = "".join(f"{'-' if x is None else f'{100 * x:.1f} %':>10s}" for x in rates)
        print(f"{v:22s}{cells}  {'/'.join(str(r['trials'][str(n)]) for n in FAILED_STEPS)}")
    return 0


# -- parser ---------------------------------------------------------------------------------------
def _object_args(p: argparse.ArgumentParser, required: bool = True) -> None:
    p.add_argument("--object", required=required, metavar="PATH_OR_ID",
                   help="URDF file, PartNet-Mobility folder, or object id in --index"
                        + ("" if required else " (articulated and pick-up tasks)"))
    p.add_argument("--joint", default=None, help="target joint (default: every movable joint)")
    p.add_argument("--closed", action="append", default=[], metavar="JOINT=VALUE",
                   help="the joint's closed value (rad or m) instead of the loader's: the value of its range "
                        "nearest 0, the pose PartNet-Mobility models parts in; repeatable")
    p.add_argument("--index", default=None,
                   help=f"asset index.json (or its folder) for ids (default: ./{DEFAULT_INDEX.as_posix()} when present)")
    p.add_argument("--seed", type=int, default=0, help="episode seed (viewpoint, subsampling)")
    p.add_argument("--viewpoint", choices=("fixed", "random"), default="fixed",
                   help="camera: the fixed eval view or a random data view")
    p.add_argument("--params", default=None,
                   help="params file (env:, verifier.samples, evaluate.policy); default ./params.yaml if present")


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("have")
    except PackageNotFoundError:  # a source tree that was not pip-installed
        return "unknown (not installed)"


class _HelpFormatter(argparse.HelpFormatter):
    """Appends "(default: X)" to an option's help unless it names its default itself or has none."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        none = action.default is None or action.default is False or action.default == [] or action.default == argparse.SUPPRESS
        if "default" in text or none or not action.option_strings:
            return text
        return f"{text} (default: %(default)s)"


def build_parser() -> argparse.ArgumentParser:
    fmt = _HelpFormatter
    parser = argparse.ArgumentParser(prog="have", description="HAVE pipeline tools", formatter_class=fmt)
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    parser.add_argument("--debug", action="store_true",
                        help="show the full traceback of an error (also: environment variable HAVE_DEBUG=1)")
    sub = parser.add_subparsers(dest="command", required=True)

    r = sub.add_parser("rollout", formatter_class=fmt, help="run a policy on an object, print each step as it happens")
    _object_args(r, required=False)
    r.add_argument("--policy", default=None,
                   help="policy to run: any evaluation policy (`have policies` lists them), e.g. have, "
                        "generator_only, classifier_guidance; oracle (the default) and random need no models. "
                        f"Robosuite tasks: {', '.join(HIER_POLICIES)} (default tax3d_verifier)")
    r.add_argument("--trial", type=int, default=0, help="trial number (a different episode seed)")
    r.add_argument("--steps", type=int, default=None,
                   help="maximum steps per joint (default: the task's evaluate.steps; 30, or 5 for --task uneven)")
    r.add_argument("--models", default="models", help="root of the trained checkpoints (the pipeline's models/)")
    r.add_argument("--task", choices=TASKS + HIER_TASKS, default="fullset",
                   help="whose checkpoints to load; a robosuite task (docs/hierarchical.md) runs one episode of "
                        "it: --trial picks the initial state, --seed the training seed's models")
    r.add_argument("--checkpoint", action="append", default=[], metavar="KIND=PATH",
                   help=f"use this checkpoint file for KIND ({', '.join(CHECKPOINT_KINDS)}); repeatable")
    r.add_argument("--samples", type=int, default=None,
                   help="N proposals per decision (default: params verifier.samples of --task; without a params file "
                        + ", ".join(f"{t} {n}" for t, n in DEFAULT_SAMPLES.items()) + ")")
    r.add_argument("--device", choices=("auto", "cpu", "cuda"), default=None,
                   help="where the models run (default: evaluate.policy.device, else auto)")
    r.add_argument("--threads", type=int, default=1,
                   help="torch threads (default 1: small models on shared cores; 0 = torch's default)")
    r.add_argument("--json", action="store_true", help="print one JSON object (at the end, no per-step lines)")
    r.add_argument("--video", default=None, metavar="FILE.gif",
                   help="write the episode from its camera with each chosen pull drawn (several joints: "
                        "FILE_<joint>.gif); robosuite tasks: MuJoCo's offscreen renderer, the chosen sub-goal's score "
                        "on each frame")
    r.set_defaults(func=cmd_rollout)

    lp = sub.add_parser("policies", formatter_class=fmt, help="list the policy names --policy accepts")
    lp.set_defaults(func=cmd_policies)

    cp = sub.add_parser("check-params", formatter_class=fmt,
                        help="validate the whole params file (the first stage of every dvc repro runs it)")
    cp.add_argument("--params", default="params.yaml", help="params file")
    cp.set_defaults(func=cmd_check_params)

    d = sub.add_parser("render", formatter_class=fmt, help="draw the point cloud and its GT 3DAF to a PNG")
    _object_args(d)
    d.add_argument("--out", required=True, help="output PNG path")
    d.add_argument("--opened", type=float, default=0.0,
                   help="render at this opened fraction of the target joint (0 closed, 1 open)")
    d.set_defaults(func=cmd_render)

    pl = sub.add_parser("plan", formatter_class=fmt,
                        help="validate a parameter set (params + override files) and estimate its CPU / GPU hours "
                             "per stage from the committed run's stage times (docs/paper_scale.md, \"What it costs\")")
    pl.add_argument("--params", default="params.yaml", help="the params of the run whose metrics are given")
    pl.add_argument("--overrides", nargs="*", default=[], help="YAML files merged over --params, in order "
                                                                "(e.g. docs/paper_scale.yaml)")
    pl.add_argument("--metrics", default="metrics", help="that run's metrics folder")
    pl.add_argument("--gpu-speedup", type=float, default=30.0,
                    help="assumed speed of one GPU over one core here, per training step (not measured)")
    pl.add_argument("--hours", type=float, default=24.0, help="the wall-time goal the Ray worker count is sized for")
    pl.add_argument("--reps", type=int, default=2, help="timed repetitions of each model step (best of)")
    pl.set_defaults(func=cmd_plan)

    ss = sub.add_parser("seed-sweep", formatter_class=fmt,
                        help="train a verifier variant once per seed on a task's data and measure each "
                             "(docs/design.md, \"Doors defaults\")")
    ss.add_argument("--task", choices=TASKS, default="doors", help="whose verifier data to train on")
    ss.add_argument("--variant", default="have", help="verifier variant")
    ss.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4], help="training seeds (verifier.train.seed)")
    ss.add_argument("--params", default="params.yaml", help="params file")
    ss.add_argument("--data", default=None, help="verifier shard folder (default: data/datasets/verifier/<task>)")
    ss.add_argument("--assets", default="data/assets", help="asset folder of the doors task (the valid rate)")
    ss.add_argument("--out", required=True, help="folder for the trainings and seed_sweep.json")
    ss.add_argument("--valid-min", type=float, default=0.95, help="valid-rate requirement to count seeds against")
    ss.add_argument("--accuracy-min", type=float, default=0.8, help="accuracy requirement to count seeds against")
    ss.set_defaults(func=cmd_seed_sweep)

    ht = sub.add_parser("hier-train", formatter_class=fmt,
                        help="train the sub-goal generator, verifier and DP3-like low level of a robosuite task, once per "
                             "hier.train.seeds (the stage hier_train@<task> does it in the DAG; docs/hierarchical.md)")
    ht.add_argument("--task", choices=HIER_TASKS, required=True, help="hierarchical task")
    ht.add_argument("--demos", default=None, help="demo file (default: data/hier/demos/<task>.hdf5)")
    ht.add_argument("--params", default="params.yaml", help="params file")
    ht.add_argument("--out", required=True, help="folder: seed_<s>/models.pt, history CSVs, train.json")
    ht.set_defaults(func=cmd_hier_train)
    he = sub.add_parser("hier-eval", formatter_class=fmt,
                        help="TAX3D against TAX3D + Verifier in closed loop with the goal-reaching low level")
    he.add_argument("--task", choices=HIER_TASKS, required=True, help="hierarchical task")
    he.add_argument("--models", required=True, help="the folder `have hier-train --out` wrote")
    he.add_argument("--params", default="params.yaml", help="params file")
    he.add_argument("--episodes", type=int, default=None, help="episodes per (policy, seed) (default: hier.eval.episodes)")
    he.add_argument("--out", required=True, help="JSON: the summary and one row per episode")
    he.set_defaults(func=cmd_hier_eval)

    pr = sub.add_parser("proposal-ranking", formatter_class=fmt,
                        help="what a verifier picks among the generator's proposals on one fixed decision set")
    pr_sub = pr.add_subparsers(dest="action", required=True)
    c = pr_sub.add_parser("collect", formatter_class=fmt,
                          help="run Generator-Only episodes and simulate N proposals per decision")
    c.add_argument("--task", choices=TASKS, default="fullset", help="whose objects and generator")
    c.add_argument("--steps", type=int, default=12, help="steps per episode")
    c.add_argument("--assets", default="data/assets", help="asset folder")
    c.add_argument("--models", default="models", help="whose generator proposes")
    c.add_argument("--out", required=True, help="pickle of the decisions")
    rk = pr_sub.add_parser("rank", formatter_class=fmt, help="score a verifier on collected decisions")
    rk.add_argument("--decisions", required=True, help="pickle written by collect")
    rk.add_argument("--models", default="models", help="whose verifier scores")
    rk.add_argument("--task", choices=TASKS, default="fullset", help="whose verifier")
    rk.add_argument("--variant", default="have", help="verifier variant")
    for q in (c, rk):
        q.add_argument("--params", default="params.yaml", help="params file")
    pr.set_defaults(func=cmd_proposal_ranking)

    pub = sub.add_parser("publish-results", formatter_class=fmt,
                         help="copy a finished run's headline figures and compiled tables into docs/results")
    pub.add_argument("--reports", default="reports", help="the run's reports folder")
    pub.add_argument("--metrics", default="metrics/summary.json", help="the run's headline numbers")
    pub.add_argument("--out", default="docs/results", help="snapshot folder (replaced as a whole)")
    pub.add_argument("--max-width", type=int, default=900, help="figures wider than this are downscaled (px)")
    pub.set_defaults(func=cmd_publish_results)

    eo = sub.add_parser("evaluate-objects", formatter_class=fmt,
                        help="a task's trained policies on your own objects, into the evaluation's tables")
    eo.add_argument("objects", nargs="+", help="PartNet-Mobility root or folder, URDF file, or asset index (or its folder)")
    eo.add_argument("--task", choices=[t for t in TASKS if t != "uneven"], default="fullset", help="whose models and settings")
    eo.add_argument("--policy", action="append", default=[], metavar="NAME",
                    help="policy to evaluate (repeatable; default: generator_only and have; the GT oracle always "
                         "runs as the reference row)")
    eo.add_argument("--models", default="models", help="root of the trained checkpoints (the pipeline's models/)")
    eo.add_argument("--trials", type=int, default=1, help="trials per object and joint")
    eo.add_argument("--parts", nargs="*", default=None, metavar="WORD",
                    help="PartNet part names whose joints are targets (default: assets.partnet_parts)")
    eo.add_argument("--params", default="params.yaml", help="params file (evaluate:, env:, verifier.samples)")
    eo.add_argument("--out", required=True, help="folder for episodes.csv, metrics.json, the tables and the figure")
    eo.set_defaults(func=cmd_evaluate_objects)

    v = sub.add_parser("valid-rate", formatter_class=fmt, help="failure-history valid rate (App. E.1) of trained verifier variants")
    v.add_argument("--variant", action="append", default=[], metavar="NAME",
                   help="verifier variant to score (repeatable; default: every one trained under --models)")
    v.add_argument("--task", choices=TASKS, default="doors", help="whose verifiers to load")
    v.add_argument("--models", default="models", help="root of the trained checkpoints (the pipeline's models/)")
    v.add_argument("--assets", default="data/assets", help="asset index.json (or its folder) holding the doors task")
    v.add_argument("--split", choices=("test", "train"), default="test", help="doors split whose geometries to use")
    v.add_argument("--params", default=None, help="params file (analysis:, env:); default ./params.yaml")
    v.add_argument("--device", choices=("auto", "cpu", "cuda"), default=None,
                   help="where the verifiers run (default: evaluate.policy.device)")
    v.add_argument("--threads", type=int, default=1, help="torch threads (0 = torch's default)")
    v.add_argument("--json", action="store_true", help="print one JSON object")
    v.set_defaults(func=cmd_valid_rate)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "rollout" and args.task in HIER_TASKS:
        args.policy = args.policy or "tax3d_verifier"
        if args.policy not in HIER_POLICIES:
            parser.error(f"unknown policy {args.policy!r} for robosuite task {args.task}; valid: {', '.join(HIER_POLICIES)}")
        if args.object is not None:
            parser.error(f"--object is not used by robosuite task {args.task} (its objects are the task's)")
        args.func = cmd_hier_rollout
    elif args.command == "rollout":
        args.policy = args.policy or "oracle"
        if args.object is None:
            parser.error("the following arguments are required: --object")
        names = _policy_names()
        if args.policy not in names:
            parser.error(f"unknown policy {args.policy!r}; valid policies: {', '.join(names)}")
        if args.steps is not None and args.steps < 1:
            parser.error("--steps must be >= 1")
        if args.samples is not None and args.samples < 1:
            parser.error("--samples must be >= 1")
        if args.trial < 0:
            parser.error("--trial must be >= 0")
    if getattr(args, "threads", 0) < 0:
        parser.error("--threads must be >= 0")
    debug = args.debug or os.environ.get("HAVE_DEBUG", "") not in ("", "0")
    try:
        return args.func(args)
    except (UserError, OSError, ValueError, KeyError) as e:
        if debug:
            raise
        msg = e.args[0] if isinstance(e, KeyError) and e.args else e
        from have.io import CheckpointError

        expected = isinstance(e, (UserError, CheckpointError))  # the user's input, not a bug
        hint = "" if expected else " (have --debug ... shows the traceback)"
        print(f"have {args.command}: error: {msg}{hint}", file=sys.stderr)
        return EXIT_USER_ERROR


if __name__ == "__main__":
    sys.exit(main())
