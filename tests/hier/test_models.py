"""Sub-goal models, their training examples, the rigid fit and the evaluation summary
(have.models.subgoal, have.train.hier_train, have.hier.reach, have.eval.hier_eval); no simulator."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from have.eval.hier_eval import summarize
from have.hier.config import HierConfig, HierDemosConfig, HierEvalConfig, HierTrainConfig
from have.hier.demos import Demo
from have.hier.reach import rigid_fit
from have.models.chunk_policy import ChunkPolicy
from have.models.configs import ChunkPolicyConfig, SubgoalConfig, SubgoalVerifierConfig
from have.models.subgoal import SubgoalGenerator, SubgoalVerifier
from have.train.hier_train import ChunkExamples, SubgoalExamples, VerifierExamples, point_subsets

GEN = SubgoalConfig(scene_points=24, gripper_points=12, feat_dim=16, hidden=16, depth=1, heads=2, diffusion_steps=30,
                    sample_steps=4)
VER = SubgoalVerifierConfig(scene_points=24, gripper_points=12, width=16, hidden=16)
LOW = ChunkPolicyConfig(scene_points=24, gripper_points=12, width=16, hidden=32, depth=1, horizon=4, action_steps=2,
                        diffusion_steps=30, sample_steps=4)


def _demo(seed: int, T: int = 12) -> Demo:
    """A hand-made demo: the gripper (a small cluster) moves to an object and back, closing at step 4."""
    rng = np.random.default_rng(seed)
    scene = np.repeat(rng.normal(0, 0.05, (1, 40, 3)), T, 0).astype(np.float32)
    grip = rng.normal(0, 0.01, (20, 3)) + [0.2, 0.0, 0.2]
    path = np.linspace(0, 1, T)[:, None, None] * np.array([-0.2, 0.0, -0.2])
    actions = np.zeros((T, 7), np.float32)
    actions[4:9, 6] = 1.0  # closed from step 4 to 8: critical frames 4, 9, 11
    return Demo(seed, actions, np.zeros((T, 5)), scene, (grip[None] + path).astype(np.float32),
                np.zeros((T, 3), np.float32), np.zeros((T, 4), np.float32))


def _batch(n: int, rng: np.random.Generator) -> dict:
    """Scenes with one object cluster at a random place; the goal: the gripper moved onto it."""
    scene = rng.normal(0, 0.1, (n, 24, 3))
    obj = rng.uniform(-0.2, 0.2, (n, 1, 3))
    scene[:, :8] = obj + rng.normal(0, 0.005, (n, 8, 3))
    gripper = rng.normal(0, 0.01, (n, 12, 3)) + [0.0, 0.3, 0.2]
    goal = gripper - gripper.mean(1, keepdims=True) + obj
    f = lambda x: torch.as_tensor(x, dtype=torch.float32)  # noqa: E731
    return {"scene": f(scene), "gripper": f(gripper), "goal": f(goal)}


def test_generator_trains_a_step_and_samples_deterministically():
    torch.manual_seed(0)
    model = SubgoalGenerator(GEN)
    b = _batch(4, np.random.default_rng(0))
    loss, parts = model.loss(b)
    assert torch.isfinite(loss) and set(parts) == {"mse"}
    loss.backward()
    assert all(p.grad is not None for p in model.parameters() if p.requires_grad)
    model.eval()
    a = model.sample(b["scene"][:2], b["gripper"][:2], n=3, generator=torch.Generator().manual_seed(1))
    again = model.sample(b["scene"][:2], b["gripper"][:2], n=3, generator=torch.Generator().manual_seed(1))
    assert a.shape == (2, 3, 12, 3) and torch.equal(a, again)
    # displacements stay inside the clamp (clip_x0 x disp_scale per axis)
    assert (a - b["gripper"][:2, None]).abs().max() <= GEN.clip_x0 * GEN.disp_scale + 1e-5


def test_generator_learns_where_the_object_is():
    torch.manual_seed(0)
    model = SubgoalGenerator(GEN)
    opt = torch.optim.AdamW(model.parameters(), 3e-3)
    rng = np.random.default_rng(1)
    for _ in range(150):
        loss, _ = model.loss(_batch(16, rng))
        opt.zero_grad()
        loss.backward()
        opt.step()
    model.eval()
    b = _batch(16, np.random.default_rng(99))
    s = model.sample(b["scene"], b["gripper"], n=1, generator=torch.Generator().manual_seed(0))[:, 0]
    err = (s.mean(1) - b["goal"].mean(1)).norm(dim=-1).mean()
    still = (b["gripper"].mean(1) - b["goal"].mean(1)).norm(dim=-1).mean()
    assert err < 0.5 * still, (float(err), float(still))


def test_verifier_ranks_the_sub_goal_above_a_perturbed_one_after_a_short_fit():
    torch.manual_seed(0)
    model = SubgoalVerifier(VER)
    opt = torch.optim.AdamW(model.parameters(), 3e-3)
    rng = np.random.default_rng(2)

    def labelled(n):
        b = _batch(n, rng)
        shift = torch.as_tensor(rng.normal(0, 0.08, (n, 1, 3)), dtype=torch.float32)
        neg = dict(b, goal=b["goal"] + shift)
        return {k: torch.cat([b[k], neg[k]]) for k in b} | {"label": torch.cat([torch.ones(n), torch.zeros(n)])}

    for _ in range(150):
        loss, parts = model.loss(labelled(16))
        opt.zero_grad()
        loss.backward()
        opt.step()
    model.eval()
    test = labelled(32)
    with torch.no_grad():
        logits = model(test["scene"], test["gripper"], test["goal"])
    assert float((logits[:32] > logits[32:]).float().mean()) >= 0.8


def test_examples_pair_each_step_with_its_sub_goal_and_a_negative():
    demos = [_demo(0), _demo(1)]
    si, gi = point_subsets("t", 24, 12, 40, 20)
    assert len(si) == 24 and len(set(si)) == 24 and np.array_equal(si, np.sort(si))
    with pytest.raises(ValueError, match="hier.demos.scene_points"):
        point_subsets("t", 41, 12, 40, 20)
    gen = SubgoalExamples(demos, 2, si, gi)
    assert len(gen) == 12  # 6 steps per demo
    x = gen[1]  # demo 0, step 2: its sub-goal is frame 4
    assert torch.equal(x["goal"], torch.from_numpy(demos[0].gripper_points[4][gi]))
    cfg = HierConfig(HierDemosConfig(), GEN, VER, LOW, HierTrainConfig(other_frame_prob=0.5), HierEvalConfig())
    ver = VerifierExamples(demos, 2, si, gi, cfg, seed=0)
    assert len(ver) == 24 and ver[0]["label"] == 1 and ver[1]["label"] == 0
    assert torch.equal(ver[0]["goal"], gen[0]["goal"])
    frames = {f: demos[0].gripper_points[f][gi] for f in demos[0].frames}
    kinds = set()
    for i in range(6):  # demo 0's negatives: another critical frame, or the sub-goal moved
        neg, pos = ver[2 * i + 1]["goal"].numpy(), ver[2 * i]["goal"].numpy()
        other = [f for f, g in frames.items() if np.array_equal(g, neg)]
        kinds.add("frame" if other else "moved")
        assert not np.array_equal(neg, pos)
    assert kinds == {"frame", "moved"}
    again = VerifierExamples(demos, 2, si, gi, cfg, seed=0)
    assert all(torch.equal(ver[i]["goal"], again[i]["goal"]) for i in range(len(ver)))


def test_rigid_fit_recovers_a_known_pose():
    rng = np.random.default_rng(0)
    src = rng.normal(size=(30, 3))
    rot = Rotation.from_rotvec([0.2, -0.4, 1.1]).as_matrix()
    r, t = rigid_fit(src, src @ rot.T + [0.1, 0.2, -0.3])
    assert np.allclose(r, rot) and np.allclose(t, [0.1, 0.2, -0.3])
    noisy = src @ rot.T + rng.normal(0, 1e-3, src.shape)
    assert np.allclose(rigid_fit(src, noisy)[0], rot, atol=1e-2)


def test_summary_reports_seeds_and_the_paired_gain():
    rows = [{"policy": p, "model_seed": s, "episode": e, "success": ok}
            for p, s, e, ok in [("tax3d", 0, 0, False), ("tax3d", 0, 1, True), ("tax3d", 1, 0, False), ("tax3d", 1, 1, False),
                                ("tax3d_verifier", 0, 0, True), ("tax3d_verifier", 0, 1, True),
                                ("tax3d_verifier", 1, 0, True), ("tax3d_verifier", 1, 1, False)]]
    s = summarize(rows, ["tax3d", "tax3d_verifier"], [0, 1])
    assert s["policies"]["tax3d"]["per_seed"] == {"0": 0.5, "1": 0.0} and s["policies"]["tax3d"]["mean"] == 0.25
    assert s["policies"]["tax3d_verifier"]["mean"] == 0.75 and s["policies"]["tax3d_verifier"]["std"] == 0.25
    assert s["verifier_gain"]["per_seed"] == [0.5, 0.5] and s["verifier_gain"]["paired_episodes"] == 4


def test_denser_sub_goals_and_the_sub_goal_error():
    """hier.train.subgoal_every: every step's label is the next switch or multiple, whichever is first;
    subgoal_error measures a generator against the labels and against standing still."""
    from have.train.hier_train import subgoal_error

    demos = [_demo(0)]
    si, gi = point_subsets("t", 24, 12, 40, 20)
    dense = SubgoalExamples(demos, 1, si, gi, every=3)
    assert [g for _, _, g in dense.items] == [3, 3, 3, 4, 6, 6, 9, 9, 9, 11, 11, 11]
    torch.manual_seed(0)
    err = subgoal_error(SubgoalGenerator(GEN), (si, gi), demos, every=3, stride=2, samples=3)
    assert err["decisions"] == 6 and err["samples"] == 3 and 0 <= err["best"] <= err["mean"]
    # standing still: the gripper moves 0.2 m in x and z over 11 steps, the labels lie 1-3 steps ahead
    step = np.hypot(0.2, 0.2) / 11
    assert step * 0.9 <= err["standing_still"] <= 3 * step


def test_chunk_examples_stack_the_frames_and_pad_the_chunk():
    """The DP3-like low level's examples: the last obs_steps frames (the first repeated before the
    demo starts), the chunk of the next horizon actions (the last one repeated past the end)."""
    d = _demo(0)
    d.actions[:, 0] = np.arange(12)  # action t carries t
    si, gi = point_subsets("t", 24, 12, 40, 20)
    ex = ChunkExamples([d], 1, si, gi, horizon=4, obs_steps=2)
    first, last = ex[0], ex[11]
    assert first["scene"].shape == (2, 24, 3) and first["gripper"].shape == (2, 12, 3) and first["actions"].shape == (4, 7)
    assert torch.equal(first["gripper"][0], first["gripper"][1])  # step 0: no frame before it
    assert torch.equal(ex[5]["gripper"][0], torch.from_numpy(d.gripper_points[4][gi]))
    assert first["actions"][:, 0].tolist() == [0, 1, 2, 3] and last["actions"][:, 0].tolist() == [11, 11, 11, 11]
    assert torch.equal(ex[1]["goal"], torch.from_numpy(d.gripper_points[4][gi]))  # step 1's sub-goal: frame 4


def test_chunk_policy_learns_to_follow_its_sub_goal():
    """A step trains every parameter; sampling is deterministic per generator, inside [-1, 1]; and after
    a short fit the chunk's first translation points toward the sub-goal, whichever side it is on."""
    torch.manual_seed(0)
    model = ChunkPolicy(LOW)
    rng = np.random.default_rng(0)

    def batch(n: int) -> dict:
        b = _batch(n, rng)
        toward = (b["goal"] - b["gripper"]).mean(1)  # (n, 3)
        acts = torch.zeros(n, LOW.horizon, 7)
        acts[:, :, :3] = (toward / toward.norm(dim=-1, keepdim=True))[:, None] * 0.8
        return {"scene": b["scene"][:, None].expand(-1, 2, -1, -1), "gripper": b["gripper"][:, None].expand(-1, 2, -1, -1),
                "goal": b["goal"], "actions": acts}

    loss, parts = model.loss(batch(4))
    loss.backward()
    assert torch.isfinite(loss) and set(parts) == {"mse"}
    assert all(p.grad is not None for p in model.parameters() if p.requires_grad)
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    for _ in range(60):
        loss, _ = model.loss(batch(16))
        opt.zero_grad()
        loss.backward()
        opt.step()
    model.eval()
    test = batch(32)
    a = model.sample(test["scene"], test["gripper"], test["goal"], generator=torch.Generator().manual_seed(1))
    again = model.sample(test["scene"], test["gripper"], test["goal"], generator=torch.Generator().manual_seed(1))
    assert a.shape == (32, LOW.horizon, 7) and torch.equal(a, again) and a.abs().max() <= 1.0
    cos = torch.nn.functional.cosine_similarity(a[:, 0, :3], test["actions"][:, 0, :3], dim=-1)
    assert float(cos.mean()) > 0.8, cos
