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

The theory stage's sweeps, figures and table are :mod:`have.reporting.theory_stage`.
"""

from __future__ import annotations

import math
import numbers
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
