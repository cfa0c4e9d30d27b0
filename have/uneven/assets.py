"""Build the uneven objects and their index (the ``uneven_assets`` stage).

Layout of the output folder (the index has the format of :mod:`have.sim.index`)::

    <out_dir>/index.json            task "uneven": split "train" = the ambiguous rods,
                                    split "test" = the unseen set
    <out_dir>/rods/rod_a+0.3.urdf
    <out_dir>/unseen/<category>/<category>_<k>.urdf

Each object is an :class:`~have.sim.objects.ArticulatedObject` with ``source: "uneven"``, the
pseudo-joint ``lift`` and ``meta`` = {com, length, mass, height} (object frame, SI units). The
paper trains on the rod set and reports failure rates on the rod set and on the unseen set, so the
"train" split is evaluated too (its objects are told apart only by their CoM, which no observation
shows).
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np

from have.io import atomic_dir
from have.sim.index import INDEX_NAME, write_index
from have.sim.objects import ArticulatedObject, JointInfo
from have.uneven.config import UnevenObjectsConfig
from have.uneven.env import UnevenEnv
from have.uneven.objects import LIFT_JOINT, UnevenShape, rod_set, unseen_set, write_urdf

__all__ = ["build_uneven_assets", "check_objects", "uneven_object", "LIFT"]

# the lift as a joint: "opened fraction" 0 at rest, 1 once lifted level
LIFT = JointInfo(name=LIFT_JOINT, link="body", kind="lift", lower=0.0, upper=1.0, closed=0.0, open=1.0)


def uneven_object(oid: str, shape: UnevenShape, urdf: Path) -> ArticulatedObject:
    return ArticulatedObject(id=oid, category=shape.category, urdf=Path(urdf).resolve(), joints=(LIFT,),
                             source="uneven", meta=shape.meta())


def build_uneven_assets(cfg: UnevenObjectsConfig, out_dir: Path) -> Path:
    """Write every URDF and index.json under `out_dir` (replaced atomically); returns the index path."""
    out_dir = Path(out_dir).resolve()
    with atomic_dir(out_dir) as tmp:
        rods = [uneven_object(i, s, write_urdf(i, s, tmp / "rods" / f"{i}.urdf")) for i, s in rod_set(cfg)]
        unseen = [uneven_object(i, s, write_urdf(i, s, tmp / "unseen" / s.category / f"{i}.urdf"))
                  for i, s in unseen_set(cfg)]
        tasks = {"uneven": {"train": [o.id for o in rods], "test": [o.id for o in unseen]}}
        write_index(tmp / INDEX_NAME, rods + unseen, tasks, {"objects": asdict(cfg)})
    return out_dir / INDEX_NAME


def check_objects(objects: list[ArticulatedObject], env_cfg, seed: int = 0) -> dict:
    """Lift every object once at its CoM (the oracle) and once a quarter length away from it, from
    the fixed viewpoint: per category, the oracle's success rate (should be 1), the off-CoM lift's
    (should be ~0) and whether the off-CoM tilt pointed the right way. JSON-ready."""
    per: dict[str, dict[str, list]] = {}
    failed = []
    with UnevenEnv(env_cfg) as env:
        for obj in objects:
            env.reset(obj, seed=seed, viewpoint="fixed")
            at_com = env.oracle_step()
            com_x, length = obj.meta["com"][0], obj.meta["length"]
            side = -1.0 if com_x > 0 else 1.0  # towards the middle, so the lift is not clamped
            off = env.step(env.com_world + np.array([side * length / 4, 0.0, 0.0]))
            row = per.setdefault(obj.category, {"oracle": [], "off_com": [], "tilt_side": []})
            row["oracle"].append(at_com.success)
            row["off_com"].append(off.success)
            row["tilt_side"].append(bool(np.sign(off.tilt) == np.sign(off.lift_x - com_x)))
            if not at_com.success:
                failed.append(obj.id)
    cats = {c: {"objects": len(v["oracle"]), "oracle_success": float(np.mean(v["oracle"])),
                "off_com_success": float(np.mean(v["off_com"])), "tilt_side_correct": float(np.mean(v["tilt_side"]))}
            for c, v in per.items()}
    everything = [s for v in per.values() for s in v["oracle"]]
    return {"objects": len(everything), "oracle_success": float(np.mean(everything)) if everything else 0.0,
            "per_category": cats, "failed": failed}
