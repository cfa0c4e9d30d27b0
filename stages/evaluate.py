"""Stage `evaluate@{task}`: every configured policy in closed loop on the task's evaluation objects.

For each policy of ``evaluate.policies[task]``, each object of the task's ``evaluate.split``
(at most ``evaluate.max_objects_per_category[task]`` per category, the first by id), each movable
target joint and each of ``evaluate.trials`` trials: one episode of at most ``evaluate.steps``
steps from fully closed, on the fixed evaluation camera, N = ``verifier.samples`` proposals per
decision after step 0 (have.eval.rollout, run through the executor). Writes the per-episode CSV,
``metrics/eval_<task>.json`` (have.eval.metrics: failure rate AVG_c / AVG_s and per category,
steps to open, normalized distance, 95% bootstrap intervals over objects, decision times) and a
figure of failure rate and steps to open per policy.
"""

import argparse
import csv
import io
from pathlib import Path

from have.config import load_params
from have.eval.metrics import summarize
from have.eval.policies import POLICY_GROUPS, POLICY_LABELS, PolicyConfig
from have.eval.rollout import build_specs, run_episodes, select_objects
from have.io import atomic_path, write_json, write_text
from have.sim.index import load_index
from have.tracking import stage_run

# Per-episode CSV: the columns the issue asks for, then the episode's identity and step outcomes.
CSV_COLUMNS = ("policy", "object", "category", "joint", "trial", "success", "steps", "steps_to_open",
               "final_opened_fraction", "normalized_distance", "generator_s", "verifier_s", "decision_s",
               "label", "group", "kind", "seed", "reasons")


def episodes_csv(records: list[dict]) -> str:
    """CSV text of the episode records (steps_to_open empty when never opened; reasons as
    ``reason:count`` separated by spaces)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CSV_COLUMNS, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in records:
        row = dict(r)
        row["steps_to_open"] = "" if r["steps_to_open"] is None else r["steps_to_open"]
        row["reasons"] = " ".join(f"{k}:{v}" for k, v in r["reasons"].items())
        w.writerow(row)
    return buf.getvalue()


def failure_figure(metrics: dict, path: Path) -> None:
    """Bars per policy: failure rate AVG_c and mean steps to open, with their 95% intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    names = metrics["policy_order"]
    pol = metrics["policies"]
    x = np.arange(len(names))
    fig, axes = plt.subplots(1, 2, figsize=(max(7.0, 0.55 * len(names) + 3), 4.2))
    panels = (("failure rate (AVG$_c$)", lambda m: (m["failure_rate"]["avg_c"], m["failure_rate"]["avg_c_ci"])),
              (f"mean steps to open (never: {metrics['steps'] + 1})",
               lambda m: (m["steps_to_open"]["mean"], m["steps_to_open"]["ci"])))
    for ax, (title, get) in zip(axes, panels):
        vals = [get(pol[n]) for n in names]
        y = np.array([v for v, _ in vals])
        err = np.array([[v - ci[0], ci[1] - v] for v, ci in vals]).T.clip(min=0)
        ax.bar(x, y, yerr=err, capsize=3, color="tab:blue")
        ax.set_xticks(x, [pol[n]["label"] for n in names], rotation=60, ha="right", fontsize=7)
        ax.set_title(title, fontsize=10)
    axes[0].set_ylim(0, 1)
    fig.suptitle(f"{metrics['task']}: {metrics['trials']} trial(s), {metrics['steps']} steps, N = {metrics['samples']} "
                 "(whiskers: 95% bootstrap over objects)", fontsize=9)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--task", required=True, help="fullset, heldout or doors")
    ap.add_argument("--assets", type=Path, required=True, help="asset folder (index.json)")
    ap.add_argument("--models", type=Path, required=True, help="root of the trained checkpoints")
    ap.add_argument("--episodes", type=Path, required=True, help="per-episode CSV to write")
    ap.add_argument("--metrics", type=Path, required=True, help="JSON metrics file")
    ap.add_argument("--figures", type=Path, required=True, help="folder for the figures")
    args = ap.parse_args(argv)

    params = load_params()
    ev = params.evaluate
    stage = f"evaluate@{args.task}"
    with stage_run(stage, {"verifier": {"samples": params.verifier.samples}, "env": params.env,
                           "evaluate": ev, "task": args.task}) as run:
        index = load_index(args.assets)
        objects = select_objects(index.split(args.task, ev.split), ev.objects_per_category(args.task))
        cfg = PolicyConfig(samples=params.verifier.samples, top_k=params.env.top_k, params=ev.policy)
        specs = build_specs(ev.policies_for(args.task), objects, ev.trials, cfg)
        print(f"[{stage}] {len(ev.policies_for(args.task))} policies x {len(objects)} objects "
              f"({sum(len(o.joints) for o in objects)} joints) x {ev.trials} trials = {len(specs)} episodes",
              flush=True)
        records = run_episodes(specs, env_cfg=params.env, models_root=args.models, task=args.task, steps=ev.steps,
                               seed=ev.seed, executor=params.executor, device=ev.policy.device, desc=stage)
        metrics = summarize(records, task=args.task, steps=ev.steps, trials=ev.trials,
                            samples=params.verifier.samples, labels=POLICY_LABELS, groups=POLICY_GROUPS,
                            resamples=ev.bootstrap, seed=ev.seed, wall_time_s=run.elapsed)
        write_text(args.episodes, episodes_csv(records))
        write_json(args.metrics, metrics)
        args.figures.mkdir(parents=True, exist_ok=True)
        failure_figure(metrics, args.figures / "failure_rate.png")

        flat = {"wall_time_s": metrics["wall_time_s"]}
        for name, m in metrics["policies"].items():
            flat.update({f"{name}.failure_avg_c": m["failure_rate"]["avg_c"],
                         f"{name}.failure_avg_s": m["failure_rate"]["avg_s"],
                         f"{name}.steps_to_open": m["steps_to_open"]["mean"],
                         f"{name}.normalized_distance": m["normalized_distance"]["mean"],
                         f"{name}.decision_s": m["decision_s"]["total"]})
        run.log_metrics(flat)
        run.log_artifact(args.metrics)
        run.log_artifact(args.episodes)
        run.log_artifact(args.figures)
        print(f"[{stage}] {'policy':<26} {'AVG_c':>6} {'AVG_s':>6} {'to open':>7} {'dist':>5} {'s/dec':>6}")
        for name in metrics["policy_order"]:
            m = metrics["policies"][name]
            print(f"[{stage}] {name:<26} {m['failure_rate']['avg_c']:6.3f} {m['failure_rate']['avg_s']:6.3f} "
                  f"{m['steps_to_open']['mean']:7.2f} {m['normalized_distance']['mean']:5.2f} "
                  f"{m['decision_s']['total']:6.3f}")
        print(f"[{stage}] {len(records)} episodes in {run.elapsed:.1f} s", flush=True)


if __name__ == "__main__":
    main()
