"""Tests of have.theory: closed forms (Theorems A, A', App. A.3), the simulator and the theory stage."""

from __future__ import annotations

import dataclasses
import math
import typing
import warnings

import numpy as np
import pytest
from scipy import integrate, special

from have import theory as th
from have.theory import (
    BinaryTheoryConfig,
    GaussianTheoryConfig,
    GmmTheoryConfig,
    PairwiseTheoryConfig,
    TheoryConfig,
    UniformTheoryConfig,
    expected_max_std_normal,
    expected_max_std_normal_exact,
    expected_reward_binary,
    expected_reward_binary_dependent,
    gaussian_gain,
    pairwise_accuracy,
    pairwise_noise_sigma,
    simulate,
    simulate_reward,
)
from have.reporting.theory_stage import run_theory

Z_TOL = 4.0  # Monte Carlo checks: |closed form - simulation| <= 4 standard errors


def _within(closed: float, mean: float, se: float) -> bool:
    return abs(closed - mean) <= Z_TOL * se + 1e-12


# ---------------------------------------------------------------------------------------------
# Theorem A / A' closed forms
# ---------------------------------------------------------------------------------------------


def test_paper_numerical_example():
    # Paper Sec. 4: N=2, pG=pV=0.9 -> 0.9 naive vs 0.97 (0.972 to three digits).
    e = expected_reward_binary(0.9, 0.9, 2)
    assert e == pytest.approx(0.972, abs=1e-12)
    assert round(e, 3) == 0.972


def test_paper_weak_generator_example():
    # App. A.1: pG=0.2, pV=0.9 reaches "almost 3x" pG with 10 samples (the closed form gives 3.3x).
    assert expected_reward_binary(0.2, 0.9, 10) / 0.2 == pytest.approx(3.2977, abs=1e-3)


@pytest.mark.parametrize("p_g", [0.2, 0.5, 0.9])
@pytest.mark.parametrize("p_v", [0.3, 0.6, 0.9])
@pytest.mark.parametrize("n", [2, 5])
def test_binary_closed_form_matches_simulation(p_g, p_v, n):
    closed = expected_reward_binary(p_g, p_v, n)
    m, s = simulate("binary", n, 20_000, 11, p_g=p_g, p_v=p_v)
    assert s > 0 and _within(closed - p_g, m, s)
    m, s = simulate_reward("binary", n, 20_000, 12, p_g=p_g, p_v=p_v)
    assert _within(closed, m, s)


@pytest.mark.parametrize("p_g,p_v1,p_v0", [(0.3, 0.9, 0.6), (0.3, 0.6, 0.9), (0.7, 0.4, 0.4), (0.5, 0.95, 0.2)])
@pytest.mark.parametrize("n", [2, 6])
def test_binary_dependent_closed_form_matches_simulation(p_g, p_v1, p_v0, n):
    closed = expected_reward_binary_dependent(p_g, p_v1, p_v0, n)
    m, s = simulate("binary_dependent", n, 20_000, 21, p_g=p_g, p_v1=p_v1, p_v0=p_v0)
    assert _within(closed - p_g, m, s)
    m, s = simulate_reward("binary_dependent", n, 20_000, 22, p_g=p_g, p_v1=p_v1, p_v0=p_v0)
    assert _within(closed, m, s)


def test_independent_is_dependent_with_equal_accuracies():
    for p_g, p_v, n in [(0.3, 0.7, 4), (0.9, 0.2, 3), (0.5, 0.5, 7)]:
        assert expected_reward_binary(p_g, p_v, n) == expected_reward_binary_dependent(p_g, p_v, p_v, n)


def test_naive_sampling_n1_simulation_has_no_gain():
    # With one sample the verifier's pick is the naive sample: improvement identically 0.
    m, s = simulate("binary", 1, 1000, 3, p_g=0.4, p_v=0.8)
    assert (m, s) == (0.0, 0.0)


P_G_GRID = [0.05, 0.2, 0.5, 0.8, 0.95]
P_V_GRID = [0.0, 0.1, 0.3, 0.49, 0.5, 0.51, 0.7, 0.9, 1.0]
N_GRID = [2, 3, 10, 50]


def test_theorem_a_sign_property():
    # N > 1, 0 < pG < 1: E[R_ver] > pG iff pV > 0.5 (and = pG at pV = 0.5).
    for p_g in P_G_GRID:
        for p_v in P_V_GRID:
            for n in N_GRID:
                gain = expected_reward_binary(p_g, p_v, n) - p_g
                if p_v > 0.5:
                    assert gain > 1e-9, (p_g, p_v, n, gain)
                elif p_v < 0.5:
                    assert gain < -1e-9, (p_g, p_v, n, gain)
                else:
                    assert abs(gain) < 1e-12, (p_g, p_v, n, gain)


def test_theorem_a_prime_sign_property_and_factorisation():
    # E - pG = pG (pV1/Q - 1)(1 - (1-Q)^(N-1)), the last line of the proof, whose sign is that of
    # pV1 + pV0 - 1.
    grid = [0.0, 0.2, 0.45, 0.55, 0.8, 1.0]
    for p_g in P_G_GRID:
        for p_v1 in grid:
            for p_v0 in grid:
                q = p_g * p_v1 + (1 - p_g) * (1 - p_v0)
                for n in N_GRID:
                    gain = expected_reward_binary_dependent(p_g, p_v1, p_v0, n) - p_g
                    if 0 < q < 1:
                        assert gain == pytest.approx(p_g * (p_v1 / q - 1) * (1 - (1 - q) ** (n - 1)), abs=1e-12)
                    total = p_v1 + p_v0 - 1
                    if abs(total) < 1e-12:
                        assert abs(gain) < 1e-12
                    else:
                        assert np.sign(gain) == np.sign(total) and abs(gain) > 1e-9, (p_g, p_v1, p_v0, n)


def test_sign_property_in_simulation():
    better, _ = simulate("binary", 5, 20_000, 5, p_g=0.5, p_v=0.6)
    worse, _ = simulate("binary", 5, 20_000, 6, p_g=0.5, p_v=0.4)
    m, s = simulate("binary_dependent", 5, 20_000, 7, p_g=0.5, p_v1=0.4, p_v0=0.4)
    assert better > 0.05 and worse < -0.05 and m < -4 * s


# ---------------------------------------------------------------------------------------------
# edge values
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "p_g,p_v,n,expected",
    [
        (1.0, 0.0, 5, 1.0),  # Q = 0: no sample ever scored 1; all good -> 1
        (0.0, 1.0, 5, 0.0),  # Q = 0: all bad -> 0
        (1.0, 1.0, 5, 1.0),  # Q = 1: every sample scored 1
        (0.0, 0.0, 5, 0.0),  # Q = 1, all bad
        (1.0, 1.0, 1, 1.0),  # Q = 1 with N = 1: (1-Q)^(N-1) = 0^0 must not leak in
        (0.0, 0.0, 1, 0.0),
        (1.0, 0.3, 4, 1.0),  # pG = 1: every action is good
        (0.0, 0.7, 4, 0.0),  # pG = 0: every action is bad
        (0.37, 0.81, 1, 0.37),  # N = 1: naive sampling
        (0.37, 0.5, 9, 0.37),  # pV = 0.5: a coin-flip verifier changes nothing
        (0.6, 1.0, 3, 1 - 0.4**3),  # perfect verifier: fails only if all N samples are bad
        (0.6, 0.0, 3, 0.6**3),  # always-wrong verifier prefers bad samples: good only if all are good
    ],
)
def test_binary_edge_values(p_g, p_v, n, expected):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no RuntimeWarning (0/0) either
        e = expected_reward_binary(p_g, p_v, n)
    assert math.isfinite(e) and e == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize(
    "p_g,p_v1,p_v0,expected",
    [
        (0.4, 1.0, 0.0, 0.4),  # always says 1 (Q = 1): random pick
        (0.4, 0.0, 1.0, 0.4),  # always says 0 (Q = 0): random pick
        (0.4, 1.0, 1.0, 1 - 0.6**3),  # perfect
        (1.0, 0.0, 0.0, 1.0),
        (0.0, 1.0, 1.0, 0.0),
    ],
)
def test_binary_dependent_edge_values(p_g, p_v1, p_v0, expected):
    e = expected_reward_binary_dependent(p_g, p_v1, p_v0, 3)
    assert math.isfinite(e) and e == pytest.approx(expected, abs=1e-12)


def test_binary_is_continuous_at_the_edges():
    eps = 1e-9
    assert expected_reward_binary(1 - eps, eps, 5) == pytest.approx(expected_reward_binary(1, 0, 5), abs=1e-6)
    assert expected_reward_binary(eps, 1 - eps, 5) == pytest.approx(expected_reward_binary(0, 1, 5), abs=1e-6)
    assert expected_reward_binary(1 - eps, 1 - eps, 5) == pytest.approx(1.0, abs=1e-6)


def test_simulation_edge_values_are_finite():
    for params in [dict(p_g=1.0, p_v=0.0), dict(p_g=0.0, p_v=1.0), dict(p_g=1.0, p_v=1.0)]:
        m, s = simulate("binary", 4, 500, 0, **params)
        assert (m, s) == (0.0, 0.0)  # all rewards equal -> no gain, no spread
    m, s = simulate("gaussian", 4, 500, 0, sigma_g=0.0, sigma_v=0.0)
    assert (m, s) == (0.0, 0.0)
    m, s = simulate("pairwise", 4, 500, 0, p_v=0.5)
    assert math.isfinite(m) and math.isfinite(s)


def test_continuous_edge_values():
    assert expected_max_std_normal(1) == 0.0
    assert expected_max_std_normal(2) == pytest.approx(0.74847, abs=1e-5)  # printed formula, finite at N=2
    assert gaussian_gain(7, 0.0, 0.0) == 0.0
    assert gaussian_gain(7, 0.0, 1.0) == 0.0
    assert gaussian_gain(7, 2.0, 0.0) == pytest.approx(2.0 * expected_max_std_normal(7))
    assert gaussian_gain(1, 1.0, 0.5) == 0.0


# ---------------------------------------------------------------------------------------------
# continuous rewards (App. A.3)
# ---------------------------------------------------------------------------------------------


def test_exact_expected_max_against_known_values():
    # E[Z_(2)] = 1/sqrt(pi), E[Z_(3)] = 3/(2 sqrt(pi)); N = 5, 10 from order-statistics tables.
    assert expected_max_std_normal_exact(2) == pytest.approx(1 / math.sqrt(math.pi), abs=1e-10)
    assert expected_max_std_normal_exact(3) == pytest.approx(1.5 / math.sqrt(math.pi), abs=1e-10)
    assert expected_max_std_normal_exact(5) == pytest.approx(1.16296447, abs=1e-7)
    assert expected_max_std_normal_exact(10) == pytest.approx(1.53875273, abs=1e-7)
    # Large N: against an independent integral, E[max] = int_0^inf (1 - Phi^N) - int_-inf^0 Phi^N.
    n = 5000
    pos, _ = integrate.quad(lambda x: -math.expm1(n * special.log_ndtr(x)), 0, 12, limit=200)
    neg, _ = integrate.quad(lambda x: math.exp(n * special.log_ndtr(x)), -12, 0, limit=200)
    assert expected_max_std_normal_exact(n) == pytest.approx(pos - neg, abs=1e-8)


def test_evt_approximation_error_bounds():
    # The App. A.3 formula overestimates E[Z_(N)], with a relative error that decays like 1/ln N:
    # < 7% from N = 10, < 3% from N = 50, < 1% by N = 10^5. These bounds are what the tolerance
    # of the simulation check below is built from.
    for n in [10, 20, 50, 100, 1000, 100_000]:
        exact, approx = expected_max_std_normal_exact(n), expected_max_std_normal(n)
        rel = approx / exact - 1
        assert 0 < rel < (0.07 if n < 50 else 0.03), (n, rel)
    assert expected_max_std_normal(100_000) / expected_max_std_normal_exact(100_000) - 1 < 0.01


@pytest.mark.parametrize("n,sigma_g,sigma_v",
                         [(2, 1.0, 0.5), (10, 1.0, 0.5), (50, 1.0, 0.5), (50, 0.5, 2.0), (20, 2.0, 0.0)])
def test_gaussian_gain_exact_identity_matches_simulation(n, sigma_g, sigma_v):
    # Delta = E[Z_(N)] sigma_G^2 / sqrt(sigma_G^2 + sigma_V^2) is exact given the exact E[Z_(N)].
    m, s = simulate("gaussian", n, 20_000, 31, sigma_g=sigma_g, sigma_v=sigma_v, mu_g=3.0)
    assert _within(gaussian_gain(n, sigma_g, sigma_v, exact=True), m, s)


@pytest.mark.parametrize("n", [50, 100, 200])
def test_gaussian_gain_approximation_matches_simulation(n):
    # Where the EVT formula is good (N >= 50: bias < 3%, test above) the paper's closed form must agree
    # with simulation to within that bias plus 4 standard errors.
    approx = gaussian_gain(n, 1.0, 0.5)
    m, s = simulate("gaussian", n, 20_000, 41, sigma_g=1.0, sigma_v=0.5)
    assert abs(approx - m) <= 0.03 * approx + Z_TOL * s


def test_gaussian_gain_does_not_depend_on_mean():
    a = simulate("gaussian", 10, 2000, 5, sigma_g=1.0, sigma_v=0.5, mu_g=0.0)
    b = simulate("gaussian", 10, 2000, 5, sigma_g=1.0, sigma_v=0.5, mu_g=-7.0)
    assert a[0] == pytest.approx(b[0], abs=1e-9)


# ---------------------------------------------------------------------------------------------
# other distributions
# ---------------------------------------------------------------------------------------------


def test_pairwise_accuracy_formula_against_quadrature():
    for sigma in [1e-3, 0.05, 0.3, 0.7071, 1.0, 5.0, 300.0]:
        s = sigma * math.sqrt(2)
        ref, _ = integrate.quad(lambda d: 2 * (1 - d) * special.ndtr(d / s), 0, 1, epsabs=1e-13, limit=200)
        assert pairwise_accuracy(sigma) == pytest.approx(ref, abs=1e-10)
    assert pairwise_accuracy(0.0) == 1.0 and pairwise_accuracy(math.inf) == 0.5


def test_pairwise_noise_calibration():
    assert pairwise_noise_sigma(1.0) == 0.0 and pairwise_noise_sigma(0.5) == math.inf
    for p in [0.51, 0.6, 0.8, 0.99]:
        assert pairwise_accuracy(pairwise_noise_sigma(p)) == pytest.approx(p, abs=1e-10)
    # The model's pairwise accuracy measured directly on random pairs equals p_V.
    rng = np.random.default_rng(0)
    r = rng.random((200_000, 2))
    v = r + pairwise_noise_sigma(0.8) * rng.standard_normal(r.shape)
    correct = (v[:, 0] > v[:, 1]) == (r[:, 0] > r[:, 1])
    assert abs(correct.mean() - 0.8) < Z_TOL * math.sqrt(0.8 * 0.2 / correct.size)


def test_pairwise_simulation_limits_and_symmetry():
    n, t = 20, 20_000
    m, s = simulate("pairwise", n, t, 1, p_v=1.0)  # perfect verifier: E[max U] - E[U] = (N-1)/(2(N+1))
    assert _within((n - 1) / (2 * (n + 1)), m, s)
    m, s = simulate("pairwise", n, t, 2, p_v=0.5)  # pure noise: no gain
    assert _within(0.0, m, s)
    # U(0,1) is symmetric about 1/2, so accuracy 1 - p_V loses exactly what p_V gains.
    good, s1 = simulate("pairwise", n, t, 3, p_v=0.8)
    bad, s2 = simulate("pairwise", n, t, 4, p_v=0.2)
    assert good > 0.2 and abs(good + bad) <= Z_TOL * math.hypot(s1, s2)
    gains = [simulate("pairwise", n, 5000, 5, p_v=p)[0] for p in (0.6, 0.7, 0.8, 0.9)]
    assert gains == sorted(gains)


def test_uniform_and_gmm_sanity():
    n, t = 20, 20_000
    m, s = simulate("uniform", n, t, 1, sigma_v=0.0)  # noiseless verifier on U(0,1)
    assert _within((n - 1) / (2 * (n + 1)), m, s)
    m, s = simulate("gmm", n, t, 2, sigma_g=1.0, sigma_v=1e9)  # useless verifier
    assert _within(0.0, m, s)
    # sigma_G = 0: rewards are +-0.5 w.p. 1/2; a noiseless verifier picks -0.5 only if all N are -0.5,
    # so E[R_pick] = 0.5 (1 - 0.5^N) - 0.5 * 0.5^N = 0.5 - 0.5^N, against E[R_first] = 0.
    m, s = simulate("gmm", 3, t, 3, sigma_g=0.0, sigma_v=0.0)
    assert _within(0.5 - 0.5**3, m, s)


# ---------------------------------------------------------------------------------------------
# simulator API: determinism, speed, errors
# ---------------------------------------------------------------------------------------------

ALL_KINDS = {
    "binary": dict(p_g=0.4, p_v=0.7),
    "binary_dependent": dict(p_g=0.4, p_v1=0.7, p_v0=0.6),
    "gaussian": dict(sigma_g=1.0, sigma_v=0.5),
    "gmm": dict(sigma_g=1.0, sigma_v=0.5),
    "uniform": dict(sigma_v=0.5),
    "pairwise": dict(p_v=0.8),
}


@pytest.mark.parametrize("kind", list(ALL_KINDS))
def test_simulate_is_deterministic_for_a_seed(kind):
    a = simulate(kind, 8, 2000, 123, **ALL_KINDS[kind])
    b = simulate(kind, 8, 2000, 123, **ALL_KINDS[kind])
    c = simulate(kind, 8, 2000, 124, **ALL_KINDS[kind])
    assert a == b and a != c


def test_kinds_listed():
    assert set(th.KINDS) == set(ALL_KINDS)


def test_bad_arguments_raise_value_error():
    with pytest.raises(ValueError, match="'nope'"):
        simulate("nope", 2, 10, 0)
    with pytest.raises(ValueError, match="p_v"):  # missing
        simulate("binary", 2, 10, 0, p_g=0.5)
    with pytest.raises(ValueError, match="sigma_x"):  # unknown
        simulate("uniform", 2, 10, 0, sigma_v=0.5, sigma_x=1.0)
    with pytest.raises(ValueError, match="p_g"):  # out of range
        simulate("binary", 2, 10, 0, p_g=1.5, p_v=0.5)
    with pytest.raises(ValueError, match="sigma_v"):
        simulate("gaussian", 2, 10, 0, sigma_g=1.0, sigma_v=-1.0)
    with pytest.raises(ValueError, match="n must"):
        simulate("uniform", 0, 10, 0, sigma_v=0.5)
    with pytest.raises(ValueError, match="trials"):
        simulate("uniform", 2, 1, 0, sigma_v=0.5)
    with pytest.raises(ValueError, match="n must"):
        expected_reward_binary(0.5, 0.5, 0)
    with pytest.raises(ValueError, match="n must"):
        expected_max_std_normal(2.5)
    with pytest.raises(ValueError, match="p_v"):
        expected_reward_binary(0.5, -0.1, 2)


# ---------------------------------------------------------------------------------------------
# config and the theory stage
# ---------------------------------------------------------------------------------------------


def tiny_config() -> TheoryConfig:
    return TheoryConfig(
        seed=7,
        trials=300,
        binary=BinaryTheoryConfig(n_grid=[1, 2, 4], pairs=[[0.2, 0.9], [0.5, 0.4]],
                                  dependent_triples=[[0.3, 0.9, 0.6]], examples=[[2, 0.9, 0.9], [4, 0.5, 0.5]]),
        gaussian=GaussianTheoryConfig(n=5, sigma_g=1.0, sigma_v=0.5, mu_g=0.0, n_grid=[1, 2, 8],
                                      sigma_g_grid=[0.5, 1.0], sigma_v_grid=[0.0, 1.0]),
        gmm=GmmTheoryConfig(n=5, sigma_g=1.0, sigma_v=0.5, n_grid=[1, 4], sigma_g_grid=[0.0, 1.0],
                            sigma_v_grid=[0.5, 2.0]),
        uniform=UniformTheoryConfig(n=5, sigma_v=0.5, n_grid=[1, 4], sigma_v_grid=[0.0, 1.0]),
        pairwise=PairwiseTheoryConfig(n=5, p_v=0.8, n_grid=[1, 4], p_v_grid=[0.5, 0.9]),
    )


ALLOWED_TYPES = {int, float, bool, str, list[float], list[int], list[list[float]]}


def _check_fields(cls) -> None:
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        assert f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING, f.name
        tp = hints[f.name]
        if dataclasses.is_dataclass(tp):
            _check_fields(tp)
        else:
            assert tp in ALLOWED_TYPES, (cls.__name__, f.name, tp)


def test_config_fields_are_typed_and_required():
    _check_fields(TheoryConfig)


def test_config_rejects_bad_values():
    cfg = tiny_config()
    with pytest.raises(ValueError, match="binary.pairs"):
        dataclasses.replace(cfg.binary, pairs=[[0.2, 0.9, 0.1]])
    with pytest.raises(ValueError, match="trials"):
        dataclasses.replace(cfg, trials=1)
    with pytest.raises(ValueError, match="pairwise.p_v_grid"):
        dataclasses.replace(cfg.pairwise, p_v_grid=[1.2])
    with pytest.raises(ValueError, match="binary.examples"):
        dataclasses.replace(cfg.binary, examples=[[2.5, 0.5, 0.5]])


FIGURES = ["theory_binary.png", "theory_gaussian.png", "theory_gmm.png", "theory_uniform.png", "theory_pairwise.png"]


def test_run_theory_writes_figures_table_and_finite_metrics(tmp_path):
    cfg = tiny_config()
    fig_dir, tab_dir = tmp_path / "figures", tmp_path / "tables"
    metrics = run_theory(cfg, fig_dir, tab_dir, progress=False)

    for name in FIGURES:
        data = (fig_dir / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000, name
    assert sorted(p.name for p in fig_dir.iterdir()) == sorted(FIGURES)  # no temporary files left

    tex = (tab_dir / "theory_examples.tex").read_text()
    assert [p.name for p in tab_dir.iterdir()] == ["theory_examples.tex"]
    for cmd in (r"\begin{tabular}", r"\toprule", r"\midrule", r"\bottomrule", r"\end{tabular}"):
        assert tex.count(cmd) == 1, cmd
    body = tex.split(r"\midrule")[1].split(r"\bottomrule")[0].strip().splitlines()
    assert len(body) == len(cfg.binary.examples)
    assert all(row.count("&") == 5 and row.endswith(r"\\") for row in body)
    assert body[0].startswith("2 & 0.90 & 0.90 & 0.900 & 0.972 &")
    assert tex.count("{") == tex.count("}") and tex.count("$") % 2 == 0

    assert metrics and all(isinstance(v, float) and math.isfinite(v) for v in metrics.values())
    assert metrics["example0_closed_form"] == pytest.approx(0.972)
    assert metrics["example1_closed_form"] == pytest.approx(0.5)  # pV = 0.5
    for key in ["binary_max_abs_z", "binary_dependent_max_abs_z", "gaussian_max_abs_z_exact",
                "gmm_gain_default_sim", "uniform_gain_default_sim", "pairwise_gain_default_sim"]:
        assert key in metrics, key
    assert metrics["binary_max_abs_z"] < 5 and metrics["gaussian_max_abs_z_exact"] < 5

    # Same config, same numbers.
    again = run_theory(cfg, tmp_path / "f2", tmp_path / "t2", progress=False)
    assert again == metrics
    assert (tmp_path / "t2" / "theory_examples.tex").read_text() == tex
