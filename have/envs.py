"""The simulator of a task: which environment class an environment config belongs to.

The articulated tasks use :class:`have.sim.articulated.ArticulatedEnv` (``env:``), the pick-up task
:class:`have.uneven.env.UnevenEnv` (``uneven.env:``); both offer the interface the data builders,
policies and the episode loop use, so those take whichever config their task has
(:meth:`have.config.Params.env_for`) and open it here.
"""

from __future__ import annotations

from have.sim.articulated import ArticulatedEnv
from have.sim.config import EnvConfig
from have.uneven.config import UnevenEnvConfig
from have.uneven.env import UnevenEnv

__all__ = ["make_env", "AnyEnvConfig"]

AnyEnvConfig = EnvConfig | UnevenEnvConfig


def make_env(cfg: AnyEnvConfig) -> ArticulatedEnv | UnevenEnv:
    """A fresh environment for `cfg` (close it, or use it as a context manager)."""
    if isinstance(cfg, UnevenEnvConfig):
        return UnevenEnv(cfg)
    if isinstance(cfg, EnvConfig):
        return ArticulatedEnv(cfg)
    raise TypeError(f"not an environment config: {type(cfg).__name__}")
