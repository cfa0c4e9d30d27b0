"""The uneven-object pick-up task: objects, the lift physics, the CoM bookkeeping and the labels."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from have.sim.index import load_index
from have.uneven.assets import build_uneven_assets
from have.uneven.config import UnevenAnalysisConfig, UnevenConfig, UnevenEnvConfig, UnevenObjectsConfig
from have.uneven.env import UnevenEnv, lift_offset
from have.uneven.interval import com_intervals, history_target, inside, proposal_target
from have.uneven.objects import unseen_set

SMALL = UnevenObjectsConfig(unseen_counts={"rod": 2, "complex_bookmark": 1, "irregular_bookmark": 1, "knife": 1})


@pytest.fixture(scope="module")
def index(tmp_path_factory):
    return load_index(build_uneven_assets(SMALL, tmp_path_factory.mktemp("uneven") / "assets"))


@pytest.fixture(scope="module")
def env():
    with UnevenEnv(UnevenEnvConfig(points=256, image_size=128)) as e:
        yield e


def test_rod_set_is_identical_but_for_the_com(index):
    rods = index.split("uneven", "train")
    assert [o.id for o in rods] == [f"rod_a{a:+.1f}" for a in SMALL.rod_alphas] and len(rods) == 17
    texts = []
    for o in rods:
        root = ET.parse(o.urdf).getroot()
        com = [float(v) for v in root.find("link/inertial/origin").get("xyz").split()]
        alpha = float(o.id.removeprefix("rod_a"))
        assert com[0] == pytest.approx(alpha * 0.5, abs=1e-6) and o.meta["com"][0] == pytest.approx(com[0])
        assert float(root.find("link/inertial/mass").get("value")) == 1.0
        root.find("link").remove(root.find("link/inertial"))
        texts.append(ET.tostring(root.find("link/collision")))
    assert len(set(texts)) == 1  # same geometry: only the inertial differs


def test_unseen_set_counts_ranges_and_determinism():
    shapes = unseen_set(SMALL)
    assert [s.category for _, s in shapes] == ["rod", "rod", "complex_bookmark", "irregular_bookmark", "knife"]
    for _, s in shapes:
        assert 0.4 - 1e-9 <= s.length <= 1.0 + 1e-9
        assert abs(s.com[0]) <= 0.45 * s.length - SMALL.com_margin + 1e-9
        assert min(c[2] - z[2] / 2 for c, z in s.boxes) == pytest.approx(0.0)  # flat bottom at z = 0
    again = unseen_set(UnevenObjectsConfig(unseen_counts={"rod": 3, "complex_bookmark": 1, "irregular_bookmark": 1,
                                                          "knife": 1}))
    assert again[0] == shapes[0] and again[1] == shapes[1]  # an instance does not depend on the counts
    assert again[3] == shapes[2]


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="unseen_counts: unknown categories"):
        UnevenObjectsConfig(unseen_counts={"spoon": 3})
    with pytest.raises(ValueError, match="rod_alphas"):
        UnevenObjectsConfig(rod_alphas=[0.95])
    with pytest.raises(ValueError, match="lift_height"):
        UnevenEnvConfig(lift_height=0.005)
    d = UnevenConfig(SMALL, UnevenEnvConfig(), UnevenAnalysisConfig()).to_dict()
    d["env"]["spatula_wdith"] = 0.1
    with pytest.raises(ValueError, match="uneven.env.spatula_wdith"):
        UnevenConfig.from_dict(d)


@pytest.mark.parametrize("alpha", [-0.7, -0.2, 0.0, 0.4, 0.8])
def test_tilt_direction_tells_the_side_of_the_com(index, env, alpha):
    rod = index.get(f"rod_a{alpha:+.1f}")
    env.reset(rod, seed=0, viewpoint="fixed")
    c = rod.meta["com"][0]
    for dx in (-0.25, -0.08, 0.08, 0.25):
        x = float(np.clip(c + dx, -env.lift_limit, env.lift_limit))
        if abs(x - c) < 0.05:
            continue  # clamped back next to the CoM
        res = env.step(env.com_world + np.array([x - c, 0.0, 0.0]))
        assert not res.success and not res.dropped and res.contact
        assert abs(res.tilt) > 0.01
        # the +x end rises when the lift is on the CoM's +x side
        assert np.sign(res.tilt) == np.sign(lift_offset(res.lift_x, c, 1.0))


def test_lift_at_the_com_succeeds_and_at_the_end_fails(index, env):
    for obj in index.split("uneven", "train")[::4] + index.split("uneven", "test"):
        env.reset(obj, seed=1, viewpoint="random")
        res = env.oracle_step()
        assert res.success, (obj.id, res.tilt, res.rise)
        assert res.opened_fraction == 1.0 and res.rise >= 0.01 and abs(res.tilt) <= 0.01
        com_x, half = obj.meta["com"][0], obj.meta["length"] / 2
        far_end = (-half if com_x > 0 else half) - com_x  # the end farther from the CoM
        res = env.step(env.com_world + np.array([far_end, 0.0, 0.0]))
        assert res.clamped and not res.success and abs(res.tilt) > 0.01


def test_pickup_flow_is_smallest_at_the_com_and_observations_hide_it(index, env):
    a = env.reset(index.get("rod_a-0.5"), seed=3, viewpoint="fixed")
    flow = env.gt_flow(a)
    assert np.allclose(flow[:, :2], 0) and np.all(flow[:, 2] >= 0)
    best = a.points[int(np.argmin(flow[:, 2]))]
    assert abs(env.lift_coordinate(best) - (-0.25)) < 0.02
    b = env.reset(index.get("rod_a+0.5"), seed=3, viewpoint="fixed")
    np.testing.assert_allclose(a.points, b.points, atol=1e-6)  # same look, opposite CoM
    c = env.reset(index.get("rod_a-0.5"), seed=3, viewpoint="fixed")
    np.testing.assert_array_equal(a.points, c.points)  # deterministic for a seed


def test_failed_lift_flow_shows_the_tilt(index, env):
    env.reset(index.get("rod_a+0.0"), seed=0, viewpoint="fixed")
    res = env.step(env.com_world + np.array([0.2, 0.0, 0.0]))
    pts = env.obs.points
    flow = res.obs_flow
    # the +x end rose more than the -x end
    assert flow[pts[:, 0] > 0.3, 2].mean() > flow[pts[:, 0] < -0.3, 2].mean() + 0.03


def test_interval_bookkeeping_on_a_hand_made_sequence():
    lifts = [(0.0, -0.1, False),   # -x end rose: CoM on the +x side of 0
             (0.3, 0.2, False),    # +x end rose: CoM left of 0.3
             (0.1, 0.0, True),     # dropped: no information
             (0.2, -0.05, False),  # CoM right of 0.2
             (0.25, 0.001, False)]  # level: over the spatula
    got = com_intervals(1.0, lifts, half_width=0.03)
    np.testing.assert_allclose(got, [[0.0, 0.5], [0.0, 0.3], [0.0, 0.3], [0.2, 0.3], [0.22, 0.28]])
    assert inside(0.25, got[-1]) and not inside(0.1, got[-2])
    np.testing.assert_array_equal(inside(np.array([0.1, 0.5]), got[0]), [True, True])


def test_label_signs():
    np.testing.assert_allclose(history_target([0.4, -0.4, 0.0, 0.9], 0.0, 1.0, [False, False, False, False]),
                               [0.8, -0.8, 0.0, 1.0])
    assert history_target(0.4, 0.0, 1.0, True) == -1.0
    s = proposal_target(np.linspace(-0.5, 0.5, 101), 0.2, 1.0)
    assert np.argmax(s) == 70 and s.max() == 1.0 and s.min() == -1.0
    assert proposal_target(0.23, 0.2, 1.0) > 0.85
