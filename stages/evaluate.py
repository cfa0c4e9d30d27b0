"""Stage `evaluate@{task}`: every configured policy in closed loop on the task's evaluation objects.

For each policy of ``evaluate.policies[task]``, each object of the task's ``evaluate.split``
(at most ``evaluate.max_objects_per_category[task]`` per category, the first by id), each movable
target joint and each of ``evaluate.trials[task]`` trials: one episode of at most ``evaluate.steps``
steps from fully closed, on the fixed evaluation camera, N = ``verifier.samples`` proposals per
decision after step 0 (``verifier.samples[task]`` when it is per task; have.eval.rollout, run through the executor). Writes the per-episode CSV,
``metrics/eval_<task>.json`` (have.eval.metrics: failure rate AVG_c / AVG_s and per category,
steps to open, normalized distance, 95% bootstrap intervals over objects, decision times) and a
figure of failure rate and steps to open per policy.
"""

import argparse
from pathlib import Path

from have.config import load_params
from have.eval.metrics import summarize
from have.eval.outputs import episodes_csv, group_colours, policy_figure
from have.eval.policies import POLICY_GROUPS, POLICY_LABELS, PolicyConfig
from have.eval.rollout import build_specs, loadable_objects, run_episodes, select_objects
from have.io import write_json, write_text
from have.sim.index import load_index
from have.tracking import stage_run

def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--task", required=True, help="fullset, heldout, doors or uneven")
    ap.add_argument("--assets", type=Path, required=True, help="asset folder (index.json)")
    ap.add_argument("--models", type=Path, required=True, help="root of the trained checkpoints")
    ap.add_argument("--episodes", type=Path, required=True, help="per-episode CSV to write")
    ap.add_argument("--metrics", type=Path, required=True, help="JSON metrics file")
    ap.add_argument("--figures", type=Path, required=True, help="folder for the figures")
    args = ap.parse_args(argv)

    params = load_params()
    ev = params.evaluate
    stage = f"evaluate@{args.task}"
    env_cfg = params.env_for(args.task)
    samples = params.verifier.samples_for(args.task)
    with stage_run(stage, {"verifier": {"samples": samples}, "env": env_cfg,
                           "evaluate": ev, "task": args.task}) as run:
        index = load_index(args.assets)
        cfg = PolicyConfig.for_env(samples, env_cfg, ev.policy)
        policies, splits = ev.policies_for(args.task), ev.splits_for(args.task)
        specs, broken = [], {}
        for split, trials in splits.items():
            objects = select_objects(index.split(args.task, split), ev.objects_per_category(args.task))
            objects, bad = loadable_objects(objects, env_cfg, params.executor, desc=stage)
            for oid, why in bad.items():  # reported and left out: the other objects are still evaluated
                print(f"[{stage}] WARNING: {split} object {oid} is skipped: {why}", flush=True)
            broken.update(bad)
            specs += build_specs(policies, objects, trials, cfg, label=split)
            print(f"[{stage}] {split}: {len(policies)} policies x {len(objects)} objects "
                  f"({sum(len(o.joints) for o in objects)} joints) x {trials} trials", flush=True)
        print(f"[{stage}] {len(specs)} episodes", flush=True)
        steps = ev.steps_for(args.task)
        # finished episodes survive a kill here and are not played again (have.eval.journal)
        journal = args.episodes.with_name(args.episodes.name + ".journal")
        records = run_episodes(specs, env_cfg=env_cfg, models_root=args.models, task=args.task, steps=steps,
                               seed=ev.seed, executor=params.executor, device=ev.policy.device, desc=stage,
                               journal=journal)
        summaries = {split: summarize([r for r in records if r["label"] == split], task=args.task, steps=steps,
                                      trials=trials, samples=samples, labels=POLICY_LABELS,
                                      groups=POLICY_GROUPS, resamples=ev.bootstrap, seed=ev.seed,
                                      wall_time_s=run.elapsed, reference=ev.reference_for(args.task))
                     for split, trials in splits.items()}
        # the evaluation split at the top level (the file every task has), the others under "splits"
        metrics = {**summaries[ev.split], "split": ev.split, "skipped_objects": dict(sorted(broken.items()))}
        if len(splits) > 1:
            metrics["splits"] = {s: m for s, m in summaries.items() if s != ev.split}
        write_text(args.episodes, episodes_csv(records))
        write_json(args.metrics, metrics)
        journal.unlink()
        args.figures.mkdir(parents=True, exist_ok=True)
        flat = {"wall_time_s": metrics["wall_time_s"]}
        for split, m_split in summaries.items():
            colours = group_colours([POLICY_GROUPS.get(n, "") for n in m_split["policy_order"]])
            rows = [(m_split["policies"][n]["label"], colours[POLICY_GROUPS.get(n, "")], m_split["policies"][n])
                    for n in m_split["policy_order"]]
            name = "failure_rate.png" if split == ev.split else f"failure_rate_{split}.png"
            policy_figure(rows, args.figures / name, legend=colours, title=
                          f"{args.task} ({split}): {splits[split]} trial{'' if splits[split] == 1 else 's'}, {steps} steps, "
                          f"N = {samples} (whiskers: 95% bootstrap over objects)")
            prefix = "" if split == ev.split else f"{split}."
            for p, m in m_split["policies"].items():
                flat.update({f"{prefix}{p}.failure_avg_c": m["failure_rate"]["avg_c"],
                             f"{prefix}{p}.failure_avg_s": m["failure_rate"]["avg_s"],
                             f"{prefix}{p}.steps_to_open": m["steps_to_open"]["mean"],
                             f"{prefix}{p}.normalized_distance": m["normalized_distance"]["mean"],
                             f"{prefix}{p}.decision_s": m["decision_s"]["total"]})
            print(f"[{stage}] {split:<8} {'policy':<17} {'AVG_c':>6} {'AVG_s':>6} {'to open':>7} {'dist':>5} "
                  f"{'s/dec':>6}")
            for p in m_split["policy_order"]:
                m = m_split["policies"][p]
                print(f"[{stage}] {p:<26} {m['failure_rate']['avg_c']:6.3f} {m['failure_rate']['avg_s']:6.3f} "
                      f"{m['steps_to_open']['mean']:7.2f} {m['normalized_distance']['mean']:5.2f} "
                      f"{m['decision_s']['total']:6.3f}")
        run.log_metrics(flat)
        run.log_artifact(args.metrics)
        run.log_artifact(args.episodes)
        run.log_artifact(args.figures)
        print(f"[{stage}] {len(records)} episodes in {run.elapsed:.1f} s", flush=True)


if __name__ == "__main__":
    main()
