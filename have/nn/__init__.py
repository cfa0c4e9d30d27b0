"""Neural-network building blocks in pure PyTorch (CPU and GPU alike).

* :mod:`have.nn.pointnet2` PointNet++ with reusable position-only grouping.
* :mod:`have.nn.dit` DiT denoiser over unordered point tokens (adaLN-Zero).
* :mod:`have.nn.diffusion` Gaussian diffusion: schedule, loss, DDPM / DDIM samplers, CFG.
* :mod:`have.nn.transformer` small sequence transformer with positional encoding.
* :mod:`have.nn.config` the configuration dataclasses (no torch).

Import from the submodules; the package itself imports nothing, so that :mod:`have.nn.config`
(which :func:`have.config.load_params` reads) does not pull in torch.
"""
