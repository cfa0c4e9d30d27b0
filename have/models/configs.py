"""Config dataclasses of the generator models (params.yaml sections ``generator:``,
``cond_generator:``, ``flowbot3d:``).

Every field is a plain YAML type so :func:`have.config.parse` can check a params section against
these classes and :func:`have.config.to_dict` turns them back into the plain dicts stored in
checkpoints (``torch.load(..., weights_only=True)`` can read them). Defaults are the CPU defaults
(2-core laptop, see ``benchmarks/bench_generator.py``); the paper value of each field is in its
comment where it differs.

Also here: the verifier's :class:`VerifierConfig` (``verifier.model``) and its variant presets,
re-exported by :mod:`have.models.verifier`. This module imports no torch, so that
:func:`have.config.load_params` checks params.yaml without importing the networks. The params
sections that pair a model config with its training settings (``GeneratorSection``, ...) live in
:mod:`have.train.config`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Literal, Mapping

from have.nn.config import PointNet2Config
from have.parsing import parse

__all__ = [
    "GeneratorConfig",
    "CondGeneratorConfig",
    "FlowBot3DConfig",
    "dense_encoder_config",
    "history_encoder_config",
    "config_from_dict",
    "DEFAULT_C",
    "VerifierConfig",
    "VARIANT_LABELS",
    "SubgoalConfig",
    "SubgoalVerifierConfig",
    "ChunkPolicyConfig",
    "PRESETS",
    "variant_config",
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

    return parse(cls, dict(data), cls.__name__)


# -- the verifier (params.yaml ``verifier.model``; the networks: have.models.verifier) -------------

DEFAULT_C = 5.0  # m^-2, the authors' release (exp(-5 * ||p - g||^2))


@dataclass
class VerifierConfig:
    """Architecture and loss of the verifier (params.yaml ``verifier.model``)."""

    # architecture: "have" (explicit attention, Sec. 5.2) or "vanilla_transformer" (App. D.3)
    variant: Literal["have", "vanilla_transformer"] = "have"
    # action representation: "dense" field d*exp(-c|p-g|^2) (Sec. 5.3) or "sparse" d at the contact point (App. D.2)
    action: Literal["dense", "sparse"] = "dense"
    # history result: "flow" = E_obs(o_{i-1}, observation flow); "pcd" = raw cloud sequence o_0..o_K (App. D.4)
    result: Literal["flow", "pcd"] = "flow"
    # token width d of both transformers, the point encoders' output and the explicit attention (paper 128)
    d_model: int = 128
    # attention heads of each transformer (paper 4)
    heads: int = 4
    # layers of each transformer (paper 4)
    layers: int = 4
    # feed-forward width of each transformer layer (paper 256)
    ffn: int = 256
    # dropout inside the transformers (paper: not stated; 0)
    dropout: float = 0.0
    # dense action field constant c in m^-2 (authors' release: 5, i.e. 1/e at 0.45 m)
    c: float = DEFAULT_C
    # weight of the final-score MSE
    w_final: float = 1.0
    # weight of the unconditional-score MSE (0 = the "w/o unconditional score loss" ablation; unused by vanilla_transformer)
    w_uncond: float = 1.0
    # weight of the history-score MSE (0 = the "w/o history score loss" ablation)
    w_hist: float = 1.0
    # history-score head: "decoder" = the shared score decoder on the value tokens (paper); "linear" = linear+tanh on f_i' (authors' release)
    hist_head: Literal["decoder", "linear"] = "decoder"
    # EMA momentum of mu_qk, the unconditional logit (ref 0.99)
    mu_momentum: float = 0.99
    # observation flow multiplier before E_obs (flow is in metres, ~0.08 on a moving point; the
    # paper is silent). 1 = raw; 10 brings it to unit size (docs/design.md, "The verifier's inputs")
    flow_scale: float = 1.0
    # multiplier of the sinusoidal positional encoding of both transformers (1 = Vaswani's amplitude;
    # small values let action content, not sequence position, decide attention). Both default to 1
    # here so that checkpoints written before these keys existed load as they were trained
    pos_scale: float = 1.0
    # E_action also embeds where and in which direction the action field acts (its sharpened
    # centroid and mean direction, :func:`have.models.action_field.field_summary`, Fourier-encoded),
    # added to the PointNet++ embedding; the value is the sharpening power, 0 = off (the paper's
    # E_action). Lets the explicit attention match a proposal's contact point with a history
    # action's (docs/design.md, "Where the action acts")
    action_summary: float = 0.0
    # PointNet++ (both E_action and E_obs): FPS ratio per set-abstraction level (ref 0.2, 0.25)
    pn_ratios: tuple[float, ...] = (0.2, 0.25)
    # ball-query radius per level, metres (ref 0.2, 0.4)
    pn_radii: tuple[float, ...] = (0.2, 0.4)
    # neighbours per ball per level
    pn_k: tuple[int, ...] = (32, 32)
    # shared-MLP widths per level
    pn_sa_mlps: tuple[tuple[int, ...], ...] = ((64, 64, 128), (128, 128, 256))
    # MLP widths of the final global set abstraction (max-pooled, then a linear map to d_model)
    pn_global_mlp: tuple[int, ...] = (256, 512)

    def __post_init__(self) -> None:
        self.pn_ratios = tuple(float(r) for r in self.pn_ratios)
        self.pn_radii = tuple(float(r) for r in self.pn_radii)
        self.pn_k = tuple(int(k) for k in self.pn_k)
        self.pn_sa_mlps = tuple(tuple(int(w) for w in m) for m in self.pn_sa_mlps)
        self.pn_global_mlp = tuple(int(w) for w in self.pn_global_mlp)
        for name, allowed in (
            ("variant", ("have", "vanilla_transformer")),
            ("action", ("dense", "sparse")),
            ("result", ("flow", "pcd")),
            ("hist_head", ("decoder", "linear")),
        ):
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name} must be one of {allowed}, got {getattr(self, name)!r}")
        if self.d_model < 2 or self.d_model % 2:
            raise ValueError(f"d_model must be even and >= 2, got {self.d_model}")
        if self.heads < 1 or self.d_model % self.heads:
            raise ValueError(f"heads ({self.heads}) must divide d_model ({self.d_model})")
        if self.layers < 1 or self.ffn < 1:
            raise ValueError("layers and ffn must be >= 1")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must lie in [0, 1), got {self.dropout}")
        if self.c <= 0:
            raise ValueError(f"c must be > 0, got {self.c}")
        if min(self.w_final, self.w_uncond, self.w_hist) < 0:
            raise ValueError("loss weights must be >= 0")
        if not 0.0 <= self.mu_momentum < 1.0:
            raise ValueError(f"mu_momentum must lie in [0, 1), got {self.mu_momentum}")
        if self.action_summary < 0:
            raise ValueError(f"action_summary must be >= 0 (0 = off), got {self.action_summary}")
        if self.flow_scale <= 0 or self.pos_scale < 0:
            raise ValueError(f"flow_scale must be > 0 and pos_scale >= 0, got {self.flow_scale}, {self.pos_scale}")
        if self.variant == "vanilla_transformer" and self.result != "flow":
            raise ValueError("the vanilla_transformer ablation uses the observation flow (result='flow')")
        if not self.pn_global_mlp:
            raise ValueError("pn_global_mlp needs at least one width")
        self.pointnet()  # validates the encoder sizes

    def pointnet(self) -> PointNet2Config:
        """The PointNet++ config of E_action and E_obs."""
        return PointNet2Config(
            ratios=self.pn_ratios,
            radii=self.pn_radii,
            k=self.pn_k,
            sa_mlps=self.pn_sa_mlps,
            global_mlp=self.pn_global_mlp,
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain data (lists for tuples): YAML / JSON / weights_only-checkpoint safe."""

        def plain(v):
            return [plain(x) for x in v] if isinstance(v, (tuple, list)) else v

        return {f.name: plain(getattr(self, f.name)) for f in dataclasses.fields(self)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "VerifierConfig":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"unknown VerifierConfig keys {unknown}; valid: {sorted(names)}")
        return cls(**dict(d))


# name -> overrides applied to a base config (each preset changes only what its ablation changes)
_PRESET_OVERRIDES: dict[str, dict[str, Any]] = {
    "have": {},
    "no_history_loss": {"w_hist": 0.0},
    "no_uncond_loss": {"w_uncond": 0.0},
    "sparse_action": {"action": "sparse"},
    "pcd_as_result": {"result": "pcd"},
    "vanilla_transformer": {"variant": "vanilla_transformer", "w_uncond": 0.0},
    # paper App. E (capacity): 2 heads, 2 layers, feature (FFN) dimension 256; d_model 64 per
    # the authors' config comment
    "small": {"heads": 2, "layers": 2, "ffn": 256, "d_model": 64},
    # paper App. E (capacity): 8 heads, 6 layers, feature (FFN) dimension 512; d_model 256 per
    # the authors' config comment
    "big": {"heads": 8, "layers": 6, "ffn": 512, "d_model": 256},
}
PRESETS: tuple[str, ...] = tuple(_PRESET_OVERRIDES)
# the paper's names of the variants (Sec. 6.1 "Ablations", App. E capacity), for tables and figures
VARIANT_LABELS: dict[str, str] = {
    "have": "HAVE (Ours)", "no_history_loss": "w/o History Score Loss", "no_uncond_loss": "w/o Unconditional Score Loss",
    "sparse_action": "Sparse Action", "pcd_as_result": "Point Cloud as Result", "vanilla_transformer": "Vanilla Transformer",
    "small": "Smaller", "big": "Bigger"}
assert set(VARIANT_LABELS) == set(PRESETS)


def variant_config(name: str, base: VerifierConfig | None = None) -> VerifierConfig:
    """The config of a named variant: ``base`` (default: the paper's HAVE) with that variant's
    overrides. Names: have, no_history_loss, no_uncond_loss, sparse_action, pcd_as_result,
    vanilla_transformer, small, big."""
    if name not in _PRESET_OVERRIDES:
        raise ValueError(f"unknown verifier variant {name!r}; choose one of {', '.join(PRESETS)}")
    return dataclasses.replace(base or VerifierConfig(), **_PRESET_OVERRIDES[name])


# -- hierarchical sub-goals (docs/hierarchical.md, "High level", "Sub-goal verifier") -------------


def _hier_encoder(radius: float, width: int, dense: bool) -> PointNet2Config:
    """PointNet++ for table-top scenes: one SA level (ratio 0.25, ``radius``, k 16) and a global
    level; the dense form propagates back to every point."""
    return PointNet2Config(ratios=(0.25,), radii=(radius,), k=(16,), sa_mlps=((32, 32, width),),
                           global_mlp=(width, 2 * width), fp_mlps=((width, width), (width, width)) if dense else ())


@dataclass
class SubgoalConfig:
    """TAX3D-like sub-goal generator: diffusion over the displacement of every gripper point to
    its sub-goal position, conditioned on the scene (``hier.generator.model``)."""

    scene_points: int = 256  # scene points the model sees (the demo cloud subsampled; fixed per task)
    gripper_points: int = 64  # gripper points whose displacement is generated
    radius: float = 0.06  # m, ball-query radius of the PointNet++ level (the objects are a few cm)
    feat_dim: int = 64  # per-point PointNet++ features into the DiT
    hidden: int = 64  # DiT hidden size
    depth: int = 3  # DiT blocks
    heads: int = 4  # DiT attention heads
    mlp_ratio: float = 4.0  # DiT MLP width / hidden
    diffusion_steps: int = 100  # training diffusion steps, linear betas
    sample_steps: int = 10  # DDIM steps per sample
    disp_scale: float = 0.2  # m; displacements are divided by this (to about unit size) before diffusion
    clip_x0: float = 3.0  # clamp the x0 estimate at every sampling step (in disp_scale units: 0.6 m per axis)

    def __post_init__(self) -> None:
        if self.scene_points < 8 or self.gripper_points < 8:
            raise ValueError(f"scene_points and gripper_points must be >= 8, got {self.scene_points}, {self.gripper_points}")
        if self.radius <= 0 or self.disp_scale <= 0 or self.clip_x0 <= 0:
            raise ValueError(f"radius, disp_scale and clip_x0 must be > 0, got {self.radius}, {self.disp_scale}, {self.clip_x0}")
        if self.diffusion_steps <= 20:
            raise ValueError(f"diffusion_steps must be > 20, got {self.diffusion_steps}")
        if self.hidden % self.heads:
            raise ValueError(f"hidden {self.hidden} is not divisible by heads {self.heads}")

    def encoder(self) -> PointNet2Config:
        return _hier_encoder(self.radius, self.feat_dim, dense=True)


@dataclass
class SubgoalVerifierConfig:
    """Sub-goal verifier: a PointNet++ classifier of (scene, current gripper, candidate sub-goal
    gripper) clouds, one logit (``hier.verifier.model``)."""

    scene_points: int = 256  # as SubgoalConfig
    gripper_points: int = 64  # as SubgoalConfig
    radius: float = 0.06  # m, ball-query radius
    width: int = 64  # PointNet++ widths (SA output; the global level is 2 x this)
    hidden: int = 64  # classifier MLP width

    def __post_init__(self) -> None:
        if self.scene_points < 8 or self.gripper_points < 8:
            raise ValueError(f"scene_points and gripper_points must be >= 8, got {self.scene_points}, {self.gripper_points}")
        if self.radius <= 0:
            raise ValueError(f"radius must be > 0, got {self.radius}")

    def encoder(self) -> PointNet2Config:
        return _hier_encoder(self.radius, self.width, dense=False)


@dataclass
class ChunkPolicyConfig:
    """DP3-like low level: a point-cloud encoder and a conditional diffusion policy over action chunks
    (``hier.low_level``; docs/hierarchical.md, "Learned low level")."""

    scene_points: int = 128  # as SubgoalConfig
    gripper_points: int = 32  # as SubgoalConfig
    radius: float = 0.06  # m, ball-query radius
    width: int = 64  # PointNet++ widths (the observation embedding is 2 x this)
    hidden: int = 256  # denoiser MLP width
    depth: int = 3  # denoiser residual blocks
    horizon: int = 16  # actions per predicted chunk (DP3: 16)
    obs_steps: int = 2  # observation frames the policy sees, the current one and those before (DP3: 2)
    action_steps: int = 8  # actions of a chunk executed before the next prediction (DP3: 8)
    action_dim: int = 7  # robosuite OSC_POSE delta (6) and gripper (1), each in [-1, 1]
    diffusion_steps: int = 100  # training diffusion steps, linear betas
    sample_steps: int = 10  # DDIM steps per chunk (DP3: 10)

    def __post_init__(self) -> None:
        if self.scene_points < 8 or self.gripper_points < 8:
            raise ValueError(f"scene_points and gripper_points must be >= 8, got {self.scene_points}, {self.gripper_points}")
        if self.radius <= 0:
            raise ValueError(f"radius must be > 0, got {self.radius}")
        if not 1 <= self.action_steps <= self.horizon or self.obs_steps < 1:
            raise ValueError(f"need 1 <= action_steps <= horizon and obs_steps >= 1, got {self.action_steps}, "
                             f"{self.horizon}, {self.obs_steps}")
        if self.diffusion_steps <= 20 or not 1 <= self.sample_steps <= self.diffusion_steps:
            raise ValueError(f"need diffusion_steps > 20 and 1 <= sample_steps <= diffusion_steps, got "
                             f"{self.diffusion_steps}, {self.sample_steps}")

    def encoder(self) -> PointNet2Config:
        return _hier_encoder(self.radius, self.width, dense=False)
