"""The theory stage's work: the sweeps of the generation-verification gap, their figures and the
examples table (paper Sec. 4, App. A). The closed forms and the Monte Carlo simulator it compares
are :mod:`have.theory`; drawing is :mod:`have.reporting.theory_report`. :func:`run_theory` is what
``stages/theory.py`` calls.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np

from have.theory import (expected_max_std_normal, expected_max_std_normal_exact, expected_reward_binary,
                         expected_reward_binary_dependent, gaussian_gain, pairwise_noise_sigma, simulate,
                         simulate_reward)
from have.theory_config import TheoryConfig

__all__ = ["run_theory"]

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
