"""Every policy of the pick-up table runs an episode on a rod: the smallest-flow rule, lifts
straight up, per-step lift records, data shards in the shared schema."""

from __future__ import annotations

import numpy as np
import pytest

from have.eval.model_store import ModelStore
from have.eval.outputs import episodes_csv, parse_lifts
from have.eval.policies import PolicyConfig, PolicyParams, build_policy
from have.eval.rollout import run_episode
from have.sim.index import load_index
from have.uneven.assets import build_uneven_assets
from have.uneven.config import UnevenEnvConfig, UnevenObjectsConfig
from have.uneven.env import UnevenEnv

ENV = UnevenEnvConfig(points=256, image_size=96)
TABLE = ["flowbot3d", "flowbothd", "generator_only", "cond_diffusion", "have", "have_cond", "oracle_sampler"]


@pytest.fixture(scope="module")
def rods(tmp_path_factory):
    cfg = UnevenObjectsConfig(rod_alphas=[-0.4, 0.4], unseen_counts={"knife": 1})
    return load_index(build_uneven_assets(cfg, tmp_path_factory.mktemp("uneven") / "assets"))


@pytest.mark.parametrize("name", TABLE + ["oracle", "random"])
def test_every_table_policy_runs_a_pickup_episode(name, rods, tiny_models):
    cfg = PolicyConfig.for_env(3, ENV, PolicyParams(device="cpu"))
    assert cfg.rule == {"largest": False, "direction": (0.0, 0.0, 1.0)}
    policy = build_policy(name, ModelStore(tiny_models, "fullset"), cfg)
    decisions = []

    class Watch:
        def reset(self, env):
            pass

        def step(self, t, decision, result):
            decisions.append(decision)

    with UnevenEnv(ENV) as env:
        rec = run_episode(env, policy, rods.get("rod_a+0.4"), "lift", steps=3, seed=1, observer=Watch())
    assert rec["kind"] == "lift" and 1 <= rec["steps"] == len(rec["lifts"]) <= 3
    assert rec["success"] == (abs(rec["lifts"][-1][1]) <= ENV.tilt_threshold and not rec["lifts"][-1][2])
    if name != "random":  # every learned and oracle policy lifts straight up
        assert all(np.allclose(np.asarray(d.dirs).reshape(-1, 3), [0, 0, 1]) for d in decisions)
    if name == "oracle":
        assert rec["success"] and rec["steps"] == 1
    back = parse_lifts(episodes_csv([rec]).splitlines()[1].split(",")[-1])
    np.testing.assert_allclose([b[:2] for b in back], [r[:2] for r in rec["lifts"]], atol=1e-5)


def test_lift_trajectories_use_the_shared_verifier_schema(rods, tmp_path):
    import dataclasses

    from have.data.config import VerifierDataConfig
    from have.data.lift_data import simulate_lift_trajectory
    from have.uneven.interval import history_target, proposal_target

    cfg = VerifierDataConfig(seed=0, trajectories_per_joint=1, trajectories_per_shard=1, long_history_prob=0.0,
                             long_history_max=10, short_history_max=10, random_prob_closed=0.8, random_prob_open=0.2,
                             open_threshold=0.1, gt_last_prob=1.0, curated_fraction=0.5, curated_proposals=3,
                             uniform_proposals=7, score_scale=0.1, min_best_score=0.1, target_reference="gt",
                             truncate_at_success=False, viewpoint="random")
    rod = rods.get("rod_a-0.4")
    with UnevenEnv(ENV) as env:
        arrays, attrs = simulate_lift_trajectory(env, rod, "lift", cfg, seed=5)
        again, _ = simulate_lift_trajectory(env, rod, "lift", dataclasses.replace(cfg), seed=5)
        x = [env.lift_coordinate(p) for p in arrays["hist/action_point"]]
        px = [env.lift_coordinate(p) for p in arrays["prop/action_point"]]
    L = attrs["history_length"]
    assert 1 <= L <= 10 and arrays["obs/points"].shape == (L + 1, ENV.points, 3)
    assert attrs["num_proposals"] == L + 1 + 10 and arrays["prop/kind"][attrs["gt_proposal"]] == 0
    assert not (np.abs(arrays["hist/delta_q"]) > 1).any()
    com = rod.meta["com"][0]
    np.testing.assert_allclose(arrays["hist/target"], history_target(np.clip(x, -0.4, 0.4), com, 1.0,
                                                                     np.zeros(L, bool)), atol=2e-2)
    np.testing.assert_allclose(arrays["prop/target"], proposal_target(px, com, 1.0), atol=1e-5)
    assert arrays["prop/target"][attrs["gt_proposal"]] == arrays["prop/target"].max()
    for k, v in arrays.items():  # a pure function of the seed
        np.testing.assert_array_equal(v, again[k], err_msg=k)


def test_informed_history_lifts_stay_inside_the_com_interval(rods):
    """With informed_history_prob 1 every lift after the first lies where the earlier tilts allow
    the CoM to be (the sides read back from the history targets' signs)."""
    from have.data.config import VerifierDataConfig
    from have.data.lift_data import simulate_lift_trajectory

    cfg = VerifierDataConfig(seed=0, trajectories_per_joint=1, trajectories_per_shard=1, long_history_prob=0.0,
                             long_history_max=10, short_history_max=10, random_prob_closed=0.8, random_prob_open=0.2,
                             open_threshold=0.1, gt_last_prob=1.0, curated_fraction=0.5, curated_proposals=3,
                             uniform_proposals=7, score_scale=0.1, min_best_score=0.1, target_reference="gt",
                             truncate_at_success=False, viewpoint="random", informed_history_prob=1.0)
    checked = 0
    with UnevenEnv(ENV) as env:
        for seed in range(6):
            arrays, _ = simulate_lift_trajectory(env, rods.get("rod_a+0.4"), "lift", cfg, seed=seed)
            x = np.array([env.lift_coordinate(p) for p in arrays["hist/action_point"]])
            side = np.sign(arrays["hist/target"])  # > 0: lifted on the CoM's +x side
            for t in range(1, len(x)):
                lo = max([-0.5] + [x[i] for i in range(t) if side[i] < 0])
                hi = min([0.5] + [x[i] for i in range(t) if side[i] > 0])
                assert lo - 0.01 <= x[t] <= hi + 0.01, (seed, t, x[: t + 1], side[: t + 1])
                checked += 1
    assert checked >= 10
