"""The params.yaml ``theory:`` section (paper Sec. 4, App. A): the theory stage's configuration.

Plain dataclasses with their range checks; no numpy or scipy, so checking params.yaml does not load
the theory's numerics (:mod:`have.theory` re-exports these classes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["BinaryTheoryConfig", "GaussianTheoryConfig", "GmmTheoryConfig", "UniformTheoryConfig",
           "PairwiseTheoryConfig", "TheoryConfig"]


# --------------------------------------------------------------------------------------------
# configuration of the theory stage
# --------------------------------------------------------------------------------------------


def _require(cond: bool, name: str, what: str) -> None:
    if not cond:
        raise ValueError(f"theory config: {name} {what}")


def _check_n_grid(grid: list[int], name: str) -> None:
    _require(len(grid) > 0 and all(isinstance(v, int) and not isinstance(v, bool) and v >= 1
                                   for v in grid), name, f"must be a non-empty list of ints >= 1, got {grid!r}")


def _check_sigma_grid(grid: list[float], name: str) -> None:
    _require(len(grid) > 0 and all(isinstance(v, (int, float)) and 0.0 <= v < math.inf for v in grid),
             name, f"must be a non-empty list of finite numbers >= 0, got {grid!r}")


def _check_rows(rows: list[list[float]], width: int, name: str) -> None:
    _require(len(rows) > 0 and all(len(r) == width for r in rows), name,
             f"must be a non-empty list of rows of {width} numbers, got {rows!r}")


def _check_probs(values: list[float], name: str) -> None:
    _require(all(0.0 <= v <= 1.0 for v in values), name, f"must hold probabilities in [0, 1], got {values!r}")


@dataclass(frozen=True)
class BinaryTheoryConfig:
    """Binary-reward figures (Theorems A and A') and the numerical-example table."""

    n_grid: list[int]  # sample counts N at which rewards are simulated (closed form drawn for every N up to max)
    pairs: list[list[float]]  # [p_G, p_V] per Theorem A curve (e.g. [0.2, 0.9]: weak generator, good verifier)
    dependent_triples: list[list[float]]  # [p_G, p_V1, p_V0] per Theorem A' curve
    examples: list[list[float]]  # [N, p_G, p_V] rows of tables/theory_examples.tex (N an integer value)

    def __post_init__(self) -> None:
        _check_n_grid(self.n_grid, "binary.n_grid")
        _check_rows(self.pairs, 2, "binary.pairs")
        _check_probs([v for r in self.pairs for v in r], "binary.pairs")
        _check_rows(self.dependent_triples, 3, "binary.dependent_triples")
        _check_probs([v for r in self.dependent_triples for v in r], "binary.dependent_triples")
        _check_rows(self.examples, 3, "binary.examples")
        _require(all(float(r[0]).is_integer() and r[0] >= 1 for r in self.examples), "binary.examples",
                 f"first column (N) must hold integers >= 1, got {self.examples!r}")
        _check_probs([v for r in self.examples for v in r[1:]], "binary.examples")


@dataclass(frozen=True)
class GaussianTheoryConfig:
    """Gaussian rewards R ~ N(mu_G, sigma_G^2) with Gaussian verifier noise (App. A.3)."""

    n: int  # N held fixed in the sigma_G and sigma_V panels (paper: 50)
    sigma_g: float  # sigma_G held fixed in the N and sigma_V panels (paper: 1.0)
    sigma_v: float  # sigma_V held fixed in the N and sigma_G panels (paper: 0.5)
    mu_g: float  # generator mean reward mu_G (the gain does not depend on it)
    n_grid: list[int]  # N values of the gain-vs-N panel
    sigma_g_grid: list[float]  # sigma_G values of the gain-vs-sigma_G panel
    sigma_v_grid: list[float]  # sigma_V values of the gain-vs-sigma_V panel

    def __post_init__(self) -> None:
        _check_n_grid([self.n], "gaussian.n")
        _check_sigma_grid([self.sigma_g, self.sigma_v], "gaussian.sigma_g/sigma_v")
        _require(math.isfinite(self.mu_g), "gaussian.mu_g", "must be finite")
        _check_n_grid(self.n_grid, "gaussian.n_grid")
        _check_sigma_grid(self.sigma_g_grid, "gaussian.sigma_g_grid")
        _check_sigma_grid(self.sigma_v_grid, "gaussian.sigma_v_grid")


@dataclass(frozen=True)
class GmmTheoryConfig:
    """Gaussian-mixture rewards 0.5 N(-0.5, sigma_G^2) + 0.5 N(0.5, sigma_G^2), Gaussian verifier noise."""

    n: int  # N held fixed in the sigma_G and sigma_V panels (paper: 20)
    sigma_g: float  # per-mode std sigma_G held fixed in the other panels (paper: 1.0)
    sigma_v: float  # verifier noise sigma_V held fixed in the other panels (paper: 0.5)
    n_grid: list[int]  # N values of the gain-vs-N panel
    sigma_g_grid: list[float]  # sigma_G values of the gain-vs-sigma_G panel
    sigma_v_grid: list[float]  # sigma_V values of the gain-vs-sigma_V panel

    def __post_init__(self) -> None:
        _check_n_grid([self.n], "gmm.n")
        _check_sigma_grid([self.sigma_g, self.sigma_v], "gmm.sigma_g/sigma_v")
        _check_n_grid(self.n_grid, "gmm.n_grid")
        _check_sigma_grid(self.sigma_g_grid, "gmm.sigma_g_grid")
        _check_sigma_grid(self.sigma_v_grid, "gmm.sigma_v_grid")


@dataclass(frozen=True)
class UniformTheoryConfig:
    """Uniform rewards U(0, 1) with Gaussian verifier noise."""

    n: int  # N held fixed in the sigma_V panel (paper: 20)
    sigma_v: float  # verifier noise sigma_V held fixed in the N panel (paper: 0.5)
    n_grid: list[int]  # N values of the gain-vs-N panel
    sigma_v_grid: list[float]  # sigma_V values of the gain-vs-sigma_V panel

    def __post_init__(self) -> None:
        _check_n_grid([self.n], "uniform.n")
        _check_sigma_grid([self.sigma_v], "uniform.sigma_v")
        _check_n_grid(self.n_grid, "uniform.n_grid")
        _check_sigma_grid(self.sigma_v_grid, "uniform.sigma_v_grid")


@dataclass(frozen=True)
class PairwiseTheoryConfig:
    """Uniform rewards U(0, 1), verifier defined by its pairwise accuracy p_V (calibrated Thurstone noise)."""

    n: int  # N held fixed in the p_V panel (paper: 20)
    p_v: float  # pairwise accuracy P(V(a)>V(b) | R(a)>R(b)) held fixed in the N panel (paper: 0.8)
    n_grid: list[int]  # N values of the gain-vs-N panel
    p_v_grid: list[float]  # p_V values of the gain-vs-p_V panel

    def __post_init__(self) -> None:
        _check_n_grid([self.n], "pairwise.n")
        _check_probs([self.p_v], "pairwise.p_v")
        _check_n_grid(self.n_grid, "pairwise.n_grid")
        _require(len(self.p_v_grid) > 0, "pairwise.p_v_grid", "must be non-empty")
        _check_probs(self.p_v_grid, "pairwise.p_v_grid")


@dataclass(frozen=True)
class TheoryConfig:
    """Everything the theory stage (paper Sec. 4, App. A) reads from params.yaml ``theory:``."""

    seed: int  # root seed; each simulated point gets its own stream via numpy SeedSequence
    trials: int  # Monte Carlo trials per simulated point (paper: 10000)
    binary: BinaryTheoryConfig  # Theorems A / A' figure and the numerical-example table
    gaussian: GaussianTheoryConfig  # Gaussian reward figure (closed form available)
    gmm: GmmTheoryConfig  # Gaussian-mixture reward figure (simulation only)
    uniform: UniformTheoryConfig  # uniform reward figure (simulation only)
    pairwise: PairwiseTheoryConfig  # pairwise-accuracy verifier figure (simulation only)

    def __post_init__(self) -> None:
        for name, value, lo in (("seed", self.seed, 0), ("trials", self.trials, 2)):
            _require(isinstance(value, int) and not isinstance(value, bool) and value >= lo, name,
                     f"must be an int >= {lo}, got {value!r}")
