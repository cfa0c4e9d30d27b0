"""Config dataclasses of the generator models (params.yaml sections ``generator:``,
``cond_generator:``, ``flowbot3d:``).

Every field is a plain YAML type so :func:`have.config.parse` can check a params section against
these classes and :func:`have.config.to_dict` turns them back into the plain dicts stored in
checkpoints (``torch.load(..., weights_only=True)`` can read them). Defaults are the CPU defaults
(2-core laptop, see ``benchmarks/bench_generator.py``); the paper value of each field is in its
comment where it differs.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Literal

from have.nn.pointnet2 import PointNet2Config

__all__ = [
    "GeneratorConfig",
    "CondGeneratorConfig",
    "FlowBot3DConfig",
    "dense_encoder_config",
    "history_encoder_config",
    "config_from_dict",
    "GeneratorSection",
    "CondGeneratorSection",
    "FlowBot3DSection",
]


def dense_encoder_config(preset: str, feat_dim: int) -> PointNet2Config:
    """The PointNet++ dense encoder of a preset. ``"cpu"``: one SA level (ratio 0.25, r 0.2,
    k 16) + global, FP back to every point (``PointNet2Config.dense_cpu``, measured in
    benchmarks/bench_nn.py); ``"paper"``: the FlowBot3D-style two-level segmentation encoder
    (``dense_paper``); ``"tiny"``: a few-thousand-parameter encoder for tests and smoke runs.
    The last FP stage is ``feat_dim`` wide (the per-point feature size)."""
    if preset == "tiny":
        cfg = PointNet2Config(
            ratios=(0.25,), radii=(0.3,), k=(8,), sa_mlps=((16, 16, 32),),
            global_mlp=(32, 64), fp_mlps=((32,), (32, 32)),
        )
    elif preset == "cpu":
        cfg = PointNet2Config.dense_cpu()
    elif preset == "paper":
        cfg = PointNet2Config.dense_paper()
    else:
        raise ValueError(f"unknown encoder preset {preset!r} (tiny | cpu | paper)")
    fp = list(cfg.fp_mlps)
    fp[-1] = tuple(fp[-1][:-1]) + (int(feat_dim),)
    return dataclasses.replace(cfg, fp_mlps=tuple(fp))


def history_encoder_config(preset: str) -> PointNet2Config:
    """PointNet++ global encoders of the history (E_action, E_obs, the current cloud).
    ``"cpu"``: one small SA level (ratio 0.25, r 0.2, k 16, widths 32-32-64) + global (64, 128);
    ``"paper"``: the verifier's SA(0.2, r 0.2) -> SA(0.25, r 0.4) -> global (docs/method.md, "Verifier");
    ``"tiny"``: tests and smoke runs."""
    if preset == "tiny":
        return PointNet2Config(
            ratios=(0.25,), radii=(0.3,), k=(8,), sa_mlps=((16, 16),), global_mlp=(16, 32), fp_mlps=((16,), (16,)),
        )
    if preset == "cpu":
        return PointNet2Config(
            ratios=(0.25,), radii=(0.2,), k=(16,), sa_mlps=((32, 32, 64),),
            global_mlp=(64, 128), fp_mlps=((64,), (64,)),
        )
    if preset == "paper":
        return PointNet2Config.global_encoder()
    raise ValueError(f"unknown history encoder preset {preset!r} (tiny | cpu | paper)")


_PRESETS = ("tiny", "cpu", "paper")


def _check_common(c: "GeneratorConfig") -> None:
    if c.encoder not in _PRESETS:
        raise ValueError(f"encoder must be one of {_PRESETS}, got {c.encoder!r}")
    if c.diffusion_steps <= 20:  # the scaled linear schedule's last beta, 0.02 * 1000 / T, must stay < 1
        raise ValueError(f"diffusion_steps must be > 20, got {c.diffusion_steps}")
    if c.points < 8:
        raise ValueError(f"points must be >= 8, got {c.points}")
    if c.hidden % c.heads:
        raise ValueError(f"hidden {c.hidden} is not divisible by heads {c.heads}")
    if not 1 <= c.sample_steps <= c.diffusion_steps:
        raise ValueError(f"sample_steps must lie in [1, diffusion_steps={c.diffusion_steps}], got {c.sample_steps}")
    if c.clip_x0 is not None and c.clip_x0 <= 0:
        raise ValueError(f"clip_x0 must be > 0 or null, got {c.clip_x0}")


@dataclass
class GeneratorConfig:
    """Unconditional 3DAF diffusion generator (docs/method.md, "Generator", paper App. B.1)."""

    points: int = 128  # points per cloud the generator sees (dataset clouds are subsampled to it; paper 1200); the network works on any P
    encoder: Literal["tiny", "cpu", "paper"] = "cpu"  # PointNet++ dense encoder preset (see dense_encoder_config); paper: "paper"
    feat_dim: int = 128  # per-point feature size from PointNet++ into the DiT (paper 128)
    hidden: int = 64  # DiT hidden size (paper 128)
    depth: int = 3  # DiT blocks (paper 5)
    heads: int = 4  # DiT attention heads (paper 4)
    mlp_ratio: float = 4.0  # DiT MLP width / hidden (DiT default 4)
    diffusion_steps: int = 100  # training diffusion steps T, linear beta schedule (ref 100)
    learn_sigma: bool = True  # also predict the variance interpolation v, hybrid loss (ref true); DDIM ignores it
    sampler: Literal["ddim", "ddpm"] = "ddim"  # "ddpm": ancestral over all T steps (ref); "ddim": fast, measured option
    sample_steps: int = 10  # DDIM steps per decision (ddpm always uses T)
    ddim_eta: float = 0.0  # DDIM noise (0 = deterministic given the initial noise)
    clip_x0: float | None = 1.0  # clamp the x0 estimate at every sampling step (3DAF components lie in [-1, 1]); null = off

    def __post_init__(self) -> None:
        _check_common(self)

    def dense_encoder(self) -> PointNet2Config:
        return dense_encoder_config(self.encoder, self.feat_dim)


@dataclass
class CondGeneratorConfig(GeneratorConfig):
    """History-conditioned generator: "Conditional Diffusion" (paper App. D.6) and, with
    ``history_len: 1``, the FlowBotHD diffuser conditioned on the previous step (docs/method.md, "Generator")."""

    hist_encoder: Literal["tiny", "cpu", "paper"] = "cpu"  # PointNet++ global encoder preset of E_action / E_obs / current cloud
    hist_dim: int = 32  # size of each action / result embedding; the transformer is 2 x hist_dim wide (paper 128)
    hist_layers: int = 2  # vanilla-transformer layers (paper 4)
    hist_heads: int = 4  # vanilla-transformer heads (paper 4)
    hist_ff: int = 128  # transformer feed-forward width (paper 256)
    history_len: int = 4  # most recent history steps the encoder sees; 0 = all (paper: all; FlowBotHD: 1)
    action_field_c: float = 25.0  # dense action field d * exp(-c ||p - g||^2) of a history action (1/m^2)
    p_drop_history: float = 0.1  # probability of replacing a sample's history by the null token in training (CFG)
    guidance_scale: float = 1.0  # CFG scale at sampling: 0 = unconditional, 1 = conditional, >1 extrapolates (App. E.6 sweeps it)

    def __post_init__(self) -> None:
        _check_common(self)
        if self.hist_encoder not in _PRESETS:
            raise ValueError(f"hist_encoder must be one of {_PRESETS}, got {self.hist_encoder!r}")
        if (2 * self.hist_dim) % self.hist_heads:
            raise ValueError(f"2 * hist_dim = {2 * self.hist_dim} is not divisible by hist_heads {self.hist_heads}")
        if self.history_len < 0:
            raise ValueError(f"history_len must be >= 0, got {self.history_len}")
        if not 0.0 <= self.p_drop_history <= 1.0:
            raise ValueError(f"p_drop_history must lie in [0, 1], got {self.p_drop_history}")
        if self.action_field_c <= 0:
            raise ValueError(f"action_field_c must be > 0, got {self.action_field_c}")

    def history_encoder(self) -> PointNet2Config:
        return history_encoder_config(self.hist_encoder)


@dataclass
class FlowBot3DConfig:
    """FlowBot3D baseline: PointNet++ segmentation network regressing the 3DAF (no diffusion)."""

    points: int = 128  # points per cloud (paper 1200)
    encoder: Literal["tiny", "cpu", "paper"] = "cpu"  # dense encoder preset (paper: "paper", FlowBot3D's PN++ segmentation net)
    feat_dim: int = 128  # per-point feature size before the 3-d output head
    l2_weight: float = 1.0  # weight of FlowBot3D's loss: per-point squared L2 error, each cloud weighted equally
    cos_weight: float = 0.0  # weight of an extra (1 - cosine) term on the moving points (FlowBot3D's release: 0)

    def __post_init__(self) -> None:
        if self.encoder not in _PRESETS:
            raise ValueError(f"encoder must be one of {_PRESETS}, got {self.encoder!r}")
        if self.points < 8:
            raise ValueError(f"points must be >= 8, got {self.points}")
        if self.l2_weight < 0 or self.cos_weight < 0 or self.l2_weight + self.cos_weight == 0:
            raise ValueError("l2_weight and cos_weight must be >= 0 and not both 0")

    def dense_encoder(self) -> PointNet2Config:
        return dense_encoder_config(self.encoder, self.feat_dim)


def config_from_dict(cls: type, data: dict[str, Any]) -> Any:
    """Rebuild a config dataclass from the plain dict stored in a checkpoint (strict: the same
    checker as params.yaml, so a renamed field fails naming it)."""
    from have.config import parse

    return parse(cls, dict(data), cls.__name__)


# -- params.yaml sections: a model config plus its training settings -----------------------------

from have.train.loop import TrainConfig  # noqa: E402  (have.train.loop does not import have.models)


@dataclass
class GeneratorSection:
    """params.yaml ``generator:`` (the unconditional generator of HAVE / generator-only)."""

    model: GeneratorConfig  # architecture, diffusion and sampler
    train: TrainConfig  # optimisation


@dataclass
class CondGeneratorSection:
    """params.yaml ``cond_generator:`` (Conditional Diffusion) and ``flowbothd:`` (history_len 1)."""

    model: CondGeneratorConfig  # architecture, history encoder, CFG
    train: TrainConfig  # optimisation


@dataclass
class FlowBot3DSection:
    """params.yaml ``flowbot3d:``."""

    model: FlowBot3DConfig  # architecture and loss weights
    train: TrainConfig  # optimisation
