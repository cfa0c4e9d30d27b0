"""Classifier guidance of the 3DAF generator with the verifier's gradient (paper App. E.5).

The paper's alternative to "generate N, let the verifier pick": steer every denoising step of
the unconditional generator with the gradient of the verifier's score (Dhariwal & Nichol's
classifier guidance). The verifier scores *dense action fields*, the generator denoises
*flows*, so each step maps the current flow to one action field by a differentiable rule:

    w_i   = ||f_i||                                    (N, P)   flow magnitudes as weights
    f_bar = sum_i w_i f_i / sum_i w_i                  (N, 3)   weighted mean direction
    p_bar = sum_i w_i p_i / sum_i w_i                  (N, 3)   weighted grasp centre
    d_hat = f_bar / ||f_bar||
    field = d_hat * exp(-c ||p - p_bar||^2)            (N, P', 3) on the verifier's cloud

    eps'  = eps - scale * sqrt(1 - abar_t) * grad_{x_t} V(field(x0_hat(x_t)) | history)

Which flow is mapped to the field: the sampler's current estimate of the clean flow,
x0_hat(x_t) = (x_t - sqrt(1 - abar_t) eps(x_t)) / sqrt(abar_t), with the gradient taken with
respect to x_t through the denoiser (``guide_on="x0"``, the policy's default). Why: the paper
maps "the noisy articulation flow *prediction* from each step", and the verifier was trained on
clean flows only, so x0_hat (the flow the step predicts) is the closest in-distribution input
it can get. The classical recipe, the classifier reading x_t itself (``guide_on="x_t"``, one
verifier backward per step and none through the generator), is kept as an option: measured on
tiny random models (tests/eval/test_guidance.py), x_t guidance lowered the final score for one
of four random verifiers, x0 guidance raised it for all four. Neither clamps x0_hat before the
field (the sampler's clip_x0 still applies to the step itself): a clamp would zero the gradient
of saturated components.

The evaluation policy (:class:`ClassifierGuidancePolicy`) acts with ONE guided sample per step
and no verifier argmax: the paper compares generation "with and without classifier guidance"
against HAVE, i.e. guidance replaces selection. ``cfg.samples`` (N) is therefore not used.
Step 0 (empty history) is guided too: the verifier's unconditional path scores it.

Measured on the trained fullset checkpoints (12 step-0 decisions on 3 objects, x0 guidance,
verifier score of the produced field vs scale 0): +0.0003 at scale 1, +0.006 at 10, +0.017 at
100, +0.027 at 1000 (always up, never by much): the verifier's gradient through the weighted
field is small, so ``evaluate.policy.cg_scale`` needs a sweep rather than the default 1.
Cost per decision (CPU, 512-point verifier cloud, 10 DDIM steps): ~0.45 s against ~0.12 s for
Generator Only and ~0.6 s for HAVE with N = 10 (a loaded 2-core machine).
"""

from __future__ import annotations

import time
from typing import Any, Callable, Sequence

import numpy as np
import torch
from torch import Tensor

from have.eval.scoring import VerifierScorer, combine_max_history, decision_seed
from have.eval.interface import Decision, Step
from have.executor import derive_seed
from have.models.flow_action import flow_to_actions
from have.models.generator import subsample_clouds
from have.models.verifier import History
from have.nn.diffusion import EpsFn, EpsOut, GaussianDiffusion

__all__ = [
    "weighted_action",
    "weighted_action_field",
    "guided_eps_fn",
    "guided_sample",
    "ClassifierGuidancePolicy",
]

_EPS = 1e-8

# x -> scores (B,) of the B flows x (B, P, 3), differentiable in x
ScoreFn = Callable[[Tensor], Tensor]


def weighted_action(flow: Tensor, points: Tensor) -> tuple[Tensor, Tensor]:
    """Magnitude-weighted grasp centre and unit direction of flows (differentiable).

    flow (N, P, 3) on points (P, 3) (or (N, P, 3)) -> p_bar (N, 3), d_hat (N, 3).
    The magnitude is smoothed by 1e-8 at 0 (so an all-zero flow has a finite gradient).
    """
    if flow.ndim != 3 or flow.shape[-1] != 3:
        raise ValueError(f"flow must be (N, P, 3), got {tuple(flow.shape)}")
    pts = points.to(flow.dtype).expand(flow.shape)
    w = (flow.pow(2).sum(-1) + _EPS**2).sqrt()  # (N, P)
    wsum = w.sum(-1, keepdim=True)  # (N, 1)
    f_bar = (w.unsqueeze(-1) * flow).sum(-2) / wsum  # (N, 3)
    p_bar = (w.unsqueeze(-1) * pts).sum(-2) / wsum  # (N, 3)
    d_hat = f_bar / (f_bar.pow(2).sum(-1, keepdim=True) + _EPS**2).sqrt()
    return p_bar, d_hat


def weighted_action_field(flow: Tensor, flow_points: Tensor, field_points: Tensor, c: float) -> Tensor:
    """The dense action field of the weighted action of each flow (App. E.5), differentiable.

    flow (N, P, 3) on flow_points (P, 3); field_points (P', 3) the cloud the verifier reads
    (may differ from flow_points, e.g. fewer points); c in 1/m^2 (the verifier's cfg.c).
    Returns (N, P', 3) = d_hat * exp(-c ||p - p_bar||^2).
    """
    p_bar, d_hat = weighted_action(flow, flow_points)
    fp = field_points.to(flow.dtype)
    d2 = (fp.unsqueeze(0) - p_bar.unsqueeze(1)).pow(2).sum(-1, keepdim=True)  # (N, P', 1)
    return d_hat.unsqueeze(1) * torch.exp(-float(c) * d2)


def guided_eps_fn(
    eps_fn: EpsFn,
    score_fn: ScoreFn,
    diffusion: GaussianDiffusion,
    scale: float,
    guide_on: str = "x0",
    stats: dict | None = None,
) -> EpsFn:
    """Wrap a model's eps_fn(x_t, t) into the classifier-guided one.

    x_t (B, P, 3), t (B,) -> eps' (B, P, 3) = eps - scale * sqrt(1 - abar_t) * grad, with grad
    = d score_fn(y).sum() / d x_t and y = the x0 estimate (``guide_on="x0"``, gradient through
    the denoiser) or x_t itself (``"x_t"``); see the module docstring. The B rows are independent, so the gradient of
    the sum is each row's own gradient. A (eps, v) output keeps v unguided. ``scale == 0``
    returns the model's output untouched (and, without ``stats``, never calls the verifier).
    Works inside the samplers' ``no_grad``. ``stats``: if given, each call adds the time of the
    score and its gradient to ``stats["guidance_s"]`` and appends (t, scores (B,) before
    guidance) to ``stats["scores"]``.
    """
    if guide_on not in ("x_t", "x0"):
        raise ValueError(f"guide_on must be 'x_t' or 'x0', got {guide_on!r}")
    scale = float(scale)
    if stats is not None:
        stats.setdefault("guidance_s", 0.0)
        stats.setdefault("scores", [])

    def fn(x: Tensor, t: Tensor) -> EpsOut:
        if scale == 0.0 and stats is None:
            return eps_fn(x, t)
        if guide_on == "x_t":
            out = eps_fn(x, t)  # the denoiser needs no graph: the verifier reads x_t itself
        t0 = time.perf_counter()
        with torch.enable_grad():
            xg = x.detach().requires_grad_(True)
            if guide_on == "x0":
                out = eps_fn(xg, t)
                y = diffusion.predict_x0(xg, t, out[0] if isinstance(out, tuple) else out)
            else:
                y = xg
            scores = score_fn(y)
            grad = torch.autograd.grad(scores.sum(), xg)[0] if scale != 0.0 else None
        if guide_on == "x0":
            out = tuple(o.detach() for o in out) if isinstance(out, tuple) else out.detach()
        if stats is not None:
            stats["guidance_s"] += time.perf_counter() - t0
            stats["scores"].append((int(t[0]), scores.detach().cpu().tolist()))
        if grad is None:
            return out
        eps = out[0] if isinstance(out, tuple) else out
        coef = diffusion._extract(diffusion.sqrt_1m_ac, t, x)  # sqrt(1 - abar_t), (B, 1, 1)
        guided = eps - scale * coef * grad.to(eps.dtype)
        return (guided, out[1]) if isinstance(out, tuple) else guided

    return fn


def guided_sample(
    model: Any,
    points: Tensor,
    score_fn: ScoreFn,
    scale: float,
    n: int = 1,
    generator: torch.Generator | None = None,
    guide_on: str = "x0",
    stats: dict | None = None,
) -> Tensor:
    """n classifier-guided flows of a FlowGenerator on one cloud: points (P, 3) -> (n, P, 3).

    The model's own sampler (``cfg.sampler``, ``cfg.sample_steps``, clip_x0) with its eps_fn
    wrapped by :func:`guided_eps_fn`; the initial noise comes from ``generator`` exactly as in
    ``model.sample(points[None], n, generator=...)``, so scale 0 reproduces that call.
    score_fn(x (n, P, 3)) -> (n,) is evaluated on the same cloud's flows.
    """
    if points.ndim != 2 or points.shape[-1] != 3:
        raise ValueError(f"points must be (P, 3), got {tuple(points.shape)}")
    pts = points[None]
    with torch.no_grad():
        grouping = model.plan(pts)
    fn = guided_eps_fn(model.eps_fn(pts, grouping), score_fn, model.diffusion, scale, guide_on, stats)
    x = model._run_sampler(fn, (n, pts.shape[1], 3), None, generator, None, None, pts.device, None)
    return x.detach()


# -----------------------------------------------------------------------------
# the policy


class ClassifierGuidancePolicy:
    """The unconditional generator guided by the verifier's gradient at every denoising step
    (paper App. E.5); acts with the top-k points of ONE guided flow per step (no argmax).

    generator_model: a FlowGenerator; verifier_model: a dense-action verifier (e.g.
    HAVEVerifier); cfg: a :class:`have.eval.policies.PolicyConfig` (``top_k``,
    ``params.cg_scale``, ``params.max_history``, ``params.flow_noise``; ``samples`` unused, see
    the module docstring); verifier_points / verifier_max_history: what the verifier was trained
    on (0 = all; ``ModelStore.verifier_inputs``). ``guide_on``: see :func:`guided_eps_fn`.

    The inputs are exactly those of the other policies, so the comparison isolates guidance:
    the generator's cloud and initial noise are Generator Only's (same decision seed, same
    subsampling rule), hence ``cg_scale = 0`` acts exactly like ``generator_only``; the
    verifier's cloud and history are HAVE's (:class:`have.eval.policies.VerifierScorer`: same
    subsets, GT observation flow, last K steps).

    Decision: generator_s = the whole guided sampling (verifier forward/backward included),
    verifier_s = 0; info = {"cg_scale", "guidance_s" (the verifier's share of generator_s),
    "score": the verifier's score of the final flow's weighted field, "history": steps seen}.
    """

    def __init__(self, name: str, generator_model: Any, verifier_model: Any, cfg: Any, verifier_points: int,
                 verifier_max_history: int = 0, guide_on: str = "x0"):
        if getattr(verifier_model.cfg, "action", "dense") != "dense":
            raise ValueError("classifier guidance needs a dense-action verifier (cfg.action='dense')")
        if guide_on not in ("x_t", "x0"):
            raise ValueError(f"guide_on must be 'x_t' or 'x0', got {guide_on!r}")
        self.name = name
        self.generator = generator_model.eval()
        self.verifier = verifier_model.eval()
        self.cfg = cfg
        self.guide_on = guide_on
        self.scale = float(cfg.params.cg_scale)
        self.inputs = VerifierScorer(verifier_model, int(verifier_points),
                                     combine_max_history(cfg.params.max_history, verifier_max_history),
                                     "gt", cfg.params.flow_noise)
        self.device = next(self.generator.parameters()).device
        self.seed = 0

    def reset(self, env: Any, seed: int) -> None:
        self.seed = int(seed)
        self.inputs.reset(env, seed)

    def act(self, obs: Any, history: Sequence[Step]) -> Decision:
        ds = decision_seed(self.seed, len(history))
        # the generator's cloud and noise: Generator Only's rule (have.eval.policies._FlowSampler)
        gen = torch.Generator(device=self.device).manual_seed(int(derive_seed(ds, "generator")))
        cloud = torch.as_tensor(np.asarray(obs.points, np.float32), device=self.device)[None]
        (g_pts,) = subsample_clouds(self.generator.cfg.points, cloud, generator=gen)
        g_pts = g_pts[0]  # (P_g, 3)
        cur, hist_np = self.inputs.inputs(obs, history, ds)  # HAVE's view: (P_v, 3), History fields
        v_pts = torch.as_tensor(cur, device=self.device)
        hist = History(**{k: torch.as_tensor(v, device=self.device) for k, v in hist_np.items()})
        c = float(self.verifier.cfg.c)
        scorer = self.verifier.action_field_scorer(v_pts, hist)  # the history is encoded once per decision

        def score_fn(x: Tensor) -> Tensor:
            return scorer(weighted_action_field(x, g_pts, v_pts, c))

        stats: dict = {"guidance_s": 0.0}  # scale 0: no verifier call while sampling (Generator Only's cost)
        t0 = time.perf_counter()
        flow = guided_sample(self.generator, g_pts, score_fn, self.scale, 1, gen, self.guide_on,
                             stats if self.scale != 0.0 else None)[0]
        generator_s = time.perf_counter() - t0
        with torch.no_grad():
            final = float(score_fn(flow[None])[0])
        pts, dirs = flow_to_actions(g_pts, flow, int(self.cfg.top_k), **self.cfg.rule)
        return Decision(
            points=pts.cpu().numpy().astype(np.float32),
            dirs=dirs.cpu().numpy().astype(np.float32),
            generator_s=generator_s,
            verifier_s=0.0,
            info={"cg_scale": self.scale, "guidance_s": stats["guidance_s"], "score": final, "history": len(hist)},
        )
