"""HAVE training data: the HDF5 schema, in one place (in the spirit of robomimic's dataset doc).

Two datasets are built per task (``fullset``, ``heldout``, ``doors``; the asset index's splits):

* generator data, stage ``dataset_generator@{task}``, folder ``data/datasets/generator/<task>/``;
* verifier data, stage ``dataset_verifier@{task}``, folder ``data/datasets/verifier/<task>/``.

Each folder is a :class:`have.data.shards.ShardStore`: one ``<name>.h5`` per unit of work, a unit
being one (object, joint, chunk), named ``<split>.<object>.<joint>.c<chunk>`` (see
:func:`shard_name`). Files are written atomically and carry a completion marker and a checksum
(``have.data.shards``); readers use :mod:`have.data.datasets`, which validates every shard it opens
and names a bad one. Conventions: world frame, metres, z up; ``P`` = points per cloud
(``env.points``); float32 geometry; angles of revolute joints in rad, prismatic in m.

Root attributes (every file)
----------------------------
Identical on every shard of one build (checked when a build resumes: a shard that differs is stale
and regenerated)::

    kind            str      "generator" | "verifier"
    schema_version  int64    SCHEMA_VERSION (bumped on any layout change)
    task            str      "fullset" | "heldout" | "doors" | "uneven"
    env             str      "articulated" | "uneven" (the pick-up task: same layout, see "Uneven objects" below)
    params          str      JSON, keys sorted: {"dataset": {"splits": [...], "<kind>": {...}}, "env": {...}}
    seed            int64    the stage's root seed (dataset.<kind>.seed)
    assets_sha256   str      hash of the task's objects (ids, joints, URDF bytes) the data was simulated on
    code_sha256     str      hash of the source of the modules that generate the data (have/data, have/sim)
    have_version    str      have.__version__
    complete, num_arrays, content_sha256   the store's own completion marker and checksum

Per shard::

    shard           str      the file's name (without .h5)
    split           str      the object's split in this task ("train" | "test")
    object_id, category, source, geometry, mode   str   the object (geometry/mode: doors only, else "")
    joint, joint_kind  str   target joint name; "revolute" | "prismatic"
    joint_limits    float64 (4,)   [lower, upper, closed, open] of the target joint
    chunk           int64    chunk index of this (object, joint)
    num_samples     int64    samples in this file

Generator shard (``kind == "generator"``), S samples stacked
-----------------------------------------------------------
::

    data/points          float32 (S, P, 3)  partial point cloud, object points only
    data/flow            float32 (S, P, 3)  GT 3DAF at that state: per-point displacement under +0.01
                                            (rad or m) of the target joint (or of every joint,
                                            params flow_joints: all) in its opening direction,
                                            normalised so the largest norm is 1; 0 off the part
    data/part_mask       bool    (S, P)     point lies on the target joint's moving part
    data/link_ids        int16   (S, P)     PyBullet link of each point (-1 = base)
    data/q               float64 (S,)       target joint value
    data/opened_fraction float64 (S,)       (q - closed) / (open - closed)
    data/state           int8    (S,)       STATE_CLOSED | STATE_RANDOM | STATE_EXTRA_CLOSED
    data/sample_index    int64   (S,)       index of the sample within its (object, joint)
    data/seed            int64   (S,)       the sample's seed (viewpoint, subsampling, joint state)
    data/eye             float32 (S, 3)     camera position
    data/look_at         float32 (S, 3)     camera look-at point

Verifier shard (``kind == "verifier"``), one group per history trajectory
------------------------------------------------------------------------
``data/traj_<t>`` (t = trajectory index within its (object, joint), 4 digits). With L = history
length (1 <= L <= long_history_max) and M = proposals (L + 1 + curated + uniform; one less when
no GT action exists at the current state)::

    attrs: traj_index int64, seed int64, history_length int64 (L), num_proposals int64 (M),
           gt_proposal int64 (index of the GT action in prop/*, -1 if none), eye, look_at float32 (3,)

    obs/points           float32 (L+1, P, 3)  o_0 .. o_L: o_{i-1} is the cloud history action i was
                                              chosen on ("points before"), o_i the cloud after it
                                              ("points after"); o_L is the current observation o_t
    obs/flow             float32 (L+1, P, 3)  GT 3DAF of each o_i (as data/flow of the generator data):
                                              the target of a history-conditioned generator at o_i
    obs/link_ids         int16   (L+1, P)
    obs/part_mask        bool    (L+1, P)
    obs/link_poses       float64 (L+1, NL+1, 4, 4)  world-from-link poses (row 0 base, row l+1 link l)
    obs/q                float64 (L+1,)
    obs/opened_fraction  float64 (L+1,)

    hist/action_point    float32 (L, 3)       contact point g_i, a point of o_{i-1}
    hist/action_dir      float32 (L, 3)       unit pull direction d_i
                                              (dense action field inputs: o_{i-1}, g_i, d_i; the
                                              field d * exp(-c |p - g|^2) is computed by the model)
    hist/action_link     int16   (L,)         link of g_i (nearest point of o_{i-1}); moves it
    hist/action_kind     int8    (L,)         ACTION_KINDS index (gt / curated_* / uniform / fallback)
    hist/flow            float32 (L, P, 3)    GT observation flow of o_{i-1}'s points: each point
                                              moved with its link from before to after the step
    hist/contact         bool    (L,)         the gripper touched the object and pulled
    hist/reason          int8    (L,)         have.sim.articulated.REASONS index
    hist/delta_q         float64 (L,)         q_i - q_{i-1} (signed, rad or m)
    hist/progress        float64 (L,)         opened_fraction_i - opened_fraction_{i-1}
    hist/score           float32 (L,)         s = progress / score_scale
    hist/target          float32 (L,)         clip(s, 0, 1) * 2 - 1            (history score loss)

    prop/action_point    float32 (M, 3)       proposals at the current state o_L: first the L history
    prop/action_dir      float32 (M, 3)       actions transformed to the current state (the point
                                              moved with its link, the direction rotated with it),
                                              then the GT action, then curated, then uniform ones
    prop/kind            int8    (M,)         ACTION_KINDS index ("history" for transformed ones)
    prop/history_index   int16   (M,)         i (0-based) of the history action it came from, else -1
    prop/contact, prop/reason, prop/delta_q, prop/progress, prop/score   as hist/*, each proposal
                                              simulated once from the saved current state
    prop/target          float32 (M,)         clip(s / max(s_ref, min_best_score), 0, 1) * 2 - 1, s_ref =
                                              s[gt_proposal] (target_reference: gt, or no GT: max_j s_j)
                                              or max_j s_j (target_reference: best)

Uneven objects (``env == "uneven"``, :mod:`have.data.lift_data`)
---------------------------------------------------------------
The same layout with the pick-up task's meaning: the one "joint" is ``lift`` (joint_kind "lift",
limits [0, 1, 0, 1]); ``data/flow`` and ``obs/flow`` hold the pick-up flow (per point, vertical,
length = distance from the CoM / object length); ``obs/link_ids`` are all -1 (one rigid link) and
``obs/part_mask`` all true; ``obs/q`` and ``obs/opened_fraction`` are 0 (the object is back at rest
before every decision). History steps are lifts: ``hist/action_dir`` is up, ``hist/flow`` the
displacement of o_{i-1}'s points at the top of the lift (it shows the tilt), ``hist/delta_q`` the
CoM rise, ``hist/progress`` 1 for a level lift (never in the data: a history holds failed lifts only),
``hist/score`` = ``hist/target`` = the signed offset of the lift from the CoM in half-lengths, -1 if
the object dropped. Proposals are labelled without simulation (the label is a function of the
lift point and the CoM): ``prop/score`` = ``prop/target`` = clip(1 - 4 |x - c| / L, -1, 1),
``prop/delta_q`` = |x - c| (m), ``prop/contact`` true, ``prop/reason`` "ok", ``prop/progress`` NaN.
x is a lift point's coordinate along the object's long axis, c the CoM's (object frame).

The torch side (:mod:`have.data.datasets`) turns a trajectory into the verifier's inputs:
``points = obs/points[L]``, ``hist_points_before = obs/points[:L]``, ``hist_points_after =
obs/points[1:]``, padding K (history) and M (proposals) with masks into a
:class:`have.models.batch.VerifierBatch`.
"""

from __future__ import annotations

import hashlib
import re
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

from have.parsing import UNEVEN, to_dict
from have.sim.objects import ArticulatedObject

SCHEMA_VERSION = 1

# Action kinds (hist/action_kind, prop/kind).
ACTION_KINDS = (
    "gt",  # 0: the GT action (largest-flow visible point of the part, its flow direction)
    "curated_small_gt",  # 1: smallest-flow part point, GT direction (barely moves the part)
    "curated_large_rev",  # 2: the GT point, GT direction reversed (pushes it closed)
    "curated_small_rev",  # 3: smallest-flow part point, GT direction reversed
    "uniform",  # 4: a uniform visible point of the part, a uniform random unit direction
    "fallback",  # 5: no part point visible (or no GT flow): a uniform object point, random direction
    "history",  # 6: proposal only: a history action transformed to the current state
    "object",  # 7: proposal only: a uniform visible point of the whole object, a uniform random unit direction
    "flow",  # 8: proposal only: a uniform visible part point, its GT flow direction perturbed by Gaussian noise
    "moved",  # 9: proposal only: a history action's direction (carried to the current state) at a uniform part point
)
KIND = {name: i for i, name in enumerate(ACTION_KINDS)}
CURATED = ("curated_small_gt", "curated_large_rev", "curated_small_rev")

# Generator joint states (data/state).
STATE_CLOSED, STATE_RANDOM, STATE_EXTRA_CLOSED = 0, 1, 2
STATES = ("closed", "random", "extra_closed")

_SAFE = re.compile(r"[^A-Za-z0-9_-]")
# The modules whose code determines the data; their source is hashed into code_sha256.
_CODE_FILES = ("have/data/schema.py", "have/data/generator_data.py", "have/data/verifier_data.py",
               "have/data/lift_data.py", "have/data/shards.py", "have/envs.py")
_CODE_DIRS = ("have/sim", "have/uneven")


def _safe(part: str) -> str:
    clean = _SAFE.sub("-", part)
    if clean != part or not clean:  # keep names unique after cleaning
        clean = f"{clean}-{hashlib.blake2b(part.encode('utf-8'), digest_size=3).hexdigest()}"
    return clean


def shard_name(split: str, object_id: str, joint: str, chunk: int) -> str:
    """``<split>.<object>.<joint>.c<chunk>``, each part cleaned to [A-Za-z0-9_-] (a hash keeps it unique)."""
    return f"{_safe(split)}.{_safe(object_id)}.{_safe(joint)}.c{chunk:03d}"


def chunk_units(objects: Iterable[tuple[ArticulatedObject, str]], total: int | Callable[[str], int],
                per_shard: int, make) -> list:
    """Shard units ``(name, make(obj, joint, split, chunk, start, stop))``: items ``[0, total)`` of every
    target joint of each (object, split) pair, ``per_shard`` at a time, in input order. ``total``: one
    count, or a function of the split giving it."""
    out = []
    for obj, split in objects:
        count = total(split) if callable(total) else total
        for ji in obj.joints:
            for chunk, start in enumerate(range(0, count, per_shard)):
                stop = min(start + per_shard, count)
                out.append((shard_name(split, obj.id, ji.name, chunk), make(obj, ji.name, split, chunk, start, stop)))
    return out


def observation_arrays(observations: Sequence, flows: Sequence[np.ndarray]) -> dict[str, np.ndarray]:
    """The ``obs/*`` arrays of one trajectory (o_0 .. o_L, and the GT flow of each) in the verifier layout."""
    return {
        "obs/points": np.stack([o.points for o in observations]).astype(np.float32),
        "obs/link_ids": np.stack([o.link_ids for o in observations]).astype(np.int16),
        "obs/part_mask": np.stack([o.part_mask for o in observations]).astype(bool),
        "obs/flow": np.stack(flows).astype(np.float32),
        "obs/link_poses": np.stack([o.link_poses for o in observations]).astype(np.float64),
        "obs/q": np.asarray([o.q for o in observations], dtype=np.float64),
        "obs/opened_fraction": np.asarray([o.opened_fraction for o in observations], dtype=np.float64),
    }


def traj_group(index: int) -> str:
    """Group of trajectory `index` in a verifier shard."""
    return f"data/traj_{index:04d}"


def assets_digest(objects: Iterable[ArticulatedObject]) -> str:
    """SHA-256 over the objects' ids, joints and URDF bytes (sorted by id): what the sim loaded."""
    h = hashlib.sha256()
    for obj in sorted(objects, key=lambda o: o.id):
        h.update(f"{obj.id}\0{obj.category}\0{obj.joints!r}\0".encode("utf-8"))
        h.update(Path(obj.urdf).read_bytes())
    return h.hexdigest()


def data_code_digest() -> str:
    """SHA-256 over the source of the data-generating modules (a code change makes old shards stale)."""
    root = Path(__file__).resolve().parents[2]
    files = [root / f for f in _CODE_FILES]
    for d in _CODE_DIRS:
        files += sorted((root / d).glob("*.py"))
    h = hashlib.sha256()
    for f in files:
        if f.is_file():
            h.update(f"{f.relative_to(root).as_posix()}\0".encode("utf-8"))
            h.update(f.read_bytes())
    return h.hexdigest()


def object_attrs(obj: ArticulatedObject, joint: str, split: str, chunk: int, num_samples: int) -> dict:
    """The per-shard root attributes of a shard on (obj, joint, chunk)."""
    ji = obj.joint(joint)
    return {
        "split": split,
        "object_id": obj.id,
        "category": obj.category,
        "source": obj.source,
        "geometry": obj.geometry or "",
        "mode": obj.mode or "",
        "joint": ji.name,
        "joint_kind": ji.kind,
        "joint_limits": [float(ji.lower), float(ji.upper), float(ji.closed), float(ji.open)],
        "chunk": int(chunk),
        "num_samples": int(num_samples),
    }


def task_objects(index, task: str, splits: Iterable[str]) -> list[tuple[ArticulatedObject, str]]:
    """(object, split) pairs of a task's splits, split by split in index order (``index``: have.sim.index.Index)."""
    return [(obj, split) for split in splits for obj in index.split(task, split)]


def build_attrs(task: str, kind: str, splits: list[str], kind_cfg, env_cfg,
                objects: Iterable[ArticulatedObject]) -> dict:
    """Build-wide root attributes (see the module doc) of a `kind` dataset of `task`."""

    return {
        "task": task,
        "env": "uneven" if task == UNEVEN else "articulated",
        "params": {"dataset": {"splits": list(splits), kind: to_dict(kind_cfg)}, "env": to_dict(env_cfg)},
        "assets_sha256": assets_digest(objects),
        "code_sha256": data_code_digest(),
    }


def prune(store, wanted: Iterable[str]) -> list[str]:
    """Delete shard files of `store` that are not in `wanted` (left by a build with other params); returns them."""
    keep = set(wanted)
    removed = [n for n in store.names() if n not in keep]
    for n in removed:
        store.path(n).unlink(missing_ok=True)
    return removed


def remove_stale(store, attrs: dict) -> list[str]:
    """Delete complete shards whose build-wide root attributes differ from `attrs` (made with other
    params, code or assets); returns their names. Structurally bad shards are left for
    :func:`have.data.shards.build_shards` to report by name and regenerate. Saves one warning per
    shard when a whole store goes stale (a code change)."""
    from have import __version__
    from have.data.shards import CorruptShardError

    expect = {**attrs, "have_version": __version__}
    stale = []
    for name in store.names():
        try:
            store.validate(name)
        except CorruptShardError:
            continue  # truncated, unmarked, ...: reported by build_shards
        if not store.is_complete(name, expect_attrs=expect):
            store.path(name).unlink(missing_ok=True)
            stale.append(name)
    return stale
