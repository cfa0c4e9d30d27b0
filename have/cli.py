"""The ``have`` console script.

    have rollout --object PATH_OR_ID [--policy oracle] [--steps 30] [--seed 0] [--json]
                 [--joint NAME] [--index PATH] [--viewpoint fixed|random] [--params params.yaml]
    have render  --object PATH_OR_ID --out FILE.png [--joint NAME] [--seed 0] [--index PATH]
                 [--viewpoint fixed|random] [--opened FRACTION] [--params params.yaml]

PATH_OR_ID is a URDF file, a PartNet-Mobility folder (with ``mobility.urdf``) or an object id of
the asset index (``--index``). A bad object or joint prints one line on stderr and exits with 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

EXIT_USER_ERROR = 2

# Policies the CLI can run without trained models: name -> factory(rng) -> act(env).
def _policies() -> dict[str, Callable]:
    from have.sim.oracle import oracle_act, random_act

    return {"oracle": lambda rng: oracle_act, "random": random_act}


POLICY_NAMES = ("oracle", "random")


class UserError(Exception):
    """A problem with what the user asked for; reported without a traceback."""


def _resolve(path_or_id: str, index: str | None):
    from have.sim.index import resolve_object

    return resolve_object(path_or_id, index_path=index)


def _env_config(params: str | None):
    """The `env:` section of a params file (validated whole), or the built-in defaults."""
    from have.sim.articulated import EnvConfig

    if params is None:
        return EnvConfig()
    from have.config import ConfigError, load_params

    try:
        return load_params(params).env
    except ConfigError as e:
        raise UserError(str(e)) from e


def _joints(obj, name: str | None) -> list[str]:
    if name is None:
        if not obj.joints:
            raise UserError(f"object {obj.id!r} has no movable joint")
        return [j.name for j in obj.joints]
    return [obj.joint(name).name]  # KeyError listing valid names


# -- rollout --------------------------------------------------------------------------------------
def cmd_rollout(args: argparse.Namespace) -> int:
    from have.sim.articulated import ArticulatedEnv
    from have.sim.oracle import episode_seed, run_episode

    obj = _resolve(args.object, args.index)
    cfg = _env_config(args.params)
    factories = _policies()
    episodes = []
    with ArticulatedEnv(cfg) as env:
        for name in _joints(obj, args.joint):
            seed = episode_seed(args.seed, obj.id, name)
            act = factories[args.policy](np.random.default_rng(seed))
            episodes.append(run_episode(env, obj, name, args.steps, seed, args.viewpoint, act))
    report = {
        "object": obj.id,
        "category": obj.category,
        "urdf": str(obj.urdf),
        "policy": args.policy,
        "seed": args.seed,
        "max_steps": args.steps,
        "viewpoint": args.viewpoint,
        "success_rate": float(np.mean([e["success"] for e in episodes])),
        "episodes": episodes,
    }
    if args.json:
        print(json.dumps(report))
    else:
        print(f"{obj.id} ({obj.category}), policy {args.policy}, seed {args.seed}")
        for e in episodes:
            trace = " ".join(f"{v:.2f}" for v in e["opened"])
            status = "success" if e["success"] else "FAIL"
            print(f"  {e['joint']:24s} {status:7s} steps {e['steps']:2d}  opened: {trace}")
    return 0


# -- render ---------------------------------------------------------------------------------------
def cmd_render(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from have.sim.articulated import ArticulatedEnv

    obj = _resolve(args.object, args.index)
    cfg = _env_config(args.params)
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
    out = Path(args.out)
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


# -- parser ---------------------------------------------------------------------------------------
def _object_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--object", required=True, metavar="PATH_OR_ID",
                   help="URDF file, PartNet-Mobility folder, or object id in --index")
    p.add_argument("--joint", default=None, help="target joint (default: every movable joint)")
    p.add_argument("--index", default=None, help="asset index.json (or its folder) for ids")
    p.add_argument("--seed", type=int, default=0, help="episode seed (viewpoint, subsampling)")
    p.add_argument("--viewpoint", choices=("fixed", "random"), default="fixed",
                   help="camera: the fixed eval view or a random data view")
    p.add_argument("--params", default=None, help="params.yaml whose env: section to use")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="have", description="HAVE pipeline tools")
    sub = parser.add_subparsers(dest="command", required=True)

    r = sub.add_parser("rollout", help="run a policy on an object, print per-step opened fraction")
    _object_args(r)
    r.add_argument("--policy", default="oracle",
                   help=f"policy to run; one of: {', '.join(POLICY_NAMES)}")
    r.add_argument("--steps", type=int, default=30, help="maximum steps per joint")
    r.add_argument("--json", action="store_true", help="print one JSON object")
    r.set_defaults(func=cmd_rollout)

    d = sub.add_parser("render", help="draw the point cloud and its GT 3DAF to a PNG")
    _object_args(d)
    d.add_argument("--out", required=True, help="output PNG path")
    d.add_argument("--opened", type=float, default=0.0,
                   help="render at this opened fraction of the target joint (0 closed, 1 open)")
    d.set_defaults(func=cmd_render)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "rollout":
        if args.policy not in POLICY_NAMES:
            parser.error(f"unknown policy {args.policy!r}; valid policies: {', '.join(POLICY_NAMES)}")
        if args.steps < 1:
            parser.error("--steps must be >= 1")
    try:
        return args.func(args)
    except (UserError, OSError, ValueError, KeyError) as e:
        msg = e.args[0] if isinstance(e, KeyError) and e.args else e
        print(f"have {args.command}: error: {msg}", file=sys.stderr)
        return EXIT_USER_ERROR


if __name__ == "__main__":
    sys.exit(main())
