"""Generation-verification gap: closed forms and Monte Carlo (paper Sec. 4 and Appendix A).

Setting (non-contextual): a generator proposes N i.i.d. actions a_1..a_N, a verifier scores each one,
and the action with the highest score is executed. "Naive sampling" executes a_1. Everything here is
about the reward of the verifier's pick compared with the naive pick.

* Binary rewards (Theorem A, App. A.1): P(R=1) = p_G, the verifier is right w.p. p_V on every action.
* Binary rewards, dependent accuracies (Theorem A', App. A.2): accuracy p_V1 on good actions and
  p_V0 on bad ones.
* Continuous Gaussian rewards (App. A.3): R ~ N(mu_G, sigma_G^2), V = R + N(0, sigma_V^2), with
  gain E[Z_(N)] sigma_G^2 / sqrt(sigma_G^2 + sigma_V^2).
* Monte Carlo for those and for the paper's extra settings (Gaussian mixture, uniform, pairwise
  verifier accuracy), see :func:`simulate`.

``run_theory`` (bottom of the file) runs the sweeps of the theory stage and hands the numbers to
:mod:`have.reporting.theory_report` for the figures and the LaTeX table.
"""

from __future__ import annotations

import functools
import math
import numbers
from pathlib import Path
from typing import Callable

import numpy as np
from scipy import integrate, optimize, special

from have.theory_config import (BinaryTheoryConfig, GaussianTheoryConfig, GmmTheoryConfig,  # noqa: F401 (re-exported)
                                PairwiseTheoryConfig, TheoryConfig, UniformTheoryConfig)

__all__ = [
    "BinaryTheoryConfig",
    "GaussianTheoryConfig",
    "GmmTheoryConfig",
    "UniformTheoryConfig",
    "PairwiseTheoryConfig",
    "TheoryConfig",
    "KINDS",
    "expected_reward_binary",
    "expected_reward_binary_dependent",
    "expected_max_std_normal",
    "expected_max_std_normal_exact",
    "gaussian_gain",
    "pairwise_accuracy",
    "pairwise_noise_sigma",
    "simulate",
    "simulate_reward",
    "run_theory",
]

EULER_GAMMA = 0.5772156649015329  # Euler-Mascheroni constant (the gamma of App. A.3)


# --------------------------------------------------------------------------------------------
# argument checks (shared by the closed forms and the simulator)
# --------------------------------------------------------------------------------------------


def _check_n(n: object, name: str = "n") -> int:
    """Return n as int; it must be an integer >= 1 (bools are rejected: True is not a count)."""
    if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {n!r}")
    return int(n)


def _check_prob(p: object, name: str) -> float:
    """Return p as float; it must be a real number in [0, 1]."""
    if isinstance(p, bool) or not isinstance(p, numbers.Real) or not 0.0 <= float(p) <= 1.0:
        raise ValueError(f"{name} must be a probability in [0, 1], got {p!r}")
    return float(p)


def _check_sigma(s: object, name: str) -> float:
    """Return s as float; it must be a finite real number >= 0."""
    if isinstance(s, bool) or not isinstance(s, numbers.Real) or not (0.0 <= float(s) < math.inf):
        raise ValueError(f"{name} must be a finite number >= 0, got {s!r}")
    return float(s)


def _check_real(x: object, name: str) -> float:
    """Return x as float; it must be a finite real number."""
    if isinstance(x, bool) or not isinstance(x, numbers.Real) or not math.isfinite(float(x)):
        raise ValueError(f"{name} must be a finite number, got {x!r}")
    return float(x)


# --------------------------------------------------------------------------------------------
# binary rewards: Theorem A and A'
# --------------------------------------------------------------------------------------------


def expected_reward_binary_dependent(p_g: float, p_v1: float, p_v0: float, n: int) -> float:
    """Expected reward of the verifier's pick among n samples (Theorem A', App. A.2).

    p_g = P(R=1); p_v1 = P(V=1 | R=1); p_v0 = P(V=0 | R=0). With Q = P(V=1) = p_g p_v1 +
    (1-p_g)(1-p_v0)::

        E[R_ver] = (1 - (1-Q)^n) * P(R=1 | V=1) + (1-Q)^n * P(R=1 | V=0)
                 = (1 - (1-Q)^n) p_g p_v1 / Q + (1-Q)^n p_g (1-p_v1) / (1-Q)

    (if any sample is scored 1 a uniformly random one of them is executed, otherwise a uniformly
    random sample). Edge cases take their limits instead of dividing by zero: when Q = 0 no sample
    is ever scored 1, the first term has probability 0 and drops out; when Q = 1 we have (1-Q)^n = 0
    and P(R=1, V=0) = 0, so the second term drops out. Hence E[R_ver] is finite on all of [0,1]^3.
    """
    p_g = _check_prob(p_g, "p_g")
    p_v1 = _check_prob(p_v1, "p_v1")
    p_v0 = _check_prob(p_v0, "p_v0")
    n = _check_n(n)
    # P(V=1) and P(V=0) are computed separately (not as 1 - Q) so that both stay exact near 0.
    q1 = p_g * p_v1 + (1.0 - p_g) * (1.0 - p_v0)
    q0 = p_g * (1.0 - p_v1) + (1.0 - p_g) * p_v0
    # Conditional rewards; a conditioning event of probability 0 gets weight 0 below, so 0 is safe.
    r_given_v1 = p_g * p_v1 / q1 if q1 > 0.0 else 0.0
    r_given_v0 = p_g * (1.0 - p_v1) / q0 if q0 > 0.0 else 0.0
    all_zero = q0**n  # P(every sample scored 0) = (1-Q)^n
    return (1.0 - all_zero) * r_given_v1 + all_zero * r_given_v0


def expected_reward_binary(p_g: float, p_v: float, n: int) -> float:
    """Expected reward of the verifier's pick among n samples (Theorem A, App. A.1).

    Verifier accuracy p_v is the same on good and bad actions, so this is Theorem A' with
    p_v1 = p_v0 = p_v: Q = (1-p_g)(1-p_v) + p_g p_v and
    E[R_ver] = (1-(1-Q)^n) p_g p_v / Q + (1-Q)^n p_g (1-p_v) / (1-Q).
    Naive sampling gives p_g. Example (paper Sec. 4): n=2, p_g=p_v=0.9 gives 0.972.
    Edge values (p_g in {0,1}, n=1, p_v=0.5, Q in {0,1}) return their limits, see
    :func:`expected_reward_binary_dependent`.
    """
    p_v = _check_prob(p_v, "p_v")
    return expected_reward_binary_dependent(p_g, p_v, p_v, n)


# --------------------------------------------------------------------------------------------
# continuous Gaussian rewards (App. A.3)
# --------------------------------------------------------------------------------------------


def expected_max_std_normal(n: int) -> float:
    """Extreme-value approximation of E[Z_(n)], the mean maximum of n standard normals (App. A.3).

    Exactly the formula printed in the paper (Leadbetter et al. Thm 1.5.3 location/scale plus
    Euler's gamma times the scale)::

        E[Z_(n)] ~ sqrt(2 ln n) - (ln ln n + ln 4 pi) / (2 sqrt(2 ln n)) + gamma / sqrt(2 ln n)

    Choices at small n, where the formula is outside its asymptotic regime:

    * n = 1: the formula is undefined (ln 1 = 0); we return the exact value E[Z_(1)] = 0.
    * n = 2: ln ln 2 = -0.367 is negative but finite, so the printed formula is evaluated as is and
      gives 0.7486, while the exact value is 1/sqrt(pi) = 0.5642. We keep the printed value
      (rather than patching it) because the paper's figures plot this formula; the approximation
      error shrinks slowly, about 6% at n=10, 2.6% at n=50 and 2% at n=100 (always an
      overestimate there). Use :func:`expected_max_std_normal_exact` for the exact value.
    """
    n = _check_n(n)
    if n == 1:
        return 0.0
    b = math.sqrt(2.0 * math.log(n))
    return b - (math.log(math.log(n)) + math.log(4.0 * math.pi)) / (2.0 * b) + EULER_GAMMA / b


def expected_max_std_normal_exact(n: int) -> float:
    """Exact E[Z_(n)] = integral of x n phi(x) Phi(x)^(n-1) dx, by adaptive quadrature.

    The density is evaluated in log space (log_ndtr) so that Phi^(n-1) does not underflow for large
    n; the integration range [-12, 12 + sqrt(2 ln n)] holds all but ~1e-30 of the mass, and the
    mode near sqrt(2 ln n) is passed to quad as a breakpoint. Accurate to ~1e-10.
    """
    n = _check_n(n)
    if n == 1:
        return 0.0
    log_n = math.log(n)

    def integrand(x: float) -> float:
        log_pdf = log_n - 0.5 * x * x - 0.5 * math.log(2.0 * math.pi) + (n - 1) * special.log_ndtr(x)
        return x * math.exp(log_pdf)

    mode = math.sqrt(2.0 * log_n)
    val, _ = integrate.quad(integrand, -12.0, 12.0 + mode, points=[0.0, mode], limit=200,
                            epsabs=1e-13, epsrel=1e-12)
    return float(val)


def gaussian_gain(n: int, sigma_g: float, sigma_v: float, *, exact: bool = False) -> float:
    """Expected gain of the verifier's pick over naive sampling for Gaussian rewards (App. A.3).

    R ~ N(mu_G, sigma_g^2), V = R + eps with eps ~ N(0, sigma_v^2)::

        Delta_ver = E[Z_(n)] sigma_g^2 / sqrt(sigma_g^2 + sigma_v^2)

    Given E[Z_(n)] this identity is exact (E[R | V] is linear in V for jointly Gaussian R, V); the
    only approximation is E[Z_(n)], which uses the paper's extreme-value formula
    (:func:`expected_max_std_normal`) unless ``exact=True`` (numerical integration). The
    prefactor tends to 0 when sigma_g = sigma_v = 0 (it is <= sigma_g), so that case returns 0.
    """
    n = _check_n(n)
    sigma_g = _check_sigma(sigma_g, "sigma_g")
    sigma_v = _check_sigma(sigma_v, "sigma_v")
    if sigma_g == 0.0:
        return 0.0
    ez = expected_max_std_normal_exact(n) if exact else expected_max_std_normal(n)
    return ez * sigma_g**2 / math.hypot(sigma_g, sigma_v)


# --------------------------------------------------------------------------------------------
# pairwise verifier accuracy: a Thurstone verifier calibrated to p_V
# --------------------------------------------------------------------------------------------
#
# The paper defines the verifier by its pairwise accuracy p_V = P(V(a) > V(b) | R(a) > R(b)) for
# U(0,1) rewards and still executes argmax_i V(a_i). We keep that selection rule (a score-based
# verifier, like every other kind) and use the simplest scorer with a tunable pairwise accuracy:
#     V(a) = R(a) + eps,  eps ~ N(0, sigma^2)   (Thurstone / probit model),
# with sigma chosen so that the pairwise accuracy over pairs of generator samples equals p_V
# exactly. Comparisons of actions with a large reward gap are more reliable than those of nearly
# equal actions, which is what a learned verifier does; a tournament of independent coin-flip
# comparisons would instead change the selection rule and make a pair's accuracy ignore the gap.
# p_V < 0.5 is a verifier that prefers worse actions: V = -R + eps with the noise of 1 - p_V.
# p_V = 0.5 is pure noise (sigma = inf): V = eps. p_V = 1 is the perfect verifier V = R.

_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(64)
_GL_D = 0.5 * (_GL_NODES + 1.0)  # Gauss-Legendre nodes mapped to [0, 1]
_GL_W = 0.5 * _GL_WEIGHTS


def pairwise_accuracy(sigma: float) -> float:
    """Pairwise accuracy P(V(a) > V(b) | R(a) > R(b)) of V = R + N(0, sigma^2) for R ~ U(0,1).

    The gap D = |R(a) - R(b)| has density 2(1-d) on [0,1] and a comparison is right w.p.
    Phi(D / s) with s = sigma sqrt(2), so p(s) = int_0^1 2(1-d) Phi(d/s) dd. In closed form
    p(s) = (1+s^2) Phi(1/s) + s phi(1/s) - 2 s phi(0) - s^2/2, used for s < 1 (the integrand is a
    steep step); for s >= 1 that form cancels catastrophically, so 1/2 + int 2(1-d) erf(d/(s
    sqrt 2))/2 dd is integrated with 64-point Gauss-Legendre (smooth integrand, exact to ~1e-16).
    Decreases from 1 (sigma=0) to 1/2 (sigma -> inf).
    """
    if isinstance(sigma, bool) or not isinstance(sigma, numbers.Real) or not float(sigma) >= 0.0:
        raise ValueError(f"sigma must be a number >= 0 (inf allowed), got {sigma!r}")
    s = float(sigma) * math.sqrt(2.0)
    if s == 0.0:
        return 1.0
    if math.isinf(s):
        return 0.5
    if s < 1.0:
        u = 1.0 / s
        phi0 = 1.0 / math.sqrt(2.0 * math.pi)
        return float((1 + s * s) * special.ndtr(u) + s * phi0 * math.exp(-0.5 * u * u)
                     - 2.0 * s * phi0 - 0.5 * s * s)
    excess = 2.0 * (1.0 - _GL_D) * 0.5 * special.erf(_GL_D / (s * math.sqrt(2.0)))
    return float(0.5 + np.dot(_GL_W, excess))


def pairwise_noise_sigma(p_v: float) -> float:
    """Noise std sigma such that V = R + N(0, sigma^2) has pairwise accuracy p_v (R ~ U(0,1)).

    Defined for p_v in [0.5, 1]: 0 at p_v = 1, inf at p_v = 0.5; in between the root of
    pairwise_accuracy(sigma) = p_v (monotone) found by Brent's method on log sigma. A p_v < 0.5
    verifier uses the sigma of 1 - p_v on -R (see :func:`simulate`).
    """
    p_v = _check_prob(p_v, "p_v")
    if p_v < 0.5:
        raise ValueError(f"pairwise_noise_sigma needs p_v in [0.5, 1], got {p_v!r}")
    if p_v == 1.0:
        return 0.0
    if p_v == 0.5:
        return math.inf
    # At sigma = e^-40 the accuracy rounds to 1.0 and at e^40 to 0.5, so the bracket always holds.
    log_sigma = optimize.brentq(lambda ls: pairwise_accuracy(math.exp(ls)) - p_v, -40.0, 40.0,
                                xtol=1e-12, rtol=1e-12)
    return math.exp(log_sigma)


# --------------------------------------------------------------------------------------------
# Monte Carlo
# --------------------------------------------------------------------------------------------
# Each sampler maps (rng, shape=(trials, n), **params) to (rewards, scores), both (trials, n):
# rewards R_gt(a_i) and verifier scores V(a_i) of the n proposals of every trial.

Sampler = Callable[..., tuple[np.ndarray, np.ndarray]]


def _sample_binary_dependent(rng, shape, p_g, p_v1, p_v0):
    good = rng.random(shape) < p_g  # U in [0,1): P(U < p) = p exactly, also for p in {0, 1}
    correct = rng.random(shape) < np.where(good, p_v1, p_v0)
    return good.astype(np.float64), (good == correct).astype(np.float64)  # V = R iff correct


def _sample_binary(rng, shape, p_g, p_v):
    return _sample_binary_dependent(rng, shape, p_g, p_v, p_v)


def _sample_gaussian(rng, shape, sigma_g, sigma_v, mu_g=0.0):
    r = mu_g + sigma_g * rng.standard_normal(shape)
    return r, r + sigma_v * rng.standard_normal(shape)


def _sample_gmm(rng, shape, sigma_g, sigma_v):
    # 0.5 N(-0.5, sigma_g^2) + 0.5 N(0.5, sigma_g^2): two equally likely action modes (push / pull).
    mode = np.where(rng.random(shape) < 0.5, -0.5, 0.5)
    r = mode + sigma_g * rng.standard_normal(shape)
    return r, r + sigma_v * rng.standard_normal(shape)


def _sample_uniform(rng, shape, sigma_v):
    r = rng.random(shape)
    return r, r + sigma_v * rng.standard_normal(shape)


def _sample_pairwise(rng, shape, p_v):
    r = rng.random(shape)
    sign = 1.0 if p_v >= 0.5 else -1.0  # p_v < 0.5: the verifier prefers worse actions
    sigma = pairwise_noise_sigma(max(p_v, 1.0 - p_v))
    noise = rng.standard_normal(shape)
    if math.isinf(sigma):  # p_v = 0.5: scores carry no information about rewards
        return r, noise
    return r, sign * r + sigma * noise


# kind -> (sampler, required params, optional params with defaults)
_KIND_SPECS: dict[str, tuple[Sampler, tuple[str, ...], dict[str, float]]] = {
    "binary": (_sample_binary, ("p_g", "p_v"), {}),
    "binary_dependent": (_sample_binary_dependent, ("p_g", "p_v1", "p_v0"), {}),
    "gaussian": (_sample_gaussian, ("sigma_g", "sigma_v"), {"mu_g": 0.0}),
    "gmm": (_sample_gmm, ("sigma_g", "sigma_v"), {}),
    "uniform": (_sample_uniform, ("sigma_v",), {}),
    "pairwise": (_sample_pairwise, ("p_v",), {}),
}
KINDS: tuple[str, ...] = tuple(_KIND_SPECS)


def _check_params(kind: str, params: dict[str, object]) -> dict[str, float]:
    """Validate kind and its params; return the params with defaults filled in, as floats."""
    if kind not in _KIND_SPECS:
        raise ValueError(f"unknown simulation kind {kind!r}; expected one of {list(KINDS)}")
    _, required, optional = _KIND_SPECS[kind]
    unknown = sorted(set(params) - set(required) - set(optional))
    missing = [k for k in required if k not in params]
    if unknown or missing:
        raise ValueError(f"kind {kind!r}: unknown params {unknown}, missing params {missing} "
                         f"(required {list(required)}, optional {list(optional)})")
    out: dict[str, float] = {}
    for key, value in {**optional, **params}.items():
        if key.startswith("p_"):
            out[key] = _check_prob(value, key)
        elif key.startswith("sigma_"):
            out[key] = _check_sigma(value, key)
        else:
            out[key] = _check_real(value, key)
    return out


def _simulate_arrays(kind: str, n: int, trials: int, seed: int,
                     params: dict[str, object]) -> tuple[np.ndarray, np.ndarray]:
    """Run trials of kind; return (reward of the verifier's pick, reward of sample 0), each (trials,).

    The verifier's pick is argmax_i V(a_i) with ties broken uniformly at random (as the paper says
    for binary scores; for continuous scores ties have probability 0 except in degenerate
    zero-noise settings). Deterministic for a seed: one numpy Generator drawn from it.
    """
    n = _check_n(n)
    if isinstance(trials, bool) or not isinstance(trials, numbers.Integral) or trials < 2:
        raise ValueError(f"trials must be an integer >= 2 (a standard error needs 2), got {trials!r}")
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    checked = _check_params(kind, params)
    rng = np.random.default_rng(int(seed))
    shape = (int(trials), n)
    rewards, scores = _KIND_SPECS[kind][0](rng, shape, **checked)  # (T, n), (T, n)
    # Random tie-break: among the entries equal to the row maximum take the one with the largest
    # uniform key (others get key -1, below any uniform draw).
    is_max = scores == scores.max(axis=1, keepdims=True)  # (T, n)
    pick = np.where(is_max, rng.random(shape), -1.0).argmax(axis=1)  # (T,)
    r_pick = np.take_along_axis(rewards, pick[:, None], axis=1)[:, 0]  # (T,)
    return r_pick, rewards[:, 0]


def _mean_se(x: np.ndarray) -> tuple[float, float]:
    """Sample mean and its standard error (ddof=1)."""
    return float(x.mean()), float(x.std(ddof=1) / math.sqrt(x.size))


def simulate(kind: str, n: int, trials: int, seed: int, **params: float) -> tuple[float, float]:
    """Monte Carlo improvement of verifier selection over naive sampling: (mean, standard error).

    Per trial: draw n proposals, score them, and record R(argmax_i V(a_i)) - R(a_1), the reward of
    the verifier's pick minus that of the first sample (as in App. A.3). Returns the mean over
    ``trials`` and its standard error. Kinds and params:

    * ``"binary"``: p_g, p_v (Theorem A). ``"binary_dependent"``: p_g, p_v1, p_v0 (Theorem A').
    * ``"gaussian"``: sigma_g, sigma_v, optional mu_g (default 0; the gain does not depend on it).
      R ~ N(mu_g, sigma_g^2), V = R + N(0, sigma_v^2).
    * ``"gmm"``: sigma_g, sigma_v. R ~ 0.5 N(-0.5, sigma_g^2) + 0.5 N(0.5, sigma_g^2), Gaussian
      verifier noise sigma_v.
    * ``"uniform"``: sigma_v. R ~ U(0,1), Gaussian verifier noise sigma_v.
    * ``"pairwise"``: p_v. R ~ U(0,1), V = R + N(0, sigma^2) with sigma calibrated so that
      P(V(a) > V(b) | R(a) > R(b)) = p_v (:func:`pairwise_noise_sigma`; p_v < 0.5 scores -R).

    Unknown kind, unknown or missing params, or out-of-range values raise ValueError naming them.
    Vectorised: memory ~ 5 * 8 * trials * n bytes (10k trials x n=200 is ~80 MB, ~0.1 s).
    """
    r_pick, r_first = _simulate_arrays(kind, n, trials, seed, params)
    return _mean_se(r_pick - r_first)


def simulate_reward(kind: str, n: int, trials: int, seed: int, **params: float) -> tuple[float, float]:
    """Like :func:`simulate` but returns the mean reward of the verifier's pick and its s.e.

    This is the quantity the closed forms of Theorems A and A' give (E[R_gt(a_w/ver)]).
    """
    r_pick, _ = _simulate_arrays(kind, n, trials, seed, params)
    return _mean_se(r_pick)


# --------------------------------------------------------------------------------------------
# the theory stage
# --------------------------------------------------------------------------------------------

# First key of every simulated point's seed, one per sweep, so that sweeps never share streams.
_SEED_BINARY, _SEED_EXAMPLES, _SEED_SWEEP, _SEED_DEFAULTS = 0, 1, 2, 3

# axis name -> (short symbol, axis label)
_AXES = {
    "n": ("$N$", "number of samples $N$"),
    "sigma_g": ("$\\sigma_G$", "generator reward std $\\sigma_G$"),
    "sigma_v": ("$\\sigma_V$", "verifier noise std $\\sigma_V$"),
    "p_v": ("$p_V$", "verifier pairwise accuracy $p_V$"),
}

_ez_exact = functools.lru_cache(maxsize=None)(expected_max_std_normal_exact)


def _point_seed(root: int, *keys: int) -> int:
    """Independent seed for one simulated point, derived from the root seed and the point's keys."""
    return int(np.random.SeedSequence([root, *keys]).generate_state(1, dtype=np.uint64)[0])


def _z(diff: float, se: float) -> float:
    """|diff| in standard errors; a deterministic point (se = 0) counts as 0 if it matches exactly."""
    if se > 0.0:
        return abs(diff) / se
    return 0.0 if abs(diff) < 1e-12 else math.inf


def _dense_n(n_grid: list[int], points: int = 80) -> list[int]:
    """Integer N from 1 to max(n_grid), log-spaced, plus the grid itself: abscissae of smooth lines."""
    dense = np.round(np.geomspace(1, max(n_grid), points)).astype(int)
    return np.union1d(dense, np.asarray(n_grid, dtype=int)).tolist()


def _dense(grid: list[float], points: int = 100) -> list[float]:
    return np.linspace(min(grid), max(grid), points).tolist()


def _sweep(kind: str, n_default: int, defaults: dict[str, float], axes: list[tuple[str, list]],
           trials: int, seed: int, fig_key: int, pbar) -> list[tuple[list[float], list[float], list[float]]]:
    """Simulated gain along each axis (one parameter varied, the others at their defaults).

    Returns one (x, means, standard errors) triple of equal-length lists per axis.
    """
    out = []
    for ai, (name, grid) in enumerate(axes):
        means, ses = [], []
        for pi, value in enumerate(grid):
            n, params = n_default, dict(defaults)
            if name == "n":
                n = int(value)
            else:
                params[name] = float(value)
            m, s = simulate(kind, n, trials, _point_seed(seed, _SEED_SWEEP, fig_key, ai, pi), **params)
            means.append(m)
            ses.append(s)
            pbar.update()
        out.append(([float(v) for v in grid], means, ses))
    return out


def _gain_panel(rep, name: str, x: list[float], means: list[float], ses: list[float], lines: list) -> object:
    symbol, xlabel = _AXES[name]
    return rep.Panel(title=f"gain vs {symbol}", xlabel=xlabel, ylabel="improvement over naive sampling",
                     curves=[rep.Curve(label="simulation", x=x, sim_mean=means, sim_se=ses, lines=lines)],
                     xscale="log" if name == "n" else "linear")


def _binary_figure(rep, cfg: TheoryConfig, path: Path, bar) -> dict[str, float]:
    """Theorems A and A': closed-form vs simulated reward of the verifier's pick against N."""
    b, T = cfg.binary, cfg.trials
    n_line = list(range(1, max(b.n_grid) + 1))
    panels, metrics = [], {}
    for fig_key, (title, kind, rows) in enumerate([
        ("Theorem A (independent accuracy)", "binary", b.pairs),
        ("Theorem A' (accuracy depends on the reward)", "binary_dependent", b.dependent_triples),
    ]):
        curves, zs = [], []
        with bar(len(rows) * len(b.n_grid), f"theory: {kind}") as pbar:
            for ci, row in enumerate(rows):
                if kind == "binary":
                    params = {"p_g": row[0], "p_v": row[1]}
                    closed = [expected_reward_binary(row[0], row[1], n) for n in n_line]
                    label = f"$p_G$={row[0]:g}, $p_V$={row[1]:g}"
                else:
                    params = {"p_g": row[0], "p_v1": row[1], "p_v0": row[2]}
                    closed = [expected_reward_binary_dependent(row[0], row[1], row[2], n) for n in n_line]
                    label = f"$p_G$={row[0]:g}, $p_{{V1}}$={row[1]:g}, $p_{{V0}}$={row[2]:g}"
                means, ses = [], []
                for pi, n in enumerate(b.n_grid):
                    m, s = simulate_reward(kind, n, T, _point_seed(cfg.seed, _SEED_BINARY, fig_key, ci, pi), **params)
                    means.append(m)
                    ses.append(s)
                    # The reward is Bernoulli(closed form): its exact s.e. stops a lucky all-ones
                    # sample (sample s.e. 0) from reading as an infinite deviation at few trials.
                    c = closed[n - 1]
                    zs.append(_z(m - c, max(s, math.sqrt(c * (1.0 - c) / T))))
                    pbar.update()
                lines = [rep.Line("closed form", n_line, closed, "-"),
                         rep.Line("naive sampling ($p_G$)", n_line, [row[0]] * len(n_line), ":")]
                curves.append(rep.Curve(label=label, x=[float(n) for n in b.n_grid], sim_mean=means, sim_se=ses,
                                        lines=lines))
        metrics[f"{kind}_max_abs_z"] = max(zs)
        panels.append(rep.Panel(title=title, xlabel="number of samples $N$",
                                ylabel="expected reward of executed action", curves=curves))
    rep.save_figure(panels, path, suptitle=f"Binary reward: closed form (lines) vs simulation (markers, {T} "
                                           f"trials, $\\pm$1.96 s.e.)")
    return metrics


def _examples_table(rep, cfg: TheoryConfig, path: Path) -> dict[str, float]:
    """Table of Theorem A numerical examples: naive, closed form and simulated reward."""
    rows, metrics = [], {}
    for i, (n_f, p_g, p_v) in enumerate(cfg.binary.examples):
        n = int(n_f)
        closed = expected_reward_binary(p_g, p_v, n)
        m, s = simulate_reward("binary", n, cfg.trials, _point_seed(cfg.seed, _SEED_EXAMPLES, i), p_g=p_g, p_v=p_v)
        rows.append(rep.ExampleRow(n=n, p_g=p_g, p_v=p_v, naive=p_g, closed_form=closed, simulated=m, se=s))
        metrics.update({f"example{i}_n": n, f"example{i}_p_g": p_g, f"example{i}_p_v": p_v,
                        f"example{i}_naive": p_g, f"example{i}_closed_form": closed,
                        f"example{i}_simulated": m, f"example{i}_se": s})
    rep.write_examples_table(rows, path, trials=cfg.trials)
    return metrics


def _gaussian_figure(rep, cfg: TheoryConfig, path: Path, bar) -> dict[str, float]:
    """Gaussian reward: simulated gain vs the App. A.3 formula (EVT and exact E[Z_(N)])."""
    g, T = cfg.gaussian, cfg.trials
    axes = [("n", g.n_grid), ("sigma_g", g.sigma_g_grid), ("sigma_v", g.sigma_v_grid)]
    with bar(sum(len(grid) for _, grid in axes), "theory: gaussian") as pbar:
        res = _sweep("gaussian", g.n, {"sigma_g": g.sigma_g, "sigma_v": g.sigma_v, "mu_g": g.mu_g}, axes,
                     T, cfg.seed, 0, pbar)

    def args(name: str, v: float) -> tuple[int, float, float]:  # (n, sigma_g, sigma_v) at a point of an axis
        return (int(v) if name == "n" else g.n, v if name == "sigma_g" else g.sigma_g,
                v if name == "sigma_v" else g.sigma_v)

    def approx(name: str, v: float) -> float:
        return gaussian_gain(*args(name, v))

    def exact(name: str, v: float) -> float:
        n, sg, sv = args(name, v)
        return _ez_exact(n) * sg**2 / math.hypot(sg, sv) if sg > 0 else 0.0

    z_exact, z_approx, panels = [], [], []
    for (name, grid), (x, means, ses) in zip(axes, res):
        z_exact += [_z(m - exact(name, v), s) for v, m, s in zip(x, means, ses)]
        z_approx += [_z(m - approx(name, v), s) for v, m, s in zip(x, means, ses)]
        xs = _dense_n(grid) if name == "n" else _dense(grid)
        panels.append(_gain_panel(rep, name, x, means, ses, [
            rep.Line("closed form, EVT approx. of $E[Z_{(N)}]$ (App. A.3)", xs, [approx(name, v) for v in xs], "-"),
            rep.Line("same formula, exact $E[Z_{(N)}]$ (numerical integral)", xs, [exact(name, v) for v in xs], "--"),
        ]))
    rep.save_figure(panels, path, suptitle=f"Gaussian reward: defaults $N$={g.n}, $\\sigma_G$={g.sigma_g:g}, "
                                           f"$\\sigma_V$={g.sigma_v:g} ({T} trials, $\\pm$1.96 s.e.)")
    m, s = simulate("gaussian", g.n, T, _point_seed(cfg.seed, _SEED_DEFAULTS, 0),
                    sigma_g=g.sigma_g, sigma_v=g.sigma_v, mu_g=g.mu_g)
    rel = [abs(expected_max_std_normal(n) / _ez_exact(n) - 1.0) for n in g.n_grid if n >= 2]
    return {
        "gaussian_max_abs_z_exact": max(z_exact),  # sim vs the exact identity: should look like noise
        "gaussian_max_abs_z_approx": max(z_approx),  # includes the EVT approximation's bias
        "gaussian_max_rel_err_evt": max(rel, default=0.0),  # |EVT / exact E[Z_(N)] - 1| over n_grid, N >= 2
        "gaussian_rel_err_evt_default": abs(expected_max_std_normal(g.n) / _ez_exact(g.n) - 1.0) if g.n >= 2 else 0.0,
        "gaussian_gain_default_evt": approx("n", g.n),
        "gaussian_gain_default_exact": exact("n", g.n),
        "gaussian_gain_default_sim": m,
        "gaussian_gain_default_se": s,
    }


def _reference_figure(rep, cfg: TheoryConfig, kind: str, path: Path, bar) -> dict[str, float]:
    """GMM or uniform reward: simulation, plus the Gaussian formula with the distribution's variance.

    The paper has no closed form here. The dashed line (labelled "reference only") is the Gaussian
    gain with exact E[Z_(N)] and the reward variance matched (GMM: sigma_G^2 + 0.25, uniform: 1/12);
    it is not a theorem for these distributions (e.g. the uniform maximum is bounded).
    """
    T = cfg.trials
    if kind == "gmm":
        c = cfg.gmm
        axes = [("n", c.n_grid), ("sigma_g", c.sigma_g_grid), ("sigma_v", c.sigma_v_grid)]
        fixed = {"sigma_g": c.sigma_g, "sigma_v": c.sigma_v}
        fig_key = 1
        title = "Gaussian-mixture reward $0.5\\,N(-0.5,\\sigma_G^2)+0.5\\,N(0.5,\\sigma_G^2)$"
        defaults = f"$N$={c.n}, $\\sigma_G$={c.sigma_g:g}, $\\sigma_V$={c.sigma_v:g}"
    else:
        c = cfg.uniform
        axes = [("n", c.n_grid), ("sigma_v", c.sigma_v_grid)]
        fixed = {"sigma_v": c.sigma_v}
        fig_key = 2
        title = "Uniform reward $U(0,1)$, Gaussian verifier noise"
        defaults = f"$N$={c.n}, $\\sigma_V$={c.sigma_v:g}"
    with bar(sum(len(grid) for _, grid in axes), f"theory: {kind}") as pbar:
        res = _sweep(kind, c.n, fixed, axes, T, cfg.seed, fig_key, pbar)

    def reference(name: str, v: float) -> float:
        n = int(v) if name == "n" else c.n
        sg = v if name == "sigma_g" else fixed.get("sigma_g", 0.0)
        sv = v if name == "sigma_v" else fixed["sigma_v"]
        var = sg**2 + 0.25 if kind == "gmm" else 1.0 / 12.0
        return _ez_exact(n) * var / math.sqrt(var + sv**2)

    panels = []
    for (name, grid), (x, means, ses) in zip(axes, res):
        xs = _dense_n(grid) if name == "n" else _dense(grid)
        ref = rep.Line("reference only: Gaussian formula, matched variance", xs, [reference(name, v) for v in xs], "--")
        panels.append(_gain_panel(rep, name, x, means, ses, [ref]))
    rep.save_figure(panels, path, suptitle=f"{title}: defaults {defaults} ({T} trials, $\\pm$1.96 s.e.)")
    m, s = simulate(kind, c.n, T, _point_seed(cfg.seed, _SEED_DEFAULTS, fig_key), **fixed)
    return {f"{kind}_gain_default_sim": m, f"{kind}_gain_default_se": s}


def _pairwise_figure(rep, cfg: TheoryConfig, path: Path, bar) -> dict[str, float]:
    """Pairwise-accuracy verifier on U(0,1) rewards: simulation, plus the exact perfect-verifier gain."""
    p, T = cfg.pairwise, cfg.trials
    axes = [("n", p.n_grid), ("p_v", p.p_v_grid)]
    with bar(sum(len(grid) for _, grid in axes), "theory: pairwise") as pbar:
        res = _sweep("pairwise", p.n, {"p_v": p.p_v}, axes, T, cfg.seed, 3, pbar)
    panels = []
    for (name, grid), (x, means, ses) in zip(axes, res):
        if name == "n":  # E[max of N U(0,1)] - E[U] = N/(N+1) - 1/2: the ceiling any verifier can reach
            xs = _dense_n(grid)
            lines = [rep.Line("perfect verifier ($p_V$=1), exact $(N-1)/(2(N+1))$", xs,
                              [(v - 1) / (2 * (v + 1)) for v in xs], "--")]
        else:
            lines = [rep.Line("no improvement", [min(grid), max(grid)], [0.0, 0.0], ":")]
        panels.append(_gain_panel(rep, name, x, means, ses, lines))
    rep.save_figure(panels, path, suptitle=f"Verifier with pairwise accuracy $p_V$ (calibrated Gaussian noise), "
                                           f"$U(0,1)$ reward: defaults $N$={p.n}, $p_V$={p.p_v:g} "
                                           f"({T} trials, $\\pm$1.96 s.e.)")
    m, s = simulate("pairwise", p.n, T, _point_seed(cfg.seed, _SEED_DEFAULTS, 3), p_v=p.p_v)
    metrics = {"pairwise_gain_default_sim": m, "pairwise_gain_default_se": s}
    sigma = pairwise_noise_sigma(max(p.p_v, 1.0 - p.p_v))
    if math.isfinite(sigma):  # p_V = 0.5 is pure noise (sigma = inf); metrics must stay finite
        metrics["pairwise_noise_sigma_default"] = sigma
    return metrics


def run_theory(cfg: TheoryConfig, figures_dir: Path, tables_dir: Path,
               progress: bool = True) -> dict[str, float]:
    """Run the theory stage: all sweeps, five figures, one LaTeX table; return flat metrics.

    Writes (atomically) figures_dir/theory_{binary,gaussian,gmm,uniform,pairwise}.png and
    tables_dir/theory_examples.tex. Metrics (finite floats):

    * ``example{i}_{n,p_g,p_v,naive,closed_form,simulated,se}``: the numerical-example rows;
    * ``binary_max_abs_z``, ``binary_dependent_max_abs_z``, ``gaussian_max_abs_z_exact``: largest
      |closed form - simulation| in standard errors over each figure (noise only: ~3 for ~100 points);
      ``gaussian_max_abs_z_approx`` also contains the bias of the EVT approximation, whose relative
      error over the N grid is ``gaussian_max_rel_err_evt``;
    * ``{gaussian,gmm,uniform,pairwise}_gain_default_{sim,se}`` (+ closed forms for the Gaussian);
    * ``wall_time_s``.
    """
    from tqdm.auto import tqdm

    from have.reporting import theory_report as rep  # matplotlib is imported only when figures are made

    figures_dir, tables_dir = Path(figures_dir), Path(tables_dir)

    def bar(total: int, desc: str):
        return tqdm(total=total, desc=desc, disable=not progress, leave=False)

    metrics: dict[str, float] = {}
    metrics |= _binary_figure(rep, cfg, figures_dir / "theory_binary.png", bar)
    metrics |= _examples_table(rep, cfg, tables_dir / "theory_examples.tex")
    metrics |= _gaussian_figure(rep, cfg, figures_dir / "theory_gaussian.png", bar)
    metrics |= _reference_figure(rep, cfg, "gmm", figures_dir / "theory_gmm.png", bar)
    metrics |= _reference_figure(rep, cfg, "uniform", figures_dir / "theory_uniform.png", bar)
    metrics |= _pairwise_figure(rep, cfg, figures_dir / "theory_pairwise.png", bar)
    return {k: float(v) for k, v in metrics.items()}
