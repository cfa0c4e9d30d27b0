"""Policies of the closed-loop evaluation (have.eval.policies, have.eval.model_store, have.eval.flow_estimate):
every registered name builds from real tiny checkpoints and acts in a real episode; the oracle
verifier's choice; FlowBotHD's consistency check and switch-grasp; the verifier's history
(truncation, deterministic subsampling); the observation-flow estimator on real env steps."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from have.eval.flow_estimate import ESTIMATOR_NAME, estimate_flow
from have.eval.model_store import ModelStore
from have.eval.policies import (
    POLICY_GROUPS,
    POLICY_LABELS,
    POLICY_NAMES,
    CondSampler,
    DiffusionSampler,
    FlowBotHDPolicy,
    OracleScorer,
    PolicyConfig,
    PolicyParams,
    VerifiedPolicy,
    VerifierScorer,
    build_policy,
    combine_max_history,
)
from have.eval.interface import Decision, Policy, Proposals, Step
from have.sim.articulated import ArticulatedEnv, Observation

TASK = "fullset"  # the task of the tiny_models fixture


@pytest.fixture(scope="module")
def store(tiny_models):
    return ModelStore(tiny_models, TASK, device="cpu")


def _episode(env, policy, obj, steps, seed):
    """A minimal closed loop (the rollout engine's contract): returns (history, decisions)."""
    obs = env.reset(obj, obj.joints[0].name, seed=seed, viewpoint="fixed")
    policy.reset(env, seed)
    history, decisions = [], []
    for _ in range(steps):
        d = policy.act(obs, history)
        assert isinstance(d, Decision)
        assert d.points.shape == d.dirs.shape and d.points.ndim == 2 and d.points.shape[1] == 3
        assert 1 <= len(d.points) <= env.cfg.top_k and np.all(np.isfinite(d.points))
        norms = np.linalg.norm(d.dirs, axis=1)  # unit directions (zero only where a flow has no motion)
        assert np.all((np.abs(norms - 1.0) < 1e-4) | (norms == 0.0)) and norms[0] > 0
        res = env.step(d.points, d.dirs)
        history.append(Step.from_result(obs, d, res))
        decisions.append(d)
        obs = res.obs
    return history, decisions


# -- registry ------------------------------------------------------------------------------------

def test_registry_tables_cover_every_name():
    assert len(set(POLICY_NAMES)) == len(POLICY_NAMES) == 20
    assert set(POLICY_LABELS) == set(POLICY_NAMES) == set(POLICY_GROUPS)
    assert set(POLICY_GROUPS.values()) == {"Baselines", "Ours", "Ours (Oracle)", "Ablations", "Analysis", "Reference"}
    assert ESTIMATOR_NAME in POLICY_LABELS["have_est_flow"]
    assert POLICY_LABELS["flowbothd"] != POLICY_LABELS["flowbothd_cc"]


def test_names_checked_by_params_yaml_are_the_registry_s():
    """params.yaml's evaluate.policies is checked against have.eval.config.POLICY_NAMES (no torch
    there); they are the very names build_policy accepts (each builds: test_every_policy_builds_and_acts)."""
    import have.eval.config as light
    from have.eval.policies import VERIFIER_POLICIES

    assert POLICY_NAMES is light.POLICY_NAMES and PolicyParams is light.PolicyParams
    assert set(VERIFIER_POLICIES) <= set(POLICY_NAMES)


def test_unknown_policy_name_lists_the_names(store, tiny_cfg):
    with pytest.raises(ValueError) as e:
        build_policy("hav", store, tiny_cfg)
    assert "'hav'" in str(e.value) and all(n in str(e.value) for n in POLICY_NAMES)


def test_missing_checkpoint_names_path_and_stage(tmp_path, tiny_cfg):
    empty = ModelStore(tmp_path, "doors")
    msg = r"verifier.*doors/sparse_action/model\.pt.*train_verifier@doors"
    with pytest.raises(FileNotFoundError, match=msg):
        build_policy("have_sparse_action", empty, tiny_cfg)
    with pytest.raises(FileNotFoundError, match="train_generator@doors"):
        build_policy("generator_only", empty, tiny_cfg)


def test_model_store_caches_and_overrides(tiny_models, tiny_verifier_inputs, tmp_path):
    s = ModelStore(tiny_models, TASK)
    assert s.generator() is s.generator() and s.verifier("small") is s.verifier("small")
    assert s.verifier_inputs("have") == tiny_verifier_inputs
    # an older model.pt without the recorded inputs: all points, all history
    from have.models.verifier import save_verifier

    old = tmp_path / "old.pt"
    save_verifier(s.verifier("have"), None, old, extra={"epoch": 3})
    o = ModelStore(tiny_models, TASK, overrides={"verifier:have": str(old)})
    assert o.verifier_inputs("have") == {"points": 0, "max_history": 0}
    assert o.verifier_inputs("small") == tiny_verifier_inputs
    with pytest.raises(ValueError, match="override"):
        ModelStore(tiny_models, TASK, overrides={"generatr": "x"})
    missing = ModelStore(tiny_models, TASK, overrides={"generator": str(tmp_path / "nope.pt")})
    with pytest.raises(FileNotFoundError, match="override"):
        missing.generator()


@pytest.mark.parametrize("name", POLICY_NAMES)
def test_every_policy_builds_and_acts(name, store, tiny_objects, tiny_env_cfg, tiny_cfg):
    pytest.importorskip("have.eval.guidance") if name == "classifier_guidance" else None
    policy = build_policy(name, store, tiny_cfg)
    assert isinstance(policy, Policy) and policy.name == name
    with ArticulatedEnv(tiny_env_cfg) as env:
        history, decisions = _episode(env, policy, tiny_objects[0], steps=3, seed=11)
        # the same seed replays the same actions (a fresh env: nothing carried over)
        again = _episode(env, policy, tiny_objects[0], steps=3, seed=11)[1]
    for a, b in zip(decisions, again):
        np.testing.assert_array_equal(a.points, b.points)
        np.testing.assert_array_equal(a.dirs, b.dirs)
    if name.startswith("have") or name == "oracle_sampler":
        assert decisions[0].info["scores"] is None  # step 0: one generator sample, no verifier
        n = tiny_cfg.samples + (1 if name == "oracle_sampler" else 0)
        assert all(len(d.info["scores"]) == n for d in decisions[1:])
        assert all(d.verifier_s > 0 for d in decisions[1:])


def test_privileged_policies_return_no_action_without_a_visible_part(store, tiny_objects, tiny_env_cfg, tiny_cfg):
    with ArticulatedEnv(tiny_env_cfg) as env:
        obs = env.reset(tiny_objects[0], tiny_objects[0].joints[0].name, seed=0, viewpoint="fixed")
        hidden = dataclasses.replace(obs, part_mask=np.zeros_like(obs.part_mask))
        rnd = build_policy("random", store, tiny_cfg)
        rnd.reset(env, 0)
        d = rnd.act(hidden, [])
        assert d.points.shape == (0, 3) and d.info["no_visible_part"]
        d = rnd.act(obs, [])  # with the part visible: a point of the part
        assert obs.part_mask[np.flatnonzero((obs.points == d.points[0]).all(1))].all()
        orc = build_policy("oracle", store, tiny_cfg)
        orc.reset(env, 0)
        d = orc.act(obs, [])
        gt_p, gt_d = env.gt_candidates(obs, k=tiny_cfg.top_k)
        np.testing.assert_allclose(d.points, gt_p, atol=1e-6)
        np.testing.assert_allclose(d.dirs, gt_d, atol=1e-6)


def test_generator_adapter_matches_the_one_sample_rule_and_batches(store, tiny_objects, tiny_env_cfg):
    """One sample = have.train.generator_eval.model_policy's action (same subsampling rule and
    noise for a seed); N samples come from one batched call, each with its own top-k."""
    from have.train.generator_eval import model_policy

    gen = store.generator()
    with ArticulatedEnv(tiny_env_cfg) as env:
        obs = env.reset(tiny_objects[0], tiny_objects[0].joints[0].name, seed=0, viewpoint="fixed")
        ref_p, ref_d = model_policy(gen, 3)(env, obs, 1234)
    s = DiffusionSampler(gen, 3, "cpu")
    one = s.propose(obs.points, 1, [], 1234)
    np.testing.assert_allclose(one.candidates[0], ref_p, atol=1e-6)
    np.testing.assert_allclose(one.candidate_dirs[0], ref_d, atol=1e-6)
    many = s.propose(obs.points, 4, [], 1234)
    assert many.candidates.shape == (4, 3, 3) and many.cloud.shape == (gen.cfg.points, 3)
    np.testing.assert_array_equal(many.points, many.candidates[:, 0])
    _, flows = s.sample_flows(obs.points, 4, [], 1234)
    assert flows.shape == (4, gen.cfg.points, 3) and not torch.equal(flows[0], flows[1])  # the samples differ
    # every proposal's candidates are cloud points, ordered by its flow's magnitude
    assert all((many.cloud == c).all(1).any() for c in many.candidates.reshape(-1, 3))


def test_verified_policy_executes_the_argmax_proposal(store, tiny_objects, tiny_env_cfg, tiny_cfg):
    policy = build_policy("have", store, tiny_cfg)
    with ArticulatedEnv(tiny_env_cfg) as env:
        history, decisions = _episode(env, policy, tiny_objects[0], steps=2, seed=5)
        obs = env.obs
        d = policy.act(obs, history)
    props = policy.generator.propose(obs.points, tiny_cfg.samples, history,
                                     _gen_seed(policy.seed, len(history)))
    c = d.info["chosen"]
    assert c == int(np.argmax(d.info["scores"]))
    np.testing.assert_array_equal(d.points, props.candidates[c])
    scores = policy.scorer.score(obs, props, history, _dseed(policy.seed, len(history)))
    np.testing.assert_allclose(scores, d.info["scores"], rtol=1e-5, atol=1e-6)


def _dseed(seed, step):
    from have.eval.policies import decision_seed

    return decision_seed(seed, step)


def _gen_seed(seed, step):
    from have.executor import derive_seed

    return derive_seed(_dseed(seed, step), "generator")


# -- oracle verifier -----------------------------------------------------------------------------

def _props(points, dirs):
    points, dirs = np.asarray(points, np.float32), np.asarray(dirs, np.float32)
    return Proposals(points, dirs, points[:, None], dirs[:, None], points)


def test_oracle_verifier_picks_the_proposal_closest_to_gt(tiny_objects, tiny_env_cfg):
    with ArticulatedEnv(tiny_env_cfg) as env:
        obs = env.reset(tiny_objects[0], tiny_objects[0].joints[0].name, seed=2, viewpoint="fixed")
        gt = env.gt_flow(obs)
        scorer = OracleScorer()
        scorer.reset(env, 0)
        best = int(np.argmax(np.linalg.norm(gt, axis=1)))
        static = int(np.flatnonzero(~obs.part_mask)[0])
        g = gt[best] / np.linalg.norm(gt[best])
        perp = np.cross(g, [0.0, 0.0, 1.0]) if abs(g[2]) < 0.9 else np.cross(g, [1.0, 0.0, 0.0])
        perp /= np.linalg.norm(perp)
        rng = np.random.default_rng(0)
        for trial in range(5):  # the GT action at a random slot among wrong ones
            pts = [obs.points[best], obs.points[best], obs.points[static], obs.points[best]]
            dirs = [-g, perp, g, 0.6 * g + 0.8 * perp]  # reversed, orthogonal, off the part, 53 deg off
            slot = int(rng.integers(0, 5))
            pts.insert(slot, obs.points[best])
            dirs.insert(slot, g)
            s = scorer.score(obs, _props(pts, dirs), [], 0)
            assert int(np.argmax(s)) == slot
            assert s[slot] == pytest.approx(1.0, abs=1e-5)
        # more leverage wins at the same alignment: a moving point with a smaller GT flow scores less
        part = np.flatnonzero(obs.part_mask & (np.linalg.norm(gt, axis=1) > 1e-3))
        weak = int(part[np.argmin(np.linalg.norm(gt[part], axis=1))])
        s = scorer.score(obs, _props([obs.points[weak], obs.points[best]],
                                     [gt[weak] / np.linalg.norm(gt[weak]), g]), [], 0)
        assert int(np.argmax(s)) == 1


# -- FlowBotHD -----------------------------------------------------------------------------------

def _obs(points, poses):
    P = len(points)
    return Observation(points=np.asarray(points, np.float32), link_ids=np.zeros(P, np.int32),
                       part_mask=np.ones(P, bool), link_poses=poses, q=0.0, opened_fraction=0.0,
                       eye=np.zeros(3), target=np.zeros(3), visible_pixels=P, visible_part_pixels=P)


def _poses(shift=(0.0, 0.0, 0.0)):
    """Link poses (2, 4, 4): base at the identity, link 0 translated by ``shift``."""
    p = np.tile(np.eye(4), (2, 1, 1))
    p[1, :3, 3] = shift
    return p


def _step(cloud, contact, poses_before, hit_limit=False, action_dir=(1.0, 0.0, 0.0)):
    P = len(cloud)
    return Step(points_before=np.asarray(cloud, np.float32), action_point=np.asarray(contact, np.float32),
                action_dir=np.asarray(action_dir, np.float32), flow=np.zeros((P, 3), np.float32),
                points_after=np.asarray(cloud, np.float32), progress=0.0, opened_fraction=0.0, contact=True,
                on_part=True, hit_limit=hit_limit, contact_point=np.asarray(contact, np.float32), contact_link=0,
                link_poses_before=poses_before)


class ScriptedSampler:
    """A stand-in generator with known flows: round r returns ``rounds[r]`` (n flows on a fixed
    cloud); records the histories it was given."""

    def __init__(self, cloud, rounds):
        self.cloud, self.rounds, self.calls = np.asarray(cloud, np.float32), rounds, []

    def sample_flows(self, points, n, history, seed):
        self.calls.append((n, len(history)))
        r = min(len(self.calls) - 1, len(self.rounds) - 1)
        f = np.asarray(self.rounds[r], np.float32)
        assert len(f) == n
        return torch.as_tensor(self.cloud), torch.as_tensor(f)


def _flow_along(cloud, direction, peak_index, peak=1.0, rest=0.5):
    f = np.tile(np.asarray(direction, np.float32) * rest, (len(cloud), 1))
    f[peak_index] = np.asarray(direction, np.float32) * peak
    return f


CLOUD = np.array([[0.0, 0.0, 0.0], [0.0, 0.3, 0.0], [0.0, 0.0, 0.3], [0.0, 0.3, 0.3], [0.1, 0.1, 0.1]], np.float32)


def _hd(sampler, cc, samples=3, **params):
    cfg = PolicyConfig(samples=samples, top_k=2, params=PolicyParams(device="cpu", **params))
    pol = FlowBotHDPolicy("flowbothd_cc" if cc else "flowbothd", sampler, cfg, cc=cc)
    pol.reset(None, 0)
    return pol


def test_flowbothd_cc_keeps_only_proposals_consistent_with_the_last_pull():
    # one successful pull: the contact (on link 0) moved 0.1 m along +x
    hist = [_step(CLOUD, CLOUD[4], _poses())]
    obs = _obs(CLOUD + [0.1, 0, 0], _poses((0.1, 0.0, 0.0)))
    # round 0: reversed, orthogonal, consistent (cos 0.9) -> the third is taken
    good = np.array([0.9, np.sqrt(1 - 0.81), 0.0])
    flows = [_flow_along(CLOUD, [-1, 0, 0], 0), _flow_along(CLOUD, [0, 1, 0], 1), _flow_along(CLOUD, good, 2)]
    s = ScriptedSampler(CLOUD, [flows])
    pol = _hd(s, cc=True, switch_threshold=10.0, cc_cosine=0.8)  # threshold 10: never switch for leverage
    d = pol.act(obs, hist)
    assert d.info["consistent"] and d.info["rounds"] == 1 and s.calls == [(3, 1)]
    # the grasp is kept at the held point (contact moved with its link), direction = flow there
    np.testing.assert_allclose(d.points[0], CLOUD[4] + [0.1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(d.dirs[0], good, atol=1e-6)
    # the only inconsistent rounds: re-sampled cc_max_resamples times, then the first flow unfiltered
    bad = [_flow_along(CLOUD, [-1, 0, 0], 0), _flow_along(CLOUD, [0, 0, 1], 3), _flow_along(CLOUD, [0, -1, 0], 1)]
    s2 = ScriptedSampler(CLOUD, [bad])
    d2 = _hd(s2, cc=True, switch_threshold=10.0, cc_max_resamples=4).act(obs, hist)
    assert not d2.info["consistent"] and d2.info["rounds"] == 5 and len(s2.calls) == 5
    np.testing.assert_allclose(d2.dirs[0], [-1, 0, 0], atol=1e-6)
    # a consistent flow in the third round ends the search there
    s3 = ScriptedSampler(CLOUD, [bad, bad, flows])
    d3 = _hd(s3, cc=True, switch_threshold=10.0, cc_max_resamples=4).act(obs, hist)
    assert d3.info["consistent"] and d3.info["rounds"] == 3
    np.testing.assert_allclose(d3.dirs[0], good, atol=1e-6)


def test_flowbothd_cc_history_and_reference_skip_pulls_that_did_not_move():
    # step 0 moved the contact 0.1 m along +x; step 1 touched but nothing moved (below cc_min_move)
    hist = [_step(CLOUD, CLOUD[4], _poses()), _step(CLOUD, CLOUD[0], _poses((0.1, 0.0, 0.0)))]
    obs = _obs(CLOUD, _poses((0.1, 0.0, 0.0)))
    flows = [_flow_along(CLOUD, [0, 1, 0], 1), _flow_along(CLOUD, [1, 0, 0], 2), _flow_along(CLOUD, [0, 0, 1], 3)]
    s = ScriptedSampler(CLOUD, [flows])
    d = _hd(s, cc=True, cc_min_move=0.01).act(obs, hist)
    assert s.calls == [(3, 1)]  # the diffuser saw only the pull that moved
    np.testing.assert_allclose(d.dirs[0], [1, 0, 0], atol=1e-6)  # reference: the first pull's +x
    # without CC: one flow, the whole history, no filtering
    s0 = ScriptedSampler(CLOUD, [flows[:1]])
    d0 = _hd(s0, cc=False).act(obs, hist)
    assert s0.calls == [(1, 2)] and not d0.info["filtered"]


def test_flowbothd_switch_grasp_keeps_or_switches():
    hist = [_step(CLOUD, CLOUD[4], _poses())]
    obs = _obs(CLOUD, _poses())
    held = CLOUD[4]
    # best flow 1.0 at point 0, 0.9 at the held point: difference 0.1 < 0.2 -> keep
    f = _flow_along(CLOUD, [1, 0, 0], 0, peak=1.0, rest=0.3)
    f[4] = [0.9, 0, 0]
    d = _hd(ScriptedSampler(CLOUD, [[f]]), cc=False, switch_threshold=0.2).act(obs, hist)
    assert d.info["kept_grasp"]
    np.testing.assert_allclose(d.points[0], held, atol=1e-6)
    np.testing.assert_allclose(d.points[1], CLOUD[0], atol=1e-6)  # then the best point as a fallback
    # 0.5 at the held point: difference 0.5 > 0.2 -> switch to the best point
    f2 = f.copy()
    f2[4] = [0.5, 0, 0]
    d2 = _hd(ScriptedSampler(CLOUD, [[f2]]), cc=False, switch_threshold=0.2).act(obs, hist)
    assert not d2.info["kept_grasp"]
    np.testing.assert_allclose(d2.points[0], CLOUD[0], atol=1e-6)
    # the last pull hit a joint limit: switch even when the held point is good
    hist_lim = [_step(CLOUD, CLOUD[4], _poses(), hit_limit=True)]
    d3 = _hd(ScriptedSampler(CLOUD, [[f]]), cc=False, switch_threshold=0.2).act(obs, hist_lim)
    assert not d3.info["kept_grasp"]
    np.testing.assert_allclose(d3.points[0], CLOUD[0], atol=1e-6)
    # no contact in the last step: nothing is held, act on the best point
    no_contact = dataclasses.replace(hist[0], contact=False, contact_point=None, contact_link=None)
    d4 = _hd(ScriptedSampler(CLOUD, [[f]]), cc=False).act(obs, [no_contact])
    assert not d4.info["kept_grasp"]


def test_flowbothd_conditions_on_the_last_hd_history_len_steps(store, tiny_objects, tiny_env_cfg):
    cond = store.cond_generator()
    s = CondSampler(cond, 3, "cpu", history_len=1)
    assert cond.cfg.history_len == 2 and s.history_len == 1
    hist = [_step(CLOUD, CLOUD[i], _poses()) for i in range(3)]
    assert [st.action_point.tolist() for st in s.kept(hist)] == [CLOUD[2].tolist()]
    assert len(CondSampler(cond, 3, "cpu", history_len=0).kept(hist)) == 3
    assert len(CondSampler(cond, 3, "cpu").kept(hist)) == 2  # the checkpoint's history_len


# -- the verifier's history ----------------------------------------------------------------------

def _real_history(env, obj, steps, seed):
    obs = env.reset(obj, obj.joints[0].name, seed=seed, viewpoint="fixed")
    hist = []
    for _ in range(steps):
        pts, dirs = env.gt_candidates()
        if len(pts) == 0:
            pts, dirs = obs.points[:1], np.array([[-1.0, 0.0, 0.0]])
        d = Decision(np.asarray(pts, np.float32), np.asarray(dirs, np.float32))
        res = env.step(d.points, d.dirs)
        hist.append(Step.from_result(obs, d, res))
        obs = res.obs
    return obs, hist


def test_verifier_history_truncation_and_deterministic_subsampling(store, tiny_objects, tiny_env_cfg,
                                                                   tiny_verifier_inputs):
    assert combine_max_history(0, 0) == 0 and combine_max_history(0, 3) == 3 and combine_max_history(5, 3) == 3
    assert combine_max_history(2, 0) == 2
    with ArticulatedEnv(tiny_env_cfg) as env:
        obs, hist = _real_history(env, tiny_objects[0], 5, seed=4)
    v = store.verifier("have")
    sc = VerifierScorer(v, points=16, max_history=3)
    sc.reset(None, 7)
    cur, h = sc.inputs(obs, hist, seed=1)
    assert cur.shape == (16, 3) and h["points_before"].shape == (3, 16, 3) and h["action_point"].shape == (3, 3)
    np.testing.assert_array_equal(h["action_point"], np.stack([s.action_point for s in hist[-3:]]))
    # a step's points_before and flow share indices; o_i as "after" of step i == "before" of step i+1
    for k in range(3):
        i = 2 + k
        rows = [np.flatnonzero((hist[i].points_before == p).all(1))[0] for p in h["points_before"][k]]
        np.testing.assert_array_equal(h["flow"][k], hist[i].flow[rows])
    np.testing.assert_array_equal(h["points_after"][0], h["points_before"][1])
    np.testing.assert_array_equal(h["points_after"][2], cur)  # the last step's result is the current cloud
    # deterministic per episode seed, different across episode seeds, independent of the decision seed
    sc2 = VerifierScorer(v, points=16, max_history=3)
    sc2.reset(None, 7)
    cur2, h2 = sc2.inputs(obs, hist, seed=99)
    np.testing.assert_array_equal(cur, cur2)
    np.testing.assert_array_equal(h["points_before"], h2["points_before"])
    sc2.reset(None, 8)
    assert not np.array_equal(sc2.inputs(obs, hist, seed=1)[0], cur)
    # all history (0), all points (0)
    full = VerifierScorer(v, points=0, max_history=0)
    full.reset(None, 7)
    c3, h3 = full.inputs(obs, hist, 1)
    assert c3.shape == obs.points.shape and h3["points_before"].shape[0] == 5
    # flow noise: seeded by the decision, zero-mean with the requested std
    noisy = VerifierScorer(v, points=0, max_history=0, flow_noise=0.05)
    noisy.reset(None, 7)
    a, b = noisy.inputs(obs, hist, 1)[1]["flow"], noisy.inputs(obs, hist, 1)[1]["flow"]
    np.testing.assert_array_equal(a, b)
    diff = a - h3["flow"]
    assert abs(diff.std() - 0.05) < 0.005 and abs(diff.mean()) < 0.005
    assert not np.array_equal(noisy.inputs(obs, hist, 2)[1]["flow"], a)
    # the policy applies min(params.max_history, trained max_history)
    pol = build_policy("have", store, PolicyConfig(samples=2, top_k=2, params=PolicyParams(max_history=0, device="cpu")))
    assert pol.scorer.max_history == tiny_verifier_inputs["max_history"]
    assert pol.scorer.points == tiny_verifier_inputs["points"]
    pol2 = build_policy("have", store, PolicyConfig(samples=2, top_k=2, params=PolicyParams(max_history=1, device="cpu")))
    assert pol2.scorer.max_history == 1


def test_est_flow_policy_feeds_the_estimator(store, tiny_objects, tiny_env_cfg, tiny_cfg):
    with ArticulatedEnv(tiny_env_cfg) as env:
        obs, hist = _real_history(env, tiny_objects[0], 2, seed=4)
    pol = build_policy("have_est_flow", store, tiny_cfg)
    pol.reset(None, 3)
    _, h = pol.scorer.inputs(obs, hist, 0)
    sc = VerifierScorer(store.verifier("have"), points=pol.scorer.points, max_history=pol.scorer.max_history)
    sc.reset(None, 3)
    _, hg = sc.inputs(obs, hist, 0)
    np.testing.assert_array_equal(h["points_before"], hg["points_before"])
    idx = [np.flatnonzero((hist[-1].points_before == p).all(1))[0] for p in h["points_before"][-1]]
    est = estimate_flow(hist[-1].points_before, hist[-1].points_after)
    np.testing.assert_allclose(h["flow"][-1], est[idx])


def test_user_generator_keeps_the_verifier(store, tiny_objects, tiny_env_cfg, tiny_cfg):
    """A generator of one's own behind VerifiedPolicy: the verifier scores its proposals and the
    policy executes the best-scored one (not, say, the first)."""
    class Fixed:
        def __init__(self):
            self.proposed = []

        def propose(self, points, n, history, seed):
            rng = np.random.default_rng(seed)
            idx = rng.choice(len(points), size=(n, 2))
            dirs = np.tile([-1.0, 0.0, 0.0], (n, 2, 1)).astype(np.float32)
            self.proposed.append(Proposals(points[idx[:, 0]], dirs[:, 0], points[idx], dirs, points))
            return self.proposed[-1]

    gen = Fixed()
    pol = VerifiedPolicy("mine", gen, store.verifier("have"), tiny_cfg, verifier_points=16)
    with ArticulatedEnv(tiny_env_cfg) as env:
        _, decisions = _episode(env, pol, tiny_objects[0], steps=4, seed=1)
    chosen = []
    for d, props in zip(decisions[1:], gen.proposed[1:]):
        scores = d.info["scores"]
        assert len(scores) == tiny_cfg.samples and np.ptp(scores) > 0  # a real choice among the proposals
        assert d.info["chosen"] == int(np.argmax(scores))
        np.testing.assert_array_equal(d.points, props.candidates[d.info["chosen"]])
        chosen.append(d.info["chosen"])
    assert any(c != 0 for c in chosen)  # the pick is the verifier's, not the generator's first sample


# -- the observation-flow estimator --------------------------------------------------------------

def test_estimated_flow_matches_gt_on_real_steps(tiny_objects):
    """Over real oracle steps of a procedural cabinet: on the points that moved, the median
    estimation error is well below the flow magnitude; static points stay (nearly) still."""
    from have.sim.articulated import EnvConfig

    rel, static = [], []
    with ArticulatedEnv(EnvConfig(points=512, image_size=128)) as env:
        for obj in tiny_objects:
            obs = env.reset(obj, obj.joints[0].name, seed=1, viewpoint="fixed")
            for _ in range(3):
                res = env.oracle_step()
                gt = res.obs_flow
                mag = np.linalg.norm(gt, axis=1)
                est = estimate_flow(obs.points, res.obs.points)
                err = np.linalg.norm(est - gt, axis=1)
                moved, still = mag > 0.02, mag < 1e-6
                if moved.sum() > 10:
                    rel.append(np.median(err[moved]) / np.median(mag[moved]))
                static.append(np.median(err[still]))
                obs = res.obs
    assert len(rel) >= 3
    assert np.median(rel) < 0.5, rel
    assert max(static) < 1e-6 and np.mean(static) < 1e-6, static
    # nothing moved: no flow at all
    assert not estimate_flow(obs.points, obs.points).any()
