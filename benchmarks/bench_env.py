"""Cost of one environment step against the raw PyBullet work it cannot avoid.

    python benchmarks/bench_env.py [--object PATH_OR_ID] [--index PATH] [--repeats 50]

Side by side, on the same object in the same physics client:

* env.step(point, direction): kinematic approach + attach + 100 pull ticks + release + render +
  subsample + GT observation flow (the action is the GT action of the closed state, replayed from
  a saved state each repeat);
* env.oracle_step(): the same plus computing and probing the GT candidates;
* raw (at rest): the same number of stepSimulation calls (cfg.suction.pull_steps) + one
  getCameraImage, with nothing moving (what the brief asks for; it underestimates the physics,
  a tick with a dragged, constrained part costs ~10x an idle one);
* raw (dragging): the same ticks with the gripper welded to the part and driven (one
  createConstraint, resetBaseVelocity + stepSimulation per tick) + one getCameraImage: the
  unavoidable PyBullet work of a step, so this ratio is the env's own overhead.

Prints medians (time.perf_counter) and the ratio env.step / raw; the goal is within 2x.
Default object: the test cabinet of have.sim.fixtures, written to a temporary folder.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import pybullet as p

from have.sim.articulated import ArticulatedEnv, EnvConfig
from have.sim.fixtures import write_cabinet


def _median_ms(fn, repeats: int, setup=None) -> float:
    times = []
    for _ in range(repeats):
        if setup is not None:
            setup()
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


def bench(obj, cfg: EnvConfig, repeats: int, joint: str | None = None) -> dict:
    with ArticulatedEnv(cfg) as env:
        env.reset(obj, joint, seed=0, viewpoint="fixed")
        state = env.save()
        point, direction = env.gt_action()
        restore = lambda: env.restore(state)  # noqa: E731
        res = env.step(point, direction)
        assert res.contact, "benchmark action made no contact"
        step_ms = _median_ms(lambda: env.step(point, direction), repeats, restore)
        oracle_ms = _median_ms(env.oracle_step, repeats, restore)
        reset_ms = _median_ms(lambda: env.reset(obj, joint, seed=0, viewpoint="fixed"), repeats)
        env.reset(obj, joint, seed=0, viewpoint="fixed")
        cam, c = env.camera, env.client

        def raw():
            for _ in range(cfg.suction.pull_steps):
                p.stepSimulation(physicsClientId=c)
            p.getCameraImage(cam.size, cam.size, cam.view, cam.proj, renderer=p.ER_TINY_RENDERER,
                             flags=p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX, physicsClientId=c)

        raw_ms = _median_ms(raw, repeats)

        # The same ticks while the part is being dragged (constraint + velocity resets), i.e. the
        # physics the step itself must pay for; the env adds only its Python around this.
        gr, body = env.gripper, env.body
        d_hat = direction / (direction ** 2).sum() ** 0.5
        contact = gr.approach(body, point, d_hat)
        v = (cfg.suction.speed * d_hat).tolist()

        def raw_drag():
            gr.attach(body, contact)  # one createConstraint + changeConstraint
            for _ in range(cfg.suction.pull_steps):
                p.resetBaseVelocity(gr.body, v, [0, 0, 0], physicsClientId=c)
                p.stepSimulation(physicsClientId=c)
            p.removeConstraint(gr.constraint, physicsClientId=c)
            gr.constraint = None
            p.getCameraImage(cam.size, cam.size, cam.view, cam.proj, renderer=p.ER_TINY_RENDERER,
                             flags=p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX, physicsClientId=c)

        def back():
            env.restore(state)
            p.resetBasePositionAndOrientation(gr.body, contact.gripper_position,
                                              p.getQuaternionFromEuler([0, 0, 0]),
                                              physicsClientId=c)

        env.restore(state)
        state = env.save()
        drag_ms = _median_ms(raw_drag, repeats, back)
        render_ms = _median_ms(env.render, repeats)
    return {"step_ms": step_ms, "oracle_step_ms": oracle_ms, "raw_ms": raw_ms,
            "raw_drag_ms": drag_ms, "render_ms": render_ms, "reset_ms": reset_ms,
            "ratio": step_ms / raw_ms, "ratio_drag": step_ms / drag_ms}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--object", default=None, help="URDF / PartNet folder / index id")
    ap.add_argument("--index", default=None)
    ap.add_argument("--joint", default=None)
    ap.add_argument("--repeats", type=int, default=50)
    ap.add_argument("--points", type=int, default=EnvConfig().points)
    ap.add_argument("--image-size", type=int, default=EnvConfig().image_size)
    args = ap.parse_args(argv)
    cfg = EnvConfig(points=args.points, image_size=args.image_size)
    with tempfile.TemporaryDirectory() as tmp:
        if args.object is None:
            obj = write_cabinet(Path(tmp))
        else:
            from have.sim.index import resolve_object

            obj = resolve_object(args.object, args.index)
        r = bench(obj, cfg, args.repeats, args.joint)
    print(f"object {obj.id}, points {cfg.points}, image {cfg.image_size}px, "
          f"pull {cfg.suction.pull_steps} ticks, median of {args.repeats}")
    print(f"  env.step                  {r['step_ms']:7.2f} ms")
    print(f"  env.oracle_step           {r['oracle_step_ms']:7.2f} ms  (+ GT candidates, probing)")
    n = cfg.suction.pull_steps
    print(f"  raw: {n} stepSimulation (object at rest) + 1 getCameraImage  {r['raw_ms']:7.2f} ms")
    print(f"  raw: {n} stepSimulation dragging the part + 1 getCameraImage {r['raw_drag_ms']:7.2f} ms")
    print(f"  env.render alone          {r['render_ms']:7.2f} ms")
    print(f"  env.reset (same URDF)     {r['reset_ms']:7.2f} ms")
    print(f"  ratio env.step / raw (at rest)   {r['ratio']:5.2f}x  (goal <= 2x)")
    print(f"  ratio env.step / raw (dragging)  {r['ratio_drag']:5.2f}x  (env overhead only)")


if __name__ == "__main__":
    main()
