"""A task's trained policies on objects outside the pipeline's index: a user's PartNet-Mobility root,
single folders, URDF files or another asset index (``have evaluate-objects``).

The episodes are the evaluation stage's (:func:`have.eval.rollout.run_episodes`: fixed camera,
closed start, the task's step budget and seeds), the metrics its summary (failure rate AVG_c /
AVG_s per category with intervals over objects, paired differences against ``reference``), and the
tables the report's (:func:`have.reporting.eval_report.category_table`, ``paired_table``), so a
user's objects land in the same format as the paper's. The ground-truth ``oracle`` policy is always
evaluated first: its row says which objects the simulator can open at all. An object that does not
load (a broken file) is reported and left out.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

from have.eval.metrics import summarize
from have.eval.outputs import GROUP_ORDER, episodes_csv, group_colours, policy_figure
from have.eval.policies import POLICY_GROUPS, POLICY_LABELS, PolicyConfig
from have.eval.rollout import build_specs, loadable_objects, run_episodes
from have.io import write_json, write_text
from have.reporting.eval_report import category_table, paired_table
from have.sim.index import INDEX_NAME, load_index, resolve_object
from have.sim.objects import ArticulatedObject
from have.sim.partnet import AssetError
from have.sim.partnet_assets import find_object_folders, keep_part_joints

__all__ = ["REFERENCE_POLICY", "collect_objects", "evaluate_objects"]

REFERENCE_POLICY = "oracle"  # the GT action: what the simulator allows on these objects


def collect_objects(paths: Sequence[str | Path], parts: Sequence[str] = ()) -> list[ArticulatedObject]:
    """Every articulated object the paths name, sorted by id: a URDF file or a PartNet-Mobility
    folder (one object), an asset index or its folder (its articulated objects), a folder of
    PartNet-Mobility folders (each of them). ``parts``: keep only the joints of those parts
    (``assets.partnet_parts``; [] keeps all). Duplicate ids are an error naming both sources."""
    found: dict[str, tuple[ArticulatedObject, str]] = {}
    for raw in paths:
        p = Path(raw).expanduser()
        if p.is_file() and p.name == INDEX_NAME or p.is_dir() and (p / INDEX_NAME).is_file():
            objs = [o for o in load_index(p).objects.values() if o.source not in ("uneven",)]
        elif p.is_dir() and not (p / "mobility.urdf").is_file():
            objs = [resolve_object(f) for f in find_object_folders(p)]
        else:
            objs = [resolve_object(p)]
        for o in objs:
            kept = keep_part_joints(o, parts) if o.source == "partnet" else o
            if kept is None:
                continue
            if kept.id in found:
                raise AssetError(f"object id {kept.id!r} is in both {found[kept.id][1]} and {raw}")
            found[kept.id] = (kept, str(raw))
    if not found:
        raise AssetError(f"no articulated object with a target joint in {', '.join(map(str, paths))}")
    return [o for o, _ in sorted(found.values(), key=lambda t: t[0].id)]


def evaluate_objects(objects: Sequence[ArticulatedObject], params, task: str, models: Path, policies: Sequence[str],
                     trials: int, out: Path, reference: str = "have") -> dict[str, Any]:  # fmt: skip
    """Run every policy (the oracle first) on `objects` with `task`'s models and settings; write
    ``episodes.csv``, ``metrics.json``, ``failure_rate.png`` and ``table.tex`` / ``paired.tex`` under
    `out`. Returns the metrics."""
    ev = params.evaluate
    env_cfg = params.env_for(task)
    samples = params.verifier.samples_for(task)
    cfg = PolicyConfig.for_env(samples, env_cfg, ev.policy)
    order = [REFERENCE_POLICY] + [p for p in policies if p != REFERENCE_POLICY]
    steps = ev.steps_for(task)
    objects, broken = loadable_objects(objects, env_cfg, params.executor, desc="evaluate-objects")
    for oid, why in broken.items():
        print(f"evaluate-objects: WARNING: {oid} is skipped: {why}", flush=True)
    if not objects:
        raise AssetError(f"none of the objects loads in the simulator ({'; '.join(broken.values())})")
    specs = build_specs(order, objects, trials, cfg, label="external")
    records = run_episodes(specs, env_cfg=env_cfg, models_root=models, task=task, steps=steps, seed=ev.seed,
                           executor=params.executor, device=ev.policy.device, desc=f"evaluate-objects ({task} models)")
    metrics = summarize(records, task=task, steps=steps, trials=trials, samples=samples, labels=POLICY_LABELS,
                        groups=POLICY_GROUPS, resamples=ev.bootstrap, seed=ev.seed,
                        reference=reference if reference in order else order[-1])
    metrics["models"] = {"task": task, "root": str(models)}
    metrics["skipped_objects"] = dict(sorted(broken.items()))
    out = Path(out)
    write_text(out / "episodes.csv", episodes_csv(records))
    write_json(out / "metrics.json", metrics)
    title = f"Failure Rate ({task} models, your objects)"
    for name, table in (("table.tex", category_table(metrics, title, ("Reference",) + GROUP_ORDER)),
                        ("paired.tex", paired_table(metrics))):
        if table is not None:
            write_text(out / name, table)
    colours = group_colours([POLICY_GROUPS.get(n, "") for n in metrics["policy_order"]])
    rows = [(metrics["policies"][n]["label"], colours[POLICY_GROUPS.get(n, "")], metrics["policies"][n])
            for n in metrics["policy_order"]]
    policy_figure(rows, out / "failure_rate.png", legend=colours,
                  title=f"{len(objects)} objects, {task} models: {trials} trial(s), {steps} steps, N = {samples}")
    return metrics
