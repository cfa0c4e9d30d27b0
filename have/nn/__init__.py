"""Neural-network building blocks in pure PyTorch (CPU and GPU alike).

* :mod:`have.nn.pointnet2` PointNet++ with reusable position-only grouping.
* :mod:`have.nn.dit` DiT denoiser over unordered point tokens (adaLN-Zero).
* :mod:`have.nn.diffusion` Gaussian diffusion: schedule, loss, DDPM / DDIM samplers, CFG.
* :mod:`have.nn.transformer` small sequence transformer with positional encoding.
"""

from have.nn.diffusion import GaussianDiffusion, cfg_eps, cfg_eps_fn
from have.nn.dit import DiTBlock, DiTDenoiser, FinalLayer, TimestepEmbedder
from have.nn.pointnet2 import (
    FeaturePropagation,
    GlobalSetAbstraction,
    Grouping,
    PointNet2Config,
    PointNet2Dense,
    PointNet2Global,
    SALevel,
    SetAbstraction,
    ball_query,
    compute_grouping,
    farthest_point_sample,
    index_points,
    repeat_batch,
    three_interpolate,
    three_nn,
)
from have.nn.transformer import TransformerEncoder, TransformerLayer, sinusoidal_positions

__all__ = [
    "GaussianDiffusion",
    "cfg_eps",
    "cfg_eps_fn",
    "DiTBlock",
    "DiTDenoiser",
    "FinalLayer",
    "TimestepEmbedder",
    "FeaturePropagation",
    "GlobalSetAbstraction",
    "Grouping",
    "PointNet2Config",
    "PointNet2Dense",
    "PointNet2Global",
    "SALevel",
    "SetAbstraction",
    "ball_query",
    "compute_grouping",
    "farthest_point_sample",
    "index_points",
    "repeat_batch",
    "three_interpolate",
    "three_nn",
    "TransformerEncoder",
    "TransformerLayer",
    "sinusoidal_positions",
]
