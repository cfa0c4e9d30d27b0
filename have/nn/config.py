"""Configuration dataclasses of :mod:`have.nn`, without torch.

:func:`have.config.load_params` checks params.yaml against the model configs, which hold these,
without importing the networks. :mod:`have.nn.pointnet2` re-exports :class:`PointNet2Config`.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["PointNet2Config"]


@dataclass
class PointNet2Config:
    """Architecture of a PointNet++ encoder (single-scale grouping)."""

    # fraction of the previous level's points kept as centres by FPS, one per SA level
    ratios: tuple[float, ...] = (0.2, 0.25)
    # ball-query radius per SA level, in the units of the point cloud (metres here)
    radii: tuple[float, ...] = (0.2, 0.4)
    # neighbours per ball (padded with the first found neighbour), per SA level
    k: tuple[int, ...] = (32, 32)
    # MLP widths applied to each grouped neighbour, per SA level (the last width = output)
    sa_mlps: tuple[tuple[int, ...], ...] = ((64, 64, 128), (128, 128, 256))
    # MLP widths of the global SA over all remaining points; None: no global level
    global_mlp: tuple[int, ...] | None = (256, 512)
    # feature-propagation MLP widths, coarsest first; one per SA level (+1 with a global
    # level); only the dense encoder uses them
    fp_mlps: tuple[tuple[int, ...], ...] = ((256, 256), (256, 128), (128, 128))
    # divide relative neighbour offsets by the radius so they lie in the unit ball
    normalize_xyz: bool = True
    # FPS start: an index, or None for the point farthest from the centroid
    fps_start: int | None = 0

    def __post_init__(self) -> None:
        self.ratios = tuple(float(r) for r in self.ratios)
        self.radii = tuple(float(r) for r in self.radii)
        self.k = tuple(int(v) for v in self.k)
        self.sa_mlps = tuple(tuple(int(w) for w in m) for m in self.sa_mlps)
        self.fp_mlps = tuple(tuple(int(w) for w in m) for m in self.fp_mlps)
        if self.global_mlp is not None:
            self.global_mlp = tuple(int(w) for w in self.global_mlp)
        n = len(self.ratios)
        if n == 0 or not (len(self.radii) == len(self.k) == len(self.sa_mlps) == n):
            raise ValueError("PointNet2Config: ratios, radii, k and sa_mlps need the same length >= 1")
        if not all(0.0 < r <= 1.0 for r in self.ratios):
            raise ValueError(f"PointNet2Config: ratios must lie in (0, 1], got {self.ratios}")
        if any(len(m) == 0 for m in self.sa_mlps) or any(len(m) == 0 for m in self.fp_mlps):
            raise ValueError("PointNet2Config: every MLP needs at least one width")

    @property
    def num_fp(self) -> int:
        """Number of feature-propagation stages a dense encoder needs."""
        return len(self.ratios) + (self.global_mlp is not None)

    @classmethod
    def global_encoder(cls) -> "PointNet2Config":
        """paper App. B.3: SA(0.2, r 0.2) -> SA(0.25, r 0.4) -> global."""
        return cls()

    @classmethod
    def dense_cpu(cls) -> "PointNet2Config":
        """CPU default of the generator's dense encoder (see benchmarks/bench_nn.py): one SA
        level at ratio 0.25 / radius 0.2 with k 16, a global level, FP back to every point."""
        return cls(
            ratios=(0.25,),
            radii=(0.2,),
            k=(16,),
            sa_mlps=((64, 64, 128),),
            global_mlp=(128, 256),
            fp_mlps=((128, 128), (128, 128)),
        )

    @classmethod
    def dense_paper(cls) -> "PointNet2Config":
        """FlowBot3D-style segmentation encoder (paper scale, GPU)."""
        return cls(
            ratios=(0.2, 0.25),
            radii=(0.2, 0.4),
            k=(64, 64),
            sa_mlps=((64, 64, 128), (128, 128, 256)),
            global_mlp=(256, 512, 1024),
            fp_mlps=((256, 256), (256, 128), (128, 128, 128)),
        )
