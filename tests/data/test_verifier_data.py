"""Verifier training data (have.data.verifier_data): labels, transforms, determinism, resume, corruption."""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest

from have.data import verifier_data as vd
from have.data.config import VerifierDataConfig
from have.data.schema import CURATED, KIND, SCHEMA_VERSION, remove_stale, traj_group
from have.data.shards import CorruptShardError, ShardStore, build_shards
from have.executor import ExecutorConfig
from have.sim import flow as F
from have.sim.articulated import ArticulatedEnv, EnvConfig

ENV = EnvConfig(points=128, image_size=96)
CFG = VerifierDataConfig(
    seed=3, trajectories_per_joint=4, trajectories_per_shard=2, long_history_prob=0.5, long_history_max=8,
    short_history_max=3, random_prob_closed=0.8, random_prob_open=0.2, open_threshold=0.1, gt_last_prob=1.0, curated_fraction=0.5,
    curated_proposals=3, uniform_proposals=7, score_scale=0.1, min_best_score=0.1, target_reference="gt",
    truncate_at_success=False, viewpoint="random")
SERIAL = ExecutorConfig(workers=1)
ATTRS = {"task": "test", "params": {"cfg": dataclasses.asdict(CFG)}}


@pytest.fixture(scope="module")
def objects(cabinet):
    return [(cabinet, "train")]


@pytest.fixture(scope="module")
def store(tmp_path_factory, objects):
    """A built store: the cabinet's door and drawer, 4 trajectories each, 2 per shard."""
    s = ShardStore(tmp_path_factory.mktemp("verifier"))
    report = vd.build(s, objects, CFG, ENV, SERIAL, ATTRS, progress=False)
    assert len(report.built) == 4
    return s


def trajectories(store: ShardStore):
    for name in store.names():
        with h5py.File(store.path(name), "r") as f:
            joint = f.attrs["joint"]
            for key in sorted(f["data"]):
                g = f["data"][key]
                yield joint, {k: g[k][()] for k in _datasets(g)}, dict(g.attrs)


def _datasets(g: h5py.Group) -> list[str]:
    out: list[str] = []
    g.visititems(lambda n, o: out.append(n) if isinstance(o, h5py.Dataset) else None)
    return out


def file_bytes(store: ShardStore) -> dict[str, bytes]:
    return {n: store.path(n).read_bytes() for n in store.names()}


# -- labels ----------------------------------------------------------------------------------


def test_store_layout(store):
    names = store.names()
    assert names == sorted(names) and len(names) == 4
    assert {n.split(".")[2] for n in names} == {"door_hinge", "drawer_slide"}
    with h5py.File(store.path(names[0]), "r") as f:
        assert f.attrs["kind"] == "verifier" and f.attrs["split"] == "train"
        assert sorted(f["data"]) == [traj_group(i).split("/")[1] for i in (0, 1)]


def test_gt_action_has_the_maximal_target(store):
    checked = 0
    for joint, a, attrs in trajectories(store):
        gi = int(attrs["gt_proposal"])
        assert gi == int(attrs["history_length"])  # right after the transformed history actions
        assert a["prop/kind"][gi] == KIND["gt"]
        if a["prop/score"][gi] < CFG.min_best_score:
            continue  # the GT action did not move the part (e.g. already fully open): no reference
        assert a["prop/target"][gi] == pytest.approx(1.0)
        assert a["prop/target"][gi] >= a["prop/target"].max()
        checked += 1
    assert checked >= 2


def test_target_formula_and_range(store):
    for _, a, attrs in trajectories(store):
        s = a["prop/score"].astype(np.float64)
        gi = int(attrs["gt_proposal"])
        ref = max(s[gi] if gi >= 0 else s.max(), CFG.min_best_score)
        np.testing.assert_allclose(a["prop/target"], np.clip(s / ref, 0, 1) * 2 - 1, atol=1e-6)
        np.testing.assert_allclose(a["prop/score"], a["prop/progress"] / CFG.score_scale, rtol=1e-5, atol=1e-6)
        assert a["prop/target"].min() >= -1 and a["prop/target"].max() <= 1


def test_best_reference_gives_the_best_proposal_target_one():
    cfg = dataclasses.replace(CFG, target_reference="best")
    scores = np.array([0.5, 2.0, 7.0, -3.0])
    t = vd.proposal_target(scores, cfg, gt_index=1)
    assert t[2] == pytest.approx(1.0) and t[1] == pytest.approx(2 * 2 / 7 - 1) and t[3] == -1
    t_gt = vd.proposal_target(scores, CFG, gt_index=1)
    assert t_gt[1] == t_gt[2] == pytest.approx(1.0) and t_gt[0] == pytest.approx(-0.5)
    # a GT that barely moves: the floor min_best_score is the reference
    assert vd.proposal_target(np.array([0.01, 0.05]), CFG, gt_index=0)[1] == pytest.approx(0.0)


def test_pulling_a_door_against_its_opening_direction_is_not_positive(cabinet):
    with ArticulatedEnv(ENV) as env:
        env.reset(cabinet, "door_hinge", seed=0, viewpoint="fixed", start_fraction=0.5)
        point, direction = env.gt_action()
        saved = env.save()
        s_gt = vd.step_score(env.step(point, direction).progress, CFG)
        env.restore(saved)
        res = env.step(point, -direction)
        env.discard(saved)
    assert res.contact and res.delta_q < 0  # the door was pushed shut
    s = vd.step_score(res.progress, CFG)
    targets = vd.proposal_target(np.array([s_gt, s]), CFG, gt_index=0)
    assert targets[1] <= 0 and vd.history_target(np.array([s]))[0] <= 0
    assert targets[0] == pytest.approx(1.0)


def test_reversed_gt_proposals_on_the_door_are_not_positive(store):
    seen = 0
    for joint, a, _ in trajectories(store):
        rev = a["prop/kind"] == KIND["curated_large_rev"]
        if joint == "door_hinge" and rev.any():
            assert (a["prop/target"][rev] <= 0).all()
            seen += int(rev.sum())
    assert seen >= 2


def test_history_targets_agree_with_the_simulated_joint_changes(store):
    for _, a, attrs in trajectories(store):
        L = int(attrs["history_length"])
        assert a["obs/points"].shape[0] == L + 1 and a["hist/target"].shape == (L,)
        np.testing.assert_allclose(a["hist/delta_q"], np.diff(a["obs/q"]), atol=1e-9)
        np.testing.assert_allclose(a["hist/progress"], np.diff(a["obs/opened_fraction"]), atol=1e-9)
        np.testing.assert_allclose(a["hist/target"], np.clip(np.diff(a["obs/opened_fraction"]) / 0.1, 0, 1) * 2 - 1,
                                   atol=1e-5)
        opened = a["hist/progress"] > 0.1 * CFG.score_scale
        assert (a["hist/target"][opened] > -1).all() and (a["hist/target"][a["hist/progress"] <= 0] == -1).all()
        assert a["hist/action_kind"][-1] == KIND["gt"]  # the last history step is the GT action


def test_observation_flow_moves_points_before_onto_their_links(store):
    for _, a, attrs in trajectories(store):
        for i in range(int(attrs["history_length"])):
            before, ids = a["obs/points"][i], a["obs/link_ids"][i]
            want = F.observation_flow(before, ids, a["obs/link_poses"][i], a["obs/link_poses"][i + 1])
            np.testing.assert_allclose(a["hist/flow"][i], want, atol=1e-5)


def test_every_observation_carries_its_gt_3daf(store, cabinet):
    for joint, a, _ in trajectories(store):
        flow, mask = a["obs/flow"], a["obs/part_mask"]
        assert flow.shape == a["obs/points"].shape
        norms = np.linalg.norm(flow, axis=-1)
        np.testing.assert_allclose(norms[~mask], 0.0)
        visible = mask.any(axis=1)
        np.testing.assert_allclose(norms[visible].max(axis=1), 1.0, atol=1e-5)
        # the GT action of a history step is a largest-flow point of the cloud it was chosen on
        for i in np.flatnonzero(a["hist/action_kind"] == KIND["gt"]):
            j = np.argmin(np.linalg.norm(a["obs/points"][i] - a["hist/action_point"][i], axis=1))
            assert norms[i, j] >= 0.98 * norms[i].max()
            np.testing.assert_allclose(flow[i, j] / norms[i, j], a["hist/action_dir"][i], atol=1e-4)


def test_transformed_history_actions_refer_to_the_same_link_point(store):
    checked_moving = 0
    for _, a, attrs in trajectories(store):
        L = int(attrs["history_length"])
        hist = np.flatnonzero(a["prop/kind"] == KIND["history"])
        assert list(a["prop/history_index"][hist]) == list(range(L))
        for j, i in zip(hist, range(L)):
            link = int(a["hist/action_link"][i])
            t_then = a["obs/link_poses"][i][link + 1]
            t_now = a["obs/link_poses"][L][link + 1]
            local_then = np.linalg.inv(t_then) @ np.append(a["hist/action_point"][i], 1.0)
            local_now = np.linalg.inv(t_now) @ np.append(a["prop/action_point"][j], 1.0)
            np.testing.assert_allclose(local_now, local_then, atol=1e-4)  # same point of the link
            d_then = t_then[:3, :3].T @ a["hist/action_dir"][i]
            d_now = t_now[:3, :3].T @ a["prop/action_dir"][j]
            np.testing.assert_allclose(d_now, d_then, atol=1e-4)  # same direction in the link frame
            if not np.allclose(t_then, t_now, atol=1e-4):
                checked_moving += 1
                assert np.linalg.norm(a["prop/action_point"][j] - a["hist/action_point"][i]) > 1e-4
    assert checked_moving >= 2  # some history actions were on the part and moved with it


def test_history_length_distribution():
    rng = np.random.default_rng(0)
    cfg = dataclasses.replace(CFG, long_history_max=30, short_history_max=9)
    lengths = np.array([cfg.draw_history_length(rng) for _ in range(4000)])
    assert lengths.min() == 1 and lengths.max() == 30
    # P(L <= 9) = 0.5 * 9/30 + 0.5 = 0.65
    assert (lengths <= 9).mean() == pytest.approx(0.65, abs=0.03)


def test_truncate_at_success_keeps_proposal_states_short_of_success(cabinet):
    cfg = dataclasses.replace(CFG, truncate_at_success=True, long_history_prob=1.0, long_history_max=12,
                              random_prob_closed=0.5, random_prob_open=0.5)
    plain = dataclasses.replace(cfg, truncate_at_success=False)
    short = done = 0
    with ArticulatedEnv(ENV) as env:
        for seed in range(6):
            for joint in ("door_hinge", "drawer_slide"):
                a, at = vd.simulate_trajectory(env, cabinet, joint, cfg, seed)
                b, bt = vd.simulate_trajectory(env, cabinet, joint, plain, seed)
                L = at["history_length"]
                assert a["hist/action_kind"][-1] == KIND["gt"] and L <= bt["history_length"]
                # the kept prefix is the same simulation as the untruncated run's first L steps
                np.testing.assert_array_equal(a["obs/points"], b["obs/points"][: L + 1])
                if b["obs/opened_fraction"][-1] >= ENV.success_threshold:
                    done += 1
                    below = [i for i in range(bt["history_length"])
                             if b["hist/action_kind"][i] == KIND["gt"]
                             and b["obs/opened_fraction"][i + 1] < ENV.success_threshold]
                    if below:
                        assert a["obs/opened_fraction"][-1] < ENV.success_threshold
                        short += int(L < bt["history_length"])
    assert done >= 2 and short >= 1


def test_gt_last_prob_lets_histories_end_with_a_random_action(cabinet):
    cfg = dataclasses.replace(CFG, random_prob_closed=1.0, random_prob_open=1.0, short_history_max=2, long_history_prob=0.0)
    last = {}
    with ArticulatedEnv(ENV) as env:
        for p in (1.0, 0.0):
            kinds = [vd.simulate_trajectory(env, cabinet, "door_hinge", dataclasses.replace(cfg, gt_last_prob=p), s)[0]
                     ["hist/action_kind"][-1] for s in range(8)]
            last[p] = np.mean([k == KIND["gt"] for k in kinds])
    # the reference: always GT; 0: drawn like the other steps, all random here
    assert last[1.0] == 1.0 and last[0.0] == 0.0


# -- determinism, resume, corruption -----------------------------------------------------------


def test_same_params_same_bytes_whatever_the_worker_count(store, objects, tmp_path):
    again = ShardStore(tmp_path / "serial")
    vd.build(again, objects, CFG, ENV, SERIAL, ATTRS, progress=False)
    assert file_bytes(again) == file_bytes(store)
    pooled = ShardStore(tmp_path / "pool")
    vd.build(pooled, objects, CFG, ENV, ExecutorConfig(workers=2), ATTRS, progress=False)
    assert file_bytes(pooled) == file_bytes(store)


def test_other_seed_other_data(store, objects, tmp_path):
    other = ShardStore(tmp_path / "other")
    vd.build(other, objects, dataclasses.replace(CFG, seed=4), ENV, SERIAL, ATTRS, progress=False)
    a, b = file_bytes(other), file_bytes(store)
    assert a.keys() == b.keys() and all(a[n] != b[n] for n in a)


@pytest.mark.slow
def test_ray_backend_gives_the_same_bytes(store, objects, tmp_path):
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False)
    try:
        remote = ShardStore(tmp_path / "ray")
        vd.build(remote, objects, CFG, ENV, ExecutorConfig(backend="ray"), ATTRS, progress=False)
    finally:
        ray.shutdown()
    assert file_bytes(remote) == file_bytes(store)


def crash_once(unit):
    """Worker that dies on the drawer's second chunk the first time (a killed run), else the real one."""
    flag = Path(unit[1])
    if unit[0].joint == "drawer_slide" and unit[0].chunk == 1 and not flag.exists():
        flag.touch()
        raise RuntimeError("simulated kill")
    return vd.make_shard(unit[0])


def test_killed_run_resumes_to_the_same_result(store, objects, tmp_path):
    units = vd.units(objects, CFG, ENV)
    flag = tmp_path / "crashed"
    resumed = ShardStore(tmp_path / "resumed")
    attrs = {**ATTRS, "kind": "verifier", "schema_version": SCHEMA_VERSION, "seed": CFG.seed}
    items = [(name, (u, str(flag))) for name, u in units]
    with pytest.raises(Exception, match="simulated kill"):
        build_shards(resumed, items, crash_once, SERIAL, attrs, progress=False)
    done = resumed.names()
    assert 0 < len(done) < len(units)
    (resumed.root / f".{units[-1][0]}.h5.abc.tmp").write_bytes(b"half a file")  # a killed writer's temp
    report = build_shards(resumed, items, crash_once, SERIAL, attrs, progress=False)
    assert report.skipped == sorted(done) and set(report.built) == {n for n, _ in units} - set(done)
    assert report.removed_temps and not resumed.temp_files()
    assert file_bytes(resumed) == file_bytes(store)


def test_corrupt_shard_is_reported_by_name_and_regenerated(store, objects, tmp_path):
    copy = ShardStore(tmp_path / "copy")
    copy.root.mkdir()
    for n, b in file_bytes(store).items():
        copy.path(n).write_bytes(b)
    victim = copy.names()[1]
    data = copy.path(victim).read_bytes()
    copy.path(victim).write_bytes(data[: len(data) // 2])  # truncated
    with pytest.raises(CorruptShardError, match=victim):
        copy.validate(victim)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        report = vd.build(copy, objects, CFG, ENV, SERIAL, ATTRS, progress=False)
    assert [n for n, _ in report.regenerated] == [victim] and report.built == [victim]
    assert any(victim in str(w.message) for w in caught)
    assert file_bytes(copy) == file_bytes(store)


def test_changed_params_make_shards_stale(store, objects, tmp_path):
    copy = ShardStore(tmp_path / "stale")
    copy.root.mkdir()
    for n, b in file_bytes(store).items():
        copy.path(n).write_bytes(b)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        report = vd.build(copy, objects, CFG, ENV, SERIAL, {**ATTRS, "params": {"changed": True}}, progress=False)
    assert len(report.regenerated) == 4 and all("stale" in r for _, r in report.regenerated)


def test_remove_stale_drops_only_complete_shards_of_another_build(store, tmp_path):
    copy = ShardStore(tmp_path / "drop")
    copy.root.mkdir()
    for n, b in file_bytes(store).items():
        copy.path(n).write_bytes(b)
    assert remove_stale(copy, vd.shard_attrs(CFG, ATTRS)) == []  # this build's own shards stay
    names = copy.names()
    copy.path(names[0]).write_bytes(copy.path(names[0]).read_bytes()[:1000])  # corrupt: build_shards names it
    dropped = remove_stale(copy, vd.shard_attrs(CFG, {**ATTRS, "params": {"changed": 2}}))
    assert dropped == names[1:] and copy.names() == names[:1]


def test_failure_histories_try_the_curated_failures_first_and_never_gt(cabinet):
    cfg = dataclasses.replace(CFG, failure_history_prob=1.0, short_history_max=5)
    with ArticulatedEnv(ENV) as env:
        for s in range(6):
            a, attrs = vd.simulate_trajectory(env, cabinet, "door_hinge", cfg, s)
            kinds = list(a["hist/action_kind"])
            assert 1 <= len(kinds) <= 5 and KIND["gt"] not in kinds
            first = kinds[:3]  # the three curated failures, each once, in a seeded order
            assert len(set(first)) == len(first) and set(first) <= {KIND[c] for c in CURATED}
            # labelled at a state the failures left (nearly) closed
            assert a["obs/opened_fraction"][-1] < ENV.success_threshold
    # 0: no draw is made, so the reference's data is unchanged
    with ArticulatedEnv(ENV) as env:
        plain = vd.simulate_trajectory(env, cabinet, "door_hinge", CFG, 0)[0]
        zero = vd.simulate_trajectory(env, cabinet, "door_hinge", dataclasses.replace(CFG, failure_history_prob=0.0), 0)[0]
    assert all(np.array_equal(plain[k], zero[k]) for k in plain)


def test_object_and_flow_proposals_follow_the_reference_set(cabinet):
    cfg = dataclasses.replace(CFG, object_proposals=6, flow_proposals=5, flow_proposal_noise=0.3)
    off_part = 0
    with ArticulatedEnv(ENV) as env:
        for s in range(4):
            plain = vd.simulate_trajectory(env, cabinet, "door_hinge", CFG, s)[0]
            a = vd.simulate_trajectory(env, cabinet, "door_hinge", cfg, s)[0]
            m = len(plain["prop/kind"])
            # drawn after the reference's proposals: the history and those proposals are unchanged
            assert np.array_equal(a["hist/action_point"], plain["hist/action_point"])
            assert np.array_equal(a["prop/action_point"][:m], plain["prop/action_point"])
            assert list(a["prop/kind"][m:]) == [KIND["object"]] * 6 + [KIND["flow"]] * 5
            pts, part = a["obs/points"][-1], a["obs/part_mask"][-1]
            flow = a["obs/flow"][-1]
            for p, d, k in zip(a["prop/action_point"][m:], a["prop/action_dir"][m:], a["prop/kind"][m:]):
                i = int(np.argmin(((pts - p) ** 2).sum(1)))
                assert np.isclose(np.linalg.norm(d), 1.0, atol=1e-5)
                if k == KIND["object"]:
                    off_part += not part[i]
                else:  # a part point, pushed within a few noise stds of its GT flow direction
                    assert part[i] and np.linalg.norm(flow[i]) > 0
                    assert float(np.dot(d, flow[i] / np.linalg.norm(flow[i]))) > 0.3
            assert np.all(np.isfinite(a["prop/target"])) and len(a["prop/target"]) == m + 11
    assert off_part > 0  # the whole object, not only the part


def test_moved_proposals_pull_like_a_history_step_elsewhere_on_the_part(cabinet):
    cfg = dataclasses.replace(CFG, moved_proposals=4)
    with ArticulatedEnv(ENV) as env:
        for s in range(4):
            a = vd.simulate_trajectory(env, cabinet, "door_hinge", cfg, s)[0]
            kinds, dirs = a["prop/kind"], a["prop/action_dir"]
            carried = dirs[kinds == KIND["history"]]  # the history actions as carried to this state
            moved = np.flatnonzero(kinds == KIND["moved"])
            assert len(moved) == 4 and list(moved) == list(range(len(kinds) - 4, len(kinds)))
            part = a["obs/part_mask"][-1]
            pts = a["obs/points"][-1]
            for j in moved:
                assert np.min(np.abs(carried - dirs[j]).max(1)) < 1e-6  # one history step's direction
                assert part[int(np.argmin(((pts - a["prop/action_point"][j]) ** 2).sum(1)))]  # on the part


def test_curated_spread_draws_the_failures_from_the_flow_quantiles(cabinet):
    cfg = dataclasses.replace(CFG, curated_spread=0.5)
    large_points = set()
    with ArticulatedEnv(ENV) as env:
        for s in range(4):
            a = vd.simulate_trajectory(env, cabinet, "door_hinge", cfg, s)[0]
            pts, part, flow = a["obs/points"][-1], a["obs/part_mask"][-1], a["obs/flow"][-1]
            norms = np.linalg.norm(flow, axis=1)
            moving = part & (norms > 1e-6)
            median = np.quantile(norms[moving], 0.5)
            for p, d, k in zip(a["prop/action_point"], a["prop/action_dir"], a["prop/kind"]):
                if k not in {KIND[c] for c in CURATED}:
                    continue
                i = int(np.argmin(((pts - p) ** 2).sum(1)))
                assert moving[i]
                if k == KIND["curated_large_rev"]:  # the upper half, pushed against its own flow
                    assert norms[i] >= median - 1e-6
                    assert float(np.dot(d, flow[i] / norms[i])) < -0.99
                    large_points.add(i)
                else:
                    assert norms[i] <= median + 1e-6
    assert len(large_points) > 1  # many points, not the GT point alone
